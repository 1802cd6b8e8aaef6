"""What a connection answers to each message, and what it says about a peer's errors.

``Answers`` is mixed into ``smartdevice.connection.Connection``: the connection reads
the bytes, takes the session's events in turns and writes what ``_handle`` returns; this
module decides what each event gets (the device's reply to a robot's request, a camera
frame taken or refused, a welcome, a monitor subscribed) and logs and records errors
once per interval per peer host (``Repeats``). It uses the connection's admission
(``limit``, ``_refused``, ``_record_open``), its pre-warm timer (``_schedule_prewarm``)
and its monitor (``_start_monitor``).
"""

from __future__ import annotations

import asyncio
import collections
import dataclasses
import logging
from typing import Any, Protocol

from protocol.errors import LocalProtocolError, RemoteProtocolError
from protocol.messages import Bye, Hello, Reply, Request, Skeleton, SkeletonAck, Subscribe, Welcome
from protocol.session import Session
from protocol.status import Status
from smartdevice.device import Device
from smartdevice.lograte import Repeats, bounded
from smartdevice.ports import PortKind
from smartdevice.recording import Recorder
from smartdevice.sensors import Refusal

#: The server's logger: the sessions' lines are the server's, as before the split
#: (operators' filters and the log format name "smartdevice.server").
logger = logging.getLogger("smartdevice.server")


class AnswersOwner(Protocol):
    """What the answers use of the server (``smartdevice.server.DeviceServer``)."""

    device: Device
    handshaking: dict[PortKind, dict[Any, None]]
    error_repeats: Repeats

    @property
    def recorder(self) -> Recorder | None:
        """The device's recorder (None: not recording)."""

    def in_use(self, port_kind: PortKind) -> int:
        """Established sessions on the ``port_kind`` port [-]."""

    def tell_untold_later(self) -> None:
        """Tell the error counts kept quiet once their interval is over."""


