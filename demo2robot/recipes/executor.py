"""`demo2robot execute`: a recipe from demo to motion.

process the demo -> scan the target -> match each touched template to its target object ->
transfer the contact keypoints -> sample antipodal grasps there -> IK for pre-grasp, grasp and the
recipe's moves -> Ruckig trajectories -> safety checks of every sample -> stream to the arms.
Nothing is streamed unless every step of every arm passed its checks.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field, replace
from typing import NamedTuple

import numpy as np

from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.rigid import make_T, transform
from demo2robot.grasping.antipodal import Grasp, GraspConfig, antipodal_pairs, grasp_surface, posed_grasps
from demo2robot.grasping.squaring import squared_up
from demo2robot.io.formats import open_recording  # any input format: bags and frame folders too
from demo2robot.matching.contact_transfer import CandidateMap, KeypointTransfer, candidate_maps, transfer_contact
from demo2robot.perception.demo import Demo, process_demo
from demo2robot.perception.frames import PerceptionConfig
from demo2robot.perception.outputs import MESH_SUFFIXES, read_scanned_mesh
from demo2robot.perception.scan import Scan, process_scan
from demo2robot.recipes.frames import scan_in_world
from demo2robot.recipes.stage_cache import cached_stage
from demo2robot.recipes.schema import Recipe, Step
from demo2robot.recipes.validate import check_contacts, known_demo
from demo2robot.robot.calibration import Calibration
from demo2robot.robot.clearance import check_arm_clearance
from demo2robot.robot.obstacles import Carried, SceneState, check_carried, check_scene, scene_obstacles
from demo2robot.robot.planner import ArmSetup, arm_setup, ik_chain, interpolate, timed_chain, workspace_of
from demo2robot.robot.safety import CollisionRejected, PlanRejected, check_trajectory
from demo2robot.robot.touch import Touch
from demo2robot.robot.trajectory import JointTrajectory

log = logging.getLogger("demo2robot")
APPROACH_SAMPLES = 6  # IK points along each straight Cartesian segment
GRIPPER_SECONDS = 0.5  # a gripper action holds the arm still this long
PREGRASP_CLEARANCE = 0.04  # m above the table top for the pre-grasp pose
# m from the fingertips to a pinch's contacts (the 2F-85's pads: 38 mm long, contacts 5 mm in by
# default): a lying banana's stem (0-13 mm high) leaves no room for 5 mm above the table's 3 mm margin
PINCH_DEPTH = 0.002
POKE_ROLLS_DEG = (0.0, 90.0, -90.0, 180.0, 45.0, -45.0, 135.0, -135.0)  # tried in this order
DETOURS = ((None, 0), ("lift", 0), ("home", 0), (None, 1), ("lift", 1), (None, 2))  # (via, pre-grasp IK branch)


class GripperEvent(NamedTuple):
    t: float  # s on the plan's clock
    width: float  # m
    grasp: bool = False  # a close onto the object: the fingers must stop on it
    release: bool = False  # the opening that lets the object go (before any retreat)


@dataclass
class StepPlan:
    step: Step
    arm: str
    keypoint: np.ndarray  # world, where the scan saw it (the grasp is where earlier steps left the target)
    target_object: int
    grasp: Grasp | None
    tcp_goal: np.ndarray  # world pose of the TCP at the grasp or poke
    trajectory: JointTrajectory
    start: float  # s on the plan's clock
    gripper: list[GripperEvent] = field(default_factory=list)
    transfer: KeypointTransfer | None = None  # how the keypoint came across from the template
    touch_from: float = 0.0  # s on the trajectory's clock: the pre-grasp reached, the gripper may touch the target
    move_poses: list[np.ndarray] = field(default_factory=list)  # the TCP at the end of each of the step's moves


@dataclass
class Plan:
    recipe: Recipe
    demo: Demo
    scan: Scan
    arms: dict[str, ArmSetup]
    steps: list[StepPlan]

    @property
    def duration(self) -> float:
        return max(s.start + s.trajectory.duration for s in self.steps)

    @property
    def perception_warnings(self) -> list[str]:
        """What `demo` and `scan` warned about, carried to the run: a plan is only as sure as they were."""
        return perception_warnings(self.demo, self.scan)


def perception_warnings(demo: Demo | None, scan: Scan | None = None) -> list[str]:
    out = [f"demo: {w}" for w in (demo.report.warnings if demo is not None and demo.report else [])]
    return out + [f"scan: {w}" for w in (scan.report.warnings if scan is not None and scan.report else [])]


def object_length(mesh: Mesh) -> float:
    """Extent along the mesh's principal axis: its length whichever way it lies (the bounding box's
    longest side is not: a 14 cm pen at 45 degrees of yaw spans 10 cm of x and of y)."""
    centred = mesh.vertices - mesh.vertices.mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    return float(np.ptp(centred @ axis))


def assign_targets(scan: Scan, templates: dict[int, Mesh], taken: set[int] = frozenset()) -> dict[int, int]:
    """Each template's scanned object, closest in length, one object per template: chosen for all the
    templates together (a demo's 14 cm pen and 18 cm screwdriver against two pens of 14 and 16 cm: one
    at a time, both could take the same pen). `taken`: objects the recipe names by index, left out.
    Empty where fewer objects than templates are left."""
    from scipy.optimize import linear_sum_assignment
    free = [k for k in range(len(scan.objects)) if k not in taken]
    if not templates or len(free) < len(templates):
        return {}
    names = sorted(templates)
    lengths = np.array([object_length(scan.objects[k]) for k in free])
    cost = np.abs(np.array([object_length(templates[k]) for k in names])[:, None] - lengths[None, :])
    rows, cols = linear_sum_assignment(cost)
    return {names[r]: free[c] for r, c in zip(rows, cols)}


def recipe_assignment(recipe: Recipe, demo: Demo, scan: Scan, templates: list[Mesh] | None = None) -> dict[int, int]:
    """assign_targets over the templates of the recipe's `target_object: auto` steps (`templates`: the
    demo's, or perturbed copies in a benchmark), the objects its other steps name left out."""
    templates = demo.templates if templates is None else templates
    used = {demo.contacts[s.contact].object for s in recipe.steps if s.target_object == "auto"}
    taken = {s.target_object for s in recipe.steps if s.target_object != "auto"}
    return assign_targets(scan, {k: templates[k] for k in used}, taken)


