"""The script ports: primary (30001), secondary (30002) and realtime (30003).

All three accept URScript as plain text: a program (``def name():`` ... ``end`` in
column 1, then a newline) runs as soon as its ``end`` line arrives and replaces the
running one; a line outside a program runs on its own at once (UR's one-line commands,
``movej(...)``). A ``sec`` program is run the same way (decision: the fake has no
second, motion-free runner). Primary and secondary stream robot state messages at
``STATE_RATE``; realtime streams a fixed binary record every control frame.

Primary/secondary messages are ``int32 size`` (header included), ``uint8 type``:

- robot state (16): sub-packages ``int32 size, uint8 type``: robot mode data (0),
  joint data (1), cartesian info (4), kinematics info (5), configuration data (6);
- robot message (20): ``uint64 timestamp [us], int8 source, uint8 type``, then the
  version message (3, sent first on every connection), a text (0: ``textmsg`` lines
  and controller notices) or a runtime exception (10: ``int32 line, int32 column``,
  text).

Layouts follow UR's client interface documents for CB3 3.x; the realtime record is the
3.10 layout (1116 bytes). *Unverified* here: the e-Series sub-package extensions (the
fake sends the CB3 layouts to every model), and that ``textmsg`` lines appear on the
primary port as text messages.
"""

from __future__ import annotations

import asyncio
import codecs
import logging
import math
import re
import struct

from tools.fakeur.controller import ROBOT_TYPES, RobotMode, RuntimeState
from tools.fakeur.ports.flow import PortProtocol, close_all
from tools.fakeur.robot import FakeRobot, RobotEvent

logger = logging.getLogger(__name__)

#: Robot state messages per second on primary and secondary [Hz] (UR: 10 Hz).
STATE_RATE = 10.0

#: Longest script text buffered without a complete program [bytes]: UR's own driver
#: scripts are ~60 kB; a megabyte without an ``end`` is not a program.
MAX_SCRIPT = 1 << 20

#: Script lines one connection's text is scanned for per loop turn [-]: scanning is
#: cheap (~3 us a line), so a turn stays well under a millisecond.
LINES_PER_TURN = 256

#: Programs one connection starts per loop turn [-]: each is compiled and replaces the
#: running one (~0.15 ms for a one-liner); 50 000 one-liners in one send must not hold
#: the loop that serves every other port (and runs the program) for seconds.
PROGRAMS_PER_TURN = 4

MESSAGE_ROBOT_STATE = 16
MESSAGE_ROBOT_MESSAGE = 20
ROBOT_MESSAGE_TEXT = 0
ROBOT_MESSAGE_VERSION = 3
ROBOT_MESSAGE_RUNTIME_EXCEPTION = 10
#: ``source`` of controller messages (UR: -2 for the controller's own messages).
SOURCE_CONTROLLER = -2

PACKAGE_ROBOT_MODE = 0
PACKAGE_JOINT_DATA = 1
PACKAGE_CARTESIAN_INFO = 4
PACKAGE_KINEMATICS_INFO = 5
PACKAGE_CONFIGURATION_DATA = 6

#: Joint mode codes (UR): running, idle, power off.
JOINT_RUNNING, JOINT_IDLE, JOINT_POWER_OFF = 253, 255, 239

#: Control mode "position" in robot mode data.
CONTROL_MODE_POSITION = 0

#: Default joint/tool speed and acceleration the configuration data reports (URScript's
#: movej/movel defaults) [rad/s, rad/s^2, m/s, m/s^2].
V_JOINT_DEFAULT, A_JOINT_DEFAULT, V_TOOL_DEFAULT, A_TOOL_DEFAULT = 1.05, 1.4, 0.25, 1.2

#: Realtime record size of the CB3 3.10 layout [bytes].
REALTIME_SIZE = 1116


def _sub(kind: int, body: bytes) -> bytes:
    return struct.pack(">iB", 5 + len(body), kind) + body


def _message(kind: int, body: bytes) -> bytes:
    return struct.pack(">iB", 5 + len(body), kind) + body


def _joint_code(robot: FakeRobot) -> int:
    mode = robot.robot_mode
    if mode == RobotMode.RUNNING:
        return JOINT_RUNNING
    return JOINT_IDLE if mode == RobotMode.IDLE else JOINT_POWER_OFF


