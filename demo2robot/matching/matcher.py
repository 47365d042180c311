"""Match two meshes: prepare -> operators -> features -> functional map -> point map -> lift back."""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Callable, Iterator, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.prepare import PreparedMesh, prepare_mesh
from demo2robot.geometry.spectral import SpectralBasis, spectral_basis
from demo2robot.matching.features import FeatureKind, geometric_features
from demo2robot.matching.fmap import FmapConfig, FmapResult, entropy_samples_of, fit_functional_map
from demo2robot.matching.pointwise import P2PMethod, extract_p2p, pi_argmax, spectral_nn_reverse, zoomout

STAGES = ("remesh", "operators", "descriptors", "fmap", "p2p")


class MatchConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")

    vertices: int | None = Field(2000, ge=50, description="remeshing target; None keeps the cleaned input")
    features: FeatureKind = "geometric"
    descriptors_per_type: int = Field(16, ge=1, description="HKS times / WKS energies")
    basis_size: int = Field(100, ge=10, description="eigenpairs computed (descriptors use them all)")
    laplacian: Literal["auto", "cotangent", "robust"] = "auto"
    fmap: FmapConfig = FmapConfig()
    p2p: P2PMethod = "nn"
    zoomout: int | None = Field(None, ge=2, description="refine with ZoomOut up to this many eigenfunctions")


@dataclass
class MatchResult:
    target_to_source: np.ndarray  # (n_target_input,) indices into the source file's vertices
    source_to_target: np.ndarray  # (n_source_input,)
    remeshed_target_to_source: np.ndarray
    remeshed_source_to_target: np.ndarray
    C: np.ndarray
    fmap: FmapResult
    source: PreparedMesh
    target: PreparedMesh
    features: str
    timings: dict[str, float] = field(default_factory=dict)


@contextmanager
def _timed(timings: dict[str, float], stage: str, report: Callable[[str], None] | None) -> Iterator[None]:
    if report:
        report(stage)
    t0 = time.perf_counter()
    yield
    timings[stage] = timings.get(stage, 0.0) + time.perf_counter() - t0


def match_meshes(
    source: Mesh,
    target: Mesh,
    config: MatchConfig | None = None,
    report: Callable[[str], None] | None = None,
) -> MatchResult:
    """Dense correspondence between two input meshes, returned on their own vertices."""
    config = config or MatchConfig()
    timings: dict[str, float] = {}
    with _timed(timings, "remesh", report):
        src = prepare_mesh(source, config.vertices)
        tgt = prepare_mesh(target, config.vertices)
    with _timed(timings, "operators", report):
        k = max(config.basis_size, config.fmap.k, config.zoomout or 0)
        basis_s = spectral_basis(src.mesh.vertices, src.mesh.faces, k, config.laplacian)
        basis_t = spectral_basis(tgt.mesh.vertices, tgt.mesh.faces, k, config.laplacian)
        samples_s = entropy_samples_of(src.mesh.vertices, config.fmap)
        samples_t = entropy_samples_of(tgt.mesh.vertices, config.fmap)
    with _timed(timings, "descriptors", report):
        f = geometric_features(basis_s, config.features, config.descriptors_per_type)
        g = geometric_features(basis_t, config.features, config.descriptors_per_type)
    with _timed(timings, "fmap", report):
        result = fit_functional_map(basis_s, basis_t, f, g, config.fmap, samples_s, samples_t)
    with _timed(timings, "p2p", report):
        C = result.C
        if config.zoomout:
            C = zoomout(C, basis_s, basis_t, config.zoomout)
        t2s, s2t = point_maps(C, basis_s, basis_t, config.p2p)
        target_to_source = src.input_vertex[t2s[tgt.from_input]]
        source_to_target = tgt.input_vertex[s2t[src.from_input]]
    timings["total"] = sum(timings[s] for s in STAGES)
    return MatchResult(target_to_source, source_to_target, t2s, s2t, C, result, src, tgt, config.features, timings)


def point_maps(C: np.ndarray, source: SpectralBasis, target: SpectralBasis, method: P2PMethod) -> tuple[np.ndarray, np.ndarray]:
    """(target -> source, source -> target) on the remeshed vertices.

    A Hungarian assignment is one-to-one in one direction only, so the reverse map of the
    Pi-based methods is Pi's column-wise arg-max.
    """
    t2s = extract_p2p(C, source, target, method)
    s2t = pi_argmax(C, source, target, axis=0) if method in ("argmax", "hungarian") else spectral_nn_reverse(C, source, target)
    return t2s, s2t
