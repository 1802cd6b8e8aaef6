"""The constraint rows ``dT A qd <= b`` of one cycle (``docs/method.md`` 2, paper eq. 2-4).

Human rows are kept structured rather than materialised: for a link end point ``r`` with
Jacobian ``J`` and a vertex ``p`` of a part's polytope, the row
``(p - r)^T J = [p 1] G`` with ``G = [J; -r^T J]`` (4 x n), so every human row of one end
point is ``Ph @ G`` (``Ph`` the homogeneous vertices) and all of them share the right
hand side ``d^2`` of their (link, part) pair. Two reductions, both exact:

- End points fixed in space (on the base axis) have ``J = 0``: their rows are
  identically ``0 <= d^2`` and are dropped.
- Consecutive links meet at points on a joint axis; such a point has the same position
  and Jacobian on both bodies, so its two sets of rows differ only in ``d^2``: they are
  kept once, with the smaller ``d^2`` (the other set is implied).

The other rows are dense (``A_dense``, ``b_dense``): joint position limits, joint speed
limits, virtual walls (per moving link end point, clearance reduced by the link radius;
not for a tool capsule configured with ``walls: false``, a part set down on the table),
the reach sphere. Every right-hand side is clamped at 0: overlap or a violated limit
never gives a negative ``b``, only a ban on moving further in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smartdevice.arm import ArmModel, Kinematics
from smartdevice.config import ConstraintsConfig
from smartdevice.geometry import pairwise_segment_distance
from smartdevice.human import Occupancy

#: Subtracted from every link-part distance [m]: the closed-form segment distance can
#: overestimate by up to about 6e-8 m for nearly parallel segments (rounding in its
#: determinant); the rows must never see a distance larger than the true one.
DISTANCE_MARGIN = 1e-7

#: Two end points closer than this (and with Jacobians this close) are one [m].
SAME_POINT = 1e-9

@dataclass(frozen=True, slots=True)
class Rows:
    """One cycle's rows; the human block structured, the rest dense (see module doc)."""

    delta_t: float  # dT [s]
    #: Per moving link end point ``e``: ``G_e = [J_e; -r_e^T J_e]``, stored row-major
    #: as ``g[i, e] = row i of G_e`` (4, E, n) so that ``g.reshape(4 E, n) @ W`` is
    #: one plain product.
    g: np.ndarray
    #: Capsules whose end points coincide in each row point (E tuples of indices).
    point_capsules: tuple[tuple[int, ...], ...]
    #: Homogeneous polytope vertices ``[p, 1]`` of every part (P, V, 4) [m].
    vertices_h: np.ndarray
    #: ``d_ik = max(0, dist(link axis, part capsule) - radii)`` (P, L) [m].
    clearance: np.ndarray
    #: Right-hand sides of the human rows: per (part, point) the smallest ``d^2`` of the
    #: capsules meeting at the point (P, E) [m^2].
    b_human: np.ndarray
    a_dense: np.ndarray  # (M, n)
    b_dense: np.ndarray  # (M,)
    #: ``b_human`` flattened, then ``b_dense`` (P E + M,): one ratio test for all rows
    #: (``build`` makes the two views of it).
    b_stacked: np.ndarray
    #: Kind of each dense row, a ``solver.BindingKind`` value, stacked in the order
    #: joint_upper, joint_lower, speed_upper, speed_lower, wall, reach.
    dense_kinds: tuple[str, ...]
    #: Words for each dense row ("joint 3 upper limit", "wall table, forearm b").
    dense_labels: tuple[str, ...]

    def materialise(self) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """All rows as ``(A, b, kinds)`` with ``dT A qd <= b``; human rows first, ordered
        (part, end point, vertex). For checks and diagnostics, not the cycle's hot path.
        """
        p, v, _ = self.vertices_h.shape
        _, e, n = self.g.shape
        a_human = np.einsum("kvi,ien->kevn", self.vertices_h, self.g).reshape(p * e * v, n)
        b_human = np.repeat(self.b_human.reshape(p * e), v)
        a = np.vstack([a_human, self.a_dense])
        b = np.concatenate([b_human, self.b_dense])
        kinds = ["human"] * (p * e * v) + list(self.dense_kinds)
        return a, b, kinds


