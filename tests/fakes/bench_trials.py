"""A stand-in for the task bench's trial, installed in each spawned worker by run_suite's
`worker_setup`: the pool's scheduling, ordering and error path without minutes of pipeline."""

import os
import time
from pathlib import Path


def fake_trial(task, trial, seed, workdir, cal_cache):
    from demo2robot.errors import InputError
    from demo2robot.evaluation.tasks_bench import Trial
    if task == "broken":
        raise InputError(workdir / "x.mcap", "refused before any motion")
    barrier = os.environ.get("FAKE_TRIAL_BARRIER")
    if barrier:  # a worker's first trial waits for the other worker's: both are used, however slow a start
        Path(barrier, str(os.getpid())).touch()
        deadline = time.monotonic() + 60
        while len(os.listdir(barrier)) < 2 and time.monotonic() < deadline:
            time.sleep(0.02)
    time.sleep(0.3 if trial == 0 else 0.0)  # the first trials finish last
    return Trial(task, trial, (trial + seed) % 2 == 0, None if (trial + seed) % 2 == 0 else "plan",
                 f"threads {os.environ.get('OMP_NUM_THREADS')} pid {os.getpid()}", 0.0)


def install() -> None:
    from demo2robot.evaluation import tasks_bench
    tasks_bench.run_trial = fake_trial
