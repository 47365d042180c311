"""`demo` and `scan` under the conditions that broke them on real recordings (simulation/conditions.py):
a fixed camera, prints on objects, a forearm across the object, dim light, a cloth table. Done when:
the touched object is the template and the contact is on it, or the output says it could not
(an error, or a warning in the summary); never a confident wrong answer."""

import json

import numpy as np
import pytest

from demo2robot.errors import InputError
from demo2robot.evaluation.perception import demo_contact_errors
from demo2robot.io.recording import read_ground_truth, read_recording
from demo2robot.perception.demo import process_demo
from demo2robot.perception.frames import PerceptionConfig
from demo2robot.simulation.conditions import record_condition
from helpers import run_cli

# warnings that say something about this result (the fallback-box one is on every simulated run)
FALLBACK = "hand landmarks unavailable"


def _demo(tmp_path, name, seed=0, **overrides):
    path = tmp_path / f"{name}_{seed}.mcap"
    record_condition(path, name, scene="banana", seed=seed, **overrides)
    rec, gt = read_recording(path), read_ground_truth(path)
    try:
        demo = process_demo(rec, PerceptionConfig())
    except InputError as exc:
        return rec, gt, None, str(exc)
    return rec, gt, demo, ""


def _judge(rec, gt, demo, error):
    """'good' (contact within 1 cm on the touched object), 'said' (an error or a specific warning),
    or 'wrong' (a contact more than 1 cm off with nothing but the generic fallback warning)."""
    if demo is None:
        assert error, "no demo and no error"
        return "said"
    err = demo_contact_errors(rec, gt, demo)
    if len(demo.contacts) == len(gt.contacts) and max(err) < 0.01:
        return "good"
    specific = [w for w in demo.report.warnings if not w.startswith(FALLBACK)]
    return "said" if specific else "wrong"


def test_a_fixed_camera_demo_needs_no_odometry_and_finds_the_contact(tmp_path):
    rec, gt, demo, error = _demo(tmp_path, "fixed_camera")
    assert demo is not None, error
    assert demo.report.camera == "static" and demo.frame == "camera_0"
    assert all(np.array_equal(P, np.eye(4)) for P in demo.camera_poses)
    assert len(demo.templates) == 1 and 0.15 < np.ptp(demo.templates[0].vertices, axis=0).max() < 0.21  # the banana
    assert _judge(rec, gt, demo, error) == "good"


@pytest.mark.parametrize("name,overrides", [
    ("skin_print", {"fixed_camera": True}),  # a skin-coloured print on the banana: it was there before the hand
    ("white_print", {"fixed_camera": True}),
    ("arm_across", {}),  # the forearm over the object, sleeve and bare skin
    ("edge_entry", {"fixed_camera": True}),
    ("dim_cool", {"fixed_camera": True}),  # skin outside the fixed box, no landmarks on a drawn hand
    ("real_like", {}),
])
def test_hard_conditions_give_the_contact_or_say_they_could_not(tmp_path, name, overrides):
    verdicts = [_judge(*_demo(tmp_path, name, seed, **overrides)) for seed in (0, 1)]
    assert "wrong" not in verdicts, verdicts


def test_a_print_is_not_a_hand_with_a_fixed_camera(tmp_path):
    """The skin-coloured print is on the banana from the first frame; with a fixed camera only what came
    in front of the scene can be a hand, so the template is fused and the touch found."""
    rec, gt, demo, error = _demo(tmp_path, "skin_print", fixed_camera=True)
    assert demo is not None, error
    assert _judge(rec, gt, demo, error) == "good"


def test_a_contact_beside_a_skin_coloured_print_is_said_to_be_uncertain(tmp_path):
    """Where the object itself is skin-coloured the hand's outline against it is a guess. Seed 3 of the
    fixed-camera print (the test split's one confident miss, 31 mm off with only the fallback warning)
    now says so; a banana without a print does not."""
    rec, gt, demo, error = _demo(tmp_path, "skin_print", seed=3, fixed_camera=True)
    assert demo is not None, error
    assert any("skin-coloured part of the object" in w for w in demo.report.warnings), demo.report.warnings
    assert _judge(rec, gt, demo, error) != "wrong"
    _, _, plain, error = _demo(tmp_path, "fixed_camera")
    assert plain is not None, error
    assert not any("skin-coloured part" in w for w in plain.report.warnings), plain.report.warnings


