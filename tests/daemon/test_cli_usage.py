"""Usage errors of ``smartdevice serve`` and ``smartdevice bench``: exit 2, the option
and its range named, before any work, never a traceback."""

from __future__ import annotations

import subprocess
import sys

import pytest

from smartdevice.cli import build_parser


def usage_error(capsys, argv: list[str]) -> str:
    """The stderr of parsing ``argv``, which must be argparse's usage error (exit 2)."""
    with pytest.raises(SystemExit) as exited:
        build_parser().parse_args(argv)
    assert exited.value.code == 2
    return capsys.readouterr().err


@pytest.mark.parametrize("option", ["--port", "--sensor-port"])
@pytest.mark.parametrize("value", ["70000", "-1", "65536", "http"])
def test_serve_refuses_a_port_outside_0_to_65535(capsys, option, value):
    error = usage_error(capsys, ["serve", option, value])
    assert f"smartdevice serve: error: argument {option}: " in error
    assert value in error and "(0-65535)" in error


def test_serve_takes_the_ends_of_the_port_range():
    args = build_parser().parse_args(["serve", "--port", "0", "--sensor-port", "65535"])
    assert (args.port, args.sensor_port) == (0, 65535)


def test_serve_refuses_no_workers(capsys):
    assert "argument --workers: 0 is out of range (>= 1)" in usage_error(
        capsys, ["serve", "--workers", "0"]
    )


def test_a_port_out_of_range_is_a_usage_line_not_a_traceback():
    result = subprocess.run(
        [sys.executable, "-m", "smartdevice", "serve", "--port", "70000"],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.splitlines()[-1] == (
        "smartdevice serve: error: argument --port: 70000 is out of range (0-65535)"
    )


@pytest.mark.parametrize(
    ("option", "value", "wanted"),
    [
        ("--humans", "9", "(0-8)"),  # the core takes at most protocol.skeleton.MAX_HUMANS
        ("--humans", "-1", "(0-8)"),
        ("--cycles", "0", "(>= 1)"),
        ("--paced-cycles", "0", "(>= 1)"),
        ("--paced-cycles", "-3", "(>= 1)"),
        ("--baseline-cycles", "-1", "(>= 0)"),
        ("--seed", "-1", "(>= 0)"),
        ("--cycles", "nan", "(>= 1)"),
    ],
)
def test_bench_cycle_refuses_a_count_outside_its_range(capsys, option, value, wanted):
    error = usage_error(capsys, ["bench", "cycle", option, value])
    assert f"smartdevice bench cycle: error: argument {option}: " in error
    assert value in error and wanted in error


@pytest.mark.parametrize(
    ("option", "value", "wanted"),
    [
        ("--controllers", "0", "(1-1020)"),
        ("--controllers", "1021", "(1-1020)"),  # network.max_clients <= 1024, 4 spare
        ("--rate", "0", "(> 0 Hz)"),
        ("--rate", "nan", "(> 0 Hz)"),
        ("--rate", "inf", "(> 0 Hz)"),
        ("--seconds", "-1", "((0, 3600] s)"),
        ("--seconds", "nan", "((0, 3600] s)"),
        ("--seconds", "7200", "((0, 3600] s)"),
        ("--humans", "0", "(1-8)"),
        ("--humans", "9", "(1-8)"),
        ("--workers", "0", "(>= 1)"),
        ("--prewarm-lead", "nan", "([0, 0.01] s)"),
        ("--prewarm-lead", "-0.001", "([0, 0.01] s)"),
        ("--busy-poll", "nan", "([0, 0.1] s)"),
        ("--client-busy-poll", "0.2", "([0, 0.1] s)"),
    ],
)
def test_bench_load_refuses_a_number_outside_its_range(capsys, option, value, wanted):
    error = usage_error(capsys, ["bench", "load", option, value])
    assert f"smartdevice bench load: error: argument {option}: " in error
    assert value in error and wanted in error


def test_bench_cycle_zero_baseline_cycles_skips_the_reference():
    args = build_parser().parse_args(["bench", "cycle", "--humans", "8", "--baseline-cycles", "0"])
    assert (args.humans, args.baseline_cycles) == (8, 0)


def test_too_many_humans_is_a_usage_line_before_any_work():
    result = subprocess.run(
        [sys.executable, "-m", "smartdevice", "bench", "cycle", "--humans", "9", "--cycles", "5"],
        capture_output=True, text=True, timeout=30,
    )  # fmt: skip
    assert result.returncode == 2 and result.stdout == ""
    assert result.stderr.splitlines()[-1] == (
        "smartdevice bench cycle: error: argument --humans: 9 is out of range (0-8)"
    )
