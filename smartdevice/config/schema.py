"""The cell file's schema: each section a frozen dataclass, each field's type, unit and
bounds in its metadata (``smartdevice.config.reader`` reads a file through it).

A field's metadata says how its key is read: ``_number``, ``_integer``, ``_BOOLEAN``,
``_choice`` and ``_vector`` are the generic kinds, ``_custom`` names the reader's method
for a key that needs its own (a list of capsules, a host); a ``check`` names the
reader's method run right after the field, given the values before it. The limits the
bounds use are the module's constants, with their reasons.
"""

from __future__ import annotations

import enum
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

#: Arm models built in from published DH parameters (``urdf`` = a user's URDF file).
ARM_MODELS: tuple[str, ...] = ("ur3", "ur5", "ur10", "ur3e", "ur5e", "ur10e", "ur16e", "urdf")

#: Body parts of the human model, in the order ``human.py`` builds them.
BODY_PARTS: tuple[str, ...] = ("head", "torso", "upper_arm", "forearm", "thigh", "shank")

#: Largest dT accepted [s]: beyond this the predicted occupancy covers the whole cell.
MAX_DELTA_T = 5.0

#: Most polygon sides of a part's prism: rows grow with it, tightness barely does.
MAX_POLYGON_SIDES = 64

#: Human prediction strategies (``human.prediction``, ``docs/method.md`` section 6),
#: the default first.
PREDICTIONS: tuple[str, ...] = ("worst_case", "tracked", "reachable")

#: What each strategy guarantees, in one line (the log at start, ``solve``, the
#: diagnostics' ``prediction`` key and the README say the same).
GUARANTEES: dict[str, str] = {
    "worst_case": "worst case: every body part at its ISO 13855 speed over the horizon",
    "tracked": "NO worst-case guarantee: growth from each part's measured velocity plus a "
    "floor, capped at the ISO speed (PFL must be the safety function)",
    "reachable": "worst case under the stated body model: hands and elbows within arm's "
    "length of a shoulder moving at body speed, and within the ISO growth",
}

#: Largest length or offset accepted anywhere in the file [m]: nothing in a cell is
#: farther away, and it keeps squared distances far from overflow.
MAX_LENGTH = 100.0

#: Farthest a tool capsule's end may be from the flange [m]: more than the largest UR
#: arm's reach (1.3 m), so a larger value is a unit slip (millimetres) or a typo.
MAX_TOOL_REACH = 1.5

#: Largest tool capsule radius [m]: as wide as a 2 m panel; more is a unit slip.
MAX_TOOL_RADIUS = 1.0

#: Most tool capsules: each adds up to two row points (rows for every body part and
#: vertex) to every cycle; a few capsules drawn around the tool at its largest do.
MAX_TOOL_CAPSULES = 8

#: Longest tool capsule name [characters]: it is quoted in one-line diagnostics.
MAX_TOOL_NAME = 32

#: Longest pre-warm lead accepted [s]: a third of the robot's 30 ms period; earlier
#: than that the caches are cold again by the time the request comes.
MAX_PREWARM_LEAD = 0.010

#: Longest busy poll accepted [s]: a robot slower than this gains nothing from it.
MAX_BUSY_POLL = 0.1

#: Largest ``network.cpu_wakeup_latency`` accepted [s]: the deepest sleep states of
#: current CPUs wake within about this, so a larger limit would change nothing.
MAX_CPU_WAKEUP_LATENCY = 0.001


class SensorSource(enum.StrEnum):
    """Where skeletons come from (``sensor.source``); the text is the YAML's."""

    NONE = "none"
    STREAM = "stream"
    PLAYBACK = "playback"


class Clock(enum.StrEnum):
    """How a frame's age is measured (``sensor.stream_clock``, ``sensor.playback_clock``):
    ``wall`` on the device's clock, ``controller`` against the request's time stamp."""

    CONTROLLER = "controller"
    WALL = "wall"


# Tuples, in the order the errors list them (each clock's default first).
SENSOR_SOURCES: tuple[SensorSource, ...] = tuple(SensorSource)
PLAYBACK_CLOCKS: tuple[Clock, ...] = (Clock.CONTROLLER, Clock.WALL)
STREAM_CLOCKS: tuple[Clock, ...] = (Clock.WALL, Clock.CONTROLLER)

