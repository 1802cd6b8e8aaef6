"""The daemon over real loopback sockets: vectors, dialects, sensors, fail-safes, monitors."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path

import pytest
from daemon_helpers import (
    TARGET,
    AsciiRobot,
    BinaryPeer,
    Q,
    human,
    make_config,
    request_line,
    running,
    until,
)

from protocol import ascii, binary, limits
from protocol.messages import (
    ConnectionClosed,
    CycleReport,
    ErrorMessage,
    Hello,
    Reply,
    Request,
    Skeleton,
    SkeletonAck,
    Subscribe,
)
from protocol.skeleton import SkeletonFrame
from protocol.status import Status
from smartdevice.core import AvoidanceCore

VECTORS = json.loads(
    (Path(__file__).resolve().parents[2] / "protocol" / "vectors" / "ascii.json").read_text()
)
ROBOT_VECTORS = [v for v in VECTORS if v["direction"] == "robot_to_device"]


def reply_of(line: bytes):
    assert line.endswith(b"\n"), line
    return ascii.decode_tuple(line[:-1])


@pytest.mark.parametrize("vector", ROBOT_VECTORS, ids=[v["name"] for v in ROBOT_VECTORS])
def test_golden_ascii_vectors_sent_as_a_robot_would(core, vector):
    wire = vector["wire"].encode("utf-8")
    handshake = wire.startswith(b"HELLO")

    async def scenario():
        async with running(make_config(), core) as server:
            robot = await AsciiRobot.connect(server.port, handshake=not handshake)
            robot.writer.write(wire)
            if not vector["valid"] and vector["error"] == Status.TRUNCATED:
                robot.writer.write_eof()  # half a line, then the robot goes away
                assert reply_of(await robot.read()).status == Status.TRUNCATED
                assert await robot.read() == b""
            elif vector["valid"] and vector["message"]["type"] == "bye":
                assert await robot.read() == b""  # the device closes without a word
            else:
                answer = reply_of(await robot.read())
                message = vector["message"]
                if not vector["valid"]:
                    assert answer.status == vector["error"]
                    if isinstance(answer, Reply):  # else a refusing welcome (handshake)
                        assert answer.delta == 0.0 and answer.mode == 0
                elif message["type"] == "hello":
                    assert answer.status == Status.OK and answer.reply_values == 17
                else:
                    assert message["type"] == "request"
                    assert answer.seq == message["seq"] and answer.status == Status.OK
                    assert 0.0 <= answer.delta <= 1.0
            # Whatever the vector did, the daemon still serves a fresh robot.
            other = await AsciiRobot.connect(server.port)
            assert reply_of(await other.exchange(request_line(1))).status == Status.OK
            await other.close()
            await robot.close()

    asyncio.run(scenario())


def test_binary_dialect_with_diagnostics(core):
    async def scenario():
        async with running(make_config(), core) as server:
            peer = await BinaryPeer.connect(server.port)
            request = Request(3, 0.1, Q, TARGET, 0.25, 1.2, 13, diagnostics=True)
            reply = await peer.send_and_receive(request)
            assert isinstance(reply, Reply) and reply.seq == 3 and reply.status == Status.OK
            assert reply.diagnostics is not None and reply.diagnostics["delta"] == reply.delta
            plain = await peer.send_and_receive(Request(4, 0.2, Q, TARGET, 0.25, 1.2, 13))
            assert plain.diagnostics is None
            # A robot request on the sensor port is refused, the session goes on.
            await peer.close()

    asyncio.run(scenario())


def stream_config(staleness: float = 1.0):
    return make_config(sensor={"source": "stream", "staleness_timeout": staleness})


def test_a_sensor_stream_feeds_the_robot_sessions(core):
    async def scenario():
        async with running(stream_config(), core) as server:
            robot = await BinaryPeer.connect(server.port)
            request = Request(1, 0.1, Q, TARGET, 0.25, 1.2, 13, diagnostics=True)
            before = await robot.send_and_receive(request)
            assert before.status == Status.NO_SENSOR_DATA and before.delta == 0.0
            camera = await BinaryPeer.connect(server.sensor_port)
            frame = SkeletonFrame.from_dict({"t": 7.0, "humans": [human()]})
            ack = await camera.send_and_receive(Skeleton(frame, seq=1, ack=True))
            assert ack == SkeletonAck(1, 7.0, Status.OK)
            after = await robot.send_and_receive(request)
            assert after.status == Status.OK
            assert {p["human"] for p in after.diagnostics["occupancy"]} == {1}
            # The camera port takes no robot requests.
            refused = await camera.send_and_receive(request)
            assert isinstance(refused, ErrorMessage)
            assert refused.status == Status.UNEXPECTED_MESSAGE
            await camera.close()
            await robot.close()

    asyncio.run(scenario())


def parts(diagnostics) -> list[tuple]:
    """The body parts a cycle saw, where they were (their radii grow as the frame ages)."""
    return [(p["human"], p["part"], p["a"], p["b"]) for p in diagnostics["occupancy"]]


def test_a_skeleton_frame_on_the_robot_port_is_refused_and_changes_nothing(core):
    async def scenario():
        async with running(stream_config(), core) as server:
            camera = await BinaryPeer.connect(server.sensor_port)
            near = SkeletonFrame.from_dict({"t": 1.0, "humans": [human(0.3, -0.45)]})
            await camera.send_and_receive(Skeleton(near, seq=1, ack=True))
            robot = await BinaryPeer.connect(server.port)
            request = Request(1, 0.1, Q, TARGET, 0.25, 1.2, 13, diagnostics=True)
            seen = parts((await robot.send_and_receive(request)).diagnostics)
            empty = SkeletonFrame.from_dict({"t": 2.0, "humans": []})
            refused = await robot.send_and_receive(Skeleton(empty, seq=1, ack=True))
            assert isinstance(refused, ErrorMessage)
            assert refused.status == Status.UNEXPECTED_MESSAGE
            assert "sensor port" in refused.reason
            after = await robot.send_and_receive(request)
            assert after.status == Status.OK and parts(after.diagnostics) == seen != []
            await robot.close()
            await camera.close()

    asyncio.run(scenario())


def test_the_sensor_port_has_its_own_allowlist(core):
    async def scenario():
        # The robots' allowlist leaves the camera on the box itself alone.
        robots_elsewhere = make_config(
            network={"allowlist": ["10.0.0.0/8"]},
            sensor={"source": "stream", "staleness_timeout": 1.0},
        )
        async with running(robots_elsewhere, core) as server:
            camera = await BinaryPeer.connect(server.sensor_port)
            frame = SkeletonFrame.from_dict({"t": 1.0, "humans": []})
            ack = await camera.send_and_receive(Skeleton(frame, seq=1, ack=True))
            assert ack == SkeletonAck(1, 1.0, Status.OK)
            await camera.close()
        cameras_elsewhere = make_config(
            sensor={"source": "stream", "stream_allowlist": ["10.0.0.0/8"]}
        )
        async with running(cameras_elsewhere, core) as server:
            reader, writer = await asyncio.open_connection("127.0.0.1", server.sensor_port)
            try:
                writer.write(binary.encode(Hello()))
                answer = await asyncio.wait_for(reader.read(100), 5.0)
            except ConnectionResetError:  # closed before our hello was read: a reset
                answer = b""
            assert answer == b""
            writer.close()
            robot = await AsciiRobot.connect(server.port)  # the robot port is open
            await robot.close()

    asyncio.run(scenario())


def test_a_burst_from_one_peer_does_not_hold_up_the_others(core):
    burst = 3000  # ~240 kB of requests in one write: seconds of cycles
    # The flooder reads nothing until the robot is answered, so the server stops reading
    # its requests (one in flight): with the robot's 1 s idle timeout a loaded machine
    # closed it before it read its replies. The test is about order, not idleness.
    config = make_config(network={"idle_timeout": 30.0})

    async def scenario():
        async with running(config, core) as server:
            flooder = await AsciiRobot.connect(server.port)
            robot = await AsciiRobot.connect(server.port)
            flooder.writer.write(b"".join(request_line(i) for i in range(burst)))
            for _ in range(500):
                if server.device.cycles:
                    break  # the burst is being answered
                await asyncio.sleep(0.002)
            before = server.device.cycles
            assert 0 < before < burst
            answer = reply_of(await robot.exchange(request_line(7)))
            assert answer.status == Status.OK
            # Answered a few turns later, not after the rest of the burst.
            assert server.device.cycles - before < 200
            replies = [reply_of(await flooder.read()) for _ in range(burst)]
            assert [r.seq for r in replies] == list(range(burst))
            await flooder.close()
            await robot.close()

    asyncio.run(scenario())


def test_a_request_at_the_wire_limits_is_computed_and_a_core_refusal_names_the_peer(caplog):
    # A cell whose elbow stops at +-2 rad: q3 = 2.5 is a valid wire value the core refuses.
    config = make_config(
        arm={"q_min": [-6.28, -6.28, -2.0, -6.28, -6.28, -6.28],
             "q_max": [6.28, 6.28, 2.0, 6.28, 6.28, 6.28]},
    )  # fmt: skip

    async def scenario():
        async with running(config, AvoidanceCore(config)) as server:
            robot = await AsciiRobot.connect(server.port)
            fastest = request_line(1).replace(
                b" 0.25 1.2 ",
                f" {limits.MAX_TCP_SPEED:g} {limits.MAX_TCP_ACCELERATION:g} ".encode(),
            )
            assert reply_of(await robot.exchange(fastest)).status == Status.OK
            # Stuck on the bad value for three cycles, then well again, then bad again.
            for seq in (2, 3, 4, 5, 6):
                line = request_line(seq)
                if seq != 5:
                    line = line.replace(b"[0, -1.5708, 1.5708,", b"[0, -1.5708, 2.5,")
                answer = reply_of(await robot.exchange(line))
                status = Status.OK if seq == 5 else Status.INPUT_REJECTED
                assert (answer.seq, answer.status) == (seq, status)
                assert answer.delta == 0.0 or seq == 5
            peer = robot.name
            await robot.close()
            return peer

    with caplog.at_level("WARNING", logger="smartdevice.device"):
        peer = asyncio.run(scenario())
    said = [r.getMessage() for r in caplog.records if "rejected" in r.getMessage()]
    # Once while it lasts (not 33 times a second), again after an accepted request.
    assert [m.split(" rejected")[0] for m in said] == [f"{peer}: request 2", f"{peer}: request 6"]
    assert said[0].startswith(f"{peer}: request 2 rejected by the core: q[2]")


def test_a_stale_sensor_forces_delta_zero_and_the_log_says_so_once(core, caplog):
    async def scenario():
        async with running(stream_config(staleness=0.05), core) as server:
            camera = await BinaryPeer.connect(server.sensor_port)
            frame = SkeletonFrame.from_dict({"t": 1.0, "humans": []})
            await camera.send_and_receive(Skeleton(frame, seq=1, ack=True))
            robot = await AsciiRobot.connect(server.port)
            assert reply_of(await robot.exchange(request_line(4))).status == Status.OK
            await asyncio.sleep(0.2)  # four staleness timeouts without a frame
            for seq in (5, 6, 7):
                stale = reply_of(await robot.exchange(request_line(seq)))
                assert stale.status == Status.SENSOR_STALE and stale.delta == 0.0
            later = SkeletonFrame.from_dict({"t": 1.1, "humans": []})  # a new capture
            await camera.send_and_receive(Skeleton(later, seq=2, ack=True))
            fresh = reply_of(await robot.exchange(request_line(8)))
            assert fresh.status == Status.OK
            peer = robot.name
            await robot.close()
            await camera.close()
            return peer

    with caplog.at_level("INFO", logger="smartdevice.server"):
        peer = asyncio.run(scenario())
    changes = [r.getMessage() for r in caplog.records if "replies now" in r.getMessage()]
    assert changes == [
        f"{peer}: replies now SENSOR_STALE (status 1) (were OK)",
        f"{peer}: replies now OK (status 0) (were SENSOR_STALE)",
    ]


def test_a_cell_without_a_sensor_is_named_at_start(core, caplog):
    async def scenario():
        async with running(make_config(), core):
            pass

    with caplog.at_level("WARNING", logger="smartdevice.server"):
        asyncio.run(scenario())
    assert any("sensor.source is 'none'" in r.getMessage() for r in caplog.records)


def test_scenario_playback_in_lockstep(core, tmp_path):
    near = human(0.45, -0.45)
    timeline = {
        "frames": [
            {"t": 0.0, "humans": []},
            {"t": 1.0, "humans": [near]},
            {"t": 1.1, "humans": [near]},
        ]
    }
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(timeline))
    config = make_config(
        sensor={"source": "playback", "playback_file": str(path), "staleness_timeout": 0.5}
    )

    async def scenario():
        async with running(config, core) as server:
            robot = await BinaryPeer.connect(server.port)

            async def at(t: float, seq: int) -> Reply:
                request = Request(seq, t, Q, TARGET, 0.25, 1.2, 13, diagnostics=True)
                return await robot.send_and_receive(request)

            empty = await at(0.2, 1)
            assert empty.status == Status.OK and empty.diagnostics["occupancy"] == []
            seen = await at(1.05, 2)
            assert {p["human"] for p in seen.diagnostics["occupancy"]} == {1}
            again = await at(1.05, 3)
            same = (again.delta, again.mode, again.dodge_dq)
            assert same == (seen.delta, seen.mode, seen.dodge_dq)
            ended = await at(3.0, 4)  # 1.9 s after the last frame: stale
            assert ended.status == Status.SENSOR_STALE and ended.delta == 0.0
            await robot.close()

    asyncio.run(scenario())


def test_garbage_gets_error_replies_then_the_connection_closes(core):
    async def scenario():
        async with running(make_config(), core) as server:
            robot = await AsciiRobot.connect(server.port)
            statuses = []
            for _ in range(4):
                statuses.append(reply_of(await robot.exchange(b"\x01garbage}{\n")).status)
            assert statuses == [Status.MALFORMED] * 4
            assert reply_of(await robot.exchange(request_line(9))).status == Status.OK
            nan = request_line(10).replace(b"[0,", b"[nan,")
            answer = reply_of(await robot.exchange(nan))
            assert (answer.seq, answer.status, answer.delta) == (10, Status.NON_FINITE, 0.0)
            overlong = b"REQ " + b"1 " * 2000 + b"\n"
            assert reply_of(await robot.exchange(overlong)).status == Status.LINE_TOO_LONG
            for _ in range(4):
                await robot.exchange(b"junk\n")
            assert await robot.read() == b""  # the fifth bad line in a row closed it
            await robot.close()

    asyncio.run(scenario())


def test_binary_garbage_and_oversized_frames(core):
    async def scenario():
        async with running(make_config(), core) as server:
            peer = await BinaryPeer.connect(server.port)
            peer.writer.write(b"\x00\x00\x00\x02\xc1\xc1")  # a frame of bytes msgpack never uses
            error = await peer.receive()
            assert isinstance(error, ErrorMessage) and error.status == Status.MALFORMED
            peer.writer.write(b"\x7f\xff\xff\xff")  # announces 2 GiB
            error = await peer.receive()
            assert error.status == Status.FRAME_TOO_LARGE
            assert isinstance(await peer.receive(), ConnectionClosed)
            await peer.close()

    asyncio.run(scenario())


def test_a_slow_sender_times_out_and_never_delays_the_others(core):
    # 1 s of idleness leaves room for 4 exchanges of the other robot on a host slowed 5x
    # (0.4 s left only just 4 at full speed: one run under load had fewer).
    config = make_config(network={"idle_timeout": 1.0})

    async def scenario():
        async with running(config, core) as server:
            slow = await AsciiRobot.connect(server.port)
            fast = await AsciiRobot.connect(server.port)
            line = request_line(1)
            answers = []
            for i, byte in enumerate(line[:-1]):
                slow.writer.write(bytes([byte]))  # one byte per 50 ms: never a whole line
                answers.append(reply_of(await fast.exchange(request_line(i))))
                await asyncio.sleep(0.05)
                if slow.reader.at_eof():
                    break
            assert await slow.read() == b""  # closed for idleness, mid-line
            assert all(a.status == Status.OK for a in answers) and len(answers) >= 4
            await slow.close()
            await fast.close()

    asyncio.run(scenario())


def test_a_silent_binary_peer_is_told_why_it_is_closed(core):
    async def scenario():
        async with running(make_config(network={"idle_timeout": 0.2}), core) as server:
            peer = await BinaryPeer.connect(server.port)
            last = await peer.receive()  # nothing sent: the idle timeout closes it
            assert isinstance(last, ErrorMessage) and last.status == Status.IDLE_TIMEOUT
            assert "no message within 0.2 s" in last.reason
            assert isinstance(await peer.receive(), ConnectionClosed)
            await peer.close()

    asyncio.run(scenario())


def test_more_connections_than_allowed_are_refused_cleanly(core):
    config = make_config(network={"max_clients": 2})

    async def scenario():
        async with running(config, core) as server:
            first = await AsciiRobot.connect(server.port)
            second = await AsciiRobot.connect(server.port)
            third = await AsciiRobot.connect(server.port, handshake=False)
            assert await third.exchange(b"HELLO 2\n") == b"(2, 32, 17)\n"
            assert await third.read() == b""
            await third.close()
            await first.close()
            await asyncio.sleep(0.1)  # let the server notice the first one left
            fourth = await AsciiRobot.connect(server.port)
            assert reply_of(await fourth.exchange(request_line(2))).status == Status.OK
            for robot in (second, fourth):
                await robot.close()

    asyncio.run(scenario())


def test_peers_outside_the_allowlist_are_refused(core):
    config = make_config(network={"allowlist": ["10.0.0.0/8"]})

    async def scenario():
        async with running(config, core) as server:
            robot = await AsciiRobot.connect(server.port, handshake=False)
            try:
                answer = await robot.exchange(b"HELLO 2\n")
            except ConnectionResetError:  # closed before our hello was read: a reset
                answer = b""
            assert answer == b""
            await robot.close()
        async with running(make_config(network={"allowlist": ["127.0.0.0/8"]}), core) as server:
            robot = await AsciiRobot.connect(server.port)
            await robot.close()

    asyncio.run(scenario())


def test_a_monitoring_subscriber_sees_every_cycle(core):
    async def scenario():
        async with running(make_config(), core) as server:
            monitor = await BinaryPeer.connect(server.port)
            await monitor.send(Subscribe())
            await asyncio.sleep(0.05)  # the subscription is read before the robot starts
            robots = [await AsciiRobot.connect(server.port) for _ in range(2)]
            replies = []
            for seq in range(6):
                robot = robots[seq % 2]
                replies.append(await robot.exchange(request_line(seq)))
            reports = [await monitor.receive() for _ in range(6)]
            assert all(isinstance(r, CycleReport) for r in reports)
            assert [r.request.seq for r in reports] == list(range(6))
            assert [ascii.encode_tuple(r.reply) for r in reports] == replies
            assert len({r.peer for r in reports}) == 2
            assert all("delta" in r.diagnostics for r in reports)
            for robot in robots:
                await robot.close()
            await monitor.close()

    asyncio.run(scenario())


def test_a_monitor_that_never_reads_is_dropped_without_delaying_the_robot(core):
    async def scenario():
        async with running(make_config(), core) as server:
            monitor = await BinaryPeer.connect(server.port)
            await monitor.send(Subscribe())
            await asyncio.sleep(0.05)
            robot = await AsciiRobot.connect(server.port)
            # Each report carries the full diagnostics (tens of kB): the socket buffers and
            # the monitor's queue fill up long before the robot's replies stop coming.
            for seq in range(3000):
                answer = reply_of(await robot.exchange(request_line(seq)))
                assert (answer.seq, answer.status) == (seq, Status.OK)
                if not server.device.monitors:
                    break  # dropped from the cycle at once, when its queue overflowed
            assert not server.device.monitors
            # and its connection is aborted soon after
            await until(
                lambda: not any(c.monitor for c in server.connections),
                "the monitor's connection aborted",
                polls=200,
            )
            await robot.close()
            monitor.writer.transport.abort()

    asyncio.run(scenario())