def _dh(robot: FakeRobot) -> tuple[list[float], list[float], list[float]]:
    ur = getattr(robot.arm, "ur", None)
    if ur is None:
        return [0.0] * 6, [0.0] * 6, [0.0] * 6
    a = [0.0, ur.a2, ur.a3, 0.0, 0.0, 0.0]
    d = [ur.d1, 0.0, 0.0, ur.d4, ur.d5, ur.d6]
    alpha = [math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0]
    return a, d, alpha


def robot_mode_data(robot: FakeRobot) -> bytes:
    """Sub-package 0: timestamp [us], flags, robot mode, speed fractions."""
    powered = robot.robot_mode in (RobotMode.IDLE, RobotMode.RUNNING)
    body = struct.pack(
        ">Q???????BBddd",
        int(robot.timestamp * 1e6),
        False,  # a real robot is connected
        True,  # the real robot is enabled
        powered,
        False,  # emergency stopped
        robot.safety_mode.name == "PROTECTIVE_STOP",
        robot.program_running,
        robot.runtime_state == RuntimeState.PAUSED,
        int(robot.robot_mode),
        CONTROL_MODE_POSITION,
        robot.speed_slider,
        robot.speed_scaling,
        1.0,  # target speed fraction limit
    )
    return _sub(PACKAGE_ROBOT_MODE, body)


def joint_data(robot: FakeRobot) -> bytes:
    """Sub-package 1: per joint q actual/target [rad], qd [rad/s], I, V, T, mode."""
    q, target, qd = robot.arm.actual_q(), robot.arm.target_q(), robot.arm.actual_qd()
    code = _joint_code(robot)
    body = b"".join(
        struct.pack(">dddffffB", q[i], target[i], qd[i], 0.0, 48.0, 35.0, 0.0, code)
        for i in range(6)
    )
    return _sub(PACKAGE_JOINT_DATA, body)


def cartesian_info(robot: FakeRobot) -> bytes:
    """Sub-package 4: the TCP pose [m, rad] and the TCP offset (zero: not tracked)."""
    pose = robot.arm.actual_tcp_pose()
    return _sub(PACKAGE_CARTESIAN_INFO, struct.pack(">12d", *pose, *([0.0] * 6)))


def kinematics_info(robot: FakeRobot) -> bytes:
    """Sub-package 5: checksums, DH theta, a, d, alpha [m, rad], calibration status."""
    a, d, alpha = _dh(robot)
    body = struct.pack(">6I", *([0] * 6)) + struct.pack(">24d", *([0.0] * 6), *a, *d, *alpha)
    return _sub(PACKAGE_KINEMATICS_INFO, body + struct.pack(">I", 0))


def configuration_data(robot: FakeRobot) -> bytes:
    """Sub-package 6: joint limits, default speeds, DH table, controller and robot type."""
    arm = robot.arm
    limits = list(getattr(arm, "position_limits", [2 * math.pi] * 6))
    speeds = list(getattr(arm, "speed_limits", [math.pi] * 6))
    accels = list(getattr(arm, "acceleration_limits", [15.0] * 6))
    joint_limits = [v for limit in limits for v in (-float(limit), float(limit))]
    motion = [v for i in range(6) for v in (float(speeds[i]), float(accels[i]))]
    a, d, alpha = _dh(robot)
    family = robot.model.rstrip("eE").upper()
    series = 3 if robot.controller.series == "e-Series" else 0  # sub type *unverified*
    body = (
        struct.pack(">12d", *joint_limits)
        + struct.pack(">12d", *motion)
        + struct.pack(">5d", V_JOINT_DEFAULT, A_JOINT_DEFAULT, V_TOOL_DEFAULT, A_TOOL_DEFAULT, 0.0)
        + struct.pack(">24d", *a, *d, *alpha, *([0.0] * 6))
        + struct.pack(">iiii", 3, 1, ROBOT_TYPES.get(family, 5), series)
    )
    return _sub(PACKAGE_CONFIGURATION_DATA, body)


def robot_state(robot: FakeRobot) -> bytes:
    """One robot state message with the five sub-packages."""
    body = (
        robot_mode_data(robot)
        + joint_data(robot)
        + cartesian_info(robot)
        + kinematics_info(robot)
        + configuration_data(robot)
    )
    return _message(MESSAGE_ROBOT_STATE, body)


