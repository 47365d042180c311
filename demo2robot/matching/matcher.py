"""Match two meshes: prepare -> operators -> features -> functional map -> point map -> lift back."""

from __future__ import annotations

import logging
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from typing import Callable, Iterator, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator
from threadpoolctl import threadpool_limits

from demo2robot.features.config import GEOMETRIC_KINDS, FeatureConfig
from demo2robot.features.extract import FeaturesUsed, auto_for_appearance, resolve_features
from demo2robot.geometry.descriptors import geometric_features
from demo2robot.geometry.holes import open_area_fraction
from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.prepare import PreparedMesh, prepare_mesh
from demo2robot.geometry.spectral import SpectralBasis, spectral_basis
from demo2robot.matching.fmap import FmapConfig, FmapResult, entropy_samples_of, fit_functional_map, orientation_operators
from demo2robot.matching.geometric_check import CheckOutcome, check
from demo2robot.matching.partial import (Overlap, PartialConfig, decide, fit_partial_map, masked_point_maps,
                                         partial_zoomout_sizes)
from demo2robot.matching.pointwise import P2PMethod, extract_p2p, pi_argmax, spectral_nn_reverse, zoomout_sizes

log = logging.getLogger("demo2robot")
STAGES = ("remesh", "operators", "descriptors", "render", "backbone", "lift", "refine", "fmap", "p2p")


class MatchConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    vertices: int | None = Field(2000, ge=50, description="remeshing target; None keeps the cleaned input")
    # False: the paper's search. True is 4.2x faster on the bundled tasks' pairs and kept as many
    # keypoints, but fewer task trials succeeded with it (benchmarks/RESULTS.md, stop 36)
    fast_remesh: bool = Field(False, description="unchecked remeshing, secant edge-length search (remesh.py)")
    features: FeatureConfig = FeatureConfig()
    basis_size: int = Field(100, ge=10, description="eigenpairs computed (descriptors use them all)")
    laplacian: Literal["auto", "cotangent", "robust"] = "auto"
    fmap: FmapConfig = FmapConfig()
    p2p: P2PMethod = "nn"
    # 50: with the shipped refiner, validation AUC 0.830 at k = 10 alone, 0.892 refined to 50
    # (geometric features 0.835 -> 0.858; 30: 0.888, 80: 0.897); see benchmarks/RESULTS.md
    zoomout: int | None = Field(50, ge=2, description="refine with ZoomOut up to this many eigenfunctions; None = off")
    # off by default: see PARTIAL_DEFAULT in partial.py (what validation measured)
    partial: PartialConfig = PartialConfig(mode="off")
    # learned features: also fit HKS/WKS and keep its map where it explains both feature sets
    # (geometric_check.py; validation All 0.860 -> 0.852; held-out categories 0.858 -> 0.944, and
    # 0.836 -> 0.939 on a second draw)
    geometric_check: bool = Field(True, description="learned features: a second map from HKS/WKS, kept where it "
                                  "fits HKS/WKS better and the learned features less than 4x worse (full matching only)")

    @field_validator("features", mode="before")
    @classmethod
    def _kind_only(cls, value):
        """`features="colour"` is short for FeatureConfig(kind="colour")."""
        return FeatureConfig(kind=value) if isinstance(value, str) else value


@dataclass
class MatchResult:
    target_to_source: np.ndarray  # (n_target_input,) indices into the source file's vertices
    source_to_target: np.ndarray  # (n_source_input,)
    remeshed_target_to_source: np.ndarray
    remeshed_source_to_target: np.ndarray
    C: np.ndarray
    fmap: FmapResult
    source: PreparedMesh
    target: PreparedMesh
    features: FeaturesUsed
    timings: dict[str, float] = field(default_factory=dict)
    overlap: Overlap | None = None  # full or partial matching, and the masks
    fit: FmapConfig | None = None  # the functional-map settings used (the untextured fit may differ from the config's)
    check: CheckOutcome | None = None  # the geometric check's residuals and choice, where it ran


@contextmanager
def _timed(timings: dict[str, float], stage: str, report: Callable[[str], None] | None) -> Iterator[None]:
    if report:
        report(stage)
    t0 = time.perf_counter()
    yield
    timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0


@dataclass
class MatchInput:
    """One mesh made ready for matching: remeshed, with its basis, features and entropy samples."""

    prepared: PreparedMesh
    basis: SpectralBasis
    features: np.ndarray
    entropy_samples: np.ndarray
    used: FeaturesUsed


