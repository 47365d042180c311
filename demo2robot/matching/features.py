"""Per-vertex features for the functional map. Geometric descriptors now; learned ones plug in here."""

from __future__ import annotations

from typing import Literal

import numpy as np

from demo2robot.geometry.descriptors import area_normalise, hks, wks
from demo2robot.geometry.spectral import SpectralBasis

FeatureKind = Literal["hks", "wks", "geometric"]
FEATURE_KINDS: tuple[str, ...] = ("hks", "wks", "geometric")


def geometric_features(basis: SpectralBasis, kind: FeatureKind = "geometric", n_per_type: int = 16) -> np.ndarray:
    """HKS, WKS, or both ('geometric'), each column unit-norm under the surface measure."""
    parts = []
    if kind in ("hks", "geometric"):
        parts.append(hks(basis, n_per_type))
    if kind in ("wks", "geometric"):
        parts.append(wks(basis, n_per_type))
    if not parts:
        raise ValueError(f"unknown feature kind '{kind}' (expected one of {', '.join(FEATURE_KINDS)})")
    return area_normalise(np.concatenate(parts, axis=1), basis.mass)
