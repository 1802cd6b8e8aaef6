"""The manual's names beyond the first tables (issue 17, item 2): the ones the name list
of a URScript editor extension had and we lacked. Simulated ones return what the
simulated arm and the program's state say; accepted ones warn once; wrong arguments are
script errors at the call, naming the value."""

from __future__ import annotations

import asyncio
import logging

import numpy as np
import pytest

from tools.fakeur.builtins import IMPLEMENTATIONS
from tools.fakeur.errors import ValueProblem
from tools.fakeur.interpreter import Interpreter
from tools.fakeur.still_arm import StillArm
from tools.sim.dynamics import Dynamics

Q = [0.3, -1.2, 1.4, -1.1, -1.5, 0.4]


def _run(body: str, arm=None):
    source = "def main():\n" + "".join(f"  {line}\n" for line in body.splitlines()) + "end\n"
    lines: list[str] = []
    interpreter = Interpreter.from_source(source, "<t>", arm or StillArm(), on_textmsg=lines.append)
    return asyncio.run(interpreter.run()), lines


def _finished(body: str, arm=None) -> list[str]:
    result, lines = _run(body, arm)
    assert result.status == "finished", result.error and result.error.render()
    return lines


@pytest.mark.parametrize(
    ("call", "message"),
    [
        ("force_mode_set_damping(1.5)", "damping must be between 0 and 1, not 1.5"),
        ("force_mode_set_gain_scaling(-1)", "scaling must be between 0 and 2, not -1.0"),
        ("jerk_gain_scaling_set(0)", "gain must be above 0"),
        ("motion_version_set(3)", "version must be one of (1, 2), not 3"),
        ("pause_on_error_code(173, 2.5)", "argument must be an int"),
        ("tool_wrench_limit_set(p[0, 0, 0, 0, 0, 0], Fz=-5)", "Fz is a limit and cannot be"),
        ("set_base_acceleration([0, 0])", "a must have 3 elements"),
        ("set_baselight_solid(0, 256, 0)", "g must be 0 to 255, not 256"),
        ("time(2)", "time mode 2 is not simulated"),
        ("make_list(3, 0, 2)", "capacity 2 is less than the length 3"),
        ("make_list(-1, 0)", "length cannot be negative, not -1"),
        ("get_digital_out(8)", "standard digital pin 8 does not exist (0 to 7)"),
        ("get_analog_out(2)", "standard analog pin 2 does not exist (0 to 1)"),
        (
            "set_configurable_digital_out(8, True)",
            "configurable digital pin 8 does not exist (0 to 7)",
        ),
        ("get_tool_digital_in(-1)", "tool digital pin -1 does not exist (0 to 1)"),
        ("get_tool_analog_in(2)", "tool analog pin 2 does not exist (0 to 1)"),
        ("set_flag(32, True)", "flag 32 does not exist (0 to 31)"),
        ("set_euromap_output(-1, True)", "Euromap 67 port -1 does not exist (0 to 31)"),
        ("get_flag(1.5)", "n must be an int"),
        ('get_euromap_output("a")', "port_number must be an int"),
        ('get_rtde_value("speed_of_light")', "the fake has no RTDE output 'speed_of_light'"),
        ('get_rtde_value("output_int_register_48")', "register address must be 0..47"),
        ('modbus_get_error("nobody")', "no Modbus signal named 'nobody'"),
        (
            'modbus_add_rw_signal("10.0.0.2", 1, 0, 0, 10, 1, "rw")',
            "read_register_count must be at least 1, not 0",
        ),
        ("get_jacobian_time_derivative([0, 0, 0])", "q must have 6 elements"),
        (
            "set_runstate_standard_analog_output_to_value(2, 1)",
            "standard analog output 2 does not exist (0 to 1)",
        ),
        ("request_float_from_primary_client(5)", "message must be a string, not int"),
    ],
)
def test_a_wrong_argument_is_a_script_error_naming_the_value(call, message):
    result, _ = _run(call)
    assert result.status == "error"
    assert message in result.error.message
    assert (result.error.line, result.error.col) == (2, 3)


