"""Streaming a checked plan to the arms and logging it: every command goes to the arm and to the run's
MCAP log at its scheduled time; gripper actions happen where the arm dwells for them."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demo2robot.io.recording import RunLogWriter
from demo2robot.recipes.executor import Plan
from demo2robot.robot.trajectory import JointTrajectory


@dataclass
class ArmReport:
    samples: int
    rate_hz: float
    peak_velocity_fraction: float  # max over joints and samples of |qd| / the joint's velocity limit (URDF)
    duration: float


def _slice(traj: JointTrajectory, lo: int, hi: int) -> JointTrajectory:
    return JointTrajectory(traj.arm, traj.rate_hz, traj.t[lo:hi], traj.q[lo:hi], traj.qd[lo:hi], traj.qdd[lo:hi],
                           traj.step[lo:hi], traj.step_names)


def execute_plan(plan: Plan, arms: dict, log_path: Path | None, start_ns: int = 0) -> dict[str, ArmReport]:
    """Stream every step on its arm (in order); the log holds the scene, keypoints, grasps and commands."""
    log = RunLogWriter(log_path, {"task": plan.recipe.task, "recipe": str(plan.recipe.source or ""),
                                  "frame": plan.scan.frame}) if log_path else None
    counts: dict[str, list] = {name: [] for name in plan.arms}
    try:
        if log:
            _log_scene(log, plan, start_ns)
        for sp in plan.steps:
            arm, traj = arms[sp.arm], sp.trajectory
            step_ns = start_ns + int(round(sp.start * 1e9))
            cuts = [0]
            for t_event, _ in sp.gripper:
                cuts.append(int(np.searchsorted(traj.t, t_event - sp.start - 1e-9)))
            cuts.append(len(traj.t))
            events = iter(sp.gripper)
            for lo, hi in zip(cuts[:-1], cuts[1:]):
                if hi > lo:
                    for cmd in arm.stream(_slice(traj, lo, hi), step_ns):
                        counts[sp.arm].append(cmd)
                        if log:
                            log.write_joint_command(sp.arm, cmd.t_ns, cmd.positions, cmd.velocities)
                event = next(events, None)
                if event is not None:
                    arm.gripper(event[1])
                    if log:
                        log.write_json(f"/{sp.arm}/gripper", {"width": float(event[1])},
                                       start_ns + int(round(event[0] * 1e9)))
    finally:
        if log:
            log.close()
    reports = {}
    for name, cmds in counts.items():
        setup = plan.arms[name]
        qd = np.array([c.velocities for c in cmds]) if cmds else np.zeros((1, setup.robot.nq))
        span = (cmds[-1].t_ns - cmds[0].t_ns) / 1e9 if len(cmds) > 1 else 0.0
        reports[name] = ArmReport(len(cmds), setup.cal.rate_hz, float((np.abs(qd) / setup.robot.velocity).max()), span)
    return reports


def _log_scene(log: RunLogWriter, plan: Plan, t: int) -> None:
    frame = plan.scan.frame
    for k, m in enumerate(plan.scan.objects):
        log.write_mesh("/scene/target_objects", f"target_{k}", frame, m.vertices, m.faces, m.vertex_colors, t)
    for k, m in enumerate(plan.demo.templates):
        log.write_mesh("/scene/templates", f"template_{k}", plan.demo.frame, m.vertices, m.faces, m.vertex_colors, t)
    for sp in plan.steps:
        log.write_json("/scene/keypoints", {"step": sp.step.name, "arm": sp.arm, "frame": frame,
                                            "position": [float(x) for x in sp.keypoint],
                                            "target_object": sp.target_object}, t)
        log.write_pose("/scene/grasps", frame, f"{sp.step.name}_tcp", sp.tcp_goal, t)
        for name, setup in plan.arms.items():
            log.write_pose("/tf", frame, f"{name}_base", setup.T_world_base, t)


def summary(plan: Plan, reports: dict[str, ArmReport], log_path: Path | None) -> dict:
    return {
        "task": plan.recipe.task,
        "frame": plan.scan.frame,
        "arms": {n: {"samples": r.samples, "rate_hz": r.rate_hz, "duration_s": round(r.duration, 3),
                     "peak_velocity_fraction": round(r.peak_velocity_fraction, 4)} for n, r in reports.items()},
        "keypoints": [{"step": sp.step.name, "contact": sp.step.contact, "target_object": sp.target_object,
                       "position": [round(float(x), 5) for x in sp.keypoint],
                       "features": sp.transfer.features if sp.transfer else None,
                       "local_distortion": {k: round(v, 4) for k, v in sp.transfer.distortion.items()} if sp.transfer else None,
                       "agreement": {k: round(v, 3) for k, v in sp.transfer.agreement.items()} if sp.transfer else None}
                      for sp in plan.steps],
        "grasps": [{"step": sp.step.name, "arm": sp.arm, "action": sp.step.action,
                    "tcp_pose": np.round(sp.tcp_goal, 5).tolist(),
                    "width": None if sp.grasp is None else round(sp.grasp.width, 4),
                    "quality": None if sp.grasp is None else round(sp.grasp.quality, 5)} for sp in plan.steps],
        "log": str(log_path) if log_path else None,
    }