Pose = tuple[float, float, float, float, float, float]
Vector3 = tuple[float, float, float]


# -- the schema: each field's type, unit and bounds in its metadata ---------------------
def _number(
    low: float, high: float, unit: str, *, low_open: bool = False, optional: bool = False
) -> dict[str, Any]:
    """A number in ``[low, high]`` (``(low, high]`` if ``low_open``) [``unit``]; with
    ``optional``, None too."""
    return {"read": "number", "low": low, "high": high, "low_open": low_open, "unit": unit,
            "optional": optional}  # fmt: skip


def _integer(low: int, high: int, unit: str = "") -> dict[str, Any]:
    """An integer in ``[low, high]`` [``unit``]."""
    return {"read": "integer", "low": low, "high": high, "unit": unit}


#: A boolean field.
_BOOLEAN: dict[str, Any] = {"read": "boolean"}


def _choice(choices: tuple[str, ...], as_type: type | None = None) -> dict[str, Any]:
    """One of ``choices`` (listed in this order by the error), converted by ``as_type``."""
    return {"read": "choice", "choices": choices, "as_type": as_type}


def _vector(length: int | None, limit: float, unit: str, *, optional: bool = False):
    """A list of ``length`` numbers (any length if None), each in ``[-limit, limit]``
    [``unit``]; with ``optional``, None too."""
    return {"read": "vector", "length": length, "limit": limit, "unit": unit,
            "optional": optional}  # fmt: skip


def _custom(reader: str) -> dict[str, Any]:
    """A field read by the method ``reader(value, key)`` of ``reader._Reader``."""
    return {"read": reader}


@dataclass(frozen=True, slots=True)
class CapsuleSpec:
    """A link capsule: a segment fixed on one body (a pinocchio frame) and a radius.

    ``a`` and ``b`` are in the frame's coordinates [m]; ``radius`` [m].
    """

    frame: str
    a: Vector3
    b: Vector3
    radius: float


@dataclass(frozen=True, slots=True)
class ToolCapsuleSpec:
    """A capsule of the tool or of the part it holds, fixed on the flange.

    ``a`` and ``b`` (the file's ``from`` and ``to``) are in the flange frame [m] (UR's
    tool flange, z out of the flange face; a URDF arm's ``flange_frame``); ``radius``
    [m]. ``name`` labels the capsule
    in diagnostics ("... vs link 10 (part)"). ``walls``: the virtual walls keep it off
    them (false: a part the program sets down on a walled surface, the table).
    """

    name: str
    a: Vector3
    b: Vector3
    radius: float
    walls: bool = True


@dataclass(frozen=True, slots=True)
class ArmConfig:
    """The robot arm: model, offsets, link capsules and joint limit overrides (read in
    this order: each field's check may need the ones before it)."""

    model: str = field(default="ur5", metadata=_choice(ARM_MODELS))
    #: URDF file (absolute) when ``model == "urdf"``.
    urdf: str | None = field(
        default=None, metadata={**_custom("optional_path"), "check": "needed_by_urdf"}
    )
    #: Frame of the tool flange in the URDF (``model == "urdf"`` only).
    flange_frame: str | None = field(
        default=None, metadata={**_custom("optional_string"), "check": "needed_by_urdf"}
    )
    #: Pose of the robot's base frame in the cell frame, where skeletons, walls and
    #: diagnostics live [m, rad]. Targets and waypoints stay UR poses in the robot's
    #: base frame. Identity (the default) when the camera reports in the base frame.
    base: Pose = field(default=(0.0,) * 6, metadata=_vector(6, MAX_LENGTH, "m, rad"))
    #: Flange -> TCP offset, as UR's ``set_tcp`` [m, rad].
    tcp: Pose = field(default=(0.0,) * 6, metadata=_vector(6, MAX_LENGTH, "m, rad"))
    #: Radius of the tool capsule from the flange to the TCP [m] (if the TCP is offset);
    #: only without ``tool``.
    tool_radius: float = field(default=0.05, metadata=_number(0.0, 1.0, "m"))
    #: Per-capsule radius overrides of a built-in model [m], or None.
    link_radii: tuple[float, ...] | None = field(
        default=None,
        metadata={**_vector(None, 1.0, "m", optional=True), "check": "link_radii_not_negative"},
    )
    #: Capsules replacing the built-in ones (required for ``urdf``), or None.
    capsules: tuple[CapsuleSpec, ...] | None = field(
        default=None, metadata={**_custom("capsules"), "check": "needed_by_urdf"}
    )
    #: The tool and its payload as capsules on the flange, replacing the flange -> TCP
    #: capsule, or None (that capsule, with ``tool_radius``).
    tool: tuple[ToolCapsuleSpec, ...] | None = field(
        default=None, metadata={**_custom("tool"), "check": "tool_replaces_tool_radius"}
    )
    q_min: tuple[float, ...] | None = field(
        default=None, metadata=_vector(None, 100.0, "rad", optional=True)
    )
    q_max: tuple[float, ...] | None = field(
        default=None, metadata=_vector(None, 100.0, "rad", optional=True)
    )
    qd_max: tuple[float, ...] | None = field(
        default=None,
        metadata={**_vector(None, 100.0, "rad/s", optional=True), "check": "joint_speeds_positive"},
    )


