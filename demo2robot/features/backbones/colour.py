"""Offline backbone 1: multi-scale colour and texture statistics of the render (no weights at all).

Per pixel and per scale (Gaussian sigma as a fraction of the image size): the mean Lab colour
around it, the local contrast of lightness and of chroma, and the lightness gradient magnitude,
each computed over the object's pixels only. Coarse scales say which part of the object a
pixel is on (a banana's dark tip, a mug's contrasting handle); fine ones carry texture.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from demo2robot.features.backbones.base import FeatureMaps
from demo2robot.features.backbones.imageops import masked_blur, masked_pool, to_lab

SCALES = (0.006, 0.012, 0.025, 0.05)  # sigma / image size: 2.3, 4.6, 9.6, 19 px at 384
STRIDE = 4
WORK = 2  # statistics computed at half resolution: 8x less work, same stride-4 output


class ColourTexture:
    name = "colour"
    dim = 6 * len(SCALES)

    def __call__(self, images: np.ndarray, masks: np.ndarray) -> FeatureMaps:
        lab = torch.from_numpy(to_lab(images)).permute(0, 3, 1, 2)  # (V, 3, H, W)
        m = torch.from_numpy(masks.astype(np.float32))[:, None]
        lab, m = masked_pool(lab, m, WORK), F.avg_pool2d(m, WORK)
        size = lab.shape[2]
        chans = []
        with torch.no_grad():
            for s in SCALES:
                sigma = s * size
                mean = masked_blur(lab, m, sigma)
                sq = masked_blur(lab**2, m, sigma)
                var = (sq - mean**2).clamp_min(0)
                gy, gx = torch.gradient(mean[:, :1], dim=(2, 3))
                chans += [mean, var[:, :1].sqrt(), (var[:, 1:].sum(1, keepdim=True)).sqrt(),
                          sigma * torch.sqrt(gx**2 + gy**2)]
            feats = masked_pool(torch.cat(chans, 1), m, STRIDE // WORK)
        return FeatureMaps(feats.numpy().astype(np.float32), float(STRIDE))
