"""Geodesic distances by the heat method (potpourri3d), cached by content hash."""

from __future__ import annotations

import numpy as np

from demo2robot.cache import cached_arrays, content_key


def heat_solver(vertices: np.ndarray, faces: np.ndarray | None):
    import potpourri3d as pp3d

    if faces is None or len(faces) == 0:
        return pp3d.PointCloudHeatSolver(np.asarray(vertices, np.float64))
    return pp3d.MeshHeatMethodDistanceSolver(np.asarray(vertices, np.float64), np.asarray(faces, np.int64))


def geodesic_from(vertices: np.ndarray, faces: np.ndarray | None, sources: np.ndarray) -> np.ndarray:
    """(len(sources), n) distances from each source vertex to every vertex."""
    solver = heat_solver(vertices, faces)
    sources = np.atleast_1d(np.asarray(sources, np.int64))
    return np.stack([solver.compute_distance(int(s)) for s in sources])


def geodesic_matrix(vertices: np.ndarray, faces: np.ndarray | None) -> np.ndarray:
    """All-pairs geodesic distances (n, n), symmetrised (the heat method is not exactly symmetric)."""
    faces_arr = np.zeros((0, 3), np.int64) if faces is None else np.asarray(faces, np.int64)
    key = content_key(np.asarray(vertices, np.float64), faces_arr)

    def compute() -> dict[str, np.ndarray]:
        d = geodesic_from(vertices, faces, np.arange(len(vertices)))
        return {"distances": (0.5 * (d + d.T)).astype(np.float32)}

    return cached_arrays("geodesic", key, compute)["distances"]
