"""Friction cones (linearised to m faces) and the wrench-space force-closure test."""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError


def tangent_basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1)
    return t1, np.cross(n, t1)


def cone_edges(inward: np.ndarray, mu: float, faces: int = 8) -> np.ndarray:
    """(faces, 3) unit edge forces of the pyramid inscribed in the friction cone about `inward`."""
    t1, t2 = tangent_basis(inward)
    ang = 2 * np.pi * np.arange(faces) / faces
    e = inward[None] + mu * (np.cos(ang)[:, None] * t1 + np.sin(ang)[:, None] * t2)
    return e / np.linalg.norm(e, axis=1, keepdims=True)


def inside_cone(direction: np.ndarray, inward: np.ndarray, mu: float, faces: int = 8) -> bool:
    """Whether a force along `direction` lies in the linearised friction cone (all face planes)."""
    edges = cone_edges(inward, mu, faces)
    d = direction / np.linalg.norm(direction)
    for j in range(faces):
        normal = np.cross(edges[j], edges[(j + 1) % faces])  # points into the pyramid (edges run counter-clockwise)
        if d @ normal < -1e-12:
            return False
    return d @ inward > 0


def contact_wrenches(point: np.ndarray, inward: np.ndarray, mu: float, faces: int, torsion: float,
                     centre: np.ndarray, length: float) -> np.ndarray:
    """Unit-force wrenches [f, (p - c) x f / length] of the cone edges, plus +-torsional moments
    (soft-finger contact: `torsion` is the torsional friction radius in m)."""
    f = cone_edges(inward, mu, faces)
    tau = np.cross(point - centre, f) / length
    w = np.hstack([f, tau])
    if torsion > 0:
        spin = np.hstack([np.zeros((2, 3)), np.outer([1.0, -1.0], inward) * mu * torsion / length])
        w = np.vstack([w, spin])
    return w


def force_closure_quality(wrenches: np.ndarray) -> float:
    """Ferrari-Canny epsilon: radius of the largest origin-centred ball in the convex hull of the
    wrenches; <= 0 when the origin is not strictly inside (no force closure)."""
    try:
        hull = ConvexHull(wrenches)
    except QhullError:
        return 0.0  # degenerate (flat) wrench set: cannot resist every disturbance
    # facets: n . x + offset <= 0 inside; the distance of the origin to a facet is -offset
    return float(np.min(-hull.equations[:, -1]))
