"""Choosing the learned + geometric mix and the refiner checkpoint on the VALIDATION split.

The training set's validation instances (generator seed 1, 4 per category, never trained on; the
test suite is seed 0) are matched within each category, ordered pairs without self-pairs, by the
default pipeline (constrained functional map, ZoomOut to 50) with the learned features of each
checkpoint mixed with HKS/WKS at each `geometric_weight`, beside geometric features alone (the
peer in the same run). Prints one row per setting (All AUC / Err) and the best.

    .venv/bin/python benchmarks/bench_feature_mix.py --checkpoints demo2robot/models/refiner-colour.pt,NEW.pt
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from demo2robot.datasets.densecorr3d import DenseCorr3D
from demo2robot.evaluation.bench import run_dataset
from demo2robot.evaluation.methods import BenchMethod, demo2robot_method
from demo2robot.features.config import FeatureConfig
from demo2robot.matching.matcher import MatchConfig
from demo2robot.training.data import synthetic_training_set


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--checkpoints", default="demo2robot/models/refiner-colour.pt",
                    help="comma-separated refiner checkpoints (colour backbone)")
    ap.add_argument("--weights", default="0,0.33,0.5,0.67,0.8", help="comma-separated geometric_weight values")
    ap.add_argument("--instances", type=int, default=14, help="training-set instances per category (4 validate)")
    ap.add_argument("--categories", default=None, help="comma-separated subset")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args()

    dataset = DenseCorr3D(synthetic_training_set(args.instances).root)
    config = MatchConfig(vertices=None, geometric_check=False)  # the sweep ran before the check existed
    plain = demo2robot_method(config)
    methods = {"geometric": BenchMethod(plain, FeatureConfig(kind="geometric"))}
    for ckpt in args.checkpoints.split(","):
        for w in (float(x) for x in args.weights.split(",")):
            methods[f"{Path(ckpt).stem} w={w:g}"] = BenchMethod(plain, FeatureConfig(kind="colour", checkpoint=ckpt,
                                                                                       geometric_weight=w, fmap_norm="column"))
    t0 = time.perf_counter()
    result = run_dataset("val", dataset, methods, config, args.categories.split(",") if args.categories else None,
                         split="val")
    rows = {name: {"auc": r.all.auc, "err": r.all.err, "pairs": sum(c.pairs for c in r.categories.values()),
                   "categories": {c: round(s.auc, 4) for c, s in r.categories.items()}}
            for name, r in result.report.methods.items()}
    print(f"validation split ({dataset.root.name}), pairs without self-pairs, {time.perf_counter() - t0:.0f} s")
    for name, row in rows.items():
        print(f"{name:40s} All AUC {row['auc']:.4f}  Err {row['err']:.2f}  ({row['pairs']} pairs)")
    best = max((n for n in rows if n != "geometric"), key=lambda n: rows[n]["auc"])
    print(f"best learned setting: {best} ({rows[best]['auc']:.4f}; geometric alone {rows['geometric']['auc']:.4f})")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
