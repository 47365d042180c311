"""Hand-eye calibration of a wrist camera: ChArUco board poses in the camera against the arm's recorded
tool poses, solved by OpenCV's calibrateHandEye (eye-in-hand: the board is still, the camera moves)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.errors import InputError
from demo2robot.io.recording import Recording
from demo2robot.perception.charuco import BoardSpec, board_pose


@dataclass(frozen=True)
class HandEyeResult:
    T_flange_camera: np.ndarray
    views: int  # frames with a board pose and an arm pose
    spread_mm: float  # how far the board's position in the base frame scatters across views


def hand_eye(rec: Recording, spec: BoardSpec = BoardSpec(), method: str = "park") -> HandEyeResult:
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
    methods = {"tsai": cv2.CALIB_HAND_EYE_TSAI, "park": cv2.CALIB_HAND_EYE_PARK, "daniilidis": cv2.CALIB_HAND_EYE_DANIILIDIS}
    R, t = cv2.calibrateHandEye([a[:3, :3] for a in A], [a[:3, 3] for a in A], [b[:3, :3] for b in B],
                                [b[:3, 3] for b in B], method=methods[method])
    X = np.eye(4)
    X[:3, :3], X[:3, 3] = R, t.ravel()
    board_in_base = np.array([(a @ X @ b)[:3, 3] for a, b in zip(A, B)])
    spread = float(np.linalg.norm(board_in_base - board_in_base.mean(axis=0), axis=1).mean() * 1000)
    return HandEyeResult(X, len(A), spread)
