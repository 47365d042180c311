"""Intrinsic point descriptors from a spectral basis: HKS (Sun et al. 2009) and WKS (Aubry et al. 2011)."""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_limits

from demo2robot.geometry.spectral import SpectralBasis


def hks(basis: SpectralBasis, n_times: int = 16, times: np.ndarray | None = None) -> np.ndarray:
    """Heat kernel signature k_t(x, x) = sum_i exp(-lambda_i t) phi_i(x)^2, (n, n_times).

    Times are log-spaced over [4 ln10 / lambda_max, 4 ln10 / lambda_1], the range where the
    signature varies (Sun et al.).
    """
    evals = basis.evals
    if times is None:
        lam_min = evals[evals > 1e-10].min()
        times = np.geomspace(4 * np.log(10) / evals[-1], 4 * np.log(10) / lam_min, n_times)
    return (basis.evecs**2) @ np.exp(-np.outer(evals, times))


def wks(basis: SpectralBasis, n_energies: int = 16, variance: float = 6.0) -> np.ndarray:
    """Wave kernel signature over log-spaced energies, each row-normalised by its filter's mass.

    The constant eigenfunction (lambda = 0) carries no shape information and is skipped.
    """
    keep = basis.evals > 1e-10
    log_e = np.log(basis.evals[keep])
    phi2 = basis.evecs[:, keep] ** 2
    e_min, e_max = log_e[0], log_e[-1]
    sigma = variance * (e_max - e_min) / n_energies
    energies = np.linspace(e_min + 2 * sigma, e_max - 2 * sigma, n_energies)
    if energies[0] >= energies[-1]:  # too few eigenvalues for the margins: span the whole range
        energies = np.linspace(e_min, e_max, n_energies)
    filters = np.exp(-((energies[:, None] - log_e[None, :]) ** 2) / (2 * sigma**2))  # (E, k)
    return (phi2 @ filters.T) / filters.sum(axis=1)[None, :]


def area_normalise(descriptors: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Scale each column to unit L2 norm under the surface measure (sqrt(f^T M f) = 1)."""
    norms = np.sqrt(np.einsum("n,nd->d", mass, descriptors**2))
    return descriptors / np.maximum(norms, 1e-30)[None, :]


def positional_encoding(points: np.ndarray, n_frequencies: int = 6, scale: float = 1.0) -> np.ndarray:
    """NeRF's sinusoidal encoding (Mildenhall et al. 2020): sin and cos of 2^l pi x / scale per axis,
    l = 0..L-1, (n, 6L). `scale` maps the object into about [-1, 1]."""
    x = points / scale
    freqs = (2.0 ** np.arange(n_frequencies)) * np.pi
    ang = x[:, :, None] * freqs[None, None, :]  # (n, 3, L)
    return np.concatenate([np.sin(ang), np.cos(ang)], axis=2).reshape(len(points), -1)


def geometric_features(basis: SpectralBasis, kind: str = "geometric", n_per_type: int = 16) -> np.ndarray:
    """HKS, WKS, or both ('geometric'), each column unit-norm under the surface measure.

    BLAS runs single-threaded, as in the fit (matcher.match_inputs_at_sizes): a threaded product sums
    in another order at each thread count, and on a nearly symmetric pen those last bits moved the
    fitted map and a keypoint to the other end. One thread gives the same bits at any count."""
    if kind not in ("hks", "wks", "geometric"):
        raise ValueError(f"unknown geometric feature kind '{kind}' (expected hks, wks or geometric)")
    with threadpool_limits(limits=1, user_api="blas"):
        parts = [f(basis, n_per_type) for name, f in (("hks", hks), ("wks", wks)) if kind in (name, "geometric")]
        return area_normalise(np.concatenate(parts, axis=1), basis.mass)
