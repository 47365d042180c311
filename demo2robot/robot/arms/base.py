"""The interface every arm driver implements: the simulated arm for dry runs and the real ones."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from demo2robot.robot.trajectory import JointTrajectory


@dataclass(frozen=True)
class Command:
    """One control period's joint command, at its scheduled time."""

    t_ns: int
    positions: np.ndarray
    velocities: np.ndarray


class ArmAborted(RuntimeError):
    """The arm stopped mid-stream (protective or emergency stop, lost connection, watchdog)."""


class Arm(Protocol):
    name: str
    rate_hz: float

    def joint_positions(self) -> np.ndarray: ...

    def stream(self, traj: JointTrajectory, start_ns: int) -> list[Command]:
        """Send one command per control period; returns what was sent, in order."""

    def gripper(self, width: float) -> None:
        """Open the gripper to `width` m (0 closes it)."""

    def close(self) -> None: ...
