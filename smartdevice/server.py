"""The asyncio server: a thin adapter between sockets, ``protocol.Session`` and ``Device``.

The listening sockets and what they share: one ``smartdevice.connection.Connection``
(an ``asyncio.Protocol``: the session, its turns, answers and timers) per socket; here
the places, the queue of backlogs, the monitors' reports and the flood's log lines.

Admission: a place among ``max_clients`` is taken at the handshake, not at the connect;
at most ``MAX_HANDSHAKING`` connections wait in their handshake per port, a newcomer
replacing the oldest of them (never an established session), so that a flood of idle
connections cannot keep a robot out. A flood's connection lines and a peer's repeated
errors are said about once a second, with a count (``smartdevice.lograte``).

Ports: the robot port (``network.port``; robots in ASCII, Python peers in binary,
monitors subscribe here) and, with ``sensor.source: stream``, the sensor port
(``sensor.stream_port``; camera processes push skeleton frames in binary).

Shutdown (``close``): stop accepting, tell binary peers SHUTTING_DOWN, close every
transport, wait for them up to ``SHUTDOWN_GRACE`` and abort the rest, then
``wait_closed`` (on Python 3.12+ it waits for every client: they are gone by then).
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import ipaddress
import logging
import signal
import socket
from collections.abc import Callable

from protocol.status import Status
from smartdevice.config import GUARANTEES, CellConfig, SensorSource
from smartdevice.connection import Connection, QueuedTurn
from smartdevice.device import Device
from smartdevice.errors import ServerError
from smartdevice.eventloop import wait_for_signal
from smartdevice.lograte import Flood, Repeats
from smartdevice.ports import PortKind
from smartdevice.recording import Recorder

logger = logging.getLogger(__name__)

#: Connection lines (connected, refused, evicted, closed before the handshake) logged
#: per ``CONNECTION_LOG_INTERVAL`` at most; a flood's others are counted and told in one
#: line per interval (established robots' lines are always said).
CONNECTION_LINES_PER_INTERVAL = 20

#: The interval of ``CONNECTION_LINES_PER_INTERVAL`` [s].
CONNECTION_LOG_INTERVAL = 1.0

#: Shortest interval between two log lines (and error records) of the same status from
#: the same peer host [s]: a peer sending bad messages as fast as it can is said once a
#: second, with the count of the rest, instead of once per message.
ERROR_LOG_INTERVAL = 1.0

#: Peer hosts whose errors are counted at once (``Repeats``): bounds the memory a flood of
#: addresses can take; a forgotten one is said again at once.
MAX_COUNTED_PEERS = 256

#: How long a shutdown waits for the connections to close before aborting them [s]
#: (the whole exit must fit in 2 s).
SHUTDOWN_GRACE = 1.0


#: Hosts that mean "every address of both families": asyncio binds ``::`` IPv6-only
#: (it sets IPV6_V6ONLY), which would refuse every IPv4 robot while the log says it serves.
DUAL_STACK_HOSTS = frozenset({"::"})


def _dual_stack_socket(host: str, port: int, reuse_port: bool) -> socket.socket:
    """A listening IPv6 socket on ``host``:``port`` that also takes IPv4 peers (seen as
    ``::ffff:a.b.c.d``); OSError if the machine has no IPv6 or the port is taken."""
    sock = socket.socket(socket.AF_INET6, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 0)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as create_server does
        if reuse_port:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        sock.bind((host, port))
        sock.listen(100)  # asyncio's default backlog
        sock.setblocking(False)
    except OSError:
        sock.close()
        raise
    return sock


async def _listen(
    loop: asyncio.AbstractEventLoop,
    factory: Callable[[], asyncio.Protocol],
    host: str,
    port: int,
    reuse_port: bool = False,
) -> asyncio.Server:
    """``loop.create_server`` on ``host``:``port``, dual-stack for ``DUAL_STACK_HOSTS``."""
    if host in DUAL_STACK_HOSTS:
        return await loop.create_server(factory, sock=_dual_stack_socket(host, port, reuse_port))
    return await loop.create_server(factory, host, port, reuse_port=reuse_port or None)


class DeviceServer:
    """The daemon: robot port, optional sensor port, the shared ``Device``.

    ``host``/``port``/``sensor_port`` override the config (0 = any free port; read the
    bound ports back from ``port`` and ``sensor_port`` after ``start``). ``reuse_port``:
    bind the robot port with SO_REUSEPORT, so that worker processes share it.
    """

    def __init__(
        self,
        config: CellConfig,
        device: Device,
        *,
        host: str | None = None,
        port: int | None = None,
        sensor_port: int | None = None,
        reuse_port: bool = False,
    ) -> None:
        self.config = config
        self.reuse_port = reuse_port  # several worker processes share the robot port
        self.device = device
        self.host = host if host is not None else config.network.host
        self._port = port if port is not None else config.network.port
        self._sensor_port = sensor_port if sensor_port is not None else config.sensor.stream_port
        self.allowlists = {
            kind: tuple(ipaddress.ip_network(entry, strict=False) for entry in entries)
            for kind, entries in (
                (PortKind.ROBOT, config.network.allowlist),
                (PortKind.SENSOR, config.sensor.stream_allowlist),
            )
        }
        self.connections: set[Connection] = set()
        self._servers: list[asyncio.Server] = []
        self.refusals = 0  # refused connections still open (to send the refusal)
        #: Connections still in their handshake, per port kind, oldest first.
        self.handshaking: dict[PortKind, dict[Connection, None]] = {
            PortKind.ROBOT: {},
            PortKind.SENSOR: {},
        }
        #: Connection lines said per interval: a flood is told in one line per interval.
        self.connection_lines = Flood(CONNECTION_LINES_PER_INTERVAL, CONNECTION_LOG_INTERVAL)
        self._flood_timer: asyncio.TimerHandle | None = None
        #: Errors said per (peer host, status): a flood of bad messages is said once a second.
        self.error_repeats = Repeats(ERROR_LOG_INTERVAL, MAX_COUNTED_PEERS)
        self._untold_timer: asyncio.TimerHandle | None = None
        self.closing = False
        self._reports: asyncio.TimerHandle | None = None  # builds the next monitor report
        self._backlogs: collections.deque[QueuedTurn] = collections.deque()
        self._backlog_timer: asyncio.TimerHandle | None = None  # answers the next backlog
        self.port: int | None = None
        self.sensor_port: int | None = None

    @property
    def recorder(self) -> Recorder | None:
        """The device's recorder (None: not recording): the server records its own
        events there (refused messages, connections opened and closed)."""
        return self.device.recorder

    # ----------------------------------------------------------------- life cycle

    async def start(self) -> None:
        """Bind and listen; raises ServerError naming the address on failure."""
        try:
            loop = asyncio.get_running_loop()
            robot = await _listen(
                loop,
                lambda: Connection(self, PortKind.ROBOT),
                self.host,
                self._port,
                self.reuse_port,
            )
            self._servers.append(robot)
            self.port = robot.sockets[0].getsockname()[1]
            if self.config.sensor.source == SensorSource.STREAM:
                host = self.config.sensor.stream_host
                sensor = await _listen(
                    loop, lambda: Connection(self, PortKind.SENSOR), host, self._sensor_port
                )
                self._servers.append(sensor)
                self.sensor_port = sensor.sockets[0].getsockname()[1]
        except OSError as error:
            await self.close()
            raise ServerError(f"cannot listen on {self.host}: {error.strerror}") from None
        logger.info(
            "serving robots on %s:%s%s%s",
            self.host,
            self.port,
            " (IPv6 and IPv4)" if self.host in DUAL_STACK_HOSTS else "",
            f", skeleton stream on port {self.sensor_port}" if self.sensor_port else "",
        )
        if self.config.sensor.source == SensorSource.NONE:
            logger.warning(
                "sensor.source is 'none': no human is ever seen, delta answers the arm's "
                "own limits only (set sensor.source: stream or playback in the cell file)"
            )
        prediction = self.config.human.prediction
        # Said at every start: a cell without the worst-case guarantee must never be
        # mistaken for one that has it.
        level = logging.WARNING if prediction == "tracked" else logging.INFO
        logger.log(level, "human prediction %s: %s", prediction, GUARANTEES[prediction])

    async def close(self) -> None:
        """Stop accepting, close every connection, wait for them (bounded)."""
        self.closing = True
        for timer in (self._reports, self._backlog_timer):
            if timer is not None:
                timer.cancel()
        self._reports = self._backlog_timer = None
        self._backlogs.clear()
        for server in self._servers:
            server.close()
        for conn in list(self.connections):
            conn.goodbye(Status.SHUTTING_DOWN)
        waiting = [c.closed for c in self.connections]
        if waiting:
            _, pending = await asyncio.wait(waiting, timeout=SHUTDOWN_GRACE)
            if pending:
                for conn in list(self.connections):
                    if conn.transport is not None:
                        conn.transport.abort()
                await asyncio.wait(pending, timeout=0.2)
        for server in self._servers:
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(server.wait_closed(), timeout=0.2)
        self._servers.clear()
        if self._flood_timer is not None:
            self._flood_timer.cancel()
        self._tell_flood()  # the last counts, before the recording closes
        if self._untold_timer is not None:
            self._untold_timer.cancel()
        self._tell_untold()
        self.device.close()

    async def serve_until_signalled(self) -> None:
        """Serve until SIGINT, SIGTERM or SIGHUP, then close (the caller started it)."""
        try:
            signum = await wait_for_signal()
            logger.info(
                "%s received: closing %d connections",
                signal.Signals(signum).name,
                len(self.connections),
            )
        finally:
            await self.close()

    def in_use(self, port_kind: PortKind) -> int:
        """Sessions that hold one of the ``port_kind`` port's places: every connection
        not refused and past its handshake [-] (``max_clients`` counts these)."""
        handshaking = self.handshaking[port_kind]
        return sum(
            1
            for c in self.connections
            if c.port_kind == port_kind and not c.refusing and c not in handshaking
        )

    def say_connection(self, what: str, now: float) -> bool:
        """Whether to log (and record) this connection line; else it is counted under
        ``what`` and told with the others of its interval."""
        if self.connection_lines.allow(what, now):
            return True
        if self._flood_timer is None and not self.closing:
            loop = asyncio.get_running_loop()
            self._flood_timer = loop.call_later(CONNECTION_LOG_INTERVAL, self._tell_flood)
        return False

    def _tell_flood(self) -> None:
        """Log and record the connection lines counted and not said (all once closing)."""
        self._flood_timer = None
        now = asyncio.get_running_loop().time()
        told = self.connection_lines.due(now, every=self.closing)
        if told:
            counts = ", ".join(f"{n} {what}" for what, n in sorted(told.items()))
            text = f"{sum(told.values())} connection lines not logged one by one: {counts}"
            logger.warning("robot and sensor ports: %s", text)
            if (recorder := self.recorder) is not None:
                recorder.session("*", now, "flood", PortKind.ROBOT, None, text)
        if self.connection_lines.untold and not self.closing:
            loop = asyncio.get_running_loop()
            self._flood_timer = loop.call_later(CONNECTION_LOG_INTERVAL, self._tell_flood)

    def tell_untold_later(self) -> None:
        """Tell the error counts kept quiet once their interval is over (one timer)."""
        if self._untold_timer is None and not self.closing:
            loop = asyncio.get_running_loop()
            self._untold_timer = loop.call_later(ERROR_LOG_INTERVAL, self._tell_untold)

    def _tell_untold(self) -> None:
        """Log and record each peer host's errors counted and not said yet (all of
        them once closing)."""
        self._untold_timer = None
        now = asyncio.get_running_loop().time()
        for (host, status), untold in self.error_repeats.due(now, every=self.closing):  # type: ignore[misc]
            logger.warning("%s: %s said %d more times, not logged", host, status.name, untold)
            if (recorder := self.recorder) is not None:
                recorder.error(host, now, status, f"said {untold} more times, not recorded")
        if self.error_repeats.untold:
            self.tell_untold_later()

    def queue_turn(self, connection: Connection) -> QueuedTurn:
        """Queue ``connection``'s next turn (the rest of its backlog). The queue is served
        one turn per turn of the loop, round robin, each after that loop turn's I/O
        callbacks (a timer due now runs after them, call_soon before): requests that
        arrive are answered before any backlog, and 8 pipelining peers cost a robot one
        request's wait, not eight."""
        queued = QueuedTurn(connection)
        self._backlogs.append(queued)
        if self._backlog_timer is None:
            loop = asyncio.get_running_loop()
            self._backlog_timer = loop.call_at(loop.time(), self._next_backlog)
        return queued

    def _next_backlog(self) -> None:
        self._backlog_timer = None
        while self._backlogs:
            queued = self._backlogs.popleft()
            if not queued.cancelled:
                queued.connection._turn()
                break
        if self._backlogs and self._backlog_timer is None:
            loop = asyncio.get_running_loop()
            self._backlog_timer = loop.call_at(loop.time(), self._next_backlog)

    def schedule_reports(self) -> None:
        """Build the waiting monitor reports at low priority: one per turn of the loop,
        each after that turn's I/O callbacks (a timer due now runs after them), so the
        robots' requests that have arrived are answered first."""
        if self._reports is None and self.device.pending_reports:
            loop = asyncio.get_running_loop()
            self._reports = loop.call_at(loop.time(), self._publish_report)

    def _publish_report(self) -> None:
        self._reports = None
        if self.device.publish_next():
            self.schedule_reports()

    def allowed(self, peer_host: str, port_kind: PortKind = PortKind.ROBOT) -> bool:
        """Whether ``peer_host`` may connect to the ``port_kind`` port ("robot": the
        network allowlist, "sensor": the stream allowlist; empty = everyone)."""
        allowlist = self.allowlists[port_kind]
        if not allowlist:
            return True
        try:
            address = ipaddress.ip_address(peer_host.split("%")[0])
        except ValueError:
            return False
        if address.version == 6 and address.ipv4_mapped is not None:
            address = address.ipv4_mapped
        return any(address in network for network in allowlist)
