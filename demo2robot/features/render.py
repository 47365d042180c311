"""Multiview colour renders of a mesh by CPU ray casting (open3d's Embree-backed RaycastingScene).

The paper's views: 3 lateral at 0 deg elevation (120 deg apart), 1 top, 1 bottom, with the camera
at about 2.2x the bounding radius, looking at the box centre. Each view keeps per-pixel depth,
face id and barycentric weights, so features computed on the image can be pulled back onto the
surface, and a depth test decides which vertices a view really sees. The test casts the ray
from the camera through each vertex and compares the first hit's depth with the vertex's own:
exact at any pixel size, where a depth-map lookup fails on oblique surfaces (one pixel there
spans more depth than any useful tolerance).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.surface import raycasting_scene

BACKGROUND = 1.0  # white, like the object renders foundation models are usually shown
AMBIENT = 0.35  # Lambert shading with a head light: ambient + (1 - ambient) |n . view|
UNCOLOURED = 0.7  # grey albedo for a mesh with no texture and no vertex colours


@dataclass(frozen=True)
class Camera:
    """Pinhole camera: x_cam = R (x_world - eye); pixel = f * (x, y) / z + c (y down)."""

    R: np.ndarray  # (3, 3) rows: right, down, forward
    eye: np.ndarray  # (3,)
    focal: float  # pixels
    size: int  # square image, pixels

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Q, 2) pixel coordinates (x right, y down; pixel centres at integers) and (Q,) depth along the axis."""
        cam = (points - self.eye) @ self.R.T
        z = cam[:, 2]
        c = (self.size - 1) / 2.0
        with np.errstate(divide="ignore", invalid="ignore"):
            px = np.column_stack([self.focal * cam[:, 0] / z + c, self.focal * cam[:, 1] / z + c])
        return px, z

    def rays(self) -> np.ndarray:
        """(size, size, 6) origin + unit direction per pixel."""
        c = (self.size - 1) / 2.0
        ys, xs = np.mgrid[0:self.size, 0:self.size].astype(np.float64)
        d_cam = np.stack([(xs - c) / self.focal, (ys - c) / self.focal, np.ones_like(xs)], axis=-1)
        d = d_cam @ self.R  # back to world
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        return np.concatenate([np.broadcast_to(self.eye, d.shape), d], axis=-1).astype(np.float32)


@dataclass(frozen=True)
class View:
    camera: Camera
    image: np.ndarray  # (H, W, 3) float32 in [0, 1], background BACKGROUND
    depth: np.ndarray  # (H, W) float32 along the optical axis, inf where the ray misses
    face_ids: np.ndarray  # (H, W) int64, -1 where the ray misses
    bary: np.ndarray  # (H, W, 3) float32 barycentric weights of the hit face's corners
    scene: object = field(repr=False, compare=False)  # the open3d RaycastingScene, for depth tests

    @property
    def mask(self) -> np.ndarray:
        return self.face_ids >= 0


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    forward = target - eye
    forward /= np.linalg.norm(forward)
    if abs(forward @ up) > 0.99:  # looking straight up or down: any perpendicular 'up' will do
        up = np.array([1.0, 0.0, 0.0]) if abs(forward[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return np.stack([right, down, forward])


def view_directions(n_views: int = 5) -> np.ndarray:
    """Unit vectors from the centre to each camera: n-2 lateral ones at 0 deg elevation, then top and bottom.

    Fewer than 3 views: lateral ones only.
    """
    lateral = n_views - 2 if n_views >= 3 else n_views
    az = 2 * np.pi * np.arange(lateral) / lateral
    dirs = [np.column_stack([np.cos(az), np.sin(az), np.zeros(lateral)])]
    if n_views >= 3:
        dirs.append(np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))
    return np.concatenate(dirs)


def cameras_for(vertices: np.ndarray, directions: np.ndarray, size: int = 384, distance: float = 2.2,
                fov_deg: float = 60.0) -> list[Camera]:
    """Cameras on `directions` around the bounding-box centre at `distance` x the bounding radius."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = (lo + hi) / 2
    radius = float(np.linalg.norm(vertices - centre, axis=1).max())
    focal = (size / 2) / np.tan(np.radians(fov_deg) / 2)
    cams = []
    for d in directions:
        eye = centre + distance * radius * d / np.linalg.norm(d)
        cams.append(Camera(look_at(eye, centre, np.array([0.0, 0.0, 1.0])), eye, focal, size))
    return cams


def render_views(mesh: Mesh, cameras: list[Camera]) -> list[View]:
    import open3d as o3d

    scene = raycasting_scene(mesh.vertices, mesh.faces)
    normals = np.cross(mesh.vertices[mesh.faces[:, 1]] - mesh.vertices[mesh.faces[:, 0]],
                       mesh.vertices[mesh.faces[:, 2]] - mesh.vertices[mesh.faces[:, 0]])
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-30)
    views = []
    for cam in cameras:
        rays = cam.rays()
        hit = scene.cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy()
        fid = hit["primitive_ids"].numpy().astype(np.int64)
        miss = ~np.isfinite(t)
        fid[miss] = -1
        uv = hit["primitive_uvs"].numpy()
        bary = np.stack([1.0 - uv[..., 0] - uv[..., 1], uv[..., 0], uv[..., 1]], axis=-1).astype(np.float32)
        dirs = rays[..., 3:]
        depth = np.where(miss, np.inf, t * (dirs @ cam.R[2].astype(np.float32))).astype(np.float32)
        image = np.full((cam.size, cam.size, 3), BACKGROUND, np.float32)
        m = ~miss
        albedo = mesh.sample_colors(fid[m], bary[m].astype(np.float64))
        if albedo is None:
            albedo = np.full((int(m.sum()), 3), UNCOLOURED, np.float32)
        shade = AMBIENT + (1 - AMBIENT) * np.abs(np.einsum("qd,qd->q", normals[fid[m]], dirs[m]))
        image[m] = np.clip(albedo * shade[:, None], 0, 1)
        views.append(View(cam, image, depth, fid, bary, scene))
    return views


def visible(view: View, points: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates of `points` in the view and whether each passes the depth test: it projects
    inside the image and no surface lies more than `tolerance` in front of it along its ray."""
    import open3d as o3d

    px, z = view.camera.project(points)
    size = view.camera.size
    inside = np.all(np.isfinite(px), axis=1) & (z > 0) & np.all((px >= 0) & (px <= size - 1), axis=1)
    offset = points - view.camera.eye
    dist = np.linalg.norm(offset, axis=1)
    rays = np.concatenate([np.broadcast_to(view.camera.eye, offset.shape), offset / np.maximum(dist, 1e-30)[:, None]], axis=1)
    t_hit = view.scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    return px, inside & (t_hit >= dist - tolerance)
