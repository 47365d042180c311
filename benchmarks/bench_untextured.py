"""Untextured articulated bodies: the solver's settings against pyFM (issue 15 item 11).

Generates the articulated set (datasets/synthetic/articulated.py: humanoids and quadrupeds, near-
and non-isometric pairs, exact vertex ground truth), prepares every mesh once (remesh, basis) and
scores each variant of the untextured pipeline beside pyFM's standard recipe (WKS, fit, ZoomOut)
in the same process: mean geodesic error / sqrt(area) per category, the ratio to pyFM, how many
pairs end above 0.3 (arms taken for legs, head for tail) and how many maps are mirror images
(`orientation_kept` under 0.5: the left/right flips, 0.1-0.25 of error on these bodies).

    .venv/bin/python benchmarks/bench_untextured.py --seed 100            # validation (choose here)
    .venv/bin/python benchmarks/bench_untextured.py --seed 0 --variants default,untextured-fit,pyfm  # test, once
    .venv/bin/python benchmarks/bench_untextured.py --seed 100 --target-winding reversed|mixed  # targets wound wrong
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from demo2robot.datasets.synthetic.articulated import ARTICULATED_VERSION, write_articulated_pairs
from demo2robot.evaluation.metrics import geodesic_errors
from demo2robot.evaluation.methods import pyfm_method
from demo2robot.evaluation.pairs import ground_truth_rows, read_pairs
from demo2robot.features.config import FeatureConfig
from demo2robot.geometry.mesh import Mesh
from demo2robot.io.meshes import load_mesh
from demo2robot.matching.local_quality import orientation_kept
from demo2robot.matching.matcher import MatchConfig, match_inputs, prepare_input, untextured_fit, with_features

FLIP = 0.3


def variants() -> dict[str, tuple[MatchConfig, FeatureConfig | None]]:
    base = MatchConfig(features=FeatureConfig(kind="geometric"))
    fm = base.fmap

    def fmap(**kw) -> MatchConfig:
        return base.model_copy(update={"fmap": fm.model_copy(update=kw)})

    table = {
        "default": (base, None),  # the paper's fit (k = 10, no orientation term), what textured pairs get
        "untextured-fit": (base.model_copy(update={"fmap": untextured_fit(fm)}), None),  # what `auto` gives these
        "k20": (fmap(k=20), None),
        "k35": (fmap(k=35), None),
        "zoom100": (base.model_copy(update={"zoomout": 100}), None),
        "no-new-terms": (fmap(entropy=0.0, sum_to_one=0.0), None),
        "wks": (base, FeatureConfig(kind="wks")),
        "desc32": (base, FeatureConfig(kind="geometric", descriptors_per_type=32)),
    }
    for k in (10, 20):  # the orientation grid the untextured fit was chosen from
        for w in (1e-5, 1e-4, 1e-3):
            table[f"k{k}-o{w:g}"] = (fmap(k=k, orientation=w), None)
    table["pyfm"] = (base, None)
    return table


def rewound(mesh: Mesh, winding: str) -> Mesh:
    """`mesh` with its faces wound inward ("reversed") or 40 % of them, drawn from the vertex count
    ("mixed"); "as-is" returns it unchanged."""
    if winding == "as-is":
        return mesh
    flip = np.ones(mesh.n_faces, bool)
    if winding == "mixed":
        flip = np.random.default_rng(mesh.n_vertices).random(mesh.n_faces) < 0.4
    faces = mesh.faces.copy()
    faces[flip] = faces[flip][:, [0, 2, 1]]
    return replace(mesh, faces=faces)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=100, help="100: validation; 0: test (score once)")
    ap.add_argument("--pairs-per-category", type=int, default=6)
    ap.add_argument("--variants", default=None, help="comma-separated (default: all)")
    ap.add_argument("--root", type=Path, default=None, help="where the set is written (default outputs/datasets/...)")
    ap.add_argument("--target-winding", choices=("as-is", "reversed", "mixed"), default="as-is",
                    help="wind each target's faces inward, or 40 %% of them (seeded), before matching: meshes "
                         "from other tools come so, and the orientation term reads the winding")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    table = variants()
    names = args.variants.split(",") if args.variants else list(table)
    unknown = [n for n in names if n not in table]
    if unknown:
        raise SystemExit(f"unknown variants: {unknown} (known: {', '.join(table)})")
    root = args.root or Path("outputs/datasets") / f"articulated-v{ARTICULATED_VERSION}-s{args.seed}-p{args.pairs_per_category}"
    pairs_file = root / "pairs.txt"
    if not pairs_file.exists():
        write_articulated_pairs(root, args.seed, args.pairs_per_category)
    specs = read_pairs(pairs_file)

    meshes, given, inputs = {}, {}, {}  # as in the file; as the matcher is given it
    targets = {s.target for s in specs}

    def prepared(path: Path, name: str):
        config, fc = table[name]
        if path not in meshes:
            meshes[path] = load_mesh(path)
            given[path] = rewound(meshes[path], args.target_winding) if path in targets else meshes[path]
            inputs[path, "base"] = prepare_input(given[path], MatchConfig(features=FeatureConfig(kind="geometric")))
        key = (path, (fc or config.features).model_dump_json())
        if key not in inputs:
            inputs[key] = with_features(inputs[path, "base"], given[path], fc or config.features)
        return inputs[key]

    errors: dict[str, dict[str, list[float]]] = {n: {} for n in names}
    seconds = {n: 0.0 for n in names}
    mirrored = {n: 0 for n in names}
    for i, spec in enumerate(specs):
        for name in names:
            src, tgt = prepared(spec.source, name), prepared(spec.target, name)
            t0 = time.perf_counter()
            if name == "pyfm":
                t2s = pyfm_method(src, tgt)
            else:
                t2s = match_inputs(src, tgt, table[name][0]).target_to_source
            seconds[name] += time.perf_counter() - t0
            # the files' own winding, the truth's, whatever the matcher was given
            source = meshes[spec.source]
            mirrored[name] += orientation_kept(source.vertices, source.faces, meshes[spec.target].faces, t2s) < 0.5
            s_rows, t_rows = ground_truth_rows(spec, source.n_vertices, meshes[spec.target].n_vertices)
            keep = np.linspace(0, len(s_rows) - 1, 1000).astype(int)
            err = float(np.mean(geodesic_errors(source.vertices, source.faces, t2s[t_rows[keep]], s_rows[keep])))
            errors[name].setdefault(spec.name, []).append(err)
        print(f"[{i + 1}/{len(specs)}] {spec.name}: " + "  ".join(f"{n} {errors[n][spec.name][-1]:.3f}" for n in names),
              flush=True)

    cats = list(dict.fromkeys(s.name for s in specs))
    ref = "pyfm" if "pyfm" in names else None
    print(f"\nmean geodesic error / sqrt(area), seed {args.seed}; pairs above {FLIP} in brackets")
    print(f"{'variant':<20}" + "".join(f"{c[:22]:>24}" for c in cats) + f"{'All':>16}{'x pyFM':>8}{'mirror':>8}{'s/pair':>8}")
    summary = {}
    for n in names:
        allv = [e for c in cats for e in errors[n][c]]
        row = {c: float(np.mean(errors[n][c])) for c in cats}
        row["All"] = float(np.mean(allv))
        row["above_0.3"] = int(sum(e > FLIP for e in allv))
        row["mirror_images"] = int(mirrored[n])
        summary[n] = row
        ratio = row["All"] / np.mean([e for c in cats for e in errors[ref][c]]) if ref else float("nan")
        cells = "".join(f"{row[c]:>18.3f} [{sum(e > FLIP for e in errors[n][c])}]  " for c in cats)
        print(f"{n:<20}{cells}{row['All']:>10.3f} [{row['above_0.3']}]{ratio:>8.2f}{mirrored[n]:>8d}{seconds[n] / len(specs):>8.2f}")
    if args.json:
        args.json.write_text(json.dumps({"seed": args.seed, "summary": summary, "errors": errors}, indent=1))


if __name__ == "__main__":
    main()
