"""Arm link capsules per model: the contact geometry PFL checks against the operator.

Nine capsules follow the housings (see ``tools.sim.models`` for the offsets and radii):
base column, shoulder housing, upper arm, elbow housing, forearm, wrist 1, wrist 2, wrist
3 and the tool (gripper plus held part) from the flange along the tool axis. Each end point
is ``origin_i + offset * z_i`` of a DH frame ``i``, so one FK pass gives all of them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tools.sim.errors import SimError
from tools.sim.models import URModel

#: Capsule names, in the order of the arrays below.
CAPSULE_NAMES: tuple[str, ...] = (
    "base",
    "shoulder",
    "upper_arm",
    "elbow",
    "forearm",
    "wrist_1",
    "wrist_2",
    "wrist_3",
    "tool",
)


@dataclass(frozen=True, slots=True)
class ToolGeometry:
    """The tool as one capsule from the flange along its z axis.

    length: float  # [m] flange to the far end of the gripper (and the held part)
    radius: float  # [m]

    The default is a two-finger gripper holding a bottle: 0.20 m long (fingers to about
    0.15 m, the bottle neck below them), 0.045 m radius (a 0.07 m bottle plus clearance).
    """

    length: float = 0.20
    radius: float = 0.045

    def __post_init__(self) -> None:
        if not (0.0 <= self.length <= 1.0):
            raise SimError(f"tool.length: {self.length} m is outside [0, 1] m")
        if not (0.0 <= self.radius <= 0.3):
            raise SimError(f"tool.radius: {self.radius} m is outside [0, 0.3] m")


class CapsuleLayout:
    """Index tables that turn DH frame origins and axes into capsule end points."""

    def __init__(self, model: URModel, tool: ToolGeometry) -> None:
        so, eo = model.shoulder_offset, model.elbow_offset
        fo = so - eo
        # (frame, offset along its z) of each end point.
        starts = [(0, 0.0), (1, 0.0), (1, so), (2, so), (2, fo), (3, fo), (4, 0.0), (5, 0.0),
                  (6, 0.0)]  # fmt: skip
        ends = [(0, model.d1), (1, so), (2, so), (2, fo), (3, fo), (4, 0.0), (5, 0.0),
                (6, 0.0), (6, tool.length)]  # fmt: skip
        self._link_lengths = [math.hypot(a, d) for a, d in zip(model.dh_a, model.dh_d, strict=True)]
        self._end_points = tuple(starts + ends)
        # One matrix maps the stacked [origins; axes] (14x3) to [starts; ends] (18x3).
        self._select = np.zeros((2 * len(starts), 14))
        for row, (frame, offset) in enumerate(starts + ends):
            self._select[row, frame] = 1.0
            self._select[row, 7 + frame] = offset
        self._count = len(starts)
        self.radii = np.array(
            [
                model.radius_base,
                model.radius_base,
                model.radius_upper_arm,
                model.radius_upper_arm,
                model.radius_forearm,
                model.radius_wrist,
                model.radius_wrist,
                model.radius_wrist,
                tool.radius,
            ]
        )

    def lever_arms(self) -> list[float]:
        """Per joint, a bound on how far any capsule end is from that joint's axis [m].

        Joint ``i`` (1-based) turns DH frames ``i..6`` about the z axis of frame ``i-1``;
        an end ``origin_j + offset z_j`` on frame ``j >= i`` lies within the sum of the
        DH link lengths ``hypot(a_k, d_k)``, ``k = i..j``, plus ``|offset|`` of that
        axis's origin. Hence a joint move ``dq`` (any path between the two joint
        vectors) moves every capsule end by at most ``sum_i lever_i |dq_i|`` [m].
        """
        levers = []
        for joint in range(1, 7):
            reach = 0.0
            for frame, offset in self._end_points:
                if frame >= joint:
                    links = sum(self._link_lengths[joint - 1 : frame])
                    reach = max(reach, links + abs(offset))
            levers.append(reach)
        return levers

    def segments(self, origins: np.ndarray, axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points (9x3 each) [m] from DH frame origins and z axes (7x3)."""
        return self.segments_from(np.vstack((origins, axes)))

    def segments_from(self, frame_points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Start and end points (9x3 each) [m] from stacked origins and axes (14x3)."""
        points = self._select @ frame_points
        return points[: self._count], points[self._count :]
