"""The command lines: ``python -m urscript check``, ``python -m tools.fakeur run`` and
``python -m tools.bench interpreter`` as a user runs them (real subprocesses)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", *args], cwd=ROOT, capture_output=True, text=True, timeout=120
    )


def _write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_check_passes_a_clean_file_silently(tmp_path):
    path = _write(tmp_path, "ok.script", 'def main():\n  textmsg("hi")\nend\n')
    result = _run("urscript", "check", path)
    assert (result.returncode, result.stdout, result.stderr) == (0, "", "")


def test_check_reports_every_finding_of_every_file_and_exits_1(tmp_path):
    bad = _write(tmp_path, "bad.script", "def main():\n  x = y\n  sqrt(1, 2)\nend\n")
    broken = _write(tmp_path, "broken.script", "def main():\n  while True:\n")
    result = _run("urscript", "check", bad, broken)
    assert result.returncode == 1
    locations = [line for line in result.stdout.splitlines() if line.startswith(str(tmp_path))]
    assert locations == [
        f"{bad}:2:7: undefined name `y`",
        f"{bad}:3:3: `sqrt` takes 1 argument, 2 given",
        f"{broken}:3:1: expected `end` to close `while` opened at line 2",
    ]
    assert "      x = y\n          ^" in result.stdout


def test_check_warns_of_a_missing_final_newline_and_run_runs_the_file(tmp_path):
    path = _write(tmp_path, "bare.script", 'def main():\n  textmsg("ran")\nend')
    checked = _run("urscript", "check", path)
    assert checked.returncode == 0 and checked.stderr == ""
    assert checked.stdout.splitlines()[0] == (
        f"{path}:3:4: warning: the file does not end with a newline (a pendant loads it; "
        "`python -m tools.deploy` adds one)"
    )
    ran = _run("tools.fakeur", "run", path)
    assert (ran.returncode, ran.stdout) == (0, "ran\n")


def test_check_fails_on_an_error_next_to_a_warning(tmp_path):
    path = _write(tmp_path, "both.script", "def main():\n  x = y\nend")
    checked = _run("urscript", "check", path)
    assert checked.returncode == 1
    assert [line for line in checked.stdout.splitlines() if line.startswith(path)] == [
        f"{path}:2:7: undefined name `y`",
        f"{path}:3:4: warning: the file does not end with a newline (a pendant loads it; "
        "`python -m tools.deploy` adds one)",
    ]


def test_check_of_a_missing_file_exits_1(tmp_path):
    result = _run("urscript", "check", str(tmp_path / "absent.script"))
    assert result.returncode == 1 and "cannot read" in result.stderr


def test_run_prints_only_textmsg_lines_on_stdout(tmp_path):
    path = _write(
        tmp_path,
        "prog.script",
        'def main():\n  textmsg("a=", 1)\n  popup("note")\n  textmsg([1.5, True])\nend\n',
    )
    result = _run("tools.fakeur", "run", path)
    assert result.returncode == 0
    assert result.stdout == "a=1\n[1.5, True]\n"
    assert "popup (info): Popup: note" in result.stderr


def test_run_reports_a_syntax_error_with_its_position(tmp_path):
    path = _write(tmp_path, "syntax.script", "def main():\n  x = 1 +\nend\n")
    result = _run("tools.fakeur", "run", path)
    assert result.returncode == 1 and result.stdout == ""
    assert result.stderr.splitlines()[0] == f"{path}:3:1: expected an expression, found `end`"


def test_run_reports_a_runtime_error_after_the_output_so_far(tmp_path):
    path = _write(tmp_path, "boom.script", 'def main():\n  textmsg("before")\n  x = 1 / 0\nend\n')
    result = _run("tools.fakeur", "run", path)
    assert result.returncode == 1
    assert result.stdout == "before\n"
    assert result.stderr.splitlines()[0] == f"{path}:3:9: division by zero"


def test_run_ends_with_status_3_on_a_blocking_popup(tmp_path):
    path = _write(
        tmp_path,
        "popup.script",
        'def main():\n  popup("no device", title="Link", error=True, blocking=True)\n'
        '  textmsg("unreachable")\nend\n',
    )
    result = _run("tools.fakeur", "run", path)
    assert result.returncode == 3
    assert result.stdout == ""
    assert "popup (error, blocking): Link: no device" in result.stderr
    assert "nothing can dismiss it" in result.stderr


def test_run_takes_the_e_series_step_and_realtime(tmp_path):
    path = _write(
        tmp_path, "step.script", "def main():\n  sleep(0.01)\n  textmsg(get_steptime())\nend\n"
    )
    assert _run("tools.fakeur", "run", path, "--step", "0.002").stdout == "0.002\n"
    assert _run("tools.fakeur", "run", path, "--realtime").stdout == "0.008\n"
    bad = _run("tools.fakeur", "run", path, "--step", "0.004")
    assert bad.returncode == 2 and "must be one of" in bad.stderr


def test_run_takes_the_frame_of_the_simulated_model_unless_step_is_given(tmp_path):
    path = _write(tmp_path, "step.script", "def main():\n  textmsg(get_steptime())\nend\n")
    sim = ("tools.fakeur", "run", path, "--arm", "sim", "--model")
    assert _run(*sim, "UR5e").stdout == "0.002\n"
    assert _run(*sim, "ur10e").stdout == "0.002\n"
    assert _run(*sim, "UR10").stdout == "0.008\n"
    assert _run(*sim, "UR5e", "--step", "0.008").stdout == "0.008\n"
    assert _run(*sim, "UR3", "--step", "0.002").stdout == "0.002\n"
    assert _run("tools.fakeur", "run", path, "--arm", "sim").stdout == "0.008\n"  # UR5


def test_bench_interpreter_prints_json():
    result = _run("tools.bench", "interpreter", "--json", "--seconds", "2")
    assert result.returncode == 0, result.stderr
    figures = json.loads(result.stdout)
    assert figures["benchmark"] == "interpreter"
    assert figures["frames"] == figures["servoj_commands"] == round(2 / 0.008)
    assert figures["sim_per_wall"] > 0


def test_a_textmsg_with_a_line_break_stays_one_line(tmp_path):
    path = _write(tmp_path, "nl.script", 'def main():\n  textmsg("a\\nb")\nend\n')
    assert _run("tools.fakeur", "run", path).stdout == "a\\nb\n"


def test_the_check_command_accepts_the_shipped_scripts():
    import urscript

    names = urscript.script_names()
    assert "smartmove.script" in names, names  # the package data made it into the checkout
    result = _run("urscript", "check", *[f"urscript/{name}" for name in names])
    assert (result.returncode, result.stdout) == (0, "")


def test_expand_prints_one_self_contained_program(tmp_path):
    _write(tmp_path, "lib.script", "def helper():\n  return 7\nend\n")
    program = _write(
        tmp_path, "prog.script", "def prog():\n  #@include lib.script\n  textmsg(helper())\nend\n"
    )
    result = _run("urscript", "expand", program)
    assert result.returncode == 0
    assert (
        result.stdout == "def prog():\ndef helper():\n  return 7\nend\n  textmsg(helper())\nend\n"
    )
    expanded = _write(tmp_path, "expanded.script", result.stdout)
    assert _run("tools.fakeur", "run", expanded).stdout == "7\n"
    missing = _write(tmp_path, "missing.script", "def prog():\n  #@include nope.script\nend\n")
    failed = _run("urscript", "expand", missing)
    assert failed.returncode == 1
    assert f"{missing}:2:3: cannot include `nope.script`: no such script" in failed.stderr


def test_serve_and_run_share_the_rule_of_the_frame():
    """`serve` (FakeRobot) and `run` take the frame from one function of the model."""
    from tools.fakeur.controller import controller_of
    from tools.fakeur.robot import FakeRobot
    from tools.sim import SimArm

    assert [controller_of(m).step for m in ("UR3", "UR5", "UR10")] == [0.008] * 3
    assert [controller_of(m).step for m in ("UR3e", "UR5e", "UR10e", "UR16e")] == [0.002] * 4
    assert FakeRobot(SimArm("UR10e"), "UR10e").step == 0.002
