"""The MuJoCo scene of `execute --sim physics`: the table, each arm from the same URDF the planner uses
(compiled by MuJoCo), a parallel-jaw gripper on each flange built from the calibration's gripper model,
and the objects as free bodies made of their convex parts.

Contact and actuator settings are chosen so that a grasp the sampler calls good holds and a grasp off
the object slips (tests/test_physics.py checks both directions):
- elliptic friction cones with impratio 10: MuJoCo's recommended setting for grasping, where pyramidal
  cones let held objects creep out of the fingers, and the no-slip pass against the creep left;
- friction (MuJoCo takes the larger of two geoms' values): pads 1.0 (the 2F-85's silicone-like pads),
  objects 0.6, table 0.4; the pads get torsional friction (condim 4) so a held object resists turning
  about the closing axis as a pad's contact patch does;
- arms: bodies gravity-compensated and joints on stiff position servos, as the real controllers track
  their commands (within the drivers' 0.03 rad tracking tolerance); torques capped at the arm's rating;
- grippers: each finger on a position servo whose force saturates at the gripper's grip force, so a
  close past the object's width squeezes with that force (the executor commands half the contact width),
  and a drive inertia (FINGER_ARMATURE) that keeps that force steady while the arm moves what it holds.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from demo2robot.physics.pieces import split_closed

if TYPE_CHECKING:
    from demo2robot.robot.planner import ArmSetup

TIMESTEP = 0.001  # s: every controller rate used (125, 200, 500 Hz) is a whole number of steps
# torsional 0.01 m: a compliant pad's contact patch (radius r ~ 15 mm on the 2F-85's 22 x 38 mm pads)
# resists twisting with about mu (2/3) r of the normal force; a point contact would resist none
PAD_FRICTION = (1.0, 0.01, 0.0001)
OBJECT_FRICTION = (0.6, 0.005, 0.0001)
TABLE_FRICTION = (0.4, 0.005, 0.0001)
# kg/m^3 of the convex parts (a hollow kettle or shoe is mostly air inside its hull)
DENSITY = {"banana": 950.0, "carrot": 1000.0, "pen": 1100.0, "screwdriver": 1200.0, "shoe": 250.0,
           "kettle": 250.0, "flower": 400.0, "ornament": 500.0}
DEFAULT_DENSITY = 600.0
# joint torque limits (N m): UR5 from Universal Robots' data sheet sizes (150 / 28 N m); the A1's from
# its URDF efforts
UR5_TORQUE = (150.0, 150.0, 150.0, 28.0, 28.0, 28.0)
A1_TORQUE = (60.0, 60.0, 60.0, 20.0, 20.0, 20.0)
# the servo loops of geared industrial joints are stiff: a 30 N push at 0.4 m moves a shoulder joint
# below 1 mrad (settling is checked to 5 mrad); softer servos read a squeezed grasp as a failed settle
SERVO_KP = (2.0e4, 2.0e4, 1.5e4, 3.0e3, 3.0e3, 2.0e3)  # N m / rad
SERVO_KV = (400.0, 400.0, 300.0, 60.0, 60.0, 40.0)  # N m s / rad
# stiffer than MuJoCo's default (0.02 s): pads squeezing at 100 N sink about 1 mm into an object, not 3
CONTACT_SOLREF = (0.004, 1.0)
# MuJoCo's soft contacts let a held object creep through the pads under loads far inside the friction
# cone: a 20-30 g pen under 75 N a pad crept 1.3 mm/s along them as the arm lifted it (0.3 mm/s held
# still: tests/test_physics.py), and out of them as the wrist turned it to point (pen validation
# trials 5, 6). The no-slip pass, a post-solve of the friction forces alone within the same cones,
# removes that creep; a load past the cone still slips
NOSLIP_ITERATIONS = 10
ARMATURE = 0.1  # kg m^2: reflected rotor inertia, which also keeps the stiff servos stable at 1 ms
# kg: the fingers' reflected drive inertia. The 2F-85 drives its fingers through a lead screw and nut,
# which reflects a small motor's rotor as kg of mass (about 3 kg for 2e-7 kg m^2 on a 1.5 mm lead);
# 0.5 is a conservative share of that, and the A1's gripper (whose drive Galaxea does not publish)
# gets the same. With 10 g a finger's saturated 104 N servo chattered at 1 ms steps while the arm
# turned a held pen, its force flipping sign from step to step, and threw the pen out of the pads
# (tests/test_physics.py: the force reverses, down to -99 % of the setting; >= 98 % with 0.5 kg)
FINGER_ARMATURE = 0.5


@dataclass(frozen=True)
class GripperPhysics:
    """How a gripper closes: force at the pads, finger speed."""
    force: float  # N per finger at saturation
    speed: float  # m/s of the opening


def gripper_physics(setup: ArmSetup) -> GripperPhysics:
    driver = setup.cal.gripper_driver
    if setup.cal.gripper.name.startswith("robotiq"):
        # Robotiq 2F-85: 20-235 N grip force and 20-150 mm/s over the URCap's 0-255 settings
        force = 20.0 + 215.0 * (driver.force if driver else 100) / 255.0
        speed = 0.02 + 0.13 * (driver.speed if driver else 255) / 255.0
        return GripperPhysics(force, speed)
    # Galaxea publishes no grip force for the A1's gripper: 40 N is assumed, about a 2F-85 at low force
    return GripperPhysics(40.0, 0.1)


@dataclass(frozen=True)
class TearSpec:
    parts: tuple[str, ...]  # semantic groups that come away together
    force: float  # N the weld holds before it lets go


def torn_name(name: str) -> str:
    return f"{name}/torn"


@dataclass
class PhysicsObject:
    name: str
    category: str
    vertices: np.ndarray  # object frame, metres
    faces: np.ndarray
    pose: np.ndarray  # T_world_object at the start
    labels: np.ndarray | None = None  # semantic group per vertex (ground truth), None for a scanned mesh
    group_names: tuple[str, ...] = ()
    colors: np.ndarray | None = None
    tear: TearSpec | None = None

    def tear_faces(self) -> np.ndarray:
        """Per face: wholly inside the parts that tear off (all False without a tear)."""
        if self.tear is None:
            return np.zeros(len(self.faces), bool)
        in_part = np.isin(self.labels, [self.group_names.index(p) for p in self.tear.parts])
        return in_part[self.faces].all(axis=1)

    @property
    def density(self) -> float:
        return DENSITY.get(self.category, DEFAULT_DENSITY)


@dataclass
class ArmLayout:
    name: str
    qpos: np.ndarray  # qpos addresses of the arm's joints, in the planner's joint order
    dof: np.ndarray
    actuators: np.ndarray  # position servos
    velocity_actuators: np.ndarray  # their velocity feed-forward
    finger_actuators: np.ndarray  # left, right
    finger_qpos: np.ndarray
    finger_geoms: tuple[set[int], set[int]]
    gripper_geoms: set[int]  # fingers and palm
    arm_geoms: set[int]  # every geom of the arm and gripper
    tcp_site: int
    max_opening: float
    physics: GripperPhysics


@dataclass
class ObjectLayout:
    name: str
    body: int
    qpos: int  # address of the free joint's 7 values
    geoms: set[int]


@dataclass
class Tear:
    object: str
    equality: int  # the weld that holds the piece on
    force: float  # N


@dataclass
class SceneLayout:
    arms: dict[str, ArmLayout]
    objects: dict[str, ObjectLayout]  # every body: each object, and the piece that can tear off it
    table_geom: int
    tears: list[Tear] = field(default_factory=list)


def _quat(R: np.ndarray) -> list[float]:
    from scipy.spatial.transform import Rotation
    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return [w, x, y, z]


def _arm_spec(setup: ArmSetup):
    """MuJoCo spec of the arm's URDF: collision shapes only, the flange (`tool0`) kept as its own body."""
    import mujoco
    from demo2robot.robot.models import a1_urdf, ur_dh
    text = a1_urdf.urdf() if setup.cal.model == "a1" else ur_dh.urdf(setup.cal.model)
    head = text.index(">", text.index("<robot")) + 1
    text = (text[:head] + '<mujoco><compiler discardvisual="true" fusestatic="false" balanceinertia="true"/>'
            '</mujoco>' + text[head:])
    return mujoco.MjSpec.from_string(text)


