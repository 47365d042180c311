"""The paper's constrained functional map (sections 4.1 and 4.4, appendix "Functional Map Solver").

C maps spectral coefficients on the source M to the target N (shape k_N x k_M) and defines the
soft point map Pi = Phi_N C Phi_M^+ (n_N x n_M, Pi[i, j]: target i <- source j). The energy is

    ||C F - G||^2                                   descriptor preservation
  + alpha * sum_ij D_ij C_ij^2                      Laplacian commutativity, D = (lN_i - lM_j)^2 / sum D
                                                    (or each mesh's eigenvalues over its largest, D unscaled)
  + beta  * sum_p ||C X_p - Y_p C||^2               descriptor commutativity (point-wise products)
  + w_ent * -sum clamp(Pi, 0, 1) log clamp(Pi, 0, 1) entropy of the clamped soft map (sparsity)
  + w_sum * (||Pi 1 - 1||^2 + ||Pi^T 1 - n_N/n_M||^2) soft-assignment (row and column sums)
  + w_or  * sum_p ||C O^M_p - O^N_p C||^2            orientation (Ren et al. 2018; off unless asked)

O_p is the operator h -> <n x grad f_p / |grad f_p|, grad h> in the reduced basis: the descriptor's
gradient direction turned a quarter about the outward normal. A map that keeps the surface's orientation commutes with it; a
mirror image (a left shoe onto a right one, a quadruped's left legs onto its right) turns it round,
which intrinsic descriptors alone cannot see.

Every term but the entropy is quadratic in vec(C) and is precomputed as one (k^2 x k^2) form,
the sum-to-1 term included (Pi 1 = Phi_N C (Phi_M^T a_M) needs only O(n k) work, once), so an
L-BFGS step costs O(k^4) plus the entropy. The entropy is evaluated on a fixed, spatially even
subset of rows and columns of Pi (farthest-point samples, rescaled to the full sum) so that its
cost does not grow with n_N * n_M; `entropy_samples=None` evaluates all of Pi, in row blocks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field
from scipy.optimize import minimize
from threadpoolctl import threadpool_limits

from demo2robot.geometry.sampling import farthest_point_sampling
from demo2robot.geometry.spectral import SpectralBasis

CLAMP_EPS = 1e-12  # log() floor of the clamped soft map; entries at the floor add ~3e-11 each
ENTROPY_BLOCK = 1024  # rows of Pi held at once when the entropy is evaluated exactly


class FmapConfig(BaseModel):
    """Weights from the paper's appendix; descriptor preservation has weight 1."""

    model_config = ConfigDict(extra="forbid")

    k: int = Field(10, ge=2, description="eigenfunctions per mesh")
    alpha: float = Field(1e-2, ge=0, description="Laplacian commutativity")
    beta: float = Field(1e-4, ge=0, description="descriptor commutativity")
    entropy: float = Field(1e-5, ge=0, description="entropy of the clamped soft map")
    sum_to_one: float = Field(1e-3, ge=0, description="row sums 1, column sums n_N/n_M")
    orientation: float = Field(0.0, ge=0, description="orientation preservation (0: off, the paper's energy)")
    # issue 15 item 2: ablated on validation (benchmarks/bench_feature_scale.py)
    eigenvalues: Literal["auto", "sum", "max"] = Field(
        "auto", description="Laplacian term: sum: D / sum(D) (this project's); max: each mesh's eigenvalues over "
        "its own largest of the k, D unscaled (the authors' code divides both by one shared largest instead); "
        "auto: max for per-vertex scaled features on whole shapes, else sum (the matcher decides; here auto is sum)")
    # 384: on the synthetic quick categories 256 samples lost 0.3 AUC on mugs against the exact
    # entropy; 384 and 512 stayed within the pair-to-pair noise of it (see benchmarks/RESULTS.md)
    entropy_samples: int | None = Field(
        384, ge=16, description="rows and columns of Pi sampled for the entropy; None = all of Pi"
    )
    entropy_dtype: Literal["float32", "float64"] = Field(
        "float32", description="precision of the sampled Pi block (float32: ~3.4x faster, sums kept in float64)"
    )
    init: Literal["zero", "quadratic"] = Field("zero", description="zero (paper) or the quadratic terms' minimiser")
    max_iter: int = Field(500, ge=1)
    gtol: float = Field(1e-8, gt=0)
    # 1e-7: measured on a 2000-vertex pair, C within 0.1% of the 1e-9 solution at half the steps
    ftol: float = Field(1e-7, gt=0, description="relative energy decrease that stops L-BFGS")


