"""Reading a cell file: YAML text into the schema's dataclasses (``schema.py``).

``load_config(path)`` reads a YAML file (``None`` = the packaged default cell) and
``config_from_dict`` validates parsed data; ``_Reader`` reads each section through its
dataclass's field metadata, and every error names the file, the dotted key and the
reason (``ConfigError``). The file is parsed by ``smartdevice.yamlfile.parse_yaml``.
"""

from __future__ import annotations

import ipaddress
import math
import os
from collections.abc import Callable, Mapping
from dataclasses import MISSING, Field, fields
from importlib import resources
from pathlib import Path
from typing import Any

from smartdevice.config.schema import (
    BODY_PARTS,
    MAX_LENGTH,
    MAX_TOOL_CAPSULES,
    MAX_TOOL_NAME,
    MAX_TOOL_RADIUS,
    MAX_TOOL_REACH,
    ArmConfig,
    CapsuleSpec,
    CellConfig,
    ConstraintsConfig,
    DodgeConfig,
    HumanConfig,
    NetworkConfig,
    ReachConfig,
    SensorConfig,
    SensorSource,
    TimingConfig,
    ToolCapsuleSpec,
    TrackedConfig,
    WallSpec,
    default_radii,
    default_speeds,
)
from smartdevice.errors import ConfigError
from smartdevice.yamlfile import YamlError, parse_yaml, shown

#: What an arm of model ``urdf`` must give, by key (no built-in model to fall back on),
#: as its error says it.
URDF_NEEDS: dict[str, str] = {
    "urdf": "the URDF file's path",
    "flange_frame": "the flange frame's name",
    "capsules": "its link capsules",
}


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

    def needed_by_urdf(self, values: dict[str, Any], raw: Mapping[str, Any], key: str) -> None:
        name = key.rpartition(".")[2]
        if values["model"] == "urdf" and values[name] is None:
            raise self.fail(key, f"model 'urdf' needs {URDF_NEEDS[name]}")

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
        return self._per_part(value, key, default_speeds(), 0.0, 10.0)

    def radii(self, value: Any, key: str) -> dict[str, float]:
        return self._per_part(value, key, default_radii(), 0.0, 1.0)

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
