"""Shared command-line helpers of the robot-side tools.

The device's commands have their own (``smartdevice.commands.integer_in``, an argparse
type factory): the device never imports ``tools``, and the fake controller, a robot,
imports nothing of the device.
"""

from __future__ import annotations

import argparse


def ranged_integer(text: str, low: int, high: int, wanted: str) -> int:
    """``text`` as an integer in ``[low, high]``, for an argparse ``type``.

    Anything else raises ``argparse.ArgumentTypeError`` (a usage error naming the
    option) with the value and ``wanted``, the range in words.
    """
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer ({wanted})") from None
    if not low <= value <= high:
        raise argparse.ArgumentTypeError(f"{value} is out of range ({wanted})")
    return value
