"""``python -m tools.deploy FILE.script --robot HOST``: run a program on a UR controller.

Works against a real controller and the fake one (``python -m tools.fakeur serve``):

1. prepares the text the way the controller expects it: ``#@include`` lines expanded,
   ``--set NAME=VALUE`` first-level constants replaced (like Polyscope installation
   variables: the device's address and port), a ``def`` wrapper around bare statements,
   a trailing newline; then checks it with the project's URScript linter
   (``--no-check`` skips that);
2. checks the robot on the dashboard: ``RUNNING`` (``--power-on`` powers it on and
   releases the brakes first) and, where the dashboard knows the command, remote control;
3. stops a running program (dashboard ``stop``), sends the program to the secondary
   port (30002) and watches the dashboard until ``running`` says ``true``, and the
   primary port (30001) for a runtime exception;
4. prints ``started: <programState>`` and exits 0; 1 if the program did not start (with
   the controller's reason when it gave one), 2 on bad usage.

``--port-offset N`` adds N to every port (a fake UR started with the same offset);
``--dashboard-port``/``--primary-port``/``--secondary-port`` name one port each.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import struct
import sys
from dataclasses import dataclass

from tools.cli import ranged_integer
from tools.urclients import (
    DASHBOARD_PORT,
    SECONDARY_PORT,
    DashboardConnection,
    URClientError,
    open_stream,
    send_script,
)
from urscript.errors import URScriptError
from urscript.include import expand
from urscript.linter import check_source, errors_of

EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

PRIMARY_PORT = 30001

#: How long to wait for the program to start [s] (a real controller compiles a long
#: script in well under a second).
START_TIMEOUT = 10.0

#: How long ``--power-on`` waits for RUNNING [s] (a real arm boots in ~30 s).
POWER_ON_TIMEOUT = 60.0

#: How often the dashboard is asked whether the program runs yet [s].
START_POLL = 0.02

#: How long closing the primary-port watch may take [s] (it has nothing left to send).
WATCH_CLOSE_TIMEOUT = 1.0

#: Name of the program the wrapper defines around bare statements.
WRAPPER_NAME = "deployed_program"

#: Primary-port message types this tool reads.
_ROBOT_MESSAGE, _RUNTIME_EXCEPTION = 20, 10


class DeployError(Exception):
    """The program cannot be prepared or did not start; the message says why."""


def override_constants(text: str, overrides: dict[str, str], strict: bool = True) -> str:
    """``text`` with every assignment line ``NAME = ...`` of an overridden name replaced.

    The value is URScript text (``50010``, ``"10.0.0.5"``); ``global NAME = ...`` keeps
    its qualifier, the indentation is kept and the line's comment dropped. ``strict``:
    a name with no assignment in ``text`` is an error.
    """
    if not overrides:
        return text
    found: set[str] = set()
    lines = text.splitlines(keepends=True)
    for index, line in enumerate(lines):
        stripped = line.lstrip()
        if "=" not in stripped or stripped.startswith("#"):
            continue
        head = stripped.split("=", 1)[0].strip()
        if stripped.split("=", 1)[1].startswith("="):
            continue  # a comparison, not an assignment
        name = head[len("global ") :].strip() if head.startswith("global ") else head
        if name in overrides:
            indent = line[: len(line) - len(stripped)]
            lines[index] = f"{indent}{head} = {overrides[name]}\n"
            found.add(name)
    missing = sorted(set(overrides) - found)
    if missing and strict:
        raise DeployError(f"no assignment to override for {', '.join(missing)}")
    return "".join(lines)


def is_program(text: str) -> bool:
    """True if ``text`` is one ``def``/``sec`` program (what the controller runs as is)."""
    code = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    return bool(code) and code[0].startswith(("def ", "sec ")) and code[-1].rstrip() == "end"


def wrap(text: str, name: str = WRAPPER_NAME) -> str:
    """Bare statements inside ``def name():`` ... ``end`` (indented two spaces)."""
    body = "".join(f"  {line}\n" if line.strip() else "\n" for line in text.splitlines())
    return f"def {name}():\n{body}end\n"


def prepare_script(text: str, path: str, overrides: dict[str, str] | None = None) -> str:
    """The text to send: includes expanded, constants overridden, wrapped, newline-ended."""
    try:
        text = expand(text, path).text
    except URScriptError as error:
        raise DeployError(error.render() if hasattr(error, "render") else str(error)) from None
    text = override_constants(text, overrides or {})
    if not is_program(text):
        text = wrap(text)
    return text if text.endswith("\n") else text + "\n"


def check(text: str, path: str) -> None:
    """Raise DeployError with the linter's errors, if any (warnings do not stop a deploy)."""
    findings = errors_of(check_source(text, path))
    if findings:
        raise DeployError("\n".join(f.render() for f in findings))


