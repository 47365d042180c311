"""`bench --suite tasks --jobs N`: trials in spawned workers, reported task by task."""

import pytest

from fakes import bench_trials


def test_parallel_trials_come_back_task_by_task_as_a_serial_run_gives_them(monkeypatch, tmp_path):
    from demo2robot.evaluation import tasks_bench
    monkeypatch.setenv("FAKE_TRIAL_BARRIER", str(tmp_path))
    parallel = tasks_bench.run_suite(["a", "b", "a"], 3, 1, jobs=2, worker_setup=bench_trials.install)
    monkeypatch.delenv("FAKE_TRIAL_BARRIER")
    monkeypatch.setattr(tasks_bench, "run_trial", bench_trials.fake_trial)
    serial = tasks_bench.run_suite(["a", "b"], 3, 1, jobs=1)
    assert [(t.task, t.trial, t.success, t.cause) for t in parallel.trials] == \
           [(t.task, t.trial, t.success, t.cause) for t in serial.trials] == \
           [(task, k, k % 2 == 1, None if k % 2 else "plan") for task in ("a", "b") for k in range(3)]
    threads = max(1, tasks_bench._cores() // 2)
    assert all(t.detail.startswith(f"threads {threads} ") for t in parallel.trials)  # capped in the workers
    assert len({t.detail.split("pid ")[1] for t in parallel.trials}) == 2  # two workers shared them
    assert parallel.report()["tasks"]["a"] == {"trials": 3, "successes": 1, "failures": {"plan": 2}}


def test_a_trial_that_fails_in_a_worker_stops_the_run_with_its_own_error():
    from demo2robot.errors import InputError
    from demo2robot.evaluation import tasks_bench
    with pytest.raises(InputError, match="x.mcap: refused before any motion"):
        tasks_bench.run_suite(["a", "broken"], 4, 0, jobs=2, worker_setup=bench_trials.install)


@pytest.mark.parametrize("args, needle", [(["--jobs", "0"], "--jobs must be at least 1"),
                                          (["--tasks", "peel_banana,nope"], "unknown task 'nope'")])
def test_bad_bench_options_are_one_line_errors(args, needle):
    from helpers import assert_one_line_error, run_cli
    assert_one_line_error(run_cli("bench", "--suite", "tasks", *args), needle)


@pytest.mark.skipif(not __import__("os").path.isdir("/proc/self"), reason="reads /proc")
def test_ctrl_c_stops_a_parallel_bench_at_once_and_leaves_no_worker(tmp_path):
    """The workers ignore SIGINT; the parent terminates them and says it was interrupted."""
    import os
    import signal
    import subprocess
    import sys
    import time
    proc = subprocess.Popen([sys.executable, "-m", "demo2robot", "bench", "--suite", "tasks", "--tasks",
                             "place_shoes", "--trials", "2", "--jobs", "2"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env={**os.environ, "DEMO2ROBOT_CACHE": str(tmp_path)},
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))

    def workers() -> list[str]:  # the parent's spawned children, from /proc (no procps on slim images)
        found = []
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                ppid = open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[1]
                cmdline = open(f"/proc/{pid}/cmdline", "rb").read()
            except OSError:
                continue
            if ppid == str(proc.pid) and b"multiprocessing" in cmdline and b"spawn_main" in cmdline:
                found.append(pid)
        return found
    deadline = time.monotonic() + 120
    while len(workers()) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    started = workers()
    assert len(started) == 2, started
    time.sleep(1.0)  # into the trials
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    _, stderr = proc.communicate(timeout=30)
    assert proc.returncode == 130 and "demo2robot: interrupted" in stderr, stderr
    time.sleep(0.5)
    assert not [pid for pid in started if os.path.exists(f"/proc/{pid}")]
