"""Regenerate the bundled task recordings in recordings/: `python scripts/make_recordings.py`.

For each of the paper's six tasks, <task>_demo.mcap (orbit scan, then the hand's contacts; handheld
camera, no /tf) and <task>_target.mcap (orbit scan by an arm-mounted camera, with /tf). Deterministic.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from demo2robot.simulation.record import SimConfig, record_sim
from demo2robot.simulation.tasks import TASKS


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "recordings")
    ap.add_argument("--tasks", default=",".join(TASKS))
    args = ap.parse_args()
    total = 0
    for task in args.tasks.split(","):
        for role in ("demo", "target"):
            path = args.out / f"{task}_{role}.mcap"
            t0 = time.perf_counter()
            n = record_sim(path, SimConfig(scene=task, role=role))
            size = path.stat().st_size
            total += size
            print(f"{path.name}: {n} frames, {size / 1e6:.2f} MB, {time.perf_counter() - t0:.1f} s")
    print(f"total {total / 1e6:.1f} MB")


if __name__ == "__main__":
    main()