@dataclass(frozen=True, slots=True)
class TimingConfig:
    """Time horizons: dT = Tb + dT~ (paper eq. 4) and the sensing delay."""

    #: dT: the robot may keep ``qd`` for this long and still stop safely [s].
    delta_t: float = field(default=0.25, metadata=_number(0.0, MAX_DELTA_T, "s", low_open=True))
    #: Tb: braking time (category 1 stop) [s]; dT~ = dT - Tb.
    braking_time: float = field(
        default=0.1,
        metadata={**_number(0.0, MAX_DELTA_T, "s"), "check": "braking_below_delta_t"},
    )
    #: A camera's capture-to-arrival time (exposure + tracking + transport) [s]: on the
    #: wall clock the part of a frame's age the device cannot see, and the least age
    #: counted: the human horizon is ``T_h = delta_t + max(sensor_latency, frame age)``.
    sensor_latency: float = field(default=0.05, metadata=_number(0.0, 1.0, "s"))

    @property
    def delta_t_tilde(self) -> float:
        """dT~ = dT - Tb: how long the robot may travel at ``qd`` [s]."""
        return self.delta_t - self.braking_time

    @property
    def human_horizon(self) -> float:
        """The least T_h = dT + sensor latency (a frame no older than the latency) [s];
        an older frame's horizon is longer (``HumanModel.horizon_for``)."""
        return self.delta_t + self.sensor_latency


def default_speeds() -> dict[str, float]:
    """Each body part's default largest speed, K [m/s]."""
    # ISO 13855: 2.0 m/s for hand/arm approach, 1.6 m/s for the body.
    return {
        "head": 1.6,
        "torso": 1.6,
        "upper_arm": 2.0,
        "forearm": 2.0,
        "thigh": 1.6,
        "shank": 1.6,
    }


def default_radii() -> dict[str, float]:
    """Each body part's default capsule radius [m]."""
    # 95th-percentile body dimensions used in open safety work (halved diameters):
    # torso 0.43 m, upper arm 0.20 m, hand 0.21 m (it covers the forearm's 0.13 m).
    return {
        "head": 0.12,
        "torso": 0.215,
        "upper_arm": 0.10,
        "forearm": 0.105,
        "thigh": 0.09,
        "shank": 0.07,
    }


@dataclass(frozen=True, slots=True)
class TrackedConfig:
    """``human.prediction: tracked``: growth from measured velocities (method section 6)."""

    #: Added to each part's measured speed (the speed it may gain within the horizon,
    #: and the camera's noise) [m/s].
    floor_speed: float = field(default=0.3, metadata=_number(0.0, 10.0, "m/s"))
    #: Longest gap between two frames of one human id for a measured velocity [s]; a
    #: longer one takes the ISO speed (three frames at 30 Hz).
    max_frame_gap: float = field(default=0.1, metadata=_number(0.0, 1.0, "s", low_open=True))


