"""RTDE: the protocol core without I/O, and the project's own client over real TCP."""

from __future__ import annotations

import asyncio
import struct

import numpy as np
import pytest

from tests.urports.helpers import served
from tools.fakeur.ports.rtde import (
    InputOwners,
    RtdeConnection,
    pack,
)
from tools.fakeur.ports.rtde_variables import OUTPUTS
from tools.fakeur.robot import FakeRobot
from tools.sim import SimArm
from tools.urclients import RtdeClient

#: Names ur_rtde's RTDEReceiveInterface asks for by default (its 37 fields).
UR_RTDE_DEFAULTS = (
    "timestamp,target_q,target_qd,target_qdd,target_current,target_moment,actual_q,"
    "actual_qd,actual_current,joint_control_output,actual_TCP_pose,actual_TCP_speed,"
    "actual_TCP_force,target_TCP_pose,target_TCP_speed,actual_digital_input_bits,"
    "joint_temperatures,actual_execution_time,robot_mode,joint_mode,safety_mode,"
    "actual_tool_accelerometer,speed_scaling,target_speed_fraction,actual_momentum,"
    "actual_main_voltage,actual_robot_voltage,actual_robot_current,actual_joint_voltage,"
    "actual_digital_output_bits,runtime_state,standard_analog_input0,standard_analog_input1,"
    "standard_analog_output0,standard_analog_output1,robot_status_bits,safety_status_bits"
).split(",")


def messages(data: bytes) -> list[tuple[int, bytes]]:
    """Split RTDE bytes into (type, payload) pairs; every byte must belong to one."""
    out = []
    while data:
        size, kind = struct.unpack_from(">HB", data)
        assert 3 <= size <= len(data), (size, len(data))
        out.append((kind, data[3:size]))
        data = data[size:]
    return out


@pytest.fixture
def robot() -> FakeRobot:
    return FakeRobot(SimArm("UR5"), "UR5", powered=True)


def v2_session(robot: FakeRobot, owners: InputOwners | None = None) -> RtdeConnection:
    session = RtdeConnection(robot, owners or InputOwners())
    assert messages(session.receive_data(pack(ord("V"), struct.pack(">H", 2)), 0.0)) == [
        (ord("V"), b"\x01")
    ]
    return session


def test_every_default_field_of_ur_rtde_is_served():
    assert [n for n in UR_RTDE_DEFAULTS if n not in OUTPUTS] == []
    assert len(UR_RTDE_DEFAULTS) == 37


def test_version_2_handshake_outputs_and_data_fed_whole_and_byte_by_byte(robot):
    requests = (
        pack(ord("V"), struct.pack(">H", 2))
        + pack(ord("v"))
        + pack(ord("O"), struct.pack(">d", 125.0) + b"actual_q, runtime_state ,robot_mode,")
        + pack(ord("S"))
    )
    whole = RtdeConnection(robot, InputOwners()).receive_data(requests, 0.0)
    session = RtdeConnection(robot, InputOwners())
    pieces = b"".join(session.receive_data(requests[i : i + 1], 0.0) for i in range(len(requests)))
    assert pieces == whole
    replies = messages(whole)
    assert [k for k, _ in replies] == [ord(c) for c in "VvOS"]
    assert replies[0][1] == b"\x01" and replies[3][1] == b"\x01"
    assert struct.unpack(">IIII", replies[1][1]) == robot.controller.version
    assert robot.controller.version[0] == 3  # a CB3: ur_rtde picks 125 Hz from this
    assert replies[2][1] == b"\x01VECTOR6D,UINT32,INT32"
    (kind, payload), = messages(session.due_packages(0.0))  # fmt: skip
    assert kind == ord("U") and payload[0] == 1
    values = struct.unpack(">6dIi", payload[1:])
    np.testing.assert_allclose(values[:6], robot.arm.actual_q())
    assert values[6:] == (1, 7)  # STOPPED, RUNNING


def test_unknown_names_are_not_found_and_the_recipe_is_refused(robot):
    session = v2_session(robot)
    reply = session.receive_data(
        pack(ord("O"), struct.pack(">d", 10.0) + b"actual_q,no_such_field"), 0.0
    )
    assert messages(reply) == [(ord("O"), b"\x00VECTOR6D,NOT_FOUND")]
    assert session.outputs == {}


