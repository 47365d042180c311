"""A target scan: the same segmentation and fusion as a demo, camera poses from /tf when present.
The target is the object the camera looked at: the one nearest the point closest to all optical axes;
from one fixed viewpoint (all axes one line) the object nearest the image centre, or a chosen pixel."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.errors import InputError
from demo2robot.geometry.mesh import Mesh
from demo2robot.io.recording import Recording
from demo2robot.perception.frames import PerceptionConfig, analyse_frames, camera_poses
from demo2robot.perception.fusion import fuse_objects
from demo2robot.perception.report import PerceptionReport, scene_report


@dataclass
class Scan:
    recording: str
    frame: str  # /tf's parent frame (e.g. the robot's world) or "camera_0"
    objects: list[Mesh]  # every fused object, the target first
    camera_poses: list[np.ndarray]
    fixation: np.ndarray  # the point the camera kept looking at
    report: PerceptionReport | None = None  # camera, table, objects kept and left out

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


def one_viewpoint(poses: list[np.ndarray], max_angle_deg: float = 5.0) -> bool:
    """All optical axes (nearly) one line: the fixation point is undefined along it."""
    axes = np.array([T[:3, 2] for T in poses])
    centres = np.array([T[:3, 3] for T in poses])
    spread = np.degrees(np.arccos(np.clip(axes @ axes.mean(axis=0) / np.linalg.norm(axes.mean(axis=0)), -1, 1))).max()
    return bool(spread < max_angle_deg and np.ptp(centres, axis=0).max() < 0.05)


def point_at_pixel(rec: Recording, pixel: tuple[float, float], T_frame_camera: np.ndarray) -> np.ndarray:
    """The first frame's 3D point under a pixel (the nearest valid depth), in the output frame."""
    d = rec.frames[0].depth
    v, u = np.nonzero(d > 0)
    if not len(u):
        raise InputError(rec.path, "the first frame has no depth")
    x, y = pixel
    if not (0 <= x < d.shape[1] and 0 <= y < d.shape[0]):
        raise InputError(rec.path, f"--pick {x:g},{y:g} is outside the {d.shape[1]}x{d.shape[0]} image")
    k = int(np.argmin((u - x) ** 2 + (v - y) ** 2))
    intr, z = rec.intrinsics, float(d[v[k], u[k]])
    p = np.array([(u[k] - intr.cx) * z / intr.fx, (v[k] - intr.cy) * z / intr.fy, z])
    return T_frame_camera[:3, :3] @ p + T_frame_camera[:3, 3]


def process_scan(rec: Recording, config: PerceptionConfig = PerceptionConfig(), progress=None,
                 pick: tuple[float, float] | None = None) -> Scan:
    """`pick`: the target is the object under this pixel of the first frame (else the camera's fixation
    point, or from a single viewpoint the image centre)."""
    from demo2robot.perception.fusion import RegionVerdict
    say = progress or (lambda stage, k, n: None)
    analysis = analyse_frames(rec, config, lambda k, n: say("segmenting", k, n))
    poses, frame_name = camera_poses(rec, analysis, config)
    say("odometry", 1, 1)
    verdicts: list[RegionVerdict] = []
    static = analysis.motion is not None and analysis.motion.static
    objects = fuse_objects(rec, analysis, poses, config, static, verdicts)
    if not objects:
        found = "; ".join(v.describe() for v in verdicts) or "nothing above the table"
        raise InputError(rec.path, f"no object on the table could be fused from the scan ({found})")
    say("fusion", 1, 1)
    if pick is not None:
        fix = point_at_pixel(rec, pick, poses[0])
    elif len(poses) > 1 and not one_viewpoint(poses):
        fix = fixation_point(poses)
    else:
        fix = _nearest_centre(objects, poses[0], rec)
    dist = [float(np.linalg.norm(m.vertices - fix, axis=1).min()) for m in objects]
    order = np.argsort(dist)
    report = scene_report(analysis, frame_name, verdicts)
    if not any(a.arm.any() for a in analysis):
        report.warnings = []  # the hand detector's fallback matters only where there are hands
    return Scan(str(rec.path), frame_name, [objects[i] for i in order], poses, fix, report)


def _nearest_centre(objects, T_frame_camera: np.ndarray, rec: Recording) -> np.ndarray:
    """The centroid of the object whose image is nearest the image centre, seen from the first camera."""
    from demo2robot.geometry.rigid import inverse, transform
    from demo2robot.perception.pointcloud import project
    intr = rec.intrinsics
    best, best_d = None, np.inf
    for m in objects:
        c = m.vertices.mean(axis=0)
        uv, z = project(transform(inverse(T_frame_camera), c[None]), intr)
        if z[0] <= 0:
            continue
        d = float(np.hypot(uv[0, 0] - intr.cx, uv[0, 1] - intr.cy))
        if d < best_d:
            best, best_d = c, d
    return best if best is not None else objects[0].vertices.mean(axis=0)
