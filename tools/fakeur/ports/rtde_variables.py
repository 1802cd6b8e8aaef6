"""RTDE's variables: the outputs a client may ask for and the inputs it may set.

``OUTPUTS`` maps a name to its RTDE type and its reader (it takes the ``FakeRobot``);
``INPUTS`` a name to its type and its writer (the robot, the connection's input state,
the value). Readings the simulation has none of are a healthy arm's nominal values or
zeros. ``tools.fakeur.ports.rtde`` serves them.
"""

from __future__ import annotations

from collections.abc import Callable

from tools.fakeur.builtins.signals import DIGITAL
from tools.fakeur.controller import RobotMode, RuntimeState, SafetyMode
from tools.fakeur.registers import BIT_REGISTERS, WORD_REGISTERS
from tools.fakeur.robot import FakeRobot

#: UR's joint mode codes.
JOINT_RUNNING, JOINT_IDLE, JOINT_POWER_OFF = 253, 255, 239

#: A healthy arm's readings where the simulation has none (UR's nominal values).
MAIN_VOLTAGE = 48.0  # [V]
JOINT_TEMPERATURE = 35.0  # [degC]


def _bits(flags: list[bool]) -> int:
    return sum(1 << i for i, flag in enumerate(flags) if flag)


def _robot_status_bits(robot: FakeRobot) -> int:
    powered = robot.robot_mode in (RobotMode.IDLE, RobotMode.RUNNING, RobotMode.POWER_ON)
    return _bits([powered, robot.runtime_state == RuntimeState.PLAYING])


def _safety_status_bits(robot: FakeRobot) -> int:
    mode = robot.safety_mode
    return _bits(
        [
            mode == SafetyMode.NORMAL,
            mode == SafetyMode.REDUCED,
            mode == SafetyMode.PROTECTIVE_STOP,
            mode == SafetyMode.RECOVERY,
            mode == SafetyMode.SAFEGUARD_STOP,
            mode == SafetyMode.SYSTEM_EMERGENCY_STOP,
            mode == SafetyMode.ROBOT_EMERGENCY_STOP,
            mode in (SafetyMode.SYSTEM_EMERGENCY_STOP, SafetyMode.ROBOT_EMERGENCY_STOP),
            mode == SafetyMode.VIOLATION,
            mode == SafetyMode.FAULT,
            mode != SafetyMode.NORMAL,
        ]
    )


def _joint_mode(robot: FakeRobot) -> list[int]:
    mode = robot.robot_mode
    code = (
        JOINT_RUNNING
        if mode == RobotMode.RUNNING
        else JOINT_IDLE
        if mode == RobotMode.IDLE
        else JOINT_POWER_OFF
    )
    return [code] * 6


def _digital(robot: FakeRobot, table: str) -> int:
    interpreter = robot.interpreter
    if interpreter is None:
        return 0
    pins = getattr(interpreter.states[DIGITAL], table)
    word = 0
    for offset, connector in ((0, "standard"), (8, "configurable"), (16, "tool")):
        for pin, value in pins.get(connector, {}).items():
            if value and 0 <= pin < 8:
                word |= 1 << (offset + pin)
    return word


_ZERO6 = [0.0] * 6

#: Output variables: name -> (type, reader). Readers take the robot.
OUTPUTS: dict[str, tuple[str, Callable[[FakeRobot], object]]] = {
    "timestamp": ("DOUBLE", lambda r: r.timestamp),
    "target_q": ("VECTOR6D", lambda r: r.arm.target_q()),
    "target_qd": ("VECTOR6D", lambda r: r.arm.actual_qd()),
    "target_qdd": ("VECTOR6D", lambda r: _ZERO6),
    "target_current": ("VECTOR6D", lambda r: _ZERO6),
    "target_moment": ("VECTOR6D", lambda r: _ZERO6),
    "actual_q": ("VECTOR6D", lambda r: r.arm.actual_q()),
    "actual_qd": ("VECTOR6D", lambda r: r.arm.actual_qd()),
    "actual_current": ("VECTOR6D", lambda r: _ZERO6),
    "joint_control_output": ("VECTOR6D", lambda r: _ZERO6),
    "actual_TCP_pose": ("VECTOR6D", lambda r: r.arm.actual_tcp_pose()),
    "actual_TCP_speed": ("VECTOR6D", lambda r: r.arm.actual_tcp_speed()),
    "actual_TCP_force": ("VECTOR6D", lambda r: _ZERO6),
    "target_TCP_pose": ("VECTOR6D", lambda r: r.arm.target_tcp_pose()),
    "target_TCP_speed": ("VECTOR6D", lambda r: r.arm.actual_tcp_speed()),
    "actual_digital_input_bits": ("UINT64", lambda r: _digital(r, "digital_inputs")),
    "joint_temperatures": ("VECTOR6D", lambda r: [JOINT_TEMPERATURE] * 6),
    "actual_execution_time": ("DOUBLE", lambda r: 0.0),
    "robot_mode": ("INT32", lambda r: int(r.robot_mode)),
    "joint_mode": ("VECTOR6INT32", _joint_mode),
    "safety_mode": ("INT32", lambda r: int(r.safety_mode)),
    "safety_status": ("INT32", lambda r: int(r.safety_mode)),
    "actual_tool_accelerometer": ("VECTOR3D", lambda r: [0.0, 0.0, 9.81]),
    "speed_scaling": ("DOUBLE", lambda r: r.speed_scaling),
    "target_speed_fraction": ("DOUBLE", lambda r: r.speed_slider),
    "actual_momentum": ("DOUBLE", lambda r: 0.0),
    "actual_main_voltage": ("DOUBLE", lambda r: MAIN_VOLTAGE),
    "actual_robot_voltage": ("DOUBLE", lambda r: MAIN_VOLTAGE),
    "actual_robot_current": ("DOUBLE", lambda r: 0.0),
    "actual_joint_voltage": ("VECTOR6D", lambda r: [MAIN_VOLTAGE] * 6),
    "actual_digital_output_bits": ("UINT64", lambda r: _digital(r, "digital_outputs")),
    "runtime_state": ("UINT32", lambda r: int(r.runtime_state)),
    "standard_analog_input0": ("DOUBLE", lambda r: 0.0),
    "standard_analog_input1": ("DOUBLE", lambda r: 0.0),
    "standard_analog_output0": ("DOUBLE", lambda r: 0.0),
    "standard_analog_output1": ("DOUBLE", lambda r: 0.0),
    "robot_status_bits": ("UINT32", _robot_status_bits),
    "safety_status_bits": ("UINT32", _safety_status_bits),
    "elbow_position": ("VECTOR3D", lambda r: [0.0, 0.0, 0.0]),
    "elbow_velocity": ("VECTOR3D", lambda r: [0.0, 0.0, 0.0]),
    "payload": ("DOUBLE", lambda r: 0.0),
    "payload_cog": ("VECTOR3D", lambda r: [0.0, 0.0, 0.0]),
    "payload_inertia": ("VECTOR6D", lambda r: _ZERO6),
    "ft_raw_wrench": ("VECTOR6D", lambda r: _ZERO6),
    "script_control_line": ("UINT32", lambda r: 0),
}
for _side in ("input", "output"):
    for _first, _last in ((0, 31), (32, 63)):
        OUTPUTS[f"{_side}_bit_registers{_first}_to_{_last}"] = (
            "UINT32",
            lambda r, t=f"{_side}_bool", b=_first: r.registers.word(getattr(r.registers, t), b),
        )