def test_data_packages_come_at_the_requested_rate_of_a_simulated_clock(robot):
    session = v2_session(robot)
    session.receive_data(pack(ord("O"), struct.pack(">d", 50.0) + b"timestamp"), 0.0)
    session.receive_data(pack(ord("O"), struct.pack(">d", 10.0) + b"runtime_state"), 0.0)
    session.receive_data(pack(ord("S")), 0.0)
    counts = {1: 0, 2: 0}
    for tick in range(1000):  # one second of 1 ms ticks
        for kind, payload in messages(session.due_packages(tick * 0.001)):
            assert kind == ord("U")
            counts[payload[0]] += 1
    assert counts == {1: 50, 2: 10}
    session.receive_data(pack(ord("P")), 1.0)
    assert session.due_packages(2.0) == b""


def test_a_frequency_above_the_controllers_is_clamped_and_a_bad_one_refused(robot):
    session = v2_session(robot)
    session.receive_data(pack(ord("O"), struct.pack(">d", 1000.0) + b"timestamp"), 0.0)
    np.testing.assert_allclose(session.outputs[1].period, 0.008)
    reply = messages(
        session.receive_data(pack(ord("O"), struct.pack(">d", 0.0) + b"timestamp"), 0.0)
    )
    assert [k for k, _ in reply] == [ord("M"), ord("O")]
    assert reply[1][1] == b"\x00DOUBLE"


def test_version_1_has_no_recipe_ids_on_outputs(robot):
    session = RtdeConnection(robot, InputOwners())
    session.receive_data(pack(ord("V"), struct.pack(">H", 1)), 0.0)
    reply = messages(session.receive_data(pack(ord("O"), b"robot_mode"), 0.0))
    assert reply == [(ord("O"), b"INT32")]
    session.receive_data(pack(ord("S")), 0.0)
    assert messages(session.due_packages(0.0)) == [(ord("U"), struct.pack(">i", 7))]


def test_unsupported_protocol_version_is_refused(robot):
    session = RtdeConnection(robot, InputOwners())
    reply = session.receive_data(pack(ord("V"), struct.pack(">H", 3)), 0.0)
    assert messages(reply) == [(ord("V"), b"\x00")]
    assert session.version == 1


def test_inputs_have_ids_per_connection_and_are_owned_by_one(robot):
    owners = InputOwners()
    first, second = v2_session(robot, owners), v2_session(robot, owners)
    names = b"speed_slider_mask,speed_slider_fraction"
    assert messages(first.receive_data(pack(ord("I"), names), 0.0)) == [
        (ord("I"), b"\x01UINT32,DOUBLE")
    ]
    assert messages(second.receive_data(pack(ord("I"), b"input_int_register_3"), 0.0)) == [
        (ord("I"), b"\x01INT32")
    ]
    assert messages(second.receive_data(pack(ord("I"), names), 0.0)) == [
        (ord("I"), b"\x00IN_USE,IN_USE")
    ]
    first.close()
    assert messages(second.receive_data(pack(ord("I"), names), 0.0))[0][1][0] == 2


def test_input_packages_move_the_speed_slider_and_the_registers(robot):
    session = v2_session(robot)
    session.receive_data(
        pack(ord("I"), b"speed_slider_mask,speed_slider_fraction,input_double_register_5"), 0.0
    )
    session.receive_data(pack(ord("U"), b"\x01" + struct.pack(">Idd", 0, 0.3, 2.5)), 0.0)
    assert robot.speed_slider == 1.0  # mask 0: the fraction is ignored, as on UR
    assert robot.registers.input_float[5] == 2.5
    session.receive_data(pack(ord("U"), b"\x01" + struct.pack(">Idd", 1, 0.3, 2.5)), 0.0)
    assert robot.speed_slider == 0.3
    np.testing.assert_allclose(robot.arm.speed_fraction, 0.3)
    warning = messages(session.receive_data(pack(ord("U"), b"\x09"), 0.0))
    assert [k for k, _ in warning] == [ord("M")]


async def _outputs_after(
    robot: FakeRobot, session: RtdeConnection, outputs: bytes, script: str
) -> bytes:
    """Subscribe ``outputs`` (comma-separated names) at 125 Hz, start, run ``script`` to
    its end: the values of the one data package due after it (recipe id stripped)."""
    session.receive_data(pack(ord("O"), struct.pack(">d", 125.0) + outputs), 0.0)
    session.receive_data(pack(ord("S")), 0.0)
    assert robot.run_script(script)
    result = await robot.join()
    assert result.status == "finished", result
    (_, payload), = messages(session.due_packages(1.0))  # fmt: skip
    return payload[1:]


