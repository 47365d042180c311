"""DiffusionNet (Sharp et al. 2022), written for this project: learned diffusion in the spectral
basis, spatial gradient features, and per-vertex MLPs with residual connections.

One block: x -> diffuse each channel for its own learned time t_c (exp(-lambda t_c) on the
spectral coefficients) -> tangent-plane gradients of the diffused channels -> a learned complex
linear map of those gradients, dotted with the gradients themselves (rotation invariant in the
tangent plane) -> MLP on [x, diffused x, gradient features] added back to x.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import torch
from torch import nn

from demo2robot.geometry.gradients import tangent_gradients
from demo2robot.geometry.spectral import SpectralBasis


@dataclass
class MeshOperators:
    """Per-mesh tensors a forward pass needs (float32)."""

    evals: torch.Tensor  # (k,)
    evecs: torch.Tensor  # (n, k)
    mass: torch.Tensor  # (n,)
    grad_x: torch.Tensor  # (n, n) sparse
    grad_y: torch.Tensor

    @staticmethod
    def of_mesh(basis: SpectralBasis, vertices: np.ndarray, faces: np.ndarray) -> "MeshOperators":
        """From the mesh's (cached) spectral basis and its (cached) tangent gradient operators."""
        grads = tangent_gradients(vertices, faces)
        return MeshOperators(torch.as_tensor(basis.evals, dtype=torch.float32),
                             torch.as_tensor(basis.evecs, dtype=torch.float32),
                             torch.as_tensor(basis.mass, dtype=torch.float32), _sparse(grads.grad_x), _sparse(grads.grad_y))

    def to(self, device) -> "MeshOperators":
        return MeshOperators(*(t.to(device) for t in (self.evals, self.evecs, self.mass, self.grad_x, self.grad_y)))


def _sparse(m: sp.spmatrix) -> torch.Tensor:
    m = sp.csr_matrix(m)
    m.sort_indices()
    warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta", category=UserWarning)  # scipy CSR with sorted indices meets torch's CSR invariants, so no check is needed
    return torch.sparse_csr_tensor(torch.as_tensor(m.indptr, dtype=torch.int64), torch.as_tensor(m.indices, dtype=torch.int64),
                                   torch.as_tensor(m.data, dtype=torch.float32), m.shape, check_invariants=False)


class SpectralDiffusion(nn.Module):
    """Heat diffusion of each channel for a learned time t >= 0 (t = 0 is the identity)."""

    def __init__(self, width: int):
        super().__init__()
        self.time = nn.Parameter(torch.zeros(width))

    def forward(self, x: torch.Tensor, ops: MeshOperators) -> torch.Tensor:
        # a time that a step pushed below 0 goes back onto 0, where its gradient still flows (Sharp et
        # al. do the same); clamping inside the graph gave such a channel zero gradient for ever, and
        # the first checkpoint never diffused in 60 % of its channels
        with torch.no_grad():
            self.time.clamp_(min=0.0)
        spec = ops.evecs.T @ (ops.mass[:, None] * x)  # (k, C)
        decay = torch.exp(-ops.evals[:, None] * self.time[None, :])
        return ops.evecs @ (decay * spec)


class GradientFeatures(nn.Module):
    """tanh(Re(conj(g) * (A g))) per channel, with g the tangent gradient as a complex number and A learned."""

    def __init__(self, width: int):
        super().__init__()
        self.re = nn.Linear(width, width, bias=False)
        self.im = nn.Linear(width, width, bias=False)

    def forward(self, x: torch.Tensor, ops: MeshOperators) -> torch.Tensor:
        gx, gy = ops.grad_x @ x, ops.grad_y @ x
        ax = self.re(gx) - self.im(gy)
        ay = self.re(gy) + self.im(gx)
        return torch.tanh(gx * ax + gy * ay)


class DiffusionBlock(nn.Module):
    def __init__(self, width: int, dropout: float = 0.0):
        super().__init__()
        self.diffusion = SpectralDiffusion(width)
        self.gradients = GradientFeatures(width)
        self.mlp = nn.Sequential(nn.Linear(3 * width, width), nn.ReLU(), nn.Dropout(dropout), nn.Linear(width, width))

    def forward(self, x: torch.Tensor, ops: MeshOperators) -> torch.Tensor:
        xd = self.diffusion(x, ops)
        return x + self.mlp(torch.cat([x, xd, self.gradients(xd, ops)], dim=1))


def diffusing_channels(model: nn.Module) -> list[int]:
    """Per diffusion block, how many channels diffuse at all (a learned time above 0)."""
    return [int((m.time > 0).sum()) for m in model.modules() if isinstance(m, SpectralDiffusion)]


class DiffusionNet(nn.Module):
    def __init__(self, in_dim: int, width: int = 512, out_dim: int = 512, blocks: int = 4, dropout: float = 0.0):
        super().__init__()
        self.first = nn.Linear(in_dim, width)
        self.blocks = nn.ModuleList(DiffusionBlock(width, dropout) for _ in range(blocks))
        self.last = nn.Linear(width, out_dim)

    def forward(self, x: torch.Tensor, ops: MeshOperators) -> torch.Tensor:
        x = self.first(x)
        for block in self.blocks:
            x = block(x, ops)
        return self.last(x)
