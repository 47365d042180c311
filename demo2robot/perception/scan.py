"""A target scan: the same segmentation and fusion as a demo, camera poses from /tf when present.
The target is the object the camera looked at: the one nearest the point closest to all optical axes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.errors import InputError
from demo2robot.geometry.mesh import Mesh
from demo2robot.io.recording import Recording
from demo2robot.perception.frames import PerceptionConfig, analyse_frames, camera_poses
from demo2robot.perception.fusion import fuse_objects


@dataclass
class Scan:
    recording: str
    frame: str  # /tf's parent frame (e.g. the robot's world) or "camera_0"
    objects: list[Mesh]  # every fused object, the target first
    camera_poses: list[np.ndarray]
    fixation: np.ndarray  # the point the camera kept looking at

    @property
    def target(self) -> Mesh:
        return self.objects[0]


def fixation_point(poses: list[np.ndarray]) -> np.ndarray:
    """Least-squares closest point to every camera's optical axis (OpenCV: +z forward)."""
    A, b = np.zeros((3, 3)), np.zeros(3)
    for T in poses:
        d = T[:3, 2]
        P = np.eye(3) - np.outer(d, d)
        A += P
        b += P @ T[:3, 3]
    return np.linalg.lstsq(A, b, rcond=None)[0]


def process_scan(rec: Recording, config: PerceptionConfig = PerceptionConfig(), progress=None) -> Scan:
    say = progress or (lambda stage, k, n: None)
    analysis = analyse_frames(rec, config, lambda k, n: say("segmenting", k, n))
    poses, frame_name = camera_poses(rec, analysis, config)
    say("odometry", 1, 1)
    objects = fuse_objects(rec, analysis, poses, config)
    if not objects:
        raise InputError(rec.path, "no object on the table could be fused from the scan")
    say("fusion", 1, 1)
    fix = fixation_point(poses) if len(poses) > 1 else poses[0][:3, 3] + 0.4 * poses[0][:3, 2]
    dist = [float(np.linalg.norm(m.vertices - fix, axis=1).min()) for m in objects]
    order = np.argsort(dist)
    return Scan(str(rec.path), frame_name, [objects[i] for i in order], poses, fix)
