"""Per-frame analysis shared by demos and scans: table plane, object pixels, hand pixels, camera poses."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from demo2robot.errors import InputError
from demo2robot.io.recording import Recording
from demo2robot.perception.fusion import FusionConfig
from demo2robot.perception.contacts import ContactConfig
from demo2robot.perception.hands import make_hand_detector
from demo2robot.perception.odometry import OdometryConfig, kiss_icp_trajectory, rgbd_trajectory
from demo2robot.perception.segmentation import Plane, above_table, fit_table_plane


@dataclass(frozen=True)
class PerceptionConfig:
    hands: str = "skin"
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    use_tf: bool = True  # camera poses from /tf when the recording has them
    hand_margin_px: int = 5  # hand mask grown by this before it is cut out of the object pixels


@dataclass
class FrameAnalysis:
    plane: Plane
    above: np.ndarray  # pixels on the table's objects (and the hand)
    hand: np.ndarray  # hand pixels
    objects: np.ndarray  # above and not (grown) hand


def analyse_frames(rec: Recording, config: PerceptionConfig, progress=None) -> list[FrameAnalysis]:
    import cv2
    detector = make_hand_detector(config.hands)
    out, last_plane = [], None
    grow = np.ones((2 * config.hand_margin_px + 1,) * 2, np.uint8)
    for k, f in enumerate(rec.frames):
        plane = fit_table_plane(f.depth, rec.intrinsics) or last_plane
        if plane is None:
            raise InputError(rec.path, f"frame {f.index}: no table plane found in the depth image")
        last_plane = plane
        above = above_table(f.depth, rec.intrinsics, plane)
        hand = detector.mask(f.color, above)
        grown = cv2.dilate(hand.astype(np.uint8), grow).astype(bool)
        out.append(FrameAnalysis(plane, above, hand, above & ~grown))
        if progress:
            progress(k + 1, len(rec.frames))
    return out


def camera_poses(rec: Recording, analysis: list[FrameAnalysis], config: PerceptionConfig) -> tuple[list[np.ndarray], str]:
    """T_frame_camera for every frame and the name of that frame: /tf's parent, or the first camera."""
    if config.use_tf and rec.pose_frame is not None:
        return [f.camera_pose for f in rec.frames], rec.pose_frame
    # odometry on the static scene: never the hand, and not the objects while a hand is in view (it
    # may be moving them); the table's texture and the clutter are left then
    masks = [(f.depth > 0) & ~(a.above if a.hand.any() else a.hand) for f, a in zip(rec.frames, analysis)]
    depths = [f.depth for f in rec.frames]
    if config.odometry.method == "kiss-icp":
        poses = kiss_icp_trajectory(depths, masks, rec.intrinsics, config.odometry)
    elif config.odometry.method == "rgbd":
        poses = rgbd_trajectory([f.color for f in rec.frames], depths, masks, rec.intrinsics, config.odometry)
    else:
        raise InputError(None, f"unknown odometry {config.odometry.method!r} (rgbd or kiss-icp)")
    return poses, "camera_0"
