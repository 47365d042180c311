"""Physics-simulated execution: grasps that hold and grasps that do not, determinism, success criteria."""

from pathlib import Path

import numpy as np
import pytest
import trimesh

from demo2robot.geometry.rigid import make_T, rotation_angle_deg
from demo2robot.physics.arm import PhysicsArm
from demo2robot.physics.collision import convex_parts
from demo2robot.physics.criteria import evaluate, name_problems
from demo2robot.physics.scene import PhysicsObject, build_scene
from demo2robot.physics.world import World
from demo2robot.recipes.success import Criterion
from demo2robot.robot.arms.base import ArmAborted
from demo2robot.robot.calibration import load_calibration
from demo2robot.robot.planner import arm_setup, ik_chain, interpolate, timed_chain

ROOT = Path(__file__).resolve().parents[1]
BOX = (0.05, 0.05, 0.06)  # m: x, y, z
BOX_XY = (0.0, -0.1)
DOWN = np.array([[0.0, 1, 0], [1, 0, 0], [0, 0, -1]])  # TCP z down, fingers closing along world y


def _box() -> PhysicsObject:
    box = trimesh.creation.box(BOX)
    box.apply_translation([0, 0, BOX[2] / 2])
    T = np.eye(4)
    T[:2, 3] = BOX_XY
    labels = (box.vertices[:, 2] > BOX[2] / 2).astype(np.int64)
    return PhysicsObject("box", "box", np.asarray(box.vertices), np.asarray(box.faces), T, labels, ("bottom", "top"))


def _arm_over(obj: PhysicsObject):
    """The UR5 at home over a scene holding `obj`: (setup, world, arm, move), where move(q0, poses)
    streams a checked line through the poses and settles at its end."""
    cal = load_calibration(ROOT / "calib" / "dual_arm.yaml")
    setup = arm_setup("ur5", cal)
    model, data, layout = build_scene({"ur5": setup}, {"ur5": np.array(setup.cal.home)}, [obj], 0.0,
                                      convex_parts)
    world = World(model, data, layout, [obj])
    world.settle_objects(0.2)
    arm = PhysicsArm("ur5", setup.cal, world)
    arm.enable()

    def move(q0, poses, name="line"):
        qs = ik_chain(setup, q0, poses, name, "line")
        traj = timed_chain(setup, [q0, *qs], [0] * len(qs), [name], through=set(range(1, len(qs))))
        arm.stream(traj, 0)
        arm.settle(traj.q[-1])
        return traj.q[-1]

    return setup, world, arm, move


def _pick(dx: float):
    """The UR5 comes down over the box with its TCP `dx` m along x from the box's centre, closes to
    half the box's width (a squeeze) and lifts 12 cm; returns the world and the gripper's error."""
    box = _box()
    setup, world, arm, move = _arm_over(box)

    def pose(z):
        return make_T(DOWN, np.array([BOX_XY[0] + dx, BOX_XY[1], z]))

    grasp_z = BOX[2] - 0.025
    q = move(world.arm_q("ur5"), [pose(grasp_z + 0.1)], "approach")
    q = move(q, interpolate(pose(grasp_z + 0.1), pose(grasp_z), 6), "grasp")
    error = None
    try:
        arm.gripper(BOX[1] / 2, expect_object=True)
    except ArmAborted as exc:
        error = exc
    move(q, interpolate(pose(grasp_z), pose(grasp_z + 0.12), 6), "lift")
    return world, box, error


LIFTED = Criterion.model_validate({"lifted": {"object": "box", "by": 0.08, "arm": "ur5"}})
HELD = Criterion.model_validate({"held_by": {"arm": "ur5", "object": "box", "through": ["lift"]}})


def test_a_centred_grasp_lifts_the_box_and_holds_it():
    world, box, error = _pick(0.0)
    assert error is None
    lifted, held = evaluate([LIFTED, HELD], world.history, [box])
    assert lifted.ok and held.ok, (lifted.detail, held.detail)
    assert world.object_pose("box")[2, 3] > 0.1
    # the pads squeeze the box: they stopped on it, short of the commanded half width
    assert world.history.gripper[-1].reached > BOX[1] - 0.004


