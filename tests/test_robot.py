"""Kinematics, trajectories, safety checks and the simulated arm (the real drivers: test_ur_driver.py,
test_a1_driver.py, test_gripper.py, test_real_run.py)."""

import numpy as np
import pytest

from demo2robot.errors import InputError
from demo2robot.robot.arms.base import ArmAborted
from demo2robot.robot.arms.sim import SimArm
from demo2robot.robot.calibration import load_calibration, save_calibration
from demo2robot.robot.kinematics import load_robot, solve_ik
from demo2robot.robot.safety import PlanRejected, Workspace, check_trajectory
from demo2robot.robot.trajectory import JointTrajectory, MotionLimits, chain

CALIB = __import__("pathlib").Path(__file__).resolve().parents[1] / "calib" / "dual_arm.yaml"


def limits_for(robot, scale=0.5):
    return MotionLimits(robot.lower, robot.upper, robot.velocity * scale, np.full(6, 2.0), np.full(6, 15.0))


def test_ur5_base_frame_is_base_link_turned_by_pi():
    robot = load_robot("ur5")
    q = np.zeros(6)
    T = robot.fk(q)
    # at zero the UR5's arm stretches along base_link's +x, i.e. along the controller base's -x
    assert T[0, 3] < -0.8 and abs(T[1, 3] + 0.19) < 0.01


@pytest.mark.parametrize("name", ["ur5", "a1"])
def test_ik_round_trip_and_nearest_solution(name):
    robot = load_robot(name)
    rng = np.random.default_rng(3)
    home = np.array(robot.spec.home)
    for _ in range(4):
        q_true = np.clip(home + rng.uniform(-0.4, 0.4, 6), robot.lower, robot.upper)
        if robot.collision(q_true):
            continue
        target = robot.fk(q_true)
        res = solve_ik(robot, target, q_true + 0.05)
        assert res.ok, res.reason
        np.testing.assert_allclose(robot.fk(res.q)[:3, 3], target[:3, 3], atol=2e-3)
        assert np.abs(res.q - q_true).max() < 0.3  # the branch next to the current configuration


def test_ik_reports_unreachable_and_table_collisions():
    robot = load_robot("ur5")
    far = np.eye(4)
    far[:3, 3] = [2.0, 0, 0.3]
    res = solve_ik(robot, far, np.array(robot.spec.home))
    assert not res.ok and "out of reach" in res.reason
    below = robot.fk(np.array(robot.spec.home))
    below[2, 3] = -0.2  # the flange 20 cm under the table top
    res = solve_ik(robot, below, np.array(robot.spec.home))
    assert not res.ok and "table" in res.reason


def test_ruckig_chain_respects_limits_on_the_controller_clock():
    robot = load_robot("ur5")
    lim = limits_for(robot)
    home = np.array(robot.spec.home)
    wps = [home, home + [0.5, -0.3, 0.2, 0.1, 0.0, 0.4], home + [0.2, 0.1, -0.1, 0.0, 0.3, 0.0]]
    traj = chain("ur5", wps, [0, 1], ["a", "b"], lim, 125.0, dwell={1: 0.5})
    assert np.allclose(np.diff(traj.t), 1 / 125.0, atol=1e-9) or np.diff(traj.t)[-1] <= 1 / 125.0
    assert np.allclose(traj.q[0], wps[0]) and np.allclose(traj.q[-1], wps[-1], atol=1e-9)
    assert (np.abs(traj.qd) <= lim.velocity + 1e-9).all() and (np.abs(traj.qdd) <= lim.acceleration + 1e-9).all()
    jerk = np.diff(traj.qdd, axis=0) * 125.0
    assert (np.abs(jerk) <= lim.jerk * 1.05).all()
    rest = np.flatnonzero(np.all(np.abs(traj.q - wps[1]) < 1e-12, axis=1))
    assert len(rest) >= 0.5 * 125 - 1  # the dwell
    assert set(traj.step) == {0, 1}


