"""The daemon as a process: SIGTERM with clients, record then replay, check-config."""

from __future__ import annotations

import asyncio
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import msgpack
import pytest
from daemon_helpers import (
    AsciiRobot,
    BinaryPeer,
    end_process_group,
    human,
    request_line,
    running,
    until,
)

from protocol import binary
from protocol.messages import Hello, Skeleton
from protocol.skeleton import SkeletonFrame
from protocol.status import Status
from smartdevice.cli import main
from smartdevice.commands.replay import replay
from smartdevice.config import load_config
from smartdevice.recording import read_records

ROOT = Path(__file__).resolve().parents[2]


# The wake-up limit is held where the machine allows it, else the daemon says so and
# serves on: either way the exit is the same.
@pytest.mark.parametrize("network", ["busy_poll: 0.0", "busy_poll: 0.005", "cpu_wakeup_latency: 0"])
def test_sigterm_with_connected_clients_exits_cleanly(tmp_path, network):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    (tmp_path / "cell.yaml").write_text(f"network: {{{network}}}\n")
    process = subprocess.Popen(
        [sys.executable, "-m", "smartdevice", "serve", "--port", "0", "--config", "cell.yaml"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path,
    )  # fmt: skip
    try:
        line = process.stdout.readline()
        assert line.startswith("serving robot port 127.0.0.1:"), line
        port = int(line.split(":")[1])
        running_robot = socket.create_connection(("127.0.0.1", port), timeout=5)
        running_robot.sendall(b"HELLO 2\n")
        assert running_robot.recv(100) == b"(2, 0, 17)\n"
        python_peer = socket.create_connection(("127.0.0.1", port), timeout=5)
        python_peer.sendall(binary.encode(Hello()))
        python_peer.recv(100)
        silent = socket.create_connection(("127.0.0.1", port), timeout=5)
        process.send_signal(signal.SIGTERM)
        # The exit must not wait for the clients (the Python 3.12+ wait_closed pitfall).
        assert process.wait(timeout=2.0) == 0
        assert running_robot.recv(100) == b""
        goodbye = python_peer.recv(1000)
        assert binary.decode(goodbye[4:]).status == Status.SHUTTING_DOWN
        for s in (running_robot, python_peer, silent):
            s.close()
    finally:
        if process.poll() is None:
            process.kill()
        process.wait()
    assert "Traceback" not in process.stderr.read()


def test_record_then_replay_reports_no_difference(core, tmp_path):
    record = tmp_path / "flight.msgpack"
    cell = tmp_path / "cell.yaml"
    cell.write_text(
        "sensor:\n  source: stream\n  stream_port: 0\n  staleness_timeout: 5.0\n"
        "network:\n  port: 0\n"
    )
    config = load_config(cell)

    async def scenario():
        async with running(config, core, record=str(record)) as server:
            robot = await AsciiRobot.connect(server.port)
            await robot.exchange(request_line(0))  # no frame yet: NO_SENSOR_DATA
            camera = await BinaryPeer.connect(server.sensor_port)
            for k, x in enumerate((2.0, 1.5, 1.2)):  # delta 1, ~0.6, 0 as it approaches
                # Stamps 1 ms apart: never ahead of the device's clock (a camera's rule).
                stamp = 100.0 + 0.001 * k
                frame = SkeletonFrame.from_dict({"t": stamp, "humans": [human(x, -0.45)]})
                await camera.send_and_receive(Skeleton(frame, seq=k, ack=True))
                for seq in range(3):
                    await robot.exchange(request_line(10 * k + seq, t=0.1 * seq))
            await robot.exchange(b"REQ 99 nan\n")
            await robot.close()
            # The robot's close is read before the camera closes: on a loaded machine the
            # two ends' closes reached the device in either order.
            await until(
                lambda: all(c.port_kind != "robot" for c in server.connections),
                "the robot's close read",
            )
            await camera.close()
            # The device reads both ends closed before it shuts down (else, on a loaded
            # machine, its own close came first: "closed by the device").
            await until(lambda: not server.connections, "both closes read")

    asyncio.run(scenario())
    report = replay(str(record))
    assert (report.cycles, report.skeletons, report.errors) == (10, 3, 1)
    assert report.differences == 0, report.details
    # The robot's and the camera's connections, each opened and closed, with the port.
    sessions = [r for r in read_records(record) if r["kind"] == "session"]
    assert [(r["event"], r["port"]) for r in sessions] == [
        ("open", "robot"), ("open", "sensor"), ("closed", "robot"), ("closed", "sensor"),
    ]  # fmt: skip
    assert report.sessions == 2 and "OK: the peer closed" in sessions[2]["reason"]
    assert main(["replay", str(record)]) == 0

    # A recording whose reply differs from what the core computes is reported.
    records = list(read_records(record))
    cycles = [r for r in records if r["kind"] == "cycle" and r["sensor_status"] == 0]
    assert len({r["reply"]["delta"] for r in cycles}) > 1  # the operator changed the answer
    victim = cycles[-1]["reply"]
    victim["delta"] = 1.0 if victim["delta"] < 0.5 else 0.0
    tampered = tmp_path / "tampered.msgpack"
    tampered.write_bytes(b"".join(msgpack.packb(r) for r in records))
    changed = replay(str(tampered))
    assert changed.differences == 1 and "delta" in changed.details[0]
    assert main(["replay", str(tampered)]) == 1


def _record_stream(core, tmp_path, clock: str, stamps_and_times) -> Path:
    """Record one operator near the arm, a robot asking at each (frame t, request t)."""
    record = tmp_path / f"{clock}.msgpack"
    cell = tmp_path / f"{clock}.yaml"
    cell.write_text(
        f"sensor:\n  source: stream\n  stream_port: 0\n  stream_clock: {clock}\n"
        "  staleness_timeout: 5.0\nnetwork:\n  port: 0\n"
    )

    async def scenario():
        async with running(load_config(cell), core, record=str(record)) as server:
            robot = await AsciiRobot.connect(server.port)
            camera = await BinaryPeer.connect(server.sensor_port)
            for k, (stamp, t) in enumerate(stamps_and_times):
                frame = SkeletonFrame.from_dict({"t": stamp, "humans": [human(1.2, -1.2)]})
                await camera.send_and_receive(Skeleton(frame, seq=k, ack=True))
                for seq in range(2):
                    await robot.exchange(request_line(10 * k + seq, t=t))
            await robot.close()
            await camera.close()

    asyncio.run(scenario())
    return record


def _rewrite(record: Path, path: Path, change) -> Path:
    records = list(read_records(record))
    for r in records:
        if r["kind"] == "cycle" and r["sensor_status"] == 0:
            change(r)
    path.write_bytes(b"".join(msgpack.packb(r) for r in records))
    return path


def test_replay_grows_the_humans_for_each_cycles_recorded_frame_age(core, tmp_path):
    # The wall clock: every cycle's age differs (arrival to request, on the host's clock).
    record = _record_stream(core, tmp_path, "wall", [(100.0, 0.5), (100.001, 0.6)])
    cycles = [r for r in read_records(record) if r["kind"] == "cycle"]
    assert len(cycles) == 4 and all(r["frame_age"] > 0.05 + 0.025 for r in cycles)
    report = replay(str(record))
    assert (report.cycles, report.without_age, report.differences) == (4, 0, 0), report.details
    # A cycle recomputed for another age answers otherwise: replay uses the one recorded.
    older = _rewrite(record, tmp_path / "older.msgpack", lambda r: r.update(frame_age=0.3))
    assert replay(str(older)).differences == 4


def test_a_recording_without_frame_ages_is_replayed_at_the_latency_floor(core, tmp_path, capsys):
    # Frames used within 25 ms of their stamp (controller clock): at the floor, the
    # horizon of the daemons that recorded no frame age.
    record = _record_stream(core, tmp_path, "controller", [(1.0, 1.0), (2.0, 2.0)])
    old = _rewrite(record, tmp_path / "old.msgpack", lambda r: r.pop("frame_age"))
    report = replay(str(old))
    assert (report.cycles, report.without_age, report.differences) == (4, 4, 0), report.details
    assert main(["replay", str(old)]) == 0
    assert "4 cycles were recorded without a frame age: recomputed at the latency floor" in (
        capsys.readouterr().out
    )


def test_check_config_names_the_file_and_key(tmp_path, capsys):
    good = tmp_path / "cell.yaml"
    good.write_text("network:\n  host: 0.0.0.0\n  max_clients: 4\n")
    assert main(["check-config", str(good)]) == 0
    assert "OK" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("network:\n  max_clientz: 4\n")
    assert main(["check-config", str(bad)]) == 1
    error = capsys.readouterr().err
    assert str(bad) in error and "max_clientz" in error
    missing = tmp_path / "playback.yaml"
    missing.write_text("sensor:\n  source: playback\n  playback_file: nowhere.json\n")
    assert main(["check-config", str(missing)]) == 1
    error = capsys.readouterr().err
    assert "sensor.playback_file: " in error and "nowhere.json: cannot read" in error


def test_worker_processes_share_the_robot_port(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    process = subprocess.Popen(
        [sys.executable, "-m", "smartdevice", "serve", "--port", "0", "--workers", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path,
        start_new_session=True,
    )  # fmt: skip
    try:
        line = process.stdout.readline()
        assert line.startswith("serving robot port 127.0.0.1:") and "2 workers" in line, line
        port = int(line.split()[3].split(":")[1])
        robots = [socket.create_connection(("127.0.0.1", port), timeout=5) for _ in range(4)]
        for seq, robot in enumerate(robots):
            robot.sendall(b"HELLO 2\n")
            assert robot.recv(100) == b"(2, 0, 17)\n"
            robot.sendall(request_line(seq))
            reply = robot.recv(1000)
            assert reply.startswith(f"({seq}, 0, ".encode()), reply
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=2.5) == 0
        for robot in robots:
            assert robot.recv(100) == b""
            robot.close()
    finally:
        err = end_process_group(process)
    assert "Traceback" not in err
