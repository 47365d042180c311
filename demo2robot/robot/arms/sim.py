"""The simulated arm of `--dry-run`: integrates the command stream kinematically and enforces the same
limits a real controller would, so a plan that passes here is one a robot would accept."""

from __future__ import annotations

import numpy as np

from demo2robot.robot.arms.base import ArmAborted, Command
from demo2robot.robot.trajectory import JointTrajectory, MotionLimits


class SimArm:
    def __init__(self, name: str, rate_hz: float, limits: MotionLimits, q0: np.ndarray, max_width: float):
        self.name, self.rate_hz, self.limits = name, rate_hz, limits
        self.q = np.asarray(q0, float).copy()
        self.qd = np.zeros_like(self.q)
        self.width = max_width
        self.max_width = max_width
        self.gripper_log: list[tuple[int, float]] = []

    def joint_positions(self) -> np.ndarray:
        return self.q.copy()

    def stream(self, traj: JointTrajectory, start_ns: int) -> list[Command]:
        dt = 1.0 / self.rate_hz
        sent = []
        for k, (t, q, qd) in enumerate(zip(traj.t, traj.q, traj.qd)):
            step = (q - self.q) / dt
            # what the controller would refuse: a jump faster than the velocity limit (the first command
            # too: a stream must start where the arm is), or leaving the joint range
            if np.any(np.abs(step) > self.limits.velocity * 1.01 + 1e-6):
                j = int(np.argmax(np.abs(step) / self.limits.velocity))
                raise ArmAborted(f"{self.name}: command {k} moves joint {j} at {step[j]:.3f} rad/s")
            if np.any(q < self.limits.lower - 1e-6) or np.any(q > self.limits.upper + 1e-6):
                raise ArmAborted(f"{self.name}: command {k} leaves the joint range")
            self.q, self.qd = q.copy(), qd.copy()
            sent.append(Command(start_ns + int(round(t * 1e9)), q.copy(), qd.copy()))
        return sent

    def gripper(self, width: float, t_ns: int = 0) -> None:
        self.width = float(np.clip(width, 0.0, self.max_width))
        self.gripper_log.append((t_ns, self.width))

    def close(self) -> None:
        pass
