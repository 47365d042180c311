"""Partial functional maps for a fixed camera's fused meshes: one side of the object, open where it
was not seen (after Rodola et al. 2017, "Partial functional correspondence", simplified).

A part matched with the full-shape solver goes wrong mostly in its point map: the part's points are
spread over the whole of the other shape. So, on each shape that is more complete than the other, a
mask v of the part the other shows is found from the map itself and every later step stays inside it:
  1. C from the constrained solver of fmap.py, as for full shapes;
  2. mask: where the other shape's points land (their nearest-neighbour images, weighted by area),
     heat-diffused for t = `smoothing` / lambda_10 and cut to the expected area: the part's own
     area (full-to-partial) or the smaller part's (partial-to-partial, whose overlap is unknown);
  3. ZoomOut and the final point maps match only into the masks; ZoomOut grows the two sides by
     eigenvalue band (a part's basis grows more slowly than the whole's).
Rodola et al. solve the mask from the descriptor term with a Mumford-Shah prior. Written that way
(a sigmoid of a 30-eigenfunction field, L-BFGS on ||C F(v) - G||^2 + an area prior, alternated with
C-steps on masked descriptors and mask-shaped row and column sums), on a one-view banana matched to
its own whole shape it found a mask of IoU 0.53 with the truth and AUC 0.47, below the full solver's
0.68; the coverage mask above gave 0.82 there (the true mask: 0.81). More alternations of masked
C-steps lowered it (0.72, 0.59): one round.

Which case applies is read from the meshes: open_area_fraction (holes over surface plus holes)
above `threshold` makes a shape partial (closed synthetic shapes: 0; one to three views of one
side: 0.22-0.44; the bundled fused scans: 0 to 0.37, so `auto` would change the bundled tasks).

PARTIAL_DEFAULT: off in MatchConfig and the recipes. On the validation split
(benchmarks/bench_partial.py, 6 categories x 6 ordered pairs) the partial steps gained 0.01 AUC
full-to-partial and lost 0.01-0.03 partial-to-partial; scored once on the test split they lost
0.015-0.022 full-to-partial. A mask made from the labels gained at most 0.045: the learned features
of a one-sided scan, far below the whole shape's on the same pairs (0.46-0.53 against 0.82), are the
larger loss (benchmarks/RESULTS.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from demo2robot.geometry.spectral import SpectralBasis
from demo2robot.matching.fmap import FmapConfig, FmapResult, fit_functional_map
from demo2robot.matching.pointwise import nearest_rows

Mode = Literal["auto", "off", "on"]


class PartialConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    mode: Mode = Field("auto", description="auto: partial where a mesh's open area says so; off: full shapes; on: always")
    threshold: float = Field(0.05, ge=0, le=1, description="open area fraction above which a mesh is partial")
    # 0.5: validation full-to-partial AUC 0.433 / 0.490 (1 / 3 views) vs 0.426 / 0.475 at 1, 0.407 / 0.459 at 2
    smoothing: float = Field(0.5, gt=0, description="heat time of the coverage mask, in units of 1 / lambda_10")


@dataclass(frozen=True)
class Overlap:
    """Which shapes were treated as parts, and the masks found (1 on a shape taken whole)."""

    source_partial: bool
    target_partial: bool
    source_open: float  # open area fractions that decided it
    target_open: float
    source_mask: np.ndarray  # (n_M,) 0/1 on the remeshed source
    target_mask: np.ndarray  # (n_N,)
    source_overlap: float = 1.0  # share of each shape's area inside its mask
    target_overlap: float = 1.0

    @staticmethod
    def of(partial: tuple[bool, bool], opened: tuple[float, float], vM: np.ndarray, vN: np.ndarray,
           source: SpectralBasis, target: SpectralBasis) -> "Overlap":
        def share(mask, mass):
            return float(mass @ (mask > 0.5) / mass.sum())
        return Overlap(*partial, *opened, vM, vN, share(vM, source.mass), share(vN, target.mass))

    @property
    def kind(self) -> str:
        if self.source_partial and self.target_partial:
            return "partial-to-partial"
        if self.source_partial or self.target_partial:
            return "full-to-partial"
        return "full"

    def summary(self) -> dict:
        """For --json: the case, the open areas that decided it, the masks' shares of area."""
        return {"kind": self.kind, "source_open_area": round(self.source_open, 4),
                "target_open_area": round(self.target_open, 4), "source_overlap": round(self.source_overlap, 4),
                "target_overlap": round(self.target_overlap, 4)}


