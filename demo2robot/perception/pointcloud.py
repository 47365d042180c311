"""Depth images to points: back-projection with the recording's pinhole intrinsics."""

from __future__ import annotations

import numpy as np

from demo2robot.io.recording import Intrinsics


def backproject(depth: np.ndarray, intr: Intrinsics, mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(P, 3) camera-frame points of the valid pixels (in `mask`, depth > 0) and their (P,) flat pixel indices."""
    valid = depth > 0
    if mask is not None:
        valid &= mask
    idx = np.flatnonzero(valid)
    v, u = np.divmod(idx, depth.shape[1])
    z = depth.reshape(-1)[idx].astype(np.float64)
    pts = np.column_stack([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z])
    return pts, idx


def point_image(depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """(H, W, 3) camera-frame point per pixel (z = 0 where there is no depth)."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    z = depth.astype(np.float64)
    return np.stack([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z], axis=-1)


def project(points: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Pixel (u, v) and depth of camera-frame points."""
    z = points[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.column_stack([intr.fx * points[:, 0] / z + intr.cx, intr.fy * points[:, 1] / z + intr.cy])
    return uv, z