@dataclass(frozen=True, slots=True)
class ReachConfig:
    """``human.prediction: reachable``: the body model of the reach bound (method
    section 6)."""

    #: Shoulder keypoint to hand keypoint (or the forearm's extended end) at most [m]:
    #: 95th-percentile shoulder-grip length 0.715 m (Pheasant) plus keypoint noise.
    arm_length: float = field(default=0.75, metadata=_number(0.0, 2.0, "m", low_open=True))
    #: Shoulder keypoint to elbow keypoint at most [m]: 95th-percentile upper arm
    #: (0.186 x 1.855 m stature, Drillis and Contini) plus keypoint noise.
    upper_arm_length: float = field(default=0.37, metadata=_number(0.0, 2.0, "m", low_open=True))
    #: Largest speed of a shoulder, K_body [m/s] (ISO 13855's body speed).
    body_speed: float = field(default=1.6, metadata=_number(0.0, 10.0, "m/s"))


@dataclass(frozen=True, slots=True)
class HumanConfig:
    """How skeletons become predicted occupancy (``docs/method.md`` section 6)."""

    #: Largest speed of each body part, K [m/s].
    speed: Mapping[str, float] = field(default_factory=default_speeds, metadata=_custom("speeds"))
    #: Capsule radius of each body part [m].
    radius: Mapping[str, float] = field(default_factory=default_radii, metadata=_custom("radii"))
    #: Added to every predicted radius (tracking error) [m].
    margin: float = field(default=0.05, metadata=_number(0.0, 1.0, "m"))
    #: Forearm extension past the wrist when a hand keypoint is missing [m].
    hand_length: float = field(default=0.10, metadata=_number(0.0, 0.5, "m"))
    #: Sides of each part's prism cross-section; the polytope has twice as many vertices.
    polygon_sides: int = field(default=6, metadata=_integer(3, MAX_POLYGON_SIDES))
    #: Include thighs and shanks (needs hip, knee and ankle keypoints).
    legs: bool = field(default=False, metadata=_BOOLEAN)
    #: How the occupancy grows over the horizon: one of ``PREDICTIONS``.
    prediction: str = field(default="worst_case", metadata=_choice(PREDICTIONS))
    #: Settings of ``tracked``.
    tracked: TrackedConfig = field(default_factory=TrackedConfig, metadata=_custom("tracked"))
    #: The body model of ``reachable``.
    reach: ReachConfig = field(default_factory=ReachConfig, metadata=_custom("reach"))


@dataclass(frozen=True, slots=True)
class WallSpec:
    """A virtual wall: the allowed side is ``normal . x >= offset`` (cell frame)."""

    normal: Vector3
    offset: float  # [m]
    name: str = "wall"


@dataclass(frozen=True, slots=True)
class ConstraintsConfig:
    """Rows besides the human ones (``docs/method.md`` section 2)."""

    walls: tuple[WallSpec, ...] = field(
        default=(WallSpec((0.0, 0.0, 1.0), 0.0, "table"),), metadata=_custom("walls")
    )
    #: Reach sphere radius around the shoulder [m]; None = no reach row.
    reach_radius: float | None = field(
        default=0.85, metadata=_number(0.0, MAX_LENGTH, "m", low_open=True, optional=True)
    )
    #: Scale every row to unit norm before the eigen-decomposition of A^T A (changes
    #: the dodge directions, never ``delta`` or ``psi_max``).
    normalise_rows: bool = field(default=False, metadata=_BOOLEAN)


@dataclass(frozen=True, slots=True)
class DodgeConfig:
    """Dodges (``docs/method.md`` section 5)."""

    enabled: bool = field(default=True, metadata=_BOOLEAN)
    #: Cap of the tool speed of the dodge's joint move [m/s].
    max_speed: float = field(default=0.25, metadata=_number(0.0, 5.0, "m/s", low_open=True))
    #: A dodge moves the tool at least this far [m]. Shorter ones cost a stop and gain
    #: nothing: while the arm stops and ramps up again (~0.2 s), the path slowed to
    #: ``delta = 0.1`` at 0.25 m/s covers 5 mm anyway.
    min_displacement: float = field(default=0.005, metadata=_number(0.0, 1.0, "m"))


