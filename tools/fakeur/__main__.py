"""``python -m tools.fakeur run FILE.script [--step 0.008|0.002] [--realtime]
[--arm still|sim [--model M]]`` and
``python -m tools.fakeur serve [--host H] [--model M] [--port-offset N] ...``.

``run`` runs a URScript program on the fake controller. By default the arm holds still
(``StillArm``): it records every motion command and never moves, and its inverse
kinematics solves only the pose it holds. That is deliberate: the interpreter's tests
and programs that compute and print need no arm model, and it starts at once. A program
that moves the arm somewhere (``get_inverse_kin`` of another pose, ``movel`` then
``get_actual_tcp_pose``) needs ``--arm sim``: the simulated UR arm of ``tools.sim``
(``--model``, default UR5; its control frame, 8 ms for CB3 models and 2 ms for the
e-Series, unless ``--step`` says otherwise), with UR's trapezoidal ``movej``/``movel``,
``servoj`` and closed-form inverse kinematics; there is no operator and no device (the
whole cell is ``python -m tools.cell``; a program that talks to the device runs on the fake UR's
ports: ``serve`` here, then ``python -m tools.deploy``). Every ``textmsg`` prints
exactly one line on stdout (a line break inside its text shows as ``\\n``) and nothing
else goes there; popups, logs and errors go to stderr. Exit status:

- 0: the program ended or halted;
- 1: a syntax, check or runtime error (reported as ``FILE:LINE:COL: message``);
- 2: bad command-line usage;
- 3: a blocking popup suspended the program and nothing can dismiss it here (a real
  pendant would wait for a person; the runner ends the run instead of hanging);
- 130: interrupted (SIGINT, Ctrl-C), for a program that runs until stopped.

``serve`` is a fake UR on UR's own ports (``tools.fakeur.ports``) around the simulated
arm (``tools.sim``): it prints one JSON line ``{"ports": {...}, "host": ...}`` on stdout
once it listens, then serves until SIGINT/SIGTERM (exit 0), or exits 1 if a port cannot
be opened.

Subcommands are registered in ``SUBCOMMANDS``.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from collections.abc import Callable

from tools.cli import ranged_integer
from tools.fakeur.arm import Arm, ArmError
from tools.fakeur.errors import ScriptRuntimeError
from tools.fakeur.interpreter import ALLOWED_STEPS, STEP_CB3, Interpreter, Popup
from tools.fakeur.still_arm import StillArm
from urscript.errors import URScriptError

logger = logging.getLogger("tools.fakeur")

EXIT_OK = 0
EXIT_SCRIPT_ERROR = 1
EXIT_USAGE = 2
EXIT_BLOCKING_POPUP = 3
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it

#: What the still arm's failed inverse kinematics adds: the arm that would have moved.
STILL_ARM_HINT = (
    "`run` holds the arm still and solves only the pose it holds; "
    "--arm sim runs the program on the simulated arm"
)


class RunStillArm(StillArm):
    """The still arm of ``run``: a pose it cannot solve says which arm would move there."""

    def inverse_kin(self, pose, *args, **kwargs) -> list[float]:
        """The held joints for the held pose; else ArmError naming ``--arm sim``."""
        try:
            return super().inverse_kin(pose, *args, **kwargs)
        except ArmError as error:
            raise ArmError(f"{error}; {STILL_ARM_HINT}") from None


def _print_popup(popup: Popup) -> None:
    kind = "error" if popup.error else "warning" if popup.warning else "info"
    blocking = ", blocking" if popup.blocking else ""
    print(f"popup ({kind}{blocking}): {popup.title}: {popup.message}", file=sys.stderr)


def _print_textmsg(line: str) -> None:
    # One textmsg is one stdout line, even if its text holds a line break.
    sys.stdout.write(line.replace("\r", "\\r").replace("\n", "\\n") + "\n")
    sys.stdout.flush()


def _run_arm(args: argparse.Namespace) -> Arm | None:
    """The arm ``run`` asked for; None after a usage error on stderr."""
    if args.arm == "still":
        if args.model is not None:
            print(
                "python -m tools.fakeur run: error: --model is the simulated arm's: "
                "give --arm sim too",
                file=sys.stderr,
            )
            return None
        return RunStillArm()
    from tools.sim import SimArm, SimError  # pinocchio: only for the simulated arm

    try:
        return SimArm(args.model or "UR5")
    except SimError as error:  # an unknown model
        print(f"python -m tools.fakeur run: error: --model: {error}", file=sys.stderr)
        return None


def _run_step(args: argparse.Namespace) -> float:
    """The frame of ``run`` [s]: ``--step``, else the simulated model's, else CB3's."""
    if args.step is not None:
        return args.step
    if args.arm != "sim":
        return STEP_CB3
    from tools.fakeur.controller import controller_of  # the model's generation, as `serve`'s
    from tools.sim import get_model

    return controller_of(get_model(args.model or "UR5").name).step


def run_command(args: argparse.Namespace) -> int:
    """The ``run`` subcommand: run one script; return the exit status."""
    arm = _run_arm(args)
    if arm is None:
        return EXIT_USAGE
    try:
        with open(args.file, encoding="utf-8") as handle:
            source = handle.read()
    except OSError as err:
        print(f"{args.file}: cannot read: {err.strerror}", file=sys.stderr)
        return EXIT_SCRIPT_ERROR
    try:
        interpreter = Interpreter.from_source(
            source,
            args.file,
            arm,
            step=_run_step(args),
            realtime=args.realtime,
            on_textmsg=_print_textmsg,
            on_popup=_print_popup,
            end_on_blocking_popup=True,
        )
    except (URScriptError, ScriptRuntimeError) as err:
        print(err.render(), file=sys.stderr)
        return EXIT_SCRIPT_ERROR
    try:
        result = asyncio.run(interpreter.run())
    except KeyboardInterrupt:  # a program that runs until stopped (a task loop)
        print(
            f"{args.file}: interrupted at {interpreter.sim_time:.3f} s simulated",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    logger.info(
        "%s after %.3f s simulated (%d frames)", result.status, result.sim_time, result.frames
    )
    if result.status == "error":
        print(result.error.render(), file=sys.stderr)
        return EXIT_SCRIPT_ERROR
    if result.status == "popup":
        print(
            f"{args.file}: a blocking popup suspended the program at {result.sim_time:.3f} s "
            "and nothing can dismiss it here: run ended",
            file=sys.stderr,
        )
        return EXIT_BLOCKING_POPUP
    return EXIT_OK


def _step(text: str) -> float:
    value = float(text)
    if value not in ALLOWED_STEPS:
        raise argparse.ArgumentTypeError(f"must be one of {', '.join(map(str, ALLOWED_STEPS))}")
    return value


def add_run_parser(subparsers) -> None:
    """Register ``run``."""
    parser = subparsers.add_parser(
        "run",
        help="run a URScript program (textmsg on stdout)",
        description="Run a URScript program; every textmsg is one line on stdout. The arm "
        "holds still unless --arm sim: it records motions, never moves, and its inverse "
        "kinematics solves only the pose it holds, so a program that moves the arm "
        "somewhere (get_inverse_kin of another pose) needs --arm sim. There is no "
        "operator and no device: a program that talks to the device runs on the fake "
        "UR's ports (`serve`, then `python -m tools.deploy`); the whole cell is "
        "`python -m tools.cell`.",
    )
    parser.add_argument("file", metavar="FILE.script", help="the program")
    parser.add_argument(
        "--arm",
        choices=("still", "sim"),
        default="still",
        help="still (default: holds still, starts at once) or sim (the simulated UR arm "
        "of tools.sim, which moves)",
    )
    parser.add_argument(
        "--model",
        help="the simulated arm's model with --arm sim: UR3, UR5 (default), UR10 (CB3) or "
        "UR3e, UR5e, UR10e, UR16e",
    )
    parser.add_argument(
        "--step",
        type=_step,
        default=None,
        help="control frame [s]: 0.008 (CB3) or 0.002 (e-Series); default: the --model's "
        "(2 ms for UR3e..UR16e), else 0.008",
    )
    parser.add_argument("--realtime", action="store_true", help="pace frames to the wall clock")
    parser.set_defaults(func=run_command)


def _override(text: str) -> tuple[str, object]:
    """``NAME=VALUE`` with a URScript literal value: a number, ``True``, a quoted string
    or a list of numbers."""
    import ast

    name, sep, value = text.partition("=")
    if not sep or not name.strip().isidentifier():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, not {text!r}")
    try:
        return name.strip(), ast.literal_eval(value.strip())
    except (ValueError, SyntaxError):
        raise argparse.ArgumentTypeError(
            f"{name.strip()}: {value.strip()!r} is not a number, True/False, a quoted string "
            "or a list"
        ) from None


def _port_offset(text: str) -> int:
    """``--port-offset N``: an integer that keeps every UR port in 1-65535."""
    from tools.fakeur.ports import BASE_PORTS, MAX_PORT_OFFSET  # imports the robot: lazily

    low = 1 - min(BASE_PORTS.values())  # port 0 would mean "any free port"
    wanted = f"{low} to {MAX_PORT_OFFSET}: every UR port stays in 1-65535"
    return ranged_integer(text, low, MAX_PORT_OFFSET, wanted)


async def _serve(args: argparse.Namespace) -> int:
    import json
    import signal

    from tools.fakeur.ports import PortsError, UrPorts
    from tools.fakeur.robot import FakeRobot
    from tools.sim import SimArm, SimError, get_model, load_scenario

    try:
        if args.scenario:
            scenario = load_scenario(args.scenario)
            arm = scenario.make_arm(scenario.make_operator(args.seed))
            model = scenario.model
        else:
            model = get_model(args.model).name
            arm = SimArm(model)
    except SimError as error:  # an unknown model or a bad scenario file
        print(f"fakeur serve: {error}", file=sys.stderr)
        return EXIT_USAGE
    robot = FakeRobot(
        arm,
        model,
        realtime=not args.fast,
        programs_dir=args.programs,
        powered=args.powered,
        overrides=dict(args.set),
    )
    ports = UrPorts(robot, args.host, port_offset=args.port_offset, free_ports=args.free_ports)
    try:
        await ports.start()
    except PortsError as error:
        print(f"fakeur serve: {error}", file=sys.stderr)
        return EXIT_SCRIPT_ERROR
    print(json.dumps({"host": args.host, "model": model, "ports": ports.ports}), flush=True)
    loop = asyncio.get_running_loop()
    stop = asyncio.Event()
    for signum in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(signum, stop.set)
    try:
        await stop.wait()
    finally:
        await ports.close()
    return EXIT_OK


def serve_command(args: argparse.Namespace) -> int:
    """The ``serve`` subcommand: a fake UR on UR's ports until a signal."""
    return asyncio.run(_serve(args))


