"""The Galaxea A1 driver against a stand-in of the SDK's ROS 2 side (tests/fakes/a1_ros.py) and, for the
message types, against stand-in rclpy / sensor_msgs / signal_arm_msgs modules: the gripper message,
joint names, stale and faulted state, the first target's distance, deadline pacing across slices."""

import sys
import types
from pathlib import Path

import numpy as np
import pytest

from demo2robot.errors import InputError
from demo2robot.robot.arms.a1 import GRIPPER_TOPIC, TARGET_TOPIC, A1Arm, parse_address
from demo2robot.robot.arms.base import ArmAborted
from demo2robot.robot.calibration import load_calibration
from demo2robot.robot.planner import arm_setup
from demo2robot.robot.trajectory import chain
from fakes.a1_ros import FakeA1
from fakes.clock import FakeClock

CALIB = Path(__file__).resolve().parents[1] / "calib" / "dual_arm.yaml"


def make(**kw):
    setup = arm_setup("a1", load_calibration(CALIB))
    clock = FakeClock()
    fake = FakeA1(clock, setup.cal.home, **kw)
    return A1Arm("a1", "ros2", setup.cal, setup.limits, transport=fake, clock=clock), fake, clock, setup


def traj(setup, dq=0.2):
    home = np.array(setup.cal.home)
    return chain("a1", [home, home + [dq, 0, 0, 0, 0, 0]], [0], ["m"], setup.limits, setup.cal.rate_hz)


def test_address_is_a_ros2_domain_not_an_ip():
    assert parse_address("ros2") is None and parse_address("ros2:7") == 7
    with pytest.raises(InputError, match="not an IP"):
        parse_address("192.168.1.20")


def test_streams_at_the_plan_rate_with_the_plan_limits_and_settles():
    arm, fake, clock, setup = make()
    assert arm.read_state().problems == []
    arm.enable()
    tr = traj(setup)
    arm.stream(tr, 0)
    assert len(fake.targets) == len(tr.t)
    times = np.array([t for t, *_ in fake.targets])
    assert np.allclose(np.diff(times), 1 / setup.cal.rate_hz)
    _, q, vmax, amax = fake.targets[-1]
    assert np.allclose(q, tr.q[-1]) and np.allclose(vmax, setup.limits.velocity) and np.allclose(amax, setup.limits.acceleration)
    arm.settle(tr.q[-1])
    assert np.allclose(fake.q, tr.q[-1])


def test_slices_keep_their_own_times():
    """The runner cuts a step at gripper events and streams the pieces; each piece starts at once,
    paced by its samples' times (the old driver restarted its clock and waited a whole slice's offset)."""
    arm, fake, clock, setup = make()
    arm.enable()
    tr = traj(setup)
    from demo2robot.recipes.run import _slice
    half = len(tr.t) // 2
    arm.stream(_slice(tr, 0, half), 0)
    t_mid = clock.now()
    arm.stream(_slice(tr, half, len(tr.t)), 0)
    assert clock.now() - t_mid == pytest.approx((len(tr.t) - half) / setup.cal.rate_hz)


@pytest.mark.parametrize("fault, needle, most", [
    ({"stale_after": 0.1}, "stale", 0.3 * 200 + 2),  # silent from 0.1 s, stale 0.2 s later
    ({"fault_at": (0.1, 1 << 3)}, "position jump", 0.1 * 200 + 2),
    ({"tracker": False}, "tracking error", 100)])  # nobody follows: seen once the error passes the servo delay
def test_faults_mid_stream_abort_and_nothing_follows(fault, needle, most):
    arm, fake, clock, setup = make(**fault)
    arm.enable()
    with pytest.raises(ArmAborted, match=needle) as info:
        arm.stream(traj(setup), 0)
    assert info.value.t is not None
    n = len(fake.targets)
    arm.stop()
    assert len(fake.targets) == n and fake.gripper_commands == []
    assert n <= most


def test_read_state_names_what_would_refuse():
    arm, fake, clock, setup = make(tracker=False, fault_at=(0.0, 1 << 13))
    problems = arm.read_state().problems
    assert any("jointTrackerdemo_launch.py" in p for p in problems)
    assert any("MOS over temperature" in p for p in problems)
    assert fake.targets == [] and fake.gripper_commands == []


def test_the_first_target_must_be_where_the_arm_is():
    arm, fake, clock, setup = make()
    arm.enable()
    tr = traj(setup)
    tr.q = tr.q + 0.3
    with pytest.raises(ArmAborted, match="tracking error"):
        arm.stream(tr, 0)
    assert fake.targets == []


