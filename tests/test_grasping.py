"""Antipodal grasps on shapes whose antipodal pairs are known."""

import numpy as np
import pytest
import trimesh

from demo2robot.geometry.mesh import Mesh
from demo2robot.grasping.antipodal import GraspConfig, sample_grasps
from demo2robot.grasping.friction import contact_wrenches, force_closure_quality, inside_cone
from demo2robot.grasping.gripper import GripperModel


def as_mesh(tm) -> Mesh:
    return Mesh(np.asarray(tm.vertices, float), np.asarray(tm.faces, np.int64))


def dense(tm, size=0.003):
    """Faces no larger than `size`: the collision cloud then covers every face."""
    return trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(tm.vertices, tm.faces, size))


@pytest.fixture(scope="module")
def box():
    """4 x 6 x 10 cm box standing on a table at z = 0."""
    tm = trimesh.creation.box(extents=(0.04, 0.06, 0.10))
    tm.apply_translation([0, 0, 0.05])
    return as_mesh(trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(tm.vertices, tm.faces, 0.01)))


@pytest.fixture(scope="module")
def cylinder():
    """Radius 2 cm, 12 cm tall, axis z, standing on the table."""
    tm = trimesh.creation.cylinder(radius=0.02, height=0.12, sections=48)
    tm.apply_translation([0, 0, 0.06])
    return as_mesh(trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(tm.vertices, tm.faces, 0.006)))  # small faces near any keypoint


def test_cone_membership_and_force_closure_of_an_antipodal_pair():
    n = np.array([1.0, 0.0, 0.0])
    assert inside_cone(n, n, 0.5) and inside_cone(n + [0, 0.4, 0], n, 0.5)
    assert not inside_cone(n + [0, 0.6, 0], n, 0.5) and not inside_cone(-n, n, 0.5)
    c = np.zeros(3)
    p1, p2 = np.array([-0.02, 0, 0]), np.array([0.02, 0, 0])
    opposed = np.vstack([contact_wrenches(p1, n, 0.5, 8, 0.005, c, 0.05), contact_wrenches(p2, -n, 0.5, 8, 0.005, c, 0.05)])
    assert force_closure_quality(opposed) > 0
    same_side = np.vstack([contact_wrenches(p1, n, 0.5, 8, 0.005, c, 0.05), contact_wrenches(p2, n, 0.5, 8, 0.005, c, 0.05)])
    assert force_closure_quality(same_side) <= 0


def test_box_grasps_close_across_the_narrow_faces(box):
    key = np.array([0.02, 0.0, 0.085])  # high on a +x face: 4 cm fingers reach it from above
    grasps = sample_grasps(box, key, GripperModel(), GraspConfig(approach=[0, 0, -1], table_height=0.0))
    assert grasps, "no grasp on a box face"
    best = grasps[0]
    assert abs(abs(best.pose[0, 0]) - 1) < 0.05  # closing axis along x
    assert best.width == pytest.approx(0.04, abs=0.003)
    assert best.quality > 0 and best.distance < 0.02
    R = best.pose[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) == pytest.approx(1.0)
    assert best.approach @ np.array([0, 0, -1.0]) > 0.9  # the preferred top-down approach was feasible
    # at mid-height the fingers are too short to reach from above without the palm hitting the top
    low = sample_grasps(box, np.array([0.02, 0.0, 0.05]), GripperModel(), GraspConfig(approach=[0, 0, -1], table_height=0.0))
    assert low and all(g.approach @ np.array([0, 0, -1.0]) < 0.9 for g in low)
    scores = [g.score for g in grasps]
    assert scores == sorted(scores)


def test_box_too_wide_for_the_gripper_has_no_grasp_across_it():
    tm = trimesh.creation.box(extents=(0.12, 0.12, 0.12))
    grasps = sample_grasps(as_mesh(tm), np.array([0.06, 0.0, 0.0]), GripperModel(max_opening=0.085), GraspConfig(radius=0.01))
    assert grasps == []


def test_cylinder_grasps_pass_through_the_axis(cylinder):
    key = np.array([0.02, 0.0, 0.08])
    grasps = sample_grasps(cylinder, key, GripperModel(), GraspConfig(approach=[-1, 0, 0], table_height=0.0))
    assert grasps
    for g in grasps[:5]:
        assert g.width == pytest.approx(0.04, abs=0.004)
        mid = g.pose[:3, 3]
        assert np.hypot(mid[0], mid[1]) < 0.004  # the contact line crosses the axis
        assert abs(g.pose[2, 0]) < 0.3  # closing roughly horizontal


