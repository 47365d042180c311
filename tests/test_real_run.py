"""A whole run on the real-arm path, every driver on its documented stand-in (tests/fakes): the
order (read state, confirm, enable, move to the start, steps), the operator answering no, an arm that
starts away from the plan's start, and faults in either arm. After an abort nothing more reaches any
arm but the stop, and `execute` exits with code 3 and one line naming arm, step, time and cause."""

import io
import sys
from types import SimpleNamespace
from pathlib import Path

import numpy as np
import pytest

from demo2robot.recipes.executor import GripperEvent, Plan, StepPlan, _arrival_time
from demo2robot.recipes.run import RunAborted, execute_plan, prepare_run
from demo2robot.recipes.schema import load_recipe
from demo2robot.robot.arms.a1 import A1Arm
from demo2robot.robot.arms.ur import URArm
from demo2robot.robot.calibration import load_calibration
from demo2robot.robot.grippers.robotiq import RobotiqURCap
from demo2robot.robot.planner import arm_setup, timed_chain
from fakes.a1_ros import FakeA1
from fakes.clock import FakeClock
from fakes.robotiq_urcap import FakeURCap
from fakes.ur_controller import FakeURController

ROOT = Path(__file__).resolve().parents[1]
RECIPE = ROOT / "recipes" / "peel_banana.yaml"


def synthetic_plan() -> Plan:
    """The peel recipe's two steps (A1 holds, UR5 grasps) as small joint moves near home, each with
    an open, a dwell and a close onto the object: what the drivers see is what a planned recipe gives."""
    rec = load_recipe(RECIPE)
    cal = load_calibration(rec.path(rec.calibration))
    setups = {n: arm_setup(n, cal) for n in ("a1", "ur5")}
    steps, start = [], 0.0
    for step in rec.steps:
        s = setups[step.arm]
        home = np.array(s.cal.home)
        via = home + np.array([0.15, 0.05, 0, 0, 0, 0])
        tr = timed_chain(s, [home, via, home], [0, 0], [step.name], dwell={1: 0.5})
        t_grasp = _arrival_time(tr, via)
        events = [GripperEvent(start, s.cal.gripper.max_opening), GripperEvent(start + t_grasp, 0.01, True)]
        steps.append(StepPlan(step, step.arm, np.zeros(3), 0, None, np.eye(4), tr, start, events))
        start += tr.duration + 1.0 / s.cal.rate_hz
    scene = SimpleNamespace(frame="world", objects=[], templates=[])  # what the run log reads of them
    return Plan(rec, scene, scene, setups, steps)


class Rig:
    """Both arms on their stand-ins with one virtual clock."""

    def __init__(self, plan: Plan, ur_offset=0.0, a1_offset=0.0, **faults):
        self.clock = FakeClock()
        ur, a1 = plan.arms["ur5"], plan.arms["a1"]
        self.ctrl = FakeURController(self.clock, np.array(ur.cal.home) + [ur_offset, 0, 0, 0, 0, 0])
        self.urcap = FakeURCap(object_at=faults.pop("robotiq_object_at", 200))
        self.a1 = FakeA1(self.clock, np.array(a1.cal.home) + [a1_offset, 0, 0, 0, 0, 0],
                         object_mm=faults.pop("a1_object_mm", 20.0), **faults)
        self.plan = plan

    def arms(self):
        ur, a1 = self.plan.arms["ur5"], self.plan.arms["a1"]
        cfg = ur.cal.gripper_driver.model_copy(update={"port": self.urcap.port})
        hand = RobotiqURCap("127.0.0.1", cfg)
        return {"a1": A1Arm("a1", "ros2", a1.cal, a1.limits, transport=self.a1, clock=self.clock),
                "ur5": URArm("ur5", "127.0.0.1", ur.cal, clients=self.ctrl.clients(), gripper=hand, clock=self.clock)}

    def servos(self):
        return [args for _, name, args in self.ctrl.sent if name == "servoJ"]


@pytest.fixture(scope="module")
def plan():
    return synthetic_plan()