def test_safety_names_step_joint_and_value():
    robot = load_robot("ur5")
    lim = limits_for(robot)
    home = np.array(robot.spec.home)
    traj = chain("ur5", [home, home + [2.0, 0, 0, 0, 0, 0]], [0], ["turn"], lim, 125.0)  # reaches full speed
    T = np.eye(4)
    ok_space = Workspace(np.full(3, -2.0), np.full(3, 2.0), -0.01)
    check_trajectory(traj, robot, lim, T, ok_space)  # passes
    fast = MotionLimits(lim.lower, lim.upper, lim.velocity * 0.5, lim.acceleration, lim.jerk)
    with pytest.raises(PlanRejected, match=r"step 'turn'.*shoulder_pan_joint velocity"):
        check_trajectory(traj, robot, fast, T, ok_space)
    with pytest.raises(PlanRejected, match="leaves the workspace box"):
        check_trajectory(traj, robot, lim, T, Workspace(np.full(3, -0.1), np.full(3, 0.1), -0.01))
    with pytest.raises(PlanRejected, match="relative to the table top"):
        check_trajectory(traj, robot, lim, T, Workspace(np.full(3, -2.0), np.full(3, 2.0), 0.5))
    narrow = MotionLimits(lim.lower, np.where(np.arange(6) == 0, home[0] + 0.1, lim.upper), lim.velocity,
                          lim.acceleration, lim.jerk)
    with pytest.raises(PlanRejected, match="shoulder_pan_joint position"):
        check_trajectory(traj, robot, narrow, T, ok_space)


def test_sim_arm_integrates_and_refuses_jumps():
    robot = load_robot("a1")
    lim = limits_for(robot, 0.3)
    home = np.array(robot.spec.home)
    traj = chain("a1", [home, home + 0.2], [0], ["m"], lim, 200.0)
    arm = SimArm("a1", 200.0, lim, home, 0.06)
    with pytest.raises(ArmAborted, match="before enable"):
        arm.stream(traj, 0)
    arm.enable()
    sent = arm.stream(traj, 1_000_000_000)
    assert len(sent) == len(traj.t) and np.allclose(arm.joint_positions(), home + 0.2)
    assert sent[1].t_ns - sent[0].t_ns == 5_000_000
    with pytest.raises(ArmAborted, match="rad/s"):
        jumpy = SimArm("a1", 200.0, lim, home, 0.06)
        jumpy.enable()
        jumpy.stream(JointTrajectory.hold("a1", 200.0, home + 0.5, 0.1, 0, ["x"]), 0)


def test_calibration_round_trip_and_unknown_keys(tmp_path):
    cal = load_calibration(CALIB)
    assert set(cal.arms) == {"ur5", "a1"} and cal.arms["ur5"].rate_hz in (125, 500)
    out = save_calibration(cal, tmp_path / "c.yaml")
    assert load_calibration(out) == cal
    bad = tmp_path / "bad.yaml"
    bad.write_text(CALIB.read_text().replace("table_z: 0.0", "table_z: 0.0\ntable_colour: red"))
    with pytest.raises(InputError, match="table_colour"):
        load_calibration(bad)


def test_chain_drives_through_the_points_of_a_line():
    robot = load_robot("ur5")
    lim = limits_for(robot)
    home = np.array(robot.spec.home)
    line = [home + s * np.array([0.3, -0.2, 0.2, 0.0, 0.1, 0.0]) for s in np.linspace(0, 1, 7)]
    stop = chain("ur5", line, [0] * 6, ["l"], lim, 125.0)
    flow = chain("ur5", line, [0] * 6, ["l"], lim, 125.0, through=set(range(1, 6)))
    assert flow.duration < 0.6 * stop.duration
    assert np.allclose(flow.q[-1], line[-1], atol=1e-9) and np.abs(flow.qd[-1]).max() < 1e-9  # rests at the end
    for q in line[1:-1]:  # passes each inner point moving, where the rest-to-rest chain stops
        k = np.argmin(np.abs(flow.q - q).max(axis=1))
        assert np.abs(flow.q[k] - q).max() < 5e-3 and np.abs(flow.qd[k]).max() > 0.1 * lim.velocity.max()
    assert (np.abs(flow.qd) <= lim.velocity + 1e-9).all() and (np.abs(flow.qdd) <= lim.acceleration + 1e-9).all()
    assert (np.abs(np.diff(flow.qdd, axis=0) * 125.0) <= lim.jerk * 1.05).all()
    # a dwell point is never passed at speed
    held = chain("ur5", line, [0] * 6, ["l"], lim, 125.0, dwell={3: 0.2}, through=set(range(1, 6)))
    assert len(np.flatnonzero(np.all(np.abs(held.q - line[3]) < 1e-12, axis=1))) >= 0.2 * 125 - 1


