"""Convex parts of an object for the physics scene: CoACD's approximate convex decomposition of the
mesh (decimated first: the parts' hulls do not need the fine mesh), cached by content."""

from __future__ import annotations

import numpy as np

from demo2robot.cache import cached_arrays, content_key

DECIMATE_FACES = 2000
# concavity threshold 0.02 (of the bounding-box diagonal): on the six task targets the parts' surface
# lies at most 3 mm (95 %: 1.1 mm) outside the mesh, in 1-6 s per object; at 0.08 a curved banana is two
# hulls that fill its inner curve by up to 15 mm, so fingers meet air where the mesh has banana
COACD = dict(threshold=0.02, max_convex_hull=32, preprocess_resolution=30, resolution=1000,
             mcts_iterations=60, mcts_max_depth=2, seed=0)


def convex_parts(vertices: np.ndarray, faces: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    v, f = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
    data = cached_arrays("coacd", content_key(v, f, faces=DECIMATE_FACES, **COACD), lambda: _decompose(v, f))
    starts, fstarts = data["vertex_starts"], data["face_starts"]
    return [(data["vertices"][starts[k]:starts[k + 1]], data["faces"][fstarts[k]:fstarts[k + 1]])
            for k in range(len(starts) - 1)]


def _decompose(v: np.ndarray, f: np.ndarray) -> dict[str, np.ndarray]:
    import open3d as o3d  # before coacd: importing open3d after coacd fails (std::bad_cast)
    import coacd
    mesh = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(v), o3d.utility.Vector3iVector(f))
    if len(f) > DECIMATE_FACES:
        mesh = mesh.simplify_quadric_decimation(DECIMATE_FACES)
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.triangles)), **COACD)
    parts = [(np.asarray(pv, float), np.asarray(pf, np.int64)) for pv, pf in parts if len(pv) >= 4]
    return {"vertices": np.concatenate([p[0] for p in parts]), "faces": np.concatenate([p[1] for p in parts]),
            "vertex_starts": np.cumsum([0] + [len(p[0]) for p in parts]),
            "face_starts": np.cumsum([0] + [len(p[1]) for p in parts])}