def test_a_whole_run_in_order(plan):
    rig = Rig(plan, ur_offset=0.2)
    arms = rig.arms()
    start = prepare_run(plan, plan.recipe and load_calibration(plan.recipe.path(plan.recipe.calibration)), arms)
    assert start.problems == [] and set(start.moves) == {"ur5"}  # the A1 is at the start already
    assert rig.ctrl.scripts_started == 0 and rig.urcap.sets() == [] and rig.a1.targets == []  # nothing yet
    move = start.moves["ur5"]
    assert np.allclose(move.q[0], np.array(plan.arms["ur5"].cal.home) + [0.2, 0, 0, 0, 0, 0])
    reports = execute_plan(plan, arms, None, start)
    servos = rig.servos()
    assert len(servos) == len(move.t) + len(plan.steps[1].trajectory.t)
    assert np.allclose(servos[0], move.q[0]) and reports["a1"].samples == len(plan.steps[0].trajectory.t)
    # the Robotiq activated once, then opened and closed on the object; the A1's fingers in mm
    assert rig.urcap.sets()[0] == "SET ACT 1" and rig.urcap.obj == 2
    assert [round(mm) for _, mm in rig.a1.gripper_commands] == [60, 10]
    # the A1 moved first while the UR5 rested: its watchdog was kicked all along
    assert rig.ctrl.runtime == 2


def test_an_arm_too_far_from_the_start_is_refused_before_anything_moves(plan):
    rig = Rig(plan, a1_offset=-3.0)  # joint 1 outside its range: no checked move from there
    start = prepare_run(plan, load_calibration(plan.recipe.path(plan.recipe.calibration)), rig.arms())
    assert any(p.startswith("a1: is") and "refused" in p for p in start.problems)
    assert rig.ctrl.scripts_started == 0 and rig.urcap.sets() == [] and rig.a1.targets == []


@pytest.mark.parametrize("fault, needle", [
    ({"ur": {"at": {40: "safeguard"}}}, r"arm ur5, step 'peel', t = \d+\.\d+ s: .*safeguard stop"),
    ({"a1": {"stale_after": 0.5}}, r"arm a1, step 'hold_base', t = \d+\.\d+ s: /joint_states_host is stale"),
    ({"ur_resting": (0.4, 3, 2)}, r"arm ur5 \(resting while a1 ran step 'hold_base' at t = .*\): protective stop"),
    ({"robotiq_object_at": None}, r"arm ur5, step 'peel', t = \d+\.\d+ s: robotiq: missed grasp"),
])
def test_an_abort_stops_every_arm_and_nothing_follows(plan, fault, needle):
    a1_faults = fault.get("a1", {})
    rig = Rig(plan, robotiq_object_at=fault.get("robotiq_object_at", 200), **a1_faults)
    rig.ctrl.at.update(fault.get("ur", {}).get("at", {}))
    rig.ctrl.at_time = fault.get("ur_resting")
    arms = rig.arms()
    start = prepare_run(plan, load_calibration(plan.recipe.path(plan.recipe.calibration)), arms)
    with pytest.raises(RunAborted, match=needle):
        execute_plan(plan, arms, None, start)
    t_abort = rig.clock.now()
    n_sets, n_targets = len(rig.urcap.sets()), len(rig.a1.targets)
    # after the abort: the UR script was told to stop, nothing else reaches any arm or gripper
    tail = [name for t, name, _ in rig.ctrl.sent if t >= t_abort]
    assert "servoJ" not in tail and "stopScript" in tail
    for a in arms.values():
        a.keepalive()  # a stopped arm ignores later calls: no command
    assert len(rig.urcap.sets()) == n_sets and len(rig.a1.targets) == n_targets
    assert all(t < t_abort + 1e-9 for t, *_ in rig.a1.targets)


