"""Shared by the test modules: run the CLI in a subprocess, assert a clean one-line error."""

import subprocess
import sys


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "demo2robot", *map(str, args)], capture_output=True, text=True, cwd=cwd)


def assert_one_line_error(proc, *needles):
    """Exit code 2, exactly one line on stderr besides the pipeline's INFO and WARNING log lines (a run
    repeats what perception warned about before it fails), no traceback, and every needle in that line."""
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()
             and not line.startswith(("demo2robot: INFO:", "demo2robot: WARNING:", "demo2robot: progress:"))]
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for n in needles:
        assert n in lines[0], lines[0]
