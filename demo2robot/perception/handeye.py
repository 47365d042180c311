"""Hand-eye calibration: ChArUco board poses in the camera against the arm's recorded tool poses, solved
by OpenCV's calibrateHandEye.

- wrist (eye-in-hand): the board is still, the camera rides on the flange: T_flange_camera;
- static (eye-to-hand): the camera is still, the board rides on the flange: T_base_camera. The same
  solver serves when it is given the inverse tool poses (base in the tool frame): then the
  unknown it returns is the camera in the base frame."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.errors import InputError
from demo2robot.geometry.rigid import inverse
from demo2robot.io.recording import Recording
from demo2robot.perception.charuco import BoardSpec, board_pose


@dataclass(frozen=True)
class HandEyeResult:
    mount: str  # "wrist" or "static"
    T: np.ndarray  # wrist: T_flange_camera; static: T_base_camera
    views: int  # frames with a board pose and an arm pose
    spread_mm: float  # how far the board's fixed position (base frame, or flange frame) scatters across views


def hand_eye(rec: Recording, spec: BoardSpec = BoardSpec(), method: str = "park", mount: str = "wrist",
             max_spread_mm: float = 10.0) -> HandEyeResult:
    import cv2
    if all(f.arm_pose is None for f in rec.frames):
        raise InputError(rec.path, "recording has no arm poses (/arm/tool_pose): hand-eye needs them")
    A, B = [], []  # T_base_tool, T_camera_board per view
    for f in rec.frames:
        if f.arm_pose is None:
            continue
        T = board_pose(f.color, rec.intrinsics, spec)
        if T is not None:
            A.append(f.arm_pose)
            B.append(T)
    if len(A) < 3:
        raise InputError(rec.path, f"the ChArUco board was found in {len(A)} frames with arm poses; hand-eye needs at least 3")
    if mount == "static":
        A = [inverse(a) for a in A]
    methods = {"tsai": cv2.CALIB_HAND_EYE_TSAI, "park": cv2.CALIB_HAND_EYE_PARK, "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS}
    R, t = cv2.calibrateHandEye([a[:3, :3] for a in A], [a[:3, 3] for a in A], [b[:3, :3] for b in B],
                                [b[:3, 3] for b in B], method=methods[method])
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, t.ravel()
    hint = f"the views do not fit a {mount} camera (wrong --mount, arm poses out of step with the frames, or a moved board)"
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-3) or np.linalg.det(R) < 0:
        raise InputError(rec.path, f"calibrateHandEye returned no rotation: {hint}")
    fixed = np.array([(a @ X @ b)[:3, 3] for a, b in zip(A, B)])  # the board where it does not move
    spread = float(np.linalg.norm(fixed - fixed.mean(axis=0), axis=1).mean() * 1000)
    if spread > max_spread_mm:
        raise InputError(rec.path, f"the board's fixed position scatters by {spread:.1f} mm across views: {hint}")
    return HandEyeResult(mount, X, len(A), spread)