@dataclass(frozen=True)
class QuadraticTerm:
    """c^T H c - 2 b^T c + const, with c = vec(C) row-major."""

    H: np.ndarray
    b: np.ndarray
    const: float

    def value(self, c: np.ndarray) -> float:
        return float(c @ self.H @ c - 2.0 * self.b @ c + self.const)


@dataclass(frozen=True)
class EntropySample:
    rows: np.ndarray  # (s_r, k_N) rows of Phi_N
    cols: np.ndarray  # (k_M, s_c) columns of Phi_M^+
    scale: float  # (n_N * n_M) / (s_r * s_c)


@dataclass(frozen=True)
class FmapProblem:
    shape: tuple[int, int]  # (k_N, k_M)
    sizes: tuple[int, int]  # (n_N, n_M)
    terms: dict[str, QuadraticTerm]  # unweighted
    weights: dict[str, float]
    entropy: EntropySample
    H: np.ndarray = field(repr=False)  # weighted sum of the quadratic forms
    b: np.ndarray = field(repr=False)
    const: float = 0.0


@dataclass(frozen=True)
class FmapResult:
    C: np.ndarray  # (k_N, k_M)
    energy: float
    terms: dict[str, float]  # unweighted value of each term at C
    iterations: int
    evaluations: int
    converged: bool


def pointwise_operators(basis: SpectralBasis, descriptors: np.ndarray) -> np.ndarray:
    """X_p = Phi^+ diag(f_p) Phi for every descriptor channel p: (d, k, k)."""
    n, k = basis.evecs.shape
    outer = (basis.evecs[:, :, None] * basis.evecs[:, None, :]).reshape(n, k * k)  # phi_k phi_l per vertex
    weighted = basis.mass[:, None] * descriptors  # (n, d)
    return (weighted.T @ outer).reshape(-1, k, k)  # one GEMM instead of d small ones


def orientation_operators(basis: SpectralBasis, gradients, descriptors: np.ndarray) -> np.ndarray:
    """O_p = Phi^+ diag(n x grad f_p / |grad f_p|) . grad Phi for every descriptor channel p: (d, k, k).
    `gradients`: the mesh's TangentGradients (geometry/gradients.py; right-handed frames about the
    outward normal, so the quarter turn is (gx, gy) -> (-gy, gx))."""
    phi = basis.evecs
    gx_f, gy_f = gradients.grad_x @ descriptors, gradients.grad_y @ descriptors  # (n, d)
    # unit directions (as Ren et al.'s code does): only where the descriptor grows counts, not how
    # fast, so no channel outweighs the others and the term's scale does not follow the features'
    norm = np.hypot(gx_f, gy_f)
    norm = np.maximum(norm, 1e-9 * max(float(norm.max()), 1e-300))
    gx_f, gy_f = gx_f / norm, gy_f / norm
    gx_phi, gy_phi = gradients.grad_x @ phi, gradients.grad_y @ phi  # (n, k)
    weighted = (phi * basis.mass[:, None]).T  # Phi^+ (k, n)
    # <J grad f, grad phi_l> = -gy_f * gx_phi + gx_f * gy_phi, per vertex and channel
    return (np.einsum("kn,np,nl->pkl", weighted, -gy_f, gx_phi, optimize=True)
            + np.einsum("kn,np,nl->pkl", weighted, gx_f, gy_phi, optimize=True))