for _i in range(WORD_REGISTERS):
    for _side in ("input", "output"):
        OUTPUTS[f"{_side}_int_register_{_i}"] = (
            "INT32", lambda r, t=f"{_side}_int", i=_i: getattr(r.registers, t)[i]
        )  # fmt: skip
        OUTPUTS[f"{_side}_double_register_{_i}"] = (
            "DOUBLE", lambda r, t=f"{_side}_float", i=_i: getattr(r.registers, t)[i]
        )  # fmt: skip
for _i in range(64, BIT_REGISTERS):
    for _side in ("input", "output"):
        OUTPUTS[f"{_side}_bit_register_{_i}"] = (
            "BOOL", lambda r, t=f"{_side}_bool", i=_i: getattr(r.registers, t)[i]
        )  # fmt: skip


def _set_slider_mask(robot: FakeRobot, state: dict, value) -> None:
    state["speed_slider_mask"] = int(value)


def _set_slider_fraction(robot: FakeRobot, state: dict, value) -> None:
    state["speed_slider_fraction"] = float(value)


def _ignore(robot: FakeRobot, state: dict, value) -> None:
    pass


def _set_bits(offset: int) -> Callable:
    def apply(robot: FakeRobot, state: dict, value) -> None:
        for bit in range(32):
            robot.registers.input_bool[offset + bit] = bool((int(value) >> bit) & 1)

    return apply


#: Input variables: name -> (type, writer). Writers take the robot, the connection's
#: input state (for masks applied after the whole package) and the value.
INPUTS: dict[str, tuple[str, Callable]] = {
    "speed_slider_mask": ("UINT32", _set_slider_mask),
    "speed_slider_fraction": ("DOUBLE", _set_slider_fraction),
    "standard_digital_output_mask": ("UINT8", _ignore),
    "standard_digital_output": ("UINT8", _ignore),
    "configurable_digital_output_mask": ("UINT8", _ignore),
    "configurable_digital_output": ("UINT8", _ignore),
    "tool_digital_output_mask": ("UINT8", _ignore),
    "tool_digital_output": ("UINT8", _ignore),
    "standard_analog_output_mask": ("UINT8", _ignore),
    "standard_analog_output_type": ("UINT8", _ignore),
    "standard_analog_output_0": ("DOUBLE", _ignore),
    "standard_analog_output_1": ("DOUBLE", _ignore),
    "external_force_torque": ("VECTOR6D", _ignore),
    "input_bit_registers0_to_31": ("UINT32", _set_bits(0)),
    "input_bit_registers32_to_63": ("UINT32", _set_bits(32)),
}


def _register(table: str, i: int, convert: Callable) -> Callable:
    def apply(robot: FakeRobot, state: dict, value) -> None:
        getattr(robot.registers, table)[i] = convert(value)

    return apply


for _i in range(WORD_REGISTERS):
    INPUTS[f"input_int_register_{_i}"] = ("INT32", _register("input_int", _i, int))
    INPUTS[f"input_double_register_{_i}"] = ("DOUBLE", _register("input_float", _i, float))
for _i in range(64, BIT_REGISTERS):
    INPUTS[f"input_bit_register_{_i}"] = ("BOOL", _register("input_bool", _i, bool))
