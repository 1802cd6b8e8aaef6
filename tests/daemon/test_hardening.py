"""Issue 16: what a hostile or broken LAN peer must not be able to do to the device."""

from __future__ import annotations

import asyncio
import logging
import re
import socket
from pathlib import Path

import msgpack
import pytest
from daemon_helpers import (
    TARGET,
    AsciiRobot,
    BinaryPeer,
    Q,
    frame_bytes,
    human,
    make_config,
    request_line,
    running,
    until,
)

from protocol import ascii, binary, limits
from protocol.binary import from_dict
from protocol.messages import ErrorMessage, Reply, Request, Skeleton, Subscribe
from protocol.skeleton import SkeletonFrame
from protocol.status import Status
from smartdevice import connection as connection_module
from smartdevice import lograte
from smartdevice import server as server_module
from smartdevice.core import AvoidanceCore
from smartdevice.recording import RESUME_INTERVAL, Recorder, read_records


def reply_of(line: bytes) -> ascii.Reply:
    """The reply tuple of one ASCII line."""
    return ascii.decode_tuple(line[:-1])


def _has_ipv6_loopback() -> bool:
    if not socket.has_ipv6:
        return False
    try:
        with socket.socket(socket.AF_INET6, socket.SOCK_STREAM) as probe:
            probe.bind(("::1", 0))
    except OSError:
        return False
    return True


needs_ipv6 = pytest.mark.skipif(not _has_ipv6_loopback(), reason="no IPv6 loopback here")


async def _robot_at(host: str, port: int) -> AsciiRobot:
    robot = AsciiRobot(*await asyncio.open_connection(host, port))
    assert await robot.exchange(b"HELLO 2\n") == b"(2, 0, 17)\n"
    return robot


# ------------------------------------------------------------------ item 7: IPv6


@needs_ipv6
def test_host_all_ipv6_serves_ipv4_and_ipv6_robots(core, caplog):
    async def scenario():
        async with running(make_config(network={"host": "::"}), core) as server:
            for host in ("127.0.0.1", "::1"):
                robot = await _robot_at(host, server.port)
                assert reply_of(await robot.exchange(request_line(1))).status == Status.OK
                await robot.close()
            return server.port

    with caplog.at_level(logging.INFO, logger="smartdevice.server"):
        port = asyncio.run(scenario())
    assert f"serving robots on :::{port} (IPv6 and IPv4)" in caplog.messages


@needs_ipv6
def test_an_ipv4_allowlist_admits_mapped_ipv4_peers_on_a_dual_stack_port(core):
    config = make_config(network={"host": "::", "allowlist": ["127.0.0.1/32"]})

    async def scenario():
        async with running(config, core) as server:
            robot = await _robot_at("127.0.0.1", server.port)  # seen as ::ffff:127.0.0.1
            assert reply_of(await robot.exchange(request_line(1))).status == Status.OK
            await robot.close()
            outsider = AsciiRobot(*await asyncio.open_connection("::1", server.port))
            try:
                answer = await outsider.exchange(b"HELLO 2\n")
            except ConnectionResetError:  # closed before our hello was read
                answer = b""
            assert answer == b""
            await outsider.close()
        assert server.allowed("::ffff:127.0.0.1") and not server.allowed("::ffff:10.0.0.1")

    asyncio.run(scenario())


# ------------------------------------------------------------------ item 4: error paths


def raw_frame(body: dict) -> bytes:
    """A binary frame of any map, valid or not."""
    packed = msgpack.packb(body)
    return binary.HEADER.pack(len(packed)) + packed


def request_body(seq: object, **fields: object) -> dict:
    """A binary request's map with any seq (and fields), valid or not."""
    body = {"type": "request", "seq": seq, "t": 0.5, "q": list(Q), "x_trg": list(TARGET),
            "speed": 0.25, "accel": 1.2}  # fmt: skip
    return {**body, **fields}


def request(seq: int, diagnostics: bool = False) -> Request:
    """A valid binary request."""
    return Request(seq, 0.5, Q, TARGET, 0.25, 1.2, 13, diagnostics=diagnostics)


