"""`demo2robot match` end to end on two textured meshes (~2000 remeshed vertices each).

Prints the wall time of the default pipeline (offline backbone + shipped refiner + constrained
functional map) per stage, its peak resident memory, and the ratio against pyFM's standard
recipe (WKS descriptors, fit, ZoomOut: the field's usual shape-only matcher) run on the same
remeshed pair in the same process. With --dinov2 it also times DINOv2-base on the CPU, with
randomly initialised weights of the real architecture (same compute; no download needed).
Each mesh is fresh for every repeat (operator cache off), as for a user's first match.

Run: .venv/bin/python benchmarks/bench_match.py [--repeats 3] [--dinov2]
"""

from __future__ import annotations

import argparse
import os
import resource
import tempfile
import time
import warnings

os.environ["DEMO2ROBOT_CACHE"] = "off"  # time the operators too, as a first match would

import numpy as np

from demo2robot.datasets.synthetic.categories import CATEGORIES
from demo2robot.datasets.synthetic.generate import make_instance
from demo2robot.features.config import FeatureConfig
from demo2robot.matching.matcher import MatchConfig, match_meshes


def pyfm_match(src, tgt):
    import pyFM.functional
    import pyFM.mesh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m1 = pyFM.mesh.TriMesh(src.vertices, src.faces)
        m2 = pyFM.mesh.TriMesh(tgt.vertices, tgt.faces)
        model = pyFM.functional.FunctionalMapping(m1, m2)
        model.preprocess(n_descr=100, descr_type="WKS", subsample_step=5, k_process=60)
        model.fit(K=(35, 35), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=0)
        model.zoomout_refine(nit=15, step=1)
        return model.get_p2p()


def best_of(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--category", default="banana")
    ap.add_argument("--dinov2", action="store_true", help="also time DINOv2-base (random weights) on the CPU")
    args = ap.parse_args()
    cat = CATEGORIES[args.category]
    source, target = make_instance(cat, 0).color_mesh, make_instance(cat, 1).color_mesh
    config = MatchConfig()
    match_meshes(source, target, config)  # warm-up: imports, checkpoint load
    wall, result = best_of(lambda: match_meshes(source, target, config), args.repeats)
    stages = {k: round(v, 3) for k, v in result.timings.items()}
    print(f"pair: {args.category} 0 -> 1, input {source.n_vertices} / {target.n_vertices} vertices, "
          f"remeshed {result.source.mesh.n_vertices} / {result.target.mesh.n_vertices}")
    print(f"features: {result.features.model_dump()}")
    print(f"demo2robot match (default): {wall:.2f} s wall (best of {args.repeats}); stages {stages}")
    src_r, tgt_r = result.source.mesh, result.target.mesh
    peer, _ = best_of(lambda: pyfm_match(src_r, tgt_r), args.repeats)
    print(f"pyFM (WKS, fit 35, ZoomOut to 50) on the same remeshed pair: {peer:.2f} s -> ratio ours / pyFM = {wall / peer:.2f}x")
    bare, _ = best_of(lambda: match_meshes(source, target, config.model_copy(update={"geometric_check": False})),
                      args.repeats)
    print(f"demo2robot match --no-geometric-check: {bare:.2f} s -> the check costs {wall - bare:.2f} s "
          f"({wall / bare:.2f}x; it kept the {result.check.kept} map here)")
    geo, _ = best_of(lambda: match_meshes(source, target, MatchConfig(features="geometric")), args.repeats)
    print(f"demo2robot match --features geometric: {geo:.2f} s -> learned / geometric = {wall / geo:.2f}x")
    if args.dinov2:
        from transformers import Dinov2Config, Dinov2Model

        with tempfile.TemporaryDirectory() as folder:
            Dinov2Model(Dinov2Config()).save_pretrained(folder)  # the dinov2-base architecture
            dcfg = MatchConfig(features=FeatureConfig(kind="dinov2", weights=folder))
            match_meshes(source, target, dcfg)
            dw, dres = best_of(lambda: match_meshes(source, target, dcfg), args.repeats)
            print(f"dinov2-base (random weights, lifted features, no refiner): {dw:.2f} s; stages "
                  f"{ {k: round(v, 3) for k, v in dres.timings.items()} } -> ratio to default {dw / wall:.2f}x")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    print(f"peak resident memory of this process (everything above): {peak:.2f} GB")


if __name__ == "__main__":
    main()
