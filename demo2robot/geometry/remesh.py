"""Merging close vertices and isotropic remeshing to a vertex budget, through pymeshlab.

Appendix "Remeshing": pymeshlab's isotropic explicit remeshing, with the target edge length
grown until the vertex count falls below the desired number. With its surface-distance check on
(pymeshlab's default), one call costs 1-10 s on a fused scan and refuses most collapses there (the
count lands at 1.5-4x the equilateral estimate, whatever the distance limit), so the paper's 5 %
steps took 3-6 calls: 20-30 s per fused mesh. The matcher's fast search (`fast=True`) decimates big
inputs by quadric edge collapse first, remeshes without the check (0.3-0.6 s a call, counts close
to the estimate) with each next length aimed by a secant through the counts seen, and falls back
to the checked search where the result left part of the input behind (a thin part collapsed).
"""

from __future__ import annotations

import logging
import math

import numpy as np

from demo2robot.geometry.mesh import Mesh, clean, face_areas

log = logging.getLogger("demo2robot")

GROWTH = 1.05  # edge-length step between attempts: ~10% fewer vertices each time
MAX_ATTEMPTS = 40
ACCEPT = 0.9  # a first probe within 10% under the budget is kept
# fast search: inputs over DECIMATE_ABOVE x budget are decimated to that size first (quadric error
# collapses keep the shape: the fused shoe's input -> remesh p99 distance 3.08 -> 3.21 mm at 6000);
# each next length aims at AIM x budget, so the next call lands under it more often than not
DECIMATE_ABOVE = 3.0
AIM = 0.95
# an unchecked remesh that leaves an input vertex farther than this many edge lengths from its
# surface collapsed a thin part (the ornament's loop: 8.5 edges; other bundled scans 1.0-2.8)
THIN_PART_GAP = 4.0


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


def isotropic_remesh(vertices: np.ndarray, faces: np.ndarray, edge_length: float, iterations: int = 10,
                     check_surface: bool = True) -> tuple[np.ndarray, np.ndarray]:
    import pymeshlab

    ms = _meshset(vertices, faces)
    # No crease preservation and a surface-distance check scaled to the edge length: with the
    # defaults (30 degree creases, 1% of the box) collapses stall on faceted or thin parts
    # (legs, stems) long before a 500-vertex budget is reached.
    ms.meshing_isotropic_explicit_remeshing(
        targetlen=pymeshlab.PureValue(edge_length), iterations=iterations, featuredeg=180.0,
        checksurfdist=check_surface, maxsurfdist=pymeshlab.PureValue(edge_length),
    )
    return _arrays(ms)


def decimate(vertices: np.ndarray, faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Quadric edge-collapse decimation to about `n_vertices` (V ~ F/2), open boundaries kept."""
    ms = _meshset(vertices, faces)
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(2 * n_vertices), preservenormal=True,
                                                preserveboundary=True)
    return _arrays(ms)


def next_length(seen: list[tuple[float, int]], target: float) -> float:
    """Edge length expected to give `target` vertices from the (length, count) pairs seen so far:
    count ~ length^-p, p from the last two pairs (2 for an equilateral mesh; stalled collapses make it
    anything from 1 to 3); after a count over `target`, always longer than the last length tried."""
    (l1, c1) = seen[-1]
    p = 2.0
    if len(seen) > 1:
        (l0, c0) = seen[-2]
        if l0 != l1 and c0 != c1:
            p = float(np.clip(-math.log(c1 / c0) / math.log(l1 / l0), 1.0, 3.0))
    guess = l1 * (c1 / target) ** (1.0 / p)
    return max(guess, l1 * 1.01) if c1 > target else guess


def expected_edge_length(area: float, n_vertices: int) -> float:
    """Edge length of an equilateral mesh with `n_vertices` covering `area` (V ~ F/2)."""
    return math.sqrt(2.0 * area / (math.sqrt(3.0) * max(n_vertices, 1)))


def remesh_to_budget(mesh: Mesh, target_vertices: int, iterations: int = 10, fast: bool = False) -> Mesh:
    """Largest remeshing found whose vertex count is at most `target_vertices`.

    One probe at the equilateral estimate; unless it already lands within 10% under the
    budget, it rescales the edge length (count ~ 1/length^2) to just under the budget's
    length, and from there the length grows by GROWTH until the count drops below the
    target, as the paper's appendix does. `fast`: see the module's docstring.
    """
    if fast:
        source = mesh
        if mesh.n_vertices > DECIMATE_ABOVE * target_vertices:
            v, f = decimate(mesh.vertices, mesh.faces, int(DECIMATE_ABOVE * target_vertices))
            source = clean(Mesh(v, f, name=mesh.name))
        out, length = _search(mesh, source, target_vertices, iterations, check_surface=False, aimed=True)
        gap = surface_gap(mesh.vertices, out)
        if gap <= THIN_PART_GAP * length:
            return out
        log.info("remesh %s: the fast search left the input %.1f mm (%.1f edge lengths) off its surface; "
                 "the checked search instead", mesh.name or "a mesh", 1000 * gap, gap / length)
    return _search(mesh, mesh, target_vertices, iterations, check_surface=True)[0]


def surface_gap(points: np.ndarray, mesh: Mesh) -> float:
    """Largest distance from `points` to `mesh`'s surface."""
    from demo2robot.geometry.surface import closest_points

    return float(np.linalg.norm(closest_points(mesh.vertices, mesh.faces, points).points - points, axis=1).max())


def _search(mesh: Mesh, source: Mesh, target_vertices: int, iterations: int, check_surface: bool,
            aimed: bool = False) -> tuple[Mesh, float]:
    """(first remesh of `source` at most `target_vertices`, its edge length), lengths from `mesh`'s
    area on: grown by GROWTH (the paper's search) or `aimed` by next_length."""
    area = float(face_areas(mesh.vertices, mesh.faces).sum())
    length = expected_edge_length(area, target_vertices)

    def attempt(edge: float) -> tuple[Mesh, int]:
        v, f = isotropic_remesh(source.vertices, source.faces, edge, iterations, check_surface)
        return clean(Mesh(v, f, name=mesh.name)), len(v)

    probe, raw = attempt(length)
    if ACCEPT * target_vertices <= probe.n_vertices <= target_vertices:
        return probe, length  # the estimate already landed just under budget
    seen = [(length, probe.n_vertices)]
    if aimed:
        length = next_length(seen, AIM * target_vertices)
    else:
        length *= 0.97 * math.sqrt(raw / target_vertices)
    for _ in range(MAX_ATTEMPTS):
        candidate, _ = attempt(length)
        if candidate.n_vertices <= target_vertices:
            return candidate, length
        seen.append((length, candidate.n_vertices))
        length = next_length(seen, AIM * target_vertices) if aimed else length * GROWTH
    raise RuntimeError(f"remeshing did not reach {target_vertices} vertices in {MAX_ATTEMPTS} attempts")
