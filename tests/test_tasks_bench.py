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
