"""The correspondence methods a benchmark compares, all on the same prepared meshes.

Each takes two MatchInputs (source, target) and returns target -> source on the input meshes'
vertices. `demo2robot` is the `match` pipeline itself; `nn` and `hungarian` use the same
per-vertex features with no spatial consistency; `pyfm` is pyFM's standard recipe (WKS, fit,
ZoomOut), the field's usual baseline. A method may ask for other features than the bench's
(the ablations without the refiner, with joint-bilateral upsampling, ...): the bench prepares
each mesh once per feature configuration.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from demo2robot.features.config import GEOMETRIC_KINDS, MIXED_GEOMETRIC_WEIGHT, FeatureConfig
from demo2robot.matching.matcher import MatchConfig, MatchInput, lift_map, match_inputs, untextured_fit

Method = Callable[[MatchInput, MatchInput], np.ndarray]
# Checkpoints the ablations need beside the shipped one, with the command that makes each
ABLATION_CHECKPOINTS = Path(__file__).resolve().parents[2] / "benchmarks" / "checkpoints"


@dataclass(frozen=True)
class BenchMethod:
    run: Method
    features: FeatureConfig | None = None  # None: the bench's own features


def demo2robot_method(config: MatchConfig) -> Method:
    def run(src: MatchInput, tgt: MatchInput) -> np.ndarray:
        fit = config
        if src.used.auto_untextured:  # the bench took `auto` on untextured meshes as HKS/WKS: match's fit for them
            fit = config.model_copy(update={"fmap": untextured_fit(config.fmap)})
        return match_inputs(src, tgt, fit).target_to_source
    return run


def feature_nn(src: MatchInput, tgt: MatchInput) -> np.ndarray:
    t2s = cKDTree(src.features).query(tgt.features, workers=-1)[1]
    return lift_map(t2s, src.prepared, tgt.prepared)


def feature_hungarian(src: MatchInput, tgt: MatchInput) -> np.ndarray:
    cost = cdist(tgt.features, src.features)
    rows, cols = linear_sum_assignment(cost)
    t2s = np.argmin(cost, axis=1)  # targets a one-to-one assignment leaves out keep their nearest
    t2s[rows] = cols
    return lift_map(t2s, src.prepared, tgt.prepared)


def pyfm_method(src: MatchInput, tgt: MatchInput) -> np.ndarray:
    """pyFM as its README runs it: 100 WKS (every 5th kept), fit with 35 eigenfunctions, ZoomOut to 50."""
    import pyFM.functional
    import pyFM.mesh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m1 = pyFM.mesh.TriMesh(src.prepared.mesh.vertices, src.prepared.mesh.faces)
        m2 = pyFM.mesh.TriMesh(tgt.prepared.mesh.vertices, tgt.prepared.mesh.faces)
        model = pyFM.functional.FunctionalMapping(m1, m2)
        model.preprocess(n_descr=100, descr_type="WKS", subsample_step=5, k_process=60)
        model.fit(K=(35, 35), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=0)
        model.zoomout_refine(nit=15, step=1)
        t2s = model.get_p2p()
    return lift_map(np.asarray(t2s, np.int64), src.prepared, tgt.prepared)


def pyfm_installed() -> bool:
    import importlib.util
    return importlib.util.find_spec("pyFM") is not None


def build_methods(names: list[str], ablation: bool, config: MatchConfig) -> dict[str, BenchMethod]:
    """The named methods (base methods or single ablation rows), plus every ablation row with `ablation`."""
    table: dict[str, BenchMethod] = {
        "demo2robot": BenchMethod(demo2robot_method(config)),
        "pyfm": BenchMethod(pyfm_method),
        "nn": BenchMethod(feature_nn),
        "hungarian": BenchMethod(feature_hungarian),
    }
    rows = ablations(config)
    unknown = [n for n in names if n not in table and n not in rows]
    if unknown:
        raise ValueError(f"unknown methods: {', '.join(unknown)} (known: {', '.join([*table, *rows])})")
    if "pyfm" in names and not pyfm_installed():
        raise ValueError("method pyfm needs pyFM, a benchmark extra: pip install -e '.[bench]' (make bench does); "
                         "or leave pyfm out of --methods")
    methods = {n: table.get(n) or rows[n] for n in names}
    if ablation:
        methods.update(rows)
    return methods


def ablations(config: MatchConfig) -> dict[str, BenchMethod]:
    """The paper's table 4 rows that apply to the configured features, plus the backbone candidates."""
    fm = config.fmap

    def with_fmap(**update) -> Method:
        return demo2robot_method(config.model_copy(update={"fmap": fm.model_copy(update=update)}))

    rows = {
        "demo2robot-no-entropy": BenchMethod(with_fmap(entropy=0.0)),
        "demo2robot-no-sum-to-1": BenchMethod(with_fmap(sum_to_one=0.0)),
        "demo2robot-no-new-terms": BenchMethod(with_fmap(entropy=0.0, sum_to_one=0.0)),
        "demo2robot-no-zoomout": BenchMethod(demo2robot_method(config.model_copy(update={"zoomout": None}))),
    }
    fc = config.features
    if fc.kind in GEOMETRIC_KINDS:
        return rows
    plain = demo2robot_method(config)
    rows["demo2robot-no-geometric-check"] = BenchMethod(
        demo2robot_method(config.model_copy(update={"geometric_check": False})))
    rows["demo2robot-no-refiner"] = BenchMethod(plain, fc.model_copy(update={"refine": False}))
    rows["demo2robot-jbu"] = BenchMethod(plain, fc.model_copy(update={"render": fc.render.model_copy(update={"upsample": "jbu"})}))
    rows["demo2robot-geometric"] = BenchMethod(plain, FeatureConfig(kind="geometric"))
    rows["demo2robot-plus-geometric"] = BenchMethod(plain, fc.model_copy(update={"geometric_weight": MIXED_GEOMETRIC_WEIGHT}))
    rows["lifted-randconv"] = BenchMethod(plain, fc.model_copy(update={"kind": "randconv", "refine": False}))
    for name, path in sorted(extra_checkpoints().items()):
        rows[f"demo2robot-{name}"] = BenchMethod(plain, fc.model_copy(update={"checkpoint": str(path), "kind": backbone_of(path)}))
    return rows


def extra_checkpoints() -> dict[str, Path]:
    """benchmarks/checkpoints/refiner-<name>.pt -> <name> (no-preservation, randconv, ...)."""
    if not ABLATION_CHECKPOINTS.is_dir():
        return {}
    return {p.stem.removeprefix("refiner-"): p for p in ABLATION_CHECKPOINTS.glob("refiner-*.pt")}


def backbone_of(path: Path) -> str:
    from demo2robot.refine.checkpoint import load_checkpoint

    name = load_checkpoint(path)[0].config.backbone
    return "dinov2" if name.startswith("dinov2") else name
