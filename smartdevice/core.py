"""The per-cycle pipeline: ``(q, x_trg, v, a, humans) -> (delta, dodge, diagnostics)``.

``AvoidanceCore(config).cycle(...)`` is pure computation (no I/O, no clock):

1. kinematics at ``q`` (one pinocchio call; ``data`` reused between cycles),
2. the humans' predicted occupancy and its polytopes, grown for the frame's age,
3. the rows ``dT A qd <= b`` (human rows structured, the rest dense),
4. the nominal joint velocity of the programmed linear move (the arm's exact rate;
   where the arm cannot follow the path, ``delta = 0`` with the reason ``singular``)
   and ``delta`` in closed form,
5. the main directions (eigenvectors of ``A^T A``), their ``psi_max`` and the dodge:
   the joint move the robot executes.

The maths, with its reasons and sources: ``docs/method.md``.

Bad input raises ``InputError``; nothing else escapes for inputs of the right types.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from protocol import limits
from protocol.fields import REQUEST_FIELD, Field
from protocol.messages import Request
from protocol.skeleton import MAX_HUMANS, Human, SkeletonFrame
from smartdevice.arm import ArmModel, Kinematics, pose_to_se3
from smartdevice.config import GUARANTEES, CellConfig, WallSpec
from smartdevice.constraints import RowBuilder, Rows
from smartdevice.errors import ArmModelError, ConfigError, InputError
from smartdevice.human import HumanModel, Occupancy
from smartdevice.solver import (
    NO_DODGE,
    Binding,
    BindingKind,
    Dodge,
    NominalRate,
    as_sent,
    choose_dodge,
    gram_matrix,
    max_steps,
    nominal_velocity,
    symmetric_eigenvectors,
)

#: Joint positions may exceed the limits by this much (encoder noise at a hard stop) [rad].
JOINT_RANGE_TOLERANCE = 1e-3

# The core's inputs are bounded by the wire's table (``protocol.fields``), not by
# bounds of its own: what a robot may send is what the core accepts.
_Q = REQUEST_FIELD["q"]
_X_TRG = REQUEST_FIELD["x_trg"]
_SPEED = REQUEST_FIELD["speed"]
_ACCEL = REQUEST_FIELD["accel"]

#: Largest frame age accepted [s]: beyond any frame a device uses (staleness timeouts
#: are at most 60 s); the age is the device's own, no wire field.
MAX_FRAME_AGE = 100.0


@dataclass(frozen=True, slots=True)
class CellFacts:
    """What the diagnostics tell of the cell besides one cycle: fixed for one core."""

    capsules: tuple[Any, ...]  # the arm's link capsules (``name``, ``radius`` [m])
    walls: tuple[WallSpec, ...]
    delta_t: float  # dT [s]
    delta_t_tilde: float  # dT~ [s]
    latency_floor: float  # the least frame age counted [s]
    prediction: str  # ``human.prediction``


@dataclass(frozen=True, slots=True)
class _CycleState:
    """Everything one cycle computed; its arrays belong to this cycle only."""

    q: np.ndarray
    kin: Kinematics
    frame_age: float  # [s]
    horizon: float  # T_h [s]
    occupancy: Occupancy
    rows: Rows
    nominal: NominalRate
    directions: np.ndarray | None
    psi: np.ndarray | None
    dodge: Dodge
    #: The row that limits ``delta`` (None when nothing limits it below 1); kind
    #: ``singular`` when the arm cannot follow the path.
    binding: Binding | None
    facts: CellFacts


@dataclass(frozen=True, slots=True)
class CycleResult:
    """One cycle's answer; ``diagnostics()`` builds the detailed view on demand."""

    delta: float  # [0, 1]
    mode: int  # 0 no dodge, 1 a joint move then the target, 2 with a second waypoint
    #: The dodge's joint move, relative to where the robot starts it [rad]; () when
    #: mode == 0.
    dodge_step: tuple[float, ...]
    #: The leading joint's speed cap of the joint move [rad/s]; 0.0 when mode == 0.
    dodge_speed: float
    #: 0-2 UR poses [m, rad]: the end of the joint move to first order, and in mode 2
    #: the second waypoint (the script moves there linearly, scaled by delta).
    waypoints: tuple[tuple[float, ...], ...]
    waypoint_speed: float  # [m/s] tool speed of the joint move, first order; 0.0 if mode 0
    _state: _CycleState = field(repr=False, compare=False)

    def diagnostics(self, omit: frozenset[str] = frozenset()) -> dict[str, Any]:
        """Plain-Python dict (JSON and msgpack safe) with the ``solve --json`` keys;
        ``omit``: keys left out, not built (``"occupancy.vertices"``: the prisms')."""
        return describe(self, omit)

    def binding_text(self) -> str:
        """The row that limits ``delta``, in words ("none" when delta = 1)."""
        return binding_text(self._state)


