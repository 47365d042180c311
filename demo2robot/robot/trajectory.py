"""Jerk-limited joint trajectories with Ruckig: state-to-state segments chained through waypoints (the
pip build of ruckig has no intermediate waypoints), resting at corners and passing the points inside a
straight line at speed, sampled at the controller's rate."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class MotionLimits:
    """Planning limits per joint (rad, rad/s, rad/s^2, rad/s^3)."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


@dataclass
class JointTrajectory:
    arm: str
    rate_hz: float
    t: np.ndarray  # (N,) seconds from the trajectory's start
    q: np.ndarray  # (N, dof)
    qd: np.ndarray
    qdd: np.ndarray
    step: np.ndarray  # (N,) index into step_names: which recipe step each sample serves
    step_names: list[str] = field(default_factory=list)

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if len(self.t) else 0.0

    @staticmethod
    def hold(arm: str, rate_hz: float, q: np.ndarray, seconds: float, step: int, names: list[str]) -> "JointTrajectory":
        n = max(1, int(round(seconds * rate_hz)))
        z = np.zeros((n, len(q)))
        return JointTrajectory(arm, rate_hz, np.arange(n) / rate_hz, np.tile(q, (n, 1)), z, z.copy(),
                               np.full(n, step), list(names))


def segment(q0: np.ndarray, q1: np.ndarray, limits: MotionLimits, scale: float = 1.0):
    """The time-optimal jerk-limited move from rest at q0 to rest at q1 (a ruckig Trajectory)."""
    from ruckig import InputParameter, Result, Ruckig, Trajectory
    dof = len(q0)
    inp = InputParameter(dof)
    inp.current_position, inp.target_position = list(map(float, q0)), list(map(float, q1))
    inp.current_velocity = inp.current_acceleration = [0.0] * dof
    inp.target_velocity = inp.target_acceleration = [0.0] * dof
    inp.max_velocity = list(map(float, limits.velocity * scale))
    inp.max_acceleration = list(map(float, limits.acceleration * scale))
    inp.max_jerk = list(map(float, limits.jerk * scale))
    traj = Trajectory(dof)
    result = Ruckig(dof).calculate(inp, traj)
    if result not in (Result.Working, Result.Finished):
        raise RuntimeError(f"ruckig could not plan the segment: {result}")
    return traj


class _Hold:
    """A dwell at one configuration (while a gripper acts), as a piece of the chain."""

    def __init__(self, q: np.ndarray, seconds: float):
        self.q, self.duration = np.asarray(q, float), float(seconds)

    def at_time(self, t: float):
        z = [0.0] * len(self.q)
        return list(self.q), z, z


class _Path:
    """A run of waypoints driven through without stopping: a cubic spline through them in joint space,
    timed by one jerk-limited rest-to-rest move of its parameter u in [0, 1] (path-velocity
    decomposition). The parameter's limits keep q' u_dot, q' u_ddot + q'' u_dot^2 and the jerk terms
    inside the joint limits, from the spline's largest derivatives, with a margin."""

    def __init__(self, waypoints: list[np.ndarray], limits: MotionLimits, margin: float = 0.9):
        from scipy.interpolate import CubicSpline
        q = np.asarray(waypoints, float)
        knots = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        self.spline = CubicSpline(knots / knots[-1], q, bc_type="natural")
        u = np.linspace(0.0, 1.0, 400)
        d1, d2, d3 = (np.abs(self.spline(u, n)).max(axis=0) + 1e-9 for n in (1, 2, 3))
        v, a, j = (margin * x for x in (limits.velocity, limits.acceleration, limits.jerk))
        vu = float(np.min(v / d1))
        while True:  # the curvature terms take their share of the acceleration and jerk budgets
            au = float(np.min((a - d2 * vu ** 2) / d1))
            ju = float(np.min((j - d3 * vu ** 3 - 3 * d2 * vu * max(au, 0.0)) / d1))
            if au > 0 and ju > 0:
                break
            vu *= 0.7
        one = MotionLimits(np.zeros(1), np.ones(1), np.array([vu]), np.array([au]), np.array([ju]))
        self.timing = segment(np.zeros(1), np.ones(1), one)
        self.duration = self.timing.duration

    def at_time(self, t: float):
        (u,), (ud,), (udd,) = self.timing.at_time(t)
        d1, d2 = self.spline(u, 1), self.spline(u, 2)
        return list(self.spline(u)), list(d1 * ud), list(d2 * ud ** 2 + d1 * udd)


def chain(arm: str, waypoints: list[np.ndarray], steps: list[int], names: list[str], limits: MotionLimits,
          rate_hz: float, dwell: dict[int, float] | None = None, through: set[int] | None = None) -> JointTrajectory:
    """Segments through `waypoints`, resting at each except those in `through` (driven through along a
    spline, see _Path) and with optional dwells (waypoint index -> seconds; a dwell always rests),
    sampled on the controller's clock: one sample per period, each piece evaluated at the global sample
    times, so the commanded stream's jerk stays within the segments' own. steps[k] labels segment k."""
    if len(waypoints) < 2:
        return JointTrajectory.hold(arm, rate_hz, waypoints[0], 1.0 / rate_hz, steps[0] if steps else 0, names)
    dwell = dwell or {}
    through = {i for i in (through or set()) if 0 < i < len(waypoints) - 1 and dwell.get(i, 0) <= 0}
    pieces, labels = [], []
    k = 0
    while k < len(waypoints) - 1:
        if dwell.get(k, 0) > 0:
            pieces.append(_Hold(waypoints[k], dwell[k]))
            labels.append(steps[k])
        end = k + 1
        while end in through:
            end += 1
        run = waypoints[k:end + 1]
        if end > k + 1 and np.all(np.linalg.norm(np.diff(np.asarray(run, float), axis=0), axis=1) > 1e-9):
            pieces.append(_Path(run, limits))
            labels.append(steps[k])
        else:  # a repeated point has no direction to pass it in: rest at each
            for m in range(k, end):
                pieces.append(segment(waypoints[m], waypoints[m + 1], limits))
                labels.append(steps[m])
        k = end
    if dwell.get(len(waypoints) - 1, 0) > 0:
        pieces.append(_Hold(waypoints[-1], dwell[len(waypoints) - 1]))
        labels.append(steps[-1])
    ends = np.cumsum([p.duration for p in pieces])
    # a whole number of periods: past the end the last piece holds its final (resting) state
    grid = np.arange(int(np.ceil(ends[-1] * rate_hz - 1e-9)) + 1) / rate_hz
    which = np.minimum(np.searchsorted(ends, grid, side="left"), len(pieces) - 1)
    starts = np.concatenate([[0.0], ends[:-1]])
    out = [pieces[w].at_time(float(min(max(t - starts[w], 0.0), pieces[w].duration))) for w, t in zip(which, grid)]
    q, qd, qdd = (np.array([o[i] for o in out]) for i in range(3))
    return JointTrajectory(arm, rate_hz, grid, q, qd, qdd, np.asarray(labels)[which], list(names))


