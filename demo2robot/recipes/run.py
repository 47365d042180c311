"""Streaming a checked plan to the arms and logging it, in the order base.py describes: read every arm's
actual state (nothing moves), plan a checked move from there to the plan's start, and only after the
operator confirmed, enable the arms, move them to the start and stream the steps. Gripper actions
happen where the arm dwells for them, after it settled. Any abort stops every arm and sends nothing
more; the message names the arm, the step, the time and the cause."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from demo2robot.io.recording import RunLogWriter
from demo2robot.recipes.executor import Plan
from demo2robot.robot.arms.base import ArmAborted, ArmState
from demo2robot.robot.calibration import Calibration
from demo2robot.robot.clearance import check_arm_clearance
from demo2robot.robot.obstacles import check_scene, scene_obstacles
from demo2robot.robot.planner import timed_chain, workspace_of
from demo2robot.robot.safety import PlanRejected, check_trajectory
from demo2robot.robot.trajectory import JointTrajectory

START_TOLERANCE = 1e-3  # rad: an arm this close to the plan's start needs no move there
START_STEP = "move to start"


class RunAborted(RuntimeError):
    """A run stopped after motion began (exit code 3); every arm has been told to stop."""


@dataclass
class ArmReport:
    samples: int
    rate_hz: float
    peak_velocity_fraction: float  # max over joints and samples of |qd| / the joint's velocity limit (URDF)
    duration: float
    peak_tcp_speed: float = 0.0  # m/s, over consecutive control periods


@dataclass
class RunStart:
    """Every arm's state as read before anything moved, and the checked moves to the plan's start."""

    states: dict[str, ArmState]
    moves: dict[str, JointTrajectory]  # only the arms that are not already at the start
    problems: list[str]


def plan_start(plan: Plan) -> dict[str, np.ndarray]:
    """Where each arm's first step begins."""
    out = {}
    for sp in plan.steps:
        out.setdefault(sp.arm, sp.trajectory.q[0].copy())
    return out


def prepare_run(plan: Plan, cal: Calibration, arms: dict) -> RunStart:
    return prepare_start(plan.arms, plan_start(plan), cal, arms, scene_obstacles(plan.scan.objects))


def prepare_start(setups: dict, starts: dict[str, np.ndarray], cal: Calibration, arms: dict,
                  obstacles: list | None = None) -> RunStart:
    """Read every arm (no motion) and plan its move to `starts` with the same checks as every step;
    a problem refuses the run before anything moves."""
    states = {name: arms[name].read_state() for name in setups}
    problems = [f"{name}: {p}" for name, s in states.items() for p in s.problems]
    workspace = workspace_of(cal)
    where = {name: s.q for name, s in states.items()}
    moves = {}
    for name, start in starts.items():
        setup, q = setups[name], where[name]
        if not np.all(np.isfinite(q)):
            continue  # no state: already a problem
        if np.abs(q - start).max() <= START_TOLERANCE:
            where[name] = start
            continue
        try:
            traj = timed_chain(setup, [q, start], [0], [START_STEP])
            check_trajectory(traj, setup.robot, setup.limits, setup.T_world_base, workspace, setup.T_flange_tcp,
                             tcp_speed=setup.cal.limits.tcp_speed)
            # arms already moved stand at their start, the others where they are now
            check_arm_clearance(traj, setup, [(setups[o], where[o]) for o in setups
                                              if o != name and np.all(np.isfinite(where[o]))])
            check_scene(traj, setup, obstacles or [], None, table_z=cal.table_z)
        except PlanRejected as exc:
            problems.append(f"{name}: is {np.abs(q - start).max():.3f} rad from where the plan starts and the "
                            f"move there is refused: {exc}")
            continue
        moves[name] = traj
        where[name] = start
    return RunStart(states, moves, problems)


