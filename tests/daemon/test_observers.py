"""Issue 16, items 1 and 2, over real sockets: monitors off the robot's reply path,
one request in flight per session, a time budget per turn, bounded error text."""

from __future__ import annotations

import asyncio
import select

import msgpack
from daemon_helpers import (
    TARGET,
    AsciiRobot,
    BinaryPeer,
    Q,
    human,
    make_config,
    request_line,
    running,
)

from protocol import binary, limits
from protocol.messages import (
    ConnectionClosed,
    CycleReport,
    ErrorMessage,
    Reply,
    Request,
    Skeleton,
    Subscribe,
)
from protocol.skeleton import SkeletonFrame
from protocol.status import Status
from smartdevice import connection as connection_module
from smartdevice import core as core_module
from smartdevice import device as device_module
from smartdevice.device import TRIM_STEPS, Device, Monitor, trim_diagnostics


async def _monitors(port: int, count: int) -> list[BinaryPeer]:
    monitors = []
    for _ in range(count):
        monitor = await BinaryPeer.connect(port)
        await monitor.send(Subscribe())
        monitors.append(monitor)
    await asyncio.sleep(0.05)  # the subscriptions are read before the robot starts
    return monitors


async def _two_people_in_view(server) -> BinaryPeer:
    """A camera that has shown two people near the arm (frame stamped 1.0 s)."""
    camera = await BinaryPeer.connect(server.sensor_port)
    people = [human(0.5, -0.5, 1), human(0.8, -0.7, 2)]
    frame = SkeletonFrame.from_dict({"t": 1.0, "humans": people})
    await camera.send_and_receive(Skeleton(frame, seq=1, ack=True))
    return camera


def _spy_on_builds(monkeypatch, core, events: list) -> None:
    """Note ("build") each time a cycle's diagnostics are built."""
    describe = core_module.describe

    def spy(result, omit=frozenset()):
        events.append("build")
        return describe(result, omit)

    monkeypatch.setattr(core_module, "describe", spy)


def test_the_robots_reply_is_written_before_the_monitors_report_is_built(core, monkeypatch):
    events: list = []
    _spy_on_builds(monkeypatch, core, events)
    write = connection_module.Connection._write

    def spy_write(self, data):
        if data and self.monitor is None and self.session.dialect.value == "ascii":
            events.append("reply")
        write(self, data)

    monkeypatch.setattr(connection_module.Connection, "_write", spy_write)

    async def scenario():
        async with running(make_config(), core) as server:
            monitors = await _monitors(server.port, 1)
            robot = await AsciiRobot.connect(server.port)
            events.clear()  # the handshake's welcome is no reply
            for seq in range(3):
                await robot.exchange(request_line(seq))
                report = await monitors[0].receive()
                assert isinstance(report, CycleReport) and report.request.seq == seq
                assert "delta" in report.diagnostics
            await robot.close()
            await monitors[0].close()

    asyncio.run(scenario())
    # Each cycle's reply went out before its report's diagnostics were built.
    assert events == ["reply", "build"] * 3


def test_one_report_build_and_encoding_per_cycle_for_three_monitors(core, monkeypatch):
    events: list = []
    _spy_on_builds(monkeypatch, core, events)
    encode = binary.encode
    encoded: list = []

    def spy_encode(message):
        if isinstance(message, CycleReport):
            encoded.append(message.request.seq)
        return encode(message)

    monkeypatch.setattr(binary, "encode", spy_encode)

    async def scenario():
        async with running(make_config(), core) as server:
            monitors = await _monitors(server.port, 3)
            robot = await AsciiRobot.connect(server.port)
            for seq in range(4):
                await robot.exchange(request_line(seq))
            for monitor in monitors:
                reports = [await monitor.receive() for _ in range(4)]
                assert [r.request.seq for r in reports] == [0, 1, 2, 3]
                assert all("delta" in r.diagnostics for r in reports)
                await monitor.close()
            await robot.close()

    asyncio.run(scenario())
    assert events == ["build"] * 4  # once per cycle, not once per monitor
    assert encoded == [0, 1, 2, 3]  # and encoded once for all three


