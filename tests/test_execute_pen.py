"""The pen recipe's dry run and keypoints, and a fixed-camera target: beside test_execute.py so that
xdist runs the two files' long dry runs on separate workers (each file shares its own stage cache)."""

import json

from demo2robot.evaluation.execution import check_keypoints
from demo2robot.robot.calibration import load_calibration
from helpers import run_cli
from test_execute import ROOT, _recipe_with_target, check_dry_run, dry_run, semantic_hits

PEN = "point_object_parts_with_pen"


def test_dry_run_pen(tmp_path_factory):
    check_dry_run(PEN, tmp_path_factory)


def test_the_pen_keypoints_land_in_the_right_semantic_group(tmp_path_factory):
    """The other half of test_execute.py's keypoint goal: all three of the pen's (90 % of the five)."""
    hits = semantic_hits(PEN, dry_run(PEN, tmp_path_factory.mktemp(PEN)))
    assert all(hits), hits


def test_a_fixed_camera_scan_plans_on_the_object_in_the_world(tmp_path):
    """A target seen by a fixed camera (one viewpoint, no /tf: the scan is in camera_0, no odometry)
    reaches the world through the calibration's camera_to_base, and the grasp keypoint lands on the
    true object's surface in the world. Without the extrinsic the plan is refused (see the wrist test)."""
    from demo2robot.geometry.rigid import inverse
    from demo2robot.io.recording import read_ground_truth, read_recording
    from demo2robot.robot.calibration import Pose
    from demo2robot.simulation.conditions import record_condition
    target = tmp_path / "target_fixed.mcap"
    record_condition(target, "fixed_camera", scene="place_shoes", role="target", scan_frames=6, hand_mask=False,
                     camera_elevation=80.0, camera_distance=0.6)
    assert read_recording(target).pose_frame is None
    T_world_camera = read_ground_truth(target).camera_poses[0][1]
    cal = load_calibration(ROOT / "calib" / "dual_arm.yaml")
    ur = cal.arms["ur5"]
    ur.camera_to_base = Pose.of(inverse(ur.base_pose.matrix()) @ T_world_camera)
    recipe = _recipe_with_target("place_shoes", target, cal, tmp_path)
    proc = run_cli("execute", recipe, "--dry-run", "--log", tmp_path / "run.mcap", "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["frame"] == "world"
    for check in check_keypoints("place_shoes", target, summary["keypoints"]):
        # on the shoe, at its surface in the world (the semantic part from one view is issue 15's work)
        assert check.found_object == check.expected_object and check.distance < 0.005, check
