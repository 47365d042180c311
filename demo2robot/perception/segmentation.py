"""Table plane by RANSAC and the pixels of the objects on it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.io.recording import Intrinsics
from demo2robot.perception.pointcloud import backproject, point_image


@dataclass(frozen=True)
class Plane:
    """n . x + d = 0 in camera coordinates, n oriented towards the camera (d > 0)."""

    normal: np.ndarray
    d: float

    def height(self, points: np.ndarray) -> np.ndarray:
        return points @ self.normal + self.d


def fit_table_plane(depth: np.ndarray, intr: Intrinsics, threshold: float = 0.004, stride: int = 2,
                    iterations: int = 200, seed: int = 0) -> Plane | None:
    """The dominant plane of the frame (the table top), refined by least squares on its inliers.

    RANSAC in NumPy with a seeded generator: open3d's segment_plane is multithreaded and picked
    different inliers from run to run, which changed the fused meshes and, downstream, the matches."""
    sub = np.zeros_like(depth, dtype=bool)
    sub[::stride, ::stride] = True
    pts, _ = backproject(depth, intr, sub)
    if len(pts) < 200:
        return None
    inliers = _ransac_plane(pts, threshold, iterations, np.random.default_rng(seed))
    if inliers.sum() < 0.15 * len(pts):
        return None
    q = pts[inliers]
    centre = q.mean(axis=0)
    n = np.linalg.svd(q - centre, full_matrices=False)[2][-1]
    d = -float(n @ centre)
    if d < 0:
        n, d = -n, -d
    return Plane(n, d)


def _ransac_plane(pts: np.ndarray, threshold: float, iterations: int, rng: np.random.Generator,
                  scored: int = 4000) -> np.ndarray:
    """Inlier mask of the plane through three sampled points that keeps the most points within threshold
    (hypotheses scored on a random subset: the count's relative error is ~1/sqrt(scored))."""
    sample = pts[rng.choice(len(pts), min(scored, len(pts)), replace=False)]
    best, best_count = None, -1
    for _ in range(iterations):
        a, b, c = sample[rng.choice(len(sample), 3, replace=False)]
        n = np.cross(b - a, c - a)
        norm = np.linalg.norm(n)
        if norm < 1e-12:
            continue  # collinear sample
        n = n / norm
        count = int((np.abs((sample - a) @ n) < threshold).sum())
        if count > best_count:
            best, best_count = (a, n), count
    if best is None:
        return np.zeros(len(pts), bool)
    a, n = best
    return np.abs((pts - a) @ n) < threshold


def above_table(depth: np.ndarray, intr: Intrinsics, plane: Plane, min_height: float = 0.004,
                max_height: float = 0.45, max_depth: float = 1.5) -> np.ndarray:
    """Pixels of things standing on the table: between min and max height above it, within range."""
    pts = point_image(depth, intr)
    h = pts @ plane.normal + plane.d
    return (depth > 0) & (depth < max_depth) & (h > min_height) & (h < max_height)