class Answers:
    """A connection's answers to its session's events, and its error lines and records."""

    # The connection's state these methods read and keep (set in Connection.__init__).
    server: AnswersOwner
    loop: asyncio.AbstractEventLoop
    session: Session | None
    port_kind: PortKind
    peer: str
    host: str
    refusing: bool
    _established: bool
    _reply_status: Status | None
    _skeleton_fault: str
    _trace: collections.deque[bytes]

    def _handle_failed(self, event: object, now: float) -> bytes:
        """Log and record (once per interval per peer host) and answer a message whose
        handling raised."""
        seq = getattr(event, "seq", None)
        seq = seq if isinstance(seq, int) else None
        what = f"{type(event).__name__}{f' {seq}' if seq is not None else ''}"
        error = RemoteProtocolError(Status.INTERNAL_ERROR, f"{what}: the device failed", seq=seq)
        untold = self.server.error_repeats.say((self.host, Status.INTERNAL_ERROR), now)
        if untold is None:
            self.server.tell_untold_later()
            return self._internal_error(error)
        more = self._untold_text(untold)
        logger.exception("%s: %s failed; answered INTERNAL_ERROR%s", self.peer, what, more)
        # What was sent: this error, also where a cycle record already holds a reply.
        sent = f"{error.message}; this error was sent, not a reply recorded for it{more}"
        if (recorder := self.server.recorder) is not None:
            recorder.error(self.peer, now, Status.INTERNAL_ERROR, sent)
        return self._internal_error(error)

    def _internal_error(self, error: RemoteProtocolError | None) -> bytes:
        """The bytes of an INTERNAL_ERROR answer (b"" if even that cannot be built)."""
        assert self.session is not None
        if error is None:
            error = RemoteProtocolError(Status.INTERNAL_ERROR, "the device failed", fatal=True)
        try:
            return self.session.error_reply(error)
        except Exception:  # nothing more to say: the close says it
            logger.exception("%s: the error reply failed too", self.peer)
            return b""

    def _handle(self, event: object, now: float) -> bytes:
        session, device = self.session, self.server.device
        assert session is not None
        if isinstance(event, Hello):
            # Counted before it leaves the handshake: the others' places, not its own.
            if not self.refusing and self.server.in_use(self.port_kind) >= self.limit:
                self.refusing = True  # the room went to others while it was handshaking
                self._refused(now)
            self.server.handshaking[self.port_kind].pop(self, None)
            if self.refusing:
                return session.send(Welcome(status=Status.TOO_MANY_CLIENTS))
            dialect = session.dialect.value if session.dialect else "?"
            logger.info("%s: handshake done (%s dialect)", self.peer, dialect)
            self._established = True
            self._record_open(now)  # if the flood kept its "connected" quiet
            return session.send(Welcome())
        if isinstance(event, Request) and self.port_kind == PortKind.ROBOT:
            answer = device.cycle(event, self.peer, now)
            if answer.status is not self._reply_status:
                self._log_status_change(answer.status)
            reply = self._send_reply(answer, now)
            self._schedule_prewarm(event, now)
            return reply
        if isinstance(event, Skeleton) and self.port_kind == PortKind.SENSOR:
            # Only the sensor port (its own allowlist): whoever sends frames decides
            # what the device sees, so a robot port's peer may not.
            refusal = device.apply_skeleton(event.frame, self.peer, now)
            if refusal is not None:
                return self._refuse_skeleton(refusal, event.seq, now)
            self._skeleton_fault = ""
            if event.ack:
                return session.send(SkeletonAck(event.seq, event.frame.t))
            return b""
        if isinstance(event, Subscribe) and self.port_kind == PortKind.ROBOT:
            self._start_monitor()
            return b""
        if isinstance(event, Bye):
            return b""
        what = f"{type(event).__name__} on the {self.port_kind} port"
        if isinstance(event, Skeleton):
            what += " (skeleton frames go to the sensor port, sensor.stream_port)"
        return self._refuse(Status.UNEXPECTED_MESSAGE, what, now)

    def _send_reply(self, reply: Reply, now: float) -> bytes:
        """The bytes of ``reply``; diagnostics the wire cannot carry (beyond
        ``MAX_FRAME_SIZE``) are replaced by a note saying why, so that the robot gets its
        values and the recording (which leaves diagnostics out) says what was sent."""
        assert self.session is not None
        try:
            return self.session.send(reply, self.loop.time())
        except LocalProtocolError as error:
            if reply.diagnostics is None:
                raise  # the reply itself cannot be sent: answered INTERNAL_ERROR
            why = f"diagnostics left out: {bounded(error.message)}"
            if self.server.error_repeats.say((self.host, error.status), now) is not None:
                logger.warning("%s: reply %d: %s", self.peer, reply.seq, why)
            else:
                self.server.tell_untold_later()
            omitted = dataclasses.replace(reply, diagnostics={"omitted": why})
            return self.session.send(omitted, self.loop.time())

    def _log_status_change(self, status: Status) -> None:
        """Say when this robot's replies change status (a stale camera, its return):
        once per change, not per cycle."""
        before, self._reply_status = self._reply_status, status
        if before is None and status is Status.OK:
            return  # the usual start
        was = f" (were {before.name})" if before is not None else ""
        level = logging.INFO if status is Status.OK else logging.WARNING
        logger.log(level, "%s: replies now %s (status %d)%s", self.peer, status.name, status, was)

    def _refuse_skeleton(self, refusal: Refusal, seq: int, now: float) -> bytes:
        """Answer a frame the device did not take; say so once while the fault lasts
        (a camera whose clock runs ahead would be refused 30 times a second)."""
        assert self.session is not None
        error = RemoteProtocolError(refusal.status, refusal.reason, seq=seq)
        if refusal.fault != self._skeleton_fault:
            self._skeleton_fault = refusal.fault
            logger.warning(
                "%s: skeleton frame %d refused: %s (said once while it lasts)",
                self.peer,
                seq,
                error,
            )
        else:
            logger.debug("%s: skeleton frame %d refused: %s", self.peer, seq, bounded(str(error)))
        untold = self.server.error_repeats.say((self.host, error.status), now)
        if untold is not None:  # a camera refused 30 times a second: recorded once a second
            reason = bounded(error.message) + self._untold_text(untold)
            if (recorder := self.server.recorder) is not None:
                recorder.error(self.peer, now, error.status, reason)
        else:
            self.server.tell_untold_later()
        return self.session.error_reply(error)

    def _refuse(self, status: Status, reason: str, now: float) -> bytes:
        assert self.session is not None
        error = RemoteProtocolError(status, reason)
        self._log_error(error, now)
        return self.session.error_reply(error)

    def _log_error(self, error: RemoteProtocolError, now: float) -> None:
        """Log and record ``error`` (its reason bounded), once per ``ERROR_LOG_INTERVAL``
        per peer host and status; the next one said counts the ones that were not."""
        untold = self.server.error_repeats.say((self.host, error.status), now)
        if untold is None:
            self.server.tell_untold_later()  # counted: told with the next one, or then
            return
        more = self._untold_text(untold)
        closed = " (connection closed)" if error.fatal else ""
        logger.warning("%s: %s%s%s", self.peer, bounded(str(error)), closed, more)
        if error.fatal:
            logger.warning("%s: last bytes received: %r", self.peer, list(self._trace))
        if (recorder := self.server.recorder) is not None:
            recorder.error(self.peer, now, error.status, bounded(error.message) + more)

    def _untold_text(self, untold: int) -> str:
        if not untold:
            return ""
        return f" (said {untold} more times from {self.host}, not logged)"
