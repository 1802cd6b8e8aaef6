"""The server's ``Connection`` driven in memory, beside the socket tests in test_server.py.

As h11 tests its connection with bytes in and bytes out, these feed a ``Connection``
through asyncio's protocol callbacks (``connection_made``, ``data_received``,
``eof_received``, ``pause_writing``, ``connection_lost``) with a fake transport that
records what the connection does to it (asyncio's own tests do the same with mock
transports). The server is built, not started: nothing listens, the loop is real.
"""

from __future__ import annotations

import asyncio
from typing import Any

from protocol import ascii
from protocol.messages import Reply, Welcome
from protocol.status import Status
from smartdevice import connection as connection_module
from smartdevice.connection import MESSAGES_PER_TURN, Connection
from smartdevice.device import Device
from smartdevice.server import DeviceServer
from tests.daemon.daemon_helpers import make_config, request_line, until

#: Session timeouts far beyond any test here [s]: the timers must not fire mid-test on
#: a slow machine (the timeouts have their own socket tests).
LONG_TIMEOUT = 600.0

#: How often a test looks whether the loop's timers have done their work [s], and at
#: most how many times [-]: a backlog's later turns and the write timeout are timers.
POLL = 0.01
MAX_POLLS = 1000


class FakeTransport(asyncio.Transport):
    """A transport that keeps what is written and how it was told to read and close."""

    def __init__(self, peer: tuple[str, int] = ("127.0.0.1", 50000)) -> None:
        super().__init__()
        self.peer = peer
        self.written = bytearray()
        self.reading = True
        self.closing = False
        self.aborted = False
        self.buffered = 0  # what get_write_buffer_size answers [bytes]

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        return self.peer if name == "peername" else default

    def write(self, data: bytes) -> None:
        assert not self.closing, "written after close"
        self.written += data

    def is_closing(self) -> bool:
        return self.closing

    def close(self) -> None:
        self.closing = True

    def abort(self) -> None:
        self.closing = self.aborted = True

    def pause_reading(self) -> None:
        self.reading = False

    def resume_reading(self) -> None:
        self.reading = True

    def is_reading(self) -> bool:
        return self.reading

    def get_write_buffer_size(self) -> int:
        return self.buffered

    def lines(self) -> list[bytes]:
        """The complete lines written so far, without their newlines."""
        return bytes(self.written).split(b"\n")[:-1]


def _server(core, **network: Any) -> DeviceServer:
    config = make_config(
        network={"idle_timeout": LONG_TIMEOUT, "handshake_timeout": LONG_TIMEOUT, **network}
    )
    loop = asyncio.get_running_loop()
    return DeviceServer(config, Device(config, now=loop.time(), core=core))


def _connect(server: DeviceServer, peer: tuple[str, int] = ("127.0.0.1", 50000)):
    connection = Connection(server, "robot")
    transport = FakeTransport(peer)
    connection.connection_made(transport)
    return connection, transport


def _greeted(core) -> tuple[Connection, FakeTransport]:
    """A robot connection of a fresh server, past its handshake (HELLO 2 answered)."""
    connection, transport = _connect(_server(core))
    connection.data_received(b"HELLO 2\n")
    return connection, transport


def _replies(transport: FakeTransport) -> list[Reply | Welcome]:
    return [ascii.decode_tuple(line) for line in transport.lines()]


def test_a_handshake_and_a_request_are_answered_in_the_same_callback(core, monkeypatch):
    # A turn past its time budget leaves the rest to a later turn; under load the
    # handshake alone took longer than the 2.5 ms, and the request waited for that turn.
    monkeypatch.setattr(connection_module, "TURN_BUDGET", LONG_TIMEOUT)

    async def scenario():
        server = _server(core)
        connection, transport = _connect(server)
        assert connection in server.connections and connection in server.handshaking["robot"]
        connection.data_received(b"HELLO 2\n")
        assert transport.lines() == [b"(2, 0, 17)"]
        assert connection not in server.handshaking["robot"] and server.in_use("robot") == 1
        connection.data_received(request_line(1))
        (welcome, reply) = _replies(transport)
        assert isinstance(welcome, Welcome) and isinstance(reply, Reply)
        assert (reply.seq, reply.status) == (1, Status.OK)
        assert transport.reading and not transport.closing
        connection.connection_lost(None)
        assert connection not in server.connections and connection.closed.done()

    asyncio.run(scenario())


def test_a_request_fed_byte_by_byte_is_answered_once_at_its_newline(core):
    async def scenario():
        connection, transport = _greeted(core)
        line = request_line(7)
        for i in range(len(line) - 1):
            connection.data_received(line[i : i + 1])
        assert len(transport.lines()) == 1  # only the welcome
        connection.data_received(line[-1:])
        replies = _replies(transport)
        assert len(replies) == 2 and (replies[1].seq, replies[1].status) == (7, Status.OK)
        connection.connection_lost(None)

    asyncio.run(scenario())


