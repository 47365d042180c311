"""The geometric check: a second map fitted on HKS/WKS, kept where it explains both feature sets.

A learned map can land on a whole-shape flip of the truth (a cucumber end for end, a pear upside
down) on a category the refiner never saw: the learned features then prefer the flip, and nothing in
their own energy says otherwise. Intrinsic descriptors see the shape's own asymmetry, however
slight. So the check fits the same solver on HKS + WKS and keeps that map where it matches the HKS +
WKS descriptors strictly better than the learned map does, and the learned features less than
LEARNED_SLACK times as badly as the learned map itself (a map the learned features reject outright is not
taken). Chosen on the validation splits (benchmarks/bench_geometric_check.py, benchmarks/RESULTS.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# the learned features' residual under the HKS/WKS map, below this many times the learned map's;
# validation: 1.5 lost the held-out gain (0.886 vs 0.944), 2, 3 and 4 gave the same choices on the
# first held-out draw; on a second, fresh one (val-held-out-wide) 2 lost most of it (0.882, 4: 0.939)
LEARNED_SLACK = 4.0


def feature_residual(source: np.ndarray, target: np.ndarray, target_to_source: np.ndarray, mass: np.ndarray) -> float:
    """Area-weighted mean squared distance between each target vertex's features and its image's."""
    diff = source[target_to_source] - target
    return float(mass @ np.einsum("ij,ij->i", diff, diff) / mass.sum())


@dataclass(frozen=True)
class CheckOutcome:
    """Residuals of both feature sets under both maps, and which map was kept."""

    learned_under_learned: float
    learned_under_geometric: float
    geometric_under_learned: float
    geometric_under_geometric: float
    kept: str  # "features" (the configured features' map) or "hks-wks"

    def as_dict(self) -> dict:
        return {"kept": self.kept, "learned_residual": [self.learned_under_learned, self.learned_under_geometric],
                "geometric_residual": [self.geometric_under_learned, self.geometric_under_geometric]}


def check(learned: tuple[np.ndarray, np.ndarray], geometric: tuple[np.ndarray, np.ndarray], mass: np.ndarray,
          by_learned: np.ndarray, by_geometric: np.ndarray, slack: float = LEARNED_SLACK) -> CheckOutcome:
    """`learned`, `geometric`: (source, target) per-vertex features; `by_*`: the two maps (target ->
    source on the remeshed vertices); `mass`: the target's vertex areas."""
    ll, lg = (feature_residual(*learned, t2s, mass) for t2s in (by_learned, by_geometric))
    gl, gg = (feature_residual(*geometric, t2s, mass) for t2s in (by_learned, by_geometric))
    kept = "hks-wks" if gg < gl and lg < slack * ll else "features"
    return CheckOutcome(ll, lg, gl, gg, kept)
