"""`demo` on real-like and real recordings: speed against the old path in the same run, and whether
it finds the touched object and the contact or says it could not.

1. Speed (issue 13 item 7: 72 frames of 640x480 from a fixed camera in under 15 s on 2 cores): the
   shared DexYCB sequence when it is here (../shared/real_rgbd, nominal D415 intrinsics), else a
   simulated `real_like` recording at 640x480. Peer in the same process: the old path (the camera
   taken as moving: RGB-D odometry; the fixed skin-colour box for hands).
2. Conditions (the validation set the settings were chosen on): every preset of
   simulation/conditions.py below, banana scene, seeds 0-1 (fixed camera where the preset has none
   and an orbit would hide the difference). Verdict per run: good (every true contact found within
   1 cm), said (an error, or a warning specific to the result), wrong (off by more than 1 cm with
   nothing but the generic fallback warning).
Pictures: contacts.png of the real sequence and a mask overlay, in outputs/bench_real/ (ignored by
git: DexYCB's terms keep its frames, and pictures made of them, out of the repository).

Run: .venv/bin/python benchmarks/bench_real_perception.py [--skip-conditions | --skip-speed] [--seeds N] [--first-seed K]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from demo2robot.errors import InputError
from demo2robot.perception.demo import process_demo
from demo2robot.perception.frames import PerceptionConfig, analyse_frames, camera_poses

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "real_rgbd" / "dexycb_932122060857"
D415_NOMINAL = "616,616,320,240"
FIGURES = ROOT / "outputs" / "bench_real"
CONDITIONS = [("default", {"fixed_camera": True}), ("cloth_folds", {"fixed_camera": True}),
              ("black_cloth", {"fixed_camera": True}), ("dim_cool", {"fixed_camera": True}),
              ("dark_skin", {"fixed_camera": True}), ("skin_print", {"fixed_camera": True}),
              ("white_print", {"fixed_camera": True}), ("edge_entry", {"fixed_camera": True}),
              ("forearm", {}), ("arm_across", {}), ("real_like", {}),
              ("default", {}), ("cloth_folds", {}), ("white_print", {}), ("dark_skin", {})]


def timed(rec, config):
    t0 = time.perf_counter()
    try:
        demo, error = process_demo(rec, config), ""
    except InputError as exc:
        demo, error = None, str(exc)
    return demo, error, time.perf_counter() - t0


def describe(demo, error) -> str:
    if demo is None:
        return f"error: {error.split(': ', 1)[-1]}"
    sizes = ", ".join(f"{np.ptp(m.vertices, axis=0).max() * 100:.1f} cm" for m in demo.templates)
    contacts = ", ".join(f"{c.index} on {c.object} frames {c.frames[0]}-{c.frames[1]} conf {c.confidence:.2f}"
                         for c in demo.contacts)
    return f"templates [{sizes}]; contacts [{contacts}]; {len(demo.report.warnings)} warnings"


def speed(tmp: Path) -> None:
    if SHARED.is_dir():
        from demo2robot.io.formats import open_recording
        rec = open_recording(SHARED, intrinsics=D415_NOMINAL)
        source = f"shared DexYCB sequence ({SHARED.name})"
    else:
        from demo2robot.io.recording import read_recording
        from demo2robot.simulation.conditions import record_condition
        path = tmp / "real_like_640.mcap"
        record_condition(path, "real_like", scene="banana", width=640, height=480, hand_mask=False)
        rec = read_recording(path)
        source = "simulated real_like, 640x480 (the shared sequence is not here)"
    print(f"## Speed: {source}, {len(rec.frames)} frames {rec.intrinsics.width}x{rec.intrinsics.height}")
    new, new_err, t_new = timed(rec, PerceptionConfig())
    # the peer: the camera taken as moving, as before (segmentation, then RGB-D odometry on every
    # frame: the stage that took 101 of 122 s); timed up to the poses, since on a recording without a
    # recognisable hand the old path stops there with an error
    old_cfg = replace(PerceptionConfig(), camera="moving")
    t0 = time.perf_counter()
    camera_poses(rec, analyse_frames(rec, old_cfg), old_cfg)
    t_old = time.perf_counter() - t0
    print(f"- now (fixed camera detected, landmarks + learned skin, else fallbacks), whole demo: {t_new:.1f} s; "
          f"{describe(new, new_err)}")
    print(f"- peer, same process: the camera taken as moving (segmentation + RGB-D odometry only): {t_old:.1f} s")
    print(f"- ratio peer / now: {t_old / t_new:.1f}x")
    if new is not None:
        for w in new.report.warnings:
            print(f"  - warning: {w}")
        print(f"  - camera {new.report.camera}, hands {new.report.hands}, table tolerance "
              f"{new.report.table_tolerance * 1000:.1f} mm, surface departs {new.report.table_departure * 1000:.0f} mm")
        FIGURES.mkdir(parents=True, exist_ok=True)
        from demo2robot.perception.outputs import write_demo
        write_demo(new, tmp / "real_out", rec.intrinsics)
        (FIGURES / "real_contacts.png").write_bytes((tmp / "real_out" / "contacts.png").read_bytes())
    overlay(rec, FIGURES / "real_masks.png")


def overlay(rec, out: Path, frames=(0, 40, 60, 73)) -> None:
    """Table (untouched), objects (blue), hand and arm (green), hand (red) on a few frames."""
    import cv2
    analysis = analyse_frames(rec, PerceptionConfig())
    tiles = []
    for k in [k for k in frames if k < len(rec.frames)]:
        a, img = analysis[k], rec.frames[k].color[..., ::-1].astype(np.float32)
        for mask, colour in ((a.objects, (255, 80, 0)), (a.arm, (0, 200, 0)), (a.hand, (0, 0, 255))):
            img[mask] = 0.45 * img[mask] + 0.55 * np.array(colour, np.float32)
        img = img.astype(np.uint8)
        cv2.putText(img, f"frame {k}", (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(img)
    legend = np.zeros((28, tiles[0].shape[1] * 2, 3), np.uint8)
    cv2.putText(legend, "blue: objects   green: arm   red: hand (contacts only beside it)", (8, 19),
                cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    rows = [np.hstack(tiles[i:i + 2]) for i in range(0, len(tiles) - 1, 2)]
    out.parent.mkdir(parents=True, exist_ok=True)
    ok, buf = cv2.imencode(".png", np.vstack([legend, *rows]))
    out.write_bytes(buf.tobytes())


def conditions(tmp: Path, seeds: int, first_seed: int = 0) -> None:
    from demo2robot.evaluation.perception import demo_contact_errors
    from demo2robot.io.recording import read_ground_truth, read_recording
    from demo2robot.simulation.conditions import record_condition
    print(f"\n## Conditions (banana, seeds {first_seed}-{first_seed + seeds - 1})\n")
    print("| preset | camera | verdicts | contact error mm | notes |")
    print("|---|---|---|---|---|")
    totals = {"good": 0, "said": 0, "wrong": 0}
    for name, overrides in CONDITIONS:
        verdicts, errors, notes = [], [], set()
        for seed in range(first_seed, first_seed + seeds):
            path = tmp / f"{name}_{'fixed' if overrides else 'own'}_{seed}.mcap"
            record_condition(path, name, scene="banana", seed=seed, hand_mask=False, **overrides)
            rec, gt = read_recording(path), read_ground_truth(path)
            demo, error, _ = timed(rec, PerceptionConfig())
            if demo is None:
                verdicts.append("said")
                notes.add(error.split(": ", 1)[-1][:60])
                continue
            err = demo_contact_errors(rec, gt, demo)
            errors += [f"{1000 * e:.1f}" for e in err]
            specific = [w for w in demo.report.warnings if not w.startswith("hand landmarks unavailable")]
            good = len(demo.contacts) == len(gt.contacts) and max(err) < 0.01
            verdicts.append("good" if good else "said" if specific else "wrong")
            notes.update(w.split(" (")[0][:50] for w in specific)
        for v in verdicts:
            totals[v] += 1
        camera = "fixed" if overrides.get("fixed_camera") or name in ("forearm", "arm_across", "real_like") else "orbit"
        print(f"| {name} | {camera} | {', '.join(verdicts)} | {', '.join(errors) or '-'} | {'; '.join(sorted(notes))} |",
              flush=True)
    print(f"\ntotal: {totals['good']} good, {totals['said']} said they could not (error or warning), "
          f"{totals['wrong']} wrong without a warning")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skip-conditions", action="store_true")
    ap.add_argument("--skip-speed", action="store_true", help="only the conditions (the speed part runs the slow peer)")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--first-seed", type=int, default=0,
                    help="0-1: the validation seeds the settings were chosen on; 2-3: the test split, scored once")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if not args.skip_speed:
            speed(Path(tmp))
        if not args.skip_conditions:
            conditions(Path(tmp), args.seeds, args.first_seed)


if __name__ == "__main__":
    main()
