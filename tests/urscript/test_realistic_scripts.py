"""Realistic UR-style programs (constants blocks, ``###`` docs, nested threads, long
expressions over lines): they parse, pass the linter, and run as intended."""

from __future__ import annotations

import asyncio
import socket
from pathlib import Path

import numpy as np
import pytest

from tools.fakeur.builtins.sockets import SOCKET_OPEN_TIMEOUT
from tools.fakeur.interpreter import STEP_CB3, Interpreter
from tools.fakeur.still_arm import HOME_Q, StillArm
from urscript.linter import check_source
from urscript.parser import parse

REALISTIC = sorted((Path(__file__).parent / "realistic").glob("*.script"))
HOST_SERVO = Path(__file__).parent / "realistic" / "host_servo.script"
PORT_LINE = "HOST_PORT = 30999"
#: Wall time a timed-out read waits here [s]: loopback bytes arrive well within it, and
#: the interpreter's own 2 s (FAST_MODE_MIN_WALL_WAIT) would be each timeout's cost.
READ_WALL_WAIT = 0.5


@pytest.mark.parametrize("path", REALISTIC, ids=[p.stem for p in REALISTIC])
def test_parses_and_passes_the_linter(path: Path):
    source = path.read_text(encoding="utf-8")
    assert parse(source, str(path)).body
    assert check_source(source, str(path)) == []


def _host_servo(port: int, arm: StillArm, **options):
    source = HOST_SERVO.read_text(encoding="utf-8")
    assert PORT_LINE in source
    lines: list[str] = []
    interpreter = Interpreter.from_source(
        source.replace(PORT_LINE, f"HOST_PORT = {port}"),
        str(HOST_SERVO),
        arm,
        on_textmsg=lines.append,
        **options,
    )
    return interpreter, lines


def _serve_host(messages: list[str], arm: StillArm):
    received: list[bytes] = []

    async def host(reader, writer):
        received.append(await reader.readline())
        for message in messages:
            writer.write(message.encode())
            await writer.drain()
        await reader.read()  # stay silent until the robot hangs up
        writer.close()

    async def scenario():
        server = await asyncio.start_server(host, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        interpreter, lines = _host_servo(port, arm, fast_read_wall_wait=READ_WALL_WAIT)
        try:
            result = await asyncio.wait_for(interpreter.run(), 20)
        finally:
            server.close()
            await server.wait_closed()
        return result, lines

    result, lines = asyncio.run(scenario())
    return result, lines, received


def test_host_servo_follows_the_host_and_stops_on_silence():
    arm = StillArm()
    target = [0.1, -1.5, 1.5, -1.6, -1.57, 0.2]
    message = "(1, " + ", ".join(f"{v:.4f}" for v in target) + ")\n"
    result, lines, received = _serve_host([message] * 3, arm)
    assert result.status == "finished", result.error and result.error.render()
    assert received == [b"ready\n"]
    servoj = [c for c in arm.commands if c[0] == "servoj"]
    assert lines[0] == "HOST_SERVO: connected"
    assert lines[1] == "HOST_SERVO: no reply for 3 reads: stopping"
    # The kill came while the thread was blocked in its last servoj: that one was
    # commanded but never counted.
    assert lines[2] == f"HOST_SERVO: served {len(servoj) - 1}"
    assert len(servoj) > 0
    np.testing.assert_allclose(servoj[-1][1], target, atol=1e-4)
    assert all(c[2] == STEP_CB3 for c in servoj)  # t = get_steptime()
    # The servo thread was killed while servoing (abrupt halt), then stopj from main.
    names = [c[0] for c in arm.commands]
    assert names[-3:] == ["halt", "stopj", "halt"]


def test_host_servo_stops_when_the_host_says_so():
    arm = StillArm()
    stop = "(2, " + ", ".join(str(v) for v in HOME_Q) + ")\n"
    result, lines, _ = _serve_host([stop], arm)
    assert result.status == "finished"
    assert lines[:2] == ["HOST_SERVO: connected", "HOST_SERVO: host asked to stop"]


def test_host_servo_without_a_host_retries_then_shows_a_blocking_popup():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        closed_port = probe.getsockname()[1]
    popups = []
    interpreter, lines = _host_servo(
        closed_port, StillArm(), end_on_blocking_popup=True, on_popup=popups.append
    )
    result = asyncio.run(interpreter.run())
    assert result.status == "popup"
    assert lines == []
    assert [(p.title, p.error, p.blocking) for p in popups] == [("Host link", True, True)]
    assert popups[0].message == f"Could not reach the host at 127.0.0.1:{closed_port}"
    tries, pause = 5, 0.2
    frames_per_try = round(SOCKET_OPEN_TIMEOUT / STEP_CB3) + round(pause / STEP_CB3)
    assert result.frames == tries * frames_per_try


def test_pick_and_place_style_runs_its_cycles(run):
    path = Path(__file__).parent / "realistic" / "pick_and_place_style.script"
    arm = StillArm()
    result, lines = run(path.read_text(encoding="utf-8"), arm)
    assert result.status == "finished", result.error and result.error.render()
    expected = []
    for cycle in range(3):
        expected += [f"PNP: picked at cycle {cycle}", f"PNP: placed at cycle {cycle}"]
    expected += ["PNP: done, pick-place distance 0.4", "PNP: watchdog trips 0"]
    assert lines == expected
    names = [c[0] for c in arm.commands]
    assert names[0] == "movej" and names.count("movel") == 3 * 2 * 3
    # The approach point is 10 cm along the tool's z, which points down at the pick.
    first_above = arm.commands[1][1]
    np.testing.assert_allclose(first_above[:3], [0.40, -0.20, 0.25], atol=1e-4)
    np.testing.assert_allclose(arm.tcp, [0.0, 0.0, 0.16, 0.0, 0.0, 0.0])
