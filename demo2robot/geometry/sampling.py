"""Spatially even vertex subsets."""

from __future__ import annotations

import numpy as np


def farthest_point_sampling(points: np.ndarray, count: int, start: int = 0) -> np.ndarray:
    """Indices of `count` points, each the farthest (Euclidean) from those already chosen."""
    n = len(points)
    if count >= n:
        return np.arange(n)
    points = np.ascontiguousarray(points, dtype=np.float64)
    chosen = np.empty(count, dtype=np.int64)
    chosen[0] = start
    diff = points - points[start]
    dist = np.einsum("ij,ij->i", diff, diff)  # squared distances: same arg-max, no sqrt
    for i in range(1, count):
        chosen[i] = int(np.argmax(dist))
        np.subtract(points, points[chosen[i]], out=diff)
        np.minimum(dist, np.einsum("ij,ij->i", diff, diff), out=dist)
    return chosen


def sample_surface(mesh, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Area-uniform random points on a triangle mesh: (count, 3) points and their face indices."""
    tri = mesh.vertices[mesh.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    faces = rng.choice(len(area), size=count, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    w = np.column_stack([1 - r1, r1 * (1 - r2), r1 * r2])
    return np.einsum("qc,qcd->qd", w, tri[faces]), faces
