"""``smartdevice monitor`` against a running daemon over real loopback sockets: a camera
shows a human, a robot cycles, the monitor prints what the device saw; a restart of the
daemon on the same port is said and survived; its Rerun recording read back with Rerun's
own reader."""

from __future__ import annotations

import argparse
import asyncio
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest
from daemon_helpers import TARGET, BinaryPeer, Q, human, make_config, running

from protocol.messages import Hello, Request, Skeleton
from protocol.skeleton import SkeletonFrame
from smartdevice.cli import build_parser
from smartdevice.commands import monitor as monitor_command
from smartdevice.commands.monitor import Address, parse_address

#: Requests a test's robot sends at most while it waits for the monitor [-].
MAX_REQUESTS = 2000
#: Pause between two of them [s]: the robot's ~30 ms period, shortened.
PERIOD = 0.005
#: Longest a monitor in a test may run [s]: a failing test ends, it does not hang.
MONITOR_DURATION = 60.0
ROOT = Path(__file__).resolve().parents[2]


def stream_config():
    return make_config(sensor={"source": "stream", "staleness_timeout": 30.0})


def args_of(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(["monitor", *argv])


async def show_human(port: int, t: float = 1.0) -> BinaryPeer:
    """A camera that has shown one operator next to the table."""
    camera = await BinaryPeer.connect(port)
    frame = SkeletonFrame.from_dict({"t": t, "humans": [human(0.5, -0.5)]})
    ack = await camera.send_and_receive(Skeleton(frame, seq=1, ack=True))
    assert ack.status == 0, ack
    return camera


async def cycle_until(robot: BinaryPeer, done: asyncio.Future) -> int:
    """Send requests until ``done`` (bounded by MAX_REQUESTS); the number sent."""
    for seq in range(MAX_REQUESTS):
        if done.done():
            return seq
        await robot.send_and_receive(Request(seq, 1.0, Q, TARGET, 0.25, 1.2, 13))
        await asyncio.sleep(PERIOD)
    return MAX_REQUESTS


async def run_monitor(args: argparse.Namespace) -> tuple[int, str, str]:
    """The command in a thread of its own (its own event loop, real sockets)."""
    out, err = io.StringIO(), io.StringIO()
    status = await asyncio.to_thread(monitor_command.run, args, out, err)
    return status, out.getvalue(), err.getvalue()


async def watched(core, *options: str) -> tuple[tuple[int, str, str], int, str]:
    """A device with a human in view and a robot cycling until a monitor, run with
    ``options``, ends: the monitor's (status, out, err), the requests the robot sent and
    the robot's name."""
    async with running(stream_config(), core) as server:
        camera = await show_human(server.sensor_port)
        robot = await BinaryPeer.connect(server.port)
        args = args_of(f"127.0.0.1:{server.port}", *options)
        watching = asyncio.ensure_future(run_monitor(args))
        sent = await cycle_until(robot, watching)
        name = "{}:{}".format(*robot.writer.get_extra_info("sockname")[0:2])
        for peer in (robot, camera):
            await peer.close()
        return await watching, sent, name


def test_the_monitor_prints_each_cycle_with_the_binding_pair_of_a_human_in_view(core):
    options = ("--json", "--count", "5", "--duration", str(MONITOR_DURATION))
    (status, out, err), sent, name = asyncio.run(watched(core, *options))
    links = [c.name for c in core.arm.capsules]
    assert status == 0, err
    assert sent < MAX_REQUESTS
    assert "connected to 127.0.0.1:" in err and "subscribed" in err
    lines = out.splitlines()
    assert len(lines) == 5
    cycles = [json.loads(line) for line in lines]
    seqs = [c["seq"] for c in cycles]
    assert seqs == list(range(seqs[0], seqs[0] + 5))  # every cycle, in order
    for cycle in cycles:
        assert cycle["peer"] == name and cycle["status_name"] == "OK"
        assert 0.0 <= cycle["delta"] < 1.0  # the operator slows the arm
        binding = cycle["binding"]
        assert binding["kind"] == "human" and binding["human"] == 1
        assert binding["link"] in links and binding["distance"] >= 0.0
        assert binding["text"].startswith(f"{binding['part']} of human 1 vs link ")
        assert cycle["closest"]["distance"] <= binding["distance"]
        assert cycle["reply_time"] > 0.0


def test_the_status_line_names_the_robot_its_delta_and_the_binding_pair(core):
    # A status line a second: 3 cycles at least 1 s apart end after one line.
    (status, out, err), _, _ = asyncio.run(watched(core, "--duration", "2.5"))
    assert status == 0, err
    lines = [line for line in out.splitlines() if "robot" in line]
    assert lines, out
    assert "1 robot  127.0.0.1:" in lines[0]
    assert " OK, binding " in lines[0] and " of human 1 vs " in lines[0]
    assert " ms, " in lines[0] and lines[0].endswith(" cycles/s")


def test_the_monitor_says_when_the_device_restarts_and_resumes(core):
    async def scenario():
        config = stream_config()
        async with running(config, core) as first:
            port = first.port
            robot = await BinaryPeer.connect(port)
            args = args_of(
                f"127.0.0.1:{port}", "--json", "--count", "6",
                "--duration", str(MONITOR_DURATION),
            )  # fmt: skip
            watching = asyncio.ensure_future(run_monitor(args))
            seq = 0
            while not first.device.monitors and seq < MAX_REQUESTS:  # until subscribed
                await asyncio.sleep(PERIOD)
                seq += 1
            for seq in range(3):
                await robot.send_and_receive(Request(seq, 1.0, Q, TARGET, 0.25, 1.2, 13))
            for _ in range(MAX_REQUESTS):  # the three reports are out
                if not first.device.pending_reports:
                    break
                await asyncio.sleep(PERIOD)
            await robot.close()
        # The daemon is gone (every connection closed); it comes back on the same port.
        again = make_config(network={"port": port}, sensor={"source": "stream"})
        async with running(again, core) as second:
            robot = await BinaryPeer.connect(second.port)
            await cycle_until(robot, watching)
            await robot.close()
        return await watching

    status, out, err = asyncio.run(scenario())
    assert status == 0, err
    cycles = [json.loads(line) for line in out.splitlines()]
    assert [c["seq"] for c in cycles[0:3]] == [0, 1, 2]  # from the first daemon
    assert len(cycles) == 6
    assert "lost 127.0.0.1:" in err and "reconnecting" in err
    assert "reconnected to 127.0.0.1:" in err
    assert err.index("lost") < err.index("reconnected")


def test_an_unreachable_device_is_retried_with_a_backoff_and_said():
    out, err = io.StringIO(), io.StringIO()
    args = args_of("127.0.0.1:1", "--count", "1", "--duration", "1")
    status = monitor_command.run(args, out, err)
    lines = err.getvalue().splitlines()
    assert status == 1  # the duration ended before the count
    assert len(lines) >= 3 and lines[-1].endswith("0 of 1 cycles within 1 s")
    assert all("cannot reach 127.0.0.1:1: " in line for line in lines[:-1])
    waits = [float(line.rsplit("retrying in ", 1)[1].split()[0]) for line in lines[:-1]]
    assert waits[0:3] == [0.1, 0.2, 0.4]


@pytest.mark.parametrize(
    ("text", "address"),
    [
        ("10.0.0.5", Address("10.0.0.5", 50010)),
        ("robot-cell:50012", Address("robot-cell", 50012)),
        ("[::1]:50010", Address("::1", 50010)),
        ("[::1]", Address("::1", 50010)),
        ("fe80::1", Address("fe80::1", 50010)),
    ],
)
def test_addresses(text, address):
    assert parse_address(text) == address


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("host:0", "port 0 is out of range"),
        ("host:x", "port 'x' is not an integer"),
        ("[::1", "expected [IPV6]:PORT"),
        ("[::1]50010", "expected [IPV6]:PORT"),
        (":50010", "no host"),
        ("a:b:c", "not an IPv6 address"),
    ],
)
def test_bad_addresses_are_usage_errors_naming_the_text(text, reason):
    with pytest.raises(argparse.ArgumentTypeError, match=reason.replace("[", r"\[")):
        parse_address(text)