def test_a_grasp_3_cm_off_the_box_edge_misses_and_the_box_stays():
    world, box, error = _pick(BOX[0] / 2 + 0.03)
    assert error is not None and "missed grasp" in error.cause
    lifted, held = evaluate([LIFTED, HELD], world.history, [box])
    assert lifted.ok is False and held.ok is False
    assert abs(world.object_pose("box")[2, 3]) < 0.005


def test_the_same_run_gives_the_same_outcome():
    a, _, _ = _pick(0.004)
    b, _, _ = _pick(0.004)
    assert np.array_equal(a.object_pose("box"), b.object_pose("box"))
    assert [g.reached for g in a.history.gripper] == [g.reached for g in b.history.gripper]


def test_a_held_pen_keeps_the_set_grip_force_while_the_arm_turns_and_carries_it():
    """A 14 cm pen (23 g) gripped across, lifted, turned to point down and carried 45 cm, as a poke
    does: both finger servos stay at the gripper's force (98 % or more measured). With 10 g of drive
    inertia a servo's force reversed here (-99 % of the setting: chatter), and in a task trial the
    chatter threw the pen out."""
    import mujoco
    from demo2robot.physics.scene import gripper_physics

    tm = trimesh.creation.cylinder(radius=0.007, height=0.14, sections=24)
    tm.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # lying along y
    tm.apply_translation([0, 0, 0.007])
    T = np.eye(4)
    T[:2, 3] = BOX_XY
    pen = PhysicsObject("pen", "pen", np.asarray(tm.vertices), np.asarray(tm.faces), T,
                        np.zeros(len(tm.vertices), np.int64), ("all",))
    setup, world, arm, move = _arm_over(pen)
    across = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # TCP z down, closing along x
    point_down = trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0])[:3, :3] @ across
    at = np.array([BOX_XY[0], BOX_XY[1] + 0.03, 0.009])
    q = move(world.arm_q("ur5"), [make_T(across, at + [0, 0, 0.1])])
    q = move(q, interpolate(make_T(across, at + [0, 0, 0.1]), make_T(across, at), 6))
    arm.gripper(0.007, expect_object=True)
    q = move(q, interpolate(make_T(across, at), make_T(across, at + [0, 0, 0.14]), 6))
    fingers, forces, step = world.layout.arms["ur5"].finger_actuators, [], world.mj.mj_step

    def recording_step(m, d, nstep=1):  # every physics step's finger forces, not only the 10 ms samples
        for _ in range(nstep):
            step(m, d)
            forces.append(d.actuator_force[fingers].copy())

    world.mj = type("Recording", (), {"__getattr__": lambda self, n: getattr(mujoco, n),
                                      "mj_step": staticmethod(recording_step)})()
    q = move(q, [make_T(point_down, at + [0, 0, 0.14])])
    move(q, [make_T(point_down, np.array([0.25, 0.1, 0.2]))])
    assert world.held_by("ur5") == "pen"
    grip = gripper_physics(setup).force
    assert np.min(forces) > 0.9 * grip, np.min(forces, axis=0)


