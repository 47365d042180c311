"""Per-vertex features of a prepared mesh: render -> backbone -> lift -> refine (or HKS/WKS).

`resolve_features` turns a FeatureConfig into a loaded Extractor once (backbone weights and the
refiner checkpoint are read a single time per process); `Extractor.features` then runs the
stages on one mesh and records their timings.
"""

from __future__ import annotations

import logging
from contextlib import nullcontext
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Callable

import numpy as np
from pydantic import BaseModel

from demo2robot.errors import InputError
from demo2robot.features.backbones.base import OFFLINE_DEFAULT, Backbone, make_backbone
from demo2robot.features.config import GEOMETRIC_KINDS, FeatureConfig, RenderConfig
from demo2robot.features.lifting import Lifted, lift_features
from demo2robot.features.render import View, cameras_for, render_views, view_directions
from demo2robot.geometry.descriptors import area_normalise, geometric_features
from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.spectral import SpectralBasis
from demo2robot.refine.checkpoint import load_checkpoint, shipped_checkpoint
from demo2robot.refine.diffusionnet import MeshOperators
from demo2robot.refine.model import Refiner, refiner_inputs

log = logging.getLogger("demo2robot")
Timer = Callable[[str], object]  # stage name -> context manager


class FeaturesUsed(BaseModel):
    """What produced the features, for logs, --json and checkpoints."""

    kind: str
    backbone: str | None = None
    refiner: str | None = None  # checkpoint file name; None: lifted features used directly
    upsample: str | None = None
    views: int | None = None
    resolution: int | None = None
    warnings: list[str] = []  # also logged: what a user should know about this choice
    # `auto` taken as HKS/WKS because a mesh has no appearance: such pairs get matcher.untextured_fit
    auto_untextured: bool = False
    # the features' scale for the solver (FeatureConfig.fmap_norm, resolved): "vertex" fits scale each
    # mesh's eigenvalues by its largest too (matcher.fit_for)
    fmap_norm: str = "column"
    # HKS/WKS's share beside learned features (FeatureConfig.geometric_weight; 0: learned only)
    geometric_weight: float = 0.0


@dataclass
class Extractor:
    config: FeatureConfig
    used: FeaturesUsed
    backbone: Backbone | None = None
    refiner: Refiner | None = None

    def features(self, basis: SpectralBasis, vertices: np.ndarray, faces: np.ndarray, appearance: Mesh | None,
                 timed: Timer, directions: np.ndarray | None = None) -> np.ndarray:
        """(n, d) features for the remeshed vertices; `appearance` is the coloured mesh in the same frame."""
        vertex = self.used.fmap_norm == "vertex"
        if self.backbone is None:
            with timed("descriptors"):
                geometric = geometric_features(basis, self.config.kind, self.config.descriptors_per_type)
                return vertex_scaled(geometric) if vertex else geometric
        lifted = self.lift(vertices, appearance, timed, directions)
        with timed("refine"):
            if self.refiner is None:
                raw = lifted.features
            else:
                inputs = refiner_inputs(lifted.features, basis, vertices, self.refiner.config)
                ops = MeshOperators.of_mesh(basis, vertices, faces)
                raw = self.refiner.features(inputs, ops)
        w = self.config.geometric_weight
        learned = vertex_scaled(raw) if vertex else fmap_scaled(raw, basis.mass)
        if w == 0:
            return learned
        with timed("descriptors"):
            # both blocks carry the same total squared norm (FMAP_CHANNEL_BUDGET, or unit rows); the
            # weights split it, so the descriptor term keeps its balance against the map's other terms
            geometric = geometric_features(basis, "geometric", self.config.descriptors_per_type)
            if vertex:
                geometric = vertex_scaled(geometric)
            return np.hstack([np.sqrt(1 - w) * learned, np.sqrt(w) * geometric])

    def lift(self, vertices: np.ndarray, appearance: Mesh | None, timed: Timer = lambda stage: nullcontext(),
             directions: np.ndarray | None = None) -> Lifted:
        rc = self.config.render
        with timed("render"):
            views = render(appearance, rc, directions)
        with timed("backbone"):
            maps = self.backbone(np.stack([v.image for v in views]), np.stack([v.mask for v in views]))
        with timed("lift"):
            return lift_features(views, maps, vertices, rc.upsample)


def render(mesh: Mesh, config: RenderConfig, directions: np.ndarray | None = None) -> list[View]:
    if not mesh.has_appearance:
        log.warning("%s has no texture or vertex colours: features come from shading only", mesh.name or "a mesh")
    dirs = view_directions(config.views) if directions is None else directions
    return render_views(mesh, cameras_for(mesh.vertices, dirs, config.resolution, config.distance))


FMAP_CHANNEL_BUDGET = 32  # total squared norm of the features, that of the 32 HKS + WKS columns