def choose_target(scan: Scan, template: Mesh, index, held: int | None = None, assigned: int | None = None) -> int:
    """The recipe's index, or (auto) the template's `assigned` object (assign_targets), else the scanned
    object closest in length to the template; `held`, the object the step's own arm holds, is never its
    target (a held pen does not poke itself)."""
    if index != "auto":
        if index >= len(scan.objects):
            raise PlanRejected(f"target_object {index}: the scan found only {len(scan.objects)} objects")
        return int(index)
    if assigned is not None and assigned != held:
        return int(assigned)
    size = object_length(template)
    misfit = [abs(object_length(o) - size) for o in scan.objects]
    if held is not None and len(scan.objects) > 1:
        misfit[held] = np.inf
    return int(np.argmin(misfit))


def _pose_from_approach(point: np.ndarray, approach: np.ndarray) -> np.ndarray:
    z = approach / np.linalg.norm(approach)
    ref = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = np.cross(ref, z)
    x /= np.linalg.norm(x)
    return make_T(np.column_stack([x, np.cross(z, x), z]), point)


def _approach_of(step: Step) -> np.ndarray:
    """The step's preferred approach (world), from above when the recipe names none."""
    return np.asarray(step.approach if step.approach is not None else [0.0, 0.0, -1.0], float)


def _unit(v) -> np.ndarray:
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def tool_tip(tool: Mesh) -> np.ndarray:
    """The tip of a held tool (TCP frame): its point farthest from the TCP (what sticks out of the fingers)."""
    return tool.vertices[int(np.argmax(np.linalg.norm(tool.vertices, axis=1)))]


def held_tool(step: Step, scene: SceneState, scan: Scan) -> Mesh | None:
    """A `tool: held` poke's tool, the held object as scanned, in the TCP frame where the pads left it
    (squared up: SceneState.step_done); None for `tool: length`."""
    if step.tool != "held":
        return None
    if step.arm not in scene.held:
        raise PlanRejected(f"plan refused: step {step.name!r}: tool: held, but arm {step.arm} holds nothing when "
                           "the step starts (an earlier step of this arm must close on the tool)")
    held = scene.held[step.arm]
    mesh = scan.objects[held.index]
    return Mesh(transform(held.T_tcp_object, mesh.vertices), mesh.faces)


