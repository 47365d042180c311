"""Demo and scan processing replayed from the bundled recordings, against their ground truth."""

import json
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
    errors = contact_errors(rec, gt, summary["frame"], found)
    assert max(errors) < 0.01, errors  # goal 1 cm; measured 2.8 and 1.1 mm (the fitted fingertip's centre snapped to the surface)
    for c, p in zip(summary["contacts"], found):
        np.testing.assert_allclose(template.vertices[c["vertex"]], p, atol=1e-5)  # on the template surface
        assert 0 < c["confidence"] <= 1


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