def _add_gripper(flange, setup: ArmSetup, prefix: str) -> None:
    """Palm and two fingers in the TCP (grasp) frame: x closes, z approaches (grasping/gripper.py)."""
    import mujoco
    g, tcp = setup.cal.gripper, setup.T_flange_tcp
    body = flange.add_body(name=f"{prefix}gripper", pos=list(tcp[:3, 3]), quat=_quat(tcp[:3, :3]))
    body.add_site(name=f"{prefix}tcp", pos=[0, 0, 0], size=[0.004, 0, 0])
    t, w, d, z_tip = g.finger_thickness, g.finger_width, g.finger_depth, g.tip_overshoot
    palm_half_x = g.max_opening / 2 + t
    body.add_geom(name=f"{prefix}palm", type=mujoco.mjtGeom.mjGEOM_BOX,
                  pos=[0, 0, z_tip - d - g.palm_depth / 2], size=[palm_half_x, w / 2, g.palm_depth / 2],
                  friction=list(PAD_FRICTION), mass=0.3, rgba=[0.2, 0.2, 0.22, 1])
    # the mount between flange and palm, so nothing passes through the gap
    gap = float(np.linalg.norm(tcp[:3, 3])) - (d - z_tip + g.palm_depth)
    if gap > 0.005:
        body.add_geom(name=f"{prefix}mount", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                      pos=[0, 0, z_tip - d - g.palm_depth - gap / 2], size=[0.035, gap / 2, 0], mass=0.4,
                      rgba=[0.25, 0.25, 0.28, 1])
    for side, sign in (("left", -1.0), ("right", 1.0)):
        finger = body.add_body(name=f"{prefix}finger_{side}", pos=[0, 0, 0])
        # the joint's value is how far the pad has closed from fully open
        finger.add_joint(name=f"{prefix}finger_{side}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[-sign, 0, 0],
                         range=[0.0, g.max_opening / 2 - g.min_opening / 2], damping=20.0, armature=FINGER_ARMATURE)
        finger.add_geom(name=f"{prefix}pad_{side}", type=mujoco.mjtGeom.mjGEOM_BOX,
                        pos=[sign * (g.max_opening / 2 + t / 2), 0, z_tip - d / 2], size=[t / 2, w / 2, d / 2],
                        friction=list(PAD_FRICTION), condim=4, mass=0.05, rgba=[0.1, 0.1, 0.1, 1],
                        solref=list(CONTACT_SOLREF))


