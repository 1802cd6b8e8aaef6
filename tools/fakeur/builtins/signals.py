"""The Script Manual's interfaces module, its I/O signals: digital and analog I/O,
flags, the tool's voltage and communication, Euromap 67.

Simplified behaviour:

- Analog outputs, flags and the tool voltage are kept per program and read back;
  analog inputs read 0.0 (nothing is wired). Input ranges, tool communication and
  output modes are checked and accepted without effect.
- Euromap 67 outputs are kept and read back, its inputs read False.
- ``get_digital_out``/``get_analog_out`` are the older getters.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tools.fakeur.builtins.common import accepted, configuration
from tools.fakeur.builtins.registry import declares_state, implements
from tools.fakeur.errors import ValueProblem
from tools.fakeur.values import as_bool, as_int, as_number


@dataclass
class SignalsState:
    """What the program set and reads back: analog values [0..1 of the domain], flags,
    tool voltage [V] and the Euromap 67 outputs [-]."""

    analog_outputs: dict[tuple[str, int], float] = field(default_factory=dict)
    analog_inputs: dict[tuple[str, int], float] = field(default_factory=dict)
    flags: dict[int, bool] = field(default_factory=dict)
    tool_voltage: int = 0
    euromap_outputs: dict[int, bool] = field(default_factory=dict)


#: This module's state in ``rt.states``.
STATE = declares_state(__name__, SignalsState)


def _connectors() -> dict[str, dict[int, bool]]:
    return {"standard": {}, "configurable": {}, "tool": {}}


@dataclass
class DigitalIO:
    """Digital outputs the program set and inputs a test or cell may set, by connector
    ("standard", "configurable", "tool") and pin; the RTDE port reads both."""

    digital_outputs: dict[str, dict[int, bool]] = field(default_factory=_connectors)
    digital_inputs: dict[str, dict[int, bool]] = field(default_factory=_connectors)


#: The digital I/O tables in ``rt.states``.
DIGITAL = declares_state(f"{__name__}.digital", DigitalIO)


# -- digital I/O -------------------------------------------------------------------
#: Pins per connector: 8 standard, 8 configurable, 2 on the tool flange.
DIGITAL_PINS = {"standard": 8, "configurable": 8, "tool": 2}


def _numbered(value, arg: str, what: str, count: int) -> int:
    """``value`` (the argument ``arg``) as the number of one of ``count`` ``what``s
    (0 to ``count - 1``), else a ValueProblem naming the number and the range."""
    number = as_int(value, arg)
    if not 0 <= number < count:
        raise ValueProblem(f"{what} {number} does not exist (0 to {count - 1})")
    return number


def _pin(connector: str, n) -> int:
    return _numbered(n, "n", f"{connector} digital pin", DIGITAL_PINS[connector])


def _setter(name: str, connector: str) -> None:
    def impl(rt, th, n, b):
        rt.states[DIGITAL].digital_outputs[connector][_pin(connector, n)] = as_bool(b, "b")

    impl.__doc__ = f"``{name}(n, b)``: set a {connector} digital output."
    implements(name)(impl)


def _getter(name: str, table: str, connector: str) -> None:
    def impl(rt, th, n):
        return getattr(rt.states[DIGITAL], table)[connector].get(_pin(connector, n), False)

    impl.__doc__ = f"``{name}(n)``: read a {connector} digital {table[8:-1]}."
    implements(name)(impl)


for _connector in ("standard", "configurable", "tool"):
    _setter(f"set_{_connector}_digital_out", _connector)
    _getter(f"get_{_connector}_digital_out", "digital_outputs", _connector)
    _getter(f"get_{_connector}_digital_in", "digital_inputs", _connector)
_setter("set_digital_out", "standard")  # the older name of set_standard_digital_out
_getter("get_digital_in", "digital_inputs", "standard")


# -- analog I/O, tool voltage, flags ----------------------------------------------------
#: Analog pins per connector [-]: two standard inputs and outputs, two tool inputs.
ANALOG_PINS = {"standard": 2, "tool": 2}

#: Flags (``set_flag``/``get_flag``) the controller has [-].
FLAGS = 32

#: The tool voltages the controller can supply [V].
TOOL_VOLTAGES = (0, 12, 24)


def _analog_pin(connector: str, n) -> int:
    return _numbered(n, "n", f"{connector} analog pin", ANALOG_PINS[connector])


def _analog_out(name: str) -> None:
    def impl(rt, th, n, f):
        value = float(as_number(f, "f"))
        if not 0.0 <= value <= 1.0:
            raise ValueProblem(f"analog output must be between 0 and 1, not {value}")
        rt.states[STATE].analog_outputs["standard", _analog_pin("standard", n)] = value

    impl.__doc__ = f"``{name}(n, f)``: set a standard analog output [0..1 of its domain]."
    implements(name)(impl)


_analog_out("set_standard_analog_out")
_analog_out("set_analog_out")  # the older name


@implements("get_standard_analog_out")
def _get_standard_analog_out(rt, th, n):
    return rt.states[STATE].analog_outputs.get(("standard", _analog_pin("standard", n)), 0.0)


def _analog_in(name: str, connector: str) -> None:
    def impl(rt, th, n):
        key = (connector, _analog_pin(connector, n))
        return rt.states[STATE].analog_inputs.get(key, 0.0)

    impl.__doc__ = f"``{name}(n)``: a {connector} analog input (0.0 unless set by an embedder)."
    implements(name)(impl)


_analog_in("get_standard_analog_in", "standard")
_analog_in("get_analog_in", "standard")
_analog_in("get_tool_analog_in", "tool")


configuration("set_analog_inputrange", ("port", as_int), ("range", as_int))
configuration(
    "set_tool_communication",
    ("enabled", as_bool),
    ("baud_rate", as_int),
    ("parity", as_int),
    ("stop_bits", as_int),
    ("rx_idle_chars", as_number),
    ("tx_idle_chars", as_number),
)
configuration("set_tool_digital_output_mode", ("n", as_int), ("mode", as_int))
configuration("set_tool_output_mode", ("mode", as_int))


@implements("set_tool_voltage")
def _set_tool_voltage(rt, th, voltage):
    # A number, not only an int: UR's external_control passes a float (the integer it
    # received divided by its scale), e.g. 24.0.
    volts = as_number(voltage, "voltage")
    if volts not in TOOL_VOLTAGES:
        raise ValueProblem(f"tool voltage must be one of {TOOL_VOLTAGES} [V], not {volts}")
    rt.states[STATE].tool_voltage = int(volts)


def _flag(n) -> int:
    return _numbered(n, "n", "flag", FLAGS)


@implements("set_flag")
def _set_flag(rt, th, n, b):
    rt.states[STATE].flags[_flag(n)] = as_bool(b, "b")


@implements("get_flag")
def _get_flag(rt, th, n):
    return rt.states[STATE].flags.get(_flag(n), False)


# -- Euromap 67 ----------------------------------------------------------------------
#: Euromap 67 signals per direction [-]: the manual's port numbers 0 to 31 (as remembered).
EUROMAP_PORTS = 32


def _euromap_port(value) -> int:
    return _numbered(value, "port_number", "Euromap 67 port", EUROMAP_PORTS)


@implements("get_euromap_input")
def _get_euromap_input(rt, th, port_number):
    _euromap_port(port_number)
    return False  # no molding machine is wired


@implements("get_euromap_output")
def _get_euromap_output(rt, th, port_number):
    return rt.states[STATE].euromap_outputs.get(_euromap_port(port_number), False)


@implements("set_euromap_output")
def _set_euromap_output(rt, th, port_number, signal_value):
    port = _euromap_port(port_number)
    rt.states[STATE].euromap_outputs[port] = as_bool(signal_value, "signal_value")


@implements("set_euromap_runstate_dependent_choice")
def _set_euromap_runstate_dependent_choice(rt, th, port_number, runstate_choice):
    _euromap_port(port_number)
    as_int(runstate_choice, "runstate_choice")
    accepted(rt, "set_euromap_runstate_dependent_choice", "the program's run state sets no output")


# -- the older getters ---------------------------------------------------------------
_getter("get_digital_out", "digital_outputs", "standard")  # the older name
implements("get_analog_out")(_get_standard_analog_out)  # the older name
