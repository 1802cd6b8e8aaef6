"""``smartdevice bench load`` end to end: a real daemon process, real controllers."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys

import pytest

from protocol import ascii
from protocol.messages import Bye, Hello, Request, Welcome
from protocol.status import Status
from smartdevice.commands.bench_load import HOME_Q, TARGET, FloorProtocol
from smartdevice.config import NetworkConfig


def _bench_load(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "smartdevice", "bench", "load", *args],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip


def _every_cycle_answered(data: dict, expected: int) -> None:
    # Every scheduled cycle is answered (or counted as skipped), none lost or wrong.
    assert data["replies"] + data["skipped_cycles"] == expected, data
    assert data["lost_replies"] == 0 and data["not_ok_replies"] == 0
    assert 0 < data["p50_rtt_us"] <= data["p99_rtt_us"] <= data["max_rtt_us"]


@pytest.mark.parametrize(
    "options",
    [("--prewarm-lead", "0.002"), ("--busy-poll", "0.002", "--client-busy-poll", "0.002")],
    ids=["prewarm", "busy-poll"],
)
def test_bench_load_prints_the_rtt_statistics_of_every_reply(options):
    seconds, rate, controllers = 0.615, 50.0, 2  # no tick on the boundary
    result = _bench_load(
        "--controllers", str(controllers), "--rate", str(rate), "--seconds", str(seconds),
        *options, "--json",
    )  # fmt: skip
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["controllers"] == controllers and data["rate_hz"] == rate
    named = dict(zip(options[::2], map(float, options[1::2]), strict=True))
    assert data["prewarm_lead_s"] == named.get("--prewarm-lead", NetworkConfig().prewarm_lead)
    assert data["busy_poll_s"] == named.get("--busy-poll", 0.0)
    assert data["client_busy_poll_s"] == named.get("--client-busy-poll", 0.0)
    expected = controllers * (int(seconds * rate) + 1)
    _every_cycle_answered(data, expected)
    assert data["refused_controllers"] == 0
    # The floor ran the same schedule and answered it all with well-formed replies.
    floor = data["floor"]
    _every_cycle_answered(floor, expected)
    for key in ("p50", "p99"):
        assert data[f"{key}_over_floor"] == round(data[f"{key}_rtt_us"] / floor[f"{key}_rtt_us"], 2)


def test_bench_load_no_floor_skips_the_floor_run():
    result = _bench_load("--controllers", "1", "--rate", "50", "--seconds", "0.21", "--no-floor")
    assert result.returncode == 0, result.stderr
    data = json.loads(result.stdout)
    assert data["replies"] + data["skipped_cycles"] == 11
    assert "floor" not in data and "p99_over_floor" not in data


def test_the_floor_answers_each_request_line_with_its_seq():
    transport = _Transport()
    floor = FloorProtocol()
    floor.connection_made(transport)
    hello = ascii.encode_line(Hello())
    request = ascii.encode_line(Request(41, 0.5, HOME_Q, TARGET, 0.25, 1.2, 13))
    # Split mid-line, two lines in one chunk, and a line the floor does not answer.
    floor.data_received(hello + request[:7])
    floor.data_received(request[7:] + ascii.encode_line(Bye()) + request.replace(b"41", b"42"))
    welcome, *replies = transport.written
    assert ascii.decode_tuple(welcome.strip()) == Welcome()
    decoded = [ascii.decode_tuple(line) for line in b"".join(replies).splitlines()]
    assert [(r.seq, r.status, r.delta, r.mode) for r in decoded] == [
        (41, Status.OK, 1.0, 0),
        (42, Status.OK, 1.0, 0),
    ]


class _Transport(asyncio.Transport):
    def __init__(self) -> None:
        super().__init__()
        self.written: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.written.append(bytes(data))


@pytest.mark.parametrize(
    "bad", [["--prewarm-lead", "0.5"], ["--client-busy-poll", "1"], ["--controllers", "0"]]
)
def test_bench_load_usage_errors_exit_2(bad):
    result = _bench_load(*bad, "--seconds", "0.1")
    assert result.returncode == 2 and "bench load:" in result.stderr
