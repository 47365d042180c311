"""Closest-point queries and ray casting on a triangle surface (open3d's BVH): lifting maps and colours, the
scenes that renders, grasp sampling and touch tests cast rays into."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SurfacePoints:
    """Points on a mesh given by face index and barycentric weights of the face's 3 corners."""

    face_ids: np.ndarray  # (Q,) int64
    bary: np.ndarray  # (Q, 3) float64, rows sum to 1
    points: np.ndarray  # (Q, 3) float64

    def nearest_corner(self, faces: np.ndarray) -> np.ndarray:
        """The face corner with the largest weight: the mesh vertex each point is closest to in its face."""
        return faces[self.face_ids, np.argmax(self.bary, axis=1)]


def raycasting_scene(vertices: np.ndarray, faces: np.ndarray):
    """open3d's RaycastingScene (a BVH) over one triangle mesh."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor(np.ascontiguousarray(vertices, dtype=np.float32)),
        o3d.core.Tensor(np.ascontiguousarray(faces, dtype=np.uint32)),
    )
    return scene


def ray_distances(scene, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Distance along each ray to the first face it meets (inf where it meets none)."""
    import open3d as o3d

    rays = np.hstack([origins, np.broadcast_to(directions, np.shape(origins))]).astype(np.float32)
    return scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(np.float64)


def closest_points(vertices: np.ndarray, faces: np.ndarray, queries: np.ndarray) -> SurfacePoints:
    import open3d as o3d

    scene = raycasting_scene(vertices, faces)
    result = scene.compute_closest_points(o3d.core.Tensor(np.ascontiguousarray(queries, dtype=np.float32)))
    face_ids = result["primitive_ids"].numpy().astype(np.int64)
    uv = result["primitive_uvs"].numpy().astype(np.float64)
    # open3d's (u, v) weight corners 1 and 2; corner 0 gets the rest.
    bary = np.clip(np.column_stack([1.0 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]]), 0.0, 1.0)
    bary /= bary.sum(axis=1, keepdims=True)
    points = np.einsum("qc,qcd->qd", bary, vertices[faces[face_ids]])
    return SurfacePoints(face_ids=face_ids, bary=bary, points=points)