def add_serve_parser(subparsers) -> None:
    """Register ``serve``."""
    parser = subparsers.add_parser(
        "serve", help="a fake UR on the dashboard, script and RTDE ports"
    )
    parser.add_argument("--host", default="127.0.0.1", help="address to listen on")
    parser.add_argument(
        "--model", default="UR5", help="UR3, UR5, UR10 (CB3) or UR3e, UR5e, UR10e, UR16e"
    )
    parser.add_argument("--scenario", help="a tools.sim scenario (its arm and operator)")
    parser.add_argument("--seed", type=int, default=0, help="operator seed of --scenario")
    parser.add_argument(
        "--port-offset", type=_port_offset, default=0, help="added to every UR port (29999+N ...)"
    )
    parser.add_argument(
        "--free-ports", action="store_true", help="bind every port to a free one (tests)"
    )
    parser.add_argument(
        "--fast", action="store_true", help="run programs as fast as they go (not real time)"
    )
    parser.add_argument(
        "--powered", action="store_true", help="start powered with brakes released (RUNNING)"
    )
    parser.add_argument("--programs", default=None, help="folder `load` looks in (default: .)")
    parser.add_argument(
        "--set",
        type=_override,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a first-level constant of every program (an installation variable)",
    )
    parser.set_defaults(func=serve_command)


#: Subcommands: functions that add their parser to the subparsers.
SUBCOMMANDS: list[Callable] = [add_run_parser, add_serve_parser]


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m tools.fakeur`` parser (separate from ``main`` for tests)."""
    parser = argparse.ArgumentParser(
        prog="python -m tools.fakeur", description="A fake Universal Robots controller."
    )
    parser.add_argument("-v", "--verbose", action="count", default=0, help="logs on stderr")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for add in SUBCOMMANDS:
        add(subparsers)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