class _Runner:
    def __init__(self, plan: Plan, arms: dict, log: RunLogWriter | None):
        self.plan, self.arms, self.log = plan, arms, log
        self.counts: dict[str, list] = {name: [] for name in plan.arms}
        self.where = ("", "", None)  # arm, step, t: what was running, for the abort message

    def idle_for(self, moving: str):
        """Keep every other arm alive (watchdogs, state checks) once per period of the moving arm."""
        others = [(n, a) for n, a in self.arms.items() if n != moving]

        def idle() -> None:
            for name, arm in others:
                try:
                    arm.keepalive()
                except ArmAborted as exc:
                    arm_name, step, t = self.where
                    raise RunAborted(f"arm {name} (resting while {arm_name} ran step {step!r}"
                                     f"{'' if t is None else f' at t = {t:.3f} s'}): {exc.cause}") from None
        return idle

    def guarded(self, name: str, step: str, t: float | None, action):
        self.where = (name, step, t)
        try:
            return action()
        except ArmAborted as exc:
            when = exc.t if exc.t is not None else t
            raise RunAborted(f"arm {name}, step {step!r}{'' if when is None else f', t = {when:.3f} s'}: "
                             f"{exc.cause}") from None

    def stream(self, name: str, traj: JointTrajectory, step: str, t_ns: int) -> None:
        arm, idle = self.arms[name], self.idle_for(name)
        sent = self.guarded(name, step, float(traj.t[0]), lambda: arm.stream(traj, t_ns, idle))
        for cmd in sent:
            self.counts[name].append(cmd)
            if self.log:
                self.log.write_joint_command(name, cmd.t_ns, cmd.positions, cmd.velocities)
        # at rest before a gripper acts or another arm moves near it
        self.guarded(name, step, float(traj.t[-1]), lambda: arm.settle(traj.q[-1], idle))


def execute_plan(plan: Plan, arms: dict, log_path: Path | None, start: RunStart | None = None,
                 start_ns: int = 0, on_close=None) -> dict[str, ArmReport]:
    """Enable the arms, move them to the start, stream every step on its arm (in order). The log holds
    the scene, keypoints, grasps, commands and gripper widths; `on_close(log, error)` may add to it
    before it is closed (error: what stopped the run, or None)."""
    log = RunLogWriter(log_path, {"task": plan.recipe.task, "recipe": str(plan.recipe.source or ""),
                                  "frame": plan.scan.frame}) if log_path else None
    run = _Runner(plan, arms, log)
    moves = start.moves if start else {}
    error = None
    try:
        if log:
            _log_scene(log, plan, start_ns)
        for name in plan.arms:
            run.guarded(name, "enable", None, arms[name].enable)
        t_ns = start_ns
        for name, traj in moves.items():
            run.stream(name, traj, START_STEP, t_ns)
            t_ns += int(round((traj.duration + 1.0 / traj.rate_hz) * 1e9))
        for sp in plan.steps:
            _run_step(run, sp, t_ns)
    except BaseException as exc:  # an abort, a driver error or Ctrl-C: every arm stops, nothing more is sent
        error = exc
        for arm in arms.values():
            try:
                arm.stop()
            except Exception:
                pass
        if isinstance(exc, (RunAborted, KeyboardInterrupt)):
            raise
        name, step, t = run.where
        raise RunAborted(f"arm {name}, step {step!r}{'' if t is None else f', t = {t:.3f} s'}: {exc}") from exc
    finally:
        if log:
            try:
                if on_close is not None:
                    on_close(log, error)
            finally:
                log.close()
    reports = {}
    for name, cmds in run.counts.items():
        setup = plan.arms[name]
        qd = np.array([c.velocities for c in cmds]) if cmds else np.zeros((1, setup.robot.nq))
        span = (cmds[-1].t_ns - cmds[0].t_ns) / 1e9 if len(cmds) > 1 else 0.0
        reports[name] = ArmReport(len(cmds), setup.cal.rate_hz, float((np.abs(qd) / setup.robot.velocity).max()), span,
                                  _peak_tcp_speed(setup, cmds))
    return reports


def _peak_tcp_speed(setup, cmds) -> float:
    if len(cmds) < 2:
        return 0.0
    p = np.array([(setup.robot.fk(c.positions) @ setup.T_flange_tcp)[:3, 3] for c in cmds])
    dt = np.diff([c.t_ns for c in cmds]) / 1e9
    period = 1.0 / setup.cal.rate_hz
    steps = np.abs(dt - period) < 1e-6  # consecutive commands of one stream
    speeds = np.linalg.norm(np.diff(p, axis=0), axis=1)[steps] / period
    return float(speeds.max()) if len(speeds) else 0.0


