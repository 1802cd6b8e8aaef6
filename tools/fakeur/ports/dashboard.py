"""The dashboard server (port 29999): one text command per line, one reply line each.

``DashboardCommands.reply(line)`` is the command table without I/O; ``DashboardServer``
the asyncio adapter. The greeting and reply texts are UR's. Decisions (*unverified*):

- ``get robot model`` answers the family name without the e-Series ``e`` ("UR5").
- ``is in remote control`` answers ``true``: the fake is always in remote control, so
  its script ports always accept programs.
- ``programState`` names the loaded program, or the running script's ``def``, or
  ``<unnamed>``.
- ``load`` of a path outside the programs folder (after resolving ``..`` and symlinks)
  answers UR's ``Error while loading program: NAME``, as for a file it cannot load;
  ``File not found: NAME`` is kept for a name inside the folder that does not exist.
- ``stop`` and ``pause`` with no program running answer ``Failed to execute: stop`` /
  ``Failed to execute: pause``; ``play`` with nothing loaded, or a robot that is not
  ``RUNNING``, ``Failed to execute: play``.
"""

from __future__ import annotations

import asyncio
import logging

from tools.fakeur.controller import SERIAL_NUMBER, RuntimeState
from tools.fakeur.ports.flow import PortProtocol, close_all
from tools.fakeur.robot import FakeRobot, ProgramOutsideError

logger = logging.getLogger(__name__)

GREETING = "Connected: Universal Robots Dashboard Server"

#: Longest command line accepted [bytes]: commands are short; a longer line is a peer
#: that does not speak the dashboard protocol.
MAX_LINE = 4096

#: Commands answered per loop turn for one connection [-]: a peer that pipelines
#: thousands (``play``/``load`` touch files and compile programs) waits for itself,
#: not the other ports.
COMMANDS_PER_TURN = 8


class DashboardCommands:
    """The dashboard's command table for one robot; ``peer`` names the client in logs."""

    def __init__(self, robot: FakeRobot, peer: str = "?") -> None:
        self.robot = robot
        self.peer = peer

    def reply(self, line: str) -> tuple[str, bool]:
        """The reply to one command line, and whether the connection closes after it."""
        command = line.strip()
        lowered = command.lower()
        robot = self.robot
        if lowered == "quit":
            return "Disconnected", True
        if lowered == "shutdown":
            robot.power_off()
            return "Shutting down", True
        if lowered.startswith("load "):
            name = command[5:].strip()
            if name.endswith(".installation"):
                return f"Loading installation: {name}", False
            try:
                path = robot.load(name)
            except ProgramOutsideError as error:
                logger.info("dashboard %s: load refused: %s", self.peer, error)
                return f"Error while loading program: {name}", False
            if path is None:
                return f"File not found: {name}", False
            return f"Loading program: {name}", False
        simple = {
            "play": self._play,
            "stop": self._stop,
            "pause": self._pause,
            "running": lambda: f"Program running: {str(robot.program_running).lower()}",
            "robotmode": lambda: f"Robotmode: {robot.robot_mode.name}",
            "programstate": self._program_state,
            "safetymode": lambda: f"Safetymode: {robot.safety_mode.name}",
            "safetystatus": lambda: f"Safetystatus: {robot.safety_mode.name}",
            "unlock protective stop": self._unlock,
            "close safety popup": lambda: "closing safety popup",
            "close popup": self._close_popup,
            "power on": self._power_on,
            "power off": self._power_off,
            "brake release": self._brake_release,
            "polyscopeversion": lambda: robot.controller.polyscope,
            "is in remote control": lambda: "true",
            "get serial number": lambda: SERIAL_NUMBER,
            "get robot model": lambda: robot.model.rstrip("eE"),
            "get loaded program": self._loaded,
            "isprogramsaved": lambda: f"true {robot.display_name}",
            "restart safety": lambda: "Restarting safety",
            "get operational mode": lambda: "NONE",
        }
        handler = simple.get(lowered)
        if handler is not None:
            return handler(), False
        if lowered.startswith("popup "):
            return "showing popup", False
        if lowered.startswith("addtolog "):
            return "Added log message", False
        if lowered.startswith("setuserrole "):
            return f"Setting user role: {command[12:].strip()}", False
        return f"could not understand: '{command}'", False

    def _play(self) -> str:
        return "Starting program" if self.robot.play() else "Failed to execute: play"

    def _stop(self) -> str:
        return "Stopped" if self.robot.stop() else "Failed to execute: stop"

    def _pause(self) -> str:
        return "Pausing program" if self.robot.pause() else "Failed to execute: pause"

    def _program_state(self) -> str:
        state = self.robot.runtime_state
        word = {RuntimeState.PLAYING: "PLAYING", RuntimeState.PAUSED: "PAUSED"}.get(
            state, "STOPPED"
        )
        return f"{word} {self.robot.display_name}"

    def _unlock(self) -> str:
        refusal = self.robot.unlock_protective_stop()
        return refusal if refusal is not None else "Protective stop releasing"

    def _close_popup(self) -> str:
        self.robot.close_popup()
        return "closing popup"

    def _power_on(self) -> str:
        self.robot.power_on()
        return "Powering on"

    def _power_off(self) -> str:
        self.robot.power_off()
        return "Powering off"

    def _brake_release(self) -> str:
        self.robot.brake_release()
        return "Brake releasing"

    def _loaded(self) -> str:
        robot = self.robot
        if robot.loaded_program is None:
            return "No program loaded"
        return f"Loaded program: {robot.loaded_program}"


class _DashboardProtocol(PortProtocol):
    port = "dashboard"

    def __init__(self, server: DashboardServer) -> None:
        super().__init__(server)
        self.commands = DashboardCommands(server.robot)
        self.buffer = bytearray()
        self.answered = 0  # commands answered on this connection (progress) [-]

    def opened(self) -> None:
        self.commands.peer = self.peer
        self.send((GREETING + "\n").encode())

    def feed(self, data: bytes) -> None:
        self.buffer += data

    def work(self) -> bool:
        for _ in range(COMMANDS_PER_TURN):
            end = self.buffer.find(b"\n", 0, MAX_LINE + 1)
            if end < 0:
                if len(self.buffer) > MAX_LINE:
                    self._too_long()
                return False
            line = self.buffer[:end].decode("utf-8", "replace").rstrip("\r")
            del self.buffer[: end + 1]
            if not line.strip():
                continue
            reply, close = self.commands.reply(line)
            logger.debug("dashboard %s: %r -> %r", self.peer, line, reply)
            self.answered += 1
            if not self.send((reply + "\n").encode()):
                return False
            if close:
                self.close()
                return False
        return b"\n" in self.buffer or len(self.buffer) > MAX_LINE

    def _too_long(self) -> None:
        logger.warning("dashboard: %s sent a line longer than %d bytes; closing", self.peer,
                       MAX_LINE)  # fmt: skip
        self.buffer.clear()
        self.close()


class DashboardServer:
    """The dashboard port of a ``FakeRobot`` (asyncio)."""

    def __init__(self, robot: FakeRobot) -> None:
        self.robot = robot
        self.connections: set[_DashboardProtocol] = set()

    def protocol(self) -> asyncio.Protocol:
        """A protocol instance for one accepted connection."""
        return _DashboardProtocol(self)

    def close_connections(self) -> None:
        """Close every connection."""
        close_all(self.connections)