def _robot_message(robot: FakeRobot, kind: int, body: bytes) -> bytes:
    head = struct.pack(">QbB", int(robot.timestamp * 1e6), SOURCE_CONTROLLER, kind)
    return _message(MESSAGE_ROBOT_MESSAGE, head + body)


def version_message(robot: FakeRobot) -> bytes:
    """The version message every primary/secondary connection gets first."""
    major, minor, bugfix, build = robot.controller.version
    name = b"URControl"
    body = (
        struct.pack(">B", len(name))
        + name
        + struct.pack(">BBii", major, minor, bugfix, build)
        + robot.controller.build_date.encode()
    )
    return _robot_message(robot, ROBOT_MESSAGE_VERSION, body)


def text_message(robot: FakeRobot, text: str) -> bytes:
    """A text robot message."""
    return _robot_message(robot, ROBOT_MESSAGE_TEXT, text.encode("utf-8"))


def runtime_exception(robot: FakeRobot, line: int, col: int, text: str) -> bytes:
    """A runtime exception robot message: where the program failed, and why."""
    body = struct.pack(">ii", line, col) + text.encode("utf-8")
    return _robot_message(robot, ROBOT_MESSAGE_RUNTIME_EXCEPTION, body)


def event_message(robot: FakeRobot, event: RobotEvent) -> bytes:
    """The primary-port message for a robot event."""
    if event.kind == "runtime_error":
        return runtime_exception(robot, event.line, event.col, event.text)
    return text_message(robot, event.text)


def realtime_record(robot: FakeRobot) -> bytes:
    """The realtime port's record (CB3 3.10 layout, see the module docstring)."""
    arm = robot.arm
    q, target, qd = arm.actual_q(), arm.target_q(), arm.actual_qd()
    pose, speed, target_pose = arm.actual_tcp_pose(), arm.actual_tcp_speed(), arm.target_tcp_pose()
    zeros = [0.0] * 6
    code = float(_joint_code(robot))
    values = [
        robot.timestamp,
        *target, *qd, *zeros, *zeros, *zeros,  # q, qd, qdd, I, M target
        *q, *qd, *zeros, *zeros,  # q, qd, I actual, I control
        *pose, *speed, *zeros, *target_pose, *speed,
        0.0,  # digital input bits
        *([35.0] * 6),  # motor temperatures [degC]
        robot.timestamp, 0.0, float(robot.robot_mode),
        *([code] * 6), float(robot.safety_mode), *zeros,
        0.0, 0.0, 9.81, *zeros,  # tool accelerometer, reserved
        robot.speed_scaling, 0.0, 0.0, 0.0,
        48.0, 48.0, 0.0, *([48.0] * 6),  # voltages [V], current [A]
        0.0, float(robot.runtime_state),  # digital outputs, program state
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0,  # elbow position and velocity
        float(robot.safety_mode),
    ]  # fmt: skip
    body = struct.pack(f">{len(values)}d", *values)
    return struct.pack(">i", 4 + len(body)) + body


_OPENER = re.compile(r"^(?:(?:def|sec|thread)\s+\w+\s*\(.*\)|while\b.*|if\b.*)\s*:$")


def _code(line: str) -> str:
    """``line`` without its comment and surrounding blanks (a ``#`` in a string stays)."""
    quote = None
    for index, char in enumerate(line):
        if quote:
            if char == quote:
                quote = None
        elif char in "\"'":
            quote = char
        elif char == "#":
            return line[:index].strip()
    return line.strip()