def fmap_scaled(features: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Unit-norm columns scaled so their squared norms sum to FMAP_CHANNEL_BUDGET: the solver's
    weights (the paper's) then balance the descriptor term against the others the same way
    whatever the feature width."""
    f = area_normalise(features.astype(np.float64), mass)
    return f * np.sqrt(FMAP_CHANNEL_BUDGET / f.shape[1])


def fmap_norm_of(config: FeatureConfig) -> str:
    """FeatureConfig.fmap_norm resolved: `auto` is the paper's per-vertex scale for learned features
    alone (validation All AUC 0.856 vs 0.740 per channel, benchmarks/bench_feature_scale.py), per
    channel for HKS/WKS (as pyFM) and for the learned + geometric mix, whose weight was chosen so."""
    if config.fmap_norm != "auto":
        return config.fmap_norm
    return "vertex" if config.kind not in GEOMETRIC_KINDS and config.geometric_weight == 0 else "column"


def vertex_scaled(features: np.ndarray) -> np.ndarray:
    """The paper's convention: each vertex's feature vector unit length (as the refiner's output
    already is). Under the surface measure the descriptor term then sums to the surface area, about
    0.1 at the paper's 0.3 m scale, against 32 in the column convention: the appendix's weights of the
    other terms count some 300x more (and on validation that balance was the better one)."""
    f = features.astype(np.float64)
    return f / np.maximum(np.linalg.norm(f, axis=1, keepdims=True), 1e-30)


def auto_for_appearance(config: FeatureConfig, meshes) -> tuple[FeatureConfig, str | None]:
    """(config, warning): `auto` becomes HKS/WKS when a mesh to match has no texture or vertex colours.

    A rendering backbone then sees shading only, and both meshes of a pair must carry the same
    features; issue 15 measured the colour default at 2.14x pyFM's error on untextured shapes, HKS/WKS
    in the same solver at 1.48x. Any other kind the user names is kept as asked. The fit for such
    pairs is matcher.untextured_fit (matcher.for_appearance applies both)."""
    if config.kind != "auto":
        return config, None
    bare = [m.name or "a mesh" for m in meshes if not m.has_appearance]
    if not bare:
        return config, None
    warning = (f"{', '.join(bare[:3])}{' and others' if len(bare) > 3 else ''}: no texture or vertex colours, "
               f"so --features auto uses geometric features (HKS + WKS): a rendering backbone would see shading only")
    log.warning("%s", warning)
    return config.model_copy(update={"kind": "geometric", "geometric_weight": 0.0}), warning


def resolve_features(config: FeatureConfig) -> Extractor:
    return _resolve(config.model_dump_json())


@lru_cache(maxsize=32)  # one entry per feature configuration a process uses (bench ablations: ~6)
def _resolve(config_json: str) -> Extractor:
    config = FeatureConfig.model_validate_json(config_json)
    kind = config.kind
    if kind in GEOMETRIC_KINDS:
        used = FeaturesUsed(kind=kind, fmap_norm=fmap_norm_of(config))
        log.info("features: %s (spectral shape descriptors, no rendering)", kind)
        return Extractor(config, used)
    if kind == "auto":
        from demo2robot.features.backbones.dinov2 import available

        kind = "dinov2" if available(config.dinov2_size, config.weights) else OFFLINE_DEFAULT
    name = f"dinov2-{config.dinov2_size}" if kind == "dinov2" else kind
    backbone = make_backbone(name, config.weights)
    refiner, ckpt, warnings = None, None, []
    if config.refine:
        ckpt = Path(config.checkpoint) if config.checkpoint else shipped_checkpoint(name)
        if ckpt is None:
            # unrefined DINOv2 is the paper's weakest ablation: never fall into it without saying so
            warnings.append(f"no refiner checkpoint for backbone {name}: its lifted features go unrefined into the "
                            f"functional map (the paper's weakest ablation); train one with `demo2robot train "
                            f"--backbone {name}{' --weights DIR' if kind == 'dinov2' else ''} --out R.pt` and pass "
                            f"`--checkpoint R.pt`{', or use --features colour' if config.kind == 'auto' else ''}")
            log.warning("%s", warnings[-1])
        else:
            refiner, _ = load_checkpoint(ckpt, backbone=name)
            if refiner.config.feature_dim != backbone.dim:
                raise InputError(ckpt, f"checkpoint expects {refiner.config.feature_dim}-d features, backbone {name} gives {backbone.dim}")
    rc = config.render
    used = FeaturesUsed(kind=kind, backbone=name, refiner=ckpt.name if refiner is not None else None,
                        upsample=rc.upsample, views=rc.views, resolution=rc.resolution, warnings=warnings,
                        fmap_norm=fmap_norm_of(config), geometric_weight=config.geometric_weight)
    log.info("features: backbone %s, %d views at %d px, %s upsampling, refiner %s, %s scale", name, rc.views,
             rc.resolution, rc.upsample, used.refiner or "none (lifted features used directly)",
             "per-vertex (the paper's)" if used.fmap_norm == "vertex" else "per-channel")
    return Extractor(config, used, backbone, refiner)
