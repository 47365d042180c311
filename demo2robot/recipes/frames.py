"""From the scan's frame to the arms' world. A scan with /tf is in the frame /tf names (the bundled
target scans: the calibration's world). Without /tf it is in `camera_0`, the first camera pose, and
only the calibrated extrinsic ties it to the world: `camera_to_base` of a fixed camera, or
`camera_to_flange` with the recorded flange pose of a wrist camera. Without either, the plan would
send the arms to camera coordinates: refused."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from demo2robot.errors import InputError
from demo2robot.geometry.rigid import transform
from demo2robot.perception.scan import Scan
from demo2robot.robot.calibration import Calibration

CAMERA_FRAME = "camera_0"
AGREE_M = 0.005  # two arms' extrinsics of one fixed camera must place it this close


def camera_in_world(cal: Calibration, first_arm_pose: np.ndarray | None) -> np.ndarray | None:
    """T_world_camera0 from the calibration (and, for a wrist camera, the flange pose recorded with the
    scan's first frame), or None when it has no extrinsic that applies."""
    fixed = [a.base_pose.matrix() @ a.camera_to_base.matrix() for a in cal.arms.values() if a.camera_to_base]
    if fixed:
        if any(np.linalg.norm(T[:3, 3] - fixed[0][:3, 3]) > AGREE_M for T in fixed[1:]):
            raise InputError(None, "the calibration's camera_to_base entries place the camera more than "
                                   f"{1000 * AGREE_M:.0f} mm apart: recalibrate")
        return fixed[0]
    for a in cal.arms.values():
        if a.camera_to_flange is not None and first_arm_pose is not None:
            return a.base_pose.matrix() @ first_arm_pose @ a.camera_to_flange.matrix()
    return None


def scan_in_world(scan: Scan, cal: Calibration, first_arm_pose: np.ndarray | None) -> Scan:
    if scan.frame == cal.world_frame:
        return scan
    if scan.frame != CAMERA_FRAME:
        raise InputError(scan.recording, f"is in frame {scan.frame!r} (/tf), the calibration's world is "
                                         f"{cal.world_frame!r}: record /tf in the world frame")
    T = camera_in_world(cal, first_arm_pose)
    if T is None:
        raise InputError(scan.recording, f"is in frame {CAMERA_FRAME!r} (no /tf) and the calibration has no "
                                         f"camera_to_base (fixed camera) or camera_to_flange with /arm/tool_pose "
                                         f"(wrist camera) to reach {cal.world_frame!r}: run demo2robot calibrate")
    objects = [replace(m, vertices=transform(T, m.vertices)) for m in scan.objects]
    return replace(scan, frame=cal.world_frame, objects=objects, camera_poses=[T @ P for P in scan.camera_poses],
                   fixation=transform(T, scan.fixation[None])[0])