def test_scripts_read_the_input_registers_and_clients_read_the_outputs():
    script = (
        "def registers():\n"
        "  total = read_input_integer_register(3) + read_input_float_register(30)\n"
        "  write_output_float_register(2, total)\n"
        "  write_output_integer_register(47, read_input_integer_register(3) * 2)\n"
        "  write_output_boolean_register(70, read_input_boolean_register(65))\n"
        "end\n"
    )

    async def scenario() -> list:
        robot = FakeRobot(SimArm("UR5"), "UR5", powered=True, realtime=False)
        session = v2_session(robot)
        names = b"input_int_register_3,input_double_register_30,input_bit_register_65"
        assert messages(session.receive_data(pack(ord("I"), names), 0.0)) == [
            (ord("I"), b"\x01INT32,DOUBLE,BOOL")
        ]
        body = struct.pack(">id?", 42, 1.5, True)
        session.receive_data(pack(ord("U"), b"\x01" + body), 0.0)
        outputs = b"output_double_register_2,output_int_register_47,output_bit_register_70"
        payload = await _outputs_after(robot, session, outputs, script)
        return list(struct.unpack(">di?", payload))

    assert asyncio.run(scenario()) == [43.5, 84, True]


def test_clients_read_the_digital_outputs_a_script_set():
    script = (
        "def outputs():\n"
        "  set_standard_digital_out(2, True)\n"
        "  set_configurable_digital_out(1, True)\n"
        "  set_tool_digital_out(0, True)\n"
        "  set_standard_digital_out(5, False)\n"
        "end\n"
    )

    async def scenario() -> int:
        robot = FakeRobot(SimArm("UR5"), "UR5", powered=True, realtime=False)
        session = v2_session(robot)
        payload = await _outputs_after(robot, session, b"actual_digital_output_bits", script)
        return struct.unpack(">Q", payload)[0]

    # Standard pins are bits 0-7, configurable 8-15, tool 16-17.
    assert asyncio.run(scenario()) == (1 << 2) | (1 << 9) | (1 << 16)


def test_the_slider_slows_a_program_on_the_simulated_clock():
    async def run_movej(fraction: float) -> float:
        robot = FakeRobot(SimArm("UR5"), "UR5", powered=True, realtime=False)
        robot.set_speed_slider(fraction)
        assert robot.run_script("def go():\n  movej([0.5, -1.2, 1.2, -1.5, -1.5, 0.3])\nend\n")
        result = await robot.join()
        assert result.status == "finished", result
        return result.sim_time

    full, half = asyncio.run(run_movej(1.0)), asyncio.run(run_movej(0.5))
    assert half > 1.8 * full  # the slider runs moves on a clock slowed by the fraction


def test_own_client_handshakes_in_both_versions_over_tcp():
    async def scenario(port: int) -> None:
        async with RtdeClient("127.0.0.1", port) as client:
            assert await client.negotiate_protocol_version(2)
            assert (await client.controller_version())[0] == 5
            recipe = await client.setup_outputs(["actual_q", "speed_scaling", "nothing"], 100.0)
            assert recipe.recipe_id == 0 and recipe.types[-1] == "NOT_FOUND"
            recipe = await client.setup_outputs(["timestamp", "actual_q", "robot_mode"], 100.0)
            assert recipe.valid and recipe.recipe_id == 1
            assert await client.start()
            first, second = await client.receive(), await client.receive()
            assert second["timestamp"] > first["timestamp"]
            np.testing.assert_allclose(first["actual_q"], SimArm("UR5e").actual_q())
            assert first["robot_mode"] == 7
            assert await client.pause()
        async with RtdeClient("127.0.0.1", port) as client:
            assert await client.negotiate_protocol_version(1)
            recipe = await client.setup_outputs(["runtime_state", "safety_mode"])
            assert recipe.types == ("UINT32", "INT32")
            assert await client.start()
            assert await client.receive() == {"recipe_id": 1, "runtime_state": 1, "safety_mode": 1}

    with served("--free-ports", "--model", "UR5e", "--powered") as info:
        asyncio.run(scenario(info["ports"]["rtde"]))