@pytest.mark.parametrize(
    "call", ["set_payload(-1)", "set_payload_mass(-0.5)", "set_target_payload(-2, [0, 0, 0])"]
)
def test_a_negative_payload_mass_is_a_script_error(call):
    result, _ = _run(call)
    assert result.status == "error"
    assert "m must be a finite mass, not negative: -" in result.error.message
    assert (result.error.line, result.error.col) == (2, 3)


@pytest.mark.parametrize("name", ["set_payload", "set_payload_mass", "set_target_payload"])
@pytest.mark.parametrize("mass", [float("inf"), float("nan")])
def test_a_non_finite_payload_mass_is_a_script_error(name, mass):
    # inf and nan are not literals of URScript: called as the interpreter calls them.
    rt = Interpreter.from_source("def p():\n  sync()\nend\n", "<t>", StillArm())
    args = {"set_payload": (mass, None), "set_payload_mass": (mass,),
            "set_target_payload": (mass, [0, 0, 0], None, 0)}[name]  # fmt: skip
    with pytest.raises(ValueProblem, match="m must be a finite mass"):
        IMPLEMENTATIONS[name](rt, None, *args)


def test_force_mode_settings_read_back_what_was_stored():
    lines = _finished(
        "textmsg(force_mode_get_damping(), force_mode_get_gain_scaling())\n"
        "force_mode_set_damping(0.25)\n"
        "force_mode_set_gain_scaling(1.5)\n"
        'textmsg(force_mode_get_damping(), str_cat(" ", force_mode_get_gain_scaling()))'
    )
    assert lines == ["0.0051", "0.25 1.5"]


def test_motion_version_and_jerk_gain_read_back():
    lines = _finished(
        "textmsg(motion_version_get(), jerk_gain_scaling_get())\n"
        "motion_version_set(2)\n"
        "jerk_gain_scaling_set(0.4)\n"
        'textmsg(motion_version_get(), str_cat(" ", jerk_gain_scaling_get()))'
    )
    assert lines == ["11", "2 0.4"]


def test_gravity_and_base_acceleration_read_back():
    lines = _finished(
        "textmsg(get_gravity(), get_base_acceleration())\n"
        "set_gravity([0, 9.82, 0])\n"
        "set_base_acceleration([0.5, 0, -1])\n"
        "textmsg(get_gravity(), get_base_acceleration())"
    )
    assert lines == ["[0, 0, 9.82][0, 0, 0]", "[0, 9.82, 0][0.5, 0, -1]"]


def test_the_older_output_getters_read_what_the_setters_set():
    lines = _finished(
        "set_digital_out(3, True)\n"
        "set_standard_analog_out(1, 0.25)\n"
        "textmsg(get_digital_out(3), get_digital_out(4))\n"
        "textmsg(get_analog_out(1), get_analog_out(0))"
    )
    assert lines == ["TrueFalse", "0.250"]


def test_the_arms_state_along_the_path_and_its_accelerations():
    arm = StillArm(Q)
    lines = _finished(
        "textmsg(get_target_tcp_pose_along_path() == get_target_tcp_pose())\n"
        "textmsg(get_target_tcp_speed_along_path())\n"
        "textmsg(get_actual_joint_accelerations())\n"
        "textmsg(force())\n"
        "textmsg(get_tool_temp())",
        arm,
    )
    assert lines == ["True", "[0, 0, 0, 0, 0, 0]", "[0, 0, 0, 0, 0, 0]", "0", "25"]


def test_get_rtde_value_reads_the_arm_and_the_registers():
    lines = _finished(
        "write_output_integer_register(5, 42)\n"
        "write_output_float_register(7, 1.5)\n"
        'textmsg(get_rtde_value("output_int_register_5"), get_rtde_value("input_int_register_0"))\n'
        'textmsg(get_rtde_value("output_double_register_7"))\n'
        'textmsg(get_rtde_value("actual_q") == get_actual_joint_positions())\n'
        'textmsg(get_rtde_value("actual_TCP_pose") == get_actual_tcp_pose())',
        StillArm(Q),
    )
    assert lines == ["420", "1.5", "True", "True"]


