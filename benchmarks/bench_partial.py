"""Partial scans (issue 15 item 8): the partial functional map against the full-shape solver, on the
same pairs in the same run.

A fixed camera fuses one side of an object. Here each instance's textured mesh is cut to the faces
that 1, 2 or 3 cameras on one side see (evaluation/partial_views.py: 25 deg elevation, 60 deg apart),
and matched:
  full-to-partial:     the whole source onto the target's part (cameras about azimuth 0);
  partial-to-partial:  the source seen from azimuth 0 onto the target seen from azimuth 90 with the
                       same number of cameras (they overlap by a third to two thirds).
Each pair is solved twice, `--partial off` (the full-shape solver, the peer) and `--partial on`
(matching/partial.py), with the default learned features. Score: the semantic AUC of the bench on
the target's seen vertices (labels from the nearest simple_mesh vertex), errors measured on the
whole source. Pairs: ordered pairs of distinct instances within a category.

    .venv/bin/python benchmarks/bench_partial.py [--split val|test] [--categories a,b] [--views 1,2,3]
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from rich.progress import Progress
from scipy.spatial import cKDTree

from demo2robot.datasets.densecorr3d import Instance
from demo2robot.evaluation.metrics import auc, distance_to_groups, semantic_errors
from demo2robot.evaluation.partial_views import seen_part, side_directions
from demo2robot.io.meshes import load_mesh
from demo2robot.matching.matcher import MatchConfig, MatchInput, match_inputs, prepare_input
from demo2robot.matching.partial import PartialConfig
from splits import synthetic_split

DEFAULT_CATEGORIES = "banana,mug,shoe,chair,hammer,quadruped"  # round, handled, mirror-symmetric, legged


@dataclass
class Side:
    item: MatchInput
    to_simple: np.ndarray  # input vertex -> nearest simple_mesh vertex


def side(inst: Instance, views: int, azimuth: float, config: MatchConfig) -> Side:
    color = load_mesh(inst.color_mesh_path)
    simple = inst.simple_mesh
    if views == 0:  # the whole shape, as `demo2robot bench` matches it
        item = prepare_input(simple, config.model_copy(update={"vertices": None}), appearance=color)
        return Side(item, np.arange(simple.n_vertices))
    part = seen_part(color, side_directions(views, azimuth))
    try:  # the fast search; both searches give up on some crops' jagged rims (a mug's, in 40 attempts)
        item = prepare_input(part, config.model_copy(update={"vertices": 1500, "fast_remesh": True}))
    except RuntimeError:  # then the crop as it is
        item = prepare_input(part, config.model_copy(update={"vertices": None}))
    return Side(item, cKDTree(simple.vertices).query(part.vertices)[1])


ORACLE = "group mask"  # full-to-partial only: a mask from the labels, what a better estimate could give


def oracle_t2s(C: np.ndarray, src: Side, tgt: Side, target: Instance, source: Instance) -> np.ndarray:
    """The partial steps with the source mask from the labels: every source vertex of a semantic group
    that the target's part shows (coarse: whole groups, however little of one is seen)."""
    from demo2robot.matching.matcher import lift_map
    from demo2robot.matching.partial import masked_point_maps, partial_zoomout_sizes

    seen_groups = np.unique(target.labels[tgt.to_simple])
    src_labels = source.labels[src.to_simple[src.item.prepared.input_vertex]]
    mask = np.isin(src_labels, seen_groups[seen_groups >= 0]).astype(float)
    ones = np.ones(len(tgt.item.basis.mass))
    C = partial_zoomout_sizes(C, src.item.basis, tgt.item.basis, mask, ones, [MatchConfig().zoomout])[MatchConfig().zoomout]
    t2s, _ = masked_point_maps(C, src.item.basis, tgt.item.basis, mask, ones)
    return lift_map(t2s, src.item.prepared, tgt.item.prepared)