def test_the_monitor_over_ipv6(core):
    if not _ipv6_loopback():
        pytest.skip("no ::1 on this machine")

    async def scenario():
        config = make_config(network={"host": "::1"}, sensor={"source": "stream"})
        async with running(config, core) as server:
            robot = BinaryPeer(*await asyncio.open_connection("::1", server.port))
            assert (await robot.send_and_receive(Hello())).status == 0
            args = args_of(f"[::1]:{server.port}", "--json", "--count", "2", "--duration", "60")
            watching = asyncio.ensure_future(run_monitor(args))
            await cycle_until(robot, watching)
            await robot.close()
            return await watching

    status, out, err = asyncio.run(scenario())
    assert status == 0, err
    assert len(out.splitlines()) == 2 and "connected to [::1]:" in err


def _ipv6_loopback() -> bool:
    import socket

    try:
        with socket.socket(socket.AF_INET6) as probe:
            probe.bind(("::1", 0))
    except OSError:
        return False
    return True


# -- Rerun -------------------------------------------------------------------------------
BLOCK_RERUN = "import sys; sys.modules['rerun'] = None; "


@pytest.mark.parametrize("option", [["--rerun"], ["--rerun-save", "x.rrd"]])
def test_without_rerun_the_rerun_options_are_a_usage_error_naming_the_extra(tmp_path, option):
    code = BLOCK_RERUN + (
        f"from smartdevice.cli import main; sys.exit(main(['monitor', '127.0.0.1:1', *{option!r}]))"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True,
        timeout=60, env={"PYTHONPATH": str(ROOT), "PATH": ""},
    )  # fmt: skip
    assert done.returncode == 2, done.stderr
    assert f"smartdevice monitor: error: {option[0]}: needs rerun-sdk" in done.stderr
    assert "pip install -e '.[viz]'" in done.stderr
    assert "cannot reach" not in done.stderr  # refused before any connection
    assert not (tmp_path / "x.rrd").exists()