def test_an_oversized_report_is_trimmed_with_a_note(core, monkeypatch):
    cap = 6000
    monkeypatch.setattr(device_module, "MAX_REPORT_BYTES", cap)
    config = make_config(sensor={"source": "stream", "staleness_timeout": 5.0})

    async def scenario():
        async with running(config, core) as server:
            camera = await _two_people_in_view(server)
            monitors = await _monitors(server.port, 1)
            robot = await BinaryPeer.connect(server.port)
            request = Request(1, 1.0, Q, TARGET, 0.25, 1.2, 13, diagnostics=True)
            own = await robot.send_and_receive(request)
            assert isinstance(own, Reply) and own.status == Status.OK
            report = await monitors[0].receive()
            assert isinstance(report, CycleReport) and report.request.seq == 1
            # The robot's own diagnostics are capped as the monitor's are, and reused.
            for diagnostics in (own.diagnostics, report.diagnostics):
                assert diagnostics["trimmed"].endswith(f"dropped: report over {cap} bytes")
                assert diagnostics["trimmed"].startswith("occupancy vertices")
                assert len(msgpack.packb(diagnostics)) <= cap
                assert "vertices" not in diagnostics["occupancy"][0]
            # The same diagnostics, and the report's reply time on top, within the cap.
            assert report.diagnostics.pop("reply_time") >= 0.0
            assert report.diagnostics == own.diagnostics
            for peer in (camera, robot, *monitors):
                await peer.close()

    asyncio.run(scenario())


def test_trimming_goes_as_far_as_it_must_and_always_says_so():
    big = {
        "delta": 0.5,
        "occupancy": [{"part": "leg", "vertices": [[0.1, 0.2, 0.3]] * 200}] * 4,
        "A": [[0.25] * 6] * 300,
        "links": [{"name": "x" * 100}] * 50,
    }
    assert trim_diagnostics({"delta": 1.0}, 100) == ({"delta": 1.0}, 0)
    step, steps = trim_diagnostics(big, 25000)
    assert "vertices" not in step["occupancy"][0] and "A" in step and steps == 1
    assert step["trimmed"] == "occupancy vertices dropped: report over 25000 bytes"
    rows, steps = trim_diagnostics(big, 8000)
    assert "A" not in rows and rows["occupancy"] and steps == 2
    assert rows["trimmed"] == "occupancy vertices, constraint rows dropped: report over 8000 bytes"
    assert trim_diagnostics(big, 10) == (
        {"trimmed": "all diagnostics dropped: report over 10 bytes"},
        len(TRIM_STEPS) + 1,
    )
    # Built without the first step already (as the last report needed): still said.
    built = {key: value for key, value in big.items() if key != "occupancy"}
    assert trim_diagnostics(built, 25000, 1)[0]["trimmed"].startswith("occupancy vertices")


def test_reports_are_built_without_what_the_last_one_had_to_drop(core, monkeypatch):
    monkeypatch.setattr(device_module, "MAX_REPORT_BYTES", 6000)
    omitted: list[frozenset] = []
    describe = core_module.describe

    def spy(result, omit=frozenset()):
        omitted.append(omit)
        return describe(result, omit)

    monkeypatch.setattr(core_module, "describe", spy)
    config = make_config(sensor={"source": "stream", "staleness_timeout": 5.0})

    async def scenario():
        async with running(config, core) as server:
            camera = await _two_people_in_view(server)
            monitors = await _monitors(server.port, 1)
            robot = await AsciiRobot.connect(server.port)
            notes = []
            for seq in range(3):
                await robot.exchange(request_line(seq, t=1.0))
                notes.append((await monitors[0].receive()).diagnostics["trimmed"])
            assert len(set(notes)) == 1 and notes[0].startswith("occupancy vertices")
            for peer in (camera, robot, *monitors):
                await peer.close()

    asyncio.run(scenario())
    assert omitted[0] == frozenset()  # the first is built in full, then trimmed
    assert omitted[1] and omitted[1] == omitted[2]  # the next ones not built in full


