"""`demo2robot bench --suite tasks`: the six tasks end to end in physics, each trial on a fresh target.

A trial draws a new target instance of each object from the generator (seed TRIAL_SEED + --seed, so
neither the matcher's training set, seed 1, nor the correspondence benchmark, seed 0, holds them), places
the group at a random offset and each object at a random yaw, simulates the target recording, then runs
the bundled recipe on it: demo (the bundled recording), scan, match, keypoints, grasps, plan, physics.
A failed trial is put down to the first stage that went wrong:
- perception: the scan or demo processing failed, or a keypoint landed on the wrong object;
- matching: a keypoint landed on its object outside the right semantic group (ground truth);
- plan: the planner refused (IK, limits, collisions);
- grasp: no force-closure grasp near the keypoint, a close found nothing, or a lifted / held / placed
  criterion failed (the object slipped);
- physics: the run stopped for another cause (a protective stop, a tracking error), or a criterion
  that is neither of the above failed.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import tempfile
import time
import zlib
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from demo2robot.simulation.tasks import TASKS, TaskSpec

TRIAL_SEED = 1000
CAUSES = ("perception", "matching", "plan", "grasp", "physics")
SHIFT = 0.05  # m: the whole group moves this far at most along x and y
YAW = 30.0  # deg: each object turns this far at most from the recipe's scene
GRASP_KINDS = {"lifted", "held_by", "placed"}
WORKER_GIB = 2.0  # a worker's memory, with room: its peak was 1.1 GiB over the quick suite (RESULTS, stop 35)


@dataclass
class Trial:
    task: str
    trial: int
    success: bool
    cause: str | None
    detail: str
    seconds: float
    sim_seconds: float = 0.0
    step_seconds: float = 0.0  # wall time in mj_step
    peak_gib: float = 0.0  # the process's peak resident memory so far (a worker's, with --jobs)


@dataclass
class TaskSuite:
    trials: list[Trial] = field(default_factory=list)

    def report(self) -> dict:
        tasks = {}
        for t in self.trials:
            row = tasks.setdefault(t.task, {"trials": 0, "successes": 0, "failures": {}})
            row["trials"] += 1
            row["successes"] += int(t.success)
            if not t.success:
                row["failures"][t.cause] = row["failures"].get(t.cause, 0) + 1
        n = len(self.trials)
        sim, step = sum(t.sim_seconds for t in self.trials), sum(t.step_seconds for t in self.trials)
        causes = {}
        for t in self.trials:
            if not t.success:
                causes[t.cause] = causes.get(t.cause, 0) + 1
        return {"suite": "tasks", "tasks": tasks,
                "overall": {"trials": n, "success_rate": round(sum(t.success for t in self.trials) / n, 4) if n else 0.0,
                            "failures": dict(sorted(causes.items(), key=lambda kv: -kv[1])),
                            "physics_realtime_factor": round(sim / step, 1) if step else None},
                "trial_details": [asdict(t) for t in self.trials]}


def trial_spec(task: TaskSpec, trial: int, seed: int) -> TaskSpec:
    """The task's target scene with fresh instances (index = trial) at a random placement."""
    rng = np.random.default_rng([seed, zlib.crc32(task.name.encode()), trial])
    shift = rng.uniform(-SHIFT, SHIFT, 2)
    objects = tuple(replace(o, index=trial, xy=(o.xy[0] + shift[0], o.xy[1] + shift[1]),
                            yaw_deg=o.yaw_deg + float(rng.uniform(-YAW, YAW))) for o in task.target_objects)
    return replace(task, target_objects=objects)