class PrimaryWatcher:
    """Reads the primary port in a task and keeps the runtime exceptions it reports.

    ``await PrimaryWatcher.open(host, port, connect_timeout)`` connects (within that [s]) and
    starts the reader; ``errors`` grows as messages arrive; ``await close()`` stops it.
    """

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer
        self.errors: list[str] = []
        self.task = asyncio.create_task(self._read_messages())

    @classmethod
    async def open(cls, host: str, port: int, connect_timeout: float) -> PrimaryWatcher:
        """Connect to the primary port and start reading."""
        where = f"primary port {host}:{port}"
        return cls(*await open_stream(host, port, connect_timeout, where))

    async def _read_messages(self) -> None:
        # Reads until the controller closes, or a size below the header (nothing after it
        # can be framed); deploy's own deadline bounds the wait, so no read timeout here.
        with contextlib.suppress(asyncio.IncompleteReadError, OSError):
            while True:
                size, kind = struct.unpack(">iB", await self.reader.readexactly(5))
                if size < 5:
                    return
                body = await self.reader.readexactly(size - 5)
                if kind == _ROBOT_MESSAGE and len(body) >= 18 and body[9] == _RUNTIME_EXCEPTION:
                    line, col = struct.unpack_from(">ii", body, 10)
                    text = body[18:].decode("utf-8", "replace")
                    self.errors.append(f"line {line}, column {col}: {text}")

    async def close(self) -> None:
        """Stop reading and close the connection."""
        self.task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self.task
        self.writer.close()
        with contextlib.suppress(OSError, TimeoutError):
            await asyncio.wait_for(self.writer.wait_closed(), WATCH_CLOSE_TIMEOUT)


@dataclass(frozen=True, slots=True)
class RobotPorts:
    """The controller's ports this tool uses."""

    dashboard: int = DASHBOARD_PORT
    primary: int = PRIMARY_PORT
    secondary: int = SECONDARY_PORT


async def deploy(
    text: str,
    host: str,
    *,
    ports: RobotPorts | None = None,
    power_on: bool = False,
    timeout: float = START_TIMEOUT,  # noqa: ASYNC109 (the error says which step timed out)
    log=print,
) -> str:
    """Send the prepared program ``text`` and wait until it runs; its programState.

    ``timeout`` [s] bounds the stop of a running program and the start of this one.
    """
    ports = ports or RobotPorts()
    loop = asyncio.get_running_loop()
    async with DashboardConnection(host, ports.dashboard) as dashboard:
        mode = await dashboard.command("robotmode")
        if mode != "Robotmode: RUNNING":
            if not power_on:
                raise DeployError(
                    f"the robot is not ready ({mode}): power it on and release the brakes "
                    "on the pendant, or pass --power-on"
                )
            log(f"{mode}: powering on and releasing the brakes")
            await dashboard.command("power on")
            await dashboard.command("brake release")
            await dashboard.wait_for(
                "robotmode", lambda r: r == "Robotmode: RUNNING", POWER_ON_TIMEOUT
            )
        remote = await dashboard.command("is in remote control")
        if remote.strip().lower() == "false":
            raise DeployError("the robot is in local control: switch the pendant to remote")
        if await dashboard.command("running") == "Program running: true":
            # Stop it first, so that `running` below speaks of the program we send.
            log(f"stopping the running program ({await dashboard.command('programState')})")
            await dashboard.command("stop")
            await dashboard.wait_for("running", lambda r: r == "Program running: false", timeout)
        watcher = await PrimaryWatcher.open(host, ports.primary, timeout)
        try:
            await send_script(host, text, ports.secondary)
            deadline = loop.time() + timeout
            while True:
                if watcher.errors:
                    raise DeployError("the controller refused the program: " + watcher.errors[0])
                if await dashboard.command("running") == "Program running: true":
                    return await dashboard.command("programState")
                if loop.time() >= deadline:
                    raise DeployError(f"the program did not start within {timeout} s")
                await asyncio.sleep(START_POLL)
        finally:
            await watcher.close()


