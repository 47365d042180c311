"""The moving arm against the scene and against itself, on every sample.

- The scanned objects are obstacles (their convex hulls, from the fused meshes, in the world): every
  link and the gripper box keep `clearance` from the objects the step does not act on; the step's
  own target may be touched by the gripper box and the wrist links that carry it (the last two
  joints' links), but not by the rest of the arm, and by them only from `touch_from` on (the
  arrival at the pre-grasp): the move there may not sweep the gripper's mount through the target.
- The gripper box (flange to fingertips, robot/clearance.py) keeps `clearance` from its own arm's
  links other than those of the last two joints (the URDFs end at the flange: their pair filter
  never sees the gripper folded back into the forearm).
The table and the arms' own links are robot/kinematics.py's checks; arm against arm is clearance.py."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.rigid import inverse
from demo2robot.robot.clearance import gripper_box, coal_transform, arm_shapes
from demo2robot.robot.planner import ArmSetup
from demo2robot.robot.safety import CollisionRejected, step_name
from demo2robot.robot.trajectory import JointTrajectory

WRIST_JOINTS = 2  # the links of the last joints carry the gripper: they may come near what it grasps


@dataclass(frozen=True)
class Obstacle:
    name: str
    geometry: object  # a coal shape, in the scan's world coordinates
    scan_centre: np.ndarray  # of its bounding sphere, where it was scanned
    radius: float
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))  # how the object moved since the scan

    @property
    def centre(self) -> np.ndarray:
        return self.pose[:3, :3] @ self.scan_centre + self.pose[:3, 3]

    def moved(self, T: np.ndarray) -> "Obstacle":
        """The same object with `T` as its motion since the scan."""
        return replace(self, pose=T)


def hull_obstacle(name: str, mesh: Mesh) -> Obstacle:
    import coal
    points = coal.StdVec_Vec3s()
    for p in np.asarray(mesh.vertices, float):
        points.append(p)
    hull = coal.Convex.convexHull(points, False, "")
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    return Obstacle(name, hull, 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo)))


def scene_obstacles(objects: list[Mesh]) -> list[Obstacle]:
    return [hull_obstacle(f"scanned object {k}", m) for k, m in enumerate(objects)]


def _bounding_radius(geometry) -> float:
    geometry.computeLocalAABB()
    return float(geometry.aabb_radius) + float(np.linalg.norm(geometry.aabb_center))


def check_scene(traj: JointTrajectory, setup: ArmSetup, obstacles: list[Obstacle | None], target: int | None,
                clearance: float = 0.005, table_z: float | None = None, touch_from: float = 0.0) -> None:
    """Raise CollisionRejected at the first sample where the arm comes within `clearance` of a scanned
    object it may not touch, its gripper box of its own arm, or (given `table_z`) a corner of the
    gripper box below the table top. `touch_from`: s on the trajectory's clock from which the
    gripper and wrist may touch the target (before it, the target is an obstacle like any other)."""
    import coal
    request = coal.CollisionRequest()
    request.security_margin = clearance
    robot = setup.robot
    wrist = {g.name for g in robot.geom.geometryObjects if g.parentJoint > robot.nq - WRIST_JOINTS}
    gripper = gripper_box(setup)
    gripper_name = f"{setup.name} gripper"
    fingers = _finger_corners(setup)
    radii: dict[str, float] = {}
    for k, q in enumerate(traj.q):
        placed = arm_shapes(setup, q, gripper)  # the gripper box last
        for name, geometry, T in placed:
            if name not in radii:
                radii[name] = _bounding_radius(geometry)
        for name, geometry, T in placed:
            hand = name == gripper_name or name in wrist
            may_touch_target = hand and traj.t[k] >= touch_from - 1e-9
            for i, obs in enumerate(obstacles):
                if obs is None or (i == target and may_touch_target):  # None: an object this arm carries
                    continue
                if np.linalg.norm(T[:3, 3] - obs.centre) > radii[name] + obs.radius + clearance:
                    continue  # bounding spheres apart: no need for the exact test
                if coal.collide(geometry, coal_transform(T), obs.geometry, coal_transform(obs.pose), request, coal.CollisionResult()):
                    _refuse(traj, k, f"{name} comes within {1000 * clearance:.0f} mm of {obs.name}"
                                     f"{_target_note(i == target, hand)}")
        _, box, T_box = placed[-1]
        if table_z is not None:  # the open fingers (not the palm margin of the clearance box) above the table
            T_tcp = setup.T_world_base @ robot.fk(q) @ setup.T_flange_tcp
            low = float((T_tcp[:3, :3] @ fingers.T + T_tcp[:3, 3:4])[2].min())
            if low < table_z - 1e-3:
                _refuse(traj, k, f"{gripper_name}'s fingers reach {1000 * (table_z - low):.0f} mm below the table top")
        for name, geometry, T in placed[:-1]:
            if name in wrist:
                continue
            if np.linalg.norm(T[:3, 3] - T_box[:3, 3]) > radii[name] + radii[gripper_name] + clearance:
                continue
            if coal.collide(box, coal_transform(T_box), geometry, coal_transform(T), request, coal.CollisionResult()):
                _refuse(traj, k, f"{gripper_name} comes within {1000 * clearance:.0f} mm of its own {name}")


def _target_note(is_target: bool, hand: bool) -> str:
    """Why touching the target is refused: the gripper and wrist touched it too early, any other link at all."""
    if not is_target:
        return ""
    return " (the target, before the pre-grasp)" if hand else " (the target: only the gripper may touch it)"


def _finger_corners(setup: ArmSetup) -> np.ndarray:
    """The corners of the fully open fingers in the TCP frame (grasping/gripper.py's geometry: x the
    closing axis, z the approach, tips tip_overshoot past the TCP)."""
    g = setup.cal.gripper
    x = g.max_opening / 2 + g.finger_thickness
    return np.array([[sx * x, sy * g.finger_width / 2, z] for sx in (-1, 1) for sy in (-1, 1)
                     for z in (-g.finger_depth, g.tip_overshoot)])


def _refuse(traj: JointTrajectory, k: int, what: str) -> None:
    raise CollisionRejected(f"plan refused: arm {traj.arm}, step {step_name(traj, k)!r}, t = {traj.t[k]:.3f} s: {what}")


@dataclass(frozen=True)
class Carried:
    """An object in a gripper: where it sits in the TCP frame, and from which sample of the step."""

    obstacle: Obstacle
    index: int
    T_tcp_object: np.ndarray
    from_sample: int = 0
    to_sample: int | None = None  # where the fingers let it go (None: carried to the end)


class SceneState:
    """Where each scanned object is as the steps go: it travels with the gripper that closed on it and
    stays where that gripper lets it go (steps run one after the other)."""

    def __init__(self, obstacles: list[Obstacle]):
        self.obstacles = list(obstacles)
        self.held: dict[str, Carried] = {}  # arm -> what it holds between steps

    def for_arm(self, arm: str) -> list[Obstacle | None]:
        """The objects as obstacles for `arm`'s next step; what `arm` itself holds travels with it (None)."""
        mine = self.held[arm].index if arm in self.held else None
        return [None if i == mine else o for i, o in enumerate(self.obstacles)]

    def holder_of(self, index: int) -> str | None:
        return next((a for a, c in self.held.items() if c.index == index), None)

    def carried(self, arm: str, setup: ArmSetup, traj: JointTrajectory, grasp_sample: int | None,
                target: int, release_sample: int | None = None) -> list[Carried]:
        """What `arm` carries during a step: what it already held, and the target from the sample its
        fingers closed on it, up to the sample they let go."""
        out = [replace(self.held[arm], to_sample=release_sample)] if arm in self.held else []
        if grasp_sample is not None:
            obs = self.obstacles[target]
            T_tcp = setup.tcp_in_world(traj.q[grasp_sample])
            # during the step that closes on it the object keeps the scanned pose, and where the fingers
            # let it go it stays there: whether a part lying on the table turns depends on its weight
            # and contact (a banana turned under 1 degree where a normals-based squaring predicted
            # 4-16). From the next step on (a held pen's pokes) it is held squared up (step_done).
            out.append(Carried(obs, target, np.linalg.inv(T_tcp) @ obs.pose, grasp_sample, release_sample))
        return out

    def step_done(self, arm: str, setup: ArmSetup, q_end: np.ndarray, carried: list[Carried], released: bool,
                  closing: np.ndarray | None = None) -> None:
        """`q_end`: the arm where the fingers let go (released) or where the step ends (still held).
        `closing`: the world motion of the object this step closed on as the pads closed
        (grasping.squaring.squared_up): the arm holds it so from the next step on."""
        T_tcp = setup.tcp_in_world(q_end)
        for c in carried:
            self.obstacles[c.index] = c.obstacle.moved(T_tcp @ c.T_tcp_object)
        self.held.pop(arm, None)
        if carried and not released:
            c = carried[-1]
            T = c.T_tcp_object
            if closing is not None:  # the closing motion, taken into the TCP frame at the grasp
                T = T @ inverse(c.obstacle.pose) @ closing @ c.obstacle.pose
            self.held[arm] = Carried(self.obstacles[c.index], c.index, T)  # from sample 0 on


