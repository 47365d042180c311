"""Where a dense map can be trusted for one keypoint, and how to move the keypoint with it.

A map may be right on most of a shape and wrong around the one point a robot needs (a pen whose grip
lands on its back end). Unsupervised measures of that, and one way of moving the keypoint:

- local distortion: geodesic distances between the keypoint and sample points, against the
  distances between their images. A map that keeps them is locally near-isometric there. With several
  candidate maps (feature sets) at hand, an alternative replaces the primary map for a keypoint only
  where it is less distorted and agrees with the primary map on most of the shape (`choose_map`,
  `map_agreement`): near-isometry is not semantics, and intrinsic HKS/WKS features cannot tell a
  shape from its symmetric twin (a shoe's heel from its toe), so such a map is as undistorted as
  the right one but disagrees with the learned map almost everywhere;
- descriptor rank: where two maps are different global solutions (a body of revolution turned about
  its axis, a mirror image), distortion and agreement cannot say which is right, but an intrinsic
  descriptor (HKS + WKS) at the keypoint's image can, where the keypoint lies at a place the
  descriptor singles out (an ornament's loop, not its equator) (`descriptor_rank`);
- patch transfer: the keypoint moves as the medoid of the target vertices whose pull-back lands
  within a radius of it (the preimage of a small patch), not as one vertex's image, which a single
  bad nearest-neighbour assignment would send astray.
"""

from __future__ import annotations

import numpy as np

from demo2robot.geometry.geodesic import geodesic_from


def local_distortion(source_vertices: np.ndarray, source_faces: np.ndarray, target_vertices: np.ndarray,
                     target_faces: np.ndarray, source_to_target: np.ndarray, keypoint: int, samples: int = 200,
                     seed: int = 0) -> float:
    """Mean |d_S(k, s_j) - d_T(T(k), T(s_j))| over random sample vertices s_j, over the mean d_S(k, s_j)
    (dimensionless; 0 for an isometry). All on the meshes the map was computed between."""
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(source_vertices), min(samples, len(source_vertices)), replace=False)
    d_source = _both_ways(source_vertices, source_faces, keypoint, idx)
    d_target = _both_ways(target_vertices, target_faces, int(source_to_target[keypoint]), source_to_target[idx])
    return float(np.abs(d_source - d_target).mean() / max(d_source.mean(), 1e-12))


def map_agreement(target_vertices: np.ndarray, primary: np.ndarray, other: np.ndarray, tolerance: float = 0.2) -> float:
    """Fraction of source vertices whose images under two source -> target maps lie within `tolerance`
    times the target's size of each other. Low: the maps are different global solutions (one of them
    a symmetric twin of the other), not the same one with local errors."""
    size = float(np.ptp(target_vertices, axis=0).max())
    d = np.linalg.norm(target_vertices[primary] - target_vertices[other], axis=1)
    return float(np.mean(d < tolerance * size))


def orientation_kept(source_vertices: np.ndarray, source_faces: np.ndarray, target_faces: np.ndarray,
                     target_to_source: np.ndarray) -> float:
    """Share of the images of target triangles on the source (weighted by image area) whose corners
    keep their turning order about the source's normals. About 1 for a direct map, about 0 for a
    mirror-image one: the left/right flip that intrinsic descriptors cannot see, since the mirror
    image of a map is as isometric as the map. Both meshes' faces must be consistently oriented the
    same way (both outward or both inward), or a right map reads as a mirror image."""
    from demo2robot.geometry.gradients import vertex_normals

    normals = vertex_normals(source_vertices, source_faces)
    a, b, c = (target_to_source[target_faces[:, i]] for i in range(3))
    image = np.cross(source_vertices[b] - source_vertices[a], source_vertices[c] - source_vertices[a])
    area = np.linalg.norm(image, axis=1)
    whole = (a != b) & (b != c) & (a != c) & (area > 0)  # triangles squashed to an edge or a point say nothing
    if not whole.any():
        return 0.5
    kept = np.einsum("ij,ij->i", image, normals[a] + normals[b] + normals[c]) > 0
    return float(area[whole & kept].sum() / area[whole].sum())


