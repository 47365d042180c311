"""Task success with perfect keypoints: how much of a task's failure is matching's, and how much is left.

Each trial is the task bench's (evaluation/tasks_bench.py: a fresh target instance at a random
placement, the target recording simulated, the bundled demo and scan), but every step's keypoint is
put on the scanned target vertex nearest the centroid of the true part the task names (from the
recording's ground truth) instead of the one matching transfers; grasps, plan and physics are the
shipped ones. A task that fails here fails for a reason matching cannot fix (the part barely
scanned, no grasp that holds it, the arm's reach, the physics). A diagnostic, not a score: it reads
the ground truth that the pipeline never sees.

    .venv/bin/python benchmarks/bench_oracle_keypoints.py --tasks decorate_christmas_tree,pull_out_carrot --seed 100
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from demo2robot.errors import InputError
from demo2robot.evaluation.tasks_bench import TRIAL_SEED, trial_spec
from demo2robot.geometry.rigid import transform
from demo2robot.io.recording import read_ground_truth
from demo2robot.matching import contact_transfer
from demo2robot.physics.run import run_physics
from demo2robot.recipes import executor
from demo2robot.recipes.schema import load_recipe
from demo2robot.robot.calibration import load_calibration
from demo2robot.robot.safety import PlanRejected
from demo2robot.simulation.record import SimConfig, record_sim
from demo2robot.simulation.tasks import TASKS

ROOT = Path(__file__).resolve().parents[1]


def part_centroids(task: str, target: Path) -> list[np.ndarray]:
    """Per task step (the demo's contact order): the centroid of its true part on the target."""
    spec, gt = TASKS[task], read_ground_truth(target)
    out = []
    for step in spec.steps:
        obj = next(o for o in spec.target_objects if o.name == step.object)
        truth = gt.objects[obj.name]
        group = truth.group_names.index(spec.keypoint(step.keypoint).groups[obj.category])
        out.append(transform(gt.object_poses[obj.name][0][1], truth.vertices)[truth.labels == group].mean(axis=0))
    return out


def oracle_trial(task: str, trial: int, seed: int, workdir: Path) -> tuple[bool, str]:
    recipe = load_recipe(ROOT / "recipes" / f"{task}.yaml")
    cal = load_calibration(recipe.path(recipe.calibration))
    target = workdir / f"{task}_{trial}_target.mcap"
    record_sim(target, SimConfig(scene=task, role="target", seed=TRIAL_SEED + seed, task_spec=trial_spec(TASKS[task], trial, seed)))
    aims = part_centroids(task, target)
    real = contact_transfer.transfer_contact
    contacts = iter([s.contact for s in recipe.steps])  # plan_recipe moves one keypoint per step, in order

    def perfect(maps, template, mesh, contact, options):
        chosen, k = real(maps, template, mesh, contact, options), next(contacts)
        if k >= len(aims):
            return chosen  # a contact the task's ground truth does not name
        return replace(chosen, vertex=int(np.argmin(np.linalg.norm(mesh.vertices - aims[k], axis=1))))

    executor.transfer_contact = perfect
    try:
        plan = executor.plan_recipe(recipe.model_copy(update={"target": target}), cal)
        outcome = run_physics(plan, cal, target, None)
    except (PlanRejected, InputError) as exc:  # the planner's refusal, or perception's
        return False, str(exc)[:160]
    finally:
        executor.transfer_contact = real
        target.unlink(missing_ok=True)
    if outcome.success:
        return True, ""
    failed = [f"{r.criterion}: {r.detail}" for r in outcome.results if r.ok is False]
    return False, (outcome.aborted or failed[0])[:160]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--seed", type=int, default=100, help="bench seed of the scenes (100+: validation)")
    args = ap.parse_args()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="demo2robot-oracle-") as tmp:
        for task in args.tasks.split(","):
            results = [oracle_trial(task, k, args.seed, Path(tmp)) for k in range(args.trials)]
            print(f"{task}: {sum(ok for ok, _ in results)} / {len(results)} with perfect keypoints")
            for k, (ok, why) in enumerate(results):
                if not ok:
                    print(f"  trial {k}: {why}")
    print(f"{time.perf_counter() - t0:.0f} s")


if __name__ == "__main__":
    main()
