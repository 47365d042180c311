"""The correspondence methods a benchmark compares, all on the same prepared meshes.

Each takes two MatchInputs (source, target) and returns target -> source on the input meshes'
vertices. `demo2robot` is the `match` pipeline itself; `nn` and `hungarian` use the same
per-vertex features with no spatial consistency; `pyfm` is pyFM's standard recipe (WKS, fit,
ZoomOut), the field's usual baseline.
"""

from __future__ import annotations

import warnings
from typing import Callable

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial import cKDTree
from scipy.spatial.distance import cdist

from demo2robot.matching.matcher import MatchConfig, MatchInput, lift_map, match_inputs

Method = Callable[[MatchInput, MatchInput], np.ndarray]


def demo2robot_method(config: MatchConfig) -> Method:
    return lambda src, tgt: match_inputs(src, tgt, config).target_to_source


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


def build_methods(names: list[str], ablation: bool, config: MatchConfig) -> dict[str, Method]:
    table: dict[str, Method] = {
        "demo2robot": demo2robot_method(config),
        "pyfm": pyfm_method,
        "nn": feature_nn,
        "hungarian": feature_hungarian,
    }
    unknown = [n for n in names if n not in table]
    if unknown:
        raise ValueError(f"unknown methods: {', '.join(unknown)} (known: {', '.join(table)})")
    methods = {n: table[n] for n in names}
    if ablation:
        fm = config.fmap
        methods["demo2robot-no-entropy"] = demo2robot_method(config.model_copy(update={"fmap": fm.model_copy(update={"entropy": 0.0})}))
        methods["demo2robot-no-sum-to-1"] = demo2robot_method(config.model_copy(update={"fmap": fm.model_copy(update={"sum_to_one": 0.0})}))
        methods["demo2robot-no-new-terms"] = demo2robot_method(
            config.model_copy(update={"fmap": fm.model_copy(update={"entropy": 0.0, "sum_to_one": 0.0})}))
    return methods
