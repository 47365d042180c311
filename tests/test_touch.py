"""Where an open-loop poke stops: the held tool's first touch along its approach (robot/touch.py)."""

import numpy as np
import trimesh

from demo2robot.geometry.mesh import Mesh
from demo2robot.geometry.rigid import make_T, transform
from demo2robot.recipes.executor import touching, tool_pose
from demo2robot.robot.touch import Touch, travel_to_touch

DOWN = np.array([0.0, 0.0, -1.0])


def _mesh(tm) -> Mesh:
    return Mesh(np.asarray(tm.vertices, float), np.asarray(tm.faces, np.int64))


def _plate(half: float, z: float) -> Mesh:
    """A square plate (two triangles, vertices only at its corners) at height z."""
    v = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return Mesh(v, np.array([[0, 1, 2], [0, 2, 3]]))


def test_a_wide_tool_stops_on_the_top_before_its_tip_reaches_a_keypoint_on_the_side():
    box = trimesh.creation.box([0.04, 0.04, 0.02])
    box.apply_translation([0.0, 0.0, 0.01])  # top at 2 cm
    # a 16 mm plate 5 cm up, its centre over the box's edge: the keypoint on the side is 1.2 cm down
    plate = Mesh(_plate(0.008, 0.05).vertices + [0.02, 0.0, 0.0], _plate(0.008, 0.05).faces)
    travel = travel_to_touch(plate, _mesh(box), DOWN, limit=0.05 - 0.008)
    assert abs(travel - 0.03) < 1e-5, travel  # stopped at the top (2 cm), not at the side's keypoint
    # nothing in the way: the whole travel
    assert travel_to_touch(plate, _mesh(box), np.array([0.0, 0.0, 1.0]), limit=0.01) == 0.01


def test_a_spike_under_the_middle_of_a_coarse_plate_is_found_from_the_spike():
    """The plate has vertices only at its corners: rays from them pass a thin spike under its middle;
    the spike's own vertices, cast back at the plate, find it."""
    spike = trimesh.creation.cone(radius=0.001, height=0.03)  # tip at 3 cm
    plate = _plate(0.02, 0.05)
    forward_only = min(np.inf, *[travel_to_touch(Mesh(plate.vertices[[k]], np.zeros((0, 3), np.int64)),
                                                 _mesh(spike), DOWN, 1.0) for k in range(4)])
    assert forward_only == 1.0  # the corners alone miss it
    assert abs(travel_to_touch(plate, _mesh(spike), DOWN, limit=0.1) - 0.02) < 1e-5


R_PEN = 0.008


def _lying_pen():
    """A pen 16 mm across lying along x on the table, and a keypoint 60 degrees down its side from the top."""
    lying = trimesh.creation.cylinder(radius=R_PEN, height=0.14, sections=48)
    lying.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # along x
    lying.apply_translation([0.4, 0.0, R_PEN])
    a = np.radians(60.0)
    return lying, np.array([0.4, R_PEN * np.sin(a), R_PEN + R_PEN * np.cos(a)])


def _held_pen() -> Mesh:
    """In the TCP frame: a pen 10 cm long along the TCP's y (held across), its end a disc at y = 10 cm."""
    tool_tm = trimesh.creation.cylinder(radius=R_PEN, height=0.10, sections=24)
    tool_tm.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    tool_tm.apply_translation([0.0, 0.05, 0.0])
    return _mesh(tool_tm)


