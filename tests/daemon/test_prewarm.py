"""Pre-warming: a throwaway cycle before an idle session's next request, invisible on the wire."""

from __future__ import annotations

import asyncio

import pytest
from daemon_helpers import AsciiRobot, BinaryPeer, human, make_config, request_line, running

from protocol.messages import Request, Skeleton
from protocol.skeleton import SkeletonFrame
from smartdevice.connection import PREWARM_STEPS
from smartdevice.device import Device, Monitor
from smartdevice.sensors import REPLY_ALLOWANCE

#: Robot period of these tests [s]: long enough to pre-warm (>= 2 leads), short enough to
#: keep the tests quick.
PERIOD = 0.025

#: Pre-warm lead of these tests [s]: long enough that the second warm-up (at half of it)
#: fits after the first even when the loop's timer fires a millisecond late.
LEAD = 0.010

#: Requests per robot session [-].
REQUESTS = 8


def streaming(lead: float):
    """A cell with a camera stream that never goes stale during a test, and ``lead``.

    On the controller clock, so that a frame's age (and so every reply) depends on the
    requests' stamps only, not on when the host ran them.
    """
    return make_config(
        sensor={"source": "stream", "staleness_timeout": 30.0, "stream_clock": "controller"},
        network={"prewarm_lead": lead},
    )


async def _session(core, lead: float, period: float) -> tuple[list[bytes], int, int]:
    """REQUESTS requests ``period`` apart [s]; returns the replies, pre-warms and cycles."""
    async with running(streaming(lead), core) as server:
        camera = await BinaryPeer.connect(server.sensor_port)
        frame = SkeletonFrame.from_dict({"t": 0.5, "humans": [human(0.9, -1.2)]})
        await camera.send_and_receive(Skeleton(frame, seq=1, ack=True))
        robot = await AsciiRobot.connect(server.port)
        replies = []
        for seq in range(REQUESTS):
            # One controller time: every request sees the frame equally old.
            replies.append(await robot.exchange(request_line(seq, t=0.5)))
            if period:
                await asyncio.sleep(period)
        await robot.close()
        await camera.close()
        return replies, server.device.prewarms, server.device.cycles


def test_a_periodic_robot_is_prewarmed_and_gets_the_same_replies(core):
    warmed, prewarms, cycles = asyncio.run(_session(core, LEAD, PERIOD))
    cold, no_prewarms, _ = asyncio.run(_session(core, 0.0, PERIOD))
    # From the second request on, every idle gap gets its PREWARM_STEPS warm-ups (the
    # last one too: the robot sleeps a period before it closes).
    intervals = REQUESTS - 1
    # The second of an interval is skipped only if the first ended too late (a slow host).
    assert intervals < prewarms <= PREWARM_STEPS * intervals, prewarms
    assert no_prewarms == 0
    assert cycles == REQUESTS  # warm-ups are not cycles
    assert warmed == cold
    # The operator slows the arm and makes it dodge: the occupancy and dodge paths ran.
    replies = [line.strip(b"()\n").split(b", ") for line in warmed]
    assert all(r[1] == b"0" and 0.0 < float(r[2]) < 1.0 and r[3] != b"0" for r in replies), warmed


def test_a_robot_faster_than_two_leads_is_not_prewarmed(core):
    _, prewarms, cycles = asyncio.run(_session(core, 0.010, 0.0))
    assert cycles == REQUESTS and prewarms == 0


def test_prewarm_is_skipped_right_after_a_cycle_and_publishes_nothing(core):
    config = make_config(network={"prewarm_lead": 0.003})
    device = Device(config, now=0.0, core=core)
    reports = []
    device.add_monitor(Monitor("test", lambda report: reports.append(report) or True))
    request = Request(1, 0.5, (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0),
                      (0.3, -0.45, 0.25, 0.0, 3.1416, 0.0), 0.25, 1.2, 13)  # fmt: skip
    device.cycle(request, "robot", now=10.0)
    assert not device.prewarm(request, now=10.002)  # 2 ms after a cycle: still warm
    assert device.prewarm(request, now=10.027)
    while device.publish_next():  # the reports are built after the replies
        pass
    assert device.prewarms == 1 and device.cycles == 1 and len(reports) == 1


def test_prewarm_grows_the_humans_for_the_same_frame_age_as_the_cycle(core):
    """A warm-up computes what its request would: the same frame, equally old."""
    seen: list[float] = []
    stamps: list[float | None] = []

    class Spy:
        def cycle_for(self, request, frame, *, frame_age: float = 0.0):
            seen.append(frame_age)
            stamps.append(None if frame is None else frame.t)
            return core.cycle_for(request, frame, frame_age=frame_age)

    config = make_config(
        sensor={"source": "stream", "stream_clock": "controller"},
        network={"prewarm_lead": 0.003},
    )
    device = Device(config, now=0.0, core=Spy())
    frame = SkeletonFrame.from_dict({"t": 0.44, "humans": [human(0.9, -1.2)]})
    device.apply_skeleton(frame, "camera", 0.0)
    request = Request(1, 0.5, (0.0, -1.5708, 1.5708, -1.5708, -1.5708, 0.0),
                      (0.3, -0.45, 0.25, 0.0, 3.1416, 0.0), 0.25, 1.2, 13)  # fmt: skip
    assert device.prewarm(request, now=10.0)
    device.cycle(request, "robot", now=10.03)
    assert seen == [pytest.approx(0.06 + REPLY_ALLOWANCE)] * 2
    assert stamps == [0.44] * 2  # the same frame: tracked measures the same velocities
