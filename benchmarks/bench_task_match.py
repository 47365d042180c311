"""Matching time of the bundled tasks' template-target pairs: the fast remeshing search against the paper's (the default).

Issue 15 item 10: every pair of the bundled tasks matched in <= 8 s on 2 cores, with no loss. Each
pair goes through what `execute` runs (`candidate_maps`: remesh, basis and every candidate feature set
for both meshes, the fmap fits at each ZoomOut size), cold: a fresh per-process cache and
DEMO2ROBOT_CACHE=off, so no basis or stage is read back. Peer in the same process: the same pair with
the default `match.remesh: paper` (the paper's 5 % edge-length steps, surface check on). Loss is counted on
the keypoints: each step's transfer checked against the target recording's ground truth (right object
and semantic group), for both searches; `--repeats N` adds N-1 draws with the templates perturbed by
1e-12 m (what differs between machines), as benchmarks/bench_keypoints.py does.

Run: .venv/bin/python benchmarks/bench_task_match.py [--tasks a,b] [--repeats 1] [--json F]
"""

from __future__ import annotations

import os

os.environ["DEMO2ROBOT_CACHE"] = "off"  # cold: before the package reads it

import argparse  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from demo2robot.evaluation.execution import check_keypoints  # noqa: E402
from demo2robot.io.recording import read_recording  # noqa: E402
from demo2robot.matching.contact_transfer import candidate_maps, transfer_contact  # noqa: E402
from demo2robot.perception.demo import process_demo  # noqa: E402
from demo2robot.perception.frames import PerceptionConfig  # noqa: E402
from demo2robot.perception.scan import process_scan  # noqa: E402
from demo2robot.recipes.executor import choose_target, recipe_assignment  # noqa: E402
from demo2robot.recipes.schema import load_recipe  # noqa: E402
from demo2robot.simulation.tasks import TASKS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SEARCHES = ("fast", "paper")
GOAL_S = 8.0


def run_search(recipe, demo, scan, search: str, templates) -> tuple[dict, list[dict]]:
    """(seconds per template-target pair, keypoints) with match.remesh = `search`."""
    match = recipe.match.model_copy(update={"remesh": search})
    cache, maps, seconds, keypoints = {}, {}, {}, []
    assigned = recipe_assignment(recipe, demo, scan, templates)
    for step in recipe.steps:
        c = demo.contacts[step.contact]
        t_index = choose_target(scan, templates[c.object], step.target_object, assigned=assigned.get(c.object))
        key = (c.object, t_index)
        if key not in maps:
            t0 = time.perf_counter()
            maps[key] = candidate_maps(cache, ("template", c.object), templates[c.object], ("target", t_index),
                                       scan.objects[t_index], match)
            seconds[f"template {c.object} -> target {t_index}"] = time.perf_counter() - t0
        choice = transfer_contact(maps[key], templates[c.object], scan.objects[t_index], c, match)
        keypoints.append({"step": step.name, "contact": step.contact,
                          "position": scan.objects[t_index].vertices[choice.vertex].tolist()})
    return seconds, keypoints


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--repeats", type=int, default=1, help="draws per task: the first as is, the others perturbed")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    rows = []
    hits = {s: [] for s in SEARCHES}
    rng = np.random.default_rng(0)
    for task in args.tasks.split(","):
        recipe = load_recipe(ROOT / "recipes" / f"{task}.yaml")
        demo = process_demo(read_recording(recipe.path(recipe.demo)), PerceptionConfig())
        scan = process_scan(read_recording(recipe.path(recipe.target)), PerceptionConfig())
        for r in range(args.repeats):
            jitter = 0.0 if r == 0 else 1e-12
            templates = [replace(t, vertices=t.vertices + jitter * rng.standard_normal(t.vertices.shape))
                         for t in demo.templates]
            # alternate which search runs first, so a warm-up or a neighbour's load does not favour one
            order = SEARCHES if r % 2 == 0 else SEARCHES[::-1]
            result = {s: run_search(recipe, demo, scan, s, templates) for s in order}
            for s in SEARCHES:
                checks = check_keypoints(task, recipe.path(recipe.target), result[s][1])
                hits[s] += [c.hit for c in checks]
                result[s] = (result[s][0], [(k["step"], c.hit, c.found_group) for k, c in zip(result[s][1], checks)])
            for pair in result["fast"][0]:
                row = {"task": task, "repeat": r, "pair": pair,
                       **{f"{s}_s": round(result[s][0][pair], 2) for s in SEARCHES},
                       **{f"{s}_keypoints": result[s][1] for s in SEARCHES}}
                rows.append(row)
                print(f"{task} #{r} {pair}: fast {row['fast_s']:.1f} s, paper {row['paper_s']:.1f} s "
                      f"(paper / fast {row['paper_s'] / row['fast_s']:.2f}); keypoints fast "
                      f"{[(k, g) for k, _, g in row['fast_keypoints']]}, paper "
                      f"{[(k, g) for k, _, g in row['paper_keypoints']]}", flush=True)
    fast = [r["fast_s"] for r in rows]
    paper = [r["paper_s"] for r in rows]
    summary = {"pairs": len(rows), "fast_max_s": max(fast), "paper_max_s": max(paper),
               "fast_total_s": round(sum(fast), 1), "paper_total_s": round(sum(paper), 1),
               "paper_over_fast": round(sum(paper) / sum(fast), 2),
               "pairs_within_goal": {s: sum(t <= GOAL_S for t in ts) for s, ts in (("fast", fast), ("paper", paper))},
               "keypoints_right": {s: f"{sum(h)} / {len(h)}" for s, h in hits.items()}}
    print(json.dumps(summary, indent=2))
    if args.json:
        args.json.write_text(json.dumps({"rows": rows, "summary": summary}, indent=2))


if __name__ == "__main__":
    main()
