"""Hand-eye calibration recordings, /arm/tool_pose holding each frame's tool pose:

- wrist (eye-in-hand): a ChArUco board on the table, a camera on the UR5's flange at a known offset,
  the arm moved through views of the board; the true offset on /ground_truth/camera_to_flange;
- static (eye-to-hand): a camera fixed over the table, the board held on the flange, the arm moved
  through poses in front of the camera; the true camera pose in the arm's base frame on
  /ground_truth/camera_to_base."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot import __version__
from demo2robot.geometry.rigid import inverse, make_T
from demo2robot.io.recording import (GT_EYE_TO_HAND_TOPIC, GT_HAND_EYE_TOPIC, Intrinsics, RecordingMetadata,
                                     RecordingWriter)
from demo2robot.perception.charuco import BoardSpec
from demo2robot.simulation.rgbd import Surface, render_rgbd
from demo2robot.simulation.scene import orbit_pose, table_surface

# where the sim puts the camera on the flange (the answer a calibration must find)
TRUE_CAMERA_TO_FLANGE = make_T(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) @
                               np.array([[1, 0, 0], [0, np.cos(0.1), -np.sin(0.1)], [0, np.sin(0.1), np.cos(0.1)]]),
                               [0.035, -0.06, 0.045])
BASE_IN_WORLD = make_T(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [0.0, -0.52, 0.0])
# eye-to-hand: the board's pose on the flange (5 cm out along the tool axis, turned) and the camera
BOARD_ON_FLANGE = make_T(np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [0.01, 0.0, 0.05])
STATIC_LOOK_AT = np.array([0.0, -0.2, 0.25])


def _rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    return Rotation.from_rotvec(np.asarray(axis, float) * angle).as_matrix()


def static_camera() -> np.ndarray:
    """T_world_camera of the eye-to-hand camera: 0.45 m from the look-at point, 50 deg up, from the side."""
    return orbit_pose(STATIC_LOOK_AT, 0.45, 50.0, 200.0)


def record_charuco(out: str | Path, frames: int = 14, fps: float = 5.0, seed: int = 0, width: int = 640,
                   height: int = 480, focal: float = 600.0, should_stop=lambda: False, progress=None,
                   mount: str = "wrist") -> int:
    spec = BoardSpec()
    w, h = spec.size
    img = spec.image().astype(np.float64) / 255.0
    corners = np.array([[-w / 2, -h / 2, 0.001], [w / 2, -h / 2, 0.001], [w / 2, h / 2, 0.001], [-w / 2, h / 2, 0.001]])
    board = Surface(corners, np.array([[0, 1, 2], [0, 2, 3]]), texture=(img, -w / 2, -h / 2, w, h), name="charuco")
    intr = Intrinsics.pinhole(width, height, focal)
    rng = np.random.default_rng(seed)
    meta = RecordingMetadata(device="sim", serial=f"sim-{seed}", task="hand_eye", scene=f"charuco_{mount}",
                             software_version=__version__, extra={"role": "calibration", "camera": mount})
    written = 0
    with RecordingWriter(out, meta, intr, color_format="png") as writer:
        if mount == "static":
            cam = static_camera()
            writer.write_pose(GT_EYE_TO_HAND_TOPIC, "base", "camera", inverse(BASE_IN_WORLD) @ cam, 0)
        else:
            writer.write_pose(GT_HAND_EYE_TOPIC, "tool0", "camera", TRUE_CAMERA_TO_FLANGE, 0)
        for k in range(frames):
            if should_stop():
                break
            if mount == "static":
                T_board = _held_board_pose(rng, cam)
                held = Surface(corners @ T_board[:3, :3].T + T_board[:3, 3], board.faces, texture=board.texture,
                               texture_frame=T_board, name="charuco")
                surfaces, tool = [table_surface(), held], inverse(BASE_IN_WORLD) @ T_board @ inverse(BOARD_ON_FLANGE)
            else:
                cam = _wrist_view(rng)
                surfaces, tool = [table_surface(), board], inverse(BASE_IN_WORLD) @ cam @ inverse(TRUE_CAMERA_TO_FLANGE)
            stamp = int(k * 1e9 / fps)
            frame = render_rgbd(surfaces, intr, cam, rng)
            writer.write_frame(stamp, frame.color, frame.depth_mm)
            writer.write_arm_pose(tool, stamp)
            written += 1
            if progress:
                progress(written, frames)
    return written


def _wrist_view(rng) -> np.ndarray:
    """T_world_camera for one wrist view of the board lying on the table."""
    cam = orbit_pose(np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), 0.0]),
                     rng.uniform(0.3, 0.42), rng.uniform(55, 85), rng.uniform(0, 360))
    a = rng.uniform(-0.4, 0.4)  # a twist about the optical axis: hand-eye needs rotation about several axes
    return cam @ make_T(_rotation([0.0, 0.0, 1.0], a))


def _held_board_pose(rng, cam: np.ndarray) -> np.ndarray:
    """T_world_board for one view: the board faces the camera within 30 deg, turned about its normal,
    within 8 cm of the look-at point (hand-eye needs rotations about several axes)."""
    to_cam = cam[:3, 3] - STATIC_LOOK_AT
    z = to_cam / np.linalg.norm(to_cam)
    x = np.cross([0.0, 0.0, 1.0], z)
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    tilt_axis = np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a), 0.0])
    R = R @ _rotation(tilt_axis, rng.uniform(0.1, 0.5)) @ _rotation([0, 0, 1], rng.uniform(-0.6, 0.6))
    return make_T(R, STATIC_LOOK_AT + rng.uniform(-0.08, 0.08, 3))