def test_gripper_in_mm_and_a_missed_grasp():
    arm, fake, clock, setup = make(object_mm=30.0)
    arm.enable()
    arm.gripper(0.01, expect_object=True)  # stops on the 30 mm object: held
    assert fake.gripper_commands[-1][1] == pytest.approx(10.0) and fake.stroke == pytest.approx(30.0)
    arm.gripper(0.06, expect_object=False)
    arm.gripper(0.0, expect_object=True)  # commanded shut: stops on it, held
    assert fake.gripper_commands[-1][1] == 0.0 and fake.stroke == pytest.approx(30.0)
    empty, fake2, _, _ = make(object_mm=None)
    empty.enable()
    with pytest.raises(ArmAborted, match="missed grasp"):
        empty.gripper(0.01, expect_object=True)
    with pytest.raises(ArmAborted, match="missed grasp: the fingers closed to 0 mm"):
        empty.gripper(0.0, expect_object=True)


def _fake_ros(monkeypatch):
    """rclpy, sensor_msgs and signal_arm_msgs as far as the driver uses them (ROS 2 Humble's API)."""
    created = {}

    class Msg:
        def __init__(self, **kw):
            self.header = types.SimpleNamespace(stamp=None)
            self.__dict__.update(kw)

    class JointState(Msg):
        pass

    class GripperPositionControl(Msg):
        gripper_stroke = 0.0

    class StatusStamped(Msg):
        pass

    class Pub:
        def __init__(self, kind, topic):
            self.kind, self.topic, self.sent = kind, topic, []

        def publish(self, msg):
            assert isinstance(msg, self.kind), "ROS 2 only connects publishers and subscribers of one type"
            self.sent.append(msg)

        def get_subscription_count(self):
            return 1

    class Node:
        def create_publisher(self, kind, topic, depth):
            created[topic] = Pub(kind, topic)
            return created[topic]

        def create_subscription(self, kind, topic, callback, depth):
            created["sub " + topic] = (kind, callback)

        def get_clock(self):
            return types.SimpleNamespace(now=lambda: types.SimpleNamespace(to_msg=lambda: "stamp"))

        def destroy_node(self):
            pass

    rclpy = types.SimpleNamespace(init=lambda args=None: None, create_node=lambda name: Node(),
                                  spin_once=lambda node, timeout_sec=0.0: None, shutdown=lambda: None)
    monkeypatch.setitem(sys.modules, "rclpy", rclpy)
    monkeypatch.setitem(sys.modules, "sensor_msgs", types.ModuleType("sensor_msgs"))
    monkeypatch.setitem(sys.modules, "sensor_msgs.msg", types.SimpleNamespace(JointState=JointState))
    monkeypatch.setitem(sys.modules, "signal_arm_msgs", types.ModuleType("signal_arm_msgs"))
    monkeypatch.setitem(sys.modules, "signal_arm_msgs.msg", types.SimpleNamespace(
        GripperPositionControl=GripperPositionControl, StatusStamped=StatusStamped))
    return created, GripperPositionControl, JointState


def test_ros2_transport_uses_the_sdk_message_types(monkeypatch):
    from demo2robot.robot.arms.a1 import Ros2Transport
    created, Gripper, JointState = _fake_ros(monkeypatch)
    t = Ros2Transport(None, FakeClock())
    t.publish_gripper(42.0)
    t.publish_target(np.zeros(6), np.ones(6), np.full(6, 2.0))
    g = created[GRIPPER_TOPIC].sent[0]
    assert isinstance(g, Gripper) and g.gripper_stroke == 42.0 and g.header.stamp == "stamp"
    j = created[TARGET_TOPIC].sent[0]
    assert j.name == [f"joint{i}" for i in range(1, 7)] and j.velocity == [1.0] * 6 and j.effort == [2.0] * 6
    # state is read by name (the driver also publishes the gripper among the joints)
    _, on_joints = created["sub /joint_states_host"]
    names = ["gripper"] + [f"arm_joint{i}" for i in range(6, 0, -1)]
    on_joints(JointState(name=names, position=[0.05, 6, 5, 4, 3, 2, 1]))
    assert np.allclose(t.feedback.joints.value, [1, 2, 3, 4, 5, 6])


def test_without_ros2_it_says_so():
    try:
        import rclpy  # noqa: F401
        pytest.skip("rclpy is installed here")
    except ImportError:
        pass
    setup = arm_setup("a1", load_calibration(CALIB))
    with pytest.raises(InputError, match="ROS 2"):
        A1Arm("a1", "ros2", setup.cal, setup.limits)