class AvoidanceCore:
    """The avoidance computation of one cell; builds the arm model once. Not thread-safe."""

    def __init__(self, config: CellConfig) -> None:
        self.config = config
        try:
            self.arm = ArmModel.from_config(config.arm)
        except ArmModelError as error:
            raise ConfigError(config.source, error.key, error.reason) from None
        self.humans = HumanModel(config.human, config.timing)
        self.rows = RowBuilder(self.arm, config.constraints, config.timing.delta_t)
        self.delta_t = config.timing.delta_t
        self.delta_t_tilde = config.timing.delta_t_tilde
        self.normalise = config.constraints.normalise_rows
        self.dodge_enabled = config.dodge.enabled
        self.max_dodge_speed = config.dodge.max_speed
        self.min_dodge_displacement = config.dodge.min_displacement
        self.nq = self.arm.nq
        self.facts = CellFacts(
            tuple(self.arm.capsules),
            tuple(config.constraints.walls),
            self.delta_t,
            self.delta_t_tilde,
            self.humans.latency_floor,
            config.human.prediction,
        )
        # The arm model lives in the cell frame; targets and waypoints do not.
        base = config.arm.base
        self._base = None if not any(base) else pose_to_se3(base)
        self._q_range_low = (self.arm.q_min - JOINT_RANGE_TOLERANCE).tolist()
        self._q_range_high = (self.arm.q_max + JOINT_RANGE_TOLERANCE).tolist()
        # A joint value passes the arm's range and the wire's bound: both at once.
        self._q_low = [max(low, _Q.low) for low in self._q_range_low]
        self._q_high = [min(high, _Q.high) for high in self._q_range_high]

    # -- the cycle ----------------------------------------------------------------
    def cycle(
        self,
        q: Sequence[float],
        x_trg: Sequence[float],
        speed: float,
        accel: float,
        humans: Sequence[Human] = (),
        *,
        frame_age: float = 0.0,
        frame_t: float | None = None,
    ) -> CycleResult:
        """One cycle: joint angles ``q`` [rad], target pose ``x_trg`` [m, rad],
        programmed ``speed`` [m/s] and ``accel`` [m/s^2], the humans in view, seen in a
        frame ``frame_age`` [s] old when the reply is used (the humans' horizon is
        ``T_h = dT + max(sensor_latency, frame_age)``: 0 takes the floor), stamped
        ``frame_t`` [s] (``human.prediction: tracked`` measures velocities between
        stamps; None: the ISO speeds).

        ``accel`` is validated and reported; the maths of ``docs/method.md`` does not use
        it. Every input is checked against the wire's table (``protocol.fields``), the
        joints also against the arm's range; ``cycle_for`` takes a ``Request``, which
        the table has checked already.
        """
        q_arr = self._joints(q)
        target = np.array(self._values(x_trg, _X_TRG))
        speed = self._scalar(speed, "speed", _SPEED.low, _SPEED.high)
        self._scalar(accel, "accel", _ACCEL.low, _ACCEL.high)
        if type(humans) is not tuple and (
            isinstance(humans, Human) or not isinstance(humans, Sequence)
        ):
            raise InputError("humans", f"expected a sequence of Human, got {humans!r}")
        if len(humans) > MAX_HUMANS:
            # Rows grow with every human: the cycle's time is bounded by this.
            raise InputError("humans", f"{len(humans)} humans, at most {MAX_HUMANS}")
        return self._cycle(q_arr, target, speed, humans, frame_age, frame_t)

    def cycle_for(
        self,
        request: Request,
        frame: SkeletonFrame | None,
        *,
        frame_age: float = 0.0,
    ) -> CycleResult:
        """``cycle`` for a robot's ``request`` and the camera ``frame`` it is answered
        with (None: nobody in view), seen ``frame_age`` [s] old when the reply is used.

        Both were validated against the protocol's tables when they were made (a
        ``Request`` and a ``SkeletonFrame`` check themselves), so only what the wire
        cannot know is checked here: the joints against this arm's range.
        """
        q_arr = self._joints(request.q)
        humans = frame.humans if frame is not None else ()
        frame_t = frame.t if frame is not None else None
        return self._cycle(
            q_arr, np.array(request.x_trg), request.speed, humans, frame_age, frame_t
        )

    def _cycle(
        self,
        q_arr: np.ndarray,
        target: np.ndarray,
        speed: float,
        humans: Sequence[Human],
        frame_age: float,
        frame_t: float | None,
    ) -> CycleResult:
        """The cycle on checked inputs (``q_arr`` [rad], ``target`` [m, rad], ``speed``
        [m/s]); ``frame_age`` [s] is the device's own and checked here."""
        frame_age = self._scalar(frame_age, "frame_age", 0.0, MAX_FRAME_AGE)
        kin = self.arm.kinematics(q_arr)
        horizon = self.humans.horizon_for(frame_age)
        occupancy = self.humans.occupancy(humans, horizon, frame_t)
        rows = self.rows.build(q_arr, kin, occupancy)
        target_rotation = pin.exp3(target[3:6])
        target_position = target[0:3]
        if self._base is not None:  # the robot's base frame -> the cell frame
            target_rotation = self._base.rotation @ target_rotation
            target_position = self._base.act(target_position)
        rotation_error = pin.log3(target_rotation @ kin.tcp_rotation.T)
        nominal = nominal_velocity(
            kin.tcp_position, rotation_error, kin.tcp_jacobian, target_position, speed
        )
        # One ratio test for qd_nom (-> delta) and every main direction (-> psi_max).
        n = self.nq
        if self.dodge_enabled:
            vectors = symmetric_eigenvectors(gram_matrix(rows, self.normalise))
            columns = np.empty((n, 1 + 2 * n))
            columns[:, 1 : n + 1] = vectors
            np.negative(vectors, out=columns[:, n + 1 :])
        else:
            columns = np.empty((n, 1))
        columns[:, 0] = nominal.qd
        steps, binding = max_steps(rows, columns)
        # A path the arm cannot follow has no rate to scale: stand still (never a zero
        # rate, which would read as delta = 1).
        delta = 0.0 if nominal.singular else min(1.0, float(steps[0]))
        if nominal.singular:
            binding = Binding(BindingKind.SINGULAR)
        directions = psi = None
        dodge = NO_DODGE
        if self.dodge_enabled:
            directions = columns[:, 1:]
            psi = steps[1:]
            dodge = choose_dodge(
                kin.tcp_position,
                target_position,
                kin.tcp_jacobian[0:3],
                directions,
                psi,
                self.delta_t_tilde,
                self.max_dodge_speed,
                self.min_dodge_displacement,
            )
            dodge = as_sent(
                dodge, rows, kin.tcp_jacobian[0:3], self.max_dodge_speed, limits.ASCII_DECIMALS
            )
        waypoints: tuple[tuple[float, ...], ...] = ()
        if dodge.mode:
            rotation, points = kin.tcp_rotation, dodge.waypoints
            if self._base is not None:  # back to the robot's base frame
                inverse = self._base.inverse()
                rotation = inverse.rotation @ rotation
                points = tuple(inverse.act(w) for w in points)
            orientation = tuple(pin.log3(rotation).tolist())
            waypoints = tuple(tuple(float(v) for v in w) + orientation for w in points)
        state = _CycleState(
            q_arr,
            kin,
            frame_age,
            horizon,
            occupancy,
            rows,
            nominal,
            directions,
            psi,
            dodge,
            binding,
            self.facts,
        )
        moving = dodge.mode > 0
        return CycleResult(
            delta=float(min(1.0, max(0.0, delta))),
            mode=dodge.mode,
            dodge_step=tuple(dodge.joint_step.tolist()) if moving else (),
            # Slower than checked is always safe: the wire's cap holds for any arm.
            dodge_speed=min(float(dodge.joint_speed), limits.MAX_DODGE_JOINT_SPEED)
            if moving
            else 0.0,
            waypoints=waypoints,
            waypoint_speed=float(dodge.speed) if moving else 0.0,
            _state=state,
        )

    # -- input validation ---------------------------------------------------------
    @staticmethod
    def _numbers(value: Any, name: str, length: int) -> list[float]:
        # Plain Python: a dozen numbers are checked faster than numpy can be called.
        if isinstance(value, str | bytes):
            raise InputError(name, f"expected {length} numbers, got {value!r}")
        try:
            values = [float(v) for v in value]
        except (TypeError, ValueError):
            raise InputError(name, f"expected {length} numbers, got {value!r}") from None
        if len(values) != length:
            raise InputError(name, f"expected {length} numbers, got {value!r}")
        return values

    @classmethod
    def _values(cls, value: Any, f: Field) -> list[float]:
        values = cls._numbers(value, f.name, f.count)
        for i, v in enumerate(values):
            low, high = f.bounds(i)
            if not (math.isfinite(v) and low <= v <= high):
                raise InputError(
                    f"{f.name}[{i}]", f"{v!r} is not finite or outside [{low}, {high}] {f.unit}"
                )
        return values

    @staticmethod
    def _scalar(value: Any, name: str, low: float, high: float) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
            raise InputError(name, f"expected a number, got {value!r}")
        number = float(value)
        if not (math.isfinite(number) and low <= number <= high):
            raise InputError(name, f"{number!r} is outside [{low}, {high}]")
        return number

    def _joints(self, q: Any) -> np.ndarray:
        # Fast path: inside the (finite) bounds is also finite; anything else takes the
        # checks below for its error message.
        if isinstance(q, list | tuple) and len(q) == self.nq:
            try:
                values = [float(v) for v in q]
            except (TypeError, ValueError):
                values = None
            if values is not None and all(
                low <= v <= high
                for v, low, high in zip(values, self._q_low, self._q_high, strict=True)
            ):
                return np.array(values)
        values = self._numbers(q, "q", self.nq)
        for i, v in enumerate(values):
            if not math.isfinite(v):
                raise InputError(f"q[{i}]", f"{v!r} is not finite")
            if not self._q_range_low[i] <= v <= self._q_range_high[i]:
                raise InputError(
                    f"q[{i}]",
                    f"{v!r} rad is outside the joint range "
                    f"[{self.arm.q_min[i]:.4f}, {self.arm.q_max[i]:.4f}] rad",
                )
            if not _Q.low <= v <= _Q.high:
                raise InputError(
                    f"q[{i}]", f"{v!r} rad is outside the protocol's [{_Q.low}, {_Q.high}] rad"
                )
        return np.array(values)

    @staticmethod
    def arm_tcp_pose(kin: Kinematics) -> tuple[float, ...]:
        """The TCP pose of ``kin`` as a UR pose [m, rad]."""
        rotation = pin.log3(kin.tcp_rotation)
        return tuple(float(v) for v in np.concatenate([kin.tcp_position, rotation]))