def test_a_poke_with_a_held_disc_stops_where_its_rim_meets_a_lying_pen():
    """A held pen's flat end (16 mm across) poked down at a keypoint on the side of a lying pen, 4 mm
    under its top: the pose with the tip on the keypoint would push the disc 4 mm into the pen; the
    touching pose stops the tool on the top, and a thin tool keeps the pose that puts its tip on the
    keypoint."""
    lying, keypoint = _lying_pen()
    target, tool = _mesh(lying), _held_pen()
    tip = np.array([0.0, 0.10, 0.0])  # the end's centre
    T_goal = tool_pose(keypoint, DOWN, tip, 0.0)
    T = touching(T_goal, Touch(tool, target), DOWN, travel=0.05)
    lift = T[2, 3] - T_goal[2, 3]
    # the disc's face comes down on the pen's top (it reaches past the axis)
    assert abs(lift - (2 * R_PEN - keypoint[2])) < 0.0005, lift
    np.testing.assert_allclose(T[:3, :3], T_goal[:3, :3])
    assert np.allclose(T[:2, 3], T_goal[:2, 3])  # only along the approach
    # a needle (a thin spike as the tool) reaches the keypoint: the pose is unchanged
    needle_tm = trimesh.creation.cone(radius=0.0002, height=0.10)
    needle_tm.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, [1, 0, 0]))  # tip at +y
    needle = _mesh(needle_tm)
    T_goal = tool_pose(keypoint, DOWN, needle.vertices[np.argmax(needle.vertices[:, 1])], 0.0)
    lifted = touching(T_goal, Touch(needle, target), DOWN, travel=0.05)[2, 3] - T_goal[2, 3]
    assert abs(lifted) < 0.0005, lifted
    # with the tool at the touching pose nothing of it is inside the pen
    inside = trimesh.Trimesh(lying.vertices, lying.faces).contains(transform(T, tool.vertices))
    assert not inside.any()
    # a tool that would start inside the target (a pre-grasp shorter than the pen is high) is still
    # stopped on its top: the cast starts where the whole tool is above it
    T_short = touching(tool_pose(keypoint, DOWN, tip, 0.0), Touch(tool, target), DOWN, travel=0.002)
    np.testing.assert_allclose(T_short, T, atol=1e-6)


def test_a_planned_held_tool_poke_stops_on_the_target_it_is_given(monkeypatch):
    """_plan_step with a held tool: every roll's goal is the touching pose on the step's target (the
    object where earlier steps left it), not the tip-on-keypoint pose."""
    from types import SimpleNamespace

    from demo2robot.recipes import executor
    from demo2robot.recipes.schema import load_recipe
    from pathlib import Path
    tried = []

    def motion(step, setup, q0, T_goal, grasp, keypoint, t_index, start, via=None, branch=0, origins=None):
        tried.append(T_goal)
        return SimpleNamespace(trajectory=None, touch_from=0.0)

    monkeypatch.setattr(executor, "_motion", motion)
    monkeypatch.setattr(executor, "check_trajectory", lambda *a, **k: None)
    monkeypatch.setattr(executor, "check_arm_clearance", lambda *a, **k: None)
    monkeypatch.setattr(executor, "check_scene", lambda *a, **k: None)
    step = load_recipe(Path(__file__).resolve().parents[1] / "recipes" / "point_object_parts_with_pen.yaml").steps[1]
    assert step.action == "poke" and step.tool == "held"
    setup = SimpleNamespace(robot=None, limits=None, T_world_base=None, T_flange_tcp=None,
                            cal=SimpleNamespace(limits=SimpleNamespace(tcp_speed=0.25)))
    lying, keypoint = _lying_pen()
    tool = _held_pen()
    executor._plan_step(step, setup, None, _mesh(lying), keypoint, SimpleNamespace(table_z=0.0), None, 0, 0.0,
                        tool=tool)
    (T_goal,) = tried
    tip = tool.vertices[[np.argmax(np.linalg.norm(tool.vertices, axis=1))]]  # the plan's tip: the farthest point
    tip_at = transform(T_goal, tip)[0]
    np.testing.assert_allclose(tip_at[:2], keypoint[:2], atol=1e-9)  # over the keypoint
    assert tip_at[2] - keypoint[2] > 0.003, tip_at  # but stopped on the pen's top
    # the same poke on a target moved 2 cm down the table (where an earlier step left it) reaches
    # the keypoint: nothing is in the way there
    tried.clear()
    moved = Mesh(_mesh(lying).vertices + [0.0, -0.02 - 2 * R_PEN, 0.0], _mesh(lying).faces)
    executor._plan_step(step, setup, None, moved, keypoint, SimpleNamespace(table_z=0.0), None, 0, 0.0, tool=tool)
    np.testing.assert_allclose(transform(tried[0], tip)[0], keypoint, atol=1e-6)
