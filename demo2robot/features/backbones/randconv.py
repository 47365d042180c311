"""Offline backbone 2: a fixed, randomly initialised three-layer CNN on the Lab render.

Random convolutional features are the classic weight-free baseline for texture description:
seeded He-initialised filters, ReLU, the three layers' outputs pooled onto one stride-4 grid.
No training and no download; compared against the colour statistics in the benchmark.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from demo2robot.features.backbones.base import FeatureMaps
from demo2robot.features.backbones.imageops import masked_pool, to_lab

WIDTHS = (32, 64, 64)
STRIDE = 4
SEED = 1234


class RandomConv:
    name = "randconv"
    dim = sum(WIDTHS)

    def __init__(self) -> None:
        g = torch.Generator().manual_seed(SEED)
        self.weights = []
        c_in = 4  # Lab + mask
        for w in WIDTHS:
            self.weights.append(torch.randn(w, c_in, 3, 3, generator=g) * np.sqrt(2.0 / (9 * c_in)))
            c_in = w

    def __call__(self, images: np.ndarray, masks: np.ndarray) -> FeatureMaps:
        lab = torch.from_numpy(to_lab(images)).permute(0, 3, 1, 2)
        m = torch.from_numpy(masks.astype(np.float32))[:, None]
        x = torch.cat([lab * m, m], 1)
        outs = []
        with torch.no_grad():
            for i, w in enumerate(self.weights):
                x = F.relu(F.conv2d(x, w, padding=1, stride=1 if i == 0 else 2))
                x = x / (x.mean(dim=(1, 2, 3), keepdim=True) + 1e-6)  # keep each layer's scale comparable
                outs.append(x)
            grid = (images.shape[1] // STRIDE, images.shape[2] // STRIDE)
            mask_grid = F.interpolate(m, size=grid, mode="area")
            pooled = [masked_pool(outs[0], m, STRIDE)] + [F.interpolate(o, size=grid, mode="bilinear", align_corners=False) for o in outs[1:]]
            feats = torch.cat(pooled, 1) * (mask_grid > 0)
        return FeatureMaps(feats.numpy().astype(np.float32), float(STRIDE))