# -- diagnostics: read from a cycle's state ----------------------------------------
def binding_text(state: _CycleState) -> str:
    """The binding row of a cycle in words."""
    binding, rows = state.binding, state.rows
    if binding is None:
        return "none (delta = 1)"
    if binding.kind is BindingKind.SINGULAR:
        nominal = state.nominal
        return (
            "singular: the arm cannot follow the path here (joint rate "
            f"{nominal.peak_rate:.3g} rad/s, residual {nominal.residual:.2g})"
        )
    if binding.kind is BindingKind.HUMAN:
        pair = human_pair(state, binding)
        return (
            f"{pair['part']} of human {pair['human']} vs link {pair['capsule'] + 1} "
            f"({pair['link']}), {pair['distance']:.2f} m"
        )
    return rows.dense_labels[binding.dense]


def human_pair(state: _CycleState, binding: Binding) -> dict[str, Any]:
    """The (body part, link) pair of a ``human`` binding: ``human`` id, ``part`` and
    ``link`` names, ``capsule`` index and ``distance``, the clearance between the
    part's predicted capsule and the link's [m]."""
    rows = state.rows
    # The point may join two links: name the one with the smaller clearance.
    capsule = min(rows.point_capsules[binding.end], key=lambda c: rows.clearance[binding.part, c])
    return _pair(state, binding.part, capsule)


