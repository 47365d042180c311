"""Feature scale and the functional map's term weights (issue 15 item 2), chosen on the VALIDATION split.

Before this sweep the project fed the solver features whose channels each had unit area-norm,
scaled so the squared norms sum to 32 (`FeatureConfig.fmap_norm = "column"`), and scaled the
Laplacian term by the sum of its entries (`FmapConfig.eigenvalues = "sum"`). The paper feeds
per-vertex unit-length features ("vertex"); "max" divides each mesh's eigenvalues by its own
largest (the authors' code divides both by one shared largest, which is not measured here). With unit rows the descriptor term sums to the surface area (about 0.1 at the
paper's 0.3 m scale) instead of 32, so the paper's weights then weigh the Laplacian, entropy and
sum-to-1 terms some 300x more against it. Each variant is scored on the training set's validation
instances (generator seed 1, 4 per category, never trained on; ordered pairs without self-pairs),
with the pre-sweep settings' row ("column") as the peer in the same run.

A variant is `NORM[:key=value...]`: NORM is column, vertex (unit rows) or auto (what `match` does by
default: features.extract.fmap_norm_of); keys m (multiplies alpha, entropy and sum-to-1: the balance
against the descriptor term, which commutativity shares), eig (sum|max), alpha, beta, ent, sum
(absolute weights, applied after m), w (the HKS/WKS share beside the learned features,
FeatureConfig.geometric_weight; scaled by the same NORM as the learned block), check (1: with
`match`'s geometric check, MatchConfig.geometric_check; every row is without it unless named); eig is
sum unless named, but for auto.

    .venv/bin/python benchmarks/bench_feature_scale.py [--features learned] [--variants column,vertex:m=0.01,...]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from demo2robot.evaluation.bench import run_dataset
from demo2robot.evaluation.methods import BenchMethod, demo2robot_method
from demo2robot.features.config import MIXED_GEOMETRIC_WEIGHT, FeatureConfig
from demo2robot.matching.fmap import FmapConfig
from demo2robot.matching.matcher import MatchConfig
from splits import listed_as, synthetic_split

DEFAULT_VARIANTS = ",".join(
    [f"column:m={m:g}" for m in (0.01, 0.1, 1, 10, 100)]
    + [f"vertex:m={m:g}" for m in (1e-4, 1e-3, 0.01, 0.1, 1, 10)]
    + ["column:eig=max", "vertex:eig=max"]
)
FEATURES = {
    "learned": lambda norm: FeatureConfig(kind="colour", fmap_norm=norm),
    "plus-geometric": lambda norm: FeatureConfig(kind="colour", geometric_weight=MIXED_GEOMETRIC_WEIGHT, fmap_norm=norm),
    "geometric": lambda norm: FeatureConfig(kind="geometric", fmap_norm=norm),
}
KEYS = {"alpha": "alpha", "beta": "beta", "ent": "entropy", "sum": "sum_to_one"}


def parse_variant(spec: str) -> tuple[str, FmapConfig, float | None, bool]:
    """(norm, solver settings, HKS/WKS share or None, geometric check) of one `NORM[:key=value...]` spec."""
    norm, *pairs = spec.split(":")
    if norm not in ("auto", "column", "vertex"):
        raise SystemExit(f"variant {spec!r}: the norm is auto, column or vertex, not {norm!r}")
    base = FmapConfig()
    # column and vertex rows name every setting they differ in; auto is the product's default fit
    values: dict[str, object] = {} if norm == "auto" else {"eigenvalues": "sum"}
    m, w, checked = 1.0, None, False
    for pair in pairs:
        key, _, value = pair.partition("=")
        if key == "m":
            m = float(value)
        elif key == "w":
            w = float(value)
        elif key == "check":
            if value not in ("0", "1"):
                raise SystemExit(f"variant {spec!r}: check is 0 or 1, not {value!r}")
            checked = value == "1"
        elif key == "eig":
            values["eigenvalues"] = value
        elif key in KEYS:
            values[KEYS[key]] = float(value)
        else:
            raise SystemExit(f"variant {spec!r}: unknown key {key!r} (m, w, check, eig, {', '.join(KEYS)})")
    scaled = {"alpha": base.alpha * m, "entropy": base.entropy * m, "sum_to_one": base.sum_to_one * m}
    return norm, FmapConfig(**{**scaled, **values}), w, checked


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--features", default="learned", choices=sorted(FEATURES))
    ap.add_argument("--variants", default=DEFAULT_VARIANTS, help="comma-separated NORM[:key=value...] specs")
    ap.add_argument("--split", default="val", choices=["val", "val-held-out", "val-held-out-wide", "test"],
                    help="val: the training set's validation instances, val-held-out(-wide): the held-out categories "
                         "drawn at the training seed (and at seed 2; choose on these); test: the bench's suite, once")
    ap.add_argument("--categories", default=None, help="comma-separated subset")
    ap.add_argument("--with-geometric", action="store_true",
                    help="also an HKS/WKS row at the product's settings (the goal's peer in the same run)")
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args()

    dataset = synthetic_split(args.split)
    specs = args.variants.split(",")
    if "column" not in specs:  # the shipped settings: the peer every row is read against
        specs.insert(0, "column")
    methods = {}
    for spec in specs:
        norm, fmap, w, checked = parse_variant(spec)
        features = FEATURES[args.features](norm)
        if w is not None:
            features = features.model_copy(update={"geometric_weight": w})
        methods[spec] = BenchMethod(demo2robot_method(MatchConfig(vertices=None, fmap=fmap, geometric_check=checked)),
                                    features)
    if args.with_geometric:
        methods["hks-wks"] = BenchMethod(demo2robot_method(MatchConfig(vertices=None)), FeatureConfig(kind="geometric"))
    t0 = time.perf_counter()
    result = run_dataset(args.split, dataset, methods, MatchConfig(vertices=None),
                         args.categories.split(",") if args.categories else None,
                         split=listed_as(args.split))
    rows = {name: {"auc": r.all.auc, "err": r.all.err, "held_out_auc": r.held_out.auc if r.held_out else None,
                   "pairs": sum(c.pairs for c in r.categories.values()),
                   "all_with_self": r.all_with_self.auc if r.all_with_self else None,
                   "held_out_with_self": r.held_out_with_self.auc if r.held_out_with_self else None,
                   "categories": {c: round(s.auc, 4) for c, s in r.categories.items()}}
            for name, r in result.report.methods.items()}
    peer = rows["column"]["auc"]
    print(f"{args.split} split ({dataset.root.name}), {args.features} features, pairs without self-pairs, "
          f"{time.perf_counter() - t0:.0f} s")
    for name, row in rows.items():
        h = row["held_out_auc"]
        held = f", held-out {h:.4f}" if h is not None and h == h else ""  # the validation split holds none out
        cats = ", ".join(f"{c} {a:.3f}" for c, a in row["categories"].items())
        n2 = f", n^2 {row['all_with_self']:.4f}" if row["all_with_self"] is not None else ""
        print(f"{name:28s} All AUC {row['auc']:.4f} ({row['auc'] - peer:+.4f} vs column){held}{n2}  Err {row['err']:.2f}"
              f"  ({row['pairs']} pairs); {cats}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    main()