@pytest.mark.parametrize("noslip", [True, False])
def test_a_pen_held_still_in_the_pads_does_not_creep_out(noslip, monkeypatch):
    """The pen task's generated pen (14 cm, lying across the fingers) gripped 1.5 mm over its axis,
    lifted and held still for 2 s: with the no-slip pass it stays put in the fingers (under 0.1 mm),
    far inside the friction cone. Without it MuJoCo's soft contacts let it creep along the pads (0.55 mm
    here; pen validation trials 5 and 6 slid 6 mm so while the wrist turned, and dropped the pen): the
    check can fail."""
    from demo2robot.physics import scene as physics_scene
    from demo2robot.simulation.scene import build_object
    from demo2robot.simulation.tasks import ObjectSpec
    if not noslip:
        monkeypatch.setattr(physics_scene, "NOSLIP_ITERATIONS", 0)
    o = build_object(ObjectSpec("pen", "pen", 1, 0.14, yaw_deg=90.0))  # along y
    T = np.eye(4)
    T[:2, 3] = BOX_XY
    pen = PhysicsObject("pen", "pen", o.vertices @ o.rest_pose[:3, :3].T, o.faces, T, o.labels, o.group_names)
    setup, world, arm, move = _arm_over(pen)
    grip = pen.vertices[o.labels == o.group_names.index("grip")] + [*BOX_XY, 0.0]
    across = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # TCP z down, closing along x
    at = np.array([grip[:, 0].mean(), grip[:, 1].mean(), grip[:, 2].max() / 2 + 0.0015])
    q = move(world.arm_q("ur5"), [make_T(across, at + [0, 0, 0.1])])
    q = move(q, interpolate(make_T(across, at + [0, 0, 0.1]), make_T(across, at), 6))
    arm.gripper(0.008, expect_object=True)
    move(q, interpolate(make_T(across, at), make_T(across, at + [0, 0, 0.1]), 6))
    a = world.layout.arms["ur5"]

    def pen_in_tcp():
        T_tcp = make_T(world.data.site_xmat[a.tcp_site].reshape(3, 3), world.data.site_xpos[a.tcp_site])
        return (np.linalg.inv(T_tcp) @ world.object_pose("pen"))[:3, 3]

    before = pen_in_tcp()
    arm.settle(world.arm_q("ur5"))
    world.step(world.seconds(2.0))
    crept = float(np.linalg.norm(pen_in_tcp() - before))
    assert world.held_by("ur5") == "pen"
    if noslip:
        assert crept < 0.0001, crept
    else:
        assert crept > 0.0003, crept  # what the no-slip pass is for


def test_pads_closing_off_square_on_a_pen_turn_it_square_as_the_planner_predicts():
    """A pen taken 15 degrees off square, 3 cm from its middle: the flat pads turn it about the
    approach until it lies along them (in MuJoCo as on a real jaw). grasping.squaring predicts that
    pose, which a `tool: held` poke aims with; the scanned pose put the pen's far end, 10 cm out,
    2.5 cm from where it was (the pen task's pokes missed by 1-3 cm)."""
    from dataclasses import replace

    from demo2robot.geometry.rigid import transform
    from demo2robot.grasping.antipodal import Grasp
    from demo2robot.grasping.squaring import squared_up

    r = 0.007
    tm = trimesh.creation.cylinder(radius=r, height=0.14, sections=32)
    for _ in range(4):  # vertices along the sides too, as a scan has them
        tm = tm.subdivide()
    tm.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # lying along y
    tm.apply_translation([0, 0, r])
    T0 = make_T(None, [BOX_XY[0], BOX_XY[1], 0.0])
    pen = PhysicsObject("pen", "pen", np.asarray(tm.vertices), np.asarray(tm.faces), T0,
                        np.zeros(len(tm.vertices), np.int64), ("all",))
    setup, world, arm, move = _arm_over(pen)
    off = np.radians(15.0)
    closing = np.array([np.cos(off), np.sin(off), 0.0])  # square would be along x
    R = np.column_stack([closing, np.cross([0, 0, -1.0], closing), [0, 0, -1.0]])
    at = np.array([BOX_XY[0], BOX_XY[1] + 0.03, r + 0.002])
    q = move(world.arm_q("ur5"), [make_T(R, at + [0, 0, 0.1])])
    move(q, interpolate(make_T(R, at + [0, 0, 0.1]), make_T(R, at), 6))
    start = world.object_pose("pen")
    arm.gripper(0.007, expect_object=True)
    after = world.object_pose("pen")
    half = r / np.cos(off)  # the closing line meets the pen's sides off square
    grasp = Grasp(make_T(R, at), 2 * half, np.array([at - half * closing, at + half * closing]),
                  np.array([[-1.0, 0, 0], [1.0, 0, 0]]), 0.05, 0.0, 0.0)
    predicted = squared_up(grasp, transform(start, pen.vertices)) @ start
    far_end = np.array([0.0, -0.07, r, 1.0])  # on the pen's axis, the end 10 cm from the fingers
    # the pads roll it about its own axis too (which moves nothing on the axis): compare the axes
    axis = {name: T[:3, 1] for name, T in (("start", start), ("after", after), ("predicted", predicted))}
    turned = np.degrees(np.arccos(abs(axis["start"] @ axis["after"])))
    assert 12.0 < turned < 18.0, turned  # the pads did turn it
    assert np.degrees(np.arccos(min(1.0, abs(axis["predicted"] @ axis["after"])))) < 2.0
    assert np.linalg.norm((predicted @ far_end - after @ far_end)[:3]) < 0.005
    assert np.linalg.norm((start @ far_end - after @ far_end)[:3]) > 0.02  # what the planner assumed before
    # a part as wide as it is long there (a box) is not turned: the same slant on a 5 cm box
    box = trimesh.creation.box(BOX)
    for _ in range(4):
        box = box.subdivide()
    box.apply_translation([BOX_XY[0], BOX_XY[1], BOX[2] / 2])
    centre = np.array([BOX_XY[0], BOX_XY[1], 0.03])
    slanted = replace(grasp, pose=make_T(R, centre), contacts=grasp.contacts - at + centre)
    assert np.allclose(squared_up(slanted, np.asarray(box.vertices)), np.eye(4))


