"""Splitting a mesh into two closed pieces along its semantic parts (a banana's peel end from its body),
for a scene where a part tears off: faces wholly inside the parts go to the piece, the rest to the body,
and each cut is closed with a fan around its boundary loop so both stay watertight for CoACD."""

from __future__ import annotations

import numpy as np

from demo2robot.geometry.holes import boundary_loops


def split_closed(vertices: np.ndarray, faces: np.ndarray, inside: np.ndarray):
    """((body_v, body_f), (piece_v, piece_f)) for a per-face mask `inside` (the piece's faces)."""
    return _closed(vertices, faces[~inside]), _closed(vertices, faces[inside])


def _closed(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    used = np.unique(faces)
    remap = -np.ones(len(vertices), np.int64)
    remap[used] = np.arange(len(used))
    v, f = vertices[used].astype(float), remap[faces]
    caps = []
    for loop in boundary_loops(f):
        centre = len(v) + len(caps)
        caps.append(v[loop].mean(axis=0))
        # the boundary runs against the faces beside it: the fan (b -> a) keeps the orientation
        f = np.vstack([f, [[centre, b, a] for a, b in zip(loop, np.roll(loop, -1))]])
    return (np.vstack([v, caps]) if caps else v), f