def nested(depth: int) -> object:
    """A list ``depth`` deep around one float."""
    value: object = 0.5
    for _ in range(depth):
        value = [value]
    return value


def test_a_frame_nested_990_deep_is_malformed_and_the_burst_behind_it_is_answered(core):
    async def scenario():
        async with running(make_config(), core) as server:
            peer = await BinaryPeer.connect(server.port)
            burst = raw_frame(request_body(1, speed=nested(990))) + frame_bytes(request(2))
            peer.writer.write(burst)
            refused, answered = await peer.receive(), await peer.receive()
            assert isinstance(refused, ErrorMessage) and refused.status == Status.MALFORMED
            # Refused at the field (its value quoted in a bounded repr) or, where a
            # check recurses, as nested too deep: never a RecursionError.
            assert "speed" in refused.reason or "nested too deep" in refused.reason
            assert len(refused.reason) < 200
            assert isinstance(answered, Reply) and (answered.seq, answered.status) == (2, 0)
            await peer.close()

    asyncio.run(scenario())


def test_a_seq_beyond_int32_mid_burst_is_refused_and_the_rest_and_the_monitor_go_on(core):
    # Fixed in 8fd0b11 (the error echoes a seq only when the wire can carry it); this
    # checks the whole burst: the reply before it, the one after it, and the monitor.
    async def scenario():
        async with running(make_config(), core) as server:
            monitor = await BinaryPeer.connect(server.port)
            await monitor.send(Subscribe())
            await asyncio.sleep(0.05)  # the subscription is read before the robot starts
            peer = await BinaryPeer.connect(server.port)
            burst = frame_bytes(request(1)) + raw_frame(request_body(2**40))
            peer.writer.write(burst + frame_bytes(request(3)))
            answers = [await peer.receive() for _ in range(3)]
            assert [type(a) for a in answers] == [Reply, ErrorMessage, Reply]
            assert (answers[1].status, answers[1].seq) == (Status.OUT_OF_RANGE, None)
            assert [answers[0].seq, answers[2].seq] == [1, 3]
            reports = [await monitor.receive() for _ in range(2)]
            assert [r.request.seq for r in reports] == [1, 3]
            await peer.close()
            await monitor.close()

    asyncio.run(scenario())


def test_diagnostics_beyond_the_frame_limit_are_trimmed_with_a_note_and_recorded_as_sent(
    tmp_path,
):
    # 8 humans of 64-sided prisms: about 3 MB of diagnostics, three times MAX_FRAME_SIZE.
    config = make_config(human={"polygon_sides": 64}, sensor={"source": "stream"})
    big = AvoidanceCore(config)
    humans = [human(0.5 + 0.05 * i, -0.5, i + 1) for i in range(8)]
    path = tmp_path / "flight.msgpack"

    async def scenario():
        async with running(config, big, record=str(path)) as server:
            camera = await BinaryPeer.connect(server.sensor_port)
            frame = SkeletonFrame.from_dict({"t": 1.0, "humans": humans})
            assert (await camera.send_and_receive(Skeleton(frame, 1, ack=True))).status == 0
            robot = await BinaryPeer.connect(server.port)
            robot.writer.write(frame_bytes(request(1, diagnostics=True)) + frame_bytes(request(2)))
            sent = [await robot.receive() for _ in range(2)]
            await robot.close()
            await camera.close()
            return sent

    big_reply, plain = asyncio.run(scenario())
    assert isinstance(big_reply, Reply) and (big_reply.seq, big_reply.status) == (1, Status.OK)
    # Trimmed to fit (device.MAX_REPORT_BYTES), with a note of what was dropped and why.
    assert "dropped: report over" in big_reply.diagnostics["trimmed"]
    assert len(binary.encode(big_reply)) <= limits.MAX_FRAME_SIZE
    assert isinstance(plain, Reply) and plain.seq == 2
    recorded = [r["reply"] for r in read_records(path) if r["kind"] == "cycle"]
    assert [from_dict(r, "reply") for r in recorded] == [big_reply, plain]  # values as sent


