"""Subcommands of the ``smartdevice`` CLI, one module each.

Each module defines ``add_parser(subparsers) -> argparse.ArgumentParser`` (which sets
``func`` on the parser with ``set_defaults(func=run)``) and ``run(args) -> int``. The
helpers below are options that several subcommands share.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Callable

from smartdevice.config import MAX_CPU_WAKEUP_LATENCY
from smartdevice.cpulatency import CpuLatencyRequest
from smartdevice.errors import SmartDeviceError

#: Largest TCP port number.
MAX_PORT = 65535


def integer_in(low: int, high: int | None = None) -> Callable[[str], int]:
    """An argparse ``type``: an integer in ``[low, high]`` (no upper bound for None).

    Anything else is argparse's usage error (exit 2), which names the option; the
    message gives the value and the range.
    """
    wanted = f"{low}-{high}" if high is not None else f">= {low}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer ({wanted})") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{value} is out of range ({wanted})")
        return value

    return parse


def number_in(
    low: float, high: float | None = None, *, above: bool = False, unit: str = ""
) -> Callable[[str], float]:
    """An argparse ``type``: a finite number in ``[low, high]`` [unit], or above ``low``
    (exclusive) with ``above``; no upper bound for None.

    nan and infinities are refused: no option here means anything with them.
    """
    if high is not None:
        wanted = f"{'(' if above else '['}{low:g}, {high:g}]"
    else:
        wanted = f"> {low:g}" if above else f">= {low:g}"
    wanted += f" {unit}" if unit else ""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number ({wanted})") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{text} is not a finite number ({wanted})")
        if value < low or (above and value == low) or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"{value:g} is out of range ({wanted})")
        return value

    return parse


#: An argparse ``type`` for a TCP port to listen on (0 = any free port).
port_number = integer_in(0, MAX_PORT)


def add_cpu_wakeup_latency(parser: argparse.ArgumentParser) -> None:
    """``--cpu-wakeup-latency S``: hold that CPU wake-up latency limit for the run [s]."""
    parser.add_argument(
        "--cpu-wakeup-latency",
        type=float,
        default=None,
        metavar="S",
        help="hold this limit on the CPUs' wake-up latency for the whole run, as "
        "network.cpu_wakeup_latency does for the daemon [s] (0 = idle CPUs poll; needs "
        "write access to /dev/cpu_dma_latency; default: leave the machine alone)",
    )


def cpu_wakeup_latency_held(
    limit: float | None, program: str
) -> contextlib.AbstractContextManager | None:
    """A held ``CpuLatencyRequest(limit)`` [s] as a context (nothing held for None), or
    None when it cannot be had: the reason is then on stderr, after ``program``.
    """
    if limit is None:
        return contextlib.nullcontext()
    if not 0.0 <= limit <= MAX_CPU_WAKEUP_LATENCY:  # the range a cell file may ask for
        print(
            f"{program}: error: --cpu-wakeup-latency: {limit} is outside "
            f"[0.0, {MAX_CPU_WAKEUP_LATENCY}] s",
            file=sys.stderr,
        )
        return None
    try:
        return CpuLatencyRequest(limit)
    except SmartDeviceError as error:
        print(f"{program}: error: --cpu-wakeup-latency: {error}", file=sys.stderr)
        return None