def decide(source_open: float, target_open: float, config: PartialConfig) -> tuple[bool, bool]:
    """(source partial, target partial): a shape is partial when its open area is over threshold.

    auto takes the partial steps for full-to-partial only: on the validation split they lost to the
    full-shape solver partial-to-partial (AUC 0.364 vs 0.378 with one view each, 0.405 vs 0.438
    with three), so two parts are matched as whole shapes unless `on` forces it."""
    if config.mode == "off":
        return False, False
    s, t = source_open > config.threshold, target_open > config.threshold
    if config.mode == "on":  # forced: both when both are open, else the more open shape is the part
        return (s, t) if (s or t) else (source_open > target_open, source_open <= target_open)
    return (False, False) if (s and t) else (s, t)


def coverage_mask(basis: SpectralBasis, images: np.ndarray, weights: np.ndarray, area: float,
                  smoothing: float) -> np.ndarray:
    """0/1 mask of the shape: where points land (images, each with its area weight), heat-diffused
    and cut to the `area` of highest density."""
    A, lam = basis.mass, basis.evals
    density = np.bincount(images, weights=weights, minlength=len(A)) / A
    t = smoothing / lam[min(10, len(lam) - 1)]
    smooth = basis.evecs @ (np.exp(-t * lam) * (basis.evecs.T @ (A * density)))
    order = np.argsort(-smooth)
    keep = order[:int(np.searchsorted(np.cumsum(A[order]), area)) + 1]
    mask = np.zeros(len(A))
    mask[keep] = 1.0
    return mask


def fit_partial_map(source: SpectralBasis, target: SpectralBasis, f: np.ndarray, g: np.ndarray,
                    fmap: FmapConfig, config: PartialConfig, partial: tuple[bool, bool],
                    source_samples=None, target_samples=None) -> tuple[FmapResult, np.ndarray, np.ndarray]:
    """(the fit, source mask, target mask). A mask lives on the shape that is not a part of the other:
    the source's when the target is partial, the target's when the source is, both when both are."""
    src_partial, tgt_partial = partial
    result = fit_functional_map(source, target, f, g, fmap, source_samples, target_samples)
    vM, vN = np.ones(len(source.mass)), np.ones(len(target.mass))
    t2s, s2t = masked_point_maps(result.C, source, target, vM, vN)
    area_M, area_N = float(source.mass.sum()), float(target.mass.sum())
    both = src_partial and tgt_partial
    if tgt_partial:
        vM = coverage_mask(source, t2s, target.mass, min(area_M, area_N) if both else area_N, config.smoothing)
    if src_partial:
        vN = coverage_mask(target, s2t, source.mass, min(area_M, area_N) if both else area_M, config.smoothing)
    return result, vM, vN


def _inside(mask: np.ndarray) -> np.ndarray:
    """Vertices in the mask (above 1/2), or every vertex when it is empty."""
    return np.flatnonzero(mask > 0.5) if np.any(mask > 0.5) else np.arange(len(mask))


def masked_point_maps(C: np.ndarray, source: SpectralBasis, target: SpectralBasis, vM: np.ndarray,
                      vN: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(target -> source, source -> target), each matched only into the other side's mask."""
    kN, kM = C.shape
    inM, inN = _inside(vM), _inside(vN)
    t2s = inM[nearest_rows((source.evecs[:, :kM] @ C.T)[inM], target.evecs[:, :kN])]
    s2t = inN[nearest_rows((target.evecs[:, :kN] @ C)[inN], source.evecs[:, :kM])]
    return t2s, s2t


def band_sizes(source: SpectralBasis, target: SpectralBasis, step_k: int) -> tuple[int, int]:
    """(k_N, k_M) covering the same eigenvalue band: the sparser spectrum's step_k-th eigenvalue, and
    how many of each shape's eigenvalues lie at or under it."""
    top = max(source.evals[min(step_k, source.k) - 1], target.evals[min(step_k, target.k) - 1])
    kM = int(np.clip(np.searchsorted(source.evals, top, side="right"), 1, source.k))
    kN = int(np.clip(np.searchsorted(target.evals, top, side="right"), 1, target.k))
    return kN, kM


def partial_zoomout_sizes(C: np.ndarray, source: SpectralBasis, target: SpectralBasis, vM: np.ndarray,
                          vN: np.ndarray, sizes) -> dict[int, np.ndarray]:
    """ZoomOut within the masks: p2p into the source's mask, C = Phi_N[in]^+ Pi Phi_M from the
    target's masked rows only, both sides grown by eigenvalue band. Keyed like zoomout_sizes."""
    sizes = list(sizes)
    inN = _inside(vN)
    at: dict[int, np.ndarray] = {}
    step = min(C.shape)
    while True:
        for size in sizes:
            if size <= step and size not in at:
                at[size] = C
        if not sizes or step >= max(sizes) or step >= min(source.k, target.k):
            return {size: at.get(size, C) for size in sizes}
        t2s, _ = masked_point_maps(C, source, target, vM, vN)
        step += 1
        kN, kM = band_sizes(source, target, step)
        C = (target.evecs[inN, :kN] * target.mass[inN, None]).T @ source.evecs[t2s[inN], :kM]
