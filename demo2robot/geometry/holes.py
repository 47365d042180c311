"""Closing the open bottom of a fused object: a tabletop object is never seen from below, so its TSDF
surface ends in a rim just above the table. Each boundary loop gets a fan around its centroid, facing
away from `up`, which makes the surface closed for ray casting (antipodal grasps) and spectra."""

from __future__ import annotations

import numpy as np

from demo2robot.geometry.mesh import Mesh


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Closed loops of edges used by one face only, as vertex index sequences in face order."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = e[counts[inverse.reshape(-1)] == 1]
    nxt: dict[int, int] = {}
    for a, b in boundary:
        nxt.setdefault(int(a), int(b))  # on a manifold boundary each vertex starts one edge
    loops, seen = [], set()
    for start in list(nxt):
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen and v in nxt:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        if v == start and len(loop) >= 3:
            loops.append(np.array(loop))
    return loops


def close_bottom(mesh: Mesh, up: np.ndarray, max_height: float = 0.02, small: int = 8) -> Mesh:
    """Fan-fill every boundary loop that comes within `max_height` (along `up`) of the mesh's lowest
    point (the rim; its centre sits at the rim's lowest height: a curved object's rim rises where it
    lifts off the table), and every small hole (at most `small` edges, at its own centroid)."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    h = mesh.vertices @ up
    floor = h.min()
    verts, faces = [mesh.vertices], [mesh.faces]
    colors = [mesh.vertex_colors] if mesh.vertex_colors is not None else None
    n = mesh.n_vertices
    for loop in boundary_loops(mesh.faces):
        tiny = len(loop) <= small
        if not tiny and h[loop].min() - floor > max_height:
            continue
        centre = mesh.vertices[loop].mean(axis=0)
        if not tiny:
            centre = centre - (centre @ up - h[loop].min()) * up  # at the rim's lowest height
        a, b = loop, np.roll(loop, -1)
        fan = np.column_stack([b, a, np.full(len(loop), n)])  # boundary edges run a->b in their face: reverse
        tri = np.concatenate([*verts, centre[None]])[fan]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0)
        if normal @ up > 0:
            fan = fan[:, [1, 0, 2]]
        verts.append(centre[None])
        faces.append(fan)
        if colors is not None:
            colors.append(mesh.vertex_colors[loop].mean(axis=0, keepdims=True))
        n += 1
    if len(verts) == 1:
        return mesh
    return Mesh(np.concatenate(verts), np.concatenate(faces),
                np.concatenate(colors).astype(np.float32) if colors is not None else None, name=mesh.name)
