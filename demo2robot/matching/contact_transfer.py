"""A demo contact from its template to the target: several candidate maps, one choice per keypoint.

Each pair is matched with the recipe's features and with its alternatives on one remesh and basis
(`candidate_maps`). Per keypoint, the primary map is kept unless an alternative that is the same
global solution is less distorted around the keypoint, or the primary cannot settle on a place for it
(local_quality.choose_map). The chosen feature set moves the keypoint as the medoid of its patch
transfers at several ZoomOut sizes: one size's map flips a keypoint between neighbouring parts under
1e-12 m changes of the input (a flower's stem contact onto its leaf), the vote over sizes does not.
Where the sizes' transfers lie far apart, the map is unstable at the keypoint (a shoe's heel voted
onto its heel and its collar, 7-10 cm apart). Where an alternative is a different global solution
(an ornament's map turned about its axis), the HKS + WKS descriptors at the two images decide.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from demo2robot.features.config import FeatureConfig
from demo2robot.features.extract import auto_for_appearance
from demo2robot.geometry.descriptors import geometric_features
from demo2robot.geometry.mesh import Mesh
from demo2robot.matching.fmap import FmapConfig
from demo2robot.matching.local_quality import (choose_map, descriptor_rank, local_distortion, map_agreement, medoid,
                                               patch_transfer, vote_spread)
from demo2robot.matching.matcher import MatchConfig, MatchInput, MatchResult, match_inputs_at_sizes, prepare_input, with_features
from demo2robot.matching.partial import PartialConfig


@dataclass(frozen=True)
class PairDescriptors:
    """HKS + WKS on both remeshed meshes of a pair (shared by its candidate maps) and the target's vertex
    areas: what local_quality.descriptor_rank compares a keypoint's images by."""
    source: np.ndarray
    target: np.ndarray
    target_area: np.ndarray


@dataclass(frozen=True)
class CandidateMap:
    result: MatchResult  # at the matcher's ZoomOut size: distortion and agreement are measured on it
    ensemble: list[MatchResult]  # one per ZoomOut size that votes for the keypoint's position (may be empty)
    descriptors: PairDescriptors | None = None


@dataclass(frozen=True)
class KeypointTransfer:
    vertex: int  # on the target object's mesh
    features: str  # the feature set whose maps moved it
    distortion: dict[str, float]  # local distortion of each candidate map at the keypoint
    agreement: dict[str, float]  # each candidate's agreement with the primary map (map_agreement)
    spread: dict[str, float]  # each candidate's vote spread at the keypoint (local_quality.vote_spread)
    descriptor_rank: dict[str, float]  # each candidate's image's local_quality.descriptor_rank (empty: none)


def candidate_maps(cache: dict, source_key, source: Mesh, target_key, target: Mesh, options) -> dict[str, CandidateMap]:
    """One candidate per feature set (the recipe's `features`, then `alternatives`; "a+b" is the two
    sets side by side, each scaled to unit mean squared norm over both meshes). `cache` keeps each
    mesh's remesh, basis and features across pairs and calls; `options` is a recipe's MatchOptions.
    `auto` features on a pair with an untextured mesh (a user's scanned mesh file) are HKS/WKS."""
    if options.features == "auto":
        features, _ = auto_for_appearance(FeatureConfig(), [source, target])  # it logs the switch
        options = options.model_copy(update={"features": features.kind})
    src, tgt = _prepared(cache, source_key, source, options), _prepared(cache, target_key, target, options)
    config = _config(options)
    first_src, first_tgt = next(iter(src.values())), next(iter(tgt.values()))  # one remesh and basis per mesh
    descriptors = PairDescriptors(geometric_features(first_src.basis), geometric_features(first_tgt.basis),
                                  first_tgt.basis.mass)
    out = {}
    for kind in _kinds(options):
        parts = kind.split("+")
        a, b = (_side_by_side([src[p] for p in parts], [tgt[p] for p in parts]) if len(parts) > 1
                else (src[kind], tgt[kind]))
        # one fit and one ZoomOut run give the map at every size (the remesh and features are shared)
        at = match_inputs_at_sizes(a, b, config, list(dict.fromkeys([config.zoomout, *options.zoomout_sizes])))
        out[kind] = CandidateMap(at[config.zoomout], [at[size] for size in options.zoomout_sizes], descriptors)
    return out