def test_a_silent_monitor_is_closed_after_its_liveness_timeout_with_the_status(core, monkeypatch):
    monkeypatch.setattr(limits, "MONITOR_TIMEOUT", 1.0)

    async def scenario():
        async with running(make_config(), core) as server:
            silent, talking = await _monitors(server.port, 2)

            async def keep_alive():
                for _ in range(40):  # 2 s of keep-alives, 20 per timeout
                    await talking.send(Subscribe())
                    await asyncio.sleep(0.05)

            alive = asyncio.create_task(keep_alive())
            error = await silent.receive()
            assert isinstance(error, ErrorMessage) and error.status == Status.IDLE_TIMEOUT
            assert "monitor sent nothing within 1.0 s" in error.reason
            assert isinstance(await silent.receive(), ConnectionClosed)
            # The one that keeps talking is still subscribed and served.
            assert not alive.done()
            assert len(server.device.monitors) == 1
            robot = await AsciiRobot.connect(server.port)
            await robot.exchange(request_line(7))
            report = await talking.receive()
            assert isinstance(report, CycleReport) and report.request.seq == 7
            alive.cancel()
            await robot.close()
            await talking.close()

    asyncio.run(scenario())


def _pipelined(count: int) -> bytes:
    """``count`` valid requests back to back, as one write."""
    return b"".join(
        binary.encode(Request(seq, 0.5, Q, TARGET, 0.25, 1.2, 13)) for seq in range(count)
    )


def arrived(server, peer: str) -> None:
    """Block until the bytes sent by ``peer`` are readable on the server's side of its
    connection (at most 5 s): on a loaded host loopback delivery can lag a loop turn,
    and a test about turns must not depend on it."""
    (connection,) = [c for c in server.connections if c.peer == peer]
    sock = connection.transport.get_extra_info("socket")
    readable, _, _ = select.select([sock], [], [], 5.0)
    assert readable, f"{peer}'s bytes did not reach the server in 5 s"


def test_a_pipelining_peer_waits_for_itself_not_the_robot_for_it(core, monkeypatch):
    order: list[str] = []

    async def scenario():
        async with running(make_config(), core) as server:
            robot = await AsciiRobot.connect(server.port)
            piper = await BinaryPeer.connect(server.port)
            piper_name = "{}:{}".format(*piper.writer.get_extra_info("sockname")[0:2])
            cycle = server.device.cycle

            def spy(request, peer, now):
                order.append("robot" if peer == robot.name else "piper")
                if len(order) == 1:
                    # The robot's request arrives while the peer's first one is computed.
                    robot.writer.write(request_line(99))
                    arrived(server, robot.name)
                return cycle(request, peer, now)

            monkeypatch.setattr(server.device, "cycle", spy)
            piper.writer.write(_pipelined(8))
            answer = await robot.read()
            assert answer.startswith(b"(99, 0,")
            replies = [await piper.receive() for _ in range(8)]
            assert [r.seq for r in replies] == list(range(8))
            await robot.close()
            await piper.close()
            assert piper_name != robot.name

    asyncio.run(scenario())
    # The peer's second request was computed only after the robot's.
    assert order[:2] == ["piper", "robot"] and order.count("piper") == 8


def test_backlogs_take_one_turn_of_the_loop_between_them_not_one_each(core, monkeypatch):
    order: list[tuple[str, int]] = []

    async def scenario():
        async with running(make_config(), core) as server:
            robot = await AsciiRobot.connect(server.port)
            pipers = [await BinaryPeer.connect(server.port) for _ in range(4)]
            cycle = server.device.cycle

            def spy(request, peer, now):
                order.append(("robot" if peer == robot.name else "piper", request.seq))
                if order[-1] == ("piper", 1) and order.count(("piper", 1)) == 1:
                    # The first backlog turn: the robot's request arrives meanwhile.
                    robot.writer.write(request_line(99))
                    arrived(server, robot.name)
                return cycle(request, peer, now)

            monkeypatch.setattr(server.device, "cycle", spy)
            for piper in pipers:
                piper.writer.write(_pipelined(4))
            assert (await robot.read()).startswith(b"(99, 0,")
            for piper in pipers:
                assert [(await piper.receive()).seq for _ in range(4)] == [0, 1, 2, 3]
                await piper.close()
            await robot.close()

    asyncio.run(scenario())
    first_backlog = order.index(("piper", 1))
    # Right after that one backlog turn the robot, not the other three peers' backlogs.
    assert order[first_backlog + 1] == ("robot", 99), order
    assert len(order) == 17


