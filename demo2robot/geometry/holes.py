"""Closing the open bottom of a fused object: a tabletop object is never seen from below, so its TSDF
surface ends in a rim above the table. The rim is extended straight down to the table top (a skirt:
what is hidden under the visible outline is taken to be solid, as it is for an object resting there)
and capped there; small holes get a fan. The surface is then closed for ray casting (antipodal grasps)
and spectra. A fan across a high rim instead would leave a lying carrot a sheet with no thickness."""

from __future__ import annotations

import numpy as np

from demo2robot.geometry.mesh import Mesh


def boundary_edges(faces: np.ndarray) -> np.ndarray:
    """(b, 2) the edges used by one face only, each directed as in its face."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    _, inverse, counts = np.unique(np.sort(e, axis=1), axis=0, return_inverse=True, return_counts=True)
    return e[counts[inverse.reshape(-1)] == 1]


def holes(faces: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """(boundary_edges, the hole 0..h-1 of each): a hole is a connected set of boundary edges, so a
    fused scan's jagged rim that touches itself stays one hole, where ordered loops would break it."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    rim = boundary_edges(faces)
    if not len(rim):
        return rim, np.zeros(0, np.int64)
    graph = sp.coo_matrix((np.ones(len(rim)), (rim[:, 0], rim[:, 1])), shape=(n_vertices, n_vertices))
    _, label = connected_components(graph, directed=False)
    return rim, np.unique(label[rim[:, 0]], return_inverse=True)[1].reshape(-1)


def boundary_loops(faces: np.ndarray, pinched: bool = False) -> list[np.ndarray]:
    """Closed loops of edges used by one face only, as vertex index sequences in face order.

    `pinched`: a rim may touch itself at a vertex (a fused scan's jagged rim does: two boundary edges
    leave it). Every edge is then walked once, and where a walk comes back to a vertex on its path the
    cycle since then is cut off as a loop of its own: a hole beside the rim that shares one vertex
    with it stays a hole, not a detour of the rim. Without it each vertex starts one edge and a walk
    that runs into a vertex seen before is dropped (5 of 12 banana scans so kept their open underside)."""
    leaving: dict[int, list[int]] = {}
    for a, b in boundary_edges(faces):
        leaving.setdefault(int(a), []).append(int(b))
    if not pinched:
        return _first_edge_loops({v: out[0] for v, out in leaving.items()})
    loops = []
    for start in list(leaving):
        while leaving[start]:
            path, where, v = [start], {start: 0}, start
            while leaving.get(v):
                v = leaving[v].pop()
                if v in where:  # back on the path: the cycle since then is closed
                    i = where[v]
                    cycle = path[i:]
                    for u in cycle[1:]:
                        del where[u]
                    del path[i + 1:]
                    if len(cycle) >= 3:
                        loops.append(np.array(cycle))
                else:
                    where[v] = len(path)
                    path.append(v)
            # what is left of the path never closed (a non-manifold chain): it stays open
    return loops


def _first_edge_loops(nxt: dict[int, int]) -> list[np.ndarray]:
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


def close_bottom(mesh: Mesh, up: np.ndarray, floor: float | None = None, max_height: float = 0.025,
                 small: int = 8, pinched: bool = False, facing: float | None = None) -> Mesh:
    """Skirt and cap every boundary loop that lies wholly within `max_height` of the floor (the table
    top's height along `up`; default the mesh's lowest point), fan-fill every small hole (<= `small`
    edges). A rim that rises higher (petals, a bulging kettle seen from above) is left open: walls
    hung from it would invent large surfaces that the matcher would then take for real. `pinched`:
    rims that touch themselves are closed too (boundary_loops). `facing`: only a hole that faces the
    floor is skirted, its loop's vector area (in face order: towards `up` for an open bottom) at least
    this cosine from `up`; a fixed camera's one-sided scan is open towards the camera's far side, and
    walls hung from that rim would run through the object."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    h = mesh.vertices @ up
    floor = float(h.min()) if floor is None else float(floor)
    verts, faces = [mesh.vertices], [mesh.faces]
    colors = [mesh.vertex_colors] if mesh.vertex_colors is not None else None
    n = mesh.n_vertices

    def orient(tri_idx: np.ndarray, outward: np.ndarray) -> np.ndarray:
        allv = np.concatenate(verts)
        tri = allv[tri_idx]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]).sum(axis=0)
        return tri_idx if normal @ outward > 0 else tri_idx[:, [1, 0, 2]]

    for loop in boundary_loops(mesh.faces, pinched):
        a, b = loop, np.roll(loop, -1)
        centre = mesh.vertices[loop].mean(axis=0)
        if len(loop) <= small:
            verts.append(centre[None])
            if colors is not None:
                colors.append(mesh.vertex_colors[loop].mean(axis=0, keepdims=True))
            fan = np.column_stack([b, a, np.full(len(loop), n)])  # boundary edges run a->b in their face: reverse
            faces.append(fan)
            n += 1
            continue
        if h[loop].max() - floor > max_height:
            continue
        if facing is not None:
            rim = mesh.vertices[loop]
            area = 0.5 * np.cross(rim, np.roll(rim, -1, axis=0)).sum(axis=0)
            if area @ up < facing * np.linalg.norm(area):
                continue
        # skirt: each rim vertex dropped onto the floor, quads between, a fan cap on the floor
        drop = mesh.vertices[loop] - (h[loop] - floor)[:, None] * up
        base = n + np.arange(len(loop))
        verts.append(drop)
        if colors is not None:
            colors.append(mesh.vertex_colors[loop])
        n += len(loop)
        a2, b2 = base, np.roll(base, -1)
        skirt = np.concatenate([np.column_stack([b, a, a2]), np.column_stack([b, a2, b2])])
        faces.append(skirt)  # continues the surface's own orientation across the rim edges
        cap_centre = drop.mean(axis=0)
        verts.append(cap_centre[None])
        if colors is not None:
            colors.append(mesh.vertex_colors[loop].mean(axis=0, keepdims=True))
        cap = np.column_stack([b2, a2, np.full(len(loop), n)])
        faces.append(orient(cap, -up))
        n += 1
    if len(verts) == 1:
        return mesh
    return Mesh(np.concatenate(verts), np.concatenate(faces),
                np.concatenate(colors).astype(np.float32) if colors is not None else None, name=mesh.name)


def open_area_fraction(mesh: Mesh) -> float:
    """Area of the holes over the surface's own area plus theirs: 0 for a closed surface, about 1/3
    for one side of a round object seen from one view. A hole (`holes`) has the norm of its vector
    area 1/2 sum a x b over its edges, which needs no ordering and in which an edge walked there and
    back cancels."""
    from demo2robot.geometry.mesh import face_areas

    rim, hole = holes(mesh.faces, mesh.n_vertices)
    if not len(rim):
        return 0.0
    vector = np.zeros((hole.max() + 1, 3))
    np.add.at(vector, hole, 0.5 * np.cross(mesh.vertices[rim[:, 0]], mesh.vertices[rim[:, 1]]))
    open_area = float(np.linalg.norm(vector, axis=1).sum())
    return open_area / (float(face_areas(mesh.vertices, mesh.faces).sum()) + open_area)