def touching(T_goal: np.ndarray, touch: Touch, approach: np.ndarray, travel: float) -> np.ndarray:
    """`T_goal` (a poke's TCP with the tool's tip on the keypoint) moved back along the approach to where
    the held tool (`touch.tool`, TCP frame), coming `travel` along it from the pre-grasp, first touches
    `touch.target`: the tip is one point of the tool, and another part of it may meet the object first."""
    a = _unit(approach)
    # cast from where the whole tool lies before the target along the approach (a ray that starts
    # inside a mesh finds the face it leaves by): the pre-grasp, or farther back under an overhang
    deepest = float((transform(T_goal, touch.tool.vertices) @ a).max())
    back = max(travel, deepest - float((touch.target.vertices @ a).min()) + 1e-3)
    start = T_goal.copy()
    start[:3, 3] -= back * a
    out = T_goal.copy()
    out[:3, 3] -= (back - touch.travel(start, a, back)) * a
    return out


def tool_pose(keypoint: np.ndarray, approach: np.ndarray, tip: np.ndarray, roll_deg: float) -> np.ndarray:
    """The TCP pose that puts the tool's `tip` (TCP frame) at `keypoint`, the tool's axis (TCP to tip)
    pointing along `approach`, turned `roll_deg` about it."""
    from scipy.spatial.transform import Rotation
    a = _unit(approach)
    R0 = Rotation.align_vectors([a], [_unit(tip)])[0]
    R = (Rotation.from_rotvec(np.radians(roll_deg) * a) * R0).as_matrix()
    return make_T(R, keypoint - R @ tip)


def _rolled(T: np.ndarray, deg: float) -> np.ndarray:
    from scipy.spatial.transform import Rotation
    out = T.copy()
    out[:3, :3] = T[:3, :3] @ Rotation.from_euler("z", deg, degrees=True).as_matrix()
    return out


def _moved(T: np.ndarray, move, away: np.ndarray | None = None) -> np.ndarray:
    """`away`: the frame: away move's rotation (away_frame), else unused."""
    out = _rolled(T, move.rotate_deg) if move.rotate_deg else T.copy()
    offset = np.asarray(move.offset, float)
    axes = T[:3, :3] if move.frame == "grasp" else away if move.frame == "away" else np.eye(3)
    out[:3, 3] = T[:3, 3] + axes @ offset
    return out


def away_frame(origin: np.ndarray, keypoint: np.ndarray) -> np.ndarray:
    """Columns x (level, from `origin` towards `keypoint`), y, z (up)."""
    x = np.array([keypoint[0] - origin[0], keypoint[1] - origin[1], 0.0])
    if np.linalg.norm(x) < 1e-6:
        raise PlanRejected("plan refused: a frame: away move's keypoint lies straight above or below the "
                           "keypoint it pulls away from (no level direction)")
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, 1.0])
    return np.column_stack([x, np.cross(z, x), z])


def demo_stage(recipe: Recipe, config: PerceptionConfig) -> Demo:
    """The processed demo folder, the stage cache's entry, or perception run on the recording."""
    path = recipe.path(recipe.demo)
    demo = known_demo(path, config)
    if demo is None:
        demo, _ = cached_stage("demo", [path], config, lambda: process_demo(open_recording(path), config))
    return demo


def scan_stage(recipe: Recipe, cal: Calibration, config: PerceptionConfig) -> Scan:
    """The target scanned (or the stage cache's entry, or the recipe's scanned mesh), in the world."""
    target_path = recipe.path(recipe.target)

    def scan_target():
        rec = open_recording(target_path)
        return process_scan(rec, config), rec.frames[0].arm_pose
    if target_path.suffix.lower() in MESH_SUFFIXES:
        scan, first_arm_pose = read_scanned_mesh(target_path), None
        log.info("scan: the target mesh %s in frame %r (no other objects known: only it is an obstacle)",
                 target_path.name, scan.frame)
    else:
        (scan, first_arm_pose), reused = cached_stage("scan", [target_path], config, scan_target)
        if reused:
            log.info("scan: reused the scanned %s (same recording, settings and code)", target_path.name)
    # the arms plan in the calibration's world: a camera-frame scan goes there through the extrinsic
    return scan_in_world(scan, cal, first_arm_pose)


