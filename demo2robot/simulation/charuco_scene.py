"""A hand-eye calibration recording: a ChArUco board on the table, a camera on the UR5's flange at a
known offset, the arm moved through views of the board; /arm/tool_pose holds each frame's tool pose
and the true offset is on /ground_truth/camera_to_flange."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from demo2robot import __version__
from demo2robot.geometry.rigid import inverse, make_T
from demo2robot.io.recording import GT_HAND_EYE_TOPIC, Intrinsics, RecordingMetadata, RecordingWriter
from demo2robot.perception.charuco import BoardSpec
from demo2robot.simulation.rgbd import Surface, render_rgbd
from demo2robot.simulation.scene import orbit_pose, table_surface

# where the sim puts the camera on the flange (the answer a calibration must find)
TRUE_CAMERA_TO_FLANGE = make_T(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]) @
                               np.array([[1, 0, 0], [0, np.cos(0.1), -np.sin(0.1)], [0, np.sin(0.1), np.cos(0.1)]]),
                               [0.035, -0.06, 0.045])
BASE_IN_WORLD = make_T(np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), [0.0, -0.52, 0.0])


def record_charuco(out: str | Path, frames: int = 14, fps: float = 5.0, seed: int = 0, width: int = 640,
                   height: int = 480, focal: float = 600.0, should_stop=lambda: False, progress=None) -> int:
    spec = BoardSpec()
    w, h = spec.size
    img = spec.image().astype(np.float64) / 255.0
    board = Surface(np.array([[-w / 2, -h / 2, 0.001], [w / 2, -h / 2, 0.001], [w / 2, h / 2, 0.001], [-w / 2, h / 2, 0.001]]),
                    np.array([[0, 1, 2], [0, 2, 3]]), texture=(img, -w / 2, -h / 2, w, h), name="charuco")
    intr = Intrinsics.pinhole(width, height, focal)
    rng = np.random.default_rng(seed)
    meta = RecordingMetadata(device="sim", serial=f"sim-{seed}", task="hand_eye", scene="charuco",
                             software_version=__version__, extra={"role": "calibration", "camera": "wrist"})
    written = 0
    with RecordingWriter(out, meta, intr, color_format="png") as writer:
        writer.write_pose(GT_HAND_EYE_TOPIC, "tool0", "camera", TRUE_CAMERA_TO_FLANGE, 0)
        for k in range(frames):
            if should_stop():
                break
            cam = orbit_pose(np.array([rng.uniform(-0.02, 0.02), rng.uniform(-0.02, 0.02), 0.0]),
                             rng.uniform(0.3, 0.42), rng.uniform(55, 85), rng.uniform(0, 360))
            roll = make_T(np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])) \
                if (a := rng.uniform(-0.4, 0.4)) else np.eye(4)
            cam = cam @ roll  # a twist about the optical axis: hand-eye needs rotation about several axes
            frame = render_rgbd([table_surface(), board], intr, cam, rng)
            stamp = int(k * 1e9 / fps)
            writer.write_frame(stamp, frame.color, frame.depth_mm)
            writer.write_arm_pose(inverse(BASE_IN_WORLD) @ cam @ inverse(TRUE_CAMERA_TO_FLANGE), stamp)
            written += 1
            if progress:
                progress(written, frames)
    return written
