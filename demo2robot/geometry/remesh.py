"""Merging close vertices and isotropic remeshing to a vertex budget, through pymeshlab.

Appendix "Remeshing": pymeshlab's isotropic explicit remeshing, with the target edge length
grown until the vertex count falls below the desired number.
"""

from __future__ import annotations

import math

import numpy as np

from demo2robot.geometry.mesh import Mesh, clean, face_areas

GROWTH = 1.05  # edge-length step between attempts: ~10% fewer vertices each time
MAX_ATTEMPTS = 40
ACCEPT = 0.9  # a first probe within 10% under the budget is kept


def _meshset(vertices: np.ndarray, faces: np.ndarray):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=np.asarray(vertices, np.float64), face_matrix=np.asarray(faces, np.int32)))
    return ms


def _arrays(ms) -> tuple[np.ndarray, np.ndarray]:
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), np.float64), np.asarray(m.face_matrix(), np.int64)


def merge_close_vertices(vertices: np.ndarray, faces: np.ndarray, fraction: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Weld vertices closer than `fraction` of the bounding-box diagonal (MeshLab's filter)."""
    import pymeshlab

    ms = _meshset(vertices, faces)
    ms.meshing_merge_close_vertices(threshold=pymeshlab.PercentageValue(100.0 * fraction))
    ms.meshing_remove_duplicate_faces()
    ms.meshing_remove_null_faces()
    ms.meshing_remove_unreferenced_vertices()
    return _arrays(ms)


def isotropic_remesh(vertices: np.ndarray, faces: np.ndarray, edge_length: float, iterations: int = 10) -> tuple[np.ndarray, np.ndarray]:
    import pymeshlab

    ms = _meshset(vertices, faces)
    # No crease preservation and a surface-distance check scaled to the edge length: with the
    # defaults (30 degree creases, 1% of the box) collapses stall on faceted or thin parts
    # (legs, stems) long before a 500-vertex budget is reached.
    ms.meshing_isotropic_explicit_remeshing(
        targetlen=pymeshlab.PureValue(edge_length), iterations=iterations, featuredeg=180.0,
        checksurfdist=True, maxsurfdist=pymeshlab.PureValue(edge_length),
    )
    return _arrays(ms)


def expected_edge_length(area: float, n_vertices: int) -> float:
    """Edge length of an equilateral mesh with `n_vertices` covering `area` (V ~ F/2)."""
    return math.sqrt(2.0 * area / (math.sqrt(3.0) * max(n_vertices, 1)))


def remesh_to_budget(mesh: Mesh, target_vertices: int, iterations: int = 10) -> Mesh:
    """Largest remeshing found whose vertex count is at most `target_vertices`.

    One probe at the equilateral estimate; unless it already lands within 10% under the
    budget, it rescales the edge length (count ~ 1/length^2) to just under the budget's
    length, and from there the length grows by GROWTH until the count drops below the
    target, as the paper's appendix does.
    """
    area = float(face_areas(mesh.vertices, mesh.faces).sum())
    length = expected_edge_length(area, target_vertices)
    v, f = isotropic_remesh(mesh.vertices, mesh.faces, length, iterations)
    probe = clean(Mesh(v, f, name=mesh.name))
    if ACCEPT * target_vertices <= probe.n_vertices <= target_vertices:
        return probe  # the estimate already landed just under budget: each attempt costs ~0.6 s at 10k input vertices
    length *= 0.97 * math.sqrt(len(v) / target_vertices)
    for _ in range(MAX_ATTEMPTS):
        v, f = isotropic_remesh(mesh.vertices, mesh.faces, length, iterations)
        candidate = clean(Mesh(v, f, name=mesh.name))
        if candidate.n_vertices <= target_vertices:
            return candidate
        length *= GROWTH
    raise RuntimeError(f"remeshing did not reach {target_vertices} vertices in {MAX_ATTEMPTS} attempts")