@dataclass(frozen=True, slots=True)
class SensorConfig:
    """Where skeletons come from (the daemon's side)."""

    source: SensorSource = field(
        default=SensorSource.NONE, metadata=_choice(SENSOR_SOURCES, SensorSource)
    )
    #: Scenario playback file (absolute), or None; read right after ``source``, which
    #: may need it.
    playback_file: str | None = field(
        default=None, metadata={**_custom("optional_path"), "check": "playback_has_a_file"}
    )
    stream_host: str = field(default="127.0.0.1", metadata=_custom("host"))
    stream_port: int = field(default=50011, metadata=_integer(0, 65535))
    #: Cameras allowed on the sensor port (addresses or CIDR networks; empty = anyone who
    #: can reach ``stream_host``). Whoever sends frames decides what the device sees.
    stream_allowlist: tuple[str, ...] = field(default=(), metadata=_custom("allowlist"))
    playback_clock: Clock = field(
        default=Clock.CONTROLLER, metadata=_choice(PLAYBACK_CLOCKS, Clock)
    )
    #: How a streamed frame's age is measured: ``wall`` (from its arrival, on the
    #: device's clock: a real camera) or ``controller`` (the request's controller time
    #: minus the frame's stamp: a simulator in lockstep whose stamps are controller time).
    stream_clock: Clock = field(default=Clock.WALL, metadata=_choice(STREAM_CLOCKS, Clock))
    #: A frame older than this is no frame: ``delta = 0`` [s].
    staleness_timeout: float = field(default=0.2, metadata=_number(0.0, 60.0, "s", low_open=True))


@dataclass(frozen=True, slots=True)
class NetworkConfig:
    """The robot-facing server (the daemon's side)."""

    host: str = field(default="127.0.0.1", metadata=_custom("host"))
    port: int = field(default=50010, metadata=_integer(0, 65535))
    max_clients: int = field(default=16, metadata=_integer(1, 1024))
    idle_timeout: float = field(default=1.0, metadata=_number(0.0, 3600.0, "s", low_open=True))
    handshake_timeout: float = field(default=2.0, metadata=_number(0.0, 3600.0, "s", low_open=True))
    #: Robots allowed (addresses or CIDR networks; empty = anyone who can reach ``host``).
    allowlist: tuple[str, ...] = field(default=(), metadata=_custom("allowlist"))
    #: Throwaway cycles before a session's next expected request, the first this long
    #: before it (``connection.PREWARM_STEPS``), when the device has been idle, so the
    #: request finds the caches warm [s]; 0 = off.
    prewarm_lead: float = field(default=0.004, metadata=_number(0.0, MAX_PREWARM_LEAD, "s"))
    #: After each event the daemon polls its sockets this long before it sleeps [s]; 0 =
    #: off. For robots faster than 1 / busy_poll (a 500 Hz e-Series frame); costs a core.
    busy_poll: float = field(default=0.0, metadata=_number(0.0, MAX_BUSY_POLL, "s"))
    #: While serving, hold this limit on the CPUs' wake-up latency (Linux PM QoS,
    #: ``smartdevice.cpulatency``) [s]; 0 keeps idle CPUs polling instead of sleeping,
    #: None leaves the machine's power management alone. Takes root or write access to
    #: ``/dev/cpu_dma_latency``; costs power (on a VM, the host's time).
    cpu_wakeup_latency: float | None = field(
        default=None, metadata=_number(0.0, MAX_CPU_WAKEUP_LATENCY, "s", optional=True)
    )


@dataclass(frozen=True, slots=True)
class CellConfig:
    """The whole cell; ``source`` is the file it came from (or ``"<defaults>"``)."""

    arm: ArmConfig = field(default_factory=ArmConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    human: HumanConfig = field(default_factory=HumanConfig)
    constraints: ConstraintsConfig = field(default_factory=ConstraintsConfig)
    dodge: DodgeConfig = field(default_factory=DodgeConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    source: str = "<defaults>"
