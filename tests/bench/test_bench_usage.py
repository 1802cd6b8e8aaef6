"""``python -m tools.bench``'s numeric options: usage errors (exit 2) naming the option
and its range, checked before any run."""

from __future__ import annotations

import pytest

from tools.bench.__main__ import build_parser


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["paper", "--seed", "-1"], "argument --seed: -1 is out of range (>= 0)"),
        (["paper", "--cycles", "1"], "argument --cycles: 1 is out of range (>= 2)"),
        (["interpreter", "--seconds", "0"], "argument --seconds: 0 is out of range (> 0 s)"),
        (["interpreter", "--seconds", "nan"], "argument --seconds: nan is not a finite number"),
        (["interpreter", "--step", "0.003"], "argument --step: invalid choice: 0.003"),
    ],
)
def test_a_number_outside_its_range_is_a_usage_error(capsys, argv, message):
    with pytest.raises(SystemExit) as exited:
        build_parser().parse_args(argv)
    assert exited.value.code == 2
    assert message in capsys.readouterr().err


def test_both_control_frames_are_taken():
    for step in (0.008, 0.002):
        assert build_parser().parse_args(["interpreter", "--step", str(step)]).step == step
