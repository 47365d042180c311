"""A simulated RGB-D camera: open3d ray casting of a triangle scene, Lambert shading, and a depth noise
model shaped like a structured-light / stereo sensor's (RealSense D4xx):

- depth error grows with distance squared: sigma(z) = SIGMA_0 + SIGMA_2 z^2 (about 1.2 mm at 0.45 m);
- holes where the surface is seen at a grazing angle (|cos| below GRAZING), and a few random drop-outs;
- depth quantised to millimetres (16UC1), registered to colour (one camera model for both).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demo2robot.io.recording import Intrinsics

SIGMA_0 = 0.0006
SIGMA_2 = 0.003
GRAZING = 0.18
DROPOUT = 0.004
MAX_RANGE = 3.0
LIGHT = np.array([0.3, -0.4, 1.0]) / np.linalg.norm([0.3, -0.4, 1.0])
AMBIENT = 0.4


@dataclass
class Surface:
    """One triangle mesh in world coordinates and how to colour it."""

    vertices: np.ndarray
    faces: np.ndarray
    vertex_colors: np.ndarray | None = None  # (N, 3) in [0, 1]
    color: np.ndarray | None = None  # flat colour
    pattern: str | None = None  # "table": procedural texture from the hit point
    name: str = ""
    # a planar image texture: (image (H, W) or (H, W, 3) in [0, 1], x0, y0, width, height) on z = const,
    # image row 0 at y0 + height (a board lying face up, seen the right way round from above)
    texture: tuple | None = None
    texture_frame: np.ndarray | None = None  # T_world_local: the texture lies on the local z = const plane


@dataclass
class Render:
    color: np.ndarray  # (H, W, 3) uint8
    depth_mm: np.ndarray  # (H, W) uint16, 0 = no depth
    surface_ids: np.ndarray = field(repr=False)  # (H, W) index into the surfaces, -1 for background


_LATTICE = np.random.default_rng(12345).random((4, 257, 257))


def _value_noise(x: np.ndarray, y: np.ndarray, octave: int, scale: float) -> np.ndarray:
    """Bilinear value noise on a random lattice: aperiodic over the table (no tiles to alias on)."""
    gx, gy = x / scale + 128.0, y / scale + 128.0
    ix, iy = np.clip(np.floor(gx).astype(int), 0, 255), np.clip(np.floor(gy).astype(int), 0, 255)
    fx, fy = gx - np.floor(gx), gy - np.floor(gy)
    L = _LATTICE[octave]
    top = L[ix, iy] * (1 - fx) + L[ix + 1, iy] * fx
    bottom = L[ix, iy + 1] * (1 - fx) + L[ix + 1, iy + 1] * fx
    return top * (1 - fy) + bottom * fy


def table_texture(points: np.ndarray) -> np.ndarray:
    """A grey-blue stone laminate: multi-scale aperiodic blotches, texture for colour odometry and
    feature matching (a tiled pattern would let them lock on the wrong tile), never skin-like."""
    x, y = points[:, 0], points[:, 1]
    g = 0.45 + sum(a * (_value_noise(x, y, o, s) - 0.5) for o, (a, s) in enumerate(
        [(0.35, 0.004), (0.3, 0.012), (0.25, 0.04), (0.2, 0.15)]))
    g = np.clip(g, 0.05, 0.95)
    return np.stack([g * 0.85, g * 0.9, g * 1.0], axis=1)


def cloth_texture(points: np.ndarray, base: np.ndarray) -> np.ndarray:
    """A plain cloth of colour `base`: a fine weave and faint blotches (dyed cloth is not uniform), little
    texture for odometry to hold on to, as on a real black table cloth."""
    x, y = points[:, 0], points[:, 1]
    g = 1.0 + 0.25 * (_value_noise(x, y, 0, 0.0015) - 0.5) + 0.2 * (_value_noise(x, y, 1, 0.05) - 0.5)
    return np.clip(np.asarray(base, float)[None] * g[:, None], 0, 1)


def render_rgbd(surfaces: list[Surface], intr: Intrinsics, T_world_camera: np.ndarray,
                rng: np.random.Generator | None = None, gains: np.ndarray | None = None,
                color_noise: float = 2.0) -> Render:
    """Colour and noisy depth of the scene seen from T_world_camera (OpenCV axes: x right, y down, z forward).

    `gains`: per-channel (R, G, B) factors on the linear colour before the sensor noise (white balance
    times exposure: a cool cast, dim light); `color_noise`: the sensor noise's sigma in 8-bit levels.
    """
    import open3d as o3d
    scene = o3d.t.geometry.RaycastingScene()
    for s in surfaces:
        scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray(s.vertices, np.float32)),
                            o3d.core.Tensor(np.ascontiguousarray(s.faces, np.uint32)))
    h, w = intr.height, intr.width
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    d_cam = np.stack([(xs - intr.cx) / intr.fx, (ys - intr.cy) / intr.fy, np.ones_like(xs)], axis=-1)
    R, eye = T_world_camera[:3, :3], T_world_camera[:3, 3]
    d_world = d_cam @ R.T
    rays = np.concatenate([np.broadcast_to(eye, d_world.shape), d_world], axis=-1).reshape(-1, 6)
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
    t = hit["t_hit"].numpy().astype(np.float64)  # along d_cam scaled rays: t is the optical-axis depth
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    prim = hit["primitive_ids"].numpy().astype(np.int64)
    uv = hit["primitive_uvs"].numpy().astype(np.float64)
    normals = hit["primitive_normals"].numpy().astype(np.float64)
    ok = np.isfinite(t) & (t < MAX_RANGE)
    gid = np.where(ok, gid, -1)
    points = rays[:, :3] + t[:, None] * rays[:, 3:]

    albedo = np.full((len(t), 3), 0.0)
    for k, s in enumerate(surfaces):
        sel = np.flatnonzero(gid == k)
        if not len(sel):
            continue
        if s.vertex_colors is not None:
            f = s.faces[prim[sel]]
            b = np.column_stack([1 - uv[sel, 0] - uv[sel, 1], uv[sel, 0], uv[sel, 1]])
            albedo[sel] = np.einsum("qc,qcd->qd", b, s.vertex_colors[f])
        elif s.pattern == "table":
            albedo[sel] = table_texture(points[sel])
        elif s.pattern == "cloth":
            albedo[sel] = cloth_texture(points[sel], s.color if s.color is not None else (0.1, 0.1, 0.1))
        elif s.texture is not None:
            img, x0, y0, tex_w, tex_h = s.texture
            local = points[sel] if s.texture_frame is None else \
                (points[sel] - s.texture_frame[:3, 3]) @ s.texture_frame[:3, :3]
            u = np.clip(((local[:, 0] - x0) / tex_w * img.shape[1]).astype(int), 0, img.shape[1] - 1)
            v = np.clip(((y0 + tex_h - local[:, 1]) / tex_h * img.shape[0]).astype(int), 0, img.shape[0] - 1)
            texel = img[v, u]
            albedo[sel] = texel[:, None] * np.ones(3) if texel.ndim == 1 else texel
        else:
            albedo[sel] = s.color if s.color is not None else 0.6
    view = rays[:, 3:] / np.linalg.norm(rays[:, 3:], axis=1, keepdims=True)
    n = normals * np.where(np.einsum("ij,ij->i", normals, view) > 0, -1.0, 1.0)[:, None]  # face the camera
    shade = AMBIENT + (1 - AMBIENT) * np.clip(n @ LIGHT, 0, 1)
    color = albedo * shade[:, None]
    color[gid < 0] = (0.3, 0.3, 0.32)  # the room behind the table
    if gains is not None:
        color = color * np.asarray(gains, float)[None]
    cos = np.abs(np.einsum("ij,ij->i", n, view))

    rng = rng or np.random.default_rng(0)
    z = np.where(ok, t, 0.0)
    noisy = z + rng.normal(size=z.shape) * (SIGMA_0 + SIGMA_2 * z ** 2)
    holes = (~ok) | (cos < GRAZING) | (rng.random(z.shape) < DROPOUT)
    depth_mm = np.where(holes, 0, np.round(noisy * 1000.0)).clip(0, 65535).astype(np.uint16)
    color8 = np.clip(255 * color + rng.normal(scale=color_noise, size=color.shape), 0, 255).astype(np.uint8)
    return Render(color8.reshape(h, w, 3), depth_mm.reshape(h, w), gid.reshape(h, w))