def test_a_turn_stops_when_its_time_budget_is_spent(core, monkeypatch):
    monkeypatch.setattr(connection_module, "TURN_BUDGET", 0.0)  # every message spends it
    order: list[str] = []

    async def scenario():
        async with running(make_config(), core) as server:
            robot = await AsciiRobot.connect(server.port)
            costly = await BinaryPeer.connect(server.port)
            cycle = server.device.cycle
            log_error = connection_module.Connection._log_error

            def spy_error(connection, error, now):
                # Every refused message passes here (its logging is rate-limited after).
                order.append("error")
                if len(order) == 1:
                    robot.writer.write(request_line(5))
                log_error(connection, error, now)

            def spy_cycle(request, peer, now):
                order.append("robot")
                return cycle(request, peer, now)

            monkeypatch.setattr(connection_module.Connection, "_log_error", spy_error)
            monkeypatch.setattr(server.device, "cycle", spy_cycle)
            body = msgpack.packb({"type": 7})
            bad = binary.HEADER.pack(len(body)) + body
            costly.writer.write(bad * 3)  # three bad frames (errors, no requests)
            assert (await robot.read()).startswith(b"(5, 0,")
            for _ in range(3):
                error = await costly.receive()
                assert isinstance(error, ErrorMessage) and error.status == Status.MALFORMED
            await robot.close()
            await costly.close()

    asyncio.run(scenario())
    assert order[:2] == ["error", "robot"] and order.count("error") == 3


def _request_frame(seq: object) -> bytes:
    body = msgpack.packb(
        {"type": "request", "seq": seq, "t": 0.5, "q": list(Q), "x_trg": list(TARGET),
         "speed": 0.25, "accel": 1.2}
    )  # fmt: skip
    assert len(body) <= limits.MAX_FRAME_SIZE
    return binary.HEADER.pack(len(body)) + body


def test_error_text_stays_bounded_for_a_huge_seq(core):
    async def scenario():
        async with running(make_config(), core) as server:
            peer = await BinaryPeer.connect(server.port)
            # A list of 116 000 floats is refused at its header, before it is built.
            peer.writer.write(_request_frame([0.5] * 116_000))
            error = await peer.receive()
            assert isinstance(error, ErrorMessage) and error.status == Status.MALFORMED
            assert error.reason == "bad msgpack: 116000 exceeds max_array_len(64)"
            # A value that is built (a 1 MB text, 64 long texts) is quoted in short.
            for seq in ("7" * 1_000_000, ["x" * 10_000] * 64):
                peer.writer.write(_request_frame(seq))
                error = await peer.receive()
                assert isinstance(error, ErrorMessage) and error.status == Status.MALFORMED
                assert error.reason.startswith("message (request): seq: expected a number, got ")
                assert len(error.reason) < 2 * limits.MAX_QUOTED_VALUE, error.reason
            await peer.close()

    asyncio.run(scenario())


def test_a_monitor_that_cannot_keep_up_reads_slow_consumer_after_its_backlog(core, monkeypatch):
    monkeypatch.setattr(connection_module, "MONITOR_BUFFER_BYTES", 64 * 1024)

    async def scenario():
        async with running(make_config(), core) as server:
            monitors = await _monitors(server.port, 1)
            robot = await AsciiRobot.connect(server.port)
            for seq in range(5000):  # it does not read: the socket buffers fill, then ours
                await robot.exchange(request_line(seq))
                if not server.device.monitors:
                    break
            assert not server.device.monitors
            events = []
            for _ in range(20000):  # now it reads: its backlog, then why it was closed
                event = await monitors[0].receive()
                events.append(type(event).__name__)
                if not isinstance(event, CycleReport):
                    break
            assert events[-1] == "ErrorMessage" and event.status == Status.SLOW_CONSUMER
            assert "monitor backlog beyond 65536 bytes" in event.reason
            assert isinstance(await monitors[0].receive(), ConnectionClosed)
            await robot.close()

    asyncio.run(scenario())


