"""Keypoint transfer on perturbed task scenes, and the map-choice gate chosen on validation scenes.

Each trial is the task bench's (evaluation/tasks_bench.py): a fresh target instance of every object
at a random placement, the target recording simulated, the bundled demo. For every recipe step the
candidate maps are built once (matching/contact_transfer.candidate_maps); the keypoint is then
moved under each gate setting (`switch_ratio`: an alternative map takes the keypoint only when its
local distortion is below this times the primary's; `min_agreement`: and only if it agrees with the
primary on this fraction of the shape) and checked against the ground-truth semantic group.

Validation scenes are bench seeds 100+ (`--seed 100`), the scored ones the task bench's own
seeds (0: the figures in RESULTS): choose on the first, score the second once. `--remesh fast,paper`
matches every trial with each remeshing search (match.remesh, issue 15 item 10) on the same scene
and perception, one row per search; `--orientation 0,1e-5` likewise with each weight of the
orientation-preserving term (match.orientation, issue 15 item 6), and `--fmap-norm auto,column` with
each feature scale (match.fmap_norm, issue 15 item 2). `--radius 0.005,0.01` moves each keypoint
with each patch radius (match.transfer_radius) on the same maps, `--max-spread 0.1,1e9` with each
bound on the ZoomOut votes' spread (match.max_vote_spread; 1 or more: off, the gate before it), and
`--descriptor-rank 0.1,0 --descriptor-ratio 0.75` with each bound on the HKS + WKS rank of a map that
takes a keypoint by it (match.max_descriptor_rank, descriptor_ratio; 0: off),
`--descriptor-switch shut_out,any` with each set of maps that may (match.descriptor_switch: the ones the
agreement gate shuts out, or any stable one), and `--descriptor-veto 20,0` with each bound on the rank
of a map that takes it by distortion (match.descriptor_veto; 0: off). The gate before the descriptor
rules: `--descriptor-rank 0 --descriptor-veto 0`.

    .venv/bin/python benchmarks/bench_keypoint_gate.py --seed 100 --trials 4          # choose
    .venv/bin/python benchmarks/bench_keypoint_gate.py --seed 0 --trials 4 --only "R,A;1,0.25"  # score
"""

from __future__ import annotations

import argparse
import itertools
import json
import tempfile
import time
from pathlib import Path

from rich.progress import Progress

from demo2robot.evaluation.execution import check_keypoints
from demo2robot.evaluation.tasks_bench import TRIAL_SEED, trial_spec
from demo2robot.matching.contact_transfer import transfer_contact
from demo2robot.perception.frames import PerceptionConfig
from demo2robot.recipes.executor import demo_stage, matched_step, scan_stage
from demo2robot.recipes.schema import MatchOptions, load_recipe
from demo2robot.robot.calibration import load_calibration
from demo2robot.simulation.record import SimConfig, record_sim
from demo2robot.simulation.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]
RATIOS = (1.0, 0.95, 0.9, 0.8, 0.7, 0.0)  # 0: never switch (the primary map alone)
AGREEMENTS = (0.0, 0.1, 0.25, 0.5)


def trial_hits(task: str, trial: int, seed: int, workdir: Path, gates, remeshes=("paper",),
               orientations=(0.0,), norms=("column",)) -> list[dict]:
    """One row per recipe step of the trial, remeshing search and orientation weight: hit (right object
    and group) under each gate."""
    recipe = load_recipe(ROOT / "recipes" / f"{task}.yaml")
    cal = load_calibration(recipe.path(recipe.calibration))
    target = workdir / f"{task}_{trial}_target.mcap"
    record_sim(target, SimConfig(scene=task, role="target", seed=TRIAL_SEED + seed, task_spec=trial_spec(TASKS[task], trial, seed)))
    recipe = recipe.model_copy(update={"target": target})
    config = PerceptionConfig()
    demo, scan = demo_stage(recipe, config), scan_stage(recipe, cal, config)
    rows = []
    for remesh, orientation, norm in itertools.product(remeshes, orientations, norms):
        match = recipe.match.model_copy(update={"remesh": remesh, "orientation": orientation, "fmap_norm": norm})
        rows += _step_hits(recipe.model_copy(update={"match": match}), task, trial, demo, scan, target, gates)
    target.unlink(missing_ok=True)
    return rows


