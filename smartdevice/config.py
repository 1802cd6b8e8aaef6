"""The cell configuration: one YAML file, validated into frozen dataclasses.

``load_config(path)`` reads a YAML file (``None`` = the packaged default cell, a UR5 like
the paper's) and returns a ``CellConfig``. Every section is optional and has defaults;
unknown keys are errors; every error names the file, the dotted key and the reason
(``ConfigError``). The file is parsed by ``smartdevice.yamlfile.parse_yaml``, as every
YAML file the device reads (a repeated key, text that is not UTF-8, deep nesting and
over-long integers are errors naming the key or the line). Paths in the file
(``arm.urdf``, ``sensor.playback_file``) are relative to the file's folder and come
back absolute.

Sections: ``arm`` (model, URDF, base and TCP offsets, capsules, tool and payload
capsules, joint limits),
``timing`` (``delta_t`` = dT, braking time Tb, sensor latency), ``human`` (ISO 13855
speeds, radii, margin, polytope sides, legs, the prediction strategy and its settings),
``constraints`` (walls, reach sphere, row normalisation), ``dodge``, ``sensor`` and
``network`` (used by the daemon; validated here).
"""

from __future__ import annotations

import enum
import ipaddress
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import MISSING, Field, dataclass, field, fields
from importlib import resources
from pathlib import Path
from typing import Any

from smartdevice.errors import ConfigError
from smartdevice.yamlfile import MAX_YAML_DEPTH as MAX_YAML_DEPTH
from smartdevice.yamlfile import MAX_YAML_INTEGER_DIGITS as MAX_YAML_INTEGER_DIGITS
from smartdevice.yamlfile import StrictLoader as StrictLoader
from smartdevice.yamlfile import YamlError, parse_yaml, shown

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