def run_trial(task: str, trial: int, seed: int, workdir: Path, cal_cache: dict) -> Trial:
    from demo2robot.errors import InputError
    from demo2robot.physics.run import run_physics
    from demo2robot.recipes.executor import plan_recipe
    from demo2robot.recipes.schema import load_recipe
    from demo2robot.robot.calibration import load_calibration
    from demo2robot.robot.safety import PlanRejected
    from demo2robot.simulation.record import SimConfig, record_sim
    t0 = time.perf_counter()
    recipe = load_recipe(Path(__file__).resolve().parents[2] / "recipes" / f"{task}.yaml")
    cal = cal_cache.setdefault(task, load_calibration(recipe.path(recipe.calibration)))
    target = workdir / f"{task}_{trial}_target.mcap"
    spec = trial_spec(TASKS[task], trial, seed)
    record_sim(target, SimConfig(scene=task, role="target", seed=TRIAL_SEED + seed, task_spec=spec))
    recipe = recipe.model_copy(update={"target": target})

    def done(success: bool, cause: str | None, detail: str, outcome=None) -> Trial:
        return Trial(task, trial, success, cause, detail, time.perf_counter() - t0,
                     outcome.sim_seconds if outcome else 0.0, outcome.step_seconds if outcome else 0.0)
    try:
        plan = plan_recipe(recipe, cal)
    except PlanRejected as exc:  # (an InputError too: caught first)
        # a keypoint off its part comes first: a handle grasp planned on the kettle's bottom is
        # matching's failure, not the sampler's; then a demo contact the scan cannot serve is
        # perception's, no force-closure grasp the sampler's
        text = str(exc)
        miss = _first_miss(task, target, getattr(exc, "keypoints", []))
        if miss is not None:
            return done(False, miss[0], f"{miss[1]}; then {text}")
        cause = "perception" if "but the demo has" in text else "grasp" if "no force-closure grasp" in text else "plan"
        return done(False, cause, text)
    except InputError as exc:
        return done(False, "perception", str(exc))
    keypoints = [{"step": sp.step.name, "contact": sp.step.contact, "position": sp.keypoint.tolist()}
                 for sp in plan.steps]
    outcome = run_physics(plan, cal, target, None)
    if outcome.success:
        return done(True, None, "", outcome)
    miss = _first_miss(task, target, keypoints)
    if miss is not None:
        return done(False, *miss, outcome)
    failed = [r for r in outcome.results if r.ok is False]
    if outcome.aborted and "missed grasp" in outcome.aborted:
        return done(False, "grasp", outcome.aborted, outcome)
    if outcome.aborted:
        return done(False, "physics", outcome.aborted, outcome)
    grasp = [r for r in failed if r.kind in GRASP_KINDS]
    first = (grasp or failed)[0]
    return done(False, "grasp" if grasp else "physics", f"{first.criterion}: {first.detail}", outcome)


def _first_miss(task: str, target: Path, keypoints: list[dict]) -> tuple[str, str] | None:
    """(cause, detail) of the first keypoint outside its object's right group, or None."""
    from demo2robot.evaluation.execution import check_keypoints
    keypoints = [k for k in keypoints if k["contact"] < len(TASKS[task].steps)]
    for k in check_keypoints(task, target, keypoints):
        if not k.hit:
            cause = "perception" if k.found_object != k.expected_object else "matching"
            return cause, f"step {k.step}: keypoint on {k.found_object}/{k.found_group}, wanted {k.expected_object}/{k.expected_group}"
    return None


