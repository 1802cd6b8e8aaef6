"""The Script Manual's interfaces module, its Modbus side: the controller's Modbus
server registers and the Modbus client's signal table.

Simplified behaviour:

- ``read/write_port_bit/register`` are a local table (the controller's Modbus server
  is not served).
- ``modbus_*`` keep the signal table locally: outputs set are read back by
  ``modbus_get_signal_status``, inputs read 0; no Modbus traffic.
  ``modbus_set_runstate_dependent_choice`` (the manual's I/O configuration module)
  is here with the signal table it checks. ``modbus_add_rw_signal`` adds an output
  register to the table; ``modbus_get_error`` is 0 for a known signal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tools.fakeur.builtins.common import accepted, as_string
from tools.fakeur.builtins.io import as_action
from tools.fakeur.builtins.registry import declares_state, implements
from tools.fakeur.errors import ValueProblem
from tools.fakeur.values import as_bool, as_int, as_number, to_text


@dataclass
class ModbusSignal:
    """One signal of the Modbus signal table: where it is [-] and its last value."""

    ip: str
    slave: int
    address: int
    kind: int
    value: int = 0


@dataclass
class ModbusState:
    """What the program set and reads back [-]: the Modbus server's port tables and the
    Modbus client's signal table."""

    port_bits: dict[int, bool] = field(default_factory=dict)
    port_registers: dict[int, int] = field(default_factory=dict)
    modbus_signals: dict[str, ModbusSignal] = field(default_factory=dict)


#: This module's state in ``rt.states``.
STATE = declares_state(__name__, ModbusState)


#: Largest value a 16-bit Modbus register holds [-].
MAX_REGISTER = 65535

#: Modbus signal types: digital input, digital output, register input, register output.
MODBUS_SIGNAL_TYPES = (0, 1, 2, 3)


# -- the controller's Modbus server registers, as local tables -------------------------
@implements("read_port_bit")
def _read_port_bit(rt, th, address):
    return rt.states[STATE].port_bits.get(as_int(address, "address"), False)


@implements("write_port_bit")
def _write_port_bit(rt, th, address, value):
    rt.states[STATE].port_bits[as_int(address, "address")] = as_bool(value, "value")


@implements("read_port_register")
def _read_port_register(rt, th, address):
    return rt.states[STATE].port_registers.get(as_int(address, "address"), 0)


@implements("write_port_register")
def _write_port_register(rt, th, address, value):
    register = as_int(value, "value")
    if not 0 <= register <= MAX_REGISTER:
        raise ValueProblem(f"a port register holds 0 to {MAX_REGISTER}, not {register}")
    rt.states[STATE].port_registers[as_int(address, "address")] = register


# -- Modbus client signals, as a local table (no Modbus traffic) ------------------------
def _signal(rt, name) -> ModbusSignal:
    if not isinstance(name, str):
        raise ValueProblem(f"signal_name must be a string, not {to_text(name)}")
    signal = rt.states[STATE].modbus_signals.get(name)
    if signal is None:
        raise ValueProblem(f"no Modbus signal named {name!r} (add it with modbus_add_signal)")
    return signal


@implements("modbus_add_signal")
def _modbus_add_signal(rt, th, ip, slave_number, signal_address, signal_type, signal_name,
                       sequential_mode, register_count):  # fmt: skip
    if not isinstance(ip, str) or not isinstance(signal_name, str):
        raise ValueProblem("IP and signal_name must be strings")
    kind = as_int(signal_type, "signal_type")
    if kind not in MODBUS_SIGNAL_TYPES:
        raise ValueProblem(f"signal_type must be one of {MODBUS_SIGNAL_TYPES}, not {kind}")
    as_bool(sequential_mode, "sequential_mode")
    if as_int(register_count, "register_count") < 1:
        raise ValueProblem(f"register_count must be at least 1, not {register_count}")
    rt.states[STATE].modbus_signals[signal_name] = ModbusSignal(
        ip, as_int(slave_number, "slave_number"), as_int(signal_address, "signal_address"), kind
    )


@implements("modbus_delete_signal")
def _modbus_delete_signal(rt, th, signal_name):
    _signal(rt, signal_name)
    del rt.states[STATE].modbus_signals[signal_name]


