"""Laplace-Beltrami operators and their generalised eigenbasis, cached by content hash.

L is the positive semi-definite stiffness matrix (cotangent weights), M the lumped (diagonal)
mass; the basis solves L phi = lambda M phi with phi^T M phi = I. Non-manifold meshes and point
clouds use robust-laplacian's intrinsic Delaunay / tufted operators, which stay well-posed there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from demo2robot.cache import cached_arrays, content_key

EIG_SHIFT = -1e-8  # shift-invert just below 0: L is singular (constants), L - shift*M is not


@dataclass(frozen=True)
class SpectralBasis:
    evals: np.ndarray  # (k,) ascending, evals[0] ~ 0
    evecs: np.ndarray  # (n, k), M-orthonormal
    mass: np.ndarray  # (n,) lumped vertex areas

    @property
    def k(self) -> int:
        return int(self.evals.shape[0])

    def truncate(self, k: int) -> "SpectralBasis":
        if k > self.k:
            raise ValueError(f"basis has {self.k} eigenpairs, {k} requested")
        return SpectralBasis(self.evals[:k], self.evecs[:, :k], self.mass)

    def project(self, functions: np.ndarray) -> np.ndarray:
        """Spectral coefficients Phi^+ f = Phi^T M f, shape (k, d)."""
        return self.evecs.T @ (self.mass[:, None] * functions)


def cotangent_laplacian(vertices: np.ndarray, faces: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """Cotangent stiffness matrix (PSD) and barycentric lumped mass of a triangle mesh."""
    n = vertices.shape[0]
    rows, cols, weights = [], [], []
    for i, j, k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        # angle at corner k is opposite edge (i, j)
        u = vertices[faces[:, i]] - vertices[faces[:, k]]
        v = vertices[faces[:, j]] - vertices[faces[:, k]]
        cross = np.linalg.norm(np.cross(u, v), axis=1)
        cot = np.einsum("ij,ij->i", u, v) / np.maximum(cross, 1e-30)
        rows.append(faces[:, i])
        cols.append(faces[:, j])
        weights.append(0.5 * cot)
    r = np.concatenate(rows)
    c = np.concatenate(cols)
    w = np.concatenate(weights)
    off = sp.coo_matrix((-w, (r, c)), shape=(n, n))
    off = off + off.T
    diag = -np.asarray(off.sum(axis=1)).ravel()
    stiffness = (off + sp.diags(diag)).tocsr()
    a, b, cc = (vertices[faces[:, t]] for t in range(3))
    area = 0.5 * np.linalg.norm(np.cross(b - a, cc - a), axis=1)
    mass = np.bincount(faces.ravel(), weights=np.repeat(area / 3.0, 3), minlength=n)
    return stiffness, mass


def is_edge_manifold(faces: np.ndarray) -> bool:
    """True when no edge is shared by more than two faces."""
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return bool(counts.max(initial=0) <= 2)


def laplacian(vertices: np.ndarray, faces: np.ndarray | None, method: str = "auto") -> tuple[sp.csr_matrix, np.ndarray]:
    """(stiffness, lumped mass). method: 'cotangent', 'robust', or 'auto' (robust when needed)."""
    import robust_laplacian

    if faces is None or len(faces) == 0:
        L, M = robust_laplacian.point_cloud_laplacian(np.asarray(vertices, np.float64))
        return sp.csr_matrix(L), np.asarray(M.diagonal()).ravel()
    if method == "auto":
        method = "cotangent" if is_edge_manifold(faces) else "robust"
    if method == "cotangent":
        return cotangent_laplacian(vertices, faces)
    if method == "robust":
        L, M = robust_laplacian.mesh_laplacian(np.asarray(vertices, np.float64), np.asarray(faces, np.int64))
        return sp.csr_matrix(L), np.asarray(M.diagonal()).ravel()
    raise ValueError(f"unknown Laplacian method '{method}'")


def eigenbasis(stiffness: sp.spmatrix, mass: np.ndarray, k: int) -> SpectralBasis:
    """First k generalised eigenpairs by shift-invert Lanczos."""
    n = stiffness.shape[0]
    k = min(k, n - 1)
    M = sp.diags(mass)
    # a fixed start vector: ARPACK's default is random, so a cache miss gave a (slightly) different basis
    v0 = np.random.default_rng(0).standard_normal(n)
    evals, evecs = sla.eigsh(stiffness, k=k, M=M, sigma=EIG_SHIFT, which="LM", v0=v0)
    order = np.argsort(evals)
    evals, evecs = np.maximum(evals[order], 0.0), evecs[:, order]
    # Fix each eigenvector's sign so that results are reproducible (largest |entry| positive).
    signs = np.sign(evecs[np.argmax(np.abs(evecs), axis=0), np.arange(evecs.shape[1])])
    return SpectralBasis(evals, evecs * signs, mass)


def spectral_basis(vertices: np.ndarray, faces: np.ndarray | None, k: int = 100, method: str = "auto") -> SpectralBasis:
    """Cached Laplacian eigenbasis of a mesh (or point cloud when faces is None)."""
    faces_arr = np.zeros((0, 3), np.int64) if faces is None else np.asarray(faces, np.int64)
    key = content_key(np.asarray(vertices, np.float64), faces_arr, k=k, method=method)

    def compute() -> dict[str, np.ndarray]:
        L, mass = laplacian(vertices, faces, method)
        basis = eigenbasis(L, mass, k)
        return {"evals": basis.evals, "evecs": basis.evecs, "mass": basis.mass}

    data = cached_arrays("spectral", key, compute)
    return SpectralBasis(data["evals"], data["evecs"], data["mass"])
