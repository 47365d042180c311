"""Point-to-point maps from a functional map, and ZoomOut refinement (Melzi et al. 2019).

All maps here are target -> source: p2p[i] is the source vertex matched to target vertex i,
with C of shape (k_N, k_M) mapping source coefficients to target coefficients.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree

from demo2robot.geometry.spectral import SpectralBasis

P2PMethod = Literal["nn", "argmax", "hungarian"]
ROW_BLOCK = 2048  # rows of Pi held at once for the arg-max
KDTREE_MAX_DIM = 12  # above this a k-d tree visits most leaves; blocked brute force via GEMM wins


def nearest_rows(points: np.ndarray, queries: np.ndarray) -> np.ndarray:
    """Index of the nearest row of `points` for each row of `queries` (Euclidean)."""
    if points.shape[1] <= KDTREE_MAX_DIM:
        return cKDTree(points).query(queries, workers=-1)[1].astype(np.int64)
    # |q - p|^2 = |p|^2 - 2 q.p + const(q): one float32 matrix product per block of queries
    # (ties closer than float32 resolution are immaterial for a point map)
    p32, q32 = points.astype(np.float32), queries.astype(np.float32)
    half_sq = 0.5 * np.einsum("ij,ij->i", p32, p32)
    out = np.empty(len(queries), np.int64)
    for s in range(0, len(queries), ROW_BLOCK):
        scores = q32[s:s + ROW_BLOCK] @ p32.T
        scores -= half_sq[None, :]
        out[s:s + ROW_BLOCK] = np.argmax(scores, axis=1)
    return out


def spectral_nn(C: np.ndarray, source: SpectralBasis, target: SpectralBasis) -> np.ndarray:
    """Nearest neighbour of each target vertex's Phi_N row among the source's rows of Phi_M C^T."""
    kN, kM = C.shape
    embedded_source = source.evecs[:, :kM] @ C.T  # (n_M, k_N): source delta functions pushed to N
    return nearest_rows(embedded_source, target.evecs[:, :kN])


def spectral_nn_reverse(C: np.ndarray, source: SpectralBasis, target: SpectralBasis) -> np.ndarray:
    """Source -> target: nearest target row of Phi_N C for each source row of Phi_M."""
    kN, kM = C.shape
    embedded_target = target.evecs[:, :kN] @ C  # (n_N, k_M)
    return nearest_rows(embedded_target, source.evecs[:, :kM])


def pi_argmax(C: np.ndarray, source: SpectralBasis, target: SpectralBasis, axis: int = 1) -> np.ndarray:
    """Row-wise (axis=1: target -> source) or column-wise (axis=0) arg-max of Pi, in blocks."""
    kN, kM = C.shape
    left = target.evecs[:, :kN] @ C  # (n_N, k_M)
    right = (source.evecs[:, :kM] * source.mass[:, None]).T  # (k_M, n_M)
    if axis == 1:
        return np.concatenate([np.argmax(left[s:s + ROW_BLOCK] @ right, axis=1)
                               for s in range(0, left.shape[0], ROW_BLOCK)]).astype(np.int64)
    best = np.full(right.shape[1], -np.inf)
    arg = np.zeros(right.shape[1], dtype=np.int64)
    for s in range(0, left.shape[0], ROW_BLOCK):
        block = left[s:s + ROW_BLOCK] @ right
        i = np.argmax(block, axis=0)
        v = block[i, np.arange(block.shape[1])]
        better = v > best
        best[better], arg[better] = v[better], i[better] + s
    return arg


def pi_hungarian(C: np.ndarray, source: SpectralBasis, target: SpectralBasis) -> np.ndarray:
    """Maximum-weight assignment on Pi (dense: O(n^3) time, O(n_N n_M) memory).

    With n_N > n_M some targets are left unassigned by a one-to-one matching; they take their
    row's arg-max.
    """
    kN, kM = C.shape
    Pi = target.evecs[:, :kN] @ C @ (source.evecs[:, :kM] * source.mass[:, None]).T
    rows, cols = linear_sum_assignment(Pi, maximize=True)
    p2p = np.argmax(Pi, axis=1).astype(np.int64)
    p2p[rows] = cols
    return p2p


def extract_p2p(C: np.ndarray, source: SpectralBasis, target: SpectralBasis, method: P2PMethod = "nn") -> np.ndarray:
    if method == "nn":
        return spectral_nn(C, source, target)
    if method == "argmax":
        return pi_argmax(C, source, target)
    if method == "hungarian":
        return pi_hungarian(C, source, target)
    raise ValueError(f"unknown point-to-point method '{method}'")


def fmap_from_p2p(p2p: np.ndarray, source: SpectralBasis, target: SpectralBasis, kN: int, kM: int) -> np.ndarray:
    """C = Phi_N^+ Pi_p2p Phi_M: the functional map that a point map induces."""
    return (target.evecs[:, :kN] * target.mass[:, None]).T @ source.evecs[p2p, :kM]


def zoomout(C: np.ndarray, source: SpectralBasis, target: SpectralBasis, k_final: int, step: int = 1) -> np.ndarray:
    """Grow the map's size one spectral band at a time, alternating p2p and fmap (ZoomOut)."""
    k_final = min(k_final, source.k, target.k)
    k = min(C.shape)
    while k < k_final:
        p2p = spectral_nn(C, source, target)
        k = min(k + step, k_final)
        C = fmap_from_p2p(p2p, source, target, k, k)
    return C


def zoomout_sizes(C: np.ndarray, source: SpectralBasis, target: SpectralBasis, sizes) -> dict[int, np.ndarray]:
    """`zoomout(C, ..., size)` for each of `sizes`, from one run to the largest: a run one band at a
    time passes through the map of every smaller size on its way, so those cost nothing extra."""
    want = {size: min(size, source.k, target.k) for size in sizes}
    k = min(C.shape)
    at = {}
    while True:
        for size, k_size in want.items():
            if k_size <= k and size not in at:
                at[size] = C  # a size at or below the fitted map's keeps it, as zoomout does
        if k >= max(want.values()):
            return at
        C = fmap_from_p2p(spectral_nn(C, source, target), source, target, k + 1, k + 1)
        k += 1