def default_jobs() -> int:
    """Trials at once: one per core (a trial keeps about one core busy), as memory allows at
    WORKER_GIB each."""
    return max(1, min(_cores(), int(_memory_gib() // WORKER_GIB)))


def _cores() -> int:
    """Cores this process may use: its affinity, and a cgroup v2 CPU quota (a container's --cpus)."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    quota = _cgroup("cpu.max")
    if quota and quota[0] != "max":
        cores = min(cores, max(1, -(-int(quota[0]) // int(quota[1]))))
    return cores


def _memory_gib() -> float:
    """Physical memory, or a cgroup v2 memory limit below it."""
    try:
        gib = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
    except (ValueError, OSError, AttributeError):
        return WORKER_GIB * _cores()
    limit = _cgroup("memory.max")
    if limit and limit[0] != "max":
        gib = min(gib, int(limit[0]) / 2**30)
    return gib


def _cgroup(name: str) -> list[str] | None:
    try:
        return Path("/sys/fs/cgroup", name).read_text().split()
    except (OSError, ValueError):
        return None


def run_suite(tasks: list[str], trials: int, seed: int, progress=None, jobs: int = 1,
              worker_setup=None) -> TaskSuite:
    """Every (task, trial), `jobs` at a time (jobs 1: in this process); the report lists them task by
    task whatever the order they finished in. A trial's draws depend only on (task, trial, seed); the
    stages not pinned to one BLAS thread (perception, the basis, the learned features; the HKS/WKS
    features and the fit are) also on the thread count (cores / jobs), which can flip a near-tie.
    `worker_setup` (picklable, no arguments) runs first in each worker: the CLI's logging."""
    tasks = list(dict.fromkeys(tasks))  # a task named twice would share its trials' target files
    # trial-major: the first workers start on different tasks, so none waits for another's demo stage
    order = [(task, k, seed) for k in range(trials) for task in tasks]
    done: dict[tuple[str, int], Trial] = {}
    with tempfile.TemporaryDirectory(prefix="demo2robot-tasks-") as tmp:
        jobs_args = [(*o, tmp) for o in order]
        if jobs <= 1:
            for i, args in enumerate(jobs_args):
                if progress:
                    progress(f"{args[0]} trial {args[1] + 1}/{trials} ({i}/{len(order)} done)")
                done[args[:2]] = _trial_job(args)
            return TaskSuite([done[task, k] for task in tasks for k in range(trials)])
        # spawn, not fork: torch's and open3d's thread pools do not survive a fork
        with _threads_per_worker(max(1, _cores() // jobs)):  # a Pool starts its workers here
            pool = multiprocessing.get_context("spawn").Pool(jobs, _worker_init, (worker_setup,))
        try:
            if progress:
                progress(f"{len(order)} trials, {jobs} at a time (0 done)")
            for trial in pool.imap_unordered(_trial_job, jobs_args):
                done[trial.task, trial.trial] = trial
                if progress:
                    progress(f"{trial.task} trial {trial.trial + 1}/{trials} finished ({len(done)}/{len(order)} done)")
            pool.close()
        except BaseException:
            pool.terminate()  # Ctrl-C or a failed trial: stop the others now, not after the queue
            raise
        finally:
            pool.join()  # before the temporary folder goes
    return TaskSuite([done[task, k] for task in tasks for k in range(trials)])


_CALIBRATIONS: dict = {}  # per process: a worker loads each task's calibration once


def _worker_init(setup) -> None:
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it terminates us
    if setup is not None:
        setup()


def _trial_job(args: tuple[str, int, int, str]) -> Trial:
    task, trial, seed, tmp = args
    try:
        result = run_trial(task, trial, seed, Path(tmp), _CALIBRATIONS)
        try:
            import resource
            import sys
            rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # bytes on macOS, kB elsewhere
            result.peak_gib = round(rss / (2**30 if sys.platform == "darwin" else 2**20), 2)
        except ImportError:
            pass
        return result
    finally:
        Path(tmp, f"{task}_{trial}_target.mcap").unlink(missing_ok=True)


@contextmanager
def _threads_per_worker(n: int):
    """Workers inherit the environment at spawn: cap each one's BLAS / OpenMP pools at n threads
    (or the user's own lower cap) so that jobs x threads does not oversubscribe the cores (spinning
    OpenMP threads on a shared core cost more than they win)."""
    names = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
    saved = {name: os.environ.get(name) for name in names}
    for name, value in saved.items():
        os.environ[name] = str(min(n, int(value))) if value and value.isdigit() and int(value) > 0 else str(n)
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def table_rows(report: dict) -> list[list[str]]:
    """task, trials, successes, rate, then the failures per cause; the last row is the overall one."""
    rows = [[name, r["trials"], r["successes"], r["failures"]] for name, r in report["tasks"].items()]
    o = report["overall"]
    rows.append(["overall", o["trials"], round(o["success_rate"] * o["trials"]), o["failures"]])
    return [[name, str(n), str(k), f"{100 * k / n:.0f}%" if n else "-", *(str(f.get(c, 0)) for c in CAUSES)]
            for name, n, k, f in rows]


def rich_table(report: dict):
    from rich.table import Table
    table = Table(title="suite tasks: simulated success per task (MuJoCo physics, not the paper's real-robot protocol)")
    for col in ("task", "trials", "successes", "rate", *CAUSES):
        table.add_column(col, justify="left" if col == "task" else "right")
    for row in table_rows(report):
        table.add_row(*row)
    return table


def markdown(report: dict) -> str:
    rows = table_rows(report)
    rows[-1] = [f"**{rows[-1][0]}**", *rows[-1][1:]]
    lines = ["| task | trials | successes | rate | " + " | ".join(CAUSES) + " |",
             "|---|---:|---:|---:|" + "---:|" * len(CAUSES)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


def write_report(report: dict, path: Path) -> Path:
    from demo2robot.io.atomic import atomic_output
    with atomic_output(path) as tmp:
        Path(tmp).write_text(json.dumps(report, indent=2))
    return path