def test_table_rules_out_approaches_from_below(cylinder):
    key = np.array([0.02, 0.0, 0.01])  # 1 cm above the table
    from_below = GraspConfig(approach=[0, 0, 1], table_height=0.0, approaches=1)
    assert sample_grasps(cylinder, key, GripperModel(), from_below) == []
    free = GraspConfig(approach=[0, 0, 1], approaches=1)  # no table: the same grasp is allowed
    assert sample_grasps(cylinder, key, GripperModel(), free)


def test_a_pinch_takes_a_bar_too_low_for_the_default_contact_depth():
    """A 7 mm high bar on the table: 5 mm of pad below the contacts would reach under the 3 mm margin."""
    from demo2robot.grasping.gripper import gripper_boxes

    tm = trimesh.creation.box(extents=(0.10, 0.01, 0.007))
    tm.apply_translation([0, 0, 0.0035])
    bar = as_mesh(trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(tm.vertices, tm.faces, 0.003)))
    key, gripper = np.array([0.03, 0.005, 0.005]), GripperModel()
    config = GraspConfig(approach=[0, 0, -1], table_height=0.003)
    assert sample_grasps(bar, key, gripper, config) == []
    pinch = sample_grasps(bar, key, gripper, config.model_copy(update={"contact_depth": 0.002}))
    assert pinch
    for g in pinch:
        assert g.ahead == pytest.approx(0.003)
        mid = g.contacts.mean(axis=0)
        np.testing.assert_allclose(g.pose[:3, 3] + g.ahead * g.approach, mid, atol=1e-9)  # the pose is the TCP's
        # the real fingers (the gripper's own tip_overshoot, placed at the TCP) stay above the margin
        corners = np.vstack([b.corners() for b in gripper_boxes(gripper, g.width + 2 * gripper.clearance)])
        assert (corners @ g.pose[:3, :3].T + g.pose[:3, 3])[:, 2].min() >= 0.003 - 1e-9


def test_a_pinch_is_only_for_what_lies_too_low_for_the_pads_usual_depth():
    """A lying 15 mm pen: a pinch (pads 2 mm past the contacts) taken high on its flank holds it above
    its widest line by the pads' ends, where the squeeze pushes it out (validation pen trial 2 slipped
    out so). A pinch is posed only where the usual 5 mm would put the fingertips under the table's
    margin, at any approach, so every pinch's pads reach past the pen's widest line (7.5 mm up)."""
    tm = trimesh.creation.cylinder(radius=0.0075, height=0.14, sections=32)
    tm.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))  # along x
    tm.apply_translation([0, 0, 0.0075])
    pen = as_mesh(dense(tm, 0.004))
    table = 0.003
    pinch = GraspConfig(approach=[0, 0, -1], table_height=table, contact_depth=0.002, contacts=48)
    grasps = sample_grasps(pen, np.array([0.0, 0.0065, 0.0115]), GripperModel(), pinch)  # 4 mm above the axis
    assert grasps, "the flank's lower contacts are within the 2 cm radius"
    for g in grasps:
        tips = g.contacts.mean(axis=0) + 0.002 * g.approach  # the pinch's fingertips on the contact line
        assert tips[2] <= 0.0075 - 0.001, g.contacts  # the pads reach past the widest line


