"""Demo and scan processing replayed from the bundled recordings, against their ground truth."""

import json
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from demo2robot.evaluation.perception import contact_errors, gt_to_output, object_world_mesh, surface_error
from demo2robot.io.meshes import load_mesh
from demo2robot.io.recording import copy_recording, read_ground_truth, read_recording
from helpers import assert_one_line_error, run_cli

RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"
DEMO = RECORDINGS / "peel_banana_demo.mcap"
TARGET = RECORDINGS / "peel_banana_target.mcap"




def _chamfer(mesh, path, frame):
    rec, gt = read_recording(path), read_ground_truth(path)
    truth = object_world_mesh(gt, "banana", rec.frames[0].stamp_ns)
    cams = [gt.camera_pose_at(f.stamp_ns) for f in rec.frames]
    return surface_error(mesh, truth, gt_to_output(rec, gt, frame), cams, rec.intrinsics, n=6000)


def test_bundled_recordings_exist_and_fit_the_size_budget():
    files = sorted(RECORDINGS.glob("*.mcap"))
    tasks = {"peel_banana", "flower_arrangement", "place_shoes", "decorate_christmas_tree", "pull_out_carrot",
             "point_object_parts_with_pen"}
    assert {f.name for f in files} == {f"{t}_{r}.mcap" for t in tasks for r in ("demo", "target")}
    assert sum(f.stat().st_size for f in files) <= 30_000_000
    for f in files:
        rec = read_recording(f, allow_truncated=False)
        assert rec.metadata.task in tasks and (rec.pose_frame is not None) == f.name.endswith("_target.mcap")


@pytest.fixture(scope="module")
def demo_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    proc = run_cli("demo", DEMO, "--out", out, "--json")
    assert proc.returncode == 0, proc.stderr
    return out, json.loads(proc.stdout)


def test_demo_replay_meets_the_accuracy_goals(demo_out):
    out, summary = demo_out
    assert {p.name for p in out.iterdir()} == {"template.ply", "contacts.json", "contacts.png"}
    assert json.loads((out / "contacts.json").read_text()) == summary
    assert summary["frame"] == "camera_0" and len(summary["contacts"]) == 2
    template = load_mesh(out / "template.ply")
    assert template.vertex_colors is not None
    err = _chamfer(template, DEMO, summary["frame"])
    assert err.chamfer < 0.003 and err.seen_fraction > 0.5
    rec, gt = read_recording(DEMO), read_ground_truth(DEMO)
    found = [np.array(c["position"]) for c in summary["contacts"]]
    errors = contact_errors(rec, gt, summary["frame"], found, [c["frames"] for c in summary["contacts"]])
    assert max(errors) < 0.01, errors  # goal 1 cm; measured 1.8 and 1.1 mm (the fitted fingertip's centre snapped to the surface)
    for c, p in zip(summary["contacts"], found):
        np.testing.assert_allclose(template.vertices[c["vertex"]], p, atol=1e-5)  # on the template surface
        assert 0 < c["confidence"] <= 1
        assert c["estimate"] == "fingertip"  # a fingertip was seen on the object: no warning
    assert not [w for w in summary["warnings"] if "touched pixels" in w or "no touch was seen" in w]


