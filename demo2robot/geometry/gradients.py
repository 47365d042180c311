"""Per-vertex tangent frames and tangent-plane gradient operators (what DiffusionNet's spatial
gradient features need).

At each vertex the gradient of a function is the least-squares fit of its differences along
the incident edges projected into the tangent plane: g_i = argmin_g sum_j (g . e_ij - (f_j - f_i))^2
+ eps |g|^2. That is linear in f, so it is stored as two sparse matrices (x and y components
in the vertex's own frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from demo2robot.cache import cached_arrays, content_key

REGULARISER = 1e-5  # relative to the mean squared edge length: keeps isolated 2x2 systems solvable


@dataclass(frozen=True)
class TangentGradients:
    grad_x: sp.csr_matrix  # (n, n)
    grad_y: sp.csr_matrix
    normals: np.ndarray  # (n, 3)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    vn = np.zeros_like(vertices)
    for c in range(3):
        np.add.at(vn, faces[:, c], fn)  # area-weighted
    norm = np.linalg.norm(vn, axis=1, keepdims=True)
    fallback = np.tile([0.0, 0.0, 1.0], (len(vertices), 1))
    return np.where(norm > 1e-20, vn / np.maximum(norm, 1e-30), fallback)


def tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning each tangent plane (any orientation: the features are rotation invariant)."""
    helper = np.where(np.abs(normals[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    b1 = np.cross(normals, helper)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    return b1, np.cross(normals, b1)


def tangent_gradients(vertices: np.ndarray, faces: np.ndarray) -> TangentGradients:
    key = content_key(np.asarray(vertices, np.float64), np.asarray(faces, np.int64), eps=REGULARISER)
    data = cached_arrays("gradients", key, lambda: _compute(vertices, faces))
    n = len(vertices)
    shape = (n, n)
    gx = sp.csr_matrix((data["x"], (data["rows"], data["cols"])), shape=shape)
    gy = sp.csr_matrix((data["y"], (data["rows"], data["cols"])), shape=shape)
    return TangentGradients(gx, gy, data["normals"])


def _compute(vertices: np.ndarray, faces: np.ndarray) -> dict[str, np.ndarray]:
    n = len(vertices)
    normals = vertex_normals(vertices, faces)
    b1, b2 = tangent_frames(normals)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = np.unique(np.concatenate([edges, edges[:, ::-1]]), axis=0)  # both directions, once each
    i, j = edges[:, 0], edges[:, 1]
    e = vertices[j] - vertices[i]
    e2 = np.column_stack([np.einsum("ed,ed->e", e, b1[i]), np.einsum("ed,ed->e", e, b2[i])])  # (E, 2)
    eps = REGULARISER * float(np.mean(np.einsum("ed,ed->e", e, e)))
    A = np.zeros((n, 2, 2))
    np.add.at(A, i, e2[:, :, None] * e2[:, None, :])
    A += eps * np.eye(2)
    coef = np.einsum("eab,eb->ea", np.linalg.inv(A)[i], e2)  # weight of (f_j - f_i) in g_i
    rows = np.concatenate([i, i])
    cols = np.concatenate([j, i])
    x = np.concatenate([coef[:, 0], -coef[:, 0]])
    y = np.concatenate([coef[:, 1], -coef[:, 1]])
    return {"rows": rows, "cols": cols, "x": x, "y": y, "normals": normals}
