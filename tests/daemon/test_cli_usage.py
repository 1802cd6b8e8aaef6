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