@implements("modbus_get_signal_status")
def _modbus_get_signal_status(rt, th, signal_name, is_secondary_program):
    signal = _signal(rt, signal_name)
    return bool(signal.value) if signal.kind in (0, 1) else signal.value


@implements("modbus_set_output_register")
def _modbus_set_output_register(rt, th, signal_name, register_value, is_secondary_program):
    signal = _signal(rt, signal_name)
    if signal.kind != 3:
        raise ValueProblem(f"Modbus signal {signal_name!r} is not an output register")
    signal.value = as_int(register_value, "register_value")


@implements("modbus_set_output_signal")
def _modbus_set_output_signal(rt, th, signal_name, digital_value, is_secondary_program):
    signal = _signal(rt, signal_name)
    if signal.kind != 1:
        raise ValueProblem(f"Modbus signal {signal_name!r} is not a digital output")
    signal.value = int(as_bool(digital_value, "digital_value"))


def _modbus_setting(name: str, what: str, check) -> None:
    def impl(rt, th, signal_name, value):
        _signal(rt, signal_name)
        check(value, what)
        accepted(rt, name, "no Modbus traffic is simulated")

    impl.__doc__ = f"``{name}(signal_name, {what})``: checked, then accepted without effect."
    implements(name)(impl)


_modbus_setting("modbus_set_signal_update_frequency", "update_frequency", as_number)
_modbus_setting("modbus_set_runstate_dependent_choice", "runstate_choice", as_int)
_modbus_setting("modbus_set_digital_input_action", "action", as_action)


@implements("modbus_send_custom_command")
def _modbus_send_custom_command(rt, th, ip, slave_number, function_code, data):
    as_int(slave_number, "slave_number")
    as_int(function_code, "function_code")
    accepted(rt, "modbus_send_custom_command", "no Modbus traffic is simulated")


# -- the signal table's further calls --------------------------------------------------
@implements("modbus_add_rw_signal")
def _modbus_add_rw_signal(rt, th, ip, slave_number, read_address, read_register_count,
                          write_address, write_register_count, signal_name,
                          sequential_mode):  # fmt: skip
    as_string(ip, "IP")
    name = as_string(signal_name, "signal_name")
    for what, value in (("read_register_count", read_register_count),
                        ("write_register_count", write_register_count)):  # fmt: skip
        if as_int(value, what) < 1:
            raise ValueProblem(f"{what} must be at least 1, not {value}")
    as_int(write_address, "write_address")
    as_bool(sequential_mode, "sequential_mode")
    # An output register in the local table: what the program sets it reads back.
    rt.states[STATE].modbus_signals[name] = ModbusSignal(
        ip, as_int(slave_number, "slave_number"), as_int(read_address, "read_address"), 3
    )


@implements("modbus_get_error")
def _modbus_get_error(rt, th, signal_name):
    """0 (no error) for a known signal: no Modbus traffic can fail in the fake."""
    _signal(rt, signal_name)
    return 0


@implements("modbus_request_update_signal_value")
def _modbus_request_update_signal_value(rt, th, signal_name):
    """Nothing to update for a known signal: the local table is always current."""
    _signal(rt, signal_name)


@implements("modbus_get_time_since_signal_invalid")
def _modbus_get_time_since_signal_invalid(rt, th, signal_name):
    """0.0 [s] for a known signal: it never became invalid."""
    _signal(rt, signal_name)
    return 0.0


@implements("modbus_reset_connection")
def _modbus_reset_connection(rt, th, connection_id, is_blocking):
    as_string(connection_id, "connection_id")
    as_bool(is_blocking, "is_blocking")
    accepted(rt, "modbus_reset_connection", "no Modbus traffic is simulated")


@implements("modbus_set_signal_watchdog")
def _modbus_set_signal_watchdog(rt, th, signal_name, new_timeout_in_sec):
    _signal(rt, signal_name)
    if as_number(new_timeout_in_sec, "new_timeout_in_sec") < 0:
        raise ValueProblem(f"new_timeout_in_sec cannot be negative, not {new_timeout_in_sec} s")
    accepted(rt, "modbus_set_signal_watchdog", "no Modbus traffic is simulated")
