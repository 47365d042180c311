"""Depth from its own camera into the colour camera's pixels (what realsense2_camera's align does).

Each valid depth pixel's footprint (its two opposite corners at its depth) is projected into the
colour image and fills the colour pixels whose centres it covers; where footprints overlap the
nearest depth wins (z-buffer), so a near surface occludes what the colour camera cannot see behind it.
Lens distortion is not modelled: RealSense depth streams have none and the colour stream's is small.
"""

from __future__ import annotations

import numpy as np


def register_depth(depth: np.ndarray, K_depth: np.ndarray, K_color: np.ndarray, T_color_depth: np.ndarray,
                   color_size: tuple[int, int]) -> np.ndarray:
    """(H_c, W_c) float32 metres in the colour camera, 0 where no depth lands.

    depth: (H_d, W_d) metres, 0 (or non-finite) where invalid; T_color_depth: (4, 4), p_color = T p_depth;
    color_size: (width, height) of the colour image.
    """
    width, height = color_size
    out = np.full(height * width, np.inf)
    valid = np.isfinite(depth) & (depth > 0)
    v, u = np.nonzero(valid)
    if len(u) == 0:
        return np.zeros((height, width), np.float32)
    z = depth[v, u].astype(np.float64)
    R, t = np.asarray(T_color_depth, np.float64)[:3, :3], np.asarray(T_color_depth, np.float64)[:3, 3]
    fx_d, fy_d, cx_d, cy_d = K_depth[0, 0], K_depth[1, 1], K_depth[0, 2], K_depth[1, 2]
    fx_c, fy_c, cx_c, cy_c = K_color[0, 0], K_color[1, 1], K_color[0, 2], K_color[1, 2]

    def project(du: float, dv: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p = np.stack([(u + du - cx_d) / fx_d * z, (v + dv - cy_d) / fy_d * z, z])
        q = R @ p + t[:, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            return fx_c * q[0] / q[2] + cx_c, fy_c * q[1] / q[2] + cy_c, q[2]

    xa, ya, _ = project(-0.5, -0.5)
    xb, yb, _ = project(0.5, 0.5)
    xc, yc, zc = project(0.0, 0.0)
    ok = (zc > 0) & np.isfinite(xa + xb + xc + ya + yb + yc)
    xa, xb, xc, ya, yb, yc, zc = (a[ok] for a in (xa, xb, xc, ya, yb, yc, zc))
    # colour pixel c (centre at c) is covered when lo <= c < hi; a footprint smaller than a pixel
    # that covers no centre still lands on its nearest pixel, so downscaling leaves no holes
    x0, x1 = _covered(np.minimum(xa, xb), np.maximum(xa, xb), xc)
    y0, y1 = _covered(np.minimum(ya, yb), np.maximum(ya, yb), yc)
    span_x = int(min((x1 - x0).max(initial=0), 16)) + 1  # capped: a pathological footprint is not a loop
    span_y = int(min((y1 - y0).max(initial=0), 16)) + 1
    for dy in range(span_y):
        for dx in range(span_x):
            x, y = x0 + dx, y0 + dy
            sel = (x <= x1) & (y <= y1) & (x >= 0) & (x < width) & (y >= 0) & (y < height)
            np.minimum.at(out, y[sel] * width + x[sel], zc[sel])
    out[~np.isfinite(out)] = 0.0
    return out.reshape(height, width).astype(np.float32)


def _covered(lo: np.ndarray, hi: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    first = np.ceil(lo).astype(np.int64)
    last = np.ceil(hi).astype(np.int64) - 1
    empty = last < first
    nearest = np.floor(centre + 0.5).astype(np.int64)
    return np.where(empty, nearest, first), np.where(empty, nearest, last)
