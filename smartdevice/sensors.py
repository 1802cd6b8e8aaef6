"""Sensor sources: where a cycle's humans come from, and whether they are fresh enough.

Three sources (``sensor.source`` in the cell config):

- ``none``: no camera; every cycle sees nobody (status OK). For cells guarded otherwise
  and for tests of the arm side only.
- ``stream``: skeleton frames pushed by a camera process in the binary dialect (the
  daemon owns the socket; ``LiveSensor`` only holds the newest frame and its arrival
  time on the device's monotonic clock). A frame older than ``staleness_timeout`` is no
  frame: ``SENSOR_STALE``; before the first frame: ``NO_SENSOR_DATA``. Age is measured on
  the device's clock from the frame's arrival (the camera's clock is not ours), or, with
  ``stream_clock: controller``, as the request's controller time minus the frame's stamp
  (a simulator in lockstep stamps its frames in controller time).
- ``playback``: a ``SkeletonTimeline`` file (JSON, YAML or msgpack) sampled at the
  request's controller time stamp (``playback_clock: controller``, lockstep and
  deterministic) or at the device's wall time since the source started (``wall``). Age is
  the sample time minus the frame's stamp: a gap in the file or its end turns stale.

Every source answers ``sample(controller_t, now)`` with a ``SensorSample``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import msgpack
import yaml

from protocol.skeleton import SkeletonError, SkeletonFrame, SkeletonTimeline
from protocol.status import Status
from smartdevice.config import SensorConfig
from smartdevice.errors import SmartDeviceError

#: Largest playback file read [bytes]: an hour of 30 Hz frames of two humans is ~60 MB.
MAX_PLAYBACK_FILE = 256 * 1024 * 1024


class SensorError(SmartDeviceError):
    """A sensor source cannot be set up (unreadable or invalid playback file)."""


@dataclass(frozen=True, slots=True)
class SensorSample:
    """What a cycle sees: the frame to use (None: nobody/no frame) and the status.

    ``status`` is OK, SENSOR_STALE or NO_SENSOR_DATA; anything but OK forces delta = 0.
    """

    frame: SkeletonFrame | None
    status: Status


NOBODY = SensorSample(None, Status.OK)


class NoSensor:
    """``source: none``: nobody is ever in view."""

    def sample(self, controller_t: float, now: float) -> SensorSample:
        """Always nobody, status OK."""
        return NOBODY


class LiveSensor:
    """``source: stream``: the newest frame a camera pushed, aged on the device clock."""

    def __init__(self, staleness_timeout: float, clock: str = "wall") -> None:
        if clock not in ("wall", "controller"):
            raise SensorError(f"stream clock {clock!r}: expected 'wall' or 'controller'")
        self.staleness_timeout = staleness_timeout  # [s]
        self.clock = clock
        self.frame: SkeletonFrame | None = None
        self.received_at: float | None = None  # device monotonic clock [s]
        self.frames_applied = 0

    def apply(self, frame: SkeletonFrame, now: float) -> None:
        """Hold ``frame`` as the newest, received at ``now`` [s, device clock]."""
        self.frame = frame
        self.received_at = now
        self.frames_applied += 1

    def sample(self, controller_t: float, now: float) -> SensorSample:
        """The held frame, or why there is none usable."""
        if self.frame is None or self.received_at is None:
            return SensorSample(None, Status.NO_SENSOR_DATA)
        if self.clock == "controller":
            age = controller_t - self.frame.t
        else:
            age = now - self.received_at
        if age > self.staleness_timeout:
            return SensorSample(None, Status.SENSOR_STALE)
        return SensorSample(self.frame, Status.OK)


class PlaybackSensor:
    """``source: playback``: a timeline sampled at controller time or at wall time."""

    def __init__(
        self, timeline: SkeletonTimeline, clock: str, staleness_timeout: float, start: float
    ) -> None:
        if clock not in ("controller", "wall"):
            raise SensorError(f"playback clock {clock!r}: expected 'controller' or 'wall'")
        self.timeline = timeline
        self.clock = clock
        self.staleness_timeout = staleness_timeout  # [s]
        self.start = start  # device clock at which wall playback time is 0 [s]

    def sample(self, controller_t: float, now: float) -> SensorSample:
        """The frame at the playback time of this cycle, or why there is none."""
        t = controller_t if self.clock == "controller" else now - self.start
        frame = self.timeline.sample(t)
        if frame is None:
            return SensorSample(None, Status.NO_SENSOR_DATA)
        if t - frame.t > self.staleness_timeout:
            return SensorSample(None, Status.SENSOR_STALE)
        return SensorSample(frame, Status.OK)


def load_timeline(path: str | os.PathLike[str]) -> SkeletonTimeline:
    """Read a playback file: ``.json``, ``.yaml``/``.yml`` or ``.msgpack``/``.mpk``.

    A file may hold ``{"frames": [...]}`` or a bare list of frames. Raises SensorError
    naming the file and the bad field.
    """
    file = Path(path)
    try:
        size = file.stat().st_size
        if size > MAX_PLAYBACK_FILE:
            raise SensorError(f"{file}: {size} bytes, at most {MAX_PLAYBACK_FILE}")
        raw = file.read_bytes()
    except OSError as error:
        raise SensorError(f"{file}: cannot read: {error.strerror}") from None
    suffix = file.suffix.lower()
    try:
        data: Any
        if suffix == ".json":
            data = json.loads(raw.decode("utf-8"))
        elif suffix in (".yaml", ".yml"):
            data = yaml.safe_load(raw.decode("utf-8"))
        elif suffix in (".msgpack", ".mpk"):
            data = msgpack.unpackb(raw, raw=False)
        else:
            raise SensorError(f"{file}: unknown playback format {suffix!r} (json, yaml, msgpack)")
    except (ValueError, yaml.YAMLError, msgpack.UnpackException) as error:
        reason = " ".join(str(error).split())
        raise SensorError(f"{file}: not valid {suffix[1:]}: {reason}") from None
    if isinstance(data, list):
        data = {"frames": data}
    try:
        return SkeletonTimeline.from_dict(data)
    except SkeletonError as error:
        raise SensorError(f"{file}: {error}") from None


def make_sensor(config: SensorConfig, start: float) -> NoSensor | LiveSensor | PlaybackSensor:
    """The source ``config`` names; ``start`` [s, device clock] is wall playback's zero."""
    if config.source == "stream":
        return LiveSensor(config.staleness_timeout, config.stream_clock)
    if config.source == "playback":
        if config.playback_file is None:
            raise SensorError("sensor.playback_file: source 'playback' needs a file")
        try:
            timeline = load_timeline(config.playback_file)
        except SensorError as error:
            raise SensorError(f"sensor.playback_file: {error}") from None
        return PlaybackSensor(timeline, config.playback_clock, config.staleness_timeout, start)
    return NoSensor()
