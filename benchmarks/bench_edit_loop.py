"""The recipe edit loop: a recipe copied from a bundled one, dry-run cold (empty cache: perception,
matching and planning all run), then with a move edited (the demo, scan and matching stages come
from the stage cache; planning runs again). Peer: the cold run, same process tree, same machine.

Run: .venv/bin/python benchmarks/bench_edit_loop.py [--recipe recipes/peel_banana.yaml] [--edits 2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]


def dry_run(recipe: Path, log: Path, env: dict) -> tuple[float, str]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "demo2robot", "execute", str(recipe), "--dry-run", "--log", str(log)],
                          capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise SystemExit(f"dry run failed: {proc.stderr.strip().splitlines()[-1]}")
    reused = [line.split("INFO: ")[-1].split(":")[0] for line in proc.stderr.splitlines() if "reused" in line]
    return time.perf_counter() - t0, ", ".join(reused) or "nothing"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recipe", type=Path, default=ROOT / "recipes" / "peel_banana.yaml")
    ap.add_argument("--edits", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = dict(os.environ, DEMO2ROBOT_CACHE=str(tmp / "cache"))
        data = yaml.safe_load(args.recipe.read_text())
        base = args.recipe.parent
        for key in ("demo", "target", "calibration"):
            data[key] = str((base / data[key]).resolve())
        recipe = tmp / "my_recipe.yaml"
        recipe.write_text(yaml.safe_dump(data))
        cold, _ = dry_run(recipe, tmp / "run0.mcap", env)
        print(f"cold dry run (empty cache): {cold:.1f} s")
        for k in range(1, args.edits + 1):
            step = next(s for s in data["steps"] if s.get("moves"))
            step["moves"][0]["offset"][2] = round(step["moves"][0]["offset"][2] + 0.01, 3)  # 1 cm higher
            recipe.write_text(yaml.safe_dump(data))
            warm, reused = dry_run(recipe, tmp / f"run{k}.mcap", env)
            print(f"after edit {k} (step {step['name']!r}, first move 1 cm higher): {warm:.1f} s, reused: {reused}; "
                  f"cold / warm {cold / warm:.1f}x")


if __name__ == "__main__":
    main()