def matched_step(recipe: Recipe, demo: Demo, scan: Scan, step: Step, maps: dict, prepared: dict, say=None,
                 held: int | None = None, assigned: dict[int, int] | None = None):
    """(contact, template, target index, target mesh, candidate maps) of a step; `maps` keeps each
    template-target pair's maps across steps, `prepared` each mesh's remesh, basis and features;
    `held`: the object the step's arm holds when it starts; `assigned`: recipe_assignment, computed here if None."""
    contact = demo.contacts[step.contact]
    template = demo.templates[contact.object]
    if assigned is None:
        assigned = recipe_assignment(recipe, demo, scan)
    t_index = choose_target(scan, template, step.target_object, held, assigned.get(contact.object))
    target = scan.objects[t_index]
    key = (contact.object, t_index)
    if key not in maps:
        if say:
            say(f"matching template {contact.object} to target object {t_index}")
        inputs = [m for mesh in (template, target) for m in (mesh.vertices, mesh.faces, mesh.vertex_colors)
                  if m is not None]
        maps[key], reused = cached_stage("match", inputs, recipe.match, lambda: candidate_maps(
            prepared, ("template", contact.object), template, ("target", t_index), target, recipe.match))
        if reused:
            log.info("matching template %d -> target object %d: reused (same meshes, options and code)",
                     contact.object, t_index)
        for kind, candidate in maps[key].items():
            backbone = candidate.result.features.backbone
            log.info("matched template %d -> target %d with %s features%s", contact.object, t_index, kind,
                     f" ({backbone} backbone)" if backbone else "")
    return contact, template, t_index, target, maps[key]


def plan_recipe(recipe: Recipe, cal: Calibration, progress=None, demo: Demo | None = None) -> Plan:
    """`demo`: the recipe's demo where the caller knows it already (validate.check_recipe)."""
    say = progress or (lambda stage: None)
    say("processing the demo")
    config = PerceptionConfig()
    if demo is None:
        demo = demo_stage(recipe, config)
    check_contacts(recipe, demo)  # a wrong index fails now, not after the scan and matching
    say("scanning the target")
    scan = scan_stage(recipe, cal, config)
    for w in perception_warnings(demo, scan):
        log.warning("%s", w)
    arms = {name: arm_setup(name, cal) for name in sorted({s.arm for s in recipe.steps})}
    workspace = workspace_of(cal)
    state = {name: np.array(a.cal.home) for name, a in arms.items()}
    scene = SceneState(scene_obstacles(scan.objects))  # every scanned object, where the steps leave it
    prepared: dict = {}  # candidate_maps' remeshes, bases and features per mesh
    maps: dict[tuple[int, int], dict[str, CandidateMap]] = {}
    clock, steps, transferred = 0.0, [], []
    assigned = recipe_assignment(recipe, demo, scan)  # once: every step's template keeps its object
    for step in recipe.steps:
        held_index = scene.held[step.arm].index if step.arm in scene.held else None
        contact, template, t_index, target, step_maps = matched_step(recipe, demo, scan, step, maps, prepared, say,
                                                                     held_index, assigned)
        choice = transfer_contact(step_maps, template, target, contact, recipe.match)
        # the primary map's agreement with itself is 1 by definition: only the alternatives' are news
        others = {k: v for k, v in choice.agreement.items() if k != recipe.match.features}
        log.info("step %s: keypoint moved with the %s map (local distortion %s%s)", step.name, choice.features,
                 ", ".join(f"{k} {v:.3f}" for k, v in choice.distortion.items())
                 + "; vote spread " + ", ".join(f"{k} {v:.3f}" for k, v in choice.spread.items())
                 + ("; descriptor rank " + ", ".join(f"{k} {v:.3f}" for k, v in choice.descriptor_rank.items())
                    if choice.descriptor_rank else ""),
                 f"; agreement with the {recipe.match.features} map: " + ", ".join(f"{k} {v:.2f}" for k, v in others.items())
                 if others else "")
        keypoint = target.vertices[choice.vertex]
        setup = arms[step.arm]
        say(f"planning {step.name}")
        # steps run one after the other: the other arms stand where their last step left them
        resting = [(arms[name], state[name]) for name in arms if name != step.arm]
        holding = [(arms[name], state[name], scene.held[name].index if name in scene.held else None)
                   for name in arms if name != step.arm]

        transferred.append({"step": step.name, "contact": step.contact, "position": keypoint.tolist()})
        # the target where the earlier steps left it, and their keypoints where their objects are now
        # (what a frame: away move pulls from)
        goal_target, goal_keypoint = target_now(scene, t_index, target, keypoint)

        def carried(sp: StepPlan) -> list[Carried]:
            return scene.carried(step.arm, setup, sp.trajectory, _event_sample(sp, "grasp"), t_index,
                                 _event_sample(sp, "release"))

        def carried_check(sp: StepPlan) -> None:
            check_carried(sp.trajectory, setup, carried(sp), holding)

        origins = {p.step.name: transform(scene.obstacles[p.target_object].pose, p.keypoint) for p in steps}
        try:
            sp = _plan_step(step, setup, state[step.arm], goal_target, goal_keypoint, cal, workspace, t_index, clock,
                            resting, scene.for_arm(step.arm), carried_check, held_tool(step, scene, scan), origins)
        except PlanRejected as exc:
            # where the keypoints went, so that an evaluation can tell a bad keypoint from a bad plan
            exc.keypoints = transferred
            raise
        sp.transfer, sp.keypoint = choice, keypoint
        state[step.arm] = sp.trajectory.q[-1].copy()
        let_go = _event_sample(sp, "release")
        # once per step, for what the arm goes on holding (the plan's checks above do not need it)
        closed_on = sp.grasp is not None and _event_sample(sp, "grasp") is not None  # the step's target, held
        closing = squared_up(sp.grasp, goal_target.vertices) if closed_on else None
        scene.step_done(step.arm, setup, sp.trajectory.q[let_go if let_go is not None else -1], carried(sp),
                        step.release, closing)
        clock = sp.start + sp.trajectory.duration + 1.0 / setup.cal.rate_hz  # the next command, one period on
        steps.append(sp)
    return Plan(recipe, demo, scan, arms, steps)