def _run_step(run: _Runner, sp, t0_ns: int) -> None:
    traj, name = sp.trajectory, sp.arm
    step_ns = t0_ns + int(round(sp.start * 1e9))
    cuts = [0] + [int(np.searchsorted(traj.t, e.t - sp.start - 1e-9)) for e in sp.gripper] + [len(traj.t)]
    events = iter(sp.gripper)
    for lo, hi in zip(cuts[:-1], cuts[1:]):
        if hi > lo:
            run.stream(name, _slice(traj, lo, hi), sp.step.name, step_ns)
        event = next(events, None)
        if event is not None:
            arm, idle = run.arms[name], run.idle_for(name)
            run.guarded(name, sp.step.name, event.t - sp.start,
                        lambda: arm.gripper(event.width, event.grasp, idle))
            if run.log:
                run.log.write_json(f"/{name}/gripper", {"width": float(event.width)},
                                   t0_ns + int(round(event.t * 1e9)))


def _slice(traj: JointTrajectory, lo: int, hi: int) -> JointTrajectory:
    return JointTrajectory(traj.arm, traj.rate_hz, traj.t[lo:hi], traj.q[lo:hi], traj.qd[lo:hi], traj.qdd[lo:hi],
                           traj.step[lo:hi], traj.step_names)


DEMO_DISPLAY_FRAME = "demo/{}"  # the demo's frame in the log: shown beside the scene, not used by the plan


def demo_display_pose(plan: Plan, world: str) -> np.ndarray:
    """Where the log shows the demo's templates: camera axes turned upright (x right, y down, z ahead
    -> world x, -z, y), beside the target objects on the table. Only for display: the plan matches
    templates to targets and never places a template in the world."""
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]
    points = np.concatenate([m.vertices for m in plan.demo.templates]) @ T[:3, :3].T
    scene = np.concatenate([m.vertices for m in plan.scan.objects]) if plan.scan.objects else np.zeros((1, 3))
    at = np.array([scene[:, 0].min() - 0.1 - np.ptp(points[:, 0]), scene[:, 1].mean(), scene[:, 2].min()])
    T[:3, 3] = at - np.array([points[:, 0].min(), points[:, 1].mean(), points[:, 2].min()])
    return T


def _log_scene(log: RunLogWriter, plan: Plan, t: int) -> None:
    frame = plan.scan.frame
    for k, m in enumerate(plan.scan.objects):
        log.write_mesh("/scene/target_objects", f"target_{k}", frame, m.vertices, m.faces, m.vertex_colors, t)
    demo_frame = plan.demo.frame
    if plan.demo.templates and demo_frame != frame:  # a camera frame no transform ties to the world
        demo_frame = DEMO_DISPLAY_FRAME.format(plan.demo.frame)
        log.write_pose("/tf", frame, demo_frame, demo_display_pose(plan, frame), t)
    for k, m in enumerate(plan.demo.templates):
        log.write_mesh("/scene/templates", f"template_{k}", demo_frame, m.vertices, m.faces, m.vertex_colors, t)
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
                     "peak_velocity_fraction": round(r.peak_velocity_fraction, 4),
                     "peak_tcp_speed": round(r.peak_tcp_speed, 4)} for n, r in reports.items()},
        "keypoints": [{"step": sp.step.name, "contact": sp.step.contact, "target_object": sp.target_object,
                       "position": [round(float(x), 5) for x in sp.keypoint],
                       "features": sp.transfer.features if sp.transfer else None,
                       "local_distortion": {k: round(v, 4) for k, v in sp.transfer.distortion.items()} if sp.transfer else None,
                       "agreement": {k: round(v, 3) for k, v in sp.transfer.agreement.items()} if sp.transfer else None,
                       "vote_spread": {k: round(v, 3) for k, v in sp.transfer.spread.items()} if sp.transfer else None,
                       "descriptor_rank": {k: round(v, 4) for k, v in sp.transfer.descriptor_rank.items()}
                       if sp.transfer else None}
                      for sp in plan.steps],
        "grasps": [{"step": sp.step.name, "arm": sp.arm, "action": sp.step.action,
                    "tcp_pose": np.round(sp.tcp_goal, 5).tolist(),
                    "width": None if sp.grasp is None else round(sp.grasp.width, 4),
                    # the fingers' opening on the way in: None fully open (grasping/antipodal.py, pre-shape)
                    "opening": None if sp.grasp is None or sp.grasp.opening is None else round(sp.grasp.opening, 4),
                    "quality": None if sp.grasp is None else round(sp.grasp.quality, 5)} for sp in plan.steps],
        "log": str(log_path) if log_path else None,
        "warnings": plan.perception_warnings,
    }
