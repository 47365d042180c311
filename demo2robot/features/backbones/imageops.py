"""Small image operations the hand-made backbones share (torch, NCHW, mask-aware)."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F


def to_lab(images: np.ndarray) -> np.ndarray:
    """(V, H, W, 3) RGB in [0, 1] -> CIELab scaled to roughly [-1, 1] (L/50 - 1, a/100, b/100)."""
    from skimage.color import rgb2lab

    lab = rgb2lab(images.reshape(-1, images.shape[-2], 3)).reshape(images.shape).astype(np.float32)
    lab[..., 0] = lab[..., 0] / 50.0 - 1.0
    lab[..., 1:] /= 100.0
    return lab


def gaussian_blur(x: torch.Tensor, sigma: float) -> torch.Tensor:
    """Separable Gaussian blur of (N, C, H, W), zero padding (callers normalise by a blurred mask)."""
    radius = max(1, int(round(3 * sigma)))
    t = torch.arange(-radius, radius + 1, dtype=x.dtype)
    k = torch.exp(-0.5 * (t / sigma) ** 2)
    k = k / k.sum()
    c = x.shape[1]
    x = F.conv2d(x, k.view(1, 1, 1, -1).repeat(c, 1, 1, 1), padding=(0, radius), groups=c)
    return F.conv2d(x, k.view(1, 1, -1, 1).repeat(c, 1, 1, 1), padding=(radius, 0), groups=c)


def masked_blur(x: torch.Tensor, mask: torch.Tensor, sigma: float) -> torch.Tensor:
    """Normalised convolution: the blur of the object's pixels only, so the background never bleeds in."""
    num = gaussian_blur(x * mask, sigma)
    den = gaussian_blur(mask, sigma)
    return num / den.clamp_min(1e-6)


def masked_pool(x: torch.Tensor, mask: torch.Tensor, stride: int) -> torch.Tensor:
    """Average of the object's pixels in each stride x stride cell (zero for background-only cells)."""
    num = F.avg_pool2d(x * mask, stride)
    den = F.avg_pool2d(mask, stride)
    return num / den.clamp_min(1e-6)
