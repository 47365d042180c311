"""The paper's two training losses (section 4.3), as pure functions on tensors."""

from __future__ import annotations

import torch


def semantic_distance_loss(feature_dist: torch.Tensor, semantic_dist: torch.Tensor) -> torch.Tensor:
    """-cos between the vector of feature distances ||f(v_i) - f(v_j)|| and that of D_semantic(v_i, v_j)
    over the sampled pairs: minimal when feature distance is proportional to semantic distance."""
    num = (feature_dist * semantic_dist).sum()
    den = feature_dist.square().sum().sqrt() * semantic_dist.square().sum().sqrt()
    return -num / den.clamp_min(1e-12)


def pair_distances(fa: torch.Tensor, fb: torch.Tensor, ia: torch.Tensor, ib: torch.Tensor) -> torch.Tensor:
    """||fa[ia] - fb[ib]|| per sampled pair (a tiny epsilon keeps the gradient finite at 0)."""
    return ((fa[ia] - fb[ib]).square().sum(dim=1) + 1e-12).sqrt()


def preservation_loss(lifted: torch.Tensor, reconstructed: torch.Tensor, seen: torch.Tensor) -> torch.Tensor:
    """Mean over the vertices some view sees of ||f_multiview - W f_output|| / sqrt(C). The paper sums
    over vertices; the mean and the per-channel RMS keep one weight meaningful whatever the vertex
    count and backbone width (standardised features: 1 = no better than predicting the mean)."""
    err = (lifted - reconstructed).square().mean(dim=1).add(1e-12).sqrt()
    return err[seen].mean() if bool(seen.any()) else err.sum() * 0.0