def transfer_contact(maps: dict[str, CandidateMap], template: Mesh, target: Mesh, contact, options) -> KeypointTransfer:
    """The contact (perception.demo.Contact) through the first (primary) feature set, or an alternative
    that agrees with it on most of the shape and is less distorted around the contact, or stable where
    the primary is not, or a different global solution whose image looks much more like the contact
    to HKS + WKS (`choose_map`)."""
    distortion, agreement, spread, votes, images, rank = {}, {}, {}, {}, {}, {}
    primary = next(iter(maps.values())).result
    for kind, candidate in maps.items():
        r = candidate.result
        keypoint = int(r.source.from_input[contact.vertex])  # on the remeshed template
        distortion[kind] = local_distortion(r.source.mesh.vertices, r.source.mesh.faces, r.target.mesh.vertices,
                                            r.target.mesh.faces, r.remeshed_source_to_target, keypoint)
        agreement[kind] = map_agreement(r.target.mesh.vertices, primary.remeshed_source_to_target,
                                        r.remeshed_source_to_target)
        votes[kind] = transfer_votes(candidate, template, target, contact, options.transfer_radius)
        spread[kind] = vote_spread(target.vertices, votes[kind])
        images[kind] = _voted(target, votes[kind])  # on the target's input mesh
        d = candidate.descriptors
        if d is not None:
            rank[kind] = descriptor_rank(d.source, d.target, d.target_area, keypoint,
                                         int(r.target.from_input[images[kind]]))
    unstable = {kind for kind, s in spread.items() if s > options.max_vote_spread}
    kind = choose_map(distortion, options.switch_ratio, agreement, options.min_agreement, unstable, rank,
                      options.max_descriptor_rank, options.descriptor_ratio, options.descriptor_switch == "any",
                      options.descriptor_veto)
    return KeypointTransfer(images[kind], kind, distortion, agreement, spread, rank)


def transfer_votes(candidate: CandidateMap, template: Mesh, target: Mesh, contact, radius: float) -> np.ndarray:
    """Target vertices: the patch transfer of every map in the ensemble (the main map's alone when
    there is none)."""
    return np.array([patch_transfer(template.vertices, target.vertices, r.target_to_source, r.source_to_target,
                                    contact.position, contact.vertex, radius)
                     for r in candidate.ensemble or [candidate.result]])


def consensus_transfer(candidate: CandidateMap, template: Mesh, target: Mesh, contact, radius: float) -> int:
    """Target vertex: the medoid of the ensemble's patch transfers (`transfer_votes`)."""
    return _voted(target, transfer_votes(candidate, template, target, contact, radius))


def _voted(target: Mesh, votes: np.ndarray) -> int:
    """The medoid of the votes (target vertices)."""
    return int(votes[medoid(target.vertices[votes])])


def _kinds(options) -> list[str]:
    return list(dict.fromkeys([options.features, *options.alternatives]))


def _side_by_side(sources: list[MatchInput], targets: list[MatchInput]) -> tuple[MatchInput, MatchInput]:
    scales = [np.sqrt(np.mean(np.concatenate([(s.features ** 2).sum(1), (t.features ** 2).sum(1)]))) + 1e-12
              for s, t in zip(sources, targets)]

    def join(items: list[MatchInput]) -> MatchInput:
        return replace(items[0], features=np.hstack([i.features / c for i, c in zip(items, scales)]))

    return join(sources), join(targets)


def _config(options) -> MatchConfig:
    return MatchConfig(features=FeatureConfig(kind=options.features, fmap_norm=options.fmap_norm),
                       vertices=options.vertices, fast_remesh=options.remesh == "fast",
                       fmap=FmapConfig(orientation=options.orientation), partial=PartialConfig(mode=options.partial),
                       # the keypoints choose among their own candidate maps (HKS/WKS among them): no second check
                       geometric_check=False)


def _prepared(cache: dict, key, mesh: Mesh, options) -> dict[str, MatchInput]:
    """The mesh remeshed and its basis computed once, with each candidate feature set on top."""
    if key not in cache:
        cache[key] = {options.features: prepare_input(mesh, _config(options))}
    entry = cache[key]
    first = next(iter(entry.values()))
    for part in dict.fromkeys(p for kind in _kinds(options) for p in kind.split("+")):
        if part not in entry:  # another pair of this mesh may have asked for other feature sets
            entry[part] = with_features(first, mesh, FeatureConfig(kind=part, fmap_norm=options.fmap_norm))
    return entry