def test_the_rerun_recording_of_a_monitor_reads_back(core, tmp_path):
    from smartdevice.viz import read_recording

    path = tmp_path / "monitor.rrd"

    options = ("--json", "--count", "4", "--duration", str(MONITOR_DURATION))
    (status, out, err), _, _ = asyncio.run(watched(core, *options, "--rerun-save", str(path)))
    assert status == 0, err
    cycles = [json.loads(line) for line in out.splitlines()]
    entities = read_recording(str(path))
    deltas = [row["Scalars:scalars"][0] for _, row in entities["delta"]]
    assert deltas == [c["delta"] for c in cycles]
    assert len(entities["closest_distance"]) == 4
    assert [row["Scalars:scalars"][0] for _, row in entities["status"]] == [0.0] * 4
    for link in core.arm.capsules:
        assert len(entities[f"world/arm/{link.name.replace(' ', '_')}"]) == 4
    part = cycles[0]["binding"]["part"].replace(" ", "_")
    assert len(entities[f"world/human/1/{part}"]) == 4
    assert len(entities[f"world/human/1/occupancy/{part}"]) == 4
    assert len(entities["world/target"]) == 4
    assert len(entities["world/walls/table"]) == 1
    # The binding body part is drawn in the binding colour.
    colour = entities[f"world/human/1/occupancy/{part}"][0][1]["Capsules3D:colors"][0]
    assert colour == _rgba(monitor_viz().BINDING)


def monitor_viz():
    from smartdevice import viz

    return viz


def _rgba(rgb: tuple[int, ...]) -> int:
    r, g, b, *a = rgb
    return (r << 24) | (g << 16) | (b << 8) | (a[0] if a else 255)


def test_ctrl_c_ends_the_monitor_cleanly():
    import select
    import signal

    process = subprocess.Popen(
        [sys.executable, "-m", "smartdevice", "monitor", "127.0.0.1:1"],
        stderr=subprocess.PIPE, text=True, cwd=ROOT, env={"PYTHONPATH": str(ROOT), "PATH": ""},
    )  # fmt: skip
    try:
        ready, _, _ = select.select([process.stderr], [], [], 60)
        assert ready and "cannot reach 127.0.0.1:1" in process.stderr.readline()
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 0, err
    assert "smartdevice monitor: stopped after 0 cycles" in err
    assert "Traceback" not in err