def choose_map(distortion: dict[str, float], switch_ratio: float = 1.0, agreement: dict[str, float] | None = None,
               min_agreement: float = 0.0, unstable: frozenset[str] | set[str] = frozenset(),
               rank: dict[str, float] | None = None, max_rank: float = 0.0, rank_ratio: float = 0.0,
               rank_any: bool = False, rank_veto: float = 0.0) -> str:
    """The first (primary) key of `distortion`, unless another one, agreeing with the primary on at least
    `min_agreement` of the shape, has a value below switch_ratio times the primary's (the lowest such).
    switch_ratio 1: the least distorted map outright; 0: never switch.

    `unstable`: maps whose keypoint moves between ZoomOut sizes (`vote_spread`). One never takes the
    keypoint from a stable primary; an unstable primary gives it to the least distorted stable
    alternative that agrees with it, whatever their distortions (a map that cannot settle on a place
    for the keypoint says little by its distortion there). With no such alternative the rule above
    applies to every agreeing map, unstable ones included. A non-finite distortion never wins.

    `rank` (`descriptor_rank` of each map's image of the keypoint): a stable alternative that the
    agreement gate shuts out takes the keypoint where its rank is at most `max_rank` and below
    `rank_ratio` times the primary's (the lowest such; max_rank 0, or a map without a rank: off; a NaN
    rank never wins, and a primary ranked 0 keeps the keypoint). This comes first: it is the one measure
    here that can tell two different global solutions apart. `rank_any`: any stable alternative may take
    it so, whether or not it agrees with the primary.

    `rank_veto` (0: off; it holds with max_rank 0 too): an alternative whose image ranks more than this
    times the primary's, and more than `max_rank`, is out of the distortion rules above, the unstable
    primary's hand-off included (with no other alternative left the primary keeps the keypoint). A NaN
    rank on either side vetoes nothing."""
    primary = next(iter(distortion))
    if switch_ratio <= 0:
        return primary
    ranked = rank is not None and all(k in rank for k in distortion)
    if ranked and max_rank > 0 and agreement is not None:
        alike = [k for k in distortion if k != primary and k not in unstable and np.isfinite(distortion[k])
                 and (rank_any or agreement[k] < min_agreement) and rank[k] <= max_rank
                 and rank[k] < rank_ratio * rank[primary]]
        if alike:
            return min(alike, key=rank.get)
    # a less distorted image that looks nothing like the keypoint to HKS + WKS is a local fit elsewhere
    vetoed = ({k for k in distortion if k != primary and rank[k] > max(rank_veto * rank[primary], max_rank)}
              if ranked and rank_veto > 0 else set())
    allowed = [k for k in distortion if k == primary or (k not in vetoed and (agreement is None
                                                                              or agreement[k] >= min_agreement))]
    stable = [k for k in allowed if k not in unstable and np.isfinite(distortion[k])]
    if primary in unstable:
        if stable:
            return min(stable, key=distortion.get)
    else:
        allowed = stable
    best = min(allowed, key=distortion.get)
    return best if distortion[best] < switch_ratio * distortion[primary] else primary


def vote_spread(target_vertices: np.ndarray, votes: np.ndarray) -> float:
    """How far the votes (target vertices) lie from their medoid at most, over the target's
    bounding-box diagonal (so at most 1): 0 when every vote is the same vertex."""
    points = target_vertices[np.asarray(votes)]
    size = float(np.linalg.norm(np.ptp(target_vertices, axis=0)))
    return float(np.linalg.norm(points - points[medoid(points)], axis=1).max()) / max(size, 1e-12)


def descriptor_rank(source_descriptors: np.ndarray, target_descriptors: np.ndarray, target_area: np.ndarray,
                    keypoint: int, image: int) -> float:
    """Share of the target's area whose descriptors lie nearer the source keypoint's than its image's do:
    0 when no target point looks more like the keypoint than its image. Vertex indices on the meshes the
    descriptors are of. NaN where the image's descriptor (or the keypoint's) is not finite."""
    d = np.linalg.norm(target_descriptors - source_descriptors[keypoint], axis=1)
    if not np.isfinite(d[image]):
        return float("nan")
    return float(target_area[d < d[image]].sum() / max(float(target_area.sum()), 1e-30))


def _both_ways(vertices: np.ndarray, faces: np.ndarray, a: int, b: np.ndarray) -> np.ndarray:
    """Geodesic distances a -> b[j], averaged with b[j] -> a: the heat method is not symmetric, and its
    one-way error is of the size of the differences between candidate maps."""
    unique, where = np.unique(b, return_inverse=True)
    D = geodesic_from(vertices, faces, np.concatenate([[a], unique]))  # one factorisation for all sources
    return 0.5 * (D[0, b] + D[1:, a][where])


def medoid(points: np.ndarray, at_most: int = 400, seed: int = 0) -> int:
    """Index of the point with the least summed distance to the others (a subsample for large sets)."""
    idx = np.arange(len(points))
    if len(idx) > at_most:
        idx = np.random.default_rng(seed).choice(idx, at_most, replace=False)
    P = points[idx]
    return int(idx[np.argmin(np.linalg.norm(P[:, None] - P[None], axis=2).sum(axis=1))])


def patch_transfer(source_vertices: np.ndarray, target_vertices: np.ndarray, target_to_source: np.ndarray,
                   source_to_target: np.ndarray, point: np.ndarray, vertex: int, radius: float) -> int:
    """Target vertex for the source keypoint (`point`, nearest source vertex `vertex`): the medoid of the
    target vertices mapped to within `radius` of it; the vertex's own image when none is."""
    near = np.flatnonzero(np.linalg.norm(source_vertices[target_to_source] - point, axis=1) < radius)
    if len(near) == 0:
        return int(source_to_target[vertex])
    return int(near[medoid(target_vertices[near])])
