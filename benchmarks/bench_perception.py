"""Demo and scan processing against the synthetic recordings' ground truth, per task.

For every <task>_demo.mcap / <task>_target.mcap in a folder (default: recordings/):
  - template (demo) and target (scan) Chamfer distance to the true object: the mean of accuracy
    (fused -> true surface) and completeness (the part of the true surface any frame saw -> fused);
  - contact keypoint error: each true contact against the found contact during its touch (inf:
    missed; paired by time, see evaluation.perception.contact_errors, so one missed touch does not
    shift the later ones), in the output frame, traced back to the first frame; and how many
    recordings have the right number of contacts (a recipe's steps take them by index); peers in the
    same process (each a further `demo` run per task): the fingertip's centre one
    radius behind the lowest skin along the ray (ContactConfig.fit_support None, the estimate before
    stop 37), and the hand's rim counted as arm (ContactConfig.rim_px 0, before stop 38);
  - camera trajectory error of the two odometry back-ends against the true camera poses, in the same
    process (open3d RGB-D odometry vs kiss-icp, both on the demo's frames without the hand).
Goals (issue 5): Chamfer <= 3 mm, contact error <= 1 cm.

Run: .venv/bin/python benchmarks/bench_perception.py [--recordings DIR] [--tasks a,b] [--contacts-only] [--json]
(--contacts-only: the demo's contacts and template, no scan or odometry; recordings of other seeds are
made with `demo2robot record --scene TASK --role demo --seed N --out DIR/TASK_demo.mcap`)
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from demo2robot.errors import InputError
from demo2robot.evaluation.perception import demo_contact_errors, gt_to_output, object_world_mesh, surface_error
from demo2robot.geometry.rigid import inverse
from demo2robot.io.recording import read_ground_truth, read_recording
from demo2robot.perception.demo import process_demo
from demo2robot.perception.frames import PerceptionConfig, analyse_frames, camera_poses
from demo2robot.perception.odometry import OdometryConfig
from demo2robot.perception.scan import process_scan
from demo2robot.simulation.tasks import TASKS


def best_surface_errors(meshes, rec, gt, frame):
    """Each fused mesh against the true object it is nearest to; fused pieces more than 2 cm from every
    true object (the clutter boxes, which have no ground truth) are left out."""
    T = gt_to_output(rec, gt, frame)
    stamp0 = rec.frames[0].stamp_ns
    cams = [gt.camera_pose_at(f.stamp_ns) for f in rec.frames]
    out = []
    for m in meshes:
        errs = {name: surface_error(m, object_world_mesh(gt, name, stamp0), T, cams, rec.intrinsics, n=8000)
                for name in gt.objects}
        name = min(errs, key=lambda n: errs[n].accuracy)
        if errs[name].accuracy < 0.02:
            out.append((name, errs[name]))
    return out


def trajectory_error(rec, gt, method):
    cfg = replace(PerceptionConfig(), odometry=OdometryConfig(method=method), use_tf=False)
    analysis = analyse_frames(rec, cfg)
    t0 = time.perf_counter()
    poses, _ = camera_poses(rec, analysis, cfg)
    dt = time.perf_counter() - t0
    T0 = gt.camera_pose_at(rec.frames[0].stamp_ns)
    err = [np.linalg.norm((inverse(T0) @ gt.camera_pose_at(f.stamp_ns))[:3, 3] - P[:3, 3]) for f, P in zip(rec.frames, poses)]
    return float(np.mean(err)), float(np.max(err)), dt


PEERS = {"ray": {"fit_support": None}, "rim_as_arm": {"rim_px": 0}}


def run_demo(rec, config):
    """The demo, or None and the one-line error `demo` would exit 2 with (no contact found, ...)."""
    try:
        return process_demo(rec, config), ""
    except InputError as e:
        return None, str(e)


def print_contacts(row: dict, rest: str = "") -> None:
    t = ", ".join(f"{d['object']} {d['chamfer_mm']:.2f}" for d in row["templates"])
    c = ", ".join(f"{e:.1f}" for e in row["contact_error_mm"])
    for n in PEERS:
        c += f"; {n} " + ", ".join(f"{e:.1f}" for e in row[f"contact_error_{n}_mm"])
    print(f"{row['task']}: template chamfer mm [{t}] | contacts {row['contacts_found']}/{row['contacts_true']} "
          f"err mm [{c}]{rest}{' | ' + row['error'] if row['error'] else ''}", flush=True)


def contact_summary(rows: list[dict]) -> str:
    """Per touch (paired by time; a missed touch is counted, not averaged) and per recording (the
    right number of contacts, as a recipe's steps take them), for the shipped estimate and each peer."""
    def one(key: str, found: str) -> tuple[str, np.ndarray]:
        e = np.array([x for r in rows for x in r[key]])
        right = sum(r[found] == r["contacts_true"] for r in rows)
        return (f"{int((e <= 10).sum())}/{len(e)} touches within 1 cm, {int((~np.isfinite(e)).sum())} missed, "
                f"{right}/{len(rows)} recordings with the right number of contacts"), e
    text, ce = one("contact_error_mm", "contacts_found")
    out = [f"contacts: {text}"]
    for n in PEERS:
        t, cp = one(f"contact_error_{n}_mm", f"contacts_found_{n}")
        both = np.isfinite(ce) & np.isfinite(cp)
        if both.any():
            out.append(f"peer {n}: {t}; mean error {np.mean(cp[both]):.1f} against {np.mean(ce[both]):.1f} mm over "
                       f"the touches both found ({np.mean(cp[both]) / np.mean(ce[both]):.2f}x)")
        else:
            out.append(f"peer {n}: {t}; no touch found by both")
    return "; ".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=Path, default=Path(__file__).resolve().parents[1] / "recordings")
    ap.add_argument("--tasks", default=",".join(TASKS))
    ap.add_argument("--contacts-only", action="store_true", help="only `demo`: template and contacts (no scan, no odometry)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    rows = []
    for task in args.tasks.split(","):
        demo_path, target_path = args.recordings / f"{task}_demo.mcap", args.recordings / f"{task}_target.mcap"
        rec, gt = read_recording(demo_path), read_ground_truth(demo_path)
        t0 = time.perf_counter()
        demo, error = run_demo(rec, PerceptionConfig())
        t_demo = time.perf_counter() - t0
        tmpl = best_surface_errors(demo.templates, rec, gt, demo.frame) if demo else []
        cerr = demo_contact_errors(rec, gt, demo)
        # peers in the same process: the fingertip's centre one radius along the ray (before stop 37),
        # and the hand's rim counted as arm (before stop 38)
        base = PerceptionConfig()
        peers = {name: run_demo(rec, replace(base, contact=replace(base.contact, **change)))[0]
                 for name, change in PEERS.items()}
        row = {
            "task": task,
            "templates": [{"object": n, "chamfer_mm": 1000 * e.chamfer, "accuracy_mm": 1000 * e.accuracy,
                           "completeness_mm": 1000 * e.completeness, "seen": e.seen_fraction} for n, e in tmpl],
            "contacts_found": len(demo.contacts) if demo else 0, "contacts_true": len(gt.contacts),
            "contact_error_mm": [1000 * e for e in cerr],
            **{f"contact_error_{n}_mm": [1000 * e for e in demo_contact_errors(rec, gt, d)] for n, d in peers.items()},
            **{f"contacts_found_{n}": len(d.contacts) if d else 0 for n, d in peers.items()},
            "warnings": demo.report.warnings if demo else [], "error": error,
            "seconds": {"demo": t_demo},
        }
        rows.append(row)
        if args.contacts_only or demo is None:
            if not args.json:
                print_contacts(row)
            continue
        odo = {m: trajectory_error(rec, gt, m) for m in ("rgbd", "kiss-icp")}
        trec, tgt = read_recording(target_path), read_ground_truth(target_path)
        t0 = time.perf_counter()
        scan = process_scan(trec, PerceptionConfig())
        t_scan = time.perf_counter() - t0
        targ = best_surface_errors(scan.objects, trec, tgt, scan.frame)
        scan_odo = process_scan(trec, replace(PerceptionConfig(), use_tf=False))
        targ_odo = best_surface_errors(scan_odo.objects[:1], trec, tgt, scan_odo.frame)
        row.update({
            "targets": [{"object": n, "chamfer_mm": 1000 * e.chamfer, "accuracy_mm": 1000 * e.accuracy,
                         "completeness_mm": 1000 * e.completeness} for n, e in targ],
            "target_without_tf_chamfer_mm": 1000 * targ_odo[0][1].chamfer,
            "odometry_mm": {m: {"mean": 1000 * v[0], "max": 1000 * v[1], "seconds": v[2]} for m, v in odo.items()},
            "seconds": {"demo": t_demo, "scan": t_scan},
        })
        if not args.json:
            g = ", ".join(f"{d['object']} {d['chamfer_mm']:.2f}" for d in row["targets"])
            o = ", ".join(f"{m} {v['mean']:.1f}/{v['max']:.1f}" for m, v in row["odometry_mm"].items())
            print_contacts(row, f" | target chamfer mm [{g}] (no /tf: {row['target_without_tf_chamfer_mm']:.2f}) | "
                                f"odometry mean/max mm {o} | demo {t_demo:.1f} s, scan {t_scan:.1f} s")
    if args.json:
        print(json.dumps(rows, indent=2))
    else:
        tm = [d["chamfer_mm"] for r in rows for d in r["templates"]]
        line = f"summary: template chamfer mean {np.mean(tm):.2f} mm (max {np.max(tm):.2f})" if tm else "summary: no template"
        tg = [r["targets"][0]["chamfer_mm"] for r in rows if r.get("targets")]
        if tg:  # a task whose demo failed has no scan either
            line += f"; target chamfer mean {np.mean(tg):.2f} mm (max {np.max(tg):.2f}) over {len(tg)} tasks"
        print(line + "; " + contact_summary(rows))


if __name__ == "__main__":
    main()
