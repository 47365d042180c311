"""Feature values at sub-pixel image points from a low-resolution feature map.

`bilinear` interpolates the map; `jbu` is joint-bilateral upsampling (Kopf et al. 2007) guided
by the render: each point averages the nearby feature cells weighted by distance and by how
close the cell's mean colour is to the point's own colour, so features stop at colour edges
(the role FeatUp plays in the paper). Both are evaluated only at the points asked for, never on
the full-resolution grid.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from demo2robot.features.config import Upsampler

JBU_RADIUS = 2  # cells each side: a 4x4 neighbourhood
JBU_SIGMA_SPACE = 1.0  # cells
JBU_SIGMA_RANGE = 0.15  # in the Lab units of backbones.imageops.to_lab


def sample_bilinear(maps: np.ndarray, px: np.ndarray, image_size: int) -> np.ndarray:
    """maps (C, h, w) covering an image_size^2 image; px (Q, 2) pixel coords -> (Q, C)."""
    grid = torch.from_numpy(((px + 0.5) / image_size * 2 - 1).astype(np.float32)).view(1, 1, -1, 2)
    out = F.grid_sample(torch.from_numpy(maps)[None], grid, mode="bilinear", padding_mode="border", align_corners=False)
    return out[0, :, 0].T.numpy()


def sample_jbu(maps: np.ndarray, px: np.ndarray, guide: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Joint-bilateral sample: guide (H, W, 3) Lab render, mask (H, W) object pixels."""
    C, h, w = maps.shape
    H = guide.shape[0]
    stride = H / h
    g = torch.from_numpy(guide).permute(2, 0, 1)[None]
    m = torch.from_numpy(mask.astype(np.float32))[None, None]
    # each cell's mean colour over its object pixels, and how much of it is object
    cell_colour = F.adaptive_avg_pool2d(g * m, (h, w)) / F.adaptive_avg_pool2d(m, (h, w)).clamp_min(1e-6)
    cell_fill = F.adaptive_avg_pool2d(m, (h, w))[0, 0].numpy()
    cell_colour = cell_colour[0].permute(1, 2, 0).numpy()
    gc = (px + 0.5) / stride - 0.5  # point in cell coordinates (x, y)
    base = np.floor(gc).astype(int)
    offs = np.arange(-JBU_RADIUS + 1, JBU_RADIUS + 1)
    ox, oy = np.meshgrid(offs, offs)
    cx = np.clip(base[:, :1] + ox.ravel()[None], 0, w - 1)  # (Q, K)
    cy = np.clip(base[:, 1:] + oy.ravel()[None], 0, h - 1)
    d_space = (cx - gc[:, :1]) ** 2 + (cy - gc[:, 1:]) ** 2
    pix = np.clip(np.rint(px).astype(int), 0, H - 1)
    own = guide[pix[:, 1], pix[:, 0]]  # (Q, 3)
    d_range = ((cell_colour[cy, cx] - own[:, None]) ** 2).sum(-1)
    wgt = np.exp(-d_space / (2 * JBU_SIGMA_SPACE**2) - d_range / (2 * JBU_SIGMA_RANGE**2)) * cell_fill[cy, cx]
    wgt /= np.maximum(wgt.sum(1, keepdims=True), 1e-12)
    flat = maps.reshape(C, -1).T  # (h*w, C)
    return np.einsum("qk,qkc->qc", wgt, flat[cy * w + cx]).astype(np.float32)


__all__ = ["Upsampler", "sample_bilinear", "sample_jbu"]
