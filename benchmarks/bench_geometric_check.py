"""The geometric check (matching/geometric_check.py, issue 15 items 3 and 7), chosen on the VALIDATION splits.

Per ordered pair without self-pairs: the learned map (the colour backbone, the shipped refiner, the
paper's per-vertex scale, no check), the HKS/WKS map in the same solver, and `match`'s default with
the check, all through the product's `match_inputs`. For each of the two maps it records the
residuals (geometric_check.feature_residual) of the learned features, of the HKS + WKS the check
compares (raw) and of each mesh's WKS standardised on it (std-wks: tried on 2026-12-25, better on
all three validation splits, worse on test, not shipped), so the rule's bounds can be swept offline
on the same maps:

    take the HKS/WKS map where  r_geo(HKS/WKS map) < margin x r_geo(learned map)
                           and  r_learned(HKS/WKS map) < slack x r_learned(learned map)

The shipped rule (raw, margin 1, geometric_check.LEARNED_SLACK) must give the product's own row
exactly: the script counts the pairs where the offline rule and `match` disagree (0 expected). Choose on `--split
val` (the training set's validation instances), `--split val-held-out` and `--split
val-held-out-wide` (the held-out categories drawn at the training seed and again at seed 2);
`--split test` scores the bench's suite, once.

    .venv/bin/python benchmarks/bench_geometric_check.py --split val|val-held-out[-wide]|test [--self-pairs]
        [--pictures DIR] [--json F]
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from demo2robot.evaluation.bench import _Prepared, semantic_scorer
from demo2robot.evaluation.metrics import auc, distance_to_groups
from demo2robot.features.config import FeatureConfig
from demo2robot.geometry.descriptors import geometric_features
from demo2robot.geometry.spectral import SpectralBasis
from demo2robot.io.meshes import load_mesh
from demo2robot.matching.geometric_check import LEARNED_SLACK, feature_residual
from demo2robot.matching.matcher import MatchConfig, match_inputs
from splits import listed_as, synthetic_split

MARGINS = (1.0, 0.99, 0.95, 0.9, 0.85)
SLACKS = (2.0, 4.0, 6.0, 10.0, float("inf"))
DESCRIPTORS = ("raw", "std-wks")  # the shipped check's HKS + WKS; standardised WKS (not shipped)


def standardised_wks(basis: SpectralBasis, n_per_type: int) -> np.ndarray:
    """The mesh's WKS, each column with area-weighted mean 0 and standard deviation 1 on the mesh:
    an instance's size and proportions move a descriptor's level and spread, not where it is high."""
    f, mass = geometric_features(basis, "wks", n_per_type), basis.mass
    centred = f - (mass @ f) / mass.sum()
    spread = np.sqrt((mass @ centred ** 2) / mass.sum())
    return centred / np.where(spread > 0, spread, 1.0)


def pair_rows(split: str, categories: list[str] | None, say, self_pairs: bool = False,
              pictures: Path | None = None) -> list[dict]:
    """One row per ordered pair; with `pictures`, the pair the check gained most on drawn both ways."""
    dataset = synthetic_split(split)
    by_cat = dataset.categories(listed_as(split))
    if categories:
        by_cat = {c: by_cat[c] for c in categories}
    held = dataset.held_out()
    plain = MatchConfig(vertices=None, geometric_check=False)
    shipped = MatchConfig(vertices=None)
    prepared = _Prepared(plain)
    learned, geometric = FeatureConfig(kind="colour"), FeatureConfig(kind="geometric")
    colour: dict[str, object] = {}

    def ref(inst):
        def load():
            if inst.id not in colour:
                colour[inst.id] = load_mesh(inst.color_mesh_path)
            return inst.simple_mesh, colour[inst.id]
        return inst.id, load

    rows, best = [], None
    for cat, instances in by_cat.items():
        for a in instances:
            dist = distance_to_groups(a.simple_mesh.vertices, a.simple_mesh.faces, a.groups)
            for b in instances:
                if a.id == b.id and not self_pairs:
                    continue
                score = semantic_scorer(a, b, dist)
                ls, lt = prepared.get(learned, *ref(a)), prepared.get(learned, *ref(b))
                gs, gt = prepared.get(geometric, *ref(a)), prepared.get(geometric, *ref(b))
                by_l, by_g, product = match_inputs(ls, lt, plain), match_inputs(gs, gt, plain), match_inputs(ls, lt, shipped)
                mass = lt.basis.mass
                judged = [standardised_wks(x.basis, shipped.features.descriptors_per_type) for x in (ls, lt)]
                row = {"category": cat, "held_out": cat in held, "self": a.id == b.id, "pair": f"{a.name} -> {b.name}",
                       "auc_learned": auc(score(by_l.target_to_source)), "auc_geometric": auc(score(by_g.target_to_source)),
                       "auc_check": auc(score(product.target_to_source)), "check_kept": product.check.kept}
                for name, res in (("learned", by_l), ("geometric", by_g)):
                    t2s = res.remeshed_target_to_source
                    row[f"r_learned@{name}"] = feature_residual(ls.features, lt.features, t2s, mass)
                    row[f"r_raw@{name}"] = feature_residual(gs.features, gt.features, t2s, mass)
                    row[f"r_std-wks@{name}"] = feature_residual(*judged, t2s, mass)
                rows.append(row)
                gain = row["auc_check"] - row["auc_learned"]
                if pictures is not None and (best is None or gain > best[0]):
                    best = (gain, row, a, b, by_l.target_to_source, product.target_to_source)
                say(f"{cat} {row['pair']}: learned {row['auc_learned']:.3f}, HKS/WKS {row['auc_geometric']:.3f}, "
                    f"match {row['auc_check']:.3f} ({row['check_kept']})")
    if best is not None:
        from demo2robot.viz.correspondence import render_correspondence
        _, row, a, b, learned_map, checked_map = best
        pictures.mkdir(parents=True, exist_ok=True)
        for name, t2s, score in (("learned", learned_map, row["auc_learned"]), ("check", checked_map, row["auc_check"])):
            title = f"{row['pair']}: {'learned map alone' if name == 'learned' else 'match with the check'} (AUC {score:.2f})"
            say(f"picture: {render_correspondence(a.simple_mesh, b.simple_mesh, t2s, pictures / f'{split}_{name}.png', title)}")
    return rows


def takes_geometric(row: dict, margin: float, slack: float, descriptors: str = "raw") -> bool:
    return (row[f"r_{descriptors}@geometric"] < margin * row[f"r_{descriptors}@learned"]
            and row["r_learned@geometric"] < slack * row["r_learned@learned"])


def summary(rows: list[dict], pick) -> tuple[float, float | None, dict[str, float]]:
    """(All, held-out or None, per category): categories average their pairs, All the categories."""
    cats: dict[str, list[float]] = defaultdict(list)
    for r in rows:
        cats[r["category"]].append(r[f"auc_{pick(r)}"])
    per = {c: float(np.mean(v)) for c, v in cats.items()}
    held = [per[c] for c in {r["category"] for r in rows if r["held_out"]}]
    return float(np.mean(list(per.values()))), (float(np.mean(held)) if held else None), per


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="val", choices=["val", "val-held-out", "val-held-out-wide", "test"])
    ap.add_argument("--categories", default=None, help="comma-separated subset")
    ap.add_argument("--self-pairs", action="store_true",
                    help="also match each shape to itself: the paper's n^2 figures beside the n(n-1) ones")
    ap.add_argument("--json", type=Path, default=None, help="also write the per-pair rows here")
    ap.add_argument("--pictures", type=Path, default=None,
                    help="folder: the pair the check gained most on, its learned map and match's (PNG each)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    every = pair_rows(args.split, args.categories.split(",") if args.categories else None,
                      lambda s: print(s, flush=True), args.self_pairs, args.pictures)
    rows = [r for r in every if not r["self"]]
    print(f"\n{args.split} split, {len(rows)} ordered pairs without self-pairs, {time.perf_counter() - t0:.0f} s")

    def line(name: str, pick) -> None:
        a, h, per = summary(rows, pick)
        held = f"  held-out {h:.4f}" if h is not None else ""
        print(f"{name:34s} All {a:.4f}{held}  " + ", ".join(f"{c} {v:.3f}" for c, v in per.items()))

    line("learned, no check", lambda r: "learned")
    line("HKS/WKS", lambda r: "geometric")
    line("match (the check, shipped)", lambda r: "check")
    line("best of the two (oracle)", lambda r: max(("learned", "geometric"), key=lambda m: r[f"auc_{m}"]))
    for key in DESCRIPTORS:
        for margin in MARGINS:
            for slack in SLACKS:
                line(f"{key}, margin {margin:g}, slack {slack:g}",
                     lambda r, m=margin, s=slack, d=key: "geometric" if takes_geometric(r, m, s, d) else "learned")
    if args.self_pairs:
        for name, pick in (("learned, no check", "learned"), ("HKS/WKS", "geometric"), ("match (the check)", "check")):
            a, h, _ = summary(every, lambda r, p=pick: p)
            print(f"n^2 (self-pairs in): {name:20s} All {a:.4f}" + (f"  held-out {h:.4f}" if h is not None else ""))
    offline = ["hks-wks" if takes_geometric(r, 1.0, LEARNED_SLACK) else "features" for r in rows]
    differ = sum(o != r["check_kept"] for o, r in zip(offline, rows))
    print(f"the HKS/WKS map kept in {offline.count('hks-wks')} of {len(rows)} pairs; "
          f"offline rule and match disagree on {differ} pairs (0 expected)")
    if args.json:
        args.json.write_text(json.dumps(every, indent=1))


if __name__ == "__main__":
    main()
