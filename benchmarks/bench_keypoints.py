"""How reliably the contact keypoints transfer: the `execute` transfer (candidate maps, per-keypoint map
choice, patch transfer) on the bundled recordings, repeated with the templates perturbed at the 1e-12 m
level (what differs between machines and thread schedules before the fusion's rounding). Remeshing
turns such differences into different meshes, so each repeat is an independent draw of the matcher's
result; the hit rate over repeats is the figure to trust, not one run's.

Per keypoint: right object and semantic group on the synthetic target (ground truth from the target
recording). Goal (issue 6): at least 90 % of keypoints. Peers in the same runs: each single map's
image of the contact vertex (the transfer before the per-keypoint choice and the patch).

Run: .venv/bin/python benchmarks/bench_keypoints.py [--repeats 3] [--tasks a,b] [--json]
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np

from demo2robot.evaluation.execution import check_keypoints
from demo2robot.io.recording import read_recording
from demo2robot.perception.demo import process_demo
from demo2robot.perception.frames import PerceptionConfig
from demo2robot.perception.scan import process_scan
from demo2robot.recipes.executor import candidate_maps, choose_target, transfer_contact
from demo2robot.recipes.schema import load_recipe
from demo2robot.simulation.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]


def transfers(recipe, demo, scan, rng, jitter: float) -> list[dict]:
    """Every step's keypoint through the execute transfer, templates perturbed by `jitter` m (0: as is)."""
    cache, maps, out = {}, {}, []
    templates = [replace(t, vertices=t.vertices + jitter * rng.standard_normal(t.vertices.shape)) for t in demo.templates]
    for step in recipe.steps:
        c = demo.contacts[step.contact]
        t_index = choose_target(scan, templates[c.object], step.target_object)
        key = (c.object, t_index)
        if key not in maps:
            maps[key] = candidate_maps(cache, ("template", c.object), templates[c.object], ("target", t_index),
                                       scan.objects[t_index], recipe.match)
        choice = transfer_contact(maps[key], templates[c.object], scan.objects[t_index], c, recipe.match.transfer_radius)
        target = scan.objects[t_index].vertices
        out.append({"step": step.name, "contact": step.contact, "features": choice.features,
                    "position": target[choice.vertex].tolist(),
                    # peers in the same run: one map's image of the contact vertex, as before this transfer
                    "peers": {kind: target[m.source_to_target[c.vertex]].tolist() for kind, m in maps[key].items()}})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--repeats", type=int, default=3, help="runs per task: the first as is, the others perturbed")
    ap.add_argument("--alternatives", default=None, help="override the recipes' match.alternatives (comma list)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows, peers = [], {}
    for task in args.tasks.split(","):
        recipe = load_recipe(ROOT / "recipes" / f"{task}.yaml")
        if args.alternatives is not None:
            recipe.match.alternatives = [a for a in args.alternatives.split(",") if a]
        demo = process_demo(read_recording(recipe.path(recipe.demo)), PerceptionConfig())
        scan = process_scan(read_recording(recipe.path(recipe.target)), PerceptionConfig())
        rng = np.random.default_rng(0)
        per_step: dict[str, list] = {}
        for r in range(args.repeats):
            kps = transfers(recipe, demo, scan, rng, 0.0 if r == 0 else 1e-12)
            for kp, check in zip(kps, check_keypoints(task, recipe.path(recipe.target), kps)):
                per_step.setdefault(kp["step"], []).append((check.hit, check.found_group, kp["features"]))
            for kind in kps[0]["peers"]:
                peer = [{**kp, "position": kp["peers"][kind]} for kp in kps]
                peers.setdefault(kind, []).extend(c.hit for c in check_keypoints(task, recipe.path(recipe.target), peer))
        for step, runs in per_step.items():
            rows.append({"task": task, "step": step, "hits": sum(h for h, _, _ in runs), "runs": len(runs),
                         "first_hit": bool(runs[0][0]), "found": [g for _, g, _ in runs], "features": [f for _, _, f in runs]})
            if not args.json:
                r = rows[-1]
                print(f"{task}/{step}: {r['hits']}/{r['runs']} right ({', '.join(f'{g} via {f}' for g, f in zip(r['found'], r['features']))})",
                      flush=True)
    hits, runs = sum(r["hits"] for r in rows), sum(r["runs"] for r in rows)
    first = sum(r["first_hit"] for r in rows)
    peer_rates = {k: sum(v) / len(v) for k, v in peers.items()}
    if args.json:
        print(json.dumps({"rows": rows, "hit_rate": hits / runs, "first_run_hits": first, "keypoints": len(rows),
                          "single_map_vertex_hit_rate": peer_rates}, indent=2))
    else:
        print(f"summary: {hits}/{runs} transfers right over {args.repeats} runs ({100 * hits / runs:.0f}%); "
              f"the unperturbed run: {first}/{len(rows)}")
        for kind, rate in peer_rates.items():
            print(f"peer, same runs: the {kind} map's image of the contact vertex alone {100 * rate:.0f}% "
                  f"(this transfer / peer = {hits / runs / max(rate, 1e-9):.2f})")


if __name__ == "__main__":
    main()
