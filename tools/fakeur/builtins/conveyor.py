"""The Script Manual's motion module, conveyor tracking: encoders and tick counts.

The fake has no conveyor: tick counts (``encoder_set_tick_count``,
``set_conveyor_tick_count``) are kept and read back (nothing turns them); decoding and
tracking are accepted without effect; ``encoder_unwind_delta_tick_count`` unwinds a
delta across the counter's wrap (the span ``encoder_enable_set_tick_count`` chose; 32
bits by default).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from tools.fakeur.builtins.common import accepted
from tools.fakeur.builtins.registry import declares_state, implements
from tools.fakeur.errors import ValueProblem
from tools.fakeur.values import as_bool, as_int, as_number, as_pose, to_text


@dataclass
class ConveyorState:
    """The encoders' tick counts [ticks] and counter spans [ticks], the conveyor's tick
    count [ticks]."""

    encoder_ticks: dict[int, int] = field(default_factory=dict)
    encoder_spans: dict[int, int] = field(default_factory=dict)
    conveyor_ticks: int = 0


#: This module's state in ``rt.states``.
STATE = declares_state(__name__, ConveyorState)

#: Encoders the controller can decode [-]: two (index 0 and 1).
ENCODERS = 2

#: ``conveyor_pulse_decode``/``encoder_enable_pulse_decode`` decoder types [-]: 0 off,
#: 1 quadrature, 2 rising and falling edge, 3 rising edge, 4 falling edge (the manual's).
DECODER_TYPES = range(5)

#: ``encoder_enable_set_tick_count``'s ``range_id`` -> the counter's span [ticks]: 0 a
#: 32-bit signed counter, 1..4 unsigned ones of 8, 16, 24 and 32 bits (the manual's, as
#: remembered). Deltas are unwound modulo the span.
TICK_SPANS = {0: 2**32, 1: 2**8, 2: 2**16, 3: 2**24, 4: 2**32}


def _encoder(value) -> int:
    index = as_int(value, "encoder_index")
    if not 0 <= index < ENCODERS:
        raise ValueProblem(f"encoder_index {index} does not exist (0 to {ENCODERS - 1})")
    return index


def _decoder(value, what: str) -> int:
    kind = as_int(value, what)
    if kind not in DECODER_TYPES:
        raise ValueProblem(f"{what} must be 0 to {DECODER_TYPES[-1]}, not {kind}")
    return kind


@implements("conveyor_pulse_decode")
def _conveyor_pulse_decode(rt, th, type, a, b):
    _decoder(type, "type")
    as_int(a, "A")
    as_int(b, "B")
    accepted(rt, "conveyor_pulse_decode", "no encoder is wired: the tick count stays put")


@implements("encoder_enable_pulse_decode")
def _encoder_enable_pulse_decode(rt, th, encoder_index, decoder_type, a, b):
    _encoder(encoder_index)
    _decoder(decoder_type, "decoder_type")
    as_int(a, "A")
    as_int(b, "B")
    accepted(rt, "encoder_enable_pulse_decode", "no encoder is wired: the tick count stays put")


@implements("encoder_enable_set_tick_count")
def _encoder_enable_set_tick_count(rt, th, encoder_index, range_id):
    index = _encoder(encoder_index)
    range_id = as_int(range_id, "range_id")
    if range_id not in TICK_SPANS:
        raise ValueProblem(f"range_id must be 0 to {len(TICK_SPANS) - 1}, not {range_id}")
    rt.states[STATE].encoder_spans[index] = TICK_SPANS[range_id]


#: ``encoder_get_tick_count``'s options [-]: "" the filtered count (a float), "raw" the
#: raw one (an int); the fake filters nothing, so both are the count last set.
TICK_COUNT_OPTIONS = ("", "raw")


@implements("encoder_get_tick_count")
def _encoder_get_tick_count(rt, th, encoder_index, opt):
    if opt not in TICK_COUNT_OPTIONS:
        raise ValueProblem(f"opt must be one of {TICK_COUNT_OPTIONS}, not {to_text(opt)}")
    ticks = rt.states[STATE].encoder_ticks.get(_encoder(encoder_index), 0)
    return ticks if opt == "raw" else float(ticks)


@implements("encoder_set_tick_count")
def _encoder_set_tick_count(rt, th, encoder_index, count):
    rt.states[STATE].encoder_ticks[_encoder(encoder_index)] = as_int(count, "count")


@implements("encoder_unwind_delta_tick_count")
def _encoder_unwind_delta_tick_count(rt, th, encoder_index, delta_tick_count):
    span = rt.states[STATE].encoder_spans.get(_encoder(encoder_index), TICK_SPANS[0])
    delta = float(as_number(delta_tick_count, "delta_tick_count"))
    # A delta across the counter's wrap is the short way round the span.
    return (delta + span / 2) % span - span / 2


@implements("get_conveyor_tick_count")
def _get_conveyor_tick_count(rt, th):
    return float(rt.states[STATE].conveyor_ticks)


@implements("set_conveyor_tick_count")
def _set_conveyor_tick_count(rt, th, tick_count, absolute_encoder_resolution):
    as_int(absolute_encoder_resolution, "absolute_encoder_resolution")
    rt.states[STATE].conveyor_ticks = as_int(tick_count, "tick_count")


@implements("track_conveyor_circular")
def _track_conveyor_circular(rt, th, center, ticks_per_revolution, rotate_tool, encoder_index):
    as_pose(center, "center")
    as_number(ticks_per_revolution, "ticks_per_revolution")
    as_bool(rotate_tool, "rotate_tool")
    _encoder(encoder_index)
    accepted(rt, "track_conveyor_circular", "the simulated arm does not follow a conveyor")


@implements("track_conveyor_linear")
def _track_conveyor_linear(rt, th, direction, ticks_per_meter, encoder_index):
    as_pose(direction, "direction")
    as_number(ticks_per_meter, "ticks_per_meter")
    _encoder(encoder_index)
    accepted(rt, "track_conveyor_linear", "the simulated arm does not follow a conveyor")


@implements("stop_conveyor_tracking")
def _stop_conveyor_tracking(rt, th, a):
    as_number(a, "a")
