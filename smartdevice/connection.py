"""One connection of the device's server: a transport's bytes into ``protocol.Session``.

One ``Connection`` (an ``asyncio.Protocol``) per socket. Bytes arrive in
``data_received``, go into the connection's session, and each event is answered at
once (a robot request is computed inline: the robot drives the cycle; a burst, a few
per turn of the loop); the answer is written before the callback returns. Callbacks
instead of stream tasks: no task
wake-up, read future or timeout object per message, which is a tenth of a cycle.

Nothing a peer sends can block another session: a burst of messages is answered
``MESSAGES_PER_TURN`` at a time, at most one request and ``TURN_BUDGET`` per turn, the
connection's reading paused until the rest are answered in later turns of the loop
(after the other sessions' requests that arrived meanwhile); monitors' reports are
built after the robots' replies are written, one per turn at low priority, once for
all monitors, trimmed to ``device.MAX_REPORT_BYTES``; a monitor that sends nothing
within ``limits.MONITOR_TIMEOUT`` is closed; a session's deadline is one timer per connection
(re-armed only when it fires), a peer that does not read is paused and aborted after
``WRITE_TIMEOUT``, a monitor's backlog is bounded by ``MONITOR_BUFFER_BYTES``, and only
complete messages restart a session's idle clock.

The listening server (``smartdevice.server.DeviceServer``) owns the sockets, the places
and the queues; a connection sees it through ``Owner``. What each message gets, and the
lines and records of a peer's errors, are ``smartdevice.answers``.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import logging
import time
from typing import Protocol

from protocol import limits
from protocol.errors import LocalProtocolError, RemoteProtocolError
from protocol.messages import NEED_DATA, ConnectionClosed, ErrorMessage, Request
from protocol.session import Dialect, Session, Side, State
from protocol.status import Status
from smartdevice.answers import Answers, AnswersOwner
from smartdevice.config import CellConfig
from smartdevice.device import Monitor
from smartdevice.lograte import bounded
from smartdevice.ports import PortKind

#: The server's logger: the sessions' lines are the server's, as before the split
#: (operators' filters and the log format name "smartdevice.server").
logger = logging.getLogger("smartdevice.server")

#: Received chunks kept per connection and logged when its session faults: the bytes
#: that led to a fatal error, for the flight recorder's "what did it send".
TRACE_CHUNKS = 8

#: Bytes of each traced chunk kept [bytes].
TRACE_CHUNK_BYTES = 256

#: Longest wait for a peer to take our bytes [s]: a robot that does not read its replies
#: for this long is gone; the socket buffers absorb ordinary jitter.
WRITE_TIMEOUT = 1.0

#: Unsent bytes a monitoring subscriber may have pending [bytes]: ~100 reports with full
#: diagnostics, seconds of one robot; beyond that it is too slow and is closed
#: (SLOW_CONSUMER) rather than let its backlog grow or slow the cycle.
MONITOR_BUFFER_BYTES = 8 * 1024 * 1024

#: Messages answered per connection in one turn of the event loop: a robot sends one
#: request and waits for its reply, so more than one at a time is a burst (a 1 MB read
#: holds ~10 000 requests, seconds of cycles); the rest wait for the next turns, after
#: the other sessions' callbacks. Of these at most one is a request: one in flight per
#: session, so a pipelining peer waits for itself, not the other robots for it.
MESSAGES_PER_TURN = 4

#: Time one connection's turn may take [s]: a turn that has spent it answers no more
#: messages (a 1 MiB frame costs milliseconds to decode); the rest of the backlog waits
#: for later turns, reading paused. A tenth of the robots' 25 ms read timeout.
TURN_BUDGET = 0.0025

#: Share of the loop's time one session's backlog may take [-]: a backlog turn that took
#: T > TURN_BUDGET waits T * (1 / share - 1) before it queues again, so a peer pipelining
#: costly requests (5 ms with diagnostics of 8 humans) is slowed to it, not the other
#: robots; cheaper turns queue at once (a burst of plain requests, round robin).
BACKLOG_SHARE = 0.25

#: Longest such wait [s]: well within the idle timeout (1 s default), which the waiting
#: messages, received but not yet taken, do not restart.
MAX_BACKLOG_WAIT = 0.2

#: Most camera connections on the sensor port: one or two cameras and a simulator.
MAX_SENSOR_CLIENTS = 4

#: Refused connections held at once, each only long enough to send the refusal: a flood
#: of connections beyond max_clients is closed without a word.
MAX_PENDING_REFUSALS = 8

#: Connections still in their handshake held at once, per port (as OpenSSH's
#: MaxStartups): a robot handshakes within milliseconds of connecting, and 32 leaves room
#: for a whole cell connecting at once (robots, cameras, monitors). When they are all
#: taken, a newcomer replaces the oldest: a flood of idle connections can delay nobody
#: by more than the 32 connections behind it. Established sessions are never replaced.
MAX_HANDSHAKING = 32


#: How long a refused peer gets to send its hello, so the refusal is in its dialect [s].
REFUSAL_GRACE = 0.5

#: Warm-up cycles before a session's next expected request, at ``prewarm_lead`` and then
#: at ``prewarm_lead / 2``: the second finds the caches half warm and leaves them warm
#: (bench cycle, 1 human, paced: p99 1.21-1.38 ms with two against 1.53-1.60 ms with one).
PREWARM_STEPS = 2

#: Longest request interval that still counts as a control loop to pre-warm for [s]:
#: a robot sends every 30 ms (2 ms on a 500 Hz frame); slower than this is not a loop.
MAX_PREWARM_PERIOD = 0.2


class Owner(AnswersOwner, Protocol):
    """What a connection uses of its server (``smartdevice.server.DeviceServer``): what
    its answers use, and the admission counts and queues."""

    config: CellConfig
    closing: bool
    connections: set[Connection]
    refusals: int
    handshaking: dict[PortKind, dict[Connection, None]]

    def allowed(self, peer_host: str, port_kind: PortKind = PortKind.ROBOT) -> bool:
        """Whether ``peer_host`` may connect to the ``port_kind`` port."""

    def say_connection(self, what: str, now: float) -> bool:
        """Whether to log this connection line (else it is counted)."""

    def queue_turn(self, connection: Connection) -> QueuedTurn:
        """Queue ``connection``'s next turn."""

    def schedule_reports(self) -> None:
        """Build the waiting monitor reports at low priority."""


