"""Smoke check on real data: the shared DexYCB frame folder (when present) through `open_recording`
and `demo2robot convert`, read back with `read_recording`. Not a test: a user's clone has no shared/.

The folder has no intrinsics file; its README gives the nominal D415 colour intrinsics used here.

Run: .venv/bin/python benchmarks/smoke_real_frames.py [--folder DIR] [--keep OUT.mcap]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT.parent / "shared" / "real_rgbd" / "dexycb_932122060857"
D415_NOMINAL = "616,616,320,240"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--folder", type=Path, default=DEFAULT)
    parser.add_argument("--keep", type=Path, default=None, help="write the converted recording here")
    args = parser.parse_args()
    if not args.folder.is_dir():
        print(f"skipped: {args.folder} is not here")
        return 0
    from demo2robot.io.formats import open_recording
    from demo2robot.io.recording import read_recording

    t0 = time.perf_counter()
    rec = open_recording(args.folder, intrinsics=D415_NOMINAL)
    t_open = time.perf_counter() - t0
    valid = np.concatenate([f.depth[f.depth > 0] for f in rec.frames])
    print(f"open_recording: {len(rec.frames)} frames {rec.intrinsics.width}x{rec.intrinsics.height} in {t_open:.2f} s; "
          f"valid depth {valid.size / (len(rec.frames) * rec.frames[0].depth.size):.0%}, "
          f"median {np.median(valid):.3f} m, 1-99% {np.percentile(valid, 1):.3f}-{np.percentile(valid, 99):.3f} m")
    with tempfile.TemporaryDirectory() as tmp:
        out = args.keep or Path(tmp) / "dexycb.mcap"
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "demo2robot", "convert", str(args.folder), "--out", str(out),
                               "--intrinsics", D415_NOMINAL], capture_output=True, text=True)
        if proc.returncode != 0:
            print(proc.stderr, file=sys.stderr)
            return 1
        back = read_recording(out)
        same = all(np.array_equal(a.color, b.color) and np.array_equal(a.depth, b.depth)
                   for a, b in zip(rec.frames, back.frames))
        print(f"convert: {proc.stdout.strip()} ({out.stat().st_size / 1e6:.1f} MB, {time.perf_counter() - t0:.1f} s); "
              f"read back {'pixel-exact' if same and len(back.frames) == len(rec.frames) else 'DIFFERENT'}")
        return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