def _step_hits(recipe, task: str, trial: int, demo, scan, target: Path, gates) -> list[dict]:
    maps, prepared, rows = {}, {}, []
    for step in recipe.steps:
        if step.contact >= len(TASKS[task].steps):
            continue  # a contact the task's ground truth does not name
        contact, template, _, mesh, candidates = matched_step(recipe, demo, scan, step, maps, prepared)
        row = {"task": task, "trial": trial, "step": step.name, "remesh": recipe.match.remesh,
               "orientation": recipe.match.orientation, "fmap_norm": recipe.match.fmap_norm, "hits": {}}
        for gate in gates:
            update = {field: value for field, value in zip(GATE_FIELDS, gate) if value is not None}
            choice = transfer_contact(candidates, template, mesh, contact, recipe.match.model_copy(update=update))
            k = check_keypoints(task, target, [{"step": step.name, "contact": step.contact,
                                                "position": mesh.vertices[choice.vertex].tolist()}])[0]
            row["hits"][gate_key(*gate)] = bool(k.hit)
        rows.append(row)
    return rows


# a gate: one value per field, None for the recipe's own
GATE_FIELDS = ("switch_ratio", "min_agreement", "transfer_radius", "max_vote_spread", "max_descriptor_rank",
               "descriptor_ratio", "descriptor_switch", "descriptor_veto")


def gate_key(ratio: float, agreement: float, radius: float | None, spread: float | None = None,
             rank: float | None = None, rank_ratio: float | None = None, switch: str | None = None,
             veto: float | None = None) -> str:
    return (f"{ratio:g},{agreement:g}" + ("" if radius is None else f",{radius:g}")
            + ("" if spread is None else f" spread {spread:g}")
            + ("" if rank is None else f" rank {rank:g}") + ("" if rank_ratio is None else f" x{rank_ratio:g}")
            + ("" if switch is None else f" {switch}") + ("" if veto is None else f" veto {veto:g}"))


