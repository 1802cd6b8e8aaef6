"""Helpers for the daemon tests: a real server on loopback port 0, real clients."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import subprocess
from collections.abc import AsyncIterator
from typing import Any

from protocol import binary
from protocol.messages import NEED_DATA, Hello, Welcome
from protocol.session import Dialect, Session, Side
from smartdevice.config import CellConfig, config_from_dict
from smartdevice.core import AvoidanceCore
from smartdevice.device import Device
from smartdevice.recording import Recorder, config_text_of
from smartdevice.server import DeviceServer

#: A robot pose in the paper's work area and a target above the table.
Q = (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0)
TARGET = (0.3, -0.45, 0.25, 0.0, 3.1416, 0.0)
READ_TIMEOUT = 5.0  # [s] generous: a failing test should fail, not hang

#: How often ``until`` looks [s], and how many times by default [-]: 5 s in all.
POLL_EVERY = 0.01
POLLS = 500


async def until(condition, what: str, polls: int = POLLS, every: float = POLL_EVERY) -> None:
    """Let the loop run until ``condition()`` holds, looking every ``every`` [s] at most
    ``polls`` times: for what the server does that a test cannot await. AssertionError
    naming ``what`` if it never holds."""
    for _ in range(polls):
        if condition():
            return
        await asyncio.sleep(every)
    raise AssertionError(f"never in {polls * every:g} s: {what}")


def request_line(seq: int, t: float = 0.5, flags: int = 13) -> bytes:
    """A request exactly as the URScript's to_str forms print it."""
    q = ", ".join(f"{v:g}" for v in Q)
    x = ", ".join(f"{v:g}" for v in TARGET)
    return f"REQ {seq} {t:g} [{q}] p[{x}] 0.25 1.2 {flags}\n".encode("ascii")


def human(x: float = 0.5, y: float = -0.5, human_id: int = 1) -> dict[str, Any]:
    """An operator's skeleton standing at (x, y) next to the table [m]."""
    kp = {
        "head": (x, y, 0.75), "neck": (x, y, 0.55), "pelvis": (x, y, 0.0),
        "left_shoulder": (x, y + 0.2, 0.5), "left_elbow": (x - 0.15, y + 0.25, 0.35),
        "left_wrist": (x - 0.3, y + 0.25, 0.3), "right_shoulder": (x, y - 0.2, 0.5),
        "right_elbow": (x - 0.15, y - 0.25, 0.35), "right_wrist": (x - 0.3, y - 0.25, 0.3),
    }  # fmt: skip
    return {"id": human_id, "keypoints": {k: list(v) for k, v in kp.items()}}


def make_config(**sections: dict[str, Any]) -> CellConfig:
    """A default cell with some sections overridden (ports always 0)."""
    network = {"port": 0, **sections.pop("network", {})}
    sensor = {"stream_port": 0, **sections.pop("sensor", {})}
    return config_from_dict({"network": network, "sensor": sensor, **sections})


@contextlib.asynccontextmanager
async def running(
    config: CellConfig,
    core: AvoidanceCore,
    record: str | None = None,
    max_bytes: int | None = None,
) -> AsyncIterator[DeviceServer]:
    """A started server; closed (and its recording flushed) on exit."""
    loop = asyncio.get_running_loop()
    recorder = None
    if record:
        text = config_text_of(config.source)
        recorder = Recorder(record, config.source, config.sensor.source, text, max_bytes=max_bytes)
    server = DeviceServer(config, Device(config, now=loop.time(), core=core, recorder=recorder))
    await server.start()
    try:
        yield server
    finally:
        await server.close()


class AsciiRobot:
    """A robot as the URScript is one: lines out, tuples in."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer

    @classmethod
    async def connect(cls, port: int, handshake: bool = True) -> AsciiRobot:
        """Open a connection (and do the handshake)."""
        robot = cls(*await asyncio.open_connection("127.0.0.1", port))
        if handshake:
            assert await robot.exchange(b"HELLO 2\n") == b"(2, 0, 17)\n"
        return robot

    @property
    def name(self) -> str:
        """How the device's log names this robot ("host:port")."""
        host, port = self.writer.get_extra_info("sockname")[0:2]
        return f"{host}:{port}"

    async def exchange(self, line: bytes) -> bytes:
        """Send a line, read one reply line (b"" at EOF)."""
        self.writer.write(line)
        await self.writer.drain()
        return await self.read()

    async def read(self) -> bytes:
        """One reply line, b"" at EOF."""
        return await asyncio.wait_for(self.reader.readline(), READ_TIMEOUT)

    async def close(self) -> None:
        """Close our end."""
        self.writer.close()
        with contextlib.suppress(ConnectionError):
            await self.writer.wait_closed()


class BinaryPeer:
    """A Python peer (camera, monitor, simulator) using the protocol's own session."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer
        self.session = Session(Side.PEER, dialect=Dialect.BINARY)

    @classmethod
    async def connect(cls, port: int) -> BinaryPeer:
        """Open a connection and do the handshake."""
        peer = cls(*await asyncio.open_connection("127.0.0.1", port))
        welcome = await peer.send_and_receive(Hello())
        assert isinstance(welcome, Welcome) and welcome.status == 0, welcome
        return peer

    async def send(self, message: Any) -> None:
        """Send one message."""
        self.writer.write(self.session.send(message))
        await self.writer.drain()

    async def receive(self) -> Any:
        """The next event from the device (ConnectionClosed at EOF)."""
        loop = asyncio.get_running_loop()
        while True:
            event = self.session.next_event()
            if event is not NEED_DATA:
                return event
            data = await asyncio.wait_for(self.reader.read(65536), READ_TIMEOUT)
            self.session.receive_data(data, loop.time())

    async def send_and_receive(self, message: Any) -> Any:
        """Send, then the next event."""
        await self.send(message)
        return await self.receive()

    async def close(self) -> None:
        """Close our end."""
        self.writer.close()
        with contextlib.suppress(ConnectionError):
            await self.writer.wait_closed()


def frame_bytes(message: Any) -> bytes:
    """One binary frame (for tests that write raw bytes)."""
    return binary.encode(message)


def end_process_group(process: subprocess.Popen) -> str:
    """Kill ``process`` (started with ``start_new_session=True``) and everything left in
    its process group, then return its stderr (empty if ``communicate`` read it).

    Reading stderr waits for every holder of the pipe: a ``--workers`` child orphaned by
    a dead parent held it for ever, and a test hung instead of failing.
    """
    if process.poll() is None:
        process.kill()
    process.wait()
    with contextlib.suppress(ProcessLookupError):  # nothing left in the group
        os.killpg(process.pid, signal.SIGKILL)
    return "" if process.stderr.closed else process.stderr.read()