class ScriptAssembler:
    """Collects script text from a port and cuts it into programs to run.

    A program starts with a ``def``/``sec`` line and ends with the ``end`` that closes
    it (blocks are counted: ``def``, ``thread``, ``while`` and ``if`` open one, ``end``
    closes one), whatever the columns; any other line outside a program is a program
    of its own.

    ``add`` only buffers; ``cut`` scans at most ``max_lines`` lines and returns at most
    ``max_programs`` programs, leaving the rest for the next call (``ready`` says if a
    complete line is still waiting). Lines are found by position, never by splitting
    the buffer again, so a read of many lines costs time linear in its size.
    """

    def __init__(self) -> None:
        self.buffer = ""
        self._start = 0  # where the unscanned text begins in ``buffer``
        self.program: list[str] | None = None
        self.depth = 0
        self._held = 0  # characters in ``program``, newlines included

    def add(self, text: str) -> None:
        """Buffer received text."""
        if self._start:
            self.buffer = self.buffer[self._start :]
            self._start = 0
        self.buffer += text

    def feed(self, text: str) -> list[str]:
        """Add received text; return every program it completes (no budget)."""
        self.add(text)
        return self.cut()

    @property
    def ready(self) -> bool:
        """True if a complete line waits to be scanned."""
        return self.buffer.find("\n", self._start) >= 0

    def cut(self, max_lines: int | None = None, max_programs: int | None = None) -> list[str]:
        """Scan buffered lines; the programs they complete, within the budgets [-]."""
        ready: list[str] = []
        buffer = self.buffer
        lines = 0
        while max_lines is None or lines < max_lines:
            if max_programs is not None and len(ready) >= max_programs:
                break
            end = buffer.find("\n", self._start)
            if end < 0:
                break
            line = buffer[self._start : end].rstrip("\r")
            self._start = end + 1
            lines += 1
            code = _code(line)
            if self.program is None:
                if not code:
                    continue
                if not code.startswith(("def ", "sec ")):
                    ready.append(code + "\n")
                    continue
                self.program = []
            self.program.append(line)
            self._held += len(line) + 1
            if _OPENER.match(code):
                self.depth += 1
            elif code == "end":
                self.depth -= 1
                if self.depth <= 0:
                    ready.append("\n".join(self.program) + "\n")
                    self.program = None
                    self.depth = 0
                    self._held = 0
        if self._start == len(buffer):
            self.buffer = ""
            self._start = 0
        return ready

    @property
    def pending(self) -> int:
        """Characters held for an unfinished program or not yet scanned [-]."""
        return self._held + len(self.buffer) - self._start


class _ScriptProtocol(PortProtocol):
    def __init__(self, server: ScriptPortServer) -> None:
        super().__init__(server)
        self.port = server.kind
        self.assembler = ScriptAssembler()
        # A character split between two reads must not become two replacement marks.
        self.decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        self.streamer: asyncio.Task | None = None

    def opened(self) -> None:
        robot = self.server.robot
        if self.server.kind != "realtime":
            self.send(version_message(robot))
            robot.listeners.append(self._on_event)
        self.streamer = asyncio.get_running_loop().create_task(self._stream())

    def _on_event(self, event: RobotEvent) -> None:
        self.send(event_message(self.server.robot, event))

    def feed(self, data: bytes) -> None:
        self.assembler.add(self.decoder.decode(data))

    def work(self) -> bool:
        assembler = self.assembler
        robot = self.server.robot
        for program in assembler.cut(LINES_PER_TURN, PROGRAMS_PER_TURN):
            logger.info("%s port: a program of %d bytes from %s", self.server.kind,
                        len(program), self.peer)  # fmt: skip
            robot.run_script(program, f"<{self.server.kind} port>")
        if assembler.pending > MAX_SCRIPT:
            logger.warning("%s port: %s sent %d bytes without a complete program; closing",
                           self.server.kind, self.peer, assembler.pending)  # fmt: skip
            self.close()
            return False
        return assembler.ready

    def closed(self) -> None:
        robot = self.server.robot
        if self._on_event in robot.listeners:
            robot.listeners.remove(self._on_event)
        if self.streamer is not None:
            self.streamer.cancel()

    async def _stream(self) -> None:
        robot = self.server.robot
        realtime = self.server.kind == "realtime"
        period = robot.step if realtime else 1.0 / STATE_RATE
        loop = asyncio.get_running_loop()
        due = loop.time()
        while self.send(realtime_record(robot) if realtime else robot_state(robot)):
            due += period
            delay = due - loop.time()
            if delay < 0:
                due = loop.time()  # late: skip the missed ones instead of bursting
                delay = 0
            await asyncio.sleep(delay)


class ScriptPortServer:
    """One script port of a ``FakeRobot``: ``kind`` is primary, secondary or realtime."""

    def __init__(self, robot: FakeRobot, kind: str) -> None:
        if kind not in ("primary", "secondary", "realtime"):
            raise ValueError(f"unknown script port kind {kind!r}")
        self.robot = robot
        self.kind = kind
        self.connections: set[_ScriptProtocol] = set()

    def protocol(self) -> asyncio.Protocol:
        """A protocol instance for one accepted connection."""
        return _ScriptProtocol(self)

    def close_connections(self) -> None:
        """Close every connection."""
        close_all(self.connections)