def score(a: Instance, b: Instance, src: Side, tgt: Side, t2s: np.ndarray, dist: np.ndarray) -> float:
    labels = b.labels[tgt.to_simple]
    err = semantic_errors(a.simple_mesh.vertices, a.simple_mesh.faces, a.groups, labels, src.to_simple[t2s], dist)
    return auc(err)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--split", default="val", choices=["val", "test"],
                    help="val: the training set's validation instances (choose here); test: the bench's suite, once")
    ap.add_argument("--categories", default=DEFAULT_CATEGORIES)
    ap.add_argument("--views", default="1,2,3")
    ap.add_argument("--instances", type=int, default=4, help="instances per category (ordered pairs of distinct ones)")
    ap.add_argument("--smoothing", default=str(PartialConfig().smoothing),
                    help="comma-separated heat times of the coverage mask (PartialConfig.smoothing) to compare")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()

    dataset = synthetic_split(args.split)
    by_cat = {c: v[:args.instances] for c, v in dataset.categories(args.split).items() if c in args.categories.split(",")}
    views = [int(v) for v in args.views.split(",")]
    base = MatchConfig(geometric_check=False)  # measured before the check existed (the partial solver never runs it)
    solvers = {"full solver": PartialConfig(mode="off")}
    for x in (float(v) for v in args.smoothing.split(",")):
        solvers[f"partial s={x:g}"] = PartialConfig(mode="auto", smoothing=x)
    cases = [("full-to-full", 0, 0.0, 0, 0.0)]  # the reference: the same pairs, whole shapes
    cases += [("full-to-partial", 0, 0.0, k, 0.0) for k in views] + [("partial-to-partial", k, 0.0, k, 90.0) for k in views]
    rows: dict[tuple[str, int, str], list[float]] = {}
    kinds: dict[tuple[str, int], set[str]] = {}
    t0 = time.perf_counter()
    total = sum(len(v) * (len(v) - 1) for v in by_cat.values()) * len(cases)
    with Progress(transient=True) as bar:
        task = bar.add_task("pairs", total=total)
        for cat, insts in by_cat.items():
            dists = {i.id: distance_to_groups(i.simple_mesh.vertices, i.simple_mesh.faces, i.groups) for i in insts}
            sides: dict[tuple[str, int, float], Side] = {}

            def get(inst, k, az):
                key = (inst.id, k, az)
                if key not in sides:
                    sides[key] = side(inst, k, az, base)
                return sides[key]

            for case, ks, azs, kt, azt in cases:
                for a in insts:
                    for b in insts:
                        if a is b:
                            continue
                        src, tgt = get(a, ks, azs), get(b, kt, azt)
                        for name, partial in solvers.items():
                            r = match_inputs(src.item, tgt.item, base.model_copy(update={"partial": partial}))
                            rows.setdefault((case, kt, name), []).append(score(a, b, src, tgt, r.target_to_source, dists[a.id]))
                            kinds.setdefault((case, kt), set()).add(r.overlap.kind)
                            if name == "full solver" and ks == 0 and kt > 0:
                                t2s = oracle_t2s(r.fmap.C, src, tgt, b, a)
                                rows.setdefault((case, kt, ORACLE), []).append(score(a, b, src, tgt, t2s, dists[a.id]))
                        bar.advance(task)
    seconds = time.perf_counter() - t0
    print(f"split {args.split}, categories {','.join(by_cat)}, {seconds:.0f} s")
    names = [*solvers, ORACLE]
    print(f"{'case':<20} {'views':>5} " + " ".join(f"{n:>14}" for n in names) + "  pairs  solved as")
    out = []
    for case, _, _, k, _ in cases:
        aucs = {n: float(np.mean(rows[(case, k, n)])) if (case, k, n) in rows else float("nan") for n in names}
        print(f"{case:<20} {k:>5} " + " ".join(f"{aucs[n]:>14.3f}" for n in names)
              + f"  {len(rows[(case, k, names[0])]):>5}  {','.join(sorted(kinds[(case, k)]))}")
        out.append({"case": case, "views": k, "auc": aucs, "pairs": len(rows[(case, k, names[0])])})
    if args.json:
        args.json.write_text(json.dumps({"split": args.split, "categories": list(by_cat), "seconds": seconds,
                                         "rows": out}, indent=1))


if __name__ == "__main__":
    main()
