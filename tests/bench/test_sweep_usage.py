"""``tools.bench paper --sweep``: every key and value checked before any run; a bad one is
a usage error (exit 2) naming the argument, the key and the reason."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tools.bench.__main__ import build_parser

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(
    ("spec", "reason"),
    [
        ("nosuch.key=1", "nosuch.key = 1: nosuch: unknown key (known: arm, "),
        ("timing.nosuch=1", "timing.nosuch = 1: timing.nosuch: unknown key"),
        ("timing.delta_t=abc", "timing.delta_t = 'abc': timing.delta_t: expected a number"),
        # Accepted as a number, refused by the config: dT must stay above the braking time.
        ("timing.delta_t=0.01", "timing.delta_t = 0.01: timing.braking_time: 0.11 s must be"),
        ("timing.delta_t=0.13,nan", "timing.delta_t = nan: timing.delta_t: expected a finite"),
        ("human.speed.forearm+human.nosuch=1.2", "human.nosuch: unknown key"),
        ("SD_DELTA_THRESHOLD=abc", "SD_DELTA_THRESHOLD = 'abc': must be a number in [0, 1]"),
        ("SD_DELTA_THRESHOLD=0.1,1.5", "SD_DELTA_THRESHOLD = 1.5: must be a number in [0, 1]"),
        ("SD_MAX_DODGES=1.5", "SD_MAX_DODGES = 1.5: must be an integer >= 0"),
        ("SD_STOP_ACCEL=0", "SD_STOP_ACCEL = 0: must be a number > 0"),
        ("SD_NOSUCH=1", "SD_NOSUCH: not a sweepable script constant (those are SD_DELTA_THRES"),
        ("delta_t=0.1", "delta_t: expected a config key SECTION.KEY[.SUBKEY] or a script"),
        ("timing.delta_t=", "expected KEY=V1,V2,... with at least one value"),
        ("timing.delta_t", "expected KEY=V1,V2,... with at least one value"),
    ],
)
def test_a_bad_sweep_is_a_usage_error_naming_key_and_reason(capsys, spec, reason):
    with pytest.raises(SystemExit) as exited:
        build_parser().parse_args(["paper", "--sweep", spec])
    assert exited.value.code == 2
    error = capsys.readouterr().err
    assert f"python -m tools.bench paper: error: argument --sweep: {spec!r}: " in error
    assert reason in error


def test_a_good_sweep_is_split_into_script_constants_and_config_keys():
    spec = "human.speed.forearm+SD_STOP_ACCEL+human.speed.upper_arm=1.2,2"
    sweep = build_parser().parse_args(["paper", "--sweep", spec]).sweep
    assert sweep.values == (1.2, 2)
    assert sweep.script_keys == ("SD_STOP_ACCEL",)
    assert sweep.config_keys == ("human.speed.forearm", "human.speed.upper_arm")
    cell = sweep.cell(2, 0, 1.2)
    assert cell.script_overrides == {"SD_STOP_ACCEL": 1.2}
    data = {"human": {"speed": {"torso": 1.6}}}
    cell.config_patch(data)
    assert data == {"human": {"speed": {"torso": 1.6, "forearm": 1.2, "upper_arm": 1.2}}}


def test_an_unknown_script_constant_stops_before_the_nominal_run():
    result = subprocess.run(
        [sys.executable, "-m", "tools.bench", "paper", "--cycles", "2", "--sweep", "SD_NOSUCH=1"],
        cwd=ROOT, capture_output=True, text=True, timeout=60,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert result.returncode == 2 and result.stdout == ""
    assert "Traceback" not in result.stderr
    assert "argument --sweep: 'SD_NOSUCH=1': SD_NOSUCH: not a sweepable" in result.stderr