def prepare_input(mesh: Mesh, config: MatchConfig, timings: dict[str, float] | None = None,
                  report: Callable[[str], None] | None = None, appearance: Mesh | None = None) -> MatchInput:
    """Per-mesh work (remesh, operators, features), reusable across every pair the mesh is in.

    `appearance`: the coloured mesh to render when `mesh` is only the geometry (DenseCorr3D's
    simple_mesh and color_mesh, in the same frame); by default `mesh` itself.
    """
    timings = {} if timings is None else timings
    extractor = resolve_features(config.features)

    def timed(stage: str):
        return _timed(timings, stage, report)

    with timed("remesh"):
        prepared = prepare_mesh(mesh, config.vertices, fast_remesh=config.fast_remesh)
    with timed("operators"):
        k = max(config.basis_size, config.fmap.k, config.zoomout or 0)
        basis = spectral_basis(prepared.mesh.vertices, prepared.mesh.faces, k, config.laplacian)
        samples = entropy_samples_of(prepared.mesh.vertices, config.fmap)
    return _with_extractor(MatchInput(prepared, basis, np.zeros((0, 0)), samples, extractor.used), mesh, extractor,
                           timed, appearance)


def with_features(item: MatchInput, mesh: Mesh, features: FeatureConfig | str, timings: dict[str, float] | None = None,
                  report: Callable[[str], None] | None = None, appearance: Mesh | None = None) -> MatchInput:
    """The same prepared mesh and basis with another feature set (`mesh`: the input it was prepared from)."""
    timings = {} if timings is None else timings
    features = FeatureConfig(kind=features) if isinstance(features, str) else features
    return _with_extractor(item, mesh, resolve_features(features), lambda stage: _timed(timings, stage, report),
                           appearance)


def _with_extractor(item: MatchInput, mesh: Mesh, extractor, timed, appearance: Mesh | None) -> MatchInput:
    shown = None
    if extractor.backbone is not None:
        source = appearance if appearance is not None else mesh
        shown = replace(source, vertices=item.prepared.transform.apply(source.vertices))
    features = extractor.features(item.basis, item.prepared.mesh.vertices, item.prepared.mesh.faces, shown, timed)
    return replace(item, features=features, used=extractor.used)


# The fit for untextured shapes (`auto` taken as HKS/WKS): the paper's k = 10 with Ren et al.'s
# orientation term, which tells a map from its mirror image (intrinsic descriptors cannot: a body's
# left/right flip is as isometric as the truth). Chosen on the articulated validation bodies
# (benchmarks/bench_untextured.py --seed 100, benchmarks/RESULTS.md). Textured pairs keep the
# paper's energy; so does `execute` (contact_transfer.py), where the term lost task keypoints.
UNTEXTURED_FIT: dict[str, float] = {"k": 10, "orientation": 1e-4}


def untextured_fit(fmap: FmapConfig) -> FmapConfig:
    return fmap.model_copy(update=UNTEXTURED_FIT)


def fit_for(fmap: FmapConfig, used: FeaturesUsed, partial: bool = False) -> FmapConfig:
    """`eigenvalues: auto` resolved for the features: each mesh's eigenvalues over its own largest go
    with the paper's per-vertex features, the sum with per-channel ones; on validation each pair was the
    better for its features (learned, unit rows: 0.856 vs 0.813 with the sum; HKS/WKS: 0.784 vs 0.769
    with the max; benchmarks/bench_feature_scale.py). A partial fit keeps the sum: a part's spectrum is
    stretched against the whole's (lambda_N,i ~ lambda_M,2i for half a shape), which scaling each to
    its own largest would hide; partial matching was measured with the sum only."""
    if fmap.eigenvalues != "auto":
        return fmap
    return fmap.model_copy(update={"eigenvalues": "max" if used.fmap_norm == "vertex" and not partial else "sum"})


def for_appearance(config: MatchConfig, meshes: list[Mesh], keep_fit: bool = False) -> tuple[MatchConfig, str | None]:
    """(config, warning): `auto` features for what the meshes carry (auto_for_appearance) and, when
    that took HKS/WKS, the untextured fit, unless the caller fixed the fit (`keep_fit`: `match
    --orientation W` given, 0 included) or partial matching may run (its solver has no orientation term)."""
    features, warning = auto_for_appearance(config.features, meshes)
    if warning is None:
        return config, None
    update: dict = {"features": features}
    if not keep_fit and config.partial.mode == "off":
        update["fmap"] = untextured_fit(config.fmap)
    return config.model_copy(update=update), warning


