"""The Robotiq URCap gripper driver against a fake of the URCap's ASCII socket server on localhost."""

import socket
import threading

from pathlib import Path

import pytest

from demo2robot.errors import InputError
from demo2robot.robot.arms.base import ArmAborted
from demo2robot.robot.arms.ur5 import UR5Arm
from demo2robot.robot.calibration import load_calibration
from demo2robot.robot.grippers.robotiq import RobotiqConfig, RobotiqURCap

CALIB = Path(__file__).resolve().parents[1] / "calib" / "dual_arm.yaml"


class FakeURCap:
    """Answers like the URCap: `ack` to SET, `NAME value` to GET; activation takes two status polls, a
    move two OBJ polls; closing below `object_at` counts stops on an object (OBJ 2)."""

    def __init__(self, activated=False, object_at=200, stuck=False):
        self.server = socket.create_server(("127.0.0.1", 0))
        self.port = self.server.getsockname()[1]
        self.lines: list[str] = []
        self.state = {"STA": 3 if activated else 0, "POS": 0, "OBJ": 3, "ACT": int(activated)}
        self.object_at, self.stuck, self.polls = object_at, stuck, 0
        threading.Thread(target=self._serve, daemon=True).start()

    def _reply(self, line: str) -> str:
        words = line.split()
        if words[0] == "SET":
            for k, v in zip(words[1::2], words[2::2]):
                self.state[k] = int(v)
            if self.state.get("GTO") == 1 and words[1] == "GTO":
                self.state["OBJ"], self.polls = 0, 0
            return "ack"
        name = words[1]
        if name == "STA" and self.state["ACT"] == 1 and self.state["STA"] != 3:
            self.polls += 1
            self.state["STA"] = 3 if self.polls >= 2 else 1
        if name == "OBJ" and self.state["OBJ"] == 0 and not self.stuck:
            self.polls += 1
            if self.polls >= 2:
                self.state["OBJ"] = 2 if self.state["POS"] >= self.object_at else 3
        return f"{name} {self.state[name]}"

    def _serve(self):
        conn, _ = self.server.accept()
        buf = b""
        with conn:
            while True:
                data = conn.recv(1024)
                if not data:
                    return
                buf += data
                while b"\n" in buf:
                    line, buf = buf.split(b"\n", 1)
                    self.lines.append(line.decode())
                    conn.sendall((self._reply(line.decode()) + "\n").encode())


def test_activates_then_moves_with_calibrated_counts():
    fake = FakeURCap()
    g = RobotiqURCap("127.0.0.1", RobotiqConfig(port=fake.port, open_count=3, closed_count=227, speed=128, force=50))
    assert fake.lines[:2] == ["GET STA", "SET ACT 1"] and fake.state["STA"] == 3
    n = len(fake.lines)
    assert g.move(0.085) is False  # fully open: no object in between
    assert fake.lines[n:n + 2] == ["SET POS 3 SPE 128 FOR 50", "SET GTO 1"]
    assert set(fake.lines[n + 2:]) == {"GET OBJ"}
    assert g.count(0.0) == 227 and g.count(0.0425) == 115 and g.count(0.2) == 3  # clamped to the stroke
    assert g.move(0.0) is True  # closing stops on the object
    g.close()


def test_already_active_gripper_is_not_reactivated():
    fake = FakeURCap(activated=True)
    RobotiqURCap("127.0.0.1", RobotiqConfig(port=fake.port)).close()
    assert fake.lines == ["GET STA"]


def test_a_move_that_never_finishes_aborts():
    fake = FakeURCap(activated=True, stuck=True)
    g = RobotiqURCap("127.0.0.1", RobotiqConfig(port=fake.port, timeout_s=0.2))
    with pytest.raises(ArmAborted, match="did not finish within 0.2 s"):
        g.move(0.0)


def test_unreachable_server_is_a_clear_abort():
    s = socket.create_server(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there now
    with pytest.raises(ArmAborted, match=f"cannot reach the URCap gripper server at 127.0.0.1:{port}"):
        RobotiqURCap("127.0.0.1", RobotiqConfig(port=port, timeout_s=0.5))


class _FakeRTDE:
    def __init__(self):
        self.calls = []

    def __getattr__(self, name):
        def call(*args):
            self.calls.append(name)
            return name == "isConnected" or not name.startswith("is")  # connected, no stop, calls succeed
        return call


def test_ur5_drives_its_gripper_and_refuses_without_one():
    fake, rtde = FakeURCap(activated=True), _FakeRTDE()
    arm = UR5Arm("127.0.0.1", 125.0, control=rtde, receive=rtde,
                 gripper=RobotiqURCap("127.0.0.1", RobotiqConfig(port=fake.port)))
    arm.gripper(0.0)
    assert "SET GTO 1" in fake.lines and fake.state["POS"] == 255
    arm.close()
    bare = UR5Arm("127.0.0.1", 125.0, control=_FakeRTDE(), receive=_FakeRTDE())
    with pytest.raises(ArmAborted, match="no gripper driver"):
        bare.gripper(0.0)


def test_calibration_carries_the_gripper_driver(tmp_path):
    cal = load_calibration(CALIB)
    driver = cal.arms["ur5"].gripper_driver
    assert driver is not None and driver.port == 63352 and driver.stroke == pytest.approx(0.085)
    bad = tmp_path / "bad.yaml"
    bad.write_text(CALIB.read_text().replace("gripper_driver: {kind: robotiq_urcap", "gripper_driver: {kind: robotiq_urcap, colour: red"))
    with pytest.raises(InputError, match="colour"):
        load_calibration(bad)