# --------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------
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
    """A field read by the ``_Reader`` method ``reader(value, key)``."""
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
        default=None, metadata={**_custom("optional_path"), "check": "urdf_has_a_file"}
    )
    #: Frame of the tool flange in the URDF (``model == "urdf"`` only).
    flange_frame: str | None = field(
        default=None, metadata={**_custom("optional_string"), "check": "urdf_has_a_flange"}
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
        default=None, metadata={**_custom("capsules"), "check": "urdf_has_capsules"}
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


def _default_speeds() -> dict[str, float]:
    # ISO 13855: 2.0 m/s for hand/arm approach, 1.6 m/s for the body.
    return {
        "head": 1.6,
        "torso": 1.6,
        "upper_arm": 2.0,
        "forearm": 2.0,
        "thigh": 1.6,
        "shank": 1.6,
    }


def _default_radii() -> dict[str, float]:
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
    speed: Mapping[str, float] = field(default_factory=_default_speeds, metadata=_custom("speeds"))
    #: Capsule radius of each body part [m].
    radius: Mapping[str, float] = field(default_factory=_default_radii, metadata=_custom("radii"))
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


# --------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------
def default_config_path() -> Path:
    """The packaged default cell (``smartdevice/data/default_cell.yaml``)."""
    return Path(str(resources.files("smartdevice").joinpath("data/default_cell.yaml")))


def load_config(path: str | os.PathLike[str] | None = None) -> CellConfig:
    """Read and validate a cell file (``None`` = the packaged default cell).

    Raises ``ConfigError`` naming the file, the dotted key and the reason.
    """
    file = Path(path) if path is not None else default_config_path()
    try:
        raw = file.read_bytes()
    except OSError as error:
        raise ConfigError(str(file), "(file)", f"cannot read: {error.strerror}") from None
    try:
        data = parse_yaml(raw, str(file))
    except YamlError as error:
        raise ConfigError(str(file), error.key, error.reason) from None
    return config_from_dict(data if data is not None else {}, str(file), file.parent)


def config_from_dict(
    data: Any, file: str = "<dict>", base_dir: str | os.PathLike[str] | None = None
) -> CellConfig:
    """Validate a parsed cell file; relative paths are resolved against ``base_dir``."""
    reader = _Reader(file, Path(base_dir) if base_dir is not None else Path.cwd())
    top = reader.mapping(data, "")
    sections: dict[str, Callable[[Mapping[str, Any]], Any]] = {
        "arm": reader.arm,
        "timing": reader.timing,
        "human": reader.human,
        "constraints": reader.constraints,
        "dodge": reader.dodge,
        "sensor": reader.sensor,
        "network": reader.network,
    }
    reader.no_unknown(top, "", sections)
    built = {
        name: build(reader.mapping(top.get(name, {}), name)) for name, build in sections.items()
    }
    config = CellConfig(**built, source=file)
    reader.cross_checks(config)
    return config


class _Reader:
    """Typed accessors that raise ``ConfigError`` naming the file and dotted key."""

    def __init__(self, file: str, base_dir: Path) -> None:
        self.file = file
        self.base_dir = base_dir

    def fail(self, key: str, reason: str) -> ConfigError:
        return ConfigError(self.file, key or "(top level)", reason)

    # -- primitives ---------------------------------------------------------------
    def mapping(self, value: Any, key: str) -> Mapping[str, Any]:
        if value is None:
            return {}
        if not isinstance(value, Mapping):
            raise self.fail(key, f"expected a mapping, got {shown(value)}")
        return value

    def no_unknown(self, section: Mapping[str, Any], key: str, known: Any) -> None:
        for name in section:
            if name not in known:
                where = f"{key}.{name}" if key else str(name)
                raise self.fail(where, f"unknown key (known: {', '.join(sorted(known))})")

    def number(
        self,
        value: Any,
        key: str,
        low: float = -math.inf,
        high: float = math.inf,
        low_open: bool = False,
    ) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(key, f"expected a number, got {shown(value)}")
        try:
            number = float(value)
        except OverflowError:  # an int beyond any float (about 1.8e308)
            raise self.fail(
                key, f"an integer of {len(str(abs(value)))} digits is beyond the float range"
            ) from None
        if not math.isfinite(number):
            raise self.fail(key, f"expected a finite number, got {shown(value)}")
        if number < low or (low_open and number <= low) or number > high:
            bracket = "(" if low_open else "["
            raise self.fail(key, f"{number} is outside {bracket}{low}, {high}]")
        return number

    def integer(self, value: Any, key: str, low: int, high: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"expected an integer, got {shown(value)}")
        if not low <= value <= high:
            raise self.fail(key, f"{value} is outside [{low}, {high}]")
        return value

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(key, f"expected true or false, got {shown(value)}")
        return value

    def string(self, value: Any, key: str, choices: tuple[str, ...] | None = None) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"expected a non-empty string, got {shown(value)}")
        if choices is not None and value not in choices:
            raise self.fail(key, f"{shown(value)} is not one of {', '.join(choices)}")
        return value

    def vector(self, value: Any, key: str, length: int | None, limit: float = MAX_LENGTH):
        if not isinstance(value, list | tuple):
            raise self.fail(key, f"expected a list of numbers, got {shown(value)}")
        if length is not None and len(value) != length:
            raise self.fail(key, f"expected {length} numbers, got {len(value)}")
        return tuple(self.number(v, f"{key}[{i}]", -limit, limit) for i, v in enumerate(value))

    def path(self, value: Any, key: str) -> str:
        text = self.string(value, key)
        resolved = Path(text) if Path(text).is_absolute() else self.base_dir / text
        return str(resolved.resolve())

    # -- sections -----------------------------------------------------------------
    def _fields(self, cls: type) -> set[str]:
        return {f.name for f in fields(cls)}

    def section(self, cls: type, raw: Mapping[str, Any], key: str) -> Any:
        """``cls`` from the mapping ``raw`` at ``key``, each field read as its metadata
        says; a key left out takes the field's default (valid by construction). A field's
        ``check`` (a method's name) runs right after it, given the values so far and
        ``raw``."""
        self.no_unknown(raw, key, self._fields(cls))
        values: dict[str, Any] = {}
        for f in fields(cls):
            where = f"{key}.{f.name}"
            if f.name in raw:
                values[f.name] = self.read_field(f, raw[f.name], where)
            else:
                values[f.name] = f.default_factory() if f.default is MISSING else f.default
            if "check" in f.metadata:
                getattr(self, f.metadata["check"])(values, raw, where)
        return cls(**values)

    def read_field(self, f: Field, value: Any, key: str) -> Any:
        """The value of the schema field ``f`` at ``key``."""
        spec = f.metadata
        read = spec["read"]
        if read == "number":
            if value is None and spec["optional"]:
                return None
            return self.number(value, key, spec["low"], spec["high"], low_open=spec["low_open"])
        if read == "integer":
            return self.integer(value, key, spec["low"], spec["high"])
        if read == "vector":
            if value is None and spec["optional"]:
                return None
            return self.vector(value, key, spec["length"], spec["limit"])
        if read == "boolean":
            return self.boolean(value, key)
        if read == "choice":
            text = self.string(value, key, spec["choices"])
            return text if spec["as_type"] is None else spec["as_type"](text)
        return getattr(self, read)(value, key)

    def arm(self, raw: Mapping[str, Any]) -> ArmConfig:
        arm = self.section(ArmConfig, raw, "arm")
        if arm.q_min is not None and arm.q_max is not None:
            if len(arm.q_min) != len(arm.q_max):
                raise self.fail("arm.q_max", "q_min and q_max have different lengths")
            for i, (lo, hi) in enumerate(zip(arm.q_min, arm.q_max, strict=True)):
                if not lo < hi:
                    raise self.fail(f"arm.q_max[{i}]", f"{hi} rad is not above q_min {lo} rad")
        return arm

    def optional_string(self, value: Any, key: str) -> str | None:
        return self.string(value, key) if value is not None else None

    def urdf_has_a_file(self, values: dict[str, Any], raw: Mapping[str, Any], key: str) -> None:
        if values["model"] == "urdf" and values["urdf"] is None:
            raise self.fail(key, "model 'urdf' needs the URDF file's path")

    def urdf_has_a_flange(self, values: dict[str, Any], raw: Mapping[str, Any], key: str) -> None:
        if values["model"] == "urdf" and values["flange_frame"] is None:
            raise self.fail(key, "model 'urdf' needs the flange frame's name")

    def link_radii_not_negative(
        self, values: dict[str, Any], raw: Mapping[str, Any], key: str
    ) -> None:
        for i, r in enumerate(values["link_radii"] or ()):
            if r < 0:
                raise self.fail(f"{key}[{i}]", f"{r} m is negative")

    def capsules(self, value: Any, key: str) -> tuple[CapsuleSpec, ...] | None:
        if value is None:
            return None
        if not isinstance(value, list) or not value:
            raise self.fail(key, "expected a non-empty list of capsules")
        return tuple(self._capsule(c, f"{key}[{i}]") for i, c in enumerate(value))

    def urdf_has_capsules(self, values: dict[str, Any], raw: Mapping[str, Any], key: str) -> None:
        if values["model"] == "urdf" and values["capsules"] is None:
            raise self.fail(key, "model 'urdf' needs its link capsules")

    def tool_replaces_tool_radius(
        self, values: dict[str, Any], raw: Mapping[str, Any], key: str
    ) -> None:
        if values["tool"] is not None and "tool_radius" in raw:
            raise self.fail(
                "arm.tool_radius",
                "is the radius of the flange -> TCP capsule, which arm.tool replaces: "
                "give each arm.tool capsule its radius and delete tool_radius",
            )

    def joint_speeds_positive(
        self, values: dict[str, Any], raw: Mapping[str, Any], key: str
    ) -> None:
        for i, v in enumerate(values["qd_max"] or ()):
            if v <= 0:
                raise self.fail(f"{key}[{i}]", f"{v} rad/s is not positive")

    def _capsule(self, raw: Any, key: str) -> CapsuleSpec:
        raw = self.mapping(raw, key)
        self.no_unknown(raw, key, ("frame", "a", "b", "radius"))
        for name in ("frame", "a", "b", "radius"):
            if name not in raw:
                raise self.fail(f"{key}.{name}", "missing")
        return CapsuleSpec(
            frame=self.string(raw["frame"], f"{key}.frame"),
            a=self.vector(raw["a"], f"{key}.a", 3),
            b=self.vector(raw["b"], f"{key}.b", 3),
            radius=self.number(raw["radius"], f"{key}.radius", 0.0, 1.0),
        )

    def tool(self, raw: Any, where: str) -> tuple[ToolCapsuleSpec, ...] | None:
        if raw is None:
            return None
        if not isinstance(raw, list) or not raw:
            raise self.fail(
                where,
                "expected a non-empty list of capsules {name, from, to, radius}, got "
                f"{shown(raw)} (leave the key out for one capsule from the flange to the TCP)",
            )
        if len(raw) > MAX_TOOL_CAPSULES:
            raise self.fail(
                where,
                f"{len(raw)} capsules, at most {MAX_TOOL_CAPSULES}: each one adds rows to "
                "every cycle; draw fewer, larger capsules around the tool and its part",
            )
        specs: list[ToolCapsuleSpec] = []
        for i, item in enumerate(raw):
            key = f"{where}[{i}]"
            item = self.mapping(item, key)
            self.no_unknown(item, key, ("name", "from", "to", "radius", "walls"))
            for name in ("name", "from", "to", "radius"):
                if name not in item:
                    raise self.fail(f"{key}.{name}", "missing")
            name = self.string(item["name"], f"{key}.name")
            if len(name) > MAX_TOOL_NAME or not name.isprintable() or name != name.strip():
                raise self.fail(
                    f"{key}.name",
                    f"{shown(name)}: expected at most {MAX_TOOL_NAME} printable characters "
                    "without leading or trailing spaces (diagnostics quote it on one line)",
                )
            for j, other in enumerate(specs):
                if other.name == name:
                    raise self.fail(f"{key}.name", f"{shown(name)} is already {where}[{j}]'s name")
            ends = []
            for end in ("from", "to"):
                # No per-coordinate bound: the reach check below says why it fails.
                point = self.vector(item[end], f"{key}.{end}", 3, math.inf)
                reach = math.hypot(*point)
                if reach > MAX_TOOL_REACH:
                    raise self.fail(
                        f"{key}.{end}",
                        f"{reach:g} m from the flange, more than {MAX_TOOL_REACH} m (beyond any "
                        "UR's reach): coordinates are in metres in the flange frame",
                    )
                ends.append(point)
            radius = self.number(item["radius"], f"{key}.radius")
            if not 0.0 < radius <= MAX_TOOL_RADIUS:
                reason = (
                    "a capsule of radius 0 is only its axis: give the half-width of the tool "
                    "or part, at its largest"
                    if radius <= 0.0
                    else f"more than {MAX_TOOL_RADIUS} m: radii are in metres"
                )
                raise self.fail(f"{key}.radius", f"{radius:g} m: {reason}")
            walls = self.boolean(item.get("walls", True), f"{key}.walls")
            specs.append(ToolCapsuleSpec(name, ends[0], ends[1], radius, walls))
        return tuple(specs)

    def timing(self, raw: Mapping[str, Any]) -> TimingConfig:
        return self.section(TimingConfig, raw, "timing")

    def braking_below_delta_t(
        self, values: dict[str, Any], raw: Mapping[str, Any], key: str
    ) -> None:
        braking, delta_t = values["braking_time"], values["delta_t"]
        if not braking < delta_t:
            raise self.fail(
                key, f"{braking} s must be below timing.delta_t {delta_t} s (dT~ = dT - Tb > 0)"
            )

    def _per_part(self, raw: Any, key: str, default: dict[str, float], low: float, high: float):
        table = dict(default)
        raw = self.mapping(raw, key)
        self.no_unknown(raw, key, BODY_PARTS)
        for name, value in raw.items():
            table[name] = self.number(value, f"{key}.{name}", low, high)
        return table

    def human(self, raw: Mapping[str, Any]) -> HumanConfig:
        return self.section(HumanConfig, raw, "human")

    def speeds(self, value: Any, key: str) -> dict[str, float]:
        return self._per_part(value, key, _default_speeds(), 0.0, 10.0)

    def radii(self, value: Any, key: str) -> dict[str, float]:
        return self._per_part(value, key, _default_radii(), 0.0, 1.0)

    def tracked(self, value: Any, key: str) -> TrackedConfig:
        return self.section(TrackedConfig, self.mapping(value, key), key)

    def reach(self, value: Any, key: str) -> ReachConfig:
        reach = self.section(ReachConfig, self.mapping(value, key), key)
        if reach.upper_arm_length > reach.arm_length:
            raise self.fail(
                "human.reach.upper_arm_length",
                f"{reach.upper_arm_length} m is longer than human.reach.arm_length "
                f"{reach.arm_length} m",
            )
        return reach

    def constraints(self, raw: Mapping[str, Any]) -> ConstraintsConfig:
        return self.section(ConstraintsConfig, raw, "constraints")

    def walls(self, value: Any, key: str) -> tuple[WallSpec, ...]:
        items = value if value is not None else []
        if not isinstance(items, list):
            raise self.fail(key, "expected a list of walls")
        return tuple(self._wall(w, f"{key}[{i}]", i) for i, w in enumerate(items))

    def _wall(self, raw: Any, key: str, index: int) -> WallSpec:
        raw = self.mapping(raw, key)
        self.no_unknown(raw, key, ("normal", "offset", "name"))
        if "normal" not in raw or "offset" not in raw:
            raise self.fail(key, "a wall needs 'normal' and 'offset'")
        normal = self.vector(raw["normal"], f"{key}.normal", 3)
        length = math.sqrt(sum(c * c for c in normal))
        if length < 1e-9:
            raise self.fail(f"{key}.normal", f"{list(normal)} has no direction")
        unit = tuple(c / length for c in normal)
        offset = self.number(raw["offset"], f"{key}.offset", -MAX_LENGTH, MAX_LENGTH)
        name = self.string(raw.get("name", f"wall {index}"), f"{key}.name")
        # The offset scales with the normal so that a non-unit normal keeps its plane.
        return WallSpec(unit, offset / length, name)

    def dodge(self, raw: Mapping[str, Any]) -> DodgeConfig:
        return self.section(DodgeConfig, raw, "dodge")

    def sensor(self, raw: Mapping[str, Any]) -> SensorConfig:
        return self.section(SensorConfig, raw, "sensor")

    def optional_path(self, value: Any, key: str) -> str | None:
        return self.path(value, key) if value is not None else None

    def playback_has_a_file(self, values: dict[str, Any], raw: Mapping[str, Any], key: str) -> None:
        if values["source"] is SensorSource.PLAYBACK and values["playback_file"] is None:
            raise self.fail(key, "source 'playback' needs a file")

    def host(self, value: Any, key: str) -> str:
        host = self.string(value, key)
        try:
            ipaddress.ip_address(host)
        except ValueError:
            if host != "localhost":
                raise self.fail(
                    key, f"{shown(host)} is not an IP address (or 'localhost')"
                ) from None
        return host

    def allowlist(self, value: Any, key: str) -> tuple[str, ...]:
        if not isinstance(value, list):
            raise self.fail(key, "expected a list of addresses or networks")
        allowlist = []
        for i, entry in enumerate(value):
            text = self.string(entry, f"{key}[{i}]")
            try:
                ipaddress.ip_network(text, strict=False)
            except ValueError:
                raise self.fail(
                    f"{key}[{i}]", f"{shown(text)} is not an address or CIDR network"
                ) from None
            allowlist.append(text)
        return tuple(allowlist)

    def network(self, raw: Mapping[str, Any]) -> NetworkConfig:
        return self.section(NetworkConfig, raw, "network")

    def cross_checks(self, config: CellConfig) -> None:
        arm = config.arm
        if arm.link_radii is not None and arm.capsules is not None:
            raise self.fail("arm.link_radii", "give either link_radii or capsules, not both")
        if config.human.legs and (
            config.human.radius["thigh"] <= 0 or config.human.radius["shank"] <= 0
        ):
            raise self.fail("human.radius", "legs are on but a leg radius is 0")