def test_a_message_whose_handling_fails_gets_internal_error_and_the_others_go_on(
    core, tmp_path, monkeypatch, caplog
):
    # A bug stands in for any exception in the device's handling of one message.
    monkeypatch.setattr(server_module, "ERROR_LOG_INTERVAL", 3600.0)  # no second said
    path = tmp_path / "flight.msgpack"

    async def scenario():
        async with running(make_config(), core, record=str(path)) as server:
            cycle = server.device.cycle

            def buggy(event, peer, now):
                if event.seq == 2:
                    raise ZeroDivisionError("a bug")
                return cycle(event, peer, now)

            monkeypatch.setattr(server.device, "cycle", buggy)
            other = await AsciiRobot.connect(server.port)
            peer = await BinaryPeer.connect(server.port)
            peer.writer.write(b"".join(frame_bytes(request(seq)) for seq in (1, 2, 3)))
            answers = [await peer.receive() for _ in range(3)]
            assert [type(a) for a in answers] == [Reply, ErrorMessage, Reply]
            assert (answers[1].status, answers[1].seq) == (Status.INTERNAL_ERROR, 2)
            ascii_reply = reply_of(await other.exchange(request_line(2)))
            assert (ascii_reply.seq, ascii_reply.status) == (2, Status.INTERNAL_ERROR)
            assert reply_of(await other.exchange(request_line(4))).status == Status.OK
            await peer.close()
            await other.close()

    with caplog.at_level(logging.WARNING, logger="smartdevice.server"):
        asyncio.run(scenario())
    # Said once with its traceback; the second, from the same host within
    # ERROR_LOG_INTERVAL, is counted and told at the close.
    failed = [r for r in caplog.records if "failed; answered INTERNAL_ERROR" in r.getMessage()]
    assert len(failed) == 1 and failed[0].exc_info
    told = [r.getMessage() for r in caplog.records if "INTERNAL_ERROR said" in r.getMessage()]
    assert told == ["127.0.0.1: INTERNAL_ERROR said 1 more times, not logged"]
    records = list(read_records(path))
    assert [r["request"]["seq"] for r in records if r["kind"] == "cycle"] == [1, 3, 4]
    errors = [r["reason"] for r in records if r["kind"] == "error"]
    assert (
        errors[0]
        == "Request 2: the device failed; this error was sent, not a reply recorded for it"
    )
    assert errors[1] == "said 1 more times, not recorded"


# ------------------------------------------------------------------ item 3: amplification


def test_many_bad_messages_from_one_peer_grow_the_log_and_the_recording_by_a_bounded_amount(
    core, tmp_path, monkeypatch, caplog
):
    monkeypatch.setattr(server_module, "ERROR_LOG_INTERVAL", 3600.0)  # all in one interval
    path = tmp_path / "flight.msgpack"
    bad = raw_frame(request_body([0.5] * 3000))  # its reason quotes ~50 kB of seq
    count = 100

    async def scenario():
        async with running(make_config(), core, record=str(path)) as server:
            peer = await BinaryPeer.connect(server.port)
            for seq in range(count):  # a good one after each: never 5 bad in a row
                peer.writer.write(bad + frame_bytes(request(seq)))
                assert isinstance(await peer.receive(), ErrorMessage)
                assert isinstance(await peer.receive(), Reply)
            await peer.close()

    with caplog.at_level(logging.INFO):
        asyncio.run(scenario())
    errors = [r.getMessage() for r in caplog.records if "MALFORMED" in r.getMessage()]
    assert len(errors) == 2, errors  # the first, then the count of the rest
    assert errors[1] == f"127.0.0.1: MALFORMED said {count - 1} more times, not logged"
    assert sum(len(r.getMessage()) for r in caplog.records) < 20 * lograte.MAX_REASON_CHARS
    records = list(read_records(path))
    reasons = [r["reason"] for r in records if r["kind"] == "error"]
    assert len(reasons) == 2 and reasons[1] == f"said {count - 1} more times, not recorded"
    assert len(reasons[0]) < lograte.MAX_REASON_CHARS + 40
    assert sum(r["kind"] == "cycle" for r in records) == count
    assert path.stat().st_size < count * 2000  # the cycles; not 100 quoted seqs of 50 kB