def closest_pair(state: _CycleState) -> dict[str, Any] | None:
    """The (body part, link) pair with the least clearance, as ``human_pair``; None
    with nobody in view."""
    clearance = state.rows.clearance
    if clearance.size == 0:
        return None
    part, capsule = np.unravel_index(int(np.argmin(clearance)), clearance.shape)
    return _pair(state, int(part), int(capsule))


def _pair(state: _CycleState, part: int, capsule: int) -> dict[str, Any]:
    occupancy = state.occupancy
    return {
        "human": occupancy.human_ids[part],
        "part": occupancy.names[part],
        "link": state.facts.capsules[capsule].name,
        "capsule": capsule,
        "distance": float(state.rows.clearance[part, capsule]),
    }


def prediction_info(strategy: str) -> dict[str, Any]:
    """The human prediction ``strategy`` and what it guarantees (``prediction`` in the
    diagnostics and ``solve``)."""
    return {
        "strategy": strategy,
        "worst_case_guarantee": strategy != "tracked",
        "guarantee": GUARANTEES[strategy],
    }


def describe(result: CycleResult, omit: frozenset[str] = frozenset()) -> dict[str, Any]:
    """The diagnostics dict of ``result`` without the keys in ``omit`` (see
    ``CycleResult.diagnostics``): read from what the cycle computed, nothing computed
    again."""
    state = result._state
    facts = state.facts
    kin, occ, rows = state.kin, state.occupancy, state.rows
    dodge = state.dodge
    links = [
        {
            "name": capsule.name,
            "a": kin.points[2 * i].tolist(),
            "b": kin.points[2 * i + 1].tolist(),
            "radius": float(capsule.radius),
        }
        for i, capsule in enumerate(facts.capsules)
    ]
    occupancy = [
        {
            "human": occ.human_ids[k],
            "part": occ.names[k],
            "a": occ.a[k].tolist(),
            "b": occ.b[k].tolist(),
            "radius": float(occ.radius[k]),
            **({} if "occupancy.vertices" in omit else {"vertices": occ.vertices[k].tolist()}),
        }
        for k in range(occ.count if "occupancy" not in omit else 0)
    ]
    walls = [
        {"name": w.name, "normal": list(w.normal), "offset": float(w.offset)} for w in facts.walls
    ]
    binding = None
    found = state.binding
    if found is not None:
        binding = {"kind": found.kind, "text": binding_text(state)}
        if found.kind is BindingKind.HUMAN:  # the pair by name, for monitors to highlight
            binding.update(human_pair(state, found))
    described = {
        "delta": result.delta,
        "mode": result.mode,
        "waypoints": [list(w) for w in result.waypoints],
        "waypoint_speed": result.waypoint_speed,
        "qd_nominal": state.nominal.qd.tolist(),
        "singular": state.nominal.singular,
        "nominal_residual": state.nominal.residual,
        "dodge_qd": None if dodge.joint_velocity is None else dodge.joint_velocity.tolist(),
        "dodge_step": list(result.dodge_step) if result.mode else None,
        "dodge_speed": result.dodge_speed,
        "dT": facts.delta_t,
        "dT_tilde": facts.delta_t_tilde,
        "horizon": {
            "T_h": state.horizon,
            "dT": facts.delta_t,
            "frame_age": state.frame_age,
            "latency_floor": facts.latency_floor,
        },
        "prediction": prediction_info(facts.prediction),
        "tcp": list(AvoidanceCore.arm_tcp_pose(kin)),
        "links": links,
        "occupancy": occupancy,
        "walls": walls,
    }
    if "A" not in omit:  # the rows are most of the bytes (thousands with 8 humans)
        a, b, kinds = rows.materialise()
        described.update(
            clearance=rows.clearance.tolist(), A=a.tolist(), b=b.tolist(), row_kinds=kinds
        )
    described["binding"] = binding
    described["closest"] = closest_pair(state)
    if "psi_max" not in omit:
        described["psi_max"] = None if state.psi is None else state.psi.tolist()
    if "directions" not in omit:
        directions = state.directions
        described["directions"] = None if directions is None else directions.T.tolist()
    described["dodge_time"] = None if dodge.mode == 0 else dodge.travel_time
    for key in omit:
        described.pop(key, None)
    return described
