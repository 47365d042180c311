"""The Galaxea A1 through the manufacturer's ROS 2 topics (see ../shared/robots/galaxea_a1_kinematics.md):
joint targets on /arm_joint_target_position (sensor_msgs/JointState), state from /joint_states_host,
gripper stroke on /gripper_position_control_host. rclpy is not on PyPI: without a ROS 2 install this
driver refuses to start with a message that says so. Untested here (no ROS 2, no arm)."""

from __future__ import annotations

import time

import numpy as np

from demo2robot.errors import InputError
from demo2robot.robot.arms.base import ArmAborted, Command
from demo2robot.robot.trajectory import JointTrajectory

JOINTS = [f"arm_joint{i}" for i in range(1, 7)]


class A1Arm:
    def __init__(self, host: str, rate_hz: float = 200.0):
        try:
            import rclpy
            from sensor_msgs.msg import JointState
        except ImportError:
            raise InputError(None, "the Galaxea A1 needs a ROS 2 (Humble) install with the A1 SDK: rclpy is not "
                                   "importable (source /opt/ros/humble/setup.bash and the SDK's workspace first)") from None
        self.name, self.rate_hz, self.host = "a1", rate_hz, host
        self._JointState = JointState
        rclpy.init(args=None)
        self._rclpy = rclpy
        self.node = rclpy.create_node("demo2robot_a1")
        self.pub = self.node.create_publisher(JointState, "/arm_joint_target_position", 10)
        self.state = None
        self.node.create_subscription(JointState, "/joint_states_host", self._on_state, 10)
        try:
            from std_msgs.msg import Float32
            self.gripper_pub = self.node.create_publisher(Float32, "/gripper_position_control_host", 10)
            self._Float32 = Float32
        except ImportError:
            self.gripper_pub = None

    def _on_state(self, msg) -> None:
        self.state = np.asarray(msg.position[:6], float)

    def joint_positions(self) -> np.ndarray:
        t0 = time.time()
        while self.state is None and time.time() - t0 < 2.0:
            self._rclpy.spin_once(self.node, timeout_sec=0.05)
        if self.state is None:
            raise ArmAborted("a1: no /joint_states_host message within 2 s (is the driver running?)")
        return self.state.copy()

    def stream(self, traj: JointTrajectory, start_ns: int) -> list[Command]:
        sent, period = [], 1.0 / self.rate_hz
        t0 = time.perf_counter()
        for t, q, qd in zip(traj.t, traj.q, traj.qd):
            msg = self._JointState(name=JOINTS, position=list(map(float, q)), velocity=list(map(float, qd)))
            self.pub.publish(msg)
            sent.append(Command(start_ns + int(round(t * 1e9)), q.copy(), qd.copy()))
            self._rclpy.spin_once(self.node, timeout_sec=0.0)
            delay = t0 + t + period - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        return sent

    def gripper(self, width: float) -> None:
        if self.gripper_pub is None:
            raise ArmAborted("a1: no gripper topic type available")
        self.gripper_pub.publish(self._Float32(data=float(np.clip(width * 1000.0, 0.0, 60.0))))  # stroke in mm

    def close(self) -> None:
        self.node.destroy_node()
        self._rclpy.shutdown()