def _override(text: str) -> tuple[str, str]:
    name, sep, value = text.partition("=")
    if not sep or not name.strip().isidentifier() or not value.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, not {text!r}")
    return name.strip(), value.strip()


#: The ports ``--port-offset`` moves.
_OFFSET_PORTS = (DASHBOARD_PORT, PRIMARY_PORT, SECONDARY_PORT)

#: Largest TCP port number.
MAX_PORT = 65535


def _port(text: str) -> int:
    """A port to connect to: 1-65535 (0 is not a port a controller listens on)."""
    return ranged_integer(text, 1, MAX_PORT, f"1-{MAX_PORT}")


def _port_offset(text: str) -> int:
    """``--port-offset N``: an integer that keeps every port it moves in 1-65535."""
    low, high = 1 - min(_OFFSET_PORTS), MAX_PORT - max(_OFFSET_PORTS)
    return ranged_integer(text, low, high, f"{low} to {high}: every UR port stays in 1-{MAX_PORT}")


def build_parser() -> argparse.ArgumentParser:
    """The ``python -m tools.deploy`` parser (separate from ``main`` for tests)."""
    parser = argparse.ArgumentParser(
        prog="python -m tools.deploy", description="Run a URScript program on a UR controller."
    )
    parser.add_argument("file", metavar="FILE.script", help="the program")
    parser.add_argument("--robot", required=True, metavar="HOST", help="controller address")
    parser.add_argument(
        "--port-offset", type=_port_offset, default=0, help="added to every UR port"
    )
    for name in ("dashboard", "primary", "secondary"):
        parser.add_argument(
            f"--{name}-port",
            type=_port,
            default=None,
            help=f"the {name} port (overrides the offset)",
        )
    parser.add_argument(
        "--set", type=_override, action="append", default=[], metavar="NAME=VALUE",
        help="replace a first-level constant (e.g. SD_HOST=\\\"10.0.0.5\\\", SD_PORT=50010)",
    )  # fmt: skip
    parser.add_argument("--power-on", action="store_true", help="power on and release brakes")
    parser.add_argument("--no-check", action="store_true", help="skip the URScript linter")
    parser.add_argument(
        "--timeout", type=float, default=START_TIMEOUT, help="seconds to wait for the start"
    )
    parser.add_argument("--print", action="store_true", help="print the prepared text and stop")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit status."""
    args = build_parser().parse_args(argv)
    try:
        with open(args.file, encoding="utf-8") as handle:
            source = handle.read()
    except OSError as error:
        print(f"{args.file}: cannot read: {error.strerror}", file=sys.stderr)
        return EXIT_FAILED
    try:
        text = prepare_script(source, args.file, dict(args.set))
        if not args.no_check:
            check(text, args.file)
        if args.print:
            sys.stdout.write(text)
            return EXIT_OK
        state = asyncio.run(
            deploy(
                text,
                args.robot,
                ports=RobotPorts(
                    args.dashboard_port or DASHBOARD_PORT + args.port_offset,
                    args.primary_port or PRIMARY_PORT + args.port_offset,
                    args.secondary_port or SECONDARY_PORT + args.port_offset,
                ),
                power_on=args.power_on,
                timeout=args.timeout,
                log=lambda line: print(line, file=sys.stderr),
            )
        )
    except (DeployError, URClientError) as error:
        print(f"{args.file}: {error}", file=sys.stderr)
        return EXIT_FAILED
    print(f"started: {state}", flush=True)
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
