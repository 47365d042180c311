"""A Robotiq 2F gripper on a UR through the Robotiq URCap's ASCII socket (port 63352 on the robot's
controller): `SET ACT 1` activates, `SET POS n SPE s FOR f` then `SET GTO 1` moves (0 = open, 255 =
closed), `GET STA` (3 = activated) and `GET OBJ` (0 moving; 1, 2 stopped on an object; 3 at the
requested position) report state. Every SET is answered `ack`."""

from __future__ import annotations

import socket
import time

from pydantic import BaseModel, ConfigDict, Field

from demo2robot.robot.arms.base import ArmAborted


class RobotiqConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: str = Field("robotiq_urcap", pattern="^robotiq_urcap$")
    port: int = 63352
    stroke: float = Field(0.085, gt=0, description="m between the pads, fully open (2F-85: 0.085, 2F-140: 0.14)")
    # the counts that are fully open and fully closed: the URCap's auto-calibration reports them per unit
    open_count: int = Field(0, ge=0, le=255)
    closed_count: int = Field(255, ge=0, le=255)
    speed: int = Field(255, ge=0, le=255)
    force: int = Field(100, ge=0, le=255)
    timeout_s: float = Field(5.0, gt=0)


class RobotiqURCap:
    def __init__(self, host: str, config: RobotiqConfig = RobotiqConfig(), connection=None):
        self.config = config
        try:
            self.sock = connection or socket.create_connection((host, config.port), timeout=config.timeout_s)
        except OSError as exc:
            raise ArmAborted(f"robotiq: cannot reach the URCap gripper server at {host}:{config.port} ({exc})") from None
        self._buffer = b""
        self.activate()

    def _line(self) -> str:
        while b"\n" not in self._buffer:
            try:
                chunk = self.sock.recv(1024)
            except OSError as exc:
                raise ArmAborted(f"robotiq: connection lost ({exc})") from None
            if not chunk:
                raise ArmAborted("robotiq: the gripper server closed the connection")
            self._buffer += chunk
        line, self._buffer = self._buffer.split(b"\n", 1)
        return line.decode("ascii", "replace").strip()

    def _ask(self, command: str) -> str:
        try:
            self.sock.sendall((command + "\n").encode("ascii"))
        except OSError as exc:
            raise ArmAborted(f"robotiq: connection lost ({exc})") from None
        return self._line()

    def _set(self, **values: int) -> None:
        command = "SET " + " ".join(f"{k} {v}" for k, v in values.items())
        reply = self._ask(command)
        if reply != "ack":
            raise ArmAborted(f"robotiq: {command!r} answered {reply!r}, not 'ack'")

    def _get(self, name: str) -> int:
        reply = self._ask(f"GET {name}").split()
        if len(reply) != 2 or reply[0] != name or not reply[1].lstrip("-").isdigit():
            raise ArmAborted(f"robotiq: GET {name} answered {' '.join(reply)!r}")
        return int(reply[1])

    def _wait(self, done, what: str) -> int:
        deadline = time.monotonic() + self.config.timeout_s
        while True:
            value = done()
            if value is not None:
                return value
            if time.monotonic() > deadline:
                raise ArmAborted(f"robotiq: {what} did not finish within {self.config.timeout_s:g} s")
            time.sleep(0.02)

    def activate(self) -> None:
        if self._get("STA") == 3:
            return
        self._set(ACT=1)
        self._wait(lambda: 3 if self._get("STA") == 3 else None, "activation")

    def count(self, width: float) -> int:
        """Width between the pads (m) -> position count, linear between the calibrated ends."""
        c = self.config
        f = min(max(width / c.stroke, 0.0), 1.0)
        return int(round(c.closed_count + f * (c.open_count - c.closed_count)))

    def move(self, width: float) -> bool:
        """Move to `width` (0 closes until the fingers stop on something); True if they stopped on an object."""
        self._set(POS=self.count(width), SPE=self.config.speed, FOR=self.config.force)
        self._set(GTO=1)
        obj = self._wait(lambda: self._get("OBJ") or None, f"the move to {1000 * width:.0f} mm")  # 0: still moving
        return obj in (1, 2)

    def close(self) -> None:
        self.sock.close()
