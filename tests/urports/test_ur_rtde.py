"""UR's own client library, ur_rtde, against the fake UR.

``RTDEReceiveInterface`` takes no port (always 30004), so the fake listens on UR's
ports at a random loopback address (a fake that cannot listen there fails the test).
"""

from __future__ import annotations

import asyncio
import time

import dashboard_client  # ur-rtde, a test dependency: CI installs it, so never a skip
import numpy as np
import pytest
import rtde_receive

from tests.urports.helpers import loopback_address, served
from tools.fakeur.controller import CB3
from tools.sim import SimArm
from tools.urclients import RtdeClient, send_script

#: A joint target away from home and from singularities [rad].
TARGET_Q = [0.3, -1.3, 1.2, -1.6, -1.5, 0.4]

#: The longest any wait below may take [s]: a failing test fails instead of hanging.
WAIT = 15.0

STOPPED, PLAYING, PAUSED = 1, 2, 4


def wait_until(read, accept, what: str):
    """Poll ``read()`` until ``accept(value)``; the value, or a failure naming ``what``."""
    deadline = time.monotonic() + WAIT
    while True:
        value = read()
        if accept(value):
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"{what}: still {value!r} after {WAIT} s")
        time.sleep(0.02)


async def set_speed_slider(host: str, fraction: float, receive) -> None:
    """Set the slider with our RTDE client; return once ``receive`` (ur_rtde) reports it."""
    async with RtdeClient(host) as slider:
        assert await slider.negotiate_protocol_version(2)
        inputs = await slider.setup_inputs(["speed_slider_mask", "speed_slider_fraction"])
        assert inputs.valid, inputs
        assert await slider.start()
        await slider.send_inputs(inputs, [1, fraction])
        deadline = time.monotonic() + WAIT
        # ur_rtde's getters read its own cached package: quick calls, fine in a coroutine.
        while abs(receive.getSpeedScaling() - fraction) > 1e-9:
            if time.monotonic() > deadline:
                pytest.fail(f"speed_scaling: still {receive.getSpeedScaling()} after {WAIT} s")
            await asyncio.sleep(0.02)
        np.testing.assert_allclose(receive.getTargetSpeedFraction(), fraction)


def test_ur_rtde_reads_the_simulated_arm_and_its_dashboard_runs_programs(programs):
    host = loopback_address()
    with served("--host", host, "--powered", "--programs", str(programs)) as info:
        assert info["ports"]["rtde"] == 30004
        receive = rtde_receive.RTDEReceiveInterface(host)
        try:
            wait_until(receive.getTimestamp, lambda t: t > 0.0, "first data package")
            asyncio.run(send_script(host, f"def go():\n  movej({TARGET_Q}, a=3.0, v=3.0)\nend\n"))
            q = wait_until(
                receive.getActualQ,
                lambda q: np.allclose(q, TARGET_Q, atol=1e-9),
                "actual_q at the movej target",
            )
            np.testing.assert_allclose(q, TARGET_Q, atol=1e-9)
            expected_pose = SimArm("UR5", q0=TARGET_Q).actual_tcp_pose()
            np.testing.assert_allclose(receive.getActualTCPPose(), expected_pose, atol=1e-9)
            wait_until(receive.getRuntimeState, lambda s: s == STOPPED, "runtime_state")
            np.testing.assert_allclose(receive.getSpeedScaling(), 1.0)
            assert receive.getRobotMode() == 7 and receive.getSafetyMode() == 1
            assert not receive.isProtectiveStopped()

            dashboard = dashboard_client.DashboardClient(host, info["ports"]["dashboard"])
            dashboard.connect()
            try:
                assert dashboard.robotmode() == "Robotmode: RUNNING"
                dashboard.loadURP("hold.urp")
                dashboard.play()  # raises unless the reply is UR's "Starting program"
                wait_until(receive.getRuntimeState, lambda s: s == PLAYING, "runtime_state")
                assert dashboard.running()
                assert dashboard.programState() == "PLAYING hold.urp"
                dashboard.pause()
                wait_until(receive.getRuntimeState, lambda s: s == PAUSED, "runtime_state")
                assert dashboard.programState() == "PAUSED hold.urp"
                np.testing.assert_allclose(receive.getSpeedScaling(), 0.0)
                dashboard.play()
                wait_until(receive.getRuntimeState, lambda s: s == PLAYING, "runtime_state")
                dashboard.stop()
                wait_until(receive.getRuntimeState, lambda s: s == STOPPED, "runtime_state")
                assert not dashboard.running()
                assert dashboard.programState() == "STOPPED hold.urp"
                assert dashboard.polyscopeVersion() == ".".join(map(str, CB3.version))
                assert dashboard.getRobotModel() == "UR5"
            finally:
                dashboard.disconnect()

            # The speed slider, set by an RTDE client as UR allows, shows in ur_rtde's view.
            asyncio.run(set_speed_slider(host, 0.4, receive))
        finally:
            receive.disconnect()
