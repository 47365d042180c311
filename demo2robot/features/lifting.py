"""From per-view feature maps to per-vertex features: the paper's f_multiview.

Each vertex is projected into every view; where it passes the depth test its feature is sampled
there (bilinear or joint-bilateral), the samples are averaged over the views that see it, and a
vertex no view sees gets the zero vector.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.features.backbones.base import FeatureMaps
from demo2robot.features.backbones.imageops import to_lab
from demo2robot.features.render import View, visible
from demo2robot.features.upsample import Upsampler, sample_bilinear, sample_jbu

DEPTH_TOLERANCE = 0.02  # x bounding radius: remeshed vertices sit up to ~1% off the rendered surface


@dataclass(frozen=True)
class Lifted:
    features: np.ndarray  # (n, C) float32
    views_seen: np.ndarray  # (n,) number of views that see each vertex


def lift_features(views: list[View], maps: FeatureMaps, points: np.ndarray, upsample: Upsampler = "bilinear") -> Lifted:
    radius = float(np.linalg.norm(points - (points.min(0) + points.max(0)) / 2, axis=1).max())
    tol = DEPTH_TOLERANCE * radius
    n, C = len(points), maps.maps.shape[1]
    total = np.zeros((n, C), np.float64)
    count = np.zeros(n, np.int64)
    guides = to_lab(np.stack([v.image for v in views])) if upsample == "jbu" else None
    for i, view in enumerate(views):
        px, seen = visible(view, points, tol)
        if not seen.any():
            continue
        if upsample == "jbu":
            vals = sample_jbu(maps.maps[i], px[seen], guides[i], view.mask)
        elif upsample == "bilinear":
            vals = sample_bilinear(maps.maps[i], px[seen], view.camera.size)
        else:
            raise ValueError(f"unknown upsampler '{upsample}'")
        total[seen] += vals
        count[seen] += 1
    feats = np.where(count[:, None] > 0, total / np.maximum(count, 1)[:, None], 0.0)
    return Lifted(feats.astype(np.float32), count)