def test_the_fingers_open_only_as_wide_as_is_free_beside_a_handle():
    """A 1 cm bar 1.7 cm beside a body as tall as it (a kettle's handle): closing across the bar toward
    the body, a fully open finger (85 mm) would land in the body, so the grasp's pre-shape is narrower
    and free; closing along the bar's other side, or with nothing beside it, the fingers open fully."""
    from demo2robot.grasping.gripper import gripper_boxes

    bar = trimesh.creation.box(extents=(0.01, 0.02, 0.14))
    bar.apply_translation([0, 0, 0.07])
    body = trimesh.creation.box(extents=(0.08, 0.08, 0.14))
    body.apply_translation([0.062, 0, 0.07])  # its face at x = 0.022
    kettle = as_mesh(trimesh.util.concatenate([dense(bar), dense(body)]))
    key, gripper = np.array([0.005, 0.0, 0.12]), GripperModel()
    config = GraspConfig(approach=[0, 0, -1], table_height=0.0, radius=0.015)
    grasps = sample_grasps(kettle, key, gripper, config)
    across = [g for g in grasps if abs(g.pose[0, 0]) > 0.95]  # closing along x, toward the body
    along = [g for g in grasps if abs(g.pose[1, 0]) > 0.95]
    assert across and along
    for g in across:  # 2 x 2 cm and 2 x 1 cm more are blocked too: the sampler's own clearance is left
        assert g.opening == pytest.approx(g.width + 2 * gripper.clearance)
    assert all(g.opening is None for g in along)
    for g in grasps:  # whatever the pre-shape, the fingers there stay out of the object
        local = (kettle.vertices - g.pose[:3, 3]) @ g.pose[:3, :3]
        opening = gripper.max_opening if g.opening is None else g.opening
        assert not any(b.contains(local).any() for b in gripper_boxes(gripper, opening))
    alone = sample_grasps(as_mesh(dense(bar)), key, gripper, config)
    assert alone and all(g.opening is None for g in alone)


def test_a_pre_shape_keeps_the_closing_stroke_clear_not_only_where_the_fingers_land():
    """The same bar with a 6 mm wall 2.6-3.2 cm beside it: a fully open finger (42.5 mm out) would land
    beyond the wall and then close through it, so the fingers open only to the 1 cm step (the 2 cm one
    would sweep the wall too)."""
    bar = trimesh.creation.box(extents=(0.01, 0.02, 0.14))
    bar.apply_translation([0, 0, 0.07])
    wall = trimesh.creation.box(extents=(0.006, 0.08, 0.14))
    wall.apply_translation([0.029, 0, 0.07])
    scene = as_mesh(trimesh.util.concatenate([dense(bar), dense(wall)]))
    config = GraspConfig(approach=[0, 0, -1], table_height=0.0, radius=0.015)
    grasps = sample_grasps(scene, np.array([0.005, 0.0, 0.12]), GripperModel(), config)
    across = [g for g in grasps if abs(g.pose[0, 0]) > 0.95]
    assert across and all(g.opening is not None and g.opening <= g.width + 0.02 + 1e-9 for g in across)
    level = [g for g in across if abs(g.pose[0, 0]) > 0.999]  # a tilted stroke may reach the wall sooner
    assert level and all(g.opening == pytest.approx(g.width + 0.02) for g in level)


def test_a_part_seen_only_from_above_is_grasped_on_the_surface_closed_down_to_the_table():
    """A 1 cm stem floating 3 mm over the table, scanned from above: only its top arch, whose rim
    normals lie 37 degrees above horizontal, outside the 27-degree friction cone (mu 0.5). No pair
    closes on the arch; on grasp_surface (walls hung from the rim to the table) the pads close
    across the stem at the rim, from above, the fingertips above the table."""
    from demo2robot.grasping.antipodal import grasp_surface

    r, lift = 0.005, 0.003
    tm = dense(trimesh.creation.cylinder(radius=r, height=0.04, sections=48), 0.002)
    tm.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))  # axis along y
    keep = tm.triangles_center[:, 2] > 0.6 * r  # the part a camera above sees
    arch = trimesh.Trimesh(tm.vertices, tm.faces[keep], process=False)
    arch.remove_unreferenced_vertices()
    arch.apply_translation([0, 0, lift + r])
    scan = as_mesh(arch)
    key, gripper = np.array([0.0, 0.0, lift + 2 * r]), GripperModel()
    config = GraspConfig(approach=[0, 0, -1], table_height=0.003, contacts=96)
    assert sample_grasps(scan, key, gripper, config) == []
    closed = grasp_surface(scan, 0.0, gripper.finger_depth)
    grasps = sample_grasps(closed, key, gripper, config)
    assert grasps
    g = grasps[0]
    assert abs(g.pose[:3, 0] @ [1, 0, 0]) > 0.95  # across the stem
    assert g.approach @ [0, 0, -1] > 0.95
    assert np.all(np.abs(np.abs(g.contacts[:, 0]) - 0.8 * r) < 0.001)  # on the arch's rim's line, both sides
    assert grasp_surface(scan, -0.05, gripper.finger_depth).n_faces == scan.n_faces  # a rim high above: left open
