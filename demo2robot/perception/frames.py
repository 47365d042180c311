"""Per-frame analysis shared by demos and scans: camera fixed or moving, table surface, hand and arm
pixels, object pixels; and the camera poses."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demo2robot.errors import InputError
from demo2robot.io.recording import Recording
from demo2robot.perception.contacts import ContactConfig
from demo2robot.perception.fusion import FusionConfig
from demo2robot.perception.hands import HandsReport, detect_hands
from demo2robot.perception.odometry import OdometryConfig, kiss_icp_trajectory, rgbd_trajectory
from demo2robot.perception.segmentation import Plane
from demo2robot.perception.static_camera import (CameraMotion, StaticConfig, background_depth, detect_static,
                                                 in_front)
from demo2robot.perception.table import TableConfig, TableModel, fit_table, measure_noise

REFERENCE_WIDTH = 320  # the image width the pixel settings below were chosen at


@dataclass(frozen=True)
class PerceptionConfig:
    hands: str = "auto"  # auto (landmarks, else the colour box) | mediapipe | skin
    camera: str = "auto"  # auto (detect a fixed camera) | static | moving
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    table: TableConfig = field(default_factory=TableConfig)
    static: StaticConfig = field(default_factory=StaticConfig)
    use_tf: bool = True  # camera poses from /tf when the recording has them
    hand_margin_px: int = 5  # hand mask grown by this (at 320 px wide) before it is cut out of the objects
    max_height: float = 0.45  # m above the table: taller is not a tabletop object
    max_depth: float = 1.5  # m from the camera


@dataclass
class FrameAnalysis:
    table: TableModel
    above: np.ndarray  # pixels on the table's objects (and the hand)
    hand: np.ndarray  # hand pixels (contacts are sought beside them)
    arm: np.ndarray  # hand and forearm pixels
    fingertips: np.ndarray  # (k, 2) fingertip landmark pixels; empty without landmarks
    finger_px: float
    objects: np.ndarray  # above and not (grown) arm

    @property
    def plane(self) -> Plane:
        return self.table.plane


@dataclass
class SceneAnalysis:
    frames: list[FrameAnalysis]
    motion: CameraMotion | None  # None when the poses come from /tf
    hands: HandsReport
    pixel_scale: float  # image width / REFERENCE_WIDTH
    background: np.ndarray | None = None  # a fixed camera's depth of the scene before anything moved

    def __getitem__(self, k):
        return self.frames[k]

    def __len__(self) -> int:
        return len(self.frames)

    def __iter__(self):
        return iter(self.frames)


def camera_is_static(rec: Recording, config: PerceptionConfig) -> CameraMotion | None:
    """None when /tf gives the poses; otherwise whether the camera stood still."""
    if config.use_tf and rec.pose_frame is not None:
        return None
    if config.camera == "static":
        return CameraMotion(True, 1.0, 0.0)
    if config.camera == "moving":
        return CameraMotion(False, 0.0, 0.0)
    if config.camera != "auto":
        raise InputError(None, f"unknown camera mode {config.camera!r} (auto, static or moving)")
    return detect_static([f.color for f in rec.frames], [f.depth for f in rec.frames], config.static)


def analyse_frames(rec: Recording, config: PerceptionConfig, progress=None) -> SceneAnalysis:
    import cv2
    intr = rec.intrinsics
    scale = intr.width / REFERENCE_WIDTH
    motion = camera_is_static(rec, config)
    static = motion is not None and motion.static
    depths = [f.depth for f in rec.frames]
    new, background = None, None
    if static:
        # one table for the whole recording, from the scene before anything moved
        background = background_depth(depths[: min(10, len(depths))])
        table = fit_table(background, intr, config.table)
        if table is None:
            raise InputError(rec.path, "no table plane found in the depth image of the first frames")
        table = measure_noise(table, depths[0], intr, config.table)
        tables = [table] * len(depths)
        new = [in_front(d, background, config.static.foreground) for d in depths]
    else:
        tables, last = [], None
        for f in rec.frames:
            last = fit_table(f.depth, intr, config.table) or last
            if last is None:
                raise InputError(rec.path, f"frame {f.index}: no table plane found in the depth image")
            tables.append(last)
    above = [t.above(d, intr, config.max_height, config.max_depth) for d, t in zip(depths, tables)]
    masks, report = detect_hands([f.color for f in rec.frames], depths, above, new, config.hands, progress=progress,
                                  focal=intr.fx)
    r = max(1, int(round(config.hand_margin_px * scale)))
    grow = np.ones((2 * r + 1,) * 2, np.uint8)
    out = []
    for t, a, m in zip(tables, above, masks):
        grown = cv2.dilate(m.arm.astype(np.uint8), grow).astype(bool)
        out.append(FrameAnalysis(t, a, m.hand, m.arm, m.fingertips, m.finger_px, a & ~grown))
    return SceneAnalysis(out, motion, report, scale, background)


def camera_poses(rec: Recording, analysis: SceneAnalysis, config: PerceptionConfig) -> tuple[list[np.ndarray], str]:
    """T_frame_camera for every frame and the name of that frame: /tf's parent, or the first camera."""
    if config.use_tf and rec.pose_frame is not None:
        return [f.camera_pose for f in rec.frames], rec.pose_frame
    if analysis.motion is not None and analysis.motion.static:
        return [np.eye(4) for _ in rec.frames], "camera_0"
    # odometry on the static scene: never the hand or arm, and not the objects while a hand is in view
    # (it may be moving them); the table's texture and the clutter are left then
    masks = [(f.depth > 0) & ~(a.above if a.hand.any() else a.arm) for f, a in zip(rec.frames, analysis)]
    depths = [f.depth for f in rec.frames]
    if config.odometry.method == "kiss-icp":
        poses = kiss_icp_trajectory(depths, masks, rec.intrinsics, config.odometry)
    elif config.odometry.method == "rgbd":
        poses = rgbd_trajectory([f.color for f in rec.frames], depths, masks, rec.intrinsics, config.odometry)
    else:
        raise InputError(None, f"unknown odometry {config.odometry.method!r} (rgbd or kiss-icp)")
    return poses, "camera_0"
