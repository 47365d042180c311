"""From tool poses in the world to a checked joint trajectory for one arm: the calibration's frames,
IK along straight Cartesian segments, Ruckig between the joint waypoints."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from demo2robot.geometry.rigid import inverse
from demo2robot.robot.calibration import ArmCalibration, Calibration
from demo2robot.robot.kinematics import RobotModel, load_robot, solve_ik
from demo2robot.robot.safety import PlanRejected, Workspace
from demo2robot.robot.trajectory import MotionLimits


@dataclass
class ArmSetup:
    name: str
    cal: ArmCalibration
    robot: RobotModel
    limits: MotionLimits
    T_world_base: np.ndarray
    T_flange_tcp: np.ndarray

    def flange_in_base(self, T_world_tcp: np.ndarray) -> np.ndarray:
        return inverse(self.T_world_base) @ T_world_tcp @ inverse(self.T_flange_tcp)

    def tcp_in_world(self, q: np.ndarray) -> np.ndarray:
        return self.T_world_base @ self.robot.fk(q) @ self.T_flange_tcp


def arm_setup(name: str, cal: Calibration) -> ArmSetup:
    if name not in cal.arms:
        raise PlanRejected(f"the calibration has no arm named {name!r} (it has {', '.join(cal.arms)})")
    a = cal.arms[name]
    T_world_base = a.base_pose.matrix()
    # the table top in the arm's base frame (bases stand on it, z up)
    table = float((inverse(T_world_base) @ np.array([0, 0, cal.table_z, 1.0]))[2])
    robot = load_robot(a.model, table)
    limits = MotionLimits(robot.lower.copy(), robot.upper.copy(), robot.velocity * a.limits.velocity_scale,
                          np.array(a.limits.acceleration), np.array(a.limits.jerk))
    return ArmSetup(name, a, robot, limits, T_world_base, a.tcp_offset.matrix())


def workspace_of(cal: Calibration) -> Workspace:
    return Workspace(np.array(cal.workspace.lo), np.array(cal.workspace.hi), cal.table_z)


def interpolate(Ta: np.ndarray, Tb: np.ndarray, n: int) -> list[np.ndarray]:
    """n poses from Ta (excluded) to Tb (included): linear in position, slerp in rotation."""
    from scipy.spatial.transform import Rotation, Slerp
    slerp = Slerp([0, 1], Rotation.from_matrix([Ta[:3, :3], Tb[:3, :3]]))
    out = []
    for s in np.linspace(0, 1, n + 1)[1:]:
        T = np.eye(4)
        T[:3, :3] = slerp([s]).as_matrix()[0]
        T[:3, 3] = (1 - s) * Ta[:3, 3] + s * Tb[:3, 3]
        out.append(T)
    return out


def ik_chain(setup: ArmSetup, q_start: np.ndarray, tcp_poses: list[np.ndarray], step: str, what: str) -> list[np.ndarray]:
    """Joint configurations for consecutive tool poses, each seeded from the previous one (so a straight
    Cartesian segment stays on one IK branch); a pose without a solution refuses the plan."""
    qs, q = [], np.asarray(q_start, float)
    for T in tcp_poses:
        res = solve_ik(setup.robot, setup.flange_in_base(T), q, seeds=6)
        if not res.ok:
            p = np.round(T[:3, 3], 3).tolist()
            raise PlanRejected(f"plan refused: arm {setup.name}, step {step!r}: {what} at {p} m (world) "
                               f"has no IK solution: {res.reason}")
        # a Cartesian segment must not flip branches: a big joint jump between neighbours is a flip
        if qs and np.abs(res.q - q).max() > 0.6:
            raise PlanRejected(f"plan refused: arm {setup.name}, step {step!r}: {what} needs a "
                               f"{np.degrees(np.abs(res.q - q).max()):.0f} deg joint jump (IK branch change)")
        qs.append(res.q)
        q = res.q
    return qs
