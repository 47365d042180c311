"""A UR5 through ur_rtde: a servoJ stream at the controller rate (500 Hz e-Series, 125 Hz CB3), paced by
initPeriod / waitPeriod, with state from RTDEReceiveInterface. Stops on a protective or emergency stop,
a lost connection, or a control period that overruns the watchdog; servoStop before any moveJ/moveL
and at the end. Only this module talks to ur_rtde."""

from __future__ import annotations

import time

import numpy as np

from demo2robot.errors import InputError
from demo2robot.robot.arms.base import ArmAborted, Command
from demo2robot.robot.trajectory import JointTrajectory

LOOKAHEAD_RANGE = (0.03, 0.2)  # s, servoJ's documented range
GAIN_RANGE = (100.0, 2000.0)


class UR5Arm:
    def __init__(self, host: str, rate_hz: float = 500.0, lookahead: float = 0.1, gain: float = 300.0,
                 watchdog_periods: int = 5, control=None, receive=None, gripper=None):
        if not LOOKAHEAD_RANGE[0] <= lookahead <= LOOKAHEAD_RANGE[1]:
            raise InputError(None, f"servoJ lookahead {lookahead} s outside {LOOKAHEAD_RANGE}")
        if not GAIN_RANGE[0] <= gain <= GAIN_RANGE[1]:
            raise InputError(None, f"servoJ gain {gain} outside {GAIN_RANGE}")
        self.name, self.rate_hz, self.lookahead, self.gain = "ur5", rate_hz, lookahead, gain
        self.watchdog = watchdog_periods / rate_hz
        if control is None or receive is None:
            try:
                import rtde_control
                import rtde_receive
            except ImportError:
                raise InputError(None, "the UR5 driver needs ur_rtde: pip install ur-rtde") from None
            try:
                control = rtde_control.RTDEControlInterface(host)
                receive = rtde_receive.RTDEReceiveInterface(host)
            except RuntimeError as exc:
                raise InputError(None, f"cannot connect to the UR5 at {host} ({exc})") from None
        self.control, self.receive = control, receive
        self.servoing = False
        self.hand = gripper  # e.g. robotiq.RobotiqURCap; None: the recipe's gripper steps abort

    def _check(self) -> None:
        if not self.receive.isConnected() or not self.control.isConnected():
            raise ArmAborted("ur5: connection lost")
        if self.receive.isProtectiveStopped():
            raise ArmAborted("ur5: protective stop")
        if self.receive.isEmergencyStopped():
            raise ArmAborted("ur5: emergency stop")

    def joint_positions(self) -> np.ndarray:
        return np.asarray(self.receive.getActualQ(), float)

    def move_to(self, q: np.ndarray, speed: float = 0.3, acceleration: float = 0.5) -> None:
        """A blocking moveJ (to the stream's first sample): servoing must stop first."""
        self._stop_servo()
        self._check()
        if not self.control.moveJ(list(map(float, q)), speed, acceleration, False):
            raise ArmAborted("ur5: moveJ was refused")

    def stream(self, traj: JointTrajectory, start_ns: int) -> list[Command]:
        dt = 1.0 / self.rate_hz
        if abs(traj.rate_hz - self.rate_hz) > 1e-9:
            raise ArmAborted(f"ur5: trajectory sampled at {traj.rate_hz} Hz, controller runs at {self.rate_hz} Hz")
        sent = []
        self.servoing = True
        try:
            for t, q, qd in zip(traj.t, traj.q, traj.qd):
                self._check()
                t_start = self.control.initPeriod()
                tick = time.perf_counter()
                # positional arguments only: ur_rtde's Python binding names them differently across versions
                self.control.servoJ(list(map(float, q)), 0.0, 0.0, dt, self.lookahead, self.gain)
                sent.append(Command(start_ns + int(round(t * 1e9)), q.copy(), qd.copy()))
                self.control.waitPeriod(t_start)
                if time.perf_counter() - tick > self.watchdog:
                    raise ArmAborted(f"ur5: control period overran the {1000 * self.watchdog:.0f} ms watchdog")
        finally:
            self._stop_servo()
        return sent

    def _stop_servo(self) -> None:
        if self.servoing:
            self.control.servoStop()
            self.servoing = False

    def gripper(self, width: float) -> None:
        if self.hand is None:
            raise ArmAborted("ur5: no gripper driver is configured (set gripper_driver in the calibration file)")
        self._stop_servo()  # the arm rests while the fingers move: the plan dwells here
        self._check()
        self.hand.move(width)

    def close(self) -> None:
        self._stop_servo()
        if self.hand is not None:
            self.hand.close()
        self.control.stopScript()
        self.control.disconnect()
        self.receive.disconnect()
