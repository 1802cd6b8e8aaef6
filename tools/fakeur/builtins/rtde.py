"""The Script Manual's interfaces module, its RTDE side: the registers, the watchdog
and ``get_rtde_value``.

Simplified behaviour:

- ``rtde_set_watchdog`` is checked and accepted without effect: the fake's RTDE inputs
  are never watched.
- ``get_rtde_value`` reads the arm's joint and TCP fields and the registers (now, not
  one step behind).
"""

from __future__ import annotations

from collections.abc import Callable

from tools.fakeur.builtins.common import accepted, as_string
from tools.fakeur.builtins.registry import declares_state, implements
from tools.fakeur.errors import ValueProblem
from tools.fakeur.registers import RtdeRegisters
from tools.fakeur.values import as_bool, as_int, as_number, to_text

#: The controller's RTDE registers in ``rt.states`` (an embedder such as the fake UR
#: puts its own there, shared with its RTDE clients).
REGISTERS = declares_state(f"{__name__}.registers", RtdeRegisters)


# -- RTDE registers ----------------------------------------------------------------------
def _registers(rt) -> RtdeRegisters:
    """The controller's registers (an embedder such as the fake UR shares its own)."""
    return rt.states[REGISTERS]


def _register_reader(name: str, table: str) -> None:
    def impl(rt, th, address):
        try:
            return _registers(rt).read(table, as_int(address, "address"))
        except ValueError as problem:  # the address is out of the table's range
            raise ValueProblem(str(problem)) from None

    implements(name)(impl)


def _register_writer(name: str, table: str, convert: Callable) -> None:
    def impl(rt, th, address, value):
        try:
            _registers(rt).write(table, as_int(address, "address"), convert(value))
        except ValueError as problem:  # the address is out of the table's range
            raise ValueProblem(str(problem)) from None

    implements(name)(impl)


for _direction in ("input", "output"):
    _register_reader(f"read_{_direction}_boolean_register", f"{_direction}_bool")
    _register_reader(f"read_{_direction}_integer_register", f"{_direction}_int")
    _register_reader(f"read_{_direction}_float_register", f"{_direction}_float")
_register_writer("write_output_boolean_register", "output_bool", lambda v: as_bool(v, "value"))
_register_writer("write_output_integer_register", "output_int", lambda v: as_int(v, "value"))
_register_writer(
    "write_output_float_register", "output_float", lambda v: float(as_number(v, "value"))
)


# -- the watchdog ----------------------------------------------------------------------
#: The watchdog actions the manual names.
WATCHDOG_ACTIONS = frozenset({"ignore", "pause", "stop"})


@implements("rtde_set_watchdog")
def _rtde_set_watchdog(rt, th, variable_name, min_frequency, action):
    if not isinstance(variable_name, str):
        raise ValueProblem(f"variable_name must be a string, not {to_text(variable_name)}")
    if as_number(min_frequency, "min_frequency") < 0:
        raise ValueProblem(f"min_frequency must be >= 0 [Hz], not {to_text(min_frequency)}")
    if action not in WATCHDOG_ACTIONS:
        raise ValueProblem(f"action must be one of {sorted(WATCHDOG_ACTIONS)}, not {action!r}")
    accepted(rt, "rtde_set_watchdog", "the RTDE inputs are not watched")


# -- the RTDE outputs a program reads -------------------------------------------------
#: The RTDE output fields ``get_rtde_value`` reads from the simulated arm, by key.
_ARM_FIELDS: dict[str, Callable] = {
    "actual_q": lambda arm: list(arm.actual_q()),
    "target_q": lambda arm: list(arm.target_q()),
    "actual_qd": lambda arm: list(arm.actual_qd()),
    "actual_TCP_pose": lambda arm: list(arm.actual_tcp_pose()),
    "target_TCP_pose": lambda arm: list(arm.target_tcp_pose()),
    "actual_TCP_speed": lambda arm: list(arm.actual_tcp_speed()),
}

#: The register fields ``get_rtde_value`` reads, by key prefix: the table of registers.
_REGISTER_FIELDS = {
    "output_int_register_": "output_int",
    "output_double_register_": "output_float",
    "input_int_register_": "input_int",
    "input_double_register_": "input_float",
}


@implements("get_rtde_value")
def _get_rtde_value(rt, th, key):
    name = as_string(key, "key")
    field_of = _ARM_FIELDS.get(name)
    if field_of is not None:
        return field_of(rt.arm)
    for prefix, table in _REGISTER_FIELDS.items():
        number = name[len(prefix) :]
        if name.startswith(prefix) and number.isdigit():
            try:
                return _registers(rt).read(table, int(number))
            except ValueError as problem:  # the register is out of the table's range
                raise ValueProblem(f"get_rtde_value({name!r}): {problem}") from None
    known = ", ".join([*_ARM_FIELDS, *(f"{p}N" for p in _REGISTER_FIELDS)])
    raise ValueProblem(f"get_rtde_value: the fake has no RTDE output {name!r} (it has {known})")