def check_carried(traj: JointTrajectory, setup: ArmSetup, carried: list[Carried],
                  resting: list[tuple[ArmSetup, np.ndarray, int | None]], clearance: float = 0.005) -> None:
    """A carried object (moving with the TCP) must keep `clearance` from every resting arm, except an
    arm that holds the same object (the peel: both arms on one banana). `resting`: (arm, q, the index
    of the object it holds or None)."""
    import coal
    if not carried or not resting:
        return
    request = coal.CollisionRequest()
    request.security_margin = clearance
    for c in carried:
        others = [(a, q) for a, q, held in resting if held != c.index]
        fixed = [(a.name, n, g, coal_transform(T)) for a, q in others for n, g, T in arm_shapes(a, q)]
        for k in range(c.from_sample, len(traj.q) if c.to_sample is None else c.to_sample + 1):
            T_obj = setup.tcp_in_world(traj.q[k]) @ c.T_tcp_object
            tf = coal_transform(T_obj)
            for arm, name, geometry, other_tf in fixed:
                if coal.collide(c.obstacle.geometry, tf, geometry, other_tf, request, coal.CollisionResult()):
                    _refuse(traj, k, f"the carried {c.obstacle.name} comes within {1000 * clearance:.0f} mm of "
                                     f"arm {arm}'s {name}")