def _commutator_form(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """The quadratic form of sum_p ||C X_p - Y_p C||^2 in vec(C) (row-major), X: (d, kM, kM), Y: (d, kN, kN)."""
    kN, kM = Y.shape[1], X.shape[1]
    cross = np.einsum("pab,pcd->acbd", Y, X).reshape(kN * kM, kN * kM)  # sum_p Y_p (x) X_p
    H = np.kron(np.eye(kN), np.einsum("pab,pcb->ac", X, X)) + np.kron(np.einsum("pba,pbc->ac", Y, Y), np.eye(kM))
    return H - cross - cross.T


def build_problem(
    source: SpectralBasis,
    target: SpectralBasis,
    f: np.ndarray,
    g: np.ndarray,
    config: FmapConfig,
    source_samples: np.ndarray | None = None,
    target_samples: np.ndarray | None = None,
    orientation: tuple[np.ndarray, np.ndarray] | None = None,
) -> FmapProblem:
    """Precompute every term for bases truncated to config.k.

    f, g: (n_M, d) and (n_N, d) descriptors, already normalised as the caller wants.
    source_samples/target_samples: vertex indices whose columns/rows of Pi carry the entropy
    term, from `entropy_samples_of(vertices, config)`: a per-mesh preprocessing step like the
    eigenbasis. When not given they are drawn here from the low spectral embedding.
    orientation: (O^M, O^N) from `orientation_operators` on bases of at least config.k
    eigenfunctions (needed when config.orientation > 0).
    """
    M, N = source.truncate(config.k), target.truncate(config.k)
    kN, kM = N.k, M.k
    nN, nM = N.evecs.shape[0], M.evecs.shape[0]
    I_N = np.eye(kN)

    F, G = M.project(f), N.project(g)  # (kM, d), (kN, d)
    terms: dict[str, QuadraticTerm] = {}
    terms["descriptor"] = QuadraticTerm(np.kron(I_N, F @ F.T), (G @ F.T).ravel(), float(np.sum(G * G)))

    if config.eigenvalues != "max":
        D = (N.evals[:, None] - M.evals[None, :]) ** 2
        D = D / max(D.sum(), 1e-30)
    else:
        D = (N.evals[:, None] / max(N.evals[-1], 1e-30) - M.evals[None, :] / max(M.evals[-1], 1e-30)) ** 2
    terms["laplacian"] = QuadraticTerm(np.diag(D.ravel()), np.zeros(kN * kM), 0.0)

    X, Y = pointwise_operators(M, f), pointwise_operators(N, g)  # (d, kM, kM), (d, kN, kN)
    terms["commutativity"] = QuadraticTerm(_commutator_form(X, Y), np.zeros(kN * kM), 0.0)
    if config.orientation > 0:
        if orientation is None:
            raise ValueError("FmapConfig.orientation > 0 needs the meshes' orientation operators")
        O_M, O_N = orientation[0][:, :kM, :kM], orientation[1][:, :kN, :kN]
        terms["orientation"] = QuadraticTerm(_commutator_form(O_M, O_N), np.zeros(kN * kM), 0.0)

    # Row sums r = Phi_N C u, u = Phi_M^T a_M; column sums c = diag(a_M) Phi_M C^T v, v = Phi_N^T 1.
    u = M.evecs.T @ M.mass
    v = N.evecs.sum(axis=0)
    target_col = nN / nM
    H_rows = np.kron(N.evecs.T @ N.evecs, np.outer(u, u))
    b_rows = np.kron(v, u)
    PtA2P = M.evecs.T @ (M.mass[:, None] ** 2 * M.evecs)
    H_cols = np.kron(np.outer(v, v), PtA2P)
    b_cols = target_col * np.kron(v, M.evecs.T @ M.mass)
    terms["sum_to_one"] = QuadraticTerm(H_rows + H_cols, b_rows + b_cols, float(nN + nM * target_col**2))

    weights = {"descriptor": 1.0, "laplacian": config.alpha, "commutativity": config.beta,
               "sum_to_one": config.sum_to_one, "entropy": config.entropy, "orientation": config.orientation}
    H = sum(weights[name] * t.H for name, t in terms.items())
    b = sum(weights[name] * t.b for name, t in terms.items())
    const = sum(weights[name] * t.const for name, t in terms.items())

    pinv_M = (M.evecs * M.mass[:, None]).T  # (kM, nM)
    if config.entropy_samples is None:
        rows_idx, cols_idx = np.arange(nN), np.arange(nM)
    else:
        rows_idx = target_samples if target_samples is not None else entropy_samples_of(N.evecs[:, 1:4], config)
        cols_idx = source_samples if source_samples is not None else entropy_samples_of(M.evecs[:, 1:4], config)
    dtype = np.dtype(config.entropy_dtype)
    sample = EntropySample(N.evecs[rows_idx].astype(dtype), pinv_M[:, cols_idx].astype(dtype),
                           (nN * nM) / (len(rows_idx) * len(cols_idx)))
    return FmapProblem((kN, kM), (nN, nM), terms, weights, sample, H=0.5 * (H + H.T), b=b, const=float(const))


def entropy_samples_of(points: np.ndarray, config: FmapConfig) -> np.ndarray:
    """Spatially even vertex subset for the entropy term (all vertices when sampling is off).

    Farthest-point samples, not random ones: measured on a 2000-vertex pair, 256 random rows
    and columns moved C by 45% from the exact-entropy solution, 256 farthest-point ones by 3%.
    """
    if config.entropy_samples is None:
        return np.arange(len(points))
    return farthest_point_sampling(points, config.entropy_samples)


def entropy_value_grad(C: np.ndarray, sample: EntropySample, with_grad: bool = True) -> tuple[float, np.ndarray | None]:
    """-sum p log p over the clamped soft map entries in the sample (rescaled), and d/dC.

    Works in the sample's precision with in-place array work (the solver's only cost that grows
    with the sample); the sum and the gradient come back in float64.
    """
    dtype = sample.rows.dtype
    eps = dtype.type(CLAMP_EPS)
    value = 0.0
    grad = np.zeros(C.shape) if with_grad else None
    right = C.astype(dtype) @ sample.cols  # (kN, s_c)
    for start in range(0, sample.rows.shape[0], ENTROPY_BLOCK):
        rows = sample.rows[start:start + ENTROPY_BLOCK]
        P = rows @ right
        inside = (P > eps) & (P < 1) if with_grad else None
        np.clip(P, eps, 1, out=P)
        logP = np.log(P)
        value -= float(np.sum(P * logP, dtype=np.float64))
        if with_grad:
            # d(-p log p)/dp = -(log p + 1) inside (0, 1); the clamp has zero slope outside.
            logP += 1
            np.negative(logP, out=logP)
            logP *= inside
            grad += (rows.T @ logP) @ sample.cols.T
    value *= sample.scale
    if with_grad:
        grad *= sample.scale
    return value, grad


def energy_and_grad(c: np.ndarray, problem: FmapProblem) -> tuple[float, np.ndarray]:
    Hc = problem.H @ c
    energy = float(c @ Hc - 2.0 * problem.b @ c + problem.const)
    grad = 2.0 * (Hc - problem.b)
    w = problem.weights["entropy"]
    if w > 0:
        ent, g_ent = entropy_value_grad(c.reshape(problem.shape), problem.entropy)
        energy += w * ent
        grad = grad + w * g_ent.ravel()
    return energy, grad


def energy_terms(C: np.ndarray, problem: FmapProblem) -> dict[str, float]:
    """Unweighted value of every term at C (entropy on the problem's sample)."""
    c = C.ravel()
    values = {name: t.value(c) for name, t in problem.terms.items()}
    values["entropy"] = entropy_value_grad(C, problem.entropy, with_grad=False)[0]
    return values


def solve_fmap(problem: FmapProblem, config: FmapConfig) -> FmapResult:
    """Minimise the energy with L-BFGS from C = 0 (or the quadratic minimiser).

    The quadratic part is badly conditioned (the commutativity and Laplacian terms weigh
    spectral bands very differently), which leaves plain L-BFGS crawling for ~1000 steps. So it
    runs on y = R c with H = R^T R (Cholesky): the quadratic part becomes ||y||^2 - 2 (R^-T b)^T y,
    perfectly conditioned, and only the entropy term still bends the landscape.

    BLAS runs single-threaded here: every product is tiny (k^2 = 100 unknowns, a 256 x 256
    entropy sample), and thread hand-offs made the solve ~15x slower on 2 cores.
    """
    with threadpool_limits(limits=1, user_api="blas"):
        return _solve(problem, config)


def _solve(problem: FmapProblem, config: FmapConfig) -> FmapResult:
    n = problem.shape[0] * problem.shape[1]
    ridge = 1e-12 * np.trace(problem.H) / n
    R = np.linalg.cholesky(problem.H + ridge * np.eye(n)).T  # upper: H = R^T R
    R_inv = np.linalg.inv(R)

    def fun(y: np.ndarray) -> tuple[float, np.ndarray]:
        e, g = energy_and_grad(R_inv @ y, problem)
        return e, R_inv.T @ g

    c0 = np.linalg.solve(problem.H + ridge * np.eye(n), problem.b) if config.init == "quadratic" else np.zeros(n)
    res = minimize(
        fun, R @ c0, jac=True, method="L-BFGS-B",
        options={"maxiter": config.max_iter, "gtol": config.gtol, "ftol": config.ftol, "maxcor": 20},
    )
    C = (R_inv @ res.x).reshape(problem.shape)
    return FmapResult(C=C, energy=float(res.fun), terms=energy_terms(C, problem), iterations=int(res.nit),
                      evaluations=int(res.nfev), converged=bool(res.success))


def fit_functional_map(
    source: SpectralBasis,
    target: SpectralBasis,
    f: np.ndarray,
    g: np.ndarray,
    config: FmapConfig | None = None,
    source_samples: np.ndarray | None = None,
    target_samples: np.ndarray | None = None,
    orientation: tuple[np.ndarray, np.ndarray] | None = None,
) -> FmapResult:
    config = config or FmapConfig()
    problem = build_problem(source, target, f, g, config, source_samples, target_samples, orientation)
    return solve_fmap(problem, config)


def soft_map(C: np.ndarray, source: SpectralBasis, target: SpectralBasis) -> np.ndarray:
    """Dense Pi = Phi_N C Phi_M^+ (n_N x n_M). Memory grows as n_N * n_M: for tests and small meshes."""
    kN, kM = C.shape
    return target.evecs[:, :kN] @ C @ (source.evecs[:, :kM] * source.mass[:, None]).T