def _peer_name(address: object) -> str:
    if isinstance(address, tuple) and len(address) >= 2:
        return f"{address[0]}:{address[1]}"
    return str(address)


class QueuedTurn:
    """A connection's place in the server's queue of backlogs (``queue_turn``)."""

    __slots__ = ("connection", "cancelled")

    def __init__(self, connection: Connection) -> None:
        self.connection = connection
        self.cancelled = False

    def cancel(self) -> None:
        """Leave the queue (its turn is skipped)."""
        self.cancelled = True


class Connection(Answers, asyncio.Protocol):
    """One accepted connection: admission, its session, its turns, its timers; what it
    answers to each message is ``Answers``'."""

    def __init__(self, server: Owner, port_kind: PortKind) -> None:
        self.server = server
        self.port_kind = port_kind
        self.loop = asyncio.get_running_loop()
        self.peer = "?"
        self.host = ""  # the peer's address without the port (its errors are counted so)
        self.transport: asyncio.Transport | None = None
        self.session: Session | None = None
        self.refusing = False
        self.monitor: Monitor | None = None
        self.closed: asyncio.Future[None] = self.loop.create_future()
        self._deadline_timer: asyncio.TimerHandle | None = None
        self._write_timer: asyncio.TimerHandle | None = None
        self._prewarm_timer: asyncio.TimerHandle | None = None
        # Answers the rest of a burst: a place in the server's queue, or a timer (its
        # last turn's cost) before it gets one.
        self._next_turn: QueuedTurn | asyncio.TimerHandle | None = None
        self._turn_cost = 0.0  # of the last turn [s]
        self._writing_paused = False
        self._last_request_at: float | None = None  # loop clock [s]
        self._reply_status: Status | None = None  # of the last reply to a request
        self._skeleton_fault = ""  # the refusal of this camera's frames last logged
        self._trace: collections.deque[bytes] = collections.deque(maxlen=TRACE_CHUNKS)
        self._open_recorded = False  # its "open" record is in the recording
        self._evicted = ""  # why it was closed to make room for a newcomer
        self._established = False  # welcomed: its lines are always said

    # ----------------------------------------------------------------- admission

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        """Admit (or refuse) the peer and set up its session."""
        assert isinstance(transport, asyncio.Transport)
        self.transport = transport
        address = transport.get_extra_info("peername")
        self.peer = _peer_name(address)
        server = self.server
        host = address[0] if isinstance(address, tuple) else ""
        self.host = host
        now = self.loop.time()
        if server.closing or not server.allowed(host, self.port_kind):
            why = "closing" if server.closing else f"not in the {self.port_kind} port's allowlist"
            if server.say_connection("refused", now):
                logger.warning("%s: refused (%s)", self.peer, why)
            transport.abort()  # not recorded: anyone could grow the recording at any rate
            return
        network = server.config.network
        self.refusing = server.in_use(self.port_kind) >= self.limit
        if self.refusing and server.refusals >= MAX_PENDING_REFUSALS:
            if server.say_connection("refused", now):
                logger.warning("%s: refused (too many clients, no room to say so)", self.peer)
            transport.abort()
            return  # a flood: not one record per connection
        self.session = Session(
            Side.DEVICE,
            now=self.loop.time(),
            handshake_timeout=REFUSAL_GRACE if self.refusing else network.handshake_timeout,
            idle_timeout=network.idle_timeout,
            monitor_timeout=limits.MONITOR_TIMEOUT,
        )
        server.connections.add(self)
        if self.refusing:
            self._refused(now)
        else:
            handshaking = server.handshaking[self.port_kind]
            if len(handshaking) >= MAX_HANDSHAKING:
                next(iter(handshaking)).evict(now)  # the oldest (dicts keep their order)
            handshaking[self] = None
            if server.say_connection("connected", now):
                logger.info("%s: connected on the %s port", self.peer, self.port_kind)
                self._record_open(now)
        self._arm_deadline()

    @property
    def limit(self) -> int:
        """Most established sessions on this connection's port [-]."""
        if self.port_kind == PortKind.ROBOT:
            return self.server.config.network.max_clients
        return MAX_SENSOR_CLIENTS

    def _refused(self, now: float) -> None:
        """Say (and record) that this peer is refused for want of room."""
        self.server.refusals += 1
        why = f"max {self.limit} clients on the {self.port_kind} port"
        if self.server.say_connection("refused", now):
            logger.warning("%s: refused (%s)", self.peer, why)
            if (recorder := self.server.recorder) is not None:
                recorder.session(
                    self.peer, now, "refused", self.port_kind, Status.TOO_MANY_CLIENTS, why
                )

    def _record_open(self, now: float) -> None:
        if not self._open_recorded:
            self._open_recorded = True
            if (recorder := self.server.recorder) is not None:
                recorder.session(self.peer, now, "open", self.port_kind, None, "")

    def evict(self, now: float) -> None:
        """Close this connection, the oldest still in its handshake, to make room for a
        newcomer; it is told TOO_MANY_CLIENTS where its dialect can say so."""
        self.server.handshaking[self.port_kind].pop(self, None)
        self._evicted = f"replaced by a newcomer: {MAX_HANDSHAKING} connections in the handshake"
        session = self.session
        if session is not None and session.dialect is not None and session.state is State.HANDSHAKE:
            error = RemoteProtocolError(Status.TOO_MANY_CLIENTS, self._evicted, fatal=True)
            self._write(session.error_reply(error))
        if self.server.say_connection("evicted", now):
            logger.warning("%s: closed (%s)", self.peer, self._evicted)
        self._close()

    # ----------------------------------------------------------------- input

    def data_received(self, data: bytes) -> None:
        """Feed the session, answer every complete message, write the answers."""
        self._feed(data)

    def eof_received(self) -> bool:
        """The peer closed its end: a half message is an error, then we close."""
        self._feed(b"")
        return False

    def _feed(self, data: bytes) -> None:
        session, transport = self.session, self.transport
        if session is None or transport is None or session.state is State.CLOSED:
            return
        now = self.loop.time()
        self._trace.append(data[:TRACE_CHUNK_BYTES])
        try:
            session.receive_data(data, now)
        except RemoteProtocolError as error:
            self._log_error(error, now)
            self._write(session.error_reply(error))
            self._after_turn(more=False)
            return
        if self._next_turn is None:  # else a turn is scheduled and will get to it
            self._turn()

    def _turn(self) -> None:
        """Answer up to ``MESSAGES_PER_TURN`` messages; schedule a next turn if more wait."""
        self._next_turn = None
        session, transport = self.session, self.transport
        if session is None or transport is None or transport.is_closing():
            return
        started = time.perf_counter()
        out, more = self._answer(self.loop.time(), MESSAGES_PER_TURN, one_request=True)
        self._write(out)
        self._turn_cost = time.perf_counter() - started
        # The reply is on its way: the monitors' reports are built after it, at the back
        # of the loop's queue.
        self.server.schedule_reports()
        self._after_turn(more)

    def _queue_turn(self) -> None:
        self._next_turn = self.server.queue_turn(self)

    def _after_turn(self, more: bool) -> None:
        session, transport = self.session, self.transport
        assert session is not None and transport is not None
        if session.state is State.CLOSED:
            self._close()
            return
        if more:
            # Read no more of this peer until its backlog is answered: bounded buffers.
            transport.pause_reading()
            if not self._writing_paused:
                cost = self._turn_cost
                if cost > TURN_BUDGET:
                    wait = min(MAX_BACKLOG_WAIT, cost * (1.0 / BACKLOG_SHARE - 1.0))
                    self._next_turn = self.loop.call_later(wait, self._queue_turn)
                else:
                    self._next_turn = self.server.queue_turn(self)
        elif not self._writing_paused and not transport.is_closing():
            transport.resume_reading()
        timer = self._deadline_timer
        deadline = session.deadline()
        if timer is not None and deadline is not None and deadline < timer.when():
            timer.cancel()  # e.g. the handshake's deadline was later than the idle one
            self._deadline_timer = None
        self._arm_deadline()

    def _answer(
        self, now: float, limit: int | None = None, one_request: bool = False
    ) -> tuple[bytes, bool]:
        """Take up to ``limit`` (None: all) of the session's events; return the bytes
        that answer them and whether more may be waiting. ``one_request``: a turn,
        which ends after one request or once it has taken ``TURN_BUDGET``."""
        session = self.session
        assert session is not None
        out = bytearray()
        taken = 0
        started = time.perf_counter()
        while limit is None or taken < limit:
            if one_request and taken and time.perf_counter() - started > TURN_BUDGET:
                break
            taken += 1
            try:
                event = session.next_event()
            except RemoteProtocolError as error:
                self._log_error(error, now)
                out += session.error_reply(error)
                continue
            except Exception:
                # A bug reading the peer's bytes: the session's state is unknown, so this
                # connection ends (with a word where the dialect has one); the others go on.
                if self.server.error_repeats.say((self.host, Status.INTERNAL_ERROR), now) is None:
                    self.server.tell_untold_later()
                else:
                    logger.exception("%s: reading a message failed; connection closed", self.peer)
                    if (recorder := self.server.recorder) is not None:
                        recorder.error(
                            self.peer, now, Status.INTERNAL_ERROR, "reading a message failed"
                        )
                out += self._internal_error(None)
                self._close()
                return bytes(out), False
            if event is NEED_DATA or isinstance(event, ConnectionClosed):
                return bytes(out), False
            try:
                out += self._handle(event, now)
            except Exception:
                # Each message its own error boundary: this one is answered with an error,
                # the messages behind it, this connection and the others go on.
                out += self._handle_failed(event, now)
            if one_request and isinstance(event, Request):
                # The next request (if any) in a later turn, after the others' callbacks;
                # nothing buffered: nothing waits (a robot's usual case, no extra turn).
                return bytes(out), session.buffered > 0
        return bytes(out), True

    # ----------------------------------------------------------------- output

    def _write(self, data: bytes) -> None:
        transport = self.transport
        if data and transport is not None and not transport.is_closing():
            transport.write(data)

    def pause_writing(self) -> None:
        """The peer does not read: stop reading it too, and give it WRITE_TIMEOUT."""
        self._writing_paused = True
        if self._next_turn is not None:  # its backlog waits until it reads again
            self._next_turn.cancel()
            self._next_turn = None
        if self.transport is not None and not self.transport.is_closing():
            self.transport.pause_reading()
        if self._write_timer is None:
            self._write_timer = self.loop.call_later(WRITE_TIMEOUT, self._stalled)

    def resume_writing(self) -> None:
        """The peer reads again: go on with its backlog, or read it again."""
        self._writing_paused = False
        if self._write_timer is not None:
            self._write_timer.cancel()
            self._write_timer = None
        if self.transport is not None and not self.transport.is_closing():
            self._next_turn = self._next_turn or self.server.queue_turn(self)

    def _stalled(self) -> None:
        logger.warning("%s: does not read what we send; connection aborted", self.peer)
        if self.transport is not None:
            self.transport.abort()

    # ----------------------------------------------------------------- time and end

    def _schedule_prewarm(self, request: Request, now: float) -> None:
        """Warm the caches ``prewarm_lead`` before this session's next expected request.

        The next request is expected one interval after this one (a robot's cycle is
        periodic). Intervals shorter than two leads keep the caches warm by themselves.
        A request (of any session) that arrives during a warm-up waits for it and then
        runs warm: at worst about what it would have cost cold.
        """
        lead = self.server.config.network.prewarm_lead
        last, self._last_request_at = self._last_request_at, now
        if lead <= 0.0 or last is None:
            return
        period = now - last
        if not 2.0 * lead <= period <= MAX_PREWARM_PERIOD:
            return
        if self._prewarm_timer is not None:
            self._prewarm_timer.cancel()
        expected = now + period
        self._prewarm_timer = self.loop.call_at(
            expected - lead, self._prewarm, request, expected, PREWARM_STEPS
        )

    def _prewarm(self, request: Request, expected: float, steps: int) -> None:
        """Warm-up ``steps`` of ``PREWARM_STEPS``; each next one halves the lead."""
        self._prewarm_timer = None
        session = self.session
        if session is None or session.state is not State.RUNNING:
            return
        if not self.server.device.prewarm(request, self.loop.time()):
            return  # another request keeps the caches warm
        lead = self.server.config.network.prewarm_lead * 0.5 ** (PREWARM_STEPS - steps + 1)
        if steps > 1 and self.loop.time() < expected - lead:
            self._prewarm_timer = self.loop.call_at(
                expected - lead, self._prewarm, request, expected, steps - 1
            )

    def _arm_deadline(self) -> None:
        """One timer per connection, at the session's deadline (None: no timer)."""
        if self.session is None or self._deadline_timer is not None:
            return
        deadline = self.session.deadline()
        if deadline is not None:
            self._deadline_timer = self.loop.call_at(deadline, self._on_deadline)

    def _on_deadline(self) -> None:
        self._deadline_timer = None
        session = self.session
        if session is None or session.state is State.CLOSED:
            return
        # The deadline only moves later as messages arrive: re-arm instead of timing out.
        session.handle_timeout(self.loop.time())
        if session.state is State.CLOSED:
            self._answer(self.loop.time())  # drains the closed session
            if session.dialect is Dialect.BINARY and session.close_status is not None:
                # A Python peer learns why (a robot's script has stopped reading by now).
                timeout = RemoteProtocolError(session.close_status, session.close_reason)
                self._write(session.error_reply(timeout))
            self._close()
        else:
            self._arm_deadline()

    def _close(self) -> None:
        """Close after the pending answers are sent (abort if they never can be)."""
        if self.transport is not None and not self.transport.is_closing():
            self.transport.close()
            if self.transport.get_write_buffer_size() and self._write_timer is None:
                self._write_timer = self.loop.call_later(WRITE_TIMEOUT, self._stalled)

    def goodbye(self, status: Status) -> None:
        """Tell a binary peer why it is being closed, then close the connection."""
        transport = self.transport
        if transport is None or transport.is_closing():
            return
        if transport.get_write_buffer_size() > 0:
            transport.abort()  # a peer that does not read would keep a close waiting
            return
        session = self.session
        if session is not None and session.dialect is Dialect.BINARY:
            if session.state is State.RUNNING:
                with contextlib.suppress(LocalProtocolError):
                    transport.write(session.send(ErrorMessage(status, status.name.lower())))
        transport.close()

    def connection_lost(self, exc: Exception | None) -> None:
        """Forget the connection: timers, monitor, admission count."""
        for timer in (
            self._deadline_timer,
            self._write_timer,
            self._prewarm_timer,
            self._next_turn,
        ):
            if timer is not None:
                timer.cancel()
        if self.monitor is not None:
            self.server.device.remove_monitor(self.monitor)
        if self.port_kind == PortKind.SENSOR:
            self.server.device.sensor_closed(self.peer)
        self.server.handshaking[self.port_kind].pop(self, None)
        if self in self.server.connections:
            self.server.connections.discard(self)
            if self.refusing:
                self.server.refusals -= 1
            session = self.session
            status = session.close_status if session is not None else None
            if self._evicted:
                text = self._evicted  # said when it was evicted
            elif status is None and exc is not None:
                text = f"connection lost: {exc}"
            else:
                name = status.name if status is not None else "closed by the device"
                reason = session.close_reason if session is not None else ""
                text = bounded(f"{name}: {reason}" if reason else name)
            now = self.loop.time()
            if not self._evicted and (
                self._established or self.server.say_connection("closed", now)
            ):
                logger.info("%s: closed (%s)", self.peer, text)
            if self._open_recorded:
                if (recorder := self.server.recorder) is not None:
                    recorder.session(self.peer, now, "closed", self.port_kind, status, text)
        if not self.closed.done():
            self.closed.set_result(None)

    # ----------------------------------------------------------------- monitors

    def _start_monitor(self) -> None:
        if self.monitor is not None:
            return

        def deliver(frame: bytes) -> bool:
            transport, session = self.transport, self.session
            if transport is None or session is None or transport.is_closing():
                return False
            if session.state is not State.RUNNING:
                return False  # the session closed meanwhile
            if transport.get_write_buffer_size() > MONITOR_BUFFER_BYTES:
                logger.warning(
                    "%s: monitor backlog beyond %d bytes: SLOW_CONSUMER, closed",
                    self.peer,
                    MONITOR_BUFFER_BYTES,
                )
                # After its backlog, the status says why; a peer that never reads it is
                # aborted after WRITE_TIMEOUT (``_close``).
                with contextlib.suppress(LocalProtocolError):
                    why = f"monitor backlog beyond {MONITOR_BUFFER_BYTES} bytes"
                    transport.write(session.send(ErrorMessage(Status.SLOW_CONSUMER, why)))
                self._close()
                return False
            transport.write(frame)  # one encoding for all monitors (binary dialect only)
            return True

        self.monitor = Monitor(self.peer, deliver, encoded=True)
        self.server.device.add_monitor(self.monitor)
        logger.info("%s: subscribed to every cycle", self.peer)
