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
                    seed: int = 0) -> Plane | None:
    """The dominant plane of the frame (the table top), refined by least squares on its inliers."""
    import open3d as o3d
    sub = np.zeros_like(depth, dtype=bool)
    sub[::stride, ::stride] = True
    pts, _ = backproject(depth, intr, sub)
    if len(pts) < 200:
        return None
    o3d.utility.random.seed(seed)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    (a, b, c, d), inliers = pcd.segment_plane(threshold, 3, 200)
    if len(inliers) < 0.15 * len(pts):
        return None
    q = pts[np.asarray(inliers)]
    centre = q.mean(axis=0)
    n = np.linalg.svd(q - centre, full_matrices=False)[2][-1]
    d = -float(n @ centre)
    if d < 0:
        n, d = -n, -d
    return Plane(n, d)


def above_table(depth: np.ndarray, intr: Intrinsics, plane: Plane, min_height: float = 0.004,
                max_height: float = 0.45, max_depth: float = 1.5) -> np.ndarray:
    """Pixels of things standing on the table: between min and max height above it, within range."""
    pts = point_image(depth, intr)
    h = pts @ plane.normal + plane.d
    return (depth > 0) & (depth < max_depth) & (h > min_height) & (h < max_height)
