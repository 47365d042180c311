"""Hand-eye calibration from a synthetic ChArUco recording with a known camera-to-flange offset."""

from pathlib import Path

import numpy as np

from demo2robot.io.recording import copy_recording, read_ground_truth
from demo2robot.robot.calibration import load_calibration
from helpers import assert_one_line_error, run_cli

CALIB = Path(__file__).resolve().parents[1] / "calib" / "dual_arm.yaml"




def test_calibrate_recovers_the_known_offset(tmp_path):
    rec = tmp_path / "charuco.mcap"
    assert run_cli("record", "--scene", "charuco", "--frames", 10, "--out", rec).returncode == 0
    out = tmp_path / "calibrated.yaml"
    proc = run_cli("calibrate", "--mcap", rec, "--calib", CALIB, "--arm", "ur5", "--out", out)
    assert proc.returncode == 0, proc.stderr
    X = load_calibration(out).arms["ur5"].camera_to_flange.matrix()
    truth = read_ground_truth(rec).camera_to_flange
    assert np.linalg.norm(X[:3, 3] - truth[:3, 3]) < 0.002
    angle = np.degrees(np.arccos(np.clip((np.trace(X[:3, :3].T @ truth[:3, :3]) - 1) / 2, -1, 1)))
    assert angle < 0.5
    # everything else in the file is kept
    before, after = load_calibration(CALIB), load_calibration(out)
    assert after.arms["a1"] == before.arms["a1"] and after.workspace == before.workspace


def _angle_deg(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A[:3, :3].T @ B[:3, :3]) - 1) / 2, -1, 1)))


def test_calibrate_a_fixed_camera_from_a_board_on_the_flange(tmp_path):
    rec = tmp_path / "static.mcap"
    assert run_cli("record", "--scene", "charuco_static", "--frames", 10, "--out", rec).returncode == 0
    out = tmp_path / "calibrated.yaml"
    proc = run_cli("calibrate", "--mcap", rec, "--calib", CALIB, "--arm", "ur5", "--mount", "static", "--out", out)
    assert proc.returncode == 0, proc.stderr
    arm = load_calibration(out).arms["ur5"]
    X, truth = arm.camera_to_base.matrix(), read_ground_truth(rec).camera_to_base
    assert np.linalg.norm(X[:3, 3] - truth[:3, 3]) < 0.002 and _angle_deg(X, truth) < 0.5  # measured 0.73 mm, 0.11 deg
    assert arm.camera_to_flange is None  # the wrist extrinsics are left alone
    # the wrong mount cannot explain the same views: refused, nothing written
    wrong = run_cli("calibrate", "--mcap", rec, "--calib", CALIB, "--arm", "ur5", "--out", tmp_path / "w.yaml")
    assert_one_line_error(wrong, "static.mcap", "do not fit a wrist camera")
    assert not (tmp_path / "w.yaml").exists()
    bad = run_cli("calibrate", "--mcap", rec, "--calib", CALIB, "--arm", "ur5", "--mount", "ceiling", "--out", tmp_path / "b.yaml")
    assert_one_line_error(bad, "--mount must be wrist or static")


def test_calibrate_needs_arm_poses_and_a_board(tmp_path):
    rec = tmp_path / "charuco.mcap"
    assert run_cli("record", "--scene", "charuco", "--frames", 4, "--out", rec).returncode == 0
    no_poses = copy_recording(rec, tmp_path / "no_poses.mcap", drop_topics=("/arm/tool_pose",))
    proc = run_cli("calibrate", "--mcap", no_poses, "--calib", CALIB, "--arm", "ur5", "--out", tmp_path / "c.yaml")
    assert_one_line_error(proc, "no_poses.mcap", "no arm poses")
    proc = run_cli("calibrate", "--mcap", rec, "--calib", CALIB, "--arm", "ur7", "--out", tmp_path / "c.yaml")
    assert_one_line_error(proc, "has no arm 'ur7'")
    assert not (tmp_path / "c.yaml").exists()
