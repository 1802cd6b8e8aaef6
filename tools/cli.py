"""Shared command-line helpers of the robot-side tools (the device has its own in
``smartdevice.commands``: it never imports ``tools``)."""

from __future__ import annotations

import argparse


def integer_in(text: str, low: int, high: int, wanted: str) -> int:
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