def test_time_is_the_simulated_clock():
    # Simulated seconds, not the wall clock: 0.4 s is a whole number of frames.
    body = "t0 = time(0)\nsleep(0.4)\ntextmsg(time() - t0 > 0.39, time() - t0 < 0.41)"
    result, lines = _run(body)
    assert result.status == "finished", result.error and result.error.render()
    assert lines == ["TrueTrue"]


def test_make_list_builds_independent_elements_of_the_initial_value():
    lines = _finished(
        "l = make_list(3, [1, 2], 10)\n"
        "l[0][1] = 9\n"
        "textmsg(l)\n"
        "textmsg(make_list(length=2, initial_value=0.5))\n"
        "textmsg(get_list_length(make_list(0, 0, 4)))"
    )
    assert lines == ["[[1, 9], [1, 2], [1, 2]]", "[0.5, 0.5]", "0"]


def test_modbus_rw_signal_reads_back_and_reports_no_error():
    lines = _finished(
        'modbus_add_rw_signal("10.0.0.2", 255, 0, 2, 10, 2, "rw")\n'
        'modbus_set_output_register("rw", 77)\n'
        'textmsg(modbus_get_signal_status("rw"), modbus_get_error("rw"))\n'
        'textmsg(modbus_get_time_since_signal_invalid("rw"))\n'
        'modbus_set_signal_watchdog("rw", 0.5)'
    )
    assert lines == ["770", "0"]


def test_freedrive_without_the_payload_check_is_freedrive():
    lines = _finished(
        "freedrive_mode_no_incorrect_payload_check()\n"
        "textmsg(get_freedrive_status())\n"
        "end_freedrive_mode()\n"
        "textmsg(get_freedrive_status())"
    )
    assert lines == ["1", "0"]


@pytest.mark.parametrize(
    ("kind", "answer"),
    [("boolean", "False"), ("float", "0"), ("integer", "0"), ("string", "<>")],
)
def test_a_request_to_the_primary_client_is_a_blocking_popup_then_the_zero_value(
    kind, answer, caplog
):
    name = f"request_{kind}_from_primary_client"
    source = f'def main():\n  textmsg("<", {name}("How many?"))\n  textmsg(">", "")\nend\n'
    lines: list[str] = []
    popups = []

    async def scenario():
        interpreter = Interpreter.from_source(source, "<t>", StillArm(), on_textmsg=lines.append)

        def on_popup(popup):
            popups.append(popup)
            assert interpreter.popup_blocking  # the program waits for the popup
            interpreter.dismiss_popup()

        interpreter.on_popup = on_popup
        return await interpreter.run()

    with caplog.at_level(logging.WARNING, logger="tools.fakeur.builtins"):
        result = asyncio.run(scenario())
    assert result.status == "finished", result.error and result.error.render()
    assert [(p.message, p.title, p.blocking) for p in popups] == [("How many?", name, True)]
    assert lines == [f"<{answer[1:-1] if kind == 'string' else answer}", ">"]
    assert any(r.getMessage().startswith(name) for r in caplog.records)


def test_a_request_with_nothing_to_dismiss_it_ends_the_run_like_a_blocking_popup():
    source = 'def main():\n  x = request_integer_from_primary_client("n?")\n  textmsg(x)\nend\n'
    lines: list[str] = []
    interpreter = Interpreter.from_source(
        source, "<t>", StillArm(), on_textmsg=lines.append, end_on_blocking_popup=True
    )
    result = asyncio.run(interpreter.run())
    assert result.status == "popup" and lines == []


def test_the_jacobian_time_derivative_matches_finite_differences_of_the_jacobian():
    rt = Interpreter.from_source("def p():\n  sync()\nend\n", "<t>", StillArm(Q))
    qd = [0.2, -0.3, 0.5, 0.1, 0.4, -0.6]
    tcp = [0.01, 0.02, 0.15, 0.1, 0.0, 0.2]
    jacobian = IMPLEMENTATIONS["get_jacobian"]
    h = 1e-6
    ahead = np.array(jacobian(rt, None, [q + v * h for q, v in zip(Q, qd, strict=True)], tcp))
    behind = np.array(jacobian(rt, None, [q - v * h for q, v in zip(Q, qd, strict=True)], tcp))
    derivative = np.array(IMPLEMENTATIONS["get_jacobian_time_derivative"](rt, None, Q, qd, tcp))
    assert derivative.shape == (6, 6)
    assert np.allclose(derivative, (ahead - behind) / (2 * h), atol=1e-7)
    assert np.abs(derivative).max() > 0.1  # not trivially zero