def report(rows: list[dict], title: str, seconds: float) -> None:
    n = len(rows)
    scores = {g: sum(r["hits"][g] for r in rows) for g in rows[0]["hits"]}
    print(f"{title}: {n} keypoints, {seconds:.0f} s")
    for g, hits in sorted(scores.items(), key=lambda kv: -kv[1]):
        print(f"switch_ratio,min_agreement[,transfer_radius][ spread max_vote_spread][ rank max_descriptor_rank]"
              f"[ xdescriptor_ratio][ descriptor_switch][ veto descriptor_veto] {g:20s} {hits:3d}/{n} = "
              f"{100 * hits / n:.1f} %")
    by_task = {}
    shipped = MatchOptions()
    ties = {gate_key(shipped.switch_ratio, shipped.min_agreement, *rest) for rest in itertools.product(
        *((None, getattr(shipped, field)) for field in GATE_FIELDS[2:]))}
    best = max(scores, key=lambda g: (scores[g], g in ties))  # ties: the shipped setting
    for r in rows:
        t = by_task.setdefault(r["task"], [0, 0])
        t[0] += r["hits"][best]
        t[1] += 1
    print(f"best {best}: " + ", ".join(f"{t} {h}/{m}" for t, (h, m) in by_task.items()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=100, help="bench seed of the scenes (100+: validation; 0: scored)")
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--only", default=None, help="R,A[;R,A...]: score only these gates (switch_ratio, min_agreement)")
    ap.add_argument("--radius", default=None, help="transfer radii (m) to move each keypoint with, comma list "
                    "(match.transfer_radius; default: the recipe's)")
    ap.add_argument("--max-spread", default=None, help="bounds on the ZoomOut votes' spread, comma list "
                    "(match.max_vote_spread, a fraction of the target's bounding-box diagonal; 1 or more: off; "
                    "default: the recipe's)")
    ap.add_argument("--descriptor-rank", default=None, help="bounds on the descriptor rank of an alternative "
                    "that takes a keypoint by it, comma list (match.max_descriptor_rank; 0: off; "
                    "default: the recipe's)")
    ap.add_argument("--descriptor-ratio", default=None, help="its rank against the primary's, comma list "
                    "(match.descriptor_ratio; default: the recipe's)")
    ap.add_argument("--descriptor-switch", default=None, help="maps that may take a keypoint by descriptor rank, "
                    "comma list of shut_out|any (match.descriptor_switch; default: the recipe's)")
    ap.add_argument("--descriptor-veto", default=None, help="bounds on the rank of a map that takes a keypoint by "
                    "distortion, against the primary's, comma list (match.descriptor_veto; 0: off)")
    ap.add_argument("--remesh", default="paper", help="remeshing searches to match with, comma list (paper: the "
                    "recipes' default; fast)")
    ap.add_argument("--orientation", default="0", help="orientation-term weights to match with, comma list")
    ap.add_argument("--fmap-norm", default="column", help="feature scales to match with, comma list (column: the "
                    "recipes' default; auto: match's; vertex)")
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    norms = tuple(args.fmap_norm.split(","))
    remeshes = tuple(args.remesh.split(","))
    orientations = tuple(float(w) for w in args.orientation.split(","))
    pairs = ([tuple(float(x) for x in g.split(",")) for g in args.only.split(";")] if args.only
             else list(itertools.product(RATIOS, AGREEMENTS)))
    if any(len(p) != 2 for p in pairs):
        ap.error(f"--only takes switch_ratio,min_agreement pairs separated by ';' (got {args.only!r}); "
                 "radii go in --radius")
    radii = [float(r) for r in args.radius.split(",")] if args.radius else [None]
    spreads = [float(s) for s in args.max_spread.split(",")] if args.max_spread else [None]
    ranks = [float(r) for r in args.descriptor_rank.split(",")] if args.descriptor_rank else [None]
    rank_ratios = [float(r) for r in args.descriptor_ratio.split(",")] if args.descriptor_ratio else [None]
    switches = args.descriptor_switch.split(",") if args.descriptor_switch else [None]
    if any(s not in (None, "shut_out", "any") for s in switches):
        ap.error(f"--descriptor-switch takes shut_out and any (got {args.descriptor_switch!r})")
    vetoes = [float(v) for v in args.descriptor_veto.split(",")] if args.descriptor_veto else [None]
    gates = [(ratio, agreement, *rest)
             for (ratio, agreement), *rest in itertools.product(pairs, radii, spreads, ranks, rank_ratios, switches,
                                                                 vetoes)]
    tasks = args.tasks.split(",")
    rows, t0 = [], time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="demo2robot-gate-") as tmp, Progress(transient=True) as bar:
        job = bar.add_task("trials", total=len(tasks) * args.trials)
        for task in tasks:
            for k in range(args.trials):
                bar.update(job, description=f"{task} trial {k + 1}/{args.trials}")
                rows += trial_hits(task, k, args.seed, Path(tmp), gates, remeshes, orientations, norms)
                bar.advance(job)
    for remesh, w, norm in itertools.product(remeshes, orientations, norms):
        report([r for r in rows if r["remesh"] == remesh and r["orientation"] == w and r["fmap_norm"] == norm],
               f"seed {args.seed}, {args.trials} trials x {len(tasks)} tasks, remesh {remesh}, orientation {w:g}, "
               f"fmap_norm {norm}", time.perf_counter() - t0)
    if args.json:
        args.json.write_text(json.dumps({"seed": args.seed, "trials": args.trials, "radii": radii, "rows": rows},
                                        indent=1))


if __name__ == "__main__":
    main()