def target_now(scene: SceneState, index: int, target: Mesh, keypoint: np.ndarray) -> tuple[Mesh, np.ndarray]:
    """The scanned target and its keypoint where the earlier steps left the object (an arm that carried
    it, or holds it up for this one): the scene state's motion since the scan applied."""
    motion = scene.obstacles[index].pose
    if np.allclose(motion, np.eye(4)):
        return target, keypoint
    return replace(target, vertices=transform(motion, target.vertices)), transform(motion, keypoint)


def _event_sample(sp: StepPlan, kind: str) -> int | None:
    """The sample of the step's grasp ("grasp": the fingers close on the object) or release."""
    t = next((e.t for e in sp.gripper if getattr(e, kind)), None)
    return None if t is None else int(np.searchsorted(sp.trajectory.t, t - sp.start - 1e-9))


def _plan_step(step: Step, setup: ArmSetup, q0: np.ndarray, target: Mesh, keypoint: np.ndarray, cal: Calibration,
               workspace, t_index: int, start: float, resting: list | None = None,
               obstacles: list | None = None, carried_check=None, tool: Mesh | None = None,
               origins: dict[str, np.ndarray] | None = None) -> StepPlan:
    """The first grasp (best ranked) whose whole motion passes every check; each rejected grasp's
    reason is kept, and the first one is reported if none passes. `tool`: a poke's held tool in the TCP
    frame (tool: held), its tip put on the keypoint; else the tip is tool_length along the approach."""
    approach = _approach_of(step)
    candidates: list[tuple[np.ndarray, Grasp | None]] = []
    if step.action == "grasp":
        grasps = []
        # widen until something holds; at each radius a fingertip pinch ranked with the usual depth
        gripper = setup.cal.gripper
        depths = (None, PINCH_DEPTH) if PINCH_DEPTH < gripper.tip_overshoot else (None,)
        surface = grasp_surface(target, cal.table_z, gripper.finger_depth)
        for radius, contacts in ((0.02, 96), (0.03, 192), (0.045, 384)):
            config = GraspConfig(approach=[float(a) for a in approach], table_height=cal.table_z + 0.003,
                                 max_grasps=16, radius=radius, contacts=contacts, weight_approach=3.0)
            pairs = antipodal_pairs(surface, keypoint, gripper, config)  # the contact pairs, once per radius
            # both depths ranked together (a tie goes to the usual depth): a pinch on the stem had lost
            # to a grasp beside it only for coming second
            grasps = sorted((g for depth in depths
                             for g in posed_grasps(pairs, gripper, config.model_copy(update={"contact_depth": depth}))
                             # an arm cannot come in along the table top: the pre-grasp must stand clear of it
                             if (g.pose[:3, 3] - step.pregrasp * g.pose[:3, 2])[2] > cal.table_z + PREGRASP_CLEARANCE),
                            key=lambda g: g.score)
            if grasps:
                break
        if not grasps:
            raise PlanRejected(f"plan refused: step {step.name!r}: no force-closure grasp near the keypoint "
                               f"{np.round(keypoint, 3).tolist()} m")
        # a parallel-jaw grasp is the same grasp turned half a turn about its approach: the twin may
        # keep the wrist (and the IK branch) where the arm is
        candidates = [(T, g) for g in grasps for T in (g.pose, _rolled(g.pose, 180.0))]
    else:  # poke: the held tool's tip at the keypoint, coming along the approach
        a = approach / np.linalg.norm(approach)
        # the roll about the tool axis is free: another roll may keep the approach on one IK branch
        if tool is None:
            T = _pose_from_approach(keypoint - a * step.tool_length, a)
            candidates = [(_rolled(T, deg), None) for deg in POKE_ROLLS_DEG]
        else:  # the tip on the keypoint, or short of it where the rest of the tool touches first
            tip, touch = tool_tip(tool), Touch(tool, target)
            candidates = [(touching(tool_pose(keypoint, a, tip, deg), touch, a, step.pregrasp), None)
                          for deg in POKE_ROLLS_DEG]
    reasons = []
    for T_goal, grasp in candidates:
        # a joint move that sweeps through a collision gets a detour, then another IK branch at the pre-grasp
        for via, branch in DETOURS:
            try:
                sp = _motion(step, setup, q0, T_goal, grasp, keypoint, t_index, start, via, branch, origins=origins)
                check_trajectory(sp.trajectory, setup.robot, setup.limits, setup.T_world_base, workspace,
                                 setup.T_flange_tcp, tcp_speed=setup.cal.limits.tcp_speed)
                check_arm_clearance(sp.trajectory, setup, resting or [])
                check_scene(sp.trajectory, setup, obstacles or [], t_index, table_z=cal.table_z,
                            touch_from=sp.touch_from)
                if carried_check is not None:  # what the gripper carries, against the resting arms
                    carried_check(sp)
                return sp
            except PlanRejected as exc:
                reasons.append(str(exc))
                if not isinstance(exc, CollisionRejected):  # only a collision can be detoured around
                    break
    raise PlanRejected(reasons[0] + (f"; all {len(candidates)} grasp candidates failed: {failure_summary(reasons)}"
                                     if len(reasons) > 1 else ""))