class _CostlyClock:
    """``time`` for the server module whose every turn seems to take 0.1 s [s]."""

    def __init__(self) -> None:
        self.now = 0.0

    def perf_counter(self) -> float:
        self.now += 0.05  # two readings per turn
        return self.now


def test_a_costly_backlog_waits_in_proportion_to_its_cost(core, monkeypatch):
    monkeypatch.setattr(connection_module, "time", _CostlyClock())
    order: list[tuple[str, int]] = []

    async def scenario():
        async with running(make_config(), core) as server:
            robot = await AsciiRobot.connect(server.port)
            piper = await BinaryPeer.connect(server.port)
            cycle = server.device.cycle

            def spy(request, peer, now):
                order.append(("robot" if peer == robot.name else "piper", request.seq))
                return cycle(request, peer, now)

            monkeypatch.setattr(server.device, "cycle", spy)
            piper.writer.write(_pipelined(2))
            assert (await piper.receive()).seq == 0
            # Its next turn waits 3 x 0.1 s (BACKLOG_SHARE 0.25), at most MAX_BACKLOG_WAIT
            # (0.2 s): meanwhile the robot goes on.
            for seq in range(3):
                assert (await robot.exchange(request_line(seq))).startswith(f"({seq}, 0,".encode())
            assert (await piper.receive()).seq == 1
            await robot.close()
            await piper.close()

    asyncio.run(scenario())
    assert order == [("piper", 0), ("robot", 0), ("robot", 1), ("robot", 2), ("piper", 1)]


def test_cycles_beyond_the_pending_reports_go_out_without_diagnostics_and_say_so(core):
    device = Device(make_config(), now=0.0, core=core)
    reports: list[CycleReport] = []
    device.add_monitor(Monitor("test", lambda report: reports.append(report) or True))
    extra = 5
    for seq in range(device_module.MAX_PENDING_REPORTS + extra):
        device.cycle(Request(seq, 0.5, Q, TARGET, 0.25, 1.2, 13), "robot", now=1.0 + seq)
    # The robots outpaced the builds: the oldest went out at once, light, with a note.
    assert [r.request.seq for r in reports] == list(range(extra))
    note = f"diagnostics skipped: over {device_module.MAX_PENDING_REPORTS} cycles waiting"
    assert all(r.diagnostics["trimmed"].startswith(note) for r in reports)
    while device.publish_next():
        pass
    assert [r.request.seq for r in reports] == list(
        range(device_module.MAX_PENDING_REPORTS + extra)
    )
    assert all("delta" in r.diagnostics for r in reports[extra:])


def test_a_report_with_its_reply_time_stays_within_the_cap(core, monkeypatch):
    # Caps around the size of the diagnostics without vertices: at some of them the
    # trimmed diagnostics fill the cap to the byte, and the reply time comes on top.
    config = make_config(sensor={"source": "stream", "staleness_timeout": 5.0})
    frame = SkeletonFrame.from_dict({"t": 0.0, "humans": [human(0.5, -0.5, 1)]})
    request = Request(1, 0.0, Q, TARGET, 0.25, 1.2, 13)
    full = core.cycle(Q, TARGET, 0.25, 1.2, frame.humans).diagnostics()
    untrimmed = len(msgpack.packb(full))
    without_vertices = len(msgpack.packb(trim_diagnostics(full, untrimmed - 1)[0]))
    sizes = []
    for cap in range(without_vertices - 8, without_vertices + 40):
        monkeypatch.setattr(device_module, "MAX_REPORT_BYTES", cap)
        device = Device(config, now=0.0, core=core)
        assert device.apply_skeleton(frame, "camera", 0.0) is None
        reports = []
        device.add_monitor(Monitor("m", lambda r, got=reports: got.append(r) or True))
        assert device.cycle(request, "robot", 0.0).status == Status.OK
        device.publish_next()
        (report,) = reports
        assert "reply_time" in report.diagnostics
        sizes.append(cap - len(msgpack.packb(report.diagnostics)))
    assert min(sizes) >= 0, sizes