class RowBuilder:
    """Builds ``Rows`` for one arm and cell; constant parts are prepared once."""

    def __init__(self, arm: ArmModel, constraints: ConstraintsConfig, delta_t: float) -> None:
        self.arm = arm
        self.delta_t = delta_t
        n = arm.nq
        ncap = len(arm.capsules)
        moving = np.flatnonzero(~arm.static_points)
        self.moving_points = moving
        self._group_points(arm, moving)
        self.capsule_radius = arm.radii.copy()
        names = [c.name for c in arm.capsules]
        # Walls: one row per wall and moving end point of a capsule kept off walls.
        keeps_off = np.array([c.walls for c in arm.capsules], dtype=bool)
        self.wall_points = moving[keeps_off[moving // 2]]
        self.point_radius = np.repeat(arm.radii, 2)[self.wall_points]
        self.wall_normals = np.array([w.normal for w in constraints.walls], dtype=float).reshape(
            -1, 3
        )
        self.wall_offsets = np.array([w.offset for w in constraints.walls], dtype=float)
        self.reach_radius = constraints.reach_radius
        labels: list[str] = []
        kinds: list[str] = []
        for i in range(n):
            kinds.append("joint_upper")
            labels.append(f"joint {i + 1} upper limit")
        for i in range(n):
            kinds.append("joint_lower")
            labels.append(f"joint {i + 1} lower limit")
        for i in range(n):
            kinds.append("speed_upper")
            labels.append(f"joint {i + 1} speed limit (+)")
        for i in range(n):
            kinds.append("speed_lower")
            labels.append(f"joint {i + 1} speed limit (-)")
        for wall in constraints.walls:
            for point in self.wall_points:
                end = "a" if point % 2 == 0 else "b"
                kinds.append("wall")
                labels.append(
                    f"wall {wall.name} vs link {point // 2 + 1} ({names[point // 2]}) end {end}"
                )
        if self.reach_radius is not None:
            kinds.append("reach")
            labels.append(f"reach sphere ({self.reach_radius:.3f} m)")
        self.dense_kinds = tuple(kinds)
        self.dense_labels = tuple(labels)
        eye = np.eye(n)
        self._limits_a = np.vstack([eye, -eye, eye, -eye])
        self._speed_b = np.concatenate([arm.qd_max, arm.qd_max]) * delta_t
        self._n = n
        self._ncap = ncap
        self.reach_centre = arm.reach_centre.copy()
        self._dense_rows = len(kinds)
        # The constant rows (joint and speed limits) filled in once; copied per cycle.
        self._a_dense_template = np.zeros((self._dense_rows, n))
        self._a_dense_template[0 : 4 * n] = self._limits_a
        self._b_dense_template = np.zeros(self._dense_rows)
        self._b_dense_template[2 * n : 4 * n] = self._speed_b
        # Wall clearance of each end point is v^T r - (offset + link radius).
        self._wall_gap_offset = self.wall_offsets[:, None] + self.point_radius[None, :]

    def _group_points(self, arm: ArmModel, moving: np.ndarray) -> None:
        # Points that coincide in position and Jacobian at random poses are one point.
        rng = np.random.default_rng(1)
        samples = [arm.kinematics(rng.uniform(-np.pi, np.pi, arm.nq)) for _ in range(3)]
        groups: list[list[int]] = []
        for point in moving.tolist():
            for group in groups:
                first = group[0]
                if all(
                    np.allclose(k.points[point], k.points[first], rtol=0, atol=SAME_POINT)
                    and np.allclose(k.jacobians[point], k.jacobians[first], rtol=0, atol=SAME_POINT)
                    for k in samples
                ):
                    group.append(point)
                    break
            else:
                groups.append([point])
        self.row_points = np.array([g[0] for g in groups])
        self.point_capsules = tuple(tuple(p // 2 for p in g) for g in groups)
        # The capsules of each row point, padded with its first one: (E, widest group).
        # Groups are 1 or 2 capsules on a serial arm (two links meet at a joint axis).
        widest = max((len(g) for g in groups), default=1)
        self._point_capsule_columns = np.array(
            [[p // 2 for p in g] + [g[0] // 2] * (widest - len(g)) for g in groups], dtype=np.intp
        ).reshape(-1, widest)

    def build(self, q: np.ndarray, kin: Kinematics, occupancy: Occupancy) -> Rows:
        """Rows at joint position ``q`` [rad] with kinematics ``kin`` and ``occupancy``."""
        arm = self.arm
        n = self._n
        g = kin.blocks[:, self.row_points]  # (4, E, n) one point per group, for the humans
        # Human block: clearance of every (part, link) pair, shared by both link ends.
        if occupancy.count:
            distance = pairwise_segment_distance(
                occupancy.a, occupancy.b, kin.points[0::2], kin.points[1::2]
            )
            distance -= occupancy.radius[:, None] + DISTANCE_MARGIN
            distance -= self.capsule_radius
            clearance = np.maximum(distance, 0.0)
            # Functions used elsewhere in the cycle rather than a reduceat of its own:
            # each distinct numpy function costs ~10 us on the first call after an idle.
            columns = self._point_capsule_columns
            d_point = clearance[:, columns[:, 0]]
            for k in range(1, columns.shape[1]):
                np.minimum(d_point, clearance[:, columns[:, k]], out=d_point)
        else:
            clearance = np.empty((0, self._ncap))
            d_point = np.empty((0, self.row_points.size))
        human_rows = d_point.size
        b_stacked = np.empty(human_rows + self._dense_rows)
        b_human = b_stacked[0:human_rows].reshape(d_point.shape)
        np.multiply(d_point, d_point, out=b_human)
        # Dense block, in the order of dense_kinds.
        a_dense = self._a_dense_template.copy()
        b_dense = b_stacked[human_rows:]
        b_dense[:] = self._b_dense_template
        np.subtract(arm.q_max, q, out=b_dense[0:n])
        np.subtract(q, arm.q_min, out=b_dense[n : 2 * n])
        row = 4 * n
        walls = self.wall_normals.shape[0]
        if walls:
            # -dT v^T J qd <= max(0, v^T r - offset - radius), per wall and end point.
            points = self.wall_points
            rows = walls * points.size
            wall_blocks = kin.blocks[:, points]  # (4, M, n) every end point kept off walls
            np.negative(
                (self.wall_normals @ wall_blocks[0:3].reshape(3, -1)).reshape(rows, n),
                out=a_dense[row : row + rows],
            )
            gap = self.wall_normals @ kin.points[points].T
            gap -= self._wall_gap_offset
            b_dense[row : row + rows] = gap.reshape(rows)
            row += rows
        if self.reach_radius is not None:
            radial = kin.tcp_position - self.reach_centre
            a_dense[row] = 2.0 * (radial @ kin.tcp_jacobian[0:3])
            rx, ry, rz = radial.tolist()
            b_dense[row] = self.reach_radius**2 - (rx * rx + ry * ry + rz * rz)
        np.maximum(b_dense, 0.0, out=b_dense)
        return Rows(
            delta_t=self.delta_t,
            g=g,
            point_capsules=self.point_capsules,
            vertices_h=occupancy.vertices_h,
            clearance=clearance,
            b_human=b_human,
            a_dense=a_dense,
            b_dense=b_dense,
            b_stacked=b_stacked,
            dense_kinds=self.dense_kinds,
            dense_labels=self.dense_labels,
        )