def test_the_jacobian_time_derivative_is_zero_at_rest_and_defaults_to_the_arm():
    rt = Interpreter.from_source("def p():\n  sync()\nend\n", "<t>", StillArm(Q))
    at_rest = IMPLEMENTATIONS["get_jacobian_time_derivative"](rt, None, None, None, None)
    assert np.allclose(at_rest, 0.0)
    moving = Dynamics("UR5").jacobian_time_derivative(Q, [0.1] * 6, [0.0] * 6)
    assert np.abs(moving).max() > 0.01


def test_the_renamed_parameters_take_the_manuals_names():
    lines = _finished(
        "optimovej(goal=get_actual_joint_positions(), a=0.5)\n"
        "optimovel(goal=get_actual_tcp_pose(), v=0.5)\n"
        "direct_torque(torques=[0, 0, 0, 0, 0, 0], friction_comp=False)\n"
        'set_standard_digital_input_action(port=0, action="freedrive")\n'
        'set_gp_boolean_input_action(port=3, action="default")\n'
        'textmsg("ok")'
    )
    assert lines == ["ok"]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        ("optimovej(goal=7)", "goal must be a list, not int"),
        ("direct_torque([0, 0])", "torques must have 6 elements"),
        ('set_tool_digital_input_action(port=1.5, action="stop")', "port must be an int"),
    ],
)
def test_a_wrong_value_names_the_manuals_parameter(call, message):
    result, _ = _run(call)
    assert result.status == "error"
    assert message in result.error.message
    assert (result.error.line, result.error.col) == (2, 3)


def test_the_optional_parameters_of_the_manuals_2025_contents():
    lines = _finished(
        "encoder_set_tick_count(0, 12)\n"
        'textmsg(encoder_get_tick_count(0), encoder_get_tick_count(0, opt="raw"))\n'
        'modbus_add_signal("10.0.0.2", 255, 5, 3, "out", register_count=2)\n'
        'modbus_request_update_signal_value("out")\n'
        'set_tcp(p[0, 0, 0.1, 0, 0, 0], tcp_name="")\n'
        "textmsg(get_tcp_offset())"
    )
    assert lines == ["1212", "p[0, 0, 0.1, 0, 0, 0]"]  # the filtered count is a float


def test_a_named_tcp_is_set_as_a_pose_and_warns_once(caplog):
    with caplog.at_level(logging.WARNING, logger="tools.fakeur.builtins"):
        lines = _finished(
            'set_tcp(p[0, 0, 0.2, 0, 0, 0], tcp_name="gripper")\n'
            'set_tcp(p[0, 0, 0.2, 0, 0, 0], tcp_name="gripper")\n'
            "textmsg(get_tcp_offset())"
        )
    assert lines == ["p[0, 0, 0.2, 0, 0, 0]"]
    warnings = [r.getMessage() for r in caplog.records if r.getMessage().startswith("set_tcp")]
    assert len(warnings) == 1 and "no named TCPs" in warnings[0]


@pytest.mark.parametrize(
    ("call", "message"),
    [
        ('encoder_get_tick_count(0, opt="cooked")', "opt must be one of ('', 'raw'), not cooked"),
        (
            'modbus_add_signal("10.0.0.2", 255, 5, 3, "out", register_count=0)',
            "register_count must be at least 1, not 0",
        ),
        ('modbus_request_update_signal_value("nobody")', "no Modbus signal named 'nobody'"),
        ("set_tcp(p[0, 0, 0, 0, 0, 0], tcp_name=3)", "tcp_name must be a string, not int"),
    ],
)
def test_a_wrong_optional_argument_is_a_script_error(call, message):
    result, _ = _run(call)
    assert result.status == "error"
    assert message in result.error.message
    assert (result.error.line, result.error.col) == (2, 3)
