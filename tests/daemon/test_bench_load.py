"""``smartdevice bench load`` end to end: a real daemon process, real controllers."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from smartdevice.config import NetworkConfig


def _bench_load(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "smartdevice", "bench", "load", *args],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip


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
    # Every scheduled cycle is answered (or counted as skipped), none lost or refused.
    expected = controllers * (int(seconds * rate) + 1)
    assert data["replies"] + data["skipped_cycles"] == expected, data
    assert data["lost_replies"] == 0 and data["refused_controllers"] == 0
    assert data["not_ok_replies"] == 0
    assert 0 < data["p50_rtt_us"] <= data["p99_rtt_us"] <= data["max_rtt_us"]


@pytest.mark.parametrize(
    "bad", [["--prewarm-lead", "0.5"], ["--client-busy-poll", "1"], ["--controllers", "0"]]
)
def test_bench_load_usage_errors_exit_2(bad):
    result = _bench_load(*bad, "--seconds", "0.1")
    assert result.returncode == 2 and "bench load:" in result.stderr