def match_meshes(
    source: Mesh,
    target: Mesh,
    config: MatchConfig | None = None,
    report: Callable[[str], None] | None = None,
    keep_fit: bool = False,
) -> MatchResult:
    """Dense correspondence between two input meshes, returned on their own vertices. `keep_fit`:
    the config's fit even where `auto` meets an untextured mesh (for_appearance)."""
    config, warning = for_appearance(config or MatchConfig(), [source, target], keep_fit)
    timings: dict[str, float] = {}
    src = prepare_input(source, config, timings, report)
    tgt = prepare_input(target, config, timings, report)
    result = match_inputs(src, tgt, config, timings, report)
    if warning:
        result.features = result.features.model_copy(update={"warnings": [*result.features.warnings, warning],
                                                             "auto_untextured": True})
    return result


def match_inputs(
    src: MatchInput,
    tgt: MatchInput,
    config: MatchConfig,
    timings: dict[str, float] | None = None,
    report: Callable[[str], None] | None = None,
) -> MatchResult:
    """Functional map, point maps and lifting for two prepared meshes."""
    return match_inputs_at_sizes(src, tgt, config, [config.zoomout], timings, report)[config.zoomout]


def match_inputs_at_sizes(
    src: MatchInput,
    tgt: MatchInput,
    config: MatchConfig,
    sizes,
    timings: dict[str, float] | None = None,
    report: Callable[[str], None] | None = None,
) -> dict[int | None, MatchResult]:
    """`match_inputs` at several ZoomOut sizes (None: no ZoomOut): one fit, one ZoomOut run to the
    largest size; each result is the one `match_inputs` gives with `zoomout` set to its size."""
    timings = {} if timings is None else timings
    # measured only when it can change the solver: off (the default) needs no boundary scan per pair
    opened = (0.0, 0.0) if config.partial.mode == "off" else \
        (open_area_fraction(src.prepared.mesh), open_area_fraction(tgt.prepared.mesh))
    partial = decide(*opened, config.partial)
    asked = config.fmap
    config = config.model_copy(update={"fmap": fit_for(config.fmap, src.used, any(partial))})
    # BLAS single-threaded from the fit's set-up to the point maps: a multi-threaded product rounds
    # differently at each thread count, which moved a pen's keypoint to its other end (a nearly
    # symmetric fit has near-equal minima). One thread: the same map from the same inputs at any count.
    # The products are small at the default 2000 vertices (unremeshed inputs with --p2p argmax pay).
    with threadpool_limits(limits=1, user_api="blas"):
        results = _fit_and_point_maps(src, tgt, config, sizes, opened, partial, timings, report)
        # learned features alone, as the inputs carry them (a bench row's may differ from the config's):
        # HKS/WKS features and the learned + HKS/WKS mix (never validated with it) skip it
        if (not config.geometric_check or any(partial) or src.used.kind in GEOMETRIC_KINDS
                or src.used.geometric_weight > 0):
            return results
        return _geometric_check(src, tgt, config.model_copy(update={"fmap": asked}), sizes, opened, results,
                                timings, report)


def _geometric_check(src: MatchInput, tgt: MatchInput, config: MatchConfig, sizes, opened: tuple[float, float],
                     results: dict[int | None, MatchResult], timings: dict[str, float],
                     report: Callable[[str], None] | None) -> dict[int | None, MatchResult]:
    """Each size's learned map against the HKS/WKS map at that size (geometric_check.check); `config`
    carries the fit as asked, resolved here for HKS/WKS (fit_for) as `--features geometric` would."""
    n = config.features.descriptors_per_type
    with _timed(timings, "descriptors", report):
        alt = [replace(item, features=geometric_features(item.basis, "geometric", n),
                       used=FeaturesUsed(kind="geometric")) for item in (src, tgt)]
    fit = config.model_copy(update={"fmap": fit_for(config.fmap, alt[0].used)})
    other = _fit_and_point_maps(*alt, fit, sizes, opened, (False, False), timings, report)
    out = {}
    for size, mine in results.items():
        theirs = other[size]
        outcome = check((src.features, tgt.features), (alt[0].features, alt[1].features), tgt.basis.mass,
                        mine.remeshed_target_to_source, theirs.remeshed_target_to_source)
        kept = theirs if outcome.kept == "hks-wks" else mine
        out[size] = replace(kept, features=mine.features, check=outcome, timings=dict(timings))
    # debug: a bench logs one per pair; `match` says it in its summary and --json
    log.debug("geometric check: %s", ", ".join(f"ZoomOut {size}: kept the {r.check.kept} map" for size, r in out.items()))
    return out


