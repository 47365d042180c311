"""Choosing the orientation-preserving term's weight (issue 15 item 6) on the VALIDATION split.

Ren et al. 2018's term (matching/fmap.py, FmapConfig.orientation) tells a map from its mirror image,
which intrinsic descriptors cannot: a shoe's left side onto its right, a quadruped's left legs onto
its right. The training set's validation instances (generator seed 1, 4 per category, never trained
on; ordered pairs without self-pairs) are matched by the default pipeline at each weight, for the
geometric (HKS/WKS) and the learned + geometric features; the weight-0 rows are the peer in the same
run. Prints All AUC and the bilaterally symmetric categories' AUC per setting.

    .venv/bin/python benchmarks/bench_orientation.py [--weights 0,1e-3,1e-2,1e-1] [--split val|test]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from demo2robot.evaluation.bench import run_dataset
from demo2robot.evaluation.methods import BenchMethod, demo2robot_method
from demo2robot.features.config import FeatureConfig
from demo2robot.matching.fmap import FmapConfig
from demo2robot.matching.matcher import MatchConfig
from splits import synthetic_split

SYMMETRIC = ("shoe", "chair", "quadruped", "mug", "hammer")  # left/right parts, one mirror plane
MIX = 0.99  # the learned + geometric weight chosen on validation (benchmarks/RESULTS.md)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", default="0,1e-3,1e-2,1e-1", help="comma-separated FmapConfig.orientation values")
    ap.add_argument("--features", default="geometric,plus-geometric", help="geometric and/or plus-geometric")
    ap.add_argument("--split", default="val", choices=["val", "test"],
                    help="val: the training set's validation instances (choose here); test: the bench's suite, once")
    ap.add_argument("--categories", default=None, help="comma-separated subset")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args()

    dataset = synthetic_split(args.split)
    features = {"geometric": FeatureConfig(kind="geometric"),
                "plus-geometric": FeatureConfig(kind="colour", geometric_weight=MIX)}
    methods = {}
    for kind in args.features.split(","):
        for w in (float(x) for x in args.weights.split(",")):
            # no geometric check: the sweep ran before it existed, and it would swap in HKS/WKS maps
            config = MatchConfig(vertices=None, fmap=FmapConfig(orientation=w), geometric_check=False)
            methods[f"{kind} orientation={w:g}"] = BenchMethod(demo2robot_method(config), features[kind])
    t0 = time.perf_counter()
    result = run_dataset(args.split, dataset, methods, MatchConfig(vertices=None),
                         args.categories.split(",") if args.categories else None, split=args.split)
    rows = {name: {"auc": r.all.auc, "err": r.all.err, "held_out_auc": r.held_out.auc if r.held_out else None,
                   "pairs": sum(c.pairs for c in r.categories.values()),
                   "categories": {c: round(s.auc, 4) for c, s in r.categories.items()}}
            for name, r in result.report.methods.items()}
    print(f"{args.split} split ({dataset.root.name}), pairs without self-pairs, {time.perf_counter() - t0:.0f} s")
    for name, row in rows.items():
        sym = ", ".join(f"{c} {a:.3f}" for c, a in row["categories"].items() if c in SYMMETRIC)
        held = f", held-out {row['held_out_auc']:.4f}" if row["held_out_auc"] is not None else ""
        print(f"{name:36s} All AUC {row['auc']:.4f}{held}  Err {row['err']:.2f}  ({row['pairs']} pairs); {sym}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
