"""The device's two listening ports, by kind.

A connection is on the robot port (robots, ASCII or binary, and monitors) or on the
sensor port (cameras). The values are the words the logs, the recordings and the
diagnostics have always used, so a ``PortKind`` reads and compares as that text.
"""

from __future__ import annotations

import enum


class PortKind(enum.StrEnum):
    """Which port a connection came in on."""

    ROBOT = "robot"  # robots' requests and monitors' subscriptions
    SENSOR = "sensor"  # cameras' skeleton frames