def test_a_part_that_can_tear_off_counts_only_as_it_comes_away_from_the_body():
    """moved_part on a tearable part (the peel's stem): the box lifted whole by its lid moves the lid
    5 cm in the world but not away from the box (a peel grasp that missed the stem end swung the whole
    banana up in the A1's grip, and had counted); the lid torn off and lifted does count."""
    from dataclasses import replace

    from demo2robot.physics.scene import TearSpec, torn_name
    from demo2robot.physics.world import History
    box = _box()
    lid = Criterion.model_validate({"moved_part": {"object": "box", "part": "top", "by": 0.04}})

    def run(body_dz, lid_dz, tears=True, turn_deg=0.0):
        """Both bodies start at the box's pose; at the second sample each is lifted, and the whole box
        (lid welded on) turned `turn_deg` about x through the box's origin."""
        R = trimesh.transformations.rotation_matrix(np.radians(turn_deg), [1, 0, 0])[:3, :3]
        start = box.pose[:3, 3]
        h = History([box.name, torn_name(box.name)])
        for k, (R_k, dz) in enumerate(((np.eye(3), (0.0, 0.0)), (R, (body_dz, lid_dz)))):
            h.t.append(float(k))
            h.positions.append(np.array([start + [0, 0, dz[0]], start + [0, 0, dz[1]]]))
            h.rotations.append(np.array([R_k, R_k]))
        obj = replace(box, tear=TearSpec(("top",), 15.0)) if tears else box
        return evaluate([lid], h, [obj])[0]
    whole = run(0.05, 0.05)
    assert whole.ok is False and "0.0 cm from the body" in whole.detail
    assert run(0.05, 0.05, turn_deg=60.0).ok is False  # swung up whole in a grip: still on the body
    assert run(0.05, 0.05, tears=False, turn_deg=60.0).ok is True  # in the world the lid moved
    assert run(0.0, 0.05).ok is True  # torn off and lifted
    assert run(0.05, 0.05, tears=False).ok is True  # a part that cannot tear moves with its object


