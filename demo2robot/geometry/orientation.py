"""Faces wound one way over the surface, and outward where the surface is closed or nearly so.

The orientation-preserving term of the untextured fit (Ren et al. 2018) reads a map's turning order
on both meshes' faces, and the refiner's gradient features read the vertex normals. A target whose
faces point inward, or are wound half one way and half the other (meshes from other tools come so),
makes a right map look mirrored, and the term then prefers the real mirror image: on the articulated
validation bodies with every target wound inward, mean error 0.082 -> 0.333 (benchmarks/RESULTS.md).
So the matcher orients its working mesh.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from demo2robot.geometry.holes import holes
from demo2robot.geometry.mesh import Mesh, Texture, face_areas

# enclosed volume / area^1.5 under which a surface with holes has no clear inside (a sphere: 0.094);
# a closed surface goes by the sign alone (a thin closed plate has a tiny volume, but an inside)
FLAT = 0.01
# sum over holes of (hole length)^2, over area, above which a surface is too open to say which side is
# out: one hemisphere (one view's scan) 6.3; a sphere with a hole of a third of its radius 0.35
OPEN = 0.5


def enclosure(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, float]:
    """(signed volume, sum of squared hole lengths) of consistently wound faces. Each hole (a connected
    set of boundary edges) is capped by a fan to its own mean point, so the faces and caps close up
    and the volume is the one they enclose, whatever it is measured from."""
    if len(faces) == 0:
        return 0.0, 0.0
    tri = vertices[faces]
    volume = np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum()
    rim, of_edge = holes(faces, len(vertices))
    if not len(rim):
        return float(volume / 6.0), 0.0
    n_holes = int(of_edge.max()) + 1
    ends = np.r_[rim[:, 0], rim[:, 1]]
    count = np.bincount(np.r_[of_edge, of_edge], minlength=n_holes)
    apex = np.stack([np.bincount(np.r_[of_edge, of_edge], vertices[ends][:, d], n_holes) for d in range(3)], axis=1)
    apex = (apex / count[:, None])[of_edge]
    a, b = vertices[rim[:, 0]], vertices[rim[:, 1]]
    # the cap triangle (b, a, apex) runs each boundary edge back: it closes the surface there
    volume += np.einsum("ij,ij->i", b, np.cross(a, apex)).sum()
    length = np.bincount(of_edge, np.linalg.norm(a - b, axis=1), n_holes)
    return float(volume / 6.0), float((length ** 2).sum())


def face_flips(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F,) bool: the faces to reverse so that the two faces of every manifold edge traverse it in
    opposite directions. Per connected component (over manifold edges) the orientation of most of the
    area is kept; then a component that is closed or nearly so (`OPEN`) and encloses a volume
    (`FLAT`) is turned outward. An open scan keeps its side: which side is out is a guess there (a
    mug's inside and outside), and fused scans come wound outward. Left as they are: a non-orientable
    component, and faces cut off from the rest by non-manifold edges (a duplicated face)."""
    n = len(faces)
    if n == 0:
        return np.zeros(0, bool)
    a, b = faces.reshape(-1), faces[:, [1, 2, 0]].reshape(-1)  # each face's three half-edges
    face_of = np.repeat(np.arange(n), 3)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    order = np.lexsort((hi, lo))
    lo, hi, forward, face_of = lo[order], hi[order], (a < b)[order], face_of[order]
    starts = np.flatnonzero(np.r_[True, (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])])
    counts = np.diff(np.r_[starts, len(lo)])
    pair = starts[counts == 2]  # manifold edges: two half-edges on the undirected edge
    f, g = face_of[pair], face_of[pair + 1]
    disagree = forward[pair] == forward[pair + 1]  # the same direction: one of the two is wound wrong
    keep = f != g
    f, g, disagree = f[keep], g[keep], disagree[keep]
    n_comp, label = connected_components(sp.coo_matrix((np.ones(len(f)), (f, g)), shape=(n, n)), directed=False)
    # parity in one pass: a copy of each face per winding; agreeing neighbours join the same copies,
    # disagreeing ones the opposite copies, so a face's copy 0 lies with its root's copy 0 or copy 1
    src = np.r_[f, f + n]
    dst = np.r_[np.where(disagree, g + n, g), np.where(disagree, g, g + n)]
    _, side = connected_components(sp.coo_matrix((np.ones(len(src)), (src, dst)), shape=(2 * n, 2 * n)),
                                   directed=False)
    _, root = np.unique(label, return_index=True)
    flips = side[:n] != side[root[label]]
    flips &= side[:n] != side[n:]  # non-orientable: both copies meet, no winding to agree on
    area = face_areas(vertices, faces)
    total = np.bincount(label, area, n_comp)
    flipped = np.bincount(label, area * flips, n_comp)
    flips ^= (flipped > 0.5 * total)[label]
    oriented = np.where(flips[:, None], faces[:, [0, 2, 1]], faces)
    by_comp = np.argsort(label, kind="stable")
    bounds = np.r_[0, np.cumsum(np.bincount(label, minlength=n_comp))]
    for c in np.flatnonzero(np.bincount(label, minlength=n_comp) >= 4):  # a tetrahedron is the least closed
        members = by_comp[bounds[c]:bounds[c + 1]]
        volume, holes_sq = enclosure(vertices, oriented[members])
        if holes_sq > OPEN * total[c]:
            continue
        if volume < -(FLAT if holes_sq > 0 else 1e-9) * total[c] ** 1.5:
            flips[members] = ~flips[members]
    return flips


def orient_faces(mesh: Mesh) -> Mesh:
    """The mesh with `face_flips` applied (the faces' UV corners follow); the same object when no face
    needs reversing."""
    flips = face_flips(mesh.vertices, mesh.faces)
    if not flips.any():
        return mesh
    faces = mesh.faces.copy()
    faces[flips] = faces[flips][:, [0, 2, 1]]
    texture = mesh.texture
    if texture is not None:
        uv = texture.corner_uv.copy()
        uv[flips] = uv[flips][:, [0, 2, 1]]
        texture = Texture(texture.image, uv)
    return replace(mesh, faces=faces, texture=texture)
