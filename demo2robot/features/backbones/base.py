"""The backbone interface: rendered views in, one low-resolution feature map per view out.

A backbone sees only RGB images and the object mask (the renderer's, or a segmentation's) and
returns features on its own grid (`stride` pixels per cell); upsampling and sampling at vertex
projections happen in features/upsample.py, the same for every backbone.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np


@dataclass(frozen=True)
class FeatureMaps:
    maps: np.ndarray  # (V, C, h, w) float32
    stride: float  # image pixels per feature cell (image size / h)


class Backbone(Protocol):
    name: str  # recorded in checkpoints and in `match --json`
    dim: int

    def __call__(self, images: np.ndarray, masks: np.ndarray) -> FeatureMaps:
        """images: (V, H, W, 3) float32 in [0, 1]; masks: (V, H, W) bool."""
        ...


OFFLINE_DEFAULT = "colour"
DINOV2_SIZES = ("small", "base", "large")


def backbone_names() -> tuple[str, ...]:
    return ("colour", "randconv", *(f"dinov2-{s}" for s in DINOV2_SIZES))


def make_backbone(name: str, weights: str | Path | None = None) -> Backbone:
    """'colour' (offline default), 'randconv', or 'dinov2-{small,base,large}' (local weights)."""
    if name == "colour":
        from demo2robot.features.backbones.colour import ColourTexture

        return ColourTexture()
    if name == "randconv":
        from demo2robot.features.backbones.randconv import RandomConv

        return RandomConv()
    if name.startswith("dinov2"):
        from demo2robot.features.backbones.dinov2 import Dinov2

        size = name.partition("-")[2] or "base"
        if size not in DINOV2_SIZES:
            raise ValueError(f"unknown DINOv2 size '{size}' (expected one of {', '.join(DINOV2_SIZES)})")
        return Dinov2(size, weights)
    raise ValueError(f"unknown backbone '{name}' (expected one of {', '.join(backbone_names())})")
