"""How reliably the contact keypoints transfer: the `execute` transfer (candidate maps, per-keypoint map
choice, patch transfers voted over ZoomOut sizes) on the bundled recordings, repeated with the templates perturbed at the 1e-12 m
level (what differs between machines and thread schedules before the fusion's rounding). Remeshing
turns such differences into different meshes, so each repeat is an independent draw of the matcher's
result; the hit rate over repeats is the figure to trust, not one run's.

Per keypoint: right object and semantic group on the synthetic target (ground truth from the target
recording). Goal (issue 6): at least 90 % of keypoints. Peers in the same runs: each single map's
image of the contact vertex (the transfer before the per-keypoint choice and the patch), the chosen
map's patch transfer at one ZoomOut size (no vote), and other map-choice rules (switch ratio,
minimum agreement) with the vote.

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
from demo2robot.matching.contact_transfer import candidate_maps, consensus_transfer, transfer_contact
from demo2robot.matching.local_quality import choose_map
from demo2robot.perception.demo import process_demo
from demo2robot.perception.frames import PerceptionConfig
from demo2robot.perception.scan import process_scan
from demo2robot.recipes.executor import choose_target, recipe_assignment
from demo2robot.recipes.schema import load_recipe
from demo2robot.simulation.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
# (match.switch_ratio, match.min_agreement) pairs compared on the same maps
RULES = tuple((r, a) for a in (0.0, 0.25, 0.5, 0.75) for r in (1.0, 0.5, 0.25)) + ((0.0, 0.0),)


def transfers(recipe, demo, scan, rng, jitter: float) -> list[dict]:
    """Every step's keypoint through the execute transfer, templates perturbed by `jitter` m (0: as is)."""
    cache, maps, out = {}, {}, []
    templates = [replace(t, vertices=t.vertices + jitter * rng.standard_normal(t.vertices.shape)) for t in demo.templates]
    radius = recipe.match.transfer_radius
    assigned = recipe_assignment(recipe, demo, scan, templates)
    for step in recipe.steps:
        c = demo.contacts[step.contact]
        template = templates[c.object]
        t_index = choose_target(scan, template, step.target_object, assigned=assigned.get(c.object))
        key = (c.object, t_index)
        if key not in maps:
            maps[key] = candidate_maps(cache, ("template", c.object), template, ("target", t_index),
                                       scan.objects[t_index], recipe.match)
        target = scan.objects[t_index]
        choice = transfer_contact(maps[key], template, target, c, recipe.match)
        voted = {kind: consensus_transfer(m, template, target, c, radius) for kind, m in maps[key].items()}
        single = {kind: consensus_transfer(replace(m, ensemble=[]), template, target, c, radius)
                  for kind, m in maps[key].items()}
        v = target.vertices
        unstable = {kind for kind, spread in choice.spread.items() if spread > recipe.match.max_vote_spread}
        out.append({"step": step.name, "contact": step.contact, "features": choice.features,
                    "position": v[choice.vertex].tolist(),
                    "peers": {
                        # one map's image of the contact vertex (before the per-keypoint choice and the patch)
                        **{f"{kind} map, contact vertex": v[m.result.source_to_target[c.vertex]].tolist()
                           for kind, m in maps[key].items()},
                        # the chosen feature set's patch transfer at one ZoomOut size (no vote)
                        "chosen map, one ZoomOut size": v[single[choice.features]].tolist()},
                    # the vote with the feature set other choice rules would have taken
                    "by_rule": {rule: v[voted[choose_map(choice.distortion, rule[0], choice.agreement, rule[1],
                                                                unstable, choice.descriptor_rank,
                                                                recipe.match.max_descriptor_rank,
                                                                recipe.match.descriptor_ratio,
                                                                recipe.match.descriptor_switch == "any",
                                                                recipe.match.descriptor_veto)]].tolist()
                                for rule in RULES}})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--repeats", type=int, default=3, help="runs per task: the first as is, the others perturbed")
    ap.add_argument("--alternatives", default=None, help="override the recipes' match.alternatives (comma list)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows, peers, by_rule, by_rule_first = [], {}, {}, {}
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
            for rule in RULES:
                peer = [{**kp, "position": kp["by_rule"][rule]} for kp in kps]
                hits_r = [c.hit for c in check_keypoints(task, recipe.path(recipe.target), peer)]
                by_rule.setdefault(rule, []).extend(hits_r)
                by_rule_first.setdefault(rule, []).extend(hits_r if r == 0 else [])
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
                          "peer_hit_rate": peer_rates,
                          "rule_hit_rate": {f"switch_ratio {r[0]}, min_agreement {r[1]}": sum(v) / len(v)
                                            for r, v in by_rule.items()}}, indent=2))
    else:
        print(f"summary: {hits}/{runs} transfers right over {args.repeats} runs ({100 * hits / runs:.0f}%); "
              f"the unperturbed run: {first}/{len(rows)}")
        for rule, h in by_rule.items():
            print(f"switch_ratio {rule[0]}, min_agreement {rule[1]}: {sum(h)}/{len(h)} ({100 * sum(h) / len(h):.0f}%), "
                  f"unperturbed {sum(by_rule_first[rule])}/{len(by_rule_first[rule])}")
        for kind, rate in peer_rates.items():
            print(f"peer, same runs: {kind} {100 * rate:.0f}% "
                  f"(this transfer / peer = {hits / runs / max(rate, 1e-9):.2f})")


if __name__ == "__main__":
    main()