def test_arm_clearance_refuses_a_sweep_into_the_resting_arm():
    """Steps run one after the other: the moving arm's links and gripper must keep 1 cm from the
    arms that stand still. The A1 is put where the UR5's pan sweeps its gripper through."""
    from dataclasses import replace

    from demo2robot.robot.clearance import arm_shapes, check_arm_clearance
    from demo2robot.robot.planner import arm_setup
    cal = load_calibration(CALIB)
    ur5, a1 = arm_setup("ur5", cal), arm_setup("a1", cal)
    home = np.array(ur5.cal.home)
    names = [n for n, _, _ in arm_shapes(ur5, home)]
    assert "ur5 gripper" in names and len(names) > 3
    traj = chain("ur5", [home, home + [1.0, 0, 0, 0, 0, 0]], [0], ["pan"], ur5.limits, 125.0)
    q_a1 = np.array(a1.cal.home)
    check_arm_clearance(traj, ur5, [(a1, q_a1)])  # as calibrated: far apart
    # the A1's base where the UR5's tool passes halfway through the pan
    mid = ur5.tcp_in_world(traj.q[len(traj.q) // 2])
    T_base = a1.T_world_base.copy()
    T_base[:2, 3] = mid[:2, 3]
    T_base[2, 3] = mid[2, 3] - 0.1
    in_the_way = replace(a1, T_world_base=T_base)
    with pytest.raises(PlanRejected, match=r"step 'pan'.*comes within 10 mm of arm a1"):
        check_arm_clearance(traj, ur5, [(in_the_way, q_a1)])


def test_scanned_objects_are_obstacles_on_every_sample():
    """A box where the UR5's gripper passes for a few samples of a pan: refused as an obstacle, allowed
    as the step's own target (only the gripper and the wrist touch it), refused again when the box
    sits where the forearm passes, target or not."""
    import trimesh

    from demo2robot.geometry.mesh import Mesh
    from demo2robot.robot.obstacles import check_scene, scene_obstacles
    from demo2robot.robot.planner import arm_setup
    cal = load_calibration(CALIB)
    ur5 = arm_setup("ur5", cal)
    home = np.array(ur5.cal.home)
    traj = chain("ur5", [home, home + [1.0, 0, 0, 0, 0, 0]], [0], ["pan"], ur5.limits, 125.0)

    def box_at(p, size=0.03):
        b = trimesh.creation.box([size] * 3)
        return Mesh(np.asarray(b.vertices) + p, np.asarray(b.faces))

    k = len(traj.q) // 2
    tip = ur5.tcp_in_world(traj.q[k])[:3, 3]
    far = box_at(np.array([0.0, 0.3, 0.02]))
    check_scene(traj, ur5, scene_obstacles([far]), None)
    with pytest.raises(PlanRejected, match=r"step 'pan'.*ur5 gripper comes within 5 mm of scanned object 1"):
        check_scene(traj, ur5, scene_obstacles([far, box_at(tip)]), None)
    check_scene(traj, ur5, scene_obstacles([far, box_at(tip)]), 1)  # the target: the gripper may touch it
    # but not on the way to the pre-grasp: a move that sweeps the gripper through it is refused
    with pytest.raises(PlanRejected, match=r"gripper comes within 5 mm of scanned object 1 \(the target, before the pre-grasp\)"):
        check_scene(traj, ur5, scene_obstacles([far, box_at(tip)]), 1, touch_from=traj.t[k] + 0.1)
    pin = ur5.robot.pin
    pin.framesForwardKinematics(ur5.robot.model, ur5.robot.data, traj.q[k])
    forearm = ur5.T_world_base @ np.linalg.inv(ur5.robot._base_pose()) @ ur5.robot.data.oMi[3].homogeneous
    with pytest.raises(PlanRejected, match="forearm.*only the gripper may touch it"):
        check_scene(traj, ur5, scene_obstacles([box_at(forearm[:3, 3], 0.02)]), 0)


def test_the_gripper_may_not_fold_into_its_own_arm():
    """The URDF ends at the flange, so its own pair filter cannot see the gripper: a folded wrist that
    passes robot.collision() still puts the gripper box into the forearm."""
    from demo2robot.robot.obstacles import check_scene
    from demo2robot.robot.planner import arm_setup
    ur5 = arm_setup("ur5", load_calibration(CALIB))
    folded = np.array([1.571, -1.9, -2.496, 2.062, 1.78, 0.0])
    assert ur5.robot.collision(folded) is None
    with pytest.raises(PlanRejected, match="ur5 gripper comes within 5 mm of its own forearm"):
        check_scene(JointTrajectory.hold("ur5", 125.0, folded, 0.008, 0, ["fold"]), ur5, [], None)
    check_scene(JointTrajectory.hold("ur5", 125.0, np.array(ur5.cal.home), 0.008, 0, ["home"]), ur5, [], None)


def test_the_gripper_box_stays_above_the_table():
    from demo2robot.robot.obstacles import check_scene
    from demo2robot.robot.planner import arm_setup
    ur5 = arm_setup("ur5", load_calibration(CALIB))
    home = JointTrajectory.hold("ur5", 125.0, np.array(ur5.cal.home), 0.008, 0, ["home"])
    tip_z = ur5.tcp_in_world(home.q[0])[2, 3]
    check_scene(home, ur5, [], None, table_z=0.0)
    with pytest.raises(PlanRejected, match="ur5 gripper's fingers reach .* mm below the table top"):
        check_scene(home, ur5, [], None, table_z=tip_z)  # a table top at the fingertips' height


def test_tcp_speed_limit_retimes_only_the_runs_that_need_it():
    """A fast joint move and a short slow one, resting between them: the fast run is stretched until
    its TCP keeps under the limit, the slow one keeps its time-optimal timing; the stream stays on
    one clock and every check passes, TCP speed included."""
    from demo2robot.robot.planner import arm_setup, tcp_speeds, timed_chain
    from demo2robot.robot.safety import Workspace
    cal = load_calibration(CALIB)
    ur5 = arm_setup("ur5", cal)
    h = np.array(ur5.cal.home)
    far, near = h + [0.8, 0.2, 0, 0, 0, 0], h + [0.8, 0.2, 0.05, 0, 0, 0]
    traj = timed_chain(ur5, [h, far, near], [0, 0], ["m"])
    assert tcp_speeds(ur5, traj).max() <= ur5.cal.limits.tcp_speed
    assert np.allclose(np.diff(traj.t), 1 / ur5.cal.rate_hz)
    free = chain("ur5", [h, far], [0], ["m"], ur5.limits, 125.0)
    assert tcp_speeds(ur5, free).max() > ur5.cal.limits.tcp_speed  # the untimed move would be too fast
    short = chain("ur5", [far, near], [0], ["m"], ur5.limits, 125.0)
    k = int(np.flatnonzero(np.all(np.abs(traj.q - far) < 1e-12, axis=1))[-1])  # where the first run rests
    assert traj.duration - traj.t[k] == pytest.approx(short.duration, abs=2 / 125)
    ws = Workspace(np.array([-2.0, -2, -0.5]), np.array([2.0, 2, 2]), -0.5)
    check_trajectory(traj, ur5.robot, ur5.limits, ur5.T_world_base, ws, ur5.T_flange_tcp, tcp_speed=0.25)
    with pytest.raises(PlanRejected, match="TCP speed .* exceeds the limit 0.100 m/s"):
        check_trajectory(traj, ur5.robot, ur5.limits, ur5.T_world_base, ws, ur5.T_flange_tcp, tcp_speed=0.1)


def test_ik_offers_other_branches():
    robot = load_robot("ur5")
    target = robot.fk(np.array(robot.spec.home) + [0.3, -0.2, 0.3, 0.1, 0.2, 0.1])
    res = solve_ik(robot, target, np.array(robot.spec.home), seeds=12)
    assert res.ok and np.array_equal(res.branches[0], res.q) and len(res.branches) >= 2
    for q in res.branches:
        assert np.allclose(robot.fk(q)[:3, 3], target[:3, 3], atol=2e-3)
    dist = [np.linalg.norm(q - np.array(robot.spec.home)) for q in res.branches]
    assert dist == sorted(dist)


def test_a_carried_object_moves_with_the_gripper_and_stays_where_released():
    """SceneState: the object the fingers close on travels with the TCP (checked against the resting
    arms, except one holding the same object) and is an obstacle at its new place afterwards."""
    import trimesh

    from demo2robot.geometry.mesh import Mesh
    from demo2robot.robot.obstacles import SceneState, check_carried, scene_obstacles
    from demo2robot.robot.planner import arm_setup
    cal = load_calibration(CALIB)
    ur5, a1 = arm_setup("ur5", cal), arm_setup("a1", cal)
    home = np.array(ur5.cal.home)
    tip = ur5.tcp_in_world(home)[:3, 3]
    box = trimesh.creation.box([0.03] * 3)
    scene = SceneState(scene_obstacles([Mesh(np.asarray(box.vertices) + tip, np.asarray(box.faces))]))
    traj = chain("ur5", [home, home + [0.6, 0, 0, 0, 0, 0]], [0], ["carry"], ur5.limits, 125.0)
    carried = scene.carried("ur5", ur5, traj, 0, 0)
    assert len(carried) == 1
    # the A1 where the carried box passes halfway through the turn (its own links are far from it)
    mid = ur5.tcp_in_world(traj.q[len(traj.q) // 2])[:3, 3]
    q_a1 = np.array(a1.cal.home)
    T = a1.T_world_base.copy()
    T[:3, 3] += mid - a1.tcp_in_world(q_a1)[:3, 3]
    from dataclasses import replace
    in_the_way = replace(a1, T_world_base=T)
    with pytest.raises(PlanRejected, match="the carried scanned object 0 comes within 5 mm of arm a1"):
        check_carried(traj, ur5, carried, [(in_the_way, q_a1, None)])
    check_carried(traj, ur5, carried, [(in_the_way, q_a1, 0)])  # the A1 holds the same object: allowed
    scene.step_done("ur5", ur5, traj.q[-1], carried, released=True)
    moved = scene.obstacles[0]
    assert np.allclose(moved.centre, ur5.tcp_in_world(traj.q[-1])[:3, 3], atol=1e-6) and scene.held == {}
    assert scene.for_arm("ur5")[0] is moved
    scene.step_done("ur5", ur5, traj.q[-1], carried, released=False)
    assert scene.for_arm("ur5") == [None] and scene.for_arm("a1")[0] is not None  # held: it travels with ur5
    # squared up by the pads as they close (grasping/squaring.py: a world motion): kept for the held
    # object, and its pose in the arm's next step
    scene = SceneState(scene_obstacles([Mesh(np.asarray(box.vertices) + tip, np.asarray(box.faces))]))
    turn = np.eye(4)
    turn[:3, :3] = trimesh.transformations.rotation_matrix(np.radians(15.0), [0, 0, 1])[:3, :3]
    turn[:3, 3] = tip - turn[:3, :3] @ tip  # about the TCP
    first = scene.carried("ur5", ur5, traj, 0, 0)[0]
    T_tcp0 = ur5.tcp_in_world(traj.q[0])
    scanned = scene.obstacles[0].pose
    np.testing.assert_allclose(first.T_tcp_object, np.linalg.inv(T_tcp0) @ scanned, atol=1e-12)
    scene.step_done("ur5", ur5, traj.q[-1], [first], released=False, closing=turn)
    squared = scene.held["ur5"].T_tcp_object
    np.testing.assert_allclose(T_tcp0 @ squared, turn @ scanned, atol=1e-12)
    later = scene.carried("ur5", ur5, traj, None, 0)[0]
    np.testing.assert_allclose(later.T_tcp_object, squared)
