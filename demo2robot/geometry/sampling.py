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
