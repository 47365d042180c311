"""Calibration files (calib/*.yaml): each arm's base pose in the shared world frame, its TCP offset,
gripper and its driver, controller rate, planning limits and home; the camera-to-flange (wrist camera)
and camera-to-base (fixed camera) extrinsics when known; the workspace box and the table top. Validated on load: unknown keys are errors."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from demo2robot.grasping.gripper import GripperModel
from demo2robot.robot.grippers.robotiq import RobotiqConfig


class Pose(BaseModel):
    model_config = ConfigDict(extra="forbid")
    xyz: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3)
    rpy_deg: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3)

    def matrix(self) -> np.ndarray:
        from scipy.spatial.transform import Rotation
        T = np.eye(4)
        T[:3, :3] = Rotation.from_euler("xyz", self.rpy_deg, degrees=True).as_matrix()
        T[:3, 3] = self.xyz
        return T

    @staticmethod
    def of(T: np.ndarray) -> "Pose":
        from scipy.spatial.transform import Rotation
        return Pose(xyz=[float(x) for x in T[:3, 3]],
                    rpy_deg=[float(a) for a in Rotation.from_matrix(T[:3, :3]).as_euler("xyz", degrees=True)])


class Limits(BaseModel):
    """Planning limits: a fraction of the model's joint velocity limits, and acceleration and jerk per joint."""
    model_config = ConfigDict(extra="forbid")
    velocity_scale: float = Field(0.5, gt=0, le=1)
    acceleration: list[float] = Field(min_length=6, max_length=6)
    jerk: list[float] = Field(min_length=6, max_length=6)


class ArmCalibration(BaseModel):
    model_config = ConfigDict(extra="forbid")
    model: Literal["ur5", "a1"]
    base_pose: Pose  # T_world_base (the controller's base frame)
    tcp_offset: Pose  # T_flange_tcp: the grasp frame's origin and axes (z = approach) on the tool flange
    camera_to_flange: Pose | None = None  # T_flange_camera of a wrist camera (hand-eye)
    camera_to_base: Pose | None = None  # T_base_camera of a camera fixed beside this arm (eye-to-hand)
    rate_hz: float = Field(gt=0)
    gripper: GripperModel = GripperModel()
    gripper_driver: RobotiqConfig | None = None  # how a real run drives the fingers (UR: the Robotiq URCap)
    limits: Limits
    home: list[float] = Field(min_length=6, max_length=6)
    # servoJ parameters (UR only); the driver checks their documented ranges
    lookahead: float = 0.1
    gain: float = 300.0


class Workspace(BaseModel):
    model_config = ConfigDict(extra="forbid")
    lo: list[float] = Field(min_length=3, max_length=3)
    hi: list[float] = Field(min_length=3, max_length=3)


class Calibration(BaseModel):
    model_config = ConfigDict(extra="forbid")
    world_frame: str = "world"
    table_z: float = 0.0
    workspace: Workspace
    arms: dict[str, ArmCalibration]


def load_calibration(path: str | Path) -> Calibration:
    from demo2robot.io.yaml_model import load_yaml_model
    return load_yaml_model(path, Calibration, "calibration file")


def save_calibration(cal: Calibration, path: str | Path) -> Path:
    import yaml
    from demo2robot.io.atomic import atomic_output
    path = Path(path)
    with atomic_output(path) as tmp:
        tmp.write_text(yaml.safe_dump(cal.model_dump(mode="json"), sort_keys=False))
    return path
