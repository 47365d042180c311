"""What features the matcher uses, as one pydantic model the CLI, bench and recipes fill."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

Upsampler = Literal["bilinear", "jbu"]  # here, not in upsample.py: checking a recipe needs no torch
FmapNorm = Literal["auto", "column", "vertex"]
FeatureKind = Literal["auto", "colour", "randconv", "dinov2", "hks", "wks", "geometric"]
FEATURE_KINDS: tuple[str, ...] = ("auto", "colour", "randconv", "dinov2", "hks", "wks", "geometric")
GEOMETRIC_KINDS = ("hks", "wks", "geometric")
# validation All AUC 0.856 vs 0.740 learned alone, 0.784 geometric alone, all at the per-channel scale
# (learned alone at the paper's per-vertex scale, match's default since issue 15 item 2: also 0.856)
MIXED_GEOMETRIC_WEIGHT = 0.99


class RenderConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    views: int = Field(5, ge=1, description="3 lateral + top + bottom (the paper's); fewer: lateral only")
    resolution: int = Field(384, ge=32, description="pixels per side (384 default, 512 optional)")
    distance: float = Field(2.2, gt=1.0, description="camera distance in bounding radii")
    upsample: Upsampler = "bilinear"


class FeatureConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    kind: FeatureKind = "auto"
    dinov2_size: Literal["small", "base", "large"] = "base"
    weights: str | None = Field(None, description="DINOv2 folder (else $DEMO2ROBOT_DINOV2, else the HF cache)")
    checkpoint: str | None = Field(None, description="refiner checkpoint; None: the one shipped for the backbone")
    refine: bool = Field(True, description="False: lifted features straight into the functional map")
    render: RenderConfig = RenderConfig()
    descriptors_per_type: int = Field(16, ge=1, description="HKS times / WKS energies (geometric kinds)")
    # learned + geometric (issue 15): a share of the descriptor term goes to HKS/WKS beside the learned
    # features; MIXED_GEOMETRIC_WEIGHT is the share chosen on validation (benchmarks/bench_feature_mix.py)
    geometric_weight: float = Field(0.0, ge=0.0, lt=1.0, description="share of HKS/WKS beside learned features "
                                    "(0: learned only); ignored by the geometric kinds")
    # issue 15 item 2: the paper's per-vertex convention against this project's per-channel one,
    # chosen on validation (benchmarks/bench_feature_scale.py, RESULTS.md)
    fmap_norm: FmapNorm = Field("auto", description="features' scale in the functional map: column: each channel "
                                "unit area-norm, squared norms summing to 32 (as 32 HKS + WKS columns); vertex: each "
                                "vertex's feature vector unit length (the paper's); auto: vertex for learned features "
                                "alone, column for HKS/WKS and for the learned + geometric mix")
