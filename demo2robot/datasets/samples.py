"""Deformed sample shapes with known correspondence, made from nothing but numpy and trimesh.

A "blob creature": an icosphere pushed out into an ellipsoid body with Gaussian bumps (head,
tail, limbs), bent and coloured by its parametric coordinates. Every instance is a function of
the same sphere directions, so two instances correspond where their directions agree, whatever
their resolution. No bump placement is mirror-symmetric, so intrinsic descriptors can tell the
parts apart.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from demo2robot.geometry.mesh import Mesh

# Bump centres (unit directions) and base widths: head, tail, two front and one back limb, a crest.
_BUMPS = np.array([
    [1.0, 0.0, 0.25],
    [-1.0, 0.1, 0.1],
    [0.45, 0.55, -0.7],
    [0.4, -0.6, -0.7],
    [-0.5, 0.5, -0.7],
    [-0.1, -0.2, 1.0],
])
_BUMPS = _BUMPS / np.linalg.norm(_BUMPS, axis=1, keepdims=True)
_BASE_AMPLITUDE = np.array([1.0, 1.3, 1.4, 0.6, 1.0, 0.4])
_BASE_WIDTH = np.array([0.4, 0.16, 0.2, 0.2, 0.2, 0.3])


@dataclass(frozen=True)
class SampleShape:
    mesh: Mesh
    directions: np.ndarray  # (n, 3) sphere direction each vertex was made from


def blob_creature(seed: int, subdivisions: int = 4, rotate: bool = True) -> SampleShape:
    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    d = np.asarray(sphere.vertices, np.float64)
    faces = np.asarray(sphere.faces, np.int64)
    radii = np.array([1.3, 0.7, 0.6]) * rng.uniform(0.85, 1.15, 3)
    amplitude = _BASE_AMPLITUDE * rng.uniform(0.85, 1.15, len(_BUMPS))
    width = _BASE_WIDTH * rng.uniform(0.85, 1.2, len(_BUMPS))
    cos = d @ _BUMPS.T  # (n, bumps)
    bumps = (amplitude * np.exp(-(1.0 - cos) / width**2)).sum(axis=1)
    p = d * radii * (1.0 + bumps)[:, None]
    bend = rng.uniform(-0.15, 0.15)
    p[:, 2] += bend * p[:, 0] ** 2  # bend the body along its length
    twist = rng.uniform(-0.2, 0.2)
    ang = twist * p[:, 0]
    y, z = p[:, 1].copy(), p[:, 2].copy()
    p[:, 1], p[:, 2] = np.cos(ang) * y - np.sin(ang) * z, np.sin(ang) * y + np.cos(ang) * z
    if rotate:
        q = rng.normal(size=4)
        p = p @ trimesh.transformations.quaternion_matrix(q / np.linalg.norm(q))[:3, :3].T
    p = p * rng.uniform(0.5, 2.0) + rng.normal(size=3)
    return SampleShape(Mesh(p, faces, vertex_colors=_colours(d, rng), name=f"blob_{seed}"), d)


def _colours(d: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Stripes along the body and a darker head: texture cues placed by part, not by geometry."""
    base = rng.uniform(0.3, 0.8, 3)
    stripes = 0.5 + 0.5 * np.sin(8.0 * d[:, 0] + rng.uniform(0, 0.5))
    head = np.exp(-(1.0 - d @ _BUMPS[0]) / 0.1)
    c = base[None, :] * (0.6 + 0.4 * stripes[:, None])
    c = c * (1.0 - 0.7 * head[:, None])
    return np.clip(c, 0, 1).astype(np.float32)


def correspondence_by_direction(source: SampleShape, target: SampleShape) -> np.ndarray:
    """Ground-truth target -> source map: the source vertex with the nearest sphere direction."""
    from scipy.spatial import cKDTree

    return cKDTree(source.directions).query(target.directions)[1].astype(np.int64)