def test_a_pipelined_burst_is_answered_one_request_per_turn_in_order_then_read_again(core):
    async def scenario():
        connection, transport = _greeted(core)
        count = 2 * MESSAGES_PER_TURN
        connection.data_received(b"".join(request_line(seq) for seq in range(1, count + 1)))
        # The first request at once; the rest waits for later turns, unread meanwhile.
        assert [r.seq for r in _replies(transport)[1:]] == [1]
        assert not transport.reading
        await until(
            lambda: len(transport.lines()) == 1 + count, "the backlog answered", MAX_POLLS, POLL
        )
        replies = _replies(transport)[1:]
        assert [r.seq for r in replies] == list(range(1, count + 1))
        assert all(r.status == Status.OK for r in replies)
        assert transport.reading  # the backlog answered: the peer is read again
        connection.connection_lost(None)

    asyncio.run(scenario())


def test_a_peer_that_stops_reading_is_not_read_and_is_aborted_after_the_write_timeout(
    core, monkeypatch
):
    monkeypatch.setattr(connection_module, "WRITE_TIMEOUT", 0.01)

    async def scenario():
        connection, transport = _greeted(core)
        connection.pause_writing()
        assert not transport.reading and not transport.aborted
        await until(lambda: transport.aborted, "the stalled peer aborted", MAX_POLLS, POLL)
        connection.connection_lost(None)

    asyncio.run(scenario())


def test_a_peer_that_reads_again_in_time_is_not_aborted(core):
    async def scenario():
        connection, transport = _greeted(core)
        connection.pause_writing()
        connection.resume_writing()
        await until(lambda: transport.reading, "reading resumed", MAX_POLLS, POLL)
        connection.data_received(request_line(2))
        assert _replies(transport)[-1].seq == 2
        assert connection._write_timer is None and not transport.aborted
        connection.connection_lost(None)

    asyncio.run(scenario())


def test_a_peer_beyond_max_clients_is_told_too_many_clients_at_its_hello(core):
    async def scenario():
        server = _server(core, max_clients=1)
        first, first_transport = _connect(server, ("127.0.0.1", 50001))
        first.data_received(b"HELLO 2\n")
        second, second_transport = _connect(server, ("127.0.0.1", 50002))
        assert second.refusing and server.refusals == 1
        second.data_received(b"HELLO 2\n")
        (refusal,) = _replies(second_transport)
        assert isinstance(refusal, Welcome) and refusal.status == Status.TOO_MANY_CLIENTS
        assert second_transport.closing
        second.connection_lost(None)
        assert server.refusals == 0 and server.connections == {first}
        first.data_received(request_line(1))  # the first is served as before
        assert _replies(first_transport)[-1].status == Status.OK
        first.connection_lost(None)

    asyncio.run(scenario())


def test_a_peer_outside_the_allowlist_is_aborted_before_any_session(core):
    async def scenario():
        server = _server(core, allowlist=["10.0.0.0/8"])
        connection, transport = _connect(server, ("127.0.0.1", 50000))
        assert transport.aborted and transport.written == b""
        assert connection.session is None and connection not in server.connections
        connection.data_received(request_line(1))  # nothing is read from it
        assert transport.written == b""

    asyncio.run(scenario())


def test_a_closing_server_aborts_a_newcomer(core):
    async def scenario():
        server = _server(core)
        server.closing = True
        connection, transport = _connect(server)
        assert transport.aborted and connection not in server.connections

    asyncio.run(scenario())


def test_half_a_line_then_eof_is_answered_truncated_and_closed(core):
    async def scenario():
        connection, transport = _greeted(core)
        connection.data_received(request_line(3)[:10])
        assert connection.eof_received() is False  # the transport closes itself
        (_, reply) = _replies(transport)
        assert isinstance(reply, Reply) and reply.status == Status.TRUNCATED
        assert (reply.delta, reply.mode) == (0.0, 0)
        assert transport.closing and not transport.aborted
        connection.connection_lost(None)
        assert connection.closed.done()

    asyncio.run(scenario())


def test_a_request_before_the_handshake_is_refused_and_nothing_more_is_read(core):
    async def scenario():
        server = _server(core)
        connection, transport = _connect(server)
        connection.data_received(request_line(4))
        (refusal,) = _replies(transport)
        # A robot's script reads a welcome tuple first: the refusal is one.
        assert isinstance(refusal, Welcome) and refusal.status == Status.NOT_HANDSHAKEN
        assert transport.closing
        connection.data_received(b"HELLO 2\n")  # bytes still in flight: not answered
        assert len(transport.lines()) == 1
        connection.connection_lost(None)
        assert connection not in server.connections

    asyncio.run(scenario())