def failure_summary(reasons: list[str]) -> str:
    """Why the candidates failed, counted by kind ("5 x no IK solution for moves[1], 3 x collision of
    the forearm with the table"): the numbers in each reason differ, its words say what failed."""
    import re
    from collections import Counter
    kinds = Counter()
    for r in reasons:
        text = r.split(": ", 2)[-1] if r.startswith("plan refused") else r
        # values become #, but moves[k] keeps its index: it says which move
        text = "".join(part if re.fullmatch(r"\[\d+\]", part) else re.sub(r"-?\d+(\.\d+)?", "#", part)
                       for part in re.split(r"(\[\d+\])", text))
        kinds[re.sub(r"\s+", " ", text).strip()] += 1
    return ", ".join(f"{n} x {kind}" for kind, n in kinds.most_common())


def _motion(step: Step, setup: ArmSetup, q0: np.ndarray, T_goal: np.ndarray, grasp: Grasp | None,
            keypoint: np.ndarray, t_index: int, start: float, via: str | None = None, branch: int = 0,
            origins: dict[str, np.ndarray] | None = None) -> StepPlan:
    # in and out along the grasp's approach; a poke along the step's (a held tool may point elsewhere
    # than the TCP's z)
    z = T_goal[:3, 2] if step.action != "poke" else _unit(_approach_of(step))
    T_pre = T_goal.copy()
    T_pre[:3, 3] -= step.pregrasp * z
    width_open = setup.cal.gripper.max_opening
    q_pre = ik_chain(setup, q0, [T_pre], step.name, "pre-grasp", branch)[0]
    q_line = ik_chain(setup, q_pre, interpolate(T_pre, T_goal, APPROACH_SAMPLES), step.name, "approach")
    detour = []
    if via == "home":
        detour = [np.array(setup.cal.home)]
    elif via == "lift":  # first straight up from where the tool is, then over to the pre-grasp
        T_now = setup.tcp_in_world(q0)
        T_up = T_now.copy()
        T_up[2, 3] += 0.12
        detour = ik_chain(setup, q0, [T_up], step.name, "lift before the move")
    waypoints = [q0, *detour, q_pre]
    through: set[int] = set()  # the IK points inside each straight line: driven through, not stopped at

    def line(points: list[np.ndarray]) -> None:
        through.update(range(len(waypoints), len(waypoints) + len(points) - 1))
        waypoints.extend(points)

    line(q_line)
    names = [step.name]
    T_last = T_goal
    move_poses = []
    for k, move in enumerate(step.moves):
        T_next = _moved(T_goal, move, away_frame((origins or {})[move.away_from], keypoint)
                        if move.frame == "away" else None)
        move_poses.append(T_next)
        what = f"moves[{k}] (offset {list(move.offset)} m in the {move.frame} frame)"
        line(ik_chain(setup, waypoints[-1], interpolate(T_last, T_next, APPROACH_SAMPLES), step.name, what))
        T_last = T_next
    release_index = len(waypoints) - 1  # the fingers open here, before the retreat
    if step.retreat > 0:
        T_back = T_last.copy()
        T_back[:3, 3] -= step.retreat * z
        line(ik_chain(setup, waypoints[-1], interpolate(T_last, T_back, APPROACH_SAMPLES), step.name, "retreat"))
    labels, gripper = [0] * (len(waypoints) - 1), []
    # the arm rests at the grasp while the gripper closes
    grasp_index = len(detour) + len(q_line) + 1
    dwell = {grasp_index: GRIPPER_SECONDS}
    preshape = step.gripper_after != "keep" and grasp is not None and grasp.opening is not None
    if preshape:  # the arm rests at the pre-grasp while the fingers close to the pre-shape
        dwell[len(detour) + 1] = GRIPPER_SECONDS
    if step.release:  # the arm rests where it lets go, then retreats with open fingers
        dwell[release_index] = GRIPPER_SECONDS
    traj = timed_chain(setup, waypoints, labels, names, dwell=dwell, through=through)
    t_grasp, t_pre = _arrival_time(traj, waypoints[grasp_index]), _arrival_time(traj, q_pre)
    if step.gripper_after != "keep":  # "keep": a held tool stays held (a poke with the pen)
        gripper.append(GripperEvent(start, width_open))  # fully: nothing may be left in the fingers
        if preshape:
            # at the pre-grasp, down to the widest opening whose closing stroke the sampler
            # found clear; not at the step's start, where the fingers may still be round what the arm's
            # last step let go without a retreat
            gripper.append(GripperEvent(start + t_pre, grasp.opening))
        # closing is commanded past the contact width, so the fingers squeeze
        closing = step.gripper_after == "close"
        width = grasp.width * 0.5 if (closing and grasp is not None) else (0.0 if closing else width_open)
        gripper.append(GripperEvent(start + t_grasp, width, closing and grasp is not None))
    if step.release:
        t_release = _arrival_time(traj, waypoints[release_index], after=t_grasp + GRIPPER_SECONDS)
        gripper.append(GripperEvent(start + t_release, width_open, release=True))
    return StepPlan(step, setup.name, keypoint, t_index, grasp, T_goal, traj, start, gripper,
                    touch_from=t_pre, move_poses=move_poses)


def _arrival_time(traj: JointTrajectory, q: np.ndarray, after: float = 0.0) -> float:
    """When the trajectory first rests at `q` (start of the dwell there), from time `after` on."""
    at = np.flatnonzero((np.abs(traj.q - q).max(axis=1) < 1e-9) & (np.abs(traj.qd).max(axis=1) < 1e-9)
                        & (traj.t >= after - 1e-9))
    return float(traj.t[at[0]]) if len(at) else float(traj.t[np.argmin(np.abs(traj.q - q).max(axis=1))])