def test_a_welded_piece_holds_until_pulled_past_its_tear_force():
    """physics: tear welds a part on: pulled off with 8 N it stays within 3 mm of the body (2.3 mm
    measured; 9 mm with the weld's old 4 ms time constant), with 30 N it tears off (15 N set). The weld
    had MjSpec's default data, an anchor 1 m off the piece: here 8 N tore it at once, and in the peel
    the stem swung centimetres about that far anchor at a few newtons and never tore."""
    from dataclasses import replace

    from demo2robot.physics.scene import TearSpec, torn_name
    tm = trimesh.creation.box([0.08, 0.04, 0.04]).subdivide().subdivide()
    tm.apply_translation([0, 0, 0.02])
    v = np.asarray(tm.vertices)
    T = np.eye(4)
    T[:2, 3] = BOX_XY
    bar = PhysicsObject("bar", "bar", v, np.asarray(tm.faces), T, (v[:, 0] > 0.02).astype(np.int64),
                        ("body", "end"), tear=TearSpec(("end",), 15.0))
    model, data, layout = build_scene({}, {}, [bar], 0.0, convex_parts)
    world = World(model, data, layout, [bar])
    world.settle_objects(0.2)
    body, piece = (model.body(f"obj/{n}").id for n in ("bar", torn_name("bar")))

    def offset() -> np.ndarray:  # the piece in the body's frame
        return (data.xpos[piece] - data.xpos[body]) @ data.xmat[body].reshape(3, 3)
    start = offset()
    data.xfrc_applied[piece, 0], data.xfrc_applied[body, 0] = 8.0, -8.0  # pulled apart along the bar
    world.step(world.seconds(0.3))
    assert world.history.tears == [] and np.linalg.norm(offset() - start) < 0.003
    data.xfrc_applied[piece, 0], data.xfrc_applied[body, 0] = 30.0, -30.0
    world.step(world.seconds(0.3))
    assert [t[1] for t in world.history.tears] == ["bar"]
    assert np.linalg.norm(offset() - start) > 0.05


def test_criteria_name_problems_are_found_before_any_run():
    box = _box()
    bad = [Criterion.model_validate({"lifted": {"object": "bottle", "by": 0.05}}),
           Criterion.model_validate({"moved_part": {"object": "box", "part": "lid", "by": 0.02}}),
           Criterion.model_validate({"touched_part": {"object": "box", "part": "top", "arm": "a2", "during": "x"}})]
    from types import SimpleNamespace

    from demo2robot.recipes.success import PhysicsOptions
    recipe = SimpleNamespace(success=bad, physics=PhysicsOptions(), steps=[SimpleNamespace(arm="ur5")])
    problems = name_problems(recipe, [box])
    assert "no object 'bottle'" in problems[0] and "it has box" in problems[0]
    assert "no part 'lid'" in problems[1] and "bottom, top" in problems[1]
    assert "no arm 'a2'" in problems[2]
    recipe.success = []
    recipe.physics = PhysicsOptions.model_validate({"tear": [{"object": "box", "parts": ["lid"]}]})
    assert "physics.tear[0]: box has no part 'lid'" in name_problems(recipe, [box])[0]


def test_a_criterion_is_exactly_one_kind():
    from pydantic import ValidationError
    with pytest.raises(ValidationError, match="exactly one of"):
        Criterion.model_validate({"lifted": {"object": "a"}, "placed": {"object": "a"}})
    with pytest.raises(ValidationError, match="either tool"):
        Criterion.model_validate({"touched_part": {"object": "a", "part": "b", "during": "s"}})


def _recipe_with(tmp_path: Path, success: str) -> Path:
    """The peel recipe with absolute input paths and another success block."""
    text = (ROOT / "recipes" / "peel_banana.yaml").read_text().replace("../", f"{ROOT}/")
    text = text[:text.index("success:")] + "success:\n" + success
    path = tmp_path / "peel.yaml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("entry, needles", [
    ("  - lifted: {object: bottle, by: 0.05}\n", ["success[0] (lifted): no object 'bottle'", "it has banana"]),
    ("  - moved_part: {object: banana, part: peel, by: 0.04}\n", ["no part 'peel'", "stem_end"]),
    ("  - held_by: {arm: a2, object: banana, through: [peel]}\n", ["arm 'a2' runs no step", "a1, ur5"]),
    ("  - held_by: {arm: a1, object: banana, through: [pull]}\n", ["no step named 'pull'"]),
])
def test_a_success_block_naming_what_the_run_lacks_is_a_one_line_error(tmp_path, entry, needles):
    from helpers import assert_one_line_error, run_cli
    proc = run_cli("execute", _recipe_with(tmp_path, entry), "--sim", "physics", "--log", tmp_path / "x.mcap")
    assert_one_line_error(proc, *needles)
    assert "progress" not in proc.stderr  # refused before the demo was processed
    assert not (tmp_path / "x.mcap").exists()