def test_strict_turns_warnings_into_exit_3_and_contacts_json_carries_them(tmp_path):
    path = tmp_path / "fixed.mcap"
    record_condition(path, "fixed_camera", scene="banana", hand_mask=False)
    out = tmp_path / "out"
    proc = run_cli("demo", path, "--out", out, "--strict")
    assert proc.returncode == 3, proc.stderr
    summary = json.loads((out / "contacts.json").read_text())
    assert summary["warnings"] and summary["perception"]["camera"] == "static"
    from demo2robot.io.meshes import mesh_frame
    assert summary["frame"] == mesh_frame(out / "template.ply") == "camera_0"  # the mesh says where it is
    # searched in the whole stream, not at line starts: a fresh-clone CI run once failed the line-start
    # check with the line present in a rerun (another writer on stderr may share the line)
    assert "demo2robot: camera static" in proc.stderr, proc.stderr
    assert "demo2robot: objects: 1 kept" in proc.stderr, proc.stderr
    assert proc.stderr.count("demo2robot: warning:") == len(summary["warnings"]), proc.stderr
    assert run_cli("demo", path, "--out", tmp_path / "out2").returncode == 0  # without --strict: warnings only


def test_scan_from_one_viewpoint_takes_the_object_in_the_middle_or_the_picked_one(tmp_path):
    """A fixed camera's optical axes are one line: no fixation point. The target is the object nearest the
    image centre; --pick X,Y takes the object under that pixel instead."""
    path = tmp_path / "target.mcap"
    record_condition(path, "fixed_camera", scene="pull_out_carrot", role="target", scan_frames=4, hand_mask=False,
                     camera_elevation=70.0, camera_distance=0.6)
    rec, gt = read_recording(path), read_ground_truth(path)
    from demo2robot.geometry.rigid import inverse, transform
    from demo2robot.perception.pointcloud import project
    from demo2robot.perception.scan import process_scan
    T_cam_world = inverse(gt.camera_poses[0][1])
    pixels = {}
    for name in gt.objects:
        centre = transform(gt.object_pose_at(name, rec.frames[0].stamp_ns), gt.objects[name].vertices).mean(axis=0)
        uv, _ = project(transform(T_cam_world, centre[None]), rec.intrinsics)
        pixels[name] = uv[0]

    def object_of(scan):
        c = transform(gt.camera_poses[0][1], scan.target.vertices.mean(axis=0)[None])[0]
        return min(gt.objects, key=lambda n: np.linalg.norm(
            transform(gt.object_pose_at(n, rec.frames[0].stamp_ns), gt.objects[n].vertices).mean(axis=0) - c))

    centre = np.array([rec.intrinsics.cx, rec.intrinsics.cy])
    middle = min(pixels, key=lambda n: np.linalg.norm(pixels[n] - centre))
    other = next(n for n in pixels if n != middle)
    scan = process_scan(rec, PerceptionConfig())
    assert scan.frame == "camera_0" and scan.report.camera == "static"
    assert object_of(scan) == middle
    picked = process_scan(rec, PerceptionConfig(), pick=tuple(pixels[other]))
    assert object_of(picked) == other


def test_no_contact_found_says_where_the_hand_dwelt_at_an_object(tmp_path):
    """The black cloth, seed 0: the touch is not seen, but the hand stayed at the banana. The error says
    so, so that a user looks for a touch the hand hid instead of for a hand that never came."""
    rec, gt, demo, error = _demo(tmp_path, "black_cloth", 0, fixed_camera=True, hand_mask=False)
    assert demo is None and "no hand-object contact found" in error, error
    assert "it stayed within 8 cm of an object in frames" in error and "\n" not in error, error
