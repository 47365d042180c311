"""The trainable "neck": DiffusionNet on [f_multiview, HKS, positional encoding], unit-normalised
output, and the linear back-projection W the preservation loss trains alongside it."""

from __future__ import annotations

import numpy as np
import torch
from pydantic import BaseModel, ConfigDict, Field
from torch import nn

from demo2robot.geometry.descriptors import area_normalise, hks, positional_encoding
from demo2robot.geometry.mesh import NORMALISED_SIZE
from demo2robot.geometry.spectral import SpectralBasis
from demo2robot.refine.diffusionnet import DiffusionNet, MeshOperators


class RefinerConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    backbone: str = Field(description="the 2D backbone whose lifted features the refiner takes")
    feature_dim: int = Field(ge=1, description="channels of f_multiview")
    hks: int = Field(16, ge=0, description="HKS times appended to the input")
    posenc_frequencies: int = Field(6, ge=0, description="octaves of the xyz sinusoidal encoding")
    width: int = Field(512, ge=8)
    blocks: int = Field(4, ge=1)
    out_dim: int = Field(512, ge=2)
    dropout: float = Field(0.0, ge=0, lt=1)

    @property
    def in_dim(self) -> int:
        return self.feature_dim + self.hks + 6 * self.posenc_frequencies


def refiner_inputs(lifted: np.ndarray, basis: SpectralBasis, vertices: np.ndarray, config: RefinerConfig) -> np.ndarray:
    """(n, in_dim): lifted features, area-normalised HKS, and the xyz encoding of the normalised mesh."""
    parts = [lifted.astype(np.float32)]
    if config.hks:
        parts.append(area_normalise(hks(basis, config.hks), basis.mass).astype(np.float32))
    if config.posenc_frequencies:
        parts.append(positional_encoding(vertices, config.posenc_frequencies, NORMALISED_SIZE / 2).astype(np.float32))
    return np.concatenate(parts, axis=1)


class Refiner(nn.Module):
    def __init__(self, config: RefinerConfig):
        super().__init__()
        self.config = config
        self.net = DiffusionNet(config.in_dim, config.width, config.out_dim, config.blocks, config.dropout)
        self.back_projection = nn.Linear(config.out_dim, config.feature_dim, bias=False)
        # input standardisation, set from the training data before the first step
        self.register_buffer("input_mean", torch.zeros(config.in_dim))
        self.register_buffer("input_std", torch.ones(config.in_dim))

    def forward(self, inputs: torch.Tensor, ops: MeshOperators) -> torch.Tensor:
        """Unit-length per-vertex features (n, out_dim)."""
        x = (inputs - self.input_mean) / self.input_std
        return nn.functional.normalize(self.net(x, ops), dim=1)

    @torch.no_grad()
    def features(self, inputs: np.ndarray, ops: MeshOperators) -> np.ndarray:
        self.eval()
        device = self.input_mean.device
        return self(torch.from_numpy(inputs).to(device), ops.to(device)).cpu().numpy()