class Clock:
    """A clock the test moves [s]."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs Linux's /dev/full")
def test_a_recording_stopped_by_a_full_disk_resumes_in_a_new_file_once_writes_succeed(
    tmp_path, caplog
):
    path = tmp_path / "flight.msgpack"
    path.symlink_to("/dev/full")  # a full disk until the link is removed
    clock = Clock()
    recorder = Recorder(path, "<defaults>", "none", clock=clock)
    record = {"kind": "error", "at": 0.0, "peer": "p", "status": 10, "reason": "x" * 100}
    with caplog.at_level(logging.DEBUG, logger="smartdevice.recording"):
        for i in range(200):
            recorder.write({**record, "at": float(i)})
        assert recorder.failed is not None and "No space left" in recorder.failed
        clock.now += RESUME_INTERVAL  # a try: still full, quiet, and the next one later
        recorder.write(record)
        assert recorder.failed is not None
        path.unlink()  # room again
        clock.now += RESUME_INTERVAL / 2
        recorder.write(record)
        assert recorder.failed is not None  # not before RESUME_INTERVAL since the last try
        clock.now += RESUME_INTERVAL / 2
        recorder.write({**record, "at": 1000.0})
        assert recorder.failed is None
        recorder.write({**record, "at": 1001.0})
        recorder.close()
    said = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(said) == 2 and "recording stopped after" in said[0]
    assert said[1].startswith(f"{path}: recording resumed in a new file, ")
    assert "records lost while it was stopped (No space left on device)" in said[1]
    records = list(read_records(path))
    assert records[0]["kind"] == "header" and [r["at"] for r in records[1:]] == [1000.0, 1001.0]


# ------------------------------------------------------------------ item 5: admission

#: Idle connections of the flood: far beyond max_clients (16) and the handshake cap.
FLOOD = 300

#: Nothing times out while a test runs, however slow the machine.
LONG_TIMEOUTS = make_config(network={"handshake_timeout": 60.0, "idle_timeout": 60.0})


def test_a_robot_is_served_at_once_while_300_idle_connections_are_held_open(
    core, monkeypatch, caplog
):
    monkeypatch.setattr(server_module, "CONNECTION_LOG_INTERVAL", 3600.0)  # one interval
    config = LONG_TIMEOUTS

    async def scenario():
        async with running(config, core) as server:
            established = await AsciiRobot.connect(server.port)
            assert reply_of(await established.exchange(request_line(1))).status == Status.OK
            flood = []
            try:
                for _ in range(FLOOD):
                    flood.append(await asyncio.open_connection("127.0.0.1", server.port))
                robot = await AsciiRobot.connect(server.port)  # HELLO 2 -> (2, 0, 17)
                assert reply_of(await robot.exchange(request_line(2))).status == Status.OK
                assert reply_of(await established.exchange(request_line(3))).status == Status.OK
                await robot.close()
            finally:
                for _, writer in flood:
                    writer.close()
            await established.close()

    with caplog.at_level(logging.INFO, logger="smartdevice.server"):
        asyncio.run(scenario())
    # The flood's lines are coalesced: far fewer than one per connection.
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) < 2 * server_module.CONNECTION_LINES_PER_INTERVAL, lines
    [told] = [line for line in lines if "not logged one by one" in line]
    assert re.search(r": \d+ closed, \d+ connected, \d+ evicted$", told), told


def test_a_full_handshake_cap_evicts_the_oldest_pending_one_with_a_status_in_its_dialect(
    core,
):
    cap = connection_module.MAX_HANDSHAKING

    async def scenario():
        async with running(LONG_TIMEOUTS, core) as server:
            established = await AsciiRobot.connect(server.port)
            pending = server.handshaking["robot"]
            robot_reader, robot_writer = await asyncio.open_connection("127.0.0.1", server.port)
            robot_writer.write(b"HEL")  # an ASCII peer in the middle of its hello
            peer_reader, peer_writer = await asyncio.open_connection("127.0.0.1", server.port)
            peer_writer.write(b"\x00\x00")  # a binary one in the middle of a frame header
            await until(
                lambda: len(pending) == 2 and all(c.session.dialect for c in pending),
                "both read",
            )
            others = [await asyncio.open_connection("127.0.0.1", server.port)]
            others += [
                await asyncio.open_connection("127.0.0.1", server.port) for _ in range(cap - 3)
            ]
            await until(lambda: len(pending) == cap, "the cap is full")
            others.append(await asyncio.open_connection("127.0.0.1", server.port))
            read = robot_reader.readline()
            assert await asyncio.wait_for(read, 5.0) == b"(2, 32, 17)\n"  # TOO_MANY_CLIENTS
            assert await asyncio.wait_for(robot_reader.read(), 5.0) == b""
            others.append(await asyncio.open_connection("127.0.0.1", server.port))
            header = await asyncio.wait_for(peer_reader.readexactly(4), 5.0)
            body = await peer_reader.readexactly(binary.HEADER.unpack(header)[0])
            error = binary.decode(body)
            assert isinstance(error, ErrorMessage) and error.status == Status.TOO_MANY_CLIENTS
            assert "replaced by a newcomer" in error.reason
            assert len(pending) == cap
            # The established session is never the one replaced.
            assert reply_of(await established.exchange(request_line(1))).status == Status.OK
            for _, writer in [*others, (None, robot_writer), (None, peer_writer)]:
                writer.close()
            await established.close()

    asyncio.run(scenario())


def test_a_place_is_taken_at_the_handshake_not_at_the_connect(core):
    # An idle connection holds no robot's place: the one that handshakes first gets it.
    config = make_config(network={"max_clients": 1, "handshake_timeout": 60.0})

    async def scenario():
        async with running(config, core) as server:
            idle = AsciiRobot(*await asyncio.open_connection("127.0.0.1", server.port))
            robot = await AsciiRobot.connect(server.port)  # asserts its (2, 0, 17)
            assert reply_of(await robot.exchange(request_line(1))).status == Status.OK
            assert await idle.exchange(b"HELLO 2\n") == b"(2, 32, 17)\n"  # TOO_MANY_CLIENTS
            assert await idle.read() == b""
            await idle.close()
            await robot.close()

    asyncio.run(scenario())


def test_a_record_that_cannot_be_packed_is_left_out_and_the_reply_still_goes_out(
    core, tmp_path, monkeypatch, caplog
):
    # A bug upstream stands in: the cycle record of request 2 carries a value msgpack
    # cannot pack (an integer beyond 64 bits).
    path = tmp_path / "flight.msgpack"

    async def scenario():
        async with running(make_config(), core, record=str(path)) as server:
            recorder = server.device.recorder
            write = recorder.write

            def buggy(record):
                if record["kind"] == "cycle" and record["request"]["seq"] == 2:
                    record = {**record, "frame_age": 2**70}
                write(record)

            monkeypatch.setattr(recorder, "write", buggy)
            robot = await AsciiRobot.connect(server.port)
            for seq in (1, 2, 3):
                answer = reply_of(await robot.exchange(request_line(seq)))
                assert (answer.seq, answer.status) == (seq, Status.OK)
            await robot.close()

    with caplog.at_level(logging.ERROR, logger="smartdevice.recording"):
        asyncio.run(scenario())
    assert [r.getMessage().split(": ")[1] for r in caplog.records] == [
        "a cycle record cannot be packed, left out (said once)"
    ]
    cycles = [r["request"]["seq"] for r in read_records(path) if r["kind"] == "cycle"]
    assert cycles == [1, 3]


def test_a_long_reason_is_cut_where_it_is_logged_or_recorded():
    # The second line behind the decoders' bounded quotes: whatever reaches a log line or
    # a record is at most MAX_REASON_CHARS, and says that it was cut.
    text = lograte.bounded("x" * 50_000)
    assert len(text) < lograte.MAX_REASON_CHARS + 40 and "cut" in text
    assert lograte.bounded("short") == "short"
