"""The cell file's schema: every scalar key's errors word for word as main's hand-written
readers gave them (``data/config_errors_main.json``, made with main's code), and every arm
key's errors and values as main's hand-written arm reader gave them
(``data/config_arm_main.json``)."""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path

from smartdevice import config
from smartdevice.config import config_from_dict
from smartdevice.config.reader import _Reader
from smartdevice.errors import ConfigError

#: The scalar keys of each section, as main read them.
KEYS = {
    "timing": ["delta_t", "braking_time", "sensor_latency"],
    "human": ["margin", "hand_length", "polygon_sides", "legs", "prediction"],
    "human.tracked": ["floor_speed", "max_frame_gap"],
    "human.reach": ["arm_length", "upper_arm_length", "body_speed"],
    "constraints": ["reach_radius", "normalise_rows"],
    "dodge": ["enabled", "max_speed", "min_displacement"],
    "sensor": ["source", "stream_host", "stream_port", "stream_allowlist", "playback_file",
               "playback_clock", "stream_clock", "staleness_timeout"],
    "network": ["host", "port", "max_clients", "idle_timeout", "handshake_timeout", "allowlist",
                "prewarm_lead", "busy_poll", "cpu_wakeup_latency"],
}  # fmt: skip

#: Values of every type and at every bound's side.
BAD = [None, True, "x", "", -1, 0, 0.0, 1e9, -1e9, 10**400, float("nan"), float("inf"), [1],
       {"a": 1}, ["10.0.0.0/33"], "10.0.0.1", 70000, 2.5, 0.0001]  # fmt: skip


def _error_of(data: dict) -> str | None:
    try:
        config_from_dict(data, "cell.yaml")
    except ConfigError as error:
        return str(error)
    return None


def test_every_scalar_key_fails_word_for_word_as_before():
    expected = json.loads((Path(__file__).parent / "data" / "config_errors_main.json").read_text())
    got = []
    for section, names in KEYS.items():
        for name in names:
            for bad in BAD:
                data: dict = {}
                node = data
                for part in section.split("."):
                    node = node.setdefault(part, {})
                node[name] = bad
                got.append([f"{section}.{name}", repr(bad), _error_of(data)])
    assert len(got) == len(expected) == 665
    assert [g for g, e in zip(got, expected, strict=True) if g != e] == []


#: A value of each shape an arm key may be given: lists of every length the keys take,
#: at and past each key's bounds, with a bad element, and empty.
ARM_VECTORS = [[], [0], [0, 0, 0], [0.0] * 6, [0.5] * 6, [-0.5] * 6, [1.0] * 6, [2] * 6,
               [150] * 6, [-200] * 6, [0, 0, "x", 0, 0, 0], [0, 0, None, 0, 0, 0], [True] * 6,
               [0, 0, float("nan"), 0, 0, 0], [0.1] * 8, [[0, 0, 0]]]  # fmt: skip

#: Capsules of every shape (``arm.capsules``): a good one, each key missing, unknown or bad.
_CAPSULE = {"frame": "wrist_3_link", "a": [0, 0, 0], "b": [0, 0, 0.1], "radius": 0.05}
ARM_CAPSULES = [
    [_CAPSULE], [_CAPSULE, {**_CAPSULE, "frame": "forearm_link"}], [_CAPSULE, 7],
    *([{k: v for k, v in _CAPSULE.items() if k != name}] for name in _CAPSULE),
    [{**_CAPSULE, "colour": "red"}], [{**_CAPSULE, "frame": ""}], [{**_CAPSULE, "frame": 3}],
    [{**_CAPSULE, "a": [0, 0]}], [{**_CAPSULE, "b": [0, 0, 200]}], [{**_CAPSULE, "b": "up"}],
    [{**_CAPSULE, "radius": -0.1}], [{**_CAPSULE, "radius": 2}], [{**_CAPSULE, "radius": None}],
]  # fmt: skip

#: Tool capsules of every shape (``arm.tool``).
_TOOL = {"name": "gripper", "from": [0, 0, 0], "to": [0, 0, 0.15], "radius": 0.05}
ARM_TOOLS = [
    [_TOOL], [_TOOL, {**_TOOL, "name": "part", "walls": False}], [_TOOL, _TOOL], [_TOOL, 7],
    [{**_TOOL, "name": f"p{i}"} for i in range(8)], [{**_TOOL, "name": f"p{i}"} for i in range(9)],
    *([{k: v for k, v in _TOOL.items() if k != name}] for name in _TOOL),
    [{**_TOOL, "length": 1}], [{**_TOOL, "name": " g"}], [{**_TOOL, "name": "g\n"}],
    [{**_TOOL, "name": "g" * 32}], [{**_TOOL, "name": "g" * 33}], [{**_TOOL, "name": 7}],
    [{**_TOOL, "to": [0, 0, 150]}], [{**_TOOL, "from": [1.5, 0, 0]}],
    [{**_TOOL, "from": [2, 0, 0]}], [{**_TOOL, "from": [0, 0]}],
    [{**_TOOL, "to": [0, 0, float("inf")]}], [{**_TOOL, "to": "x"}],
    [{**_TOOL, "radius": 0}], [{**_TOOL, "radius": -1}], [{**_TOOL, "radius": 1}],
    [{**_TOOL, "radius": 45}], [{**_TOOL, "radius": "wide"}], [{**_TOOL, "walls": "no"}],
    [{**_TOOL, "walls": None}],
]  # fmt: skip

