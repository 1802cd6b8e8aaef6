"""Interpreter speed: simulated seconds per wall second for a 125 Hz servo loop.

The program is what ``SmartMoveL`` does each control step: a path parameter advanced
under a speed factor, list arithmetic for the joint target, a ``servoj`` per frame, and
a communication thread that copies shared globals inside a critical section every
frame. It runs against the still arm, so the figure is the interpreter's own cost.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import time

from smartdevice.commands import number_in
from tools.fakeur.interpreter import ALLOWED_STEPS, STEP_CB3, Interpreter
from tools.fakeur.still_arm import StillArm
from urscript.parser import parse

#: Simulated duration of one run [s].
DEFAULT_SIM_SECONDS = 60.0

#: The goal the issue sets: simulated seconds per wall second.
TARGET_FACTOR = 50.0

PROGRAM = """
def servo_bench():
  global DURATION = {duration}
  global SPEED = 0.25
  global delta = 1.0
  global shared_q = get_actual_joint_positions()
  global s = 0.0
  thread comm():
    local seen = 0
    while True:
      enter_critical
      q_copy = shared_q
      delta = 1.0 - 0.5 * sin(s)
      exit_critical
      seen = seen + 1
      sync()
    end
  end
  q0 = get_actual_joint_positions()
  dq = [0.001, -0.002, 0.001, 0.0, 0.003, 0.0]
  h = run comm()
  t = 0.0
  dt = get_steptime()
  while t < DURATION:
    s = s + delta * SPEED * dt
    if s > 1.0:
      s = 0.0
    end
    q = q0 + dq * s
    enter_critical
    shared_q = q
    exit_critical
    servoj(q, 0, 0, dt, 0.1, 300)
    t = t + dt
  end
  kill h
  textmsg("done t=", t)
end
"""


def run_once(sim_seconds: float, step: float) -> dict:
    """Run the servo program for ``sim_seconds`` [s]; return the figures."""
    module = parse(PROGRAM.format(duration=sim_seconds), "<servo_bench>")
    arm = StillArm()
    interpreter = Interpreter(module, arm, step=step)
    start = time.perf_counter()
    result = asyncio.run(interpreter.run())
    wall = time.perf_counter() - start
    if result.status != "finished":
        raise SystemExit(f"benchmark program ended with {result.status}: {result.error}")
    return {
        "benchmark": "interpreter",
        "step": step,
        "sim_seconds": round(result.sim_time, 6),
        "frames": result.frames,
        "servoj_commands": sum(1 for c in arm.commands if c[0] == "servoj"),
        "wall_seconds": round(wall, 4),
        "sim_per_wall": round(result.sim_time / wall, 2),
        "us_per_frame": round(wall / result.frames * 1e6, 2),
        "target_sim_per_wall": TARGET_FACTOR,
    }


def command(args: argparse.Namespace) -> int:
    """Run the benchmark and print JSON (or a one-line summary)."""
    figures = run_once(args.seconds, args.step)
    if args.json:
        print(json.dumps(figures))
    else:
        print(
            f"{figures['sim_per_wall']}x real time "
            f"({figures['us_per_frame']} us per {args.step * 1000:g} ms frame)"
        )
    return 0


def add_parser(subparsers) -> None:
    """Register ``interpreter``."""
    parser = subparsers.add_parser("interpreter", help="interpreter speed on a servo loop")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    parser.add_argument(
        "--seconds",
        type=number_in(0.0, above=True, unit="s"),
        default=DEFAULT_SIM_SECONDS,
        help="simulated duration [s]",
    )
    parser.add_argument(
        "--step",
        type=float,
        choices=ALLOWED_STEPS,
        default=STEP_CB3,
        help="control frame [s]: 0.008 (CB3, default) or 0.002 (e-Series)",
    )
    parser.set_defaults(func=command)
