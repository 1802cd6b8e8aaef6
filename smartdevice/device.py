"""The device's shared state, sans sockets: sensor, core, monitors, recorder.

``Device.cycle(request, peer, now)`` is the per-cycle pipeline (the README's
architecture: protocol event -> sensor sample -> avoidance core -> protocol reply), used
by every robot session of the server. ``compute_reply`` is its pure part, shared with
replay.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
import time
from collections.abc import Callable
from typing import Any

import msgpack

from protocol import binary
from protocol.errors import LocalProtocolError
from protocol.fields import Flags
from protocol.messages import CycleReport, Reply, Request
from protocol.skeleton import SkeletonFrame
from protocol.status import Status
from smartdevice.config import CellConfig
from smartdevice.core import AvoidanceCore, CycleResult
from smartdevice.errors import InputError
from smartdevice.recording import Recorder
from smartdevice.sensors import LiveSensor, Refusal, SensorSample, make_sensor

logger = logging.getLogger(__name__)


#: Peers whose ongoing rejection is remembered (to say it once) [-].
MAX_REMEMBERED_REJECTIONS = 64

#: Largest encoded monitor report [bytes]: well under the 1 MiB frame limit, and ~30 of
#: them fill a monitor's buffer (``connection.MONITOR_BUFFER_BYTES``); 8 humans with 64-sided
#: prisms and legs made 5.3 MB. Beyond it the diagnostics are trimmed, with a note.
MAX_REPORT_BYTES = 256 * 1024

#: Cycles waiting for their monitor report to be built [-]: the reports are built after
#: the robots' replies, between their requests; when robots outpace that, the oldest
#: waiting cycle goes out without diagnostics (and says so) instead of the queue growing.
MAX_PENDING_REPORTS = 32

#: What ``trim_diagnostics`` drops, step by step, until the report fits: (what the note
#: says, keys of the diagnostics to drop; "occupancy.vertices": the prisms' vertices).
TRIM_STEPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("occupancy vertices", ("occupancy.vertices",)),
    ("constraint rows", ("A", "b", "row_kinds", "clearance", "directions", "psi_max")),
    ("occupancy, links and walls", ("occupancy", "links", "walls")),
)


#: Room kept in every report for its ``reply_time`` entry [bytes] (key 11, float64 9,
#: and a map header grown by 2), so the published report stays within the limit.
REPLY_TIME_BYTES = 24


def _packed_size(value: Any) -> int:
    return len(msgpack.packb(value, use_bin_type=True))


#: Reports built with the last report's trimming before one is tried with a step less
#: (the humans and the rows change slowly; building what is then dropped costs ms).
TRIM_RETRY_REPORTS = 30


def _omitted(steps: int) -> frozenset[str]:
    """The diagnostics keys of the first ``steps`` of ``TRIM_STEPS``."""
    return frozenset(key for _, keys in TRIM_STEPS[:steps] for key in keys)


def trim_diagnostics(
    diagnostics: dict[str, Any], limit: int, dropped: int = 0, reserve: int = 0
) -> tuple[dict[str, Any], int]:
    """``diagnostics`` (built without the first ``dropped`` ``TRIM_STEPS``) trimmed to
    pack into at most ``limit`` [bytes]: the next steps dropped until they do, with a
    ``trimmed`` note saying what and why; at worst only the note is left (never nothing:
    a monitor sees that it was cut); ``reserve`` [bytes] is kept free for entries added
    later. Returns them and the steps now dropped (``len(TRIM_STEPS) + 1``: all)."""
    room = limit - reserve
    trimmed = dict(diagnostics)
    names = [what for what, _ in TRIM_STEPS[:dropped]]
    if names:
        trimmed["trimmed"] = f"{', '.join(names)} dropped: report over {limit} bytes"
    if _packed_size(trimmed) <= room:
        return trimmed, dropped
    for step, (what, keys) in enumerate(TRIM_STEPS[dropped:], dropped + 1):
        for key in keys:
            if key == "occupancy.vertices":
                parts = trimmed.get("occupancy") or []
                trimmed["occupancy"] = [
                    {k: v for k, v in part.items() if k != "vertices"} for part in parts
                ]
            else:
                trimmed.pop(key, None)
        names.append(what)
        trimmed["trimmed"] = f"{', '.join(names)} dropped: report over {limit} bytes"
        if _packed_size(trimmed) <= room:
            return trimmed, step
    return {"trimmed": f"all diagnostics dropped: report over {limit} bytes"}, len(TRIM_STEPS) + 1


@dataclasses.dataclass(slots=True)
class PendingReport:
    """A cycle whose monitor report is still to be built (after the robot's reply)."""

    peer: str
    request: Request
    reply: Reply  # as sent, without diagnostics
    sensor_t: float | None
    result: CycleResult | None  # None: no core result (a safe reply), no diagnostics
    diagnostics: dict[str, Any] | None  # already built for the robot's own reply
    reply_time: float  # [s] the device's time to build the reply (``Device.cycle``)


def compute_reply(
    core: AvoidanceCore,
    request: Request,
    sample: SensorSample,
    diagnostics: bool,
    peer: str = "replay",
    on_rejected: Callable[[InputError], None] | None = None,
) -> tuple[Reply, CycleResult | None]:
    """The reply to ``request`` given the sensor ``sample``; pure (no I/O, no clock).

    A sample that is not OK gives the safe reply with the sample's status; a core that
    rejects the input gives INPUT_REJECTED (and ``on_rejected(error)``, if given); dodge
    waypoints only if the request's flags allow them. The humans' horizon grows with the
    sample's ``age`` [s]. ``diagnostics``: compute ``result.diagnostics()`` into the
    reply. ``peer`` names the sender in the log.
    """
    if sample.status is not Status.OK:
        return Reply.safe(request.seq, sample.status), None
    try:
        result = core.cycle_for(request, sample.frame, frame_age=sample.age)
    except InputError as error:
        if on_rejected is not None:
            on_rejected(error)
        return Reply.safe(request.seq, Status.INPUT_REJECTED), None
    dodge = result.mode > 0 and bool(request.flags & Flags.DODGE_ENABLED)
    try:
        reply = Reply.of_dodge(
            request.seq,
            result.delta,
            result.dodge_step if dodge else (),
            result.waypoints[1] if dodge and result.mode == 2 else None,
            result.dodge_speed if dodge else 0.0,
            result.diagnostics() if diagnostics else None,
        )
    except LocalProtocolError as error:
        # The core produced something the wire cannot carry: a bug, answered safely.
        logger.error(
            "%s: request %d: the core's result does not fit a reply: %s", peer, request.seq, error
        )
        return Reply.safe(request.seq, Status.INTERNAL_ERROR), None
    return reply, result


class Monitor:
    """A monitoring subscriber as the device sees it: something to hand reports to.

    ``deliver(report)`` gets each ``CycleReport``, or with ``encoded`` its binary frame
    [bytes] (encoded once for all such monitors: a socket's subscriber); it must not
    block, and returns False when the subscriber cannot keep up (the server then closes
    it with SLOW_CONSUMER).
    """

    def __init__(self, name: str, deliver: Callable[[Any], bool], *, encoded: bool = False) -> None:
        self.name = name
        self.deliver = deliver
        self.encoded = encoded


class Device:
    """Sensor + core + monitors + recorder, shared by every session of one server."""

    def __init__(
        self,
        config: CellConfig,
        *,
        now: float,
        core: AvoidanceCore | None = None,
        recorder: Recorder | None = None,
    ) -> None:
        self.config = config
        self.core = core if core is not None else AvoidanceCore(config)
        self.sensor = make_sensor(config.sensor, now, latency=config.timing.sensor_latency)
        self.recorder = recorder
        self.monitors: list[Monitor] = []
        #: Cycles whose report is still to be built (``publish_next``), oldest first.
        self.pending_reports: collections.deque[PendingReport] = collections.deque()
        self.report_builds = 0  # reports built (diagnostics and encoding), for the tests
        self._trim_steps = 0  # TRIM_STEPS the last built report needed
        self._trimmed_reports = 0  # reports built with them since a step less was tried
        self.cycles = 0
        self.prewarms = 0
        self.last_cycle_at = -math.inf  # device clock of the last answered request [s]
        #: The field of each peer's last rejected request, while its requests keep being
        #: rejected (cleared by an accepted one).
        self._last_rejection: dict[str, str] = {}
        #: The sensor fault last said in the log ("" while there is none).
        self._sensor_fault = ""

    def cycle(self, request: Request, peer: str, now: float) -> Reply:
        """Answer one robot request received at ``now`` [s, device clock]."""
        self.last_cycle_at = now
        # Only for the monitors' reports: their "reply_time" [s].
        started = time.perf_counter() if self.monitors else 0.0
        sample = self.sensor.sample(request.t, now)
        if sample.fault != self._sensor_fault:
            self._log_sensor_fault(sample, request, peer)
        # Only the robot's own wish: a monitor's diagnostics are built after the reply
        # is sent (``publish_next``), never on the robot's reply path.
        result = None
        try:
            reply, result = compute_reply(
                self.core,
                request,
                sample,
                False,
                peer,
                lambda error: self._log_rejection(peer, request.seq, error),
            )
            if request.diagnostics and result is not None:
                # Capped as a monitor's are: with 8 humans they are 312 kB and 5 ms.
                diagnostics = self.build_diagnostics(result)
                reply = dataclasses.replace(reply, diagnostics=diagnostics)
        except Exception:
            # Last line of defence: no input may crash the daemon; the robot gets delta 0.
            logger.exception("%s: request %d failed", peer, request.seq)
            reply = Reply.safe(request.seq, Status.INTERNAL_ERROR)
        self.cycles += 1
        if self._last_rejection and reply.status is not Status.INPUT_REJECTED:
            self._last_rejection.pop(peer, None)
        frame = sample.frame
        if self.recorder is not None:
            self.recorder.write(
                {
                    "kind": "cycle",
                    "at": now,
                    "peer": peer,
                    "request": request.to_dict(),
                    "sensor_status": int(sample.status),
                    "frame": frame.to_dict() if frame is not None else None,
                    "frame_age": sample.age,
                    "reply": {**reply.to_dict(), "diagnostics": None},
                }
            )
        if self.monitors:
            if len(self.pending_reports) >= MAX_PENDING_REPORTS:
                self._publish(self.pending_reports.popleft(), build=False)
            self.pending_reports.append(
                PendingReport(
                    peer,
                    request,
                    dataclasses.replace(reply, diagnostics=None),
                    frame.t if frame is not None else None,
                    result,
                    reply.diagnostics,
                    time.perf_counter() - started,
                )
            )
        return reply

    def _log_sensor_fault(self, sample: SensorSample, request: Request, peer: str) -> None:
        # Once per fault while it lasts: a camera whose stamps run ahead would otherwise
        # be said every cycle; the replies' status says it each time anyway.
        self._sensor_fault = sample.fault
        if sample.fault:
            held = getattr(self.sensor, "frame", None)
            stamp = f"{held.t!r} s" if held is not None else "none"
            logger.warning(
                "sensor: %s (frame t %s, request %d of %s at t %r s): SENSOR_STALE "
                "(said once while it lasts)",
                sample.fault,
                stamp,
                request.seq,
                peer,
                request.t,
            )
        else:
            logger.info("sensor: the time stamp fault has cleared")

    def _log_rejection(self, peer: str, seq: int, error: InputError) -> None:
        # Once per peer and field in a row: a robot stuck on a bad value would otherwise
        # log every cycle (33 a second); the reply's status says it each time anyway.
        if self._last_rejection.get(peer) == error.field:
            logger.debug("%s: request %d rejected by the core: %s", peer, seq, error)
            return
        if len(self._last_rejection) >= MAX_REMEMBERED_REJECTIONS:
            self._last_rejection.clear()  # peers gone meanwhile: bounded, at worst said again
        self._last_rejection[peer] = error.field
        logger.warning(
            "%s: request %d rejected by the core: %s (said once while it lasts)", peer, seq, error
        )

    def prewarm(self, request: Request, now: float) -> bool:
        """A throwaway cycle on ``request`` (a session's last) at ``now`` [s, device
        clock], so that its next request finds the caches warm; True if it ran.

        After a few milliseconds idle the first cycle runs several times slower than a
        warm one (``bench cycle``: paced against back-to-back). Nothing of it is kept,
        recorded or published. Skipped when a request was answered within the last
        ``network.prewarm_lead``: the caches are warm then.
        """
        if now - self.last_cycle_at < self.config.network.prewarm_lead:
            return False
        sample = self.sensor.sample(request.t, now)
        if sample.status is not Status.OK:
            return False
        try:
            compute_reply(self.core, request, sample, diagnostics=False, peer="pre-warm")
        except Exception:  # the real request will meet the same error and report it
            logger.debug("pre-warm of request %d failed", request.seq, exc_info=True)
        self.prewarms += 1
        return True

    def build_diagnostics(self, result: CycleResult) -> dict[str, Any]:
        """``result``'s diagnostics in at most ``MAX_REPORT_BYTES`` (``trim_diagnostics``),
        built without what the last ones had to drop: that is most of their cost."""
        steps = min(self._trim_steps, len(TRIM_STEPS))
        self._trimmed_reports += 1
        if steps and self._trimmed_reports > TRIM_RETRY_REPORTS:
            steps -= 1  # the humans may have gone: try with a step less
            self._trimmed_reports = 0
        diagnostics = result.diagnostics(_omitted(steps))
        diagnostics, self._trim_steps = trim_diagnostics(
            diagnostics, MAX_REPORT_BYTES, steps, REPLY_TIME_BYTES
        )
        return diagnostics

    def publish_next(self) -> bool:
        """Build the oldest waiting cycle's report once (diagnostics trimmed to
        ``MAX_REPORT_BYTES``, encoded once) and hand it to every monitor; True if more
        wait. The server calls it after the robots' replies are written."""
        if self.pending_reports:
            self._publish(self.pending_reports.popleft(), build=True)
        return bool(self.pending_reports)

    def _publish(self, pending: PendingReport, build: bool) -> None:
        """Build and deliver ``pending``'s report; ``build`` False: without the
        diagnostics, saying so (the device fell behind on reports)."""
        if not self.monitors:
            return
        diagnostics = pending.diagnostics
        try:
            if not build and pending.result is not None:
                diagnostics = {
                    "trimmed": f"diagnostics skipped: over {MAX_PENDING_REPORTS} cycles "
                    "waiting for their report"
                }
            elif diagnostics is None and pending.result is not None:
                diagnostics = self.build_diagnostics(pending.result)
            if diagnostics is not None:  # a copy: the robot's own reply may hold them
                diagnostics = {**diagnostics, "reply_time": pending.reply_time}
            report = CycleReport(
                pending.peer, pending.request, pending.reply, pending.sensor_t, diagnostics
            )
            encoded = any(monitor.encoded for monitor in self.monitors)
            frame = binary.encode(report) if encoded else None
        except Exception:
            # A report is for watching: its failure must not stop the cycle or the others.
            logger.exception("monitor report of %s's request %d", pending.peer, pending.request.seq)
            return
        self.report_builds += 1
        self.publish(report, frame)

    def publish(self, report: CycleReport, frame: bytes | None = None) -> None:
        """Hand ``report`` (or to an ``encoded`` monitor its ``frame``, encoded here if
        None) to every monitor; drop the ones that cannot keep up."""
        for monitor in list(self.monitors):
            if monitor.encoded and frame is None:
                frame = binary.encode(report)
            if not monitor.deliver(frame if monitor.encoded else report):
                logger.warning("%s: monitor too slow, dropped", monitor.name)
                self.remove_monitor(monitor)

    def add_monitor(self, monitor: Monitor) -> None:
        """Start sending every cycle to ``monitor``."""
        self.monitors.append(monitor)

    def remove_monitor(self, monitor: Monitor) -> None:
        """Stop sending to ``monitor`` (idempotent); the last one gone, no report waits."""
        if monitor in self.monitors:
            self.monitors.remove(monitor)
        if not self.monitors:
            self.pending_reports.clear()

    def apply_skeleton(self, frame: SkeletonFrame, peer: str, now: float) -> Refusal | None:
        """Hold a camera frame from ``peer`` for the next cycles; or why not: not
        streaming (UNEXPECTED_MESSAGE), or its time stamp cannot be right (BAD_SKELETON,
        ``sensors`` module doc), the held frame unchanged."""
        sensor = self.sensor
        if not isinstance(sensor, LiveSensor):
            source = self.config.sensor.source
            return Refusal(
                Status.UNEXPECTED_MESSAGE,
                "not streaming",
                f"sensor.source is {str(source)!r}, not 'stream'",  # the YAML text, not the repr
            )
        refusal = sensor.apply(frame, now, peer)
        if refusal is None and self.recorder is not None:
            self.recorder.write(
                {"kind": "skeleton", "at": now, "peer": peer, "frame": frame.to_dict()}
            )
        return refusal

    def sensor_closed(self, peer: str) -> None:
        """A camera connection closed: its clock reference goes (a new one starts anew)."""
        if isinstance(self.sensor, LiveSensor):
            self.sensor.forget(peer)

    def close(self) -> None:
        """Flush and close the recording."""
        if self.recorder is not None:
            self.recorder.close()
