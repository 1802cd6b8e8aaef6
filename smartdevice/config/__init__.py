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

The dataclasses, their fields' bounds and the limits are in ``schema``; reading a file
through them is ``reader``. Import the names from here: this is their public path.
"""

from __future__ import annotations

from smartdevice.config.reader import config_from_dict, default_config_path, load_config
from smartdevice.config.schema import (
    ARM_MODELS,
    BODY_PARTS,
    GUARANTEES,
    MAX_BUSY_POLL,
    MAX_CPU_WAKEUP_LATENCY,
    MAX_DELTA_T,
    MAX_LENGTH,
    MAX_POLYGON_SIDES,
    MAX_PREWARM_LEAD,
    MAX_TOOL_CAPSULES,
    MAX_TOOL_NAME,
    MAX_TOOL_RADIUS,
    MAX_TOOL_REACH,
    PLAYBACK_CLOCKS,
    PREDICTIONS,
    SENSOR_SOURCES,
    STREAM_CLOCKS,
    ArmConfig,
    CapsuleSpec,
    CellConfig,
    Clock,
    ConstraintsConfig,
    DodgeConfig,
    HumanConfig,
    NetworkConfig,
    Pose,
    ReachConfig,
    SensorConfig,
    SensorSource,
    TimingConfig,
    ToolCapsuleSpec,
    TrackedConfig,
    Vector3,
    WallSpec,
)
from smartdevice.errors import ConfigError
from smartdevice.yamlfile import (
    MAX_YAML_DEPTH,
    MAX_YAML_INTEGER_DIGITS,
    StrictLoader,
    YamlError,
    parse_yaml,
    shown,
)

__all__ = [
    "ARM_MODELS",
    "BODY_PARTS",
    "GUARANTEES",
    "MAX_BUSY_POLL",
    "MAX_CPU_WAKEUP_LATENCY",
    "MAX_DELTA_T",
    "MAX_LENGTH",
    "MAX_POLYGON_SIDES",
    "MAX_PREWARM_LEAD",
    "MAX_TOOL_CAPSULES",
    "MAX_TOOL_NAME",
    "MAX_TOOL_RADIUS",
    "MAX_TOOL_REACH",
    "MAX_YAML_DEPTH",
    "MAX_YAML_INTEGER_DIGITS",
    "PLAYBACK_CLOCKS",
    "PREDICTIONS",
    "SENSOR_SOURCES",
    "STREAM_CLOCKS",
    "ArmConfig",
    "CapsuleSpec",
    "CellConfig",
    "Clock",
    "ConfigError",
    "ConstraintsConfig",
    "DodgeConfig",
    "HumanConfig",
    "NetworkConfig",
    "Pose",
    "ReachConfig",
    "SensorConfig",
    "SensorSource",
    "StrictLoader",
    "TimingConfig",
    "ToolCapsuleSpec",
    "TrackedConfig",
    "Vector3",
    "WallSpec",
    "YamlError",
    "config_from_dict",
    "default_config_path",
    "load_config",
    "parse_yaml",
    "shown",
]