def _cli(monkeypatch, plan, rig, answer, log):
    """`demo2robot execute` in this process, with the planning replaced by the synthetic plan and the
    drivers on their stand-ins; returns (exit code, stderr)."""
    import demo2robot.recipes.executor as executor
    import demo2robot.robot.arms.connect as connect
    from demo2robot import cli
    arms = rig.arms()
    monkeypatch.setattr(executor, "plan_recipe", lambda rec, cal, progress=None, demo=None: plan)
    monkeypatch.setattr(connect, "connect_arm", lambda name, setup, address, dry_run: arms[name])
    monkeypatch.setattr(sys, "stdin", io.StringIO(answer))
    monkeypatch.setattr(sys, "argv", ["demo2robot", "execute", str(RECIPE), "--arm", "ur5=127.0.0.1", "--arm", "a1=ros2",
                                      "--log", str(log)])
    err = io.StringIO()
    # a Console of its own: patching cli.err's `file` property would leave the capture stream of this
    # test in it afterwards (undo sets back what the getter returned, sys.stderr of the moment)
    from rich.console import Console
    monkeypatch.setattr(cli, "err", Console(file=err, soft_wrap=True))
    with pytest.raises(SystemExit) as info:
        cli.main()
    return info.value.code, err.getvalue()


def test_the_operator_answering_no_moves_nothing(plan, monkeypatch, tmp_path):
    rig = Rig(plan, ur_offset=0.2)
    code, err = _cli(monkeypatch, plan, rig, "n\n", tmp_path / "run.mcap")
    assert code == 2 and "not confirmed: nothing moved" in err
    assert "ur5:" in err and "PolyScope" in err and "to the start" in err  # what was read, before asking
    assert rig.ctrl.scripts_started == 0 and rig.ctrl.sent == []
    assert rig.urcap.sets() == [] and rig.a1.targets == [] and rig.a1.gripper_commands == []


def test_a_fault_exits_3_with_one_line(plan, monkeypatch, tmp_path):
    rig = Rig(plan)
    rig.ctrl.at[30] = "protective"
    code, err = _cli(monkeypatch, plan, rig, "y\n", tmp_path / "run.mcap")
    lines = [x for x in err.splitlines() if x.startswith("demo2robot: aborted")]
    assert code == 3 and len(lines) == 1 and "arm ur5, step 'peel'" in lines[0] and "protective stop" in lines[0]
    assert "Traceback" not in err


def test_a_camera_frame_scan_reaches_the_world_only_through_the_extrinsic():
    """No /tf: the scan is in camera_0. The executor moves it into the world with camera_to_base (a
    fixed camera) or camera_to_flange and the first recorded flange pose (a wrist camera), or refuses."""
    from demo2robot.errors import InputError
    from demo2robot.geometry.mesh import Mesh
    from demo2robot.geometry.rigid import make_T
    from demo2robot.perception.scan import Scan
    from demo2robot.recipes.frames import scan_in_world
    from demo2robot.robot.calibration import Pose
    from scipy.spatial.transform import Rotation

    cal = load_calibration(ROOT / "calib" / "dual_arm.yaml")
    T_world_cam = make_T(Rotation.from_euler("xyz", [160, 10, 30], degrees=True).as_matrix(), [0.1, -0.3, 0.7])
    point_world = np.array([0.05, 0.02, 0.03])
    point_cam = np.linalg.solve(T_world_cam, np.append(point_world, 1.0))[:3]
    mesh = Mesh(point_cam[None] + np.zeros((3, 3)), np.array([[0, 1, 2]]))
    scan = Scan("target.mcap", "camera_0", [mesh], [np.eye(4)], point_cam)
    with pytest.raises(InputError, match="target.mcap: is in frame 'camera_0'.*camera_to_base"):
        scan_in_world(scan, cal, None)
    ur = cal.arms["ur5"]
    ur.camera_to_base = Pose.of(np.linalg.inv(ur.base_pose.matrix()) @ T_world_cam)
    moved = scan_in_world(scan, cal, None)
    assert moved.frame == "world" and np.allclose(moved.target.vertices[0], point_world, atol=1e-9)
    ur.camera_to_base = None
    T_base_flange = make_T(Rotation.from_euler("z", 40, degrees=True).as_matrix(), [0.3, 0.1, 0.4])
    ur.camera_to_flange = Pose.of(np.linalg.inv(T_base_flange) @ np.linalg.inv(ur.base_pose.matrix()) @ T_world_cam)
    assert np.allclose(scan_in_world(scan, cal, T_base_flange).target.vertices[0], point_world, atol=1e-9)
    with pytest.raises(InputError, match="frame 'map'"):
        scan_in_world(Scan("t.mcap", "map", [mesh], [np.eye(4)], point_cam), cal, T_base_flange)