def build_scene(setups: dict[str, ArmSetup], home: dict[str, np.ndarray], objects: list[PhysicsObject],
                table_z: float, convex_parts) -> tuple:
    """(MjModel, MjData, SceneLayout). `convex_parts(vertices, faces)` gives a mesh's convex parts."""
    import mujoco
    spec = mujoco.MjSpec()
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = 10.0
    spec.option.noslip_iterations = NOSLIP_ITERATIONS
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 640, 480
    world = spec.worldbody
    world.add_light(pos=[0, 0, 2.5], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])
    world.add_geom(name="table", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0, 0, table_z - 0.025],
                   size=[0.8, 1.0, 0.025], friction=list(TABLE_FRICTION), rgba=[0.75, 0.7, 0.62, 1])
    for name, setup in setups.items():
        arm = _arm_spec(setup)
        for body in arm.bodies:
            body.gravcomp = 1.0  # the controller holds the arm's weight
        for j in arm.joints:
            j.armature = ARMATURE
        if setup.cal.model == "a1":
            # the URDF's gripper is an envelope of palm and finger travel (for the planner, which lets the
            # grasped object inside it); here the real palm and fingers stand in its place
            for geom in list(arm.body("arm_seg6").geoms):
                arm.delete(geom)
        flange = arm.body("tool0")
        _add_gripper(flange, setup, "")
        frame = world.add_frame(pos=list(setup.T_world_base[:3, 3]), quat=_quat(setup.T_world_base[:3, :3]))
        frame.attach_body(arm.worldbody.first_body(), f"{name}/", "")
    tears = []
    for obj in objects:
        pieces = [(obj.name, obj.vertices, obj.faces)]
        if obj.tear is not None:
            (bv, bf), (pv, pf) = split_closed(obj.vertices, obj.faces, obj.tear_faces())
            pieces = [(obj.name, bv, bf), (torn_name(obj.name), pv, pf)]
            anchor = pv.mean(axis=0)  # in the piece's frame, which is the object's at the start
        rgba = [*(np.mean(obj.colors, axis=0) if obj.colors is not None else (0.8, 0.6, 0.2)), 1]
        for name, v, f in pieces:
            body = world.add_body(name=f"obj/{name}", pos=list(obj.pose[:3, 3]), quat=_quat(obj.pose[:3, :3]))
            body.add_freejoint(name=f"obj/{name}")
            for k, (pv_, pf_) in enumerate(convex_parts(v, f)):
                mesh = spec.add_mesh(name=f"obj/{name}/{k}")
                mesh.uservert = np.asarray(pv_, np.float32).ravel().tolist()
                mesh.userface = np.asarray(pf_, np.int32).ravel().tolist()
                body.add_geom(name=f"obj/{name}/{k}", type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh.name,
                              density=obj.density, friction=list(OBJECT_FRICTION), condim=4,
                              solref=list(CONTACT_SOLREF), rgba=rgba)
        if obj.tear is not None:
            # the piece is welded on where it grew until pulled harder than the tear force (World.step)
            weld = spec.add_equality(name=f"tear/{obj.name}", type=mujoco.mjtEq.mjEQ_WELD,
                                     objtype=mujoco.mjtObj.mjOBJ_BODY, name1=f"obj/{obj.name}",
                                     name2=f"obj/{torn_name(obj.name)}", solref=[0.002, 1.0])
            # anchor at the piece, relative pose from the start (a zero quaternion), torque scale 1. An
            # unset weld keeps MjSpec's default data, a joint coupling's polynomial (0 1 0 ...), read
            # as an anchor 1 m off the piece: a 1 m lever, so the piece swung centimetres about it
            # at a few newtons of weld force and never tore (tests/test_physics.py). Time constant
            # 2 ms (twice the step, MuJoCo's stable minimum): a light piece pulled with 8 N stretches
            # its weld 2.3 mm, 9 mm at 4 ms
            weld.data = np.zeros(mujoco.mjNEQDATA)
            weld.data[:3], weld.data[10] = anchor, 1.0
            spec.add_exclude(bodyname1=f"obj/{obj.name}", bodyname2=f"obj/{torn_name(obj.name)}")
            tears.append((obj.name, obj.tear.force))
    # MuJoCo filters parent-child contacts except where the parent is welded to the world (a base):
    # neighbouring links of a chain touch at their joint, which is no collision
    for body in spec.bodies:
        parent = body.parent
        if body.name.count("/") == 1 and parent is not None and parent.name.startswith(body.name.split("/")[0] + "/"):
            spec.add_exclude(bodyname1=parent.name, bodyname2=body.name)
    # bases stand on the table: their contact with it is not a collision
    for name, setup in setups.items():
        for link in setup.robot.spec.grounded_links:
            if spec.body(f"{name}/{link}") is not None:
                spec.add_exclude(bodyname1="world", bodyname2=f"{name}/{link}")
    for name, setup in setups.items():
        torque = A1_TORQUE if setup.cal.model == "a1" else UR5_TORQUE
        joints = [j for j in spec.joints if j.name.startswith(f"{name}/") and "finger" not in j.name]
        for k, j in enumerate(joints):
            # PD with velocity feed-forward, as an industrial servo: kp (q_cmd - q) + kv (qd_cmd - qd)
            act = spec.add_actuator(name=f"{j.name}/servo", target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=SERVO_KP[k])
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-torque[k], torque[k]]
            vel = spec.add_actuator(name=f"{j.name}/velocity", target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            vel.set_to_velocity(kv=SERVO_KV[k])
            vel.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            vel.forcerange = [-torque[k], torque[k]]
        grip = gripper_physics(setup)
        for side in ("left", "right"):
            act = spec.add_actuator(name=f"{name}/finger_{side}/servo", target=f"{name}/finger_{side}",
                                    trntype=mujoco.mjtTrn.mjTRN_JOINT)
            # saturates at the grip force once the pad lags its target by 2 mm (a squeeze)
            act.set_to_position(kp=grip.force / 0.002, kv=grip.force / 0.05)
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-grip.force, grip.force]
    model = spec.compile()
    data = mujoco.MjData(model)
    layout = _layout(model, setups, objects)
    layout.tears = [Tear(name, model.equality(f"tear/{name}").id, force) for name, force in tears]
    for name, arm in layout.arms.items():
        data.qpos[arm.qpos] = home[name]
        data.ctrl[arm.actuators] = home[name]
    mujoco.mj_forward(model, data)
    return model, data, layout


