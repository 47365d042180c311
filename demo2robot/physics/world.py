"""One MuJoCo world stepped by whichever arm is streaming, and what happened in it: object poses, which
object each gripper holds, TCP positions, gripper actions, collisions, tears and which recipe step
each arm was running (the success criteria read this history)."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from demo2robot.physics.scene import TIMESTEP, PhysicsObject, SceneLayout

RECORD_PERIOD = 0.01  # s between history samples
# a contact this strong between an arm link (not its pads) and the table, another arm or an object it
# does not hold stops the arm, as a UR's protective stop does (its default force limit is 100-150 N)
PROTECTIVE_STOP_N = 100.0


@dataclass
class Segment:
    arm: str
    step: str
    t0: float
    t1: float


@dataclass
class GripperRecord:
    arm: str
    step: str
    t0: float  # the fingers started moving
    t: float  # they stopped
    width: float  # commanded
    reached: float  # where the pads stopped
    expect_object: bool
    holding: str | None  # the object between both pads afterwards


@dataclass
class Collision:
    t: float
    first: str
    second: str
    force: float


@dataclass
class History:
    names: list[str] = field(default_factory=list)  # the bodies whose poses are recorded, in order
    t: list[float] = field(default_factory=list)
    positions: list[np.ndarray] = field(default_factory=list)  # (n_objects, 3) world
    rotations: list[np.ndarray] = field(default_factory=list)  # (n_objects, 3, 3)
    held: list[dict[str, str | None]] = field(default_factory=list)  # arm -> object between both pads
    tcp: list[dict[str, np.ndarray]] = field(default_factory=list)  # arm -> TCP position
    segments: list[Segment] = field(default_factory=list)
    gripper: list[GripperRecord] = field(default_factory=list)
    collisions: list[Collision] = field(default_factory=list)
    snapshots: list[tuple[float, str, np.ndarray]] = field(default_factory=list)  # (t, label, qpos)
    tears: list[tuple[float, str, float]] = field(default_factory=list)  # (t, object, N)

    def pose(self, k: int, i: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.rotations[k][i], self.positions[k][i]
        return T


class World:
    def __init__(self, model, data, layout: SceneLayout, objects: list[PhysicsObject]):
        import mujoco
        self.mj, self.model, self.data, self.layout = mujoco, model, data, layout
        self.objects = objects
        self.names = list(layout.objects)  # bodies: the objects and any piece that can tear off
        self.history = History(self.names)
        self.current_step: dict[str, str] = {name: "" for name in layout.arms}
        self.stopped: str | None = None  # the protective stop's cause, once one happened
        self._record_every = max(1, int(round(RECORD_PERIOD / TIMESTEP)))
        self._intact = list(layout.tears)
        self._steps = 0
        self.t_offset = 0.0  # the history's clock starts when the objects have settled
        self.step_seconds = 0.0  # wall time spent in mj_step
        self._geom_object = {g: o.name for o in layout.objects.values() for g in o.geoms}
        self._geom_arm = {g: a.name for a in layout.arms.values() for g in a.arm_geoms}
        self._record()

    @property
    def t(self) -> float:
        return float(self.data.time) - self.t_offset

    def settle_objects(self, seconds: float) -> None:
        """Let the objects come to rest on the table (the arms hold still); the history starts after."""
        self.step(self.seconds(seconds))
        self.t_offset = float(self.data.time)
        self.history = History(self.names)
        self._record()

    def step(self, n: int = 1) -> None:
        """n physics steps; between history samples MuJoCo steps on its own (nstep), and at each
        sample the history is recorded and collisions and tears are checked (every 10 ms)."""
        t0 = time.perf_counter()
        while n > 0:
            k = min(n, self._record_every - self._steps % self._record_every)
            self.mj.mj_step(self.model, self.data, nstep=k)
            self._steps += k
            n -= k
            if self._steps % self._record_every == 0:
                if self._intact:
                    self._check_tears()
                self._record()
                self._check_collisions()
        self.step_seconds += time.perf_counter() - t0

    def seconds(self, s: float) -> int:
        return max(1, int(round(s / TIMESTEP)))

    def arm_q(self, arm: str) -> np.ndarray:
        return self.data.qpos[self.layout.arms[arm].qpos].copy()

    def opening(self, arm: str) -> float:
        a = self.layout.arms[arm]
        return float(a.max_opening - self.data.qpos[a.finger_qpos].sum())

    def held_by(self, arm: str) -> str | None:
        """The object both pads of `arm` touch, if any."""
        a = self.layout.arms[arm]
        left, right = set(), set()
        for c in self._contacts():
            for g, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                obj = self._geom_object.get(int(other))
                if obj is None:
                    continue
                if g in a.finger_geoms[0]:
                    left.add(obj)
                elif g in a.finger_geoms[1]:
                    right.add(obj)
        both = left & right
        return sorted(both)[0] if both else None

    def _check_tears(self) -> None:
        """A welded piece lets go once the weld carries more than its tear force."""
        d = self.data
        for tear in list(self._intact):
            rows = (d.efc_type[:d.nefc] == self.mj.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id[:d.nefc] == tear.equality)
            force = d.efc_force[:d.nefc][rows][:3]
            if len(force) and np.linalg.norm(force) > tear.force:
                d.eq_active[tear.equality] = 0
                self._intact.remove(tear)
                self.history.tears.append((self.t, tear.object, float(np.linalg.norm(force))))

    def _contacts(self):
        return [self.data.contact[i] for i in range(self.data.ncon)]

    def _record(self) -> None:
        h, d = self.history, self.data
        bodies = [self.layout.objects[n].body for n in self.names]
        h.t.append(self.t)
        h.positions.append(d.xpos[bodies].copy())
        h.rotations.append(d.xmat[bodies].reshape(-1, 3, 3).copy())
        h.held.append({arm: self.held_by(arm) for arm in self.layout.arms})
        h.tcp.append({arm: d.site_xpos[a.tcp_site].copy() for arm, a in self.layout.arms.items()})

    def _check_collisions(self) -> None:
        force = np.zeros(6)
        for i, c in enumerate(self._contacts()):
            g1, g2 = int(c.geom1), int(c.geom2)
            a1, a2 = self._geom_arm.get(g1), self._geom_arm.get(g2)
            if a1 is None and a2 is None:
                continue  # objects on the table, objects on objects
            if a1 is not None and a1 == a2:
                continue  # fingers on the palm
            # the gripper's own geoms may touch objects (grasping); anything else of the arm may not
            if self._expected(g1, a1, g2) and self._expected(g2, a2, g1):
                continue
            self.mj.mj_contactForce(self.model, self.data, i, force)
            if abs(force[0]) < 1.0:
                continue
            first, second = self._name(g1), self._name(g2)
            self.history.collisions.append(Collision(self.t, first, second, float(abs(force[0]))))
            if abs(force[0]) > PROTECTIVE_STOP_N and self.stopped is None:
                self.stopped = f"protective stop: {first} pressed on {second} with {abs(force[0]):.0f} N"

    def _expected(self, g: int, arm: str | None, other: int) -> bool:
        if arm is None:
            return True
        a = self.layout.arms[arm]
        return g in a.gripper_geoms and other in self._geom_object

    def _name(self, g: int) -> str:
        return self.mj.mj_id2name(self.model, self.mj.mjtObj.mjOBJ_GEOM, g) or f"geom {g}"

    def snapshot(self, label: str) -> None:
        self.history.snapshots.append((self.t, label, self.data.qpos.copy()))

    def object_pose(self, name: str) -> np.ndarray:
        b = self.layout.objects[name].body
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.data.xmat[b].reshape(3, 3), self.data.xpos[b]
        return T