#: One value of each arm key that is an error on its own (for the pairs' precedence).
ARM_BAD = {"model": "ur7", "urdf": 7, "flange_frame": 7, "base": [0], "tcp": [0],
           "tool_radius": 2, "tool": [], "link_radii": [-0.5], "capsules": [],
           "q_min": [200], "q_max": [200], "qd_max": [-1]}  # fmt: skip

#: A URDF arm with every key it needs (each case below changes one or two).
_URDF = {"model": "urdf", "urdf": "arm.urdf", "flange_frame": "tool0", "capsules": [_CAPSULE]}


def _arm_cases() -> list[tuple[str, dict]]:
    """(label, the ``arm`` section) of every arm case, in a fixed order."""
    keys = list(ARM_BAD)
    cases: list[tuple[str, dict]] = [("defaults", {}), ("urdf", dict(_URDF))]
    for name in keys:
        for bad in [*BAD, *ARM_VECTORS, "ur5", "urdf", "tool0", "arm.urdf"]:
            cases.append((f"{name}={bad!r}", {name: bad}))
            cases.append((f"urdf {name}={bad!r}", {**_URDF, name: bad}))
    for name in ("urdf", "flange_frame", "capsules"):
        cases.append((f"urdf without {name}", {k: v for k, v in _URDF.items() if k != name}))
    for capsules in ARM_CAPSULES:
        cases.append((f"capsules={capsules!r}", {"capsules": capsules}))
    for tool in ARM_TOOLS:
        cases.append((f"tool={tool!r}", {"tool": tool}))
        cases.append((f"tool={tool!r} tool_radius", {"tool": tool, "tool_radius": 0.05}))
    for low, high in itertools.product([[0] * 6, [1] * 6, [-1] * 5, [0, 0, 0, 0, 0, 1]], repeat=2):
        cases.append((f"q_min={low} q_max={high}", {"q_min": low, "q_max": high}))
    for first, second in itertools.combinations(keys, 2):
        pair = {first: ARM_BAD[first], second: ARM_BAD[second]}
        cases.append((f"{first} and {second} bad", pair))
        cases.append((f"urdf, {first} and {second} bad", {**_URDF, **pair}))
    cases.append(("link_radii and capsules", {"link_radii": [0.05] * 8, "capsules": [_CAPSULE]}))
    return cases


def _arm_outcome(arm: dict) -> str:
    """The error text of a cell whose ``arm`` section is ``arm``, or its ArmConfig as JSON
    (sorted keys: a field moved within the dataclass reads the same)."""
    try:
        config = config_from_dict({"arm": arm}, "cell.yaml", "/cell")
    except ConfigError as error:
        return f"error: {error}"
    return "ok: " + json.dumps(dataclasses.asdict(config.arm), sort_keys=True)


def test_every_arm_key_fails_and_reads_word_for_word_as_before():
    # data/config_arm_main.json: the same cases through main's hand-written arm reader.
    expected = json.loads((Path(__file__).parent / "data" / "config_arm_main.json").read_text())
    got = [[label, _arm_outcome(arm)] for label, arm in _arm_cases()]
    assert len(got) == len(expected)
    assert [g for g, e in zip(got, expected, strict=True) if g != e] == []


def test_every_reader_and_check_the_schema_names_is_a_method_of_the_reader():
    # The schema names them by string (it does not import the reader): a misspelt name
    # would fail only when a file gives that key.
    cell = config.CellConfig()
    sections = {type(getattr(cell, f.name)) for f in dataclasses.fields(cell) if f.name != "source"}
    sections |= {config.TrackedConfig, config.ReachConfig}  # human.tracked, human.reach
    named = {
        f.metadata[kind]
        for cls in sections
        for f in dataclasses.fields(cls)
        for kind in ("read", "check")
        if kind in f.metadata
    }
    assert {"tool", "needed_by_urdf", "reach", "host"} <= named  # the walk read the sections
    generic = {"number", "integer", "boolean", "choice", "vector"}
    assert sorted(n for n in named - generic if not callable(getattr(_Reader, n, None))) == []
