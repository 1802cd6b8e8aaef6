"""``python -m tools.fakeur run``: the still arm by default, and what to use instead when a
program moves the arm (``--arm sim``, the simulated UR arm of ``tools.sim``)."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tools.fakeur.__main__ import main

ROOT = Path(__file__).resolve().parents[2]
PLAIN = "urscript/pick_and_place_plain.script"


def _run(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "tools.fakeur", "run", *args],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip


def test_the_still_arm_says_which_arm_would_move_there():
    process = _run(PLAIN)
    out, err = process.communicate(timeout=60)
    assert (process.returncode, out) == (1, "pnp: start\n")
    first = err.splitlines()[0]
    assert first.startswith(f"{PLAIN}:38:9: get_inverse_kin: Inverse kinematics failed: ")
    assert first.endswith(
        "; `run` holds the arm still and solves only the pose it holds; "
        "--arm sim runs the program on the simulated arm"
    )


def test_the_plain_task_runs_its_cycles_on_the_simulated_arm_until_interrupted():
    # The task loops for ever, as on a robot: two cycles (14.4 s simulated, well under
    # a second here), then Ctrl-C.
    process = _run("--arm", "sim", PLAIN)
    try:
        lines = []
        while not lines or lines[-1] not in ("pnp: cycle 2\n", ""):
            lines.append(process.stdout.readline())
        assert lines == ["pnp: start\n", "pnp: ready\n", "pnp: cycle 1\n", "pnp: cycle 2\n"]
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
            process.communicate()
    assert process.returncode == 130
    assert err.startswith(f"{PLAIN}: interrupted at ") and "Traceback" not in err


def test_a_model_is_the_simulated_arms(capsys):
    assert main(["run", "--model", "UR5", PLAIN]) == 2
    assert "--model is the simulated arm's: give --arm sim too" in capsys.readouterr().err
    assert main(["run", "--arm", "sim", "--model", "UR7", PLAIN]) == 2
    assert "--model: unknown UR model 'UR7'" in capsys.readouterr().err


def test_the_help_says_the_arm_holds_still_and_what_moves(capsys):
    with pytest.raises(SystemExit) as exited:
        main(["run", "--help"])
    assert exited.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "The arm holds still unless --arm sim" in text
    assert "needs --arm sim" in text and "python -m tools.deploy" in text