def test_a_touch_the_hand_hid_is_said_to_be_missing(tmp_path):
    """Seed 11 of the carrot demo (a validation seed): the first hold is behind the hand, no frame
    shows hand and carrot at one depth, and `demo` finds one contact for two touches. It must say so."""
    rec = tmp_path / "pull_out_carrot_demo.mcap"
    proc = run_cli("record", "--scene", "pull_out_carrot", "--role", "demo", "--seed", 11, "--out", rec)
    assert proc.returncode == 0, proc.stderr
    proc = run_cli("demo", rec, "--out", tmp_path / "out", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    frames = read_recording(rec).frames
    first = min(read_ground_truth(rec).contacts, key=lambda c: c["stamp_ns"])
    k = int(np.argmin([abs(f.stamp_ns - first["stamp_ns"]) for f in frames]))  # the hidden touch's frame
    if any(a - 2 <= k <= b for a, b in (c["frames"] for c in summary["contacts"])):
        return  # found after all: nothing to say (perception got better)
    warned = [tuple(map(int, re.search(r"frames (\d+)-(\d+)", w).groups()))
              for w in summary["warnings"] if "no touch was seen" in w]
    assert any(a - 2 <= k <= b for a, b in warned), (k, summary["warnings"])


def test_landmarks_on_an_object_do_not_make_it_the_hand(monkeypatch):
    """MediaPipe once called a pink kettle a hand, in one frame before the hand came (the carrot demo at
    seed 4). The colour learned there made the kettle the hand in every frame, touching from frame 0,
    and `demo` exited 2 with nothing to fuse. The same false hand set on the bundled carrot demo's
    largest object: `demo` must find the hands with the fixed box instead, say so, and keep the
    contacts (measured 1.3 and 2.0 mm)."""
    import cv2

    import demo2robot.perception.hands as hands
    from demo2robot.evaluation.perception import demo_contact_errors
    from demo2robot.perception.demo import process_demo
    from demo2robot.perception.frames import PerceptionConfig, analyse_frames
    from demo2robot.perception.landmarks import HandLandmarks
    path = RECORDINGS / "pull_out_carrot_demo.mcap"
    rec, false_frame = read_recording(path), 5
    objects = analyse_frames(rec, replace(PerceptionConfig(), hands="skin")).frames[false_frame].objects
    _, labels, stats, centres = cv2.connectedComponentsWithStats(objects.astype(np.uint8))
    i = 1 + int(np.argmax(stats[1:, 4]))
    palm = 0.25 * min(stats[i, 2], stats[i, 3])
    wrist = centres[i] + (0, palm)  # an open hand pointing up, inside the object's outline
    tips = [wrist + (off * palm, -palm * (0.6 if f == 0 else 1.0) - palm * 0.25 * j)
            for f, off in enumerate((-0.5, -0.25, 0.0, 0.25, 0.5)) for j in range(1, 5)]
    false_hand = HandLandmarks(np.array([wrist] + tips), 0.54)
    assert labels[tuple(np.round(false_hand.uv[:, ::-1]).astype(int).T)].tolist().count(i) == 21

    class OneFalseHand:
        name, k = "fake", 0

        def detect(self, color):
            self.k += 1
            return [false_hand] if self.k - 1 == false_frame else []

    monkeypatch.setattr(hands, "load_mediapipe", lambda: (OneFalseHand(), ""))
    demo = process_demo(rec, PerceptionConfig())
    assert demo.hands_backend == "skin-box" and demo.report.landmark_frames == 1
    assert "were the landmarks on an object?" in demo.report.warnings[0]
    errors = demo_contact_errors(rec, read_ground_truth(path), demo)
    assert len(demo.contacts) == 2 and max(errors) < 0.01, errors


def _visible_finger(centre, axis, radius, rng, noise=0.0005):
    """Camera-frame points of a capsule finger (tip sphere at `centre`, shaft along `axis`) that face the
    camera at the origin: a convex surface sees itself nowhere else."""
    axis = axis / np.linalg.norm(axis)
    pts, normals = [], []
    d = rng.normal(size=(20000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    tip_half = d @ axis <= 0
    pts.append(centre + radius * d[tip_half])
    normals.append(d[tip_half])
    t = rng.uniform(0, 0.05, 20000)
    radial = d - (d @ axis)[:, None] * axis
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    pts.append(centre + t[:, None] * axis + radius * radial)
    normals.append(radial)
    pts, normals = np.vstack(pts), np.vstack(normals)
    seen = np.einsum("ij,ij->i", normals, -pts) > 0
    return pts[seen] + rng.normal(0, noise, (seen.sum(), 3))


def test_the_fingertip_centre_is_fitted_not_one_radius_along_the_ray():
    """A finger reaching down in front of an oblique camera: its lowest skin is on its silhouette, so
    one radius along the ray misses the centre; the fitted sphere finds it."""
    from demo2robot.perception.contacts import ContactConfig, fingertip, fingertip_centre, scaled
    rng = np.random.default_rng(0)
    up = np.array([0.0, -0.8, -0.6])  # the table's normal in the camera frame, towards the camera
    centre, r = np.array([0.02, 0.01, 0.5]), 0.008
    away = np.array([0.0, 0.0, 1.0]) - (up @ [0.0, 0.0, 1.0]) * up  # the hand comes from beyond the object
    points = _visible_finger(centre, up + 0.5 * away / np.linalg.norm(away), r, rng)
    heights = points @ up
    tip = fingertip(points, heights)
    behind = fingertip_centre(tip, points, r, None)
    fitted = fingertip_centre(tip, points, r, 0.6)
    assert np.linalg.norm(behind - centre) > 0.008  # one radius along the ray: more than a radius off here
    assert np.linalg.norm(fitted - centre) < 0.0015
    # too few points, a sphere the tip is not on, or one in front of the skin: one radius along the ray
    np.testing.assert_allclose(fingertip_centre(tip, points, r, 0.6, min_points=len(points) + 1), behind)
    np.testing.assert_allclose(fingertip_centre(tip, points, r, 0.6, max_offset=1e-4), behind)
    # the inside of a bowl of the finger's size, facing the camera: a sphere fits it exactly, but one
    # in front of the skin, which no finger is
    d = rng.normal(size=(4000, 3))
    bowl = centre + r * (d / np.linalg.norm(d, axis=1, keepdims=True))[d[:, 2] > 0]
    rim = bowl[np.argmin(bowl[:, 2])]
    np.testing.assert_allclose(fingertip_centre(rim, bowl, r, 2.0), fingertip_centre(rim, bowl, r, None))
    # the minimum is a pixel count, chosen at 320 px wide like the other pixel settings
    assert scaled(ContactConfig(), 2.0).fit_min_points == 4 * ContactConfig().fit_min_points


def test_fingertip_ignores_hand_pixels_far_from_the_touch():
    from demo2robot.perception.contacts import fingertip, hand_core
    rng = np.random.default_rng(0)
    finger = np.column_stack([rng.uniform(-0.01, 0.01, 200), rng.uniform(-0.01, 0.01, 200), rng.uniform(0.5, 0.52, 200)])
    heights = 0.05 + (finger[:, 2] - 0.5)  # the finger's lowest skin stands 5 cm above the table
    stray = np.array([[0.2, -0.2, 0.64]] * 5)  # mixed edge pixels with the table's depth, far away
    points, h = np.vstack([finger, stray]), np.concatenate([heights, np.zeros(5)])
    touch = np.array([[0.0, 0.0, 0.5]])
    assert np.linalg.norm(fingertip(points, h, touch) - [0, 0, 0.5]) < 0.015
    assert np.linalg.norm(fingertip(points, h) - stray[0]) < 1e-9  # without the touch it is fooled
    mask = np.zeros((20, 20), bool)
    mask[5:15, 5:15] = True
    assert hand_core(mask).sum() == 64  # the outline is gone


def test_ground_truth_topics_do_not_change_the_outputs(demo_out, tmp_path):
    out, summary = demo_out
    stripped = copy_recording(DEMO, tmp_path / "stripped.mcap")
    proc = run_cli("demo", stripped, "--out", tmp_path / "d")
    assert proc.returncode == 0, proc.stderr
    again = json.loads((tmp_path / "d" / "contacts.json").read_text())
    assert {**again, "recording": None} == {**summary, "recording": None}
    assert (tmp_path / "d" / "template.ply").read_bytes() == (out / "template.ply").read_bytes()


def test_scan_uses_tf_poses_and_meets_the_goal(tmp_path):
    proc = run_cli("scan", TARGET, "--out", tmp_path / "target.ply")
    assert proc.returncode == 0, proc.stderr
    assert "frame 'world'" in proc.stdout
    err = _chamfer(load_mesh(tmp_path / "target.ply"), TARGET, "world")
    assert err.chamfer < 0.003
    from demo2robot.io.meshes import mesh_frame
    assert mesh_frame(tmp_path / "target.ply") == "world"  # the mesh says where it is
    assert (tmp_path / "target.png").read_bytes()[:4] == b"\x89PNG"  # the picture of what was scanned


def test_scan_without_tf_falls_back_to_odometry(tmp_path):
    from demo2robot.perception.frames import PerceptionConfig
    from demo2robot.perception.scan import process_scan
    stripped = copy_recording(TARGET, tmp_path / "no_tf.mcap", drop_topics=("/tf",))
    rec = read_recording(stripped)
    assert rec.pose_frame is None
    scan = process_scan(rec, PerceptionConfig())
    assert scan.frame == "camera_0"
    assert _chamfer(scan.target, TARGET, "camera_0").chamfer < 0.003




def test_no_hand_and_no_contact_are_clean_errors(tmp_path):
    out = tmp_path / "no_hand"
    assert_one_line_error(run_cli("demo", TARGET, "--out", out), TARGET.name, "no hand in any frame", "target scan")
    assert not out.exists() or not any(out.iterdir())
    # the hand reaches in but the recording stops before it touches the banana
    short = tmp_path / "short.mcap"
    proc = run_cli("record", "--scene", "banana", "--frames", 25, "--out", short)
    assert proc.returncode == 0, proc.stderr
    out = tmp_path / "no_contact"
    assert_one_line_error(run_cli("demo", short, "--out", out), "short.mcap", "no hand-object contact")
    assert not out.exists() or not any(out.iterdir())


def test_skin_detector_finds_the_hand_and_not_the_objects():
    from demo2robot.perception.hands import detect_hands
    from demo2robot.simulation.rgbd import render_rgbd
    from demo2robot.simulation.scene import TaskScene
    from demo2robot.simulation.tasks import TASKS
    from demo2robot.io.recording import Intrinsics
    intr = Intrinsics.pinhole(320, 240, 307.0)
    for name in ("place_shoes", "pull_out_carrot", "peel_banana"):  # a red shoe, an orange carrot, a yellow banana
        scene = TaskScene(TASKS[name], "demo")
        state = scene.timeline(20, 10)[26]  # holding the first contact
        surfaces = scene.surfaces(state)
        render = render_rgbd(surfaces, intr, state.camera)
        hand_id = [s.name for s in surfaces].index("hand")
        truth = render.surface_ids == hand_id
        above = render.surface_ids >= 1
        masks, report = detect_hands([render.color], [np.ones(above.shape, np.float32)], [above], None, "skin")
        found = masks[0].hand
        assert report.backend == "skin-box"
        assert (found & truth).sum() / truth.sum() > 0.9
        assert (found & ~truth).sum() < 0.05 * truth.sum()


def test_rgbd_odometry_tracks_the_orbit_and_kiss_icp_is_configured_for_tabletop_range():
    from demo2robot.geometry.rigid import inverse
    from demo2robot.perception.frames import PerceptionConfig, analyse_frames, camera_poses
    from demo2robot.perception.odometry import OdometryConfig
    rec, gt = read_recording(TARGET), read_ground_truth(TARGET)
    cfg = replace(PerceptionConfig(), use_tf=False)
    analysis = analyse_frames(rec, cfg)
    T0 = gt.camera_pose_at(rec.frames[0].stamp_ns)
    truth = [inverse(T0) @ gt.camera_pose_at(f.stamp_ns) for f in rec.frames]
    poses, frame = camera_poses(rec, analysis, cfg)
    assert frame == "camera_0"
    assert max(np.linalg.norm(p[:3, 3] - t[:3, 3]) for p, t in zip(poses, truth)) < 0.005
    # kiss-icp on the first frames (it needs small steps: 18 degrees per frame is beyond it, see RESULTS.md)
    kiss, _ = camera_poses(rec, analysis, replace(cfg, odometry=OdometryConfig(method="kiss-icp")))
    assert len(kiss) == len(rec.frames) and np.allclose(kiss[0], np.eye(4))


_PLANE_SNIPPET = """
import sys
import numpy as np
from demo2robot.io.recording import read_recording
from demo2robot.perception.segmentation import fit_table_plane
rec = read_recording(sys.argv[1])
planes = [fit_table_plane(f.depth, rec.intrinsics) for f in rec.frames[:8]]
print(np.array([np.r_[p.normal, p.d] for p in planes]).tobytes().hex())
"""


def test_table_plane_is_identical_in_every_process():
    """open3d's multithreaded RANSAC picked other inliers from run to run, which changed the fused
    meshes and the matches downstream (a CI run planned differently from the same recordings)."""
    import subprocess
    import sys
    rec = RECORDINGS / "point_object_parts_with_pen_target.mcap"
    outs = {subprocess.run([sys.executable, "-c", _PLANE_SNIPPET, str(rec)], capture_output=True, text=True,
                           check=True).stdout for _ in range(3)}
    assert len(outs) == 1
    planes = np.frombuffer(bytes.fromhex(outs.pop().strip())).reshape(-1, 4)
    assert np.all(planes[:, 3] > 0) and np.allclose(np.linalg.norm(planes[:, :3], axis=1), 1)


def _finger_beside_a_pen(hand_depth: float, rim_depth: float, pen_depth: float):
    """A finger (the strict skin colour) whose 2 px rim only the loose colour model gives (arm, not
    hand), beside a pen, on a table at 0.40 m: (analysis, depth, hand, rim, pen)."""
    from demo2robot.perception.frames import FrameAnalysis
    h, w = 60, 80
    depth = np.full((h, w), 0.40, np.float32)
    hand, rim, pen = np.zeros((h, w), bool), np.zeros((h, w), bool), np.zeros((h, w), bool)
    hand[20:30, 10:36] = True
    rim[18:32, 8:38] = True
    rim &= ~hand
    pen[15:35, 38:70] = True
    depth[hand], depth[rim], depth[pen] = hand_depth, rim_depth, pen_depth
    a = FrameAnalysis(table=None, above=hand | rim | pen, hand=hand, arm=hand | rim, fingertips=np.zeros((0, 2)),
                      finger_px=0.0, objects=pen)
    return a, depth, hand, rim, pen


def test_a_touch_seen_only_beside_the_fingers_rim_is_found():
    """The finger's front at 0.330 m, its rim (its side) receding to 0.340 m, against a pen at 0.348 m:
    18 mm behind the front, past the 1 cm depth tolerance; beside the rim, 8 mm behind it. Counted as
    arm, the rim hid the pen pixels next to it and took its depth out of the comparison."""
    from demo2robot.perception.contacts import ContactConfig, touching_pixels
    from demo2robot.perception.demo import _candidates, _touch_region
    from demo2robot.perception.frames import FrameAnalysis

    a, depth, hand, rim, pen = _finger_beside_a_pen(0.330, 0.340, 0.348)
    config = ContactConfig()
    region = _touch_region(a, depth, config)
    touched = touching_pixels(depth, region, _candidates(a, region, config), config)
    assert len(touched) >= config.min_pixels, len(touched)
    assert pen.reshape(-1)[touched].all()
    # the rim's depth is what lets the pen pass: with the finger's front alone nothing touches
    assert len(touching_pixels(depth, hand, pen, config)) == 0
    # a forearm well clear of the fingers still keeps its neighbours from counting
    arm = hand | rim
    arm[40:60, 0:80] = True
    depth[40:60, :] = 0.348
    a = FrameAnalysis(table=None, above=a.above | arm, hand=hand, arm=arm, fingertips=np.zeros((0, 2)), finger_px=0.0,
                      objects=pen)
    region = _touch_region(a, depth, config)
    assert not region[45:].any()


def test_a_finger_in_front_of_an_object_does_not_touch_it_through_its_rim():
    """The rim joins the hand only at the hand's depth: edge pixels that see the pen 6 cm behind a
    hovering finger (a RealSense's mixed pixels, or the loose colour model taking the object's edge)
    would stretch the hand's depth range to the pen's and make it a touch."""
    from demo2robot.perception.contacts import ContactConfig, touching_pixels
    from demo2robot.perception.demo import _candidates, _touch_region

    a, depth, hand, rim, pen = _finger_beside_a_pen(0.30, 0.36, 0.36)
    config = ContactConfig()
    region = _touch_region(a, depth, config)
    assert not (region & rim).any()
    assert len(touching_pixels(depth, region, _candidates(a, region, config), config)) == 0


def test_a_missed_touch_is_counted_missed_and_does_not_shift_the_later_ones():
    """contact_errors pairs by time: the demo's two touches, only the second found."""
    from demo2robot.geometry.rigid import transform
    rec, gt = read_recording(DEMO), read_ground_truth(DEMO)
    T = gt_to_output(rec, gt, "camera_0")
    first, second = sorted(gt.contacts, key=lambda c: c["stamp_ns"])
    frame = min(range(len(rec.frames)), key=lambda k: abs(rec.frames[k].stamp_ns - second["stamp_ns"]))
    p = transform(T @ gt.object_pose_at(second["object"], rec.frames[0].stamp_ns), np.array(second["position_object"])[None])[0]
    errors = contact_errors(rec, gt, "camera_0", [p], [(frame + 1, frame + 3)])
    assert errors[0] == float("inf") and errors[1] < 1e-9, errors
    # by order (no spans), the second touch's contact is compared with the first touch
    assert contact_errors(rec, gt, "camera_0", [p])[0] > 0.01


def test_a_contact_placed_from_the_touched_pixels_is_said_to_be_so():
    """No fingertip seen on the object: the contact is the touched pixels' median, which on the
    simulated fixed camera lay 1.6 cm off (edge_entry, seed 1) with no warning; now one says so."""
    from demo2robot.geometry.mesh import Mesh
    from demo2robot.perception.contacts import ContactConfig
    from demo2robot.perception.demo import Contact, plausibility_warnings

    box = Mesh(np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], float), np.array([[0, 1, 2]]))
    tip, pixels = (Contact(k, 0, np.zeros(3), 0, 5, (5, 9), 0.9, on) for k, on in ((0, True), (1, False)))
    warnings = plausibility_warnings([box], [tip, pixels], [], ContactConfig())
    assert len(warnings) == 1 and warnings[0].startswith("contact 1 was placed from the touched pixels"), warnings


def test_contacts_json_says_which_estimate_each_contact_is_and_reads_it_back(demo_out, tmp_path):
    from dataclasses import replace as dc_replace
    from demo2robot.perception.outputs import read_demo, write_demo
    out, _ = demo_out
    demo = read_demo(out)
    demo.contacts[1] = dc_replace(demo.contacts[1], from_fingertip=False)
    summary = write_demo(demo, tmp_path / "out", read_recording(DEMO).intrinsics)
    assert [c["estimate"] for c in summary["contacts"]] == ["fingertip", "touched pixels"]
    assert [c.from_fingertip for c in read_demo(tmp_path / "out").contacts] == [True, False]