def test_a_synthetic_target_lies_as_physics_leaves_it():
    """A banana placed on its curve rolls onto its side when let go; the target scenes lay it there."""
    from demo2robot.simulation.scene import build_object
    from demo2robot.simulation.tasks import TASKS
    spec = TASKS["peel_banana"].target_objects[0]
    turned = {}
    for settle in (False, True):
        o = build_object(spec, settle=settle)
        obj = PhysicsObject("banana", "banana", o.vertices, o.faces, o.rest_pose)
        model, data, layout = build_scene({}, {}, [obj], 0.0, convex_parts)
        world = World(model, data, layout, [obj])
        R0 = world.object_pose("banana")[:3, :3]
        world.step(world.seconds(1.0))
        R = world.object_pose("banana")[:3, :3]
        turned[settle] = rotation_angle_deg(R0.T @ R)
    assert turned[False] > 20 and turned[True] < 1, turned


@pytest.mark.parametrize("category, indices, extent, base_width", [
    ("kettle", (0, 1, 3), 0.2, 0.08),  # each rolled over before the cut (80-86 degrees)
    ("ornament", (1, 5, 6), 0.09, 0.025),  # 1-5: 103-119 degrees before, the loop at the table; 6: a sphere
])
def test_an_object_let_go_on_the_table_stands_on_its_base(category, indices, extent, base_width):
    """Tubes end in round caps: 8 of 12 kettles rolled onto their side (the carrot task's handle was
    on the kettle's flank), and so did the baubles (their loop at the table, where no gripper takes
    it). Their bottoms are cut flat now."""
    from demo2robot.physics.settle import rest_transform
    from demo2robot.simulation.scene import build_object
    from demo2robot.simulation.tasks import ObjectSpec
    for index in indices:
        o = build_object(ObjectSpec(category, category, index, extent))
        T = rest_transform(o.vertices, o.faces)
        tilt = np.degrees(np.arccos(np.clip(T[2, 2], -1.0, 1.0)))
        assert tilt < 2.0, (index, tilt)
        bottom = o.vertices[:, 2] < 1e-3
        assert np.ptp(o.vertices[bottom, 0]) > base_width  # a base, not a point of a ball
        assert (o.labels[bottom] == o.group_names.index("bottom")).all()  # the cut face is the bottom


def test_the_task_bench_puts_a_plan_failure_on_a_keypoint_off_its_part_first():
    """No grasp on the kettle's bottom is the matcher's failure when the keypoint should be on the handle."""
    from demo2robot.evaluation.tasks_bench import _first_miss
    from demo2robot.io.recording import read_ground_truth
    target = ROOT / "recordings" / "pull_out_carrot_target.mcap"
    gt = read_ground_truth(target)
    kettle, T = gt.objects["kettle"], gt.object_poses["kettle"][0][1]

    def on(group: str) -> list[float]:
        v = kettle.vertices[kettle.labels == kettle.group_names.index(group)][0]
        return (T[:3, :3] @ v + T[:3, 3]).tolist()
    assert _first_miss("pull_out_carrot", target, [{"step": "water", "contact": 0, "position": on("handle_upper")}]) is None
    cause, detail = _first_miss("pull_out_carrot", target, [{"step": "water", "contact": 0, "position": on("bottom")}])
    assert cause == "matching" and "kettle/bottom, wanted kettle/handle_upper" in detail