def _fit_and_point_maps(src: MatchInput, tgt: MatchInput, config: MatchConfig, sizes, opened: tuple[float, float],
                        partial: tuple[bool, bool], timings: dict[str, float],
                        report: Callable[[str], None] | None) -> dict[int | None, MatchResult]:
    with _timed(timings, "fmap", report):
        if any(partial):
            result, vM, vN = fit_partial_map(src.basis, tgt.basis, src.features, tgt.features, config.fmap,
                                             config.partial, partial, _samples_for(src, config), _samples_for(tgt, config))
        else:
            result = fit_functional_map(src.basis, tgt.basis, src.features, tgt.features, config.fmap,
                                        _samples_for(src, config), _samples_for(tgt, config),
                                        _orientation_for(src, tgt, config.fmap))
            vM, vN = np.ones(src.basis.evecs.shape[0]), np.ones(tgt.basis.evecs.shape[0])
    overlap = Overlap.of(partial, opened, vM, vN, src.basis, tgt.basis)
    out = {}
    with _timed(timings, "p2p", report):
        zoomed = [s for s in sizes if s]
        if any(partial):
            maps = partial_zoomout_sizes(result.C, src.basis, tgt.basis, vM, vN, zoomed) if zoomed else {}
        else:
            maps = zoomout_sizes(result.C, src.basis, tgt.basis, zoomed) if zoomed else {}
        for size in sizes:
            C = maps[size] if size else result.C
            if any(partial):
                t2s, s2t = masked_point_maps(C, src.basis, tgt.basis, vM, vN)
            else:
                t2s, s2t = point_maps(C, src.basis, tgt.basis, config.p2p)
            out[size] = (C, t2s, s2t, lift_map(t2s, src.prepared, tgt.prepared), lift_map(s2t, tgt.prepared, src.prepared))
    timings["total"] = sum(timings.get(s, 0.0) for s in STAGES)
    return {size: MatchResult(target_to_source, source_to_target, t2s, s2t, C, result, src.prepared, tgt.prepared,
                              src.used, dict(timings), overlap, config.fmap)
            for size, (C, t2s, s2t, target_to_source, source_to_target) in out.items()}


def _orientation_for(src: MatchInput, tgt: MatchInput, config: FmapConfig) -> tuple[np.ndarray, np.ndarray] | None:
    """Both meshes' orientation operators in the fit's basis, when the orientation term is on."""
    if config.orientation <= 0:
        return None
    from demo2robot.geometry.gradients import tangent_gradients

    def ops(item: MatchInput) -> np.ndarray:
        mesh = item.prepared.mesh
        if mesh.faces is None or not len(mesh.faces):
            from demo2robot.errors import InputError
            raise InputError(mesh.name or None, "the orientation term needs a triangle mesh (this one has no faces)")
        return orientation_operators(item.basis.truncate(min(config.k, item.basis.k)),
                                     tangent_gradients(mesh.vertices, mesh.faces), item.features)
    return ops(src), ops(tgt)


def _samples_for(item: MatchInput, config: MatchConfig) -> np.ndarray:
    """The input's entropy samples if they were drawn for this config's count, else fresh ones."""
    want = config.fmap.entropy_samples
    n = item.prepared.mesh.n_vertices
    if want is None or len(item.entropy_samples) == min(want, n):
        return item.entropy_samples
    return entropy_samples_of(item.prepared.mesh.vertices, config.fmap)


def lift_map(to_from_remeshed: np.ndarray, from_mesh: PreparedMesh, to_mesh: PreparedMesh) -> np.ndarray:
    """A map between remeshes (to -> from) as a map between the input meshes' vertices."""
    return from_mesh.input_vertex[to_from_remeshed[to_mesh.from_input]]


def point_maps(C: np.ndarray, source: SpectralBasis, target: SpectralBasis, method: P2PMethod) -> tuple[np.ndarray, np.ndarray]:
    """(target -> source, source -> target) on the remeshed vertices.

    A Hungarian assignment is one-to-one in one direction only, so the reverse map of the
    Pi-based methods is Pi's column-wise arg-max.
    """
    t2s = extract_p2p(C, source, target, method)
    s2t = pi_argmax(C, source, target, axis=0) if method in ("argmax", "hungarian") else spectral_nn_reverse(C, source, target)
    return t2s, s2t