def _layout(model, setups: dict[str, ArmSetup], objects: list[PhysicsObject]) -> SceneLayout:
    import mujoco
    arms = {}
    for name, setup in setups.items():
        jids = [model.joint(f"{name}/{n}").id for n in setup.robot.model.names[1:]]
        acts = [model.actuator(f"{name}/{n}/servo").id for n in setup.robot.model.names[1:]]
        vels = [model.actuator(f"{name}/{n}/velocity").id for n in setup.robot.model.names[1:]]
        fingers = [model.joint(f"{name}/finger_{s}").id for s in ("left", "right")]
        pads = tuple({model.geom(f"{name}/pad_{s}").id} for s in ("left", "right"))
        arm_geoms = {g for g in range(model.ngeom)
                     if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g]).startswith(f"{name}/")}
        gripper_geoms = {model.geom(f"{name}/palm").id} | pads[0] | pads[1]
        arms[name] = ArmLayout(
            name, np.array([model.jnt_qposadr[j] for j in jids]), np.array([model.jnt_dofadr[j] for j in jids]),
            np.array(acts), np.array(vels), np.array([model.actuator(f"{name}/finger_{s}/servo").id for s in ("left", "right")]),
            np.array([model.jnt_qposadr[j] for j in fingers]), pads, gripper_geoms, arm_geoms,
            model.site(f"{name}/tcp").id, setup.cal.gripper.max_opening, gripper_physics(setup))
    objs = {}
    for name in [n for o in objects for n in ((o.name, torn_name(o.name)) if o.tear else (o.name,))]:
        body = model.body(f"obj/{name}").id
        joint = model.joint(f"obj/{name}").id
        objs[name] = ObjectLayout(name, body, int(model.jnt_qposadr[joint]),
                                  {g for g in range(model.ngeom) if model.geom_bodyid[g] == body})
    return SceneLayout(arms, objs, model.geom("table").id)
