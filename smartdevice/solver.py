"""Closed-form speed scaling ``delta`` (DESIGN 2.3) and dodge waypoints (DESIGN 2.4).

Both are ratio tests on the rows ``dT A qd <= b``: along a joint velocity direction
``w`` the largest admissible factor is ``min over c_j > eps of b_j / c_j`` with
``c_j = dT a_j^T w``. Every human row of one (part, end point) block shares its ``b``,
so the block's ratio is ``b / max_v c_v``: only the per-block maxima are needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from smartdevice.constraints import Rows

try:
    # numpy's own LAPACK gufuncs without the public wrappers' per-call checks (a
    # third of the cost on 6x6 systems); the public functions are the fallback.
    from numpy.linalg import _umath_linalg

    def symmetric_eigenvectors(matrix: np.ndarray) -> np.ndarray:
        """Eigenvectors (columns, ascending eigenvalues) of a symmetric matrix."""
        return _umath_linalg.eigh_lo(matrix, signature="d->dd")[1]

    def solve(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``matrix^-1 rhs`` for a non-singular square ``matrix``."""
        return _umath_linalg.solve1(matrix, rhs, signature="dd->d")

except (ImportError, AttributeError):  # pragma: no cover - other numpy versions

    def symmetric_eigenvectors(matrix: np.ndarray) -> np.ndarray:
        """Eigenvectors (columns, ascending eigenvalues) of a symmetric matrix."""
        return np.linalg.eigh(matrix)[1]

    def solve(matrix: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """``matrix^-1 rhs`` for a non-singular square ``matrix``."""
        return np.linalg.solve(matrix, rhs)


#: A row whose ``c_j`` is at or below this does not limit motion [m^2, m, rad]
#: (moving away, tangential, or slower than anything that matters in dT).
RATIO_EPS = 1e-12

#: Damping of the pseudo-inverse for the nominal joint velocity [-]: bounds qd near a
#: singular pose (the speed limit rows then scale it down).
PINV_DAMPING = 1e-3

_DAMPING_MATRIX = PINV_DAMPING**2 * np.eye(6)

#: A TCP closer than this to its target has reached it [m].
TARGET_TOLERANCE = 1e-4

#: A candidate displacement shorter than this is no dodge [m].
MIN_DODGE_DISPLACEMENT = 1e-6


def closed_form_scaling(c: np.ndarray, b: np.ndarray) -> tuple[float, int]:
    """``max delta in [0, 1]`` s.t. ``c delta <= b``; returns ``(delta, binding row)``.

    ``c_j = dT a_j^T qd_nom``. A row with ``b_j < 0`` and ``c_j >= 0`` forces
    ``delta = 0``; the binding row is -1 when ``delta = 1`` is not limited by any row.
    """
    c = np.asarray(c, dtype=float)
    b = np.asarray(b, dtype=float)
    infeasible = (b < 0.0) & (c >= 0.0)
    if infeasible.any():
        return 0.0, int(np.flatnonzero(infeasible)[0])
    limiting = c > RATIO_EPS
    if not limiting.any():
        return 1.0, -1
    ratio = np.where(limiting, b / np.where(limiting, c, 1.0), np.inf)
    j = int(np.argmin(ratio))
    value = float(ratio[j])
    if value >= 1.0:
        return 1.0, -1
    return max(0.0, value), j


@dataclass(frozen=True, slots=True)
class Binding:
    """The row that limits ``delta``: a human block or a dense row."""

    kind: str  # "human" or a dense row kind
    part: int = -1  # human block: part index
    end: int = -1  # human block: row point index (into Rows.g, Rows.point_capsules)
    dense: int = -1  # dense row index


def max_steps(rows: Rows, directions: np.ndarray) -> np.ndarray:
    """Largest admissible factor along each column ``w`` of ``directions`` (n x D).

    ``max(0, min over c_j > eps of b_j / c_j)`` with ``c_j = dT a_j^T w``, ``inf``
    where no row limits the column. Column 0 = ``qd_nom`` gives ``delta`` (before the
    cap at 1), a unit main direction gives its ``psi_max`` [rad/s].
    """
    d = directions.shape[1]
    human = rows.b_human.size
    # Human block maxima and dense rows in one array: one ratio test for all of them.
    c = np.empty((rows.b_stacked.size, d))
    if human:
        _, e, n = rows.g.shape
        p, v, _ = rows.vertices_h.shape
        gw = (rows.g.reshape(4 * e, n) @ directions).reshape(4, e * d)
        np.maximum.reduce(
            (rows.vertices_h.reshape(p * v, 4) @ gw).reshape(p, v, e * d),
            axis=1,
            out=c[0:human].reshape(p, e * d),
        )
    np.matmul(rows.a_dense, directions, out=c[human:])
    c *= rows.delta_t
    # NaN marks non-limiting entries; fmin skips NaN (cheaper than a masked divide).
    c[c <= RATIO_EPS] = np.nan
    ratio = np.divide(rows.b_stacked[:, None], c, out=c)
    best = np.fmin.reduce(ratio, axis=0, initial=np.inf)
    return np.maximum(best, 0.0, out=best)


def speed_scaling(rows: Rows, qd: np.ndarray) -> tuple[float, Binding | None]:
    """``delta`` for the nominal joint velocity ``qd`` [rad/s] and the limiting row.

    The same ratio test as ``max_steps`` with the argmin kept (for diagnostics).
    """
    dt = rows.delta_t
    best = 1.0
    binding: Binding | None = None
    if rows.b_human.size:
        gq = rows.g @ qd  # (4, E)
        p, v, _ = rows.vertices_h.shape
        c = (rows.vertices_h.reshape(p * v, 4) @ gq).reshape(p, v, -1).max(axis=1) * dt
        limiting = c > RATIO_EPS
        if limiting.any():
            ratio = np.where(limiting, rows.b_human / np.where(limiting, c, 1.0), np.inf)
            flat = int(np.argmin(ratio))
            value = float(ratio.flat[flat])
            if value < best:
                best = value
                part, end = divmod(flat, ratio.shape[1])
                binding = Binding("human", part=part, end=end)
    c_dense = (rows.a_dense @ qd) * dt
    value, j = closed_form_scaling(c_dense, rows.b_dense)
    if j >= 0 and value < best:
        best = value
        binding = Binding(rows.dense_kinds[j], dense=j)
    return max(0.0, best), binding


def gram_matrix(rows: Rows, normalise: bool) -> np.ndarray:
    """``A^T A`` (n x n); with ``normalise`` every row is scaled to unit norm first.

    Unnormalised, the human part is ``sum_e G_e^T (Ph^T Ph) G_e``: independent of the
    vertex count, never materialised.
    """
    _, e, n = rows.g.shape
    dense = rows.a_dense
    if normalise:
        norms = np.sqrt((dense * dense).sum(axis=1))
        dense = dense[norms > 0] / norms[norms > 0, None]
    gram = dense.T @ dense
    if rows.b_human.size:
        p, v, _ = rows.vertices_h.shape
        ph = rows.vertices_h.reshape(p * v, 4)
        if normalise:
            a = (ph @ rows.g.reshape(4, e * n)).reshape(p * v * e, n)
            norms = np.sqrt((a * a).sum(axis=1))
            keep = norms > 0
            a = a[keep] / norms[keep, None]
            gram += a.T @ a
        else:
            s = ph.T @ ph
            # sum_e G_e^T S G_e = sum_ij S_ij R_i^T R_j with R_i = g[i] (E x n).
            g = rows.g.reshape(4 * e, n)
            gram += g.T @ (s @ rows.g.reshape(4, e * n)).reshape(4 * e, n)
    return gram


def main_directions(rows: Rows, normalise: bool) -> np.ndarray:
    """Main directions ``N* = [N, -N]`` (n x 2n): eigenvectors of ``A^T A``, both signs."""
    vectors = symmetric_eigenvectors(gram_matrix(rows, normalise))
    return np.hstack([vectors, -vectors])


def max_speeds(rows: Rows, directions: np.ndarray) -> np.ndarray:
    """``psi_max`` per column of ``directions`` (n x D) [rad/s]: DESIGN 2.4 step 2."""
    return max_steps(rows, directions)


def nominal_velocity(
    tcp_position: np.ndarray,
    tcp_rotation_error: np.ndarray,
    tcp_jacobian: np.ndarray,
    target_position: np.ndarray,
    speed: float,
) -> np.ndarray:
    """Nominal joint velocity of a linear move at ``speed`` [m/s] (rad/s).

    The tool moves along the straight line to the target at ``speed`` and turns
    (``tcp_rotation_error``: target rotation relative to the current one, axis-angle in
    the cell frame [rad]) over the same time, as ``movel`` does; the twist is mapped by
    the damped pseudo-inverse of the 6 x n TCP Jacobian. Zero at the target.
    """
    error = target_position - tcp_position
    ex, ey, ez = error.tolist()
    length = math.sqrt(ex * ex + ey * ey + ez * ez)
    if length < TARGET_TOLERANCE:
        return np.zeros(tcp_jacobian.shape[1])
    twist = np.empty(6)
    twist[0:3] = error * (speed / length)
    twist[3:6] = tcp_rotation_error * (speed / length)
    jjt = tcp_jacobian @ tcp_jacobian.T
    jjt += _DAMPING_MATRIX  # adds 0.0 off the diagonal: the same numbers, fewer calls
    return tcp_jacobian.T @ solve(jjt, twist)


@dataclass(frozen=True, slots=True)
class Dodge:
    """The chosen dodge: mode 0 (none), 1 (one waypoint) or 2 (two waypoints)."""

    mode: int
    waypoints: tuple[np.ndarray, ...]  # positions [m], 0, 1 or 2 of them
    speed: float  # [m/s], capped
    joint_velocity: np.ndarray | None  # psi_max n of the chosen direction [rad/s]
    index: int  # column of the chosen direction in N*, -1 for none
    travel_time: float  # T_i of the choice [s], inf for none


NO_DODGE = Dodge(0, (), 0.0, None, -1, math.inf)


def choose_dodge(
    tcp_position: np.ndarray,
    target_position: np.ndarray,
    tcp_jacobian_position: np.ndarray,
    directions: np.ndarray,
    psi: np.ndarray,
    delta_t_tilde: float,
    max_speed: float,
) -> Dodge:
    """DESIGN 2.4 steps 3-7: prune, saturate, pick the fastest path (trapezoid or not).

    The 2n candidates are scored in plain Python: a dozen 3-vectors cost less that way
    than through numpy calls, most of all with cold caches.
    """
    fx, fy, fz = tcp_position.tolist()
    tx, ty, tz = target_position.tolist()
    ex, ey, ez = tx - fx, ty - fy, tz - fz
    length = math.sqrt(ex * ex + ey * ey + ez * ez)
    if length < TARGET_TOLERANCE:
        return NO_DODGE
    dx_all = (tcp_jacobian_position @ (directions * psi)) * delta_t_tilde  # (3, D) [m]
    best_cost = math.inf
    best = None
    for i, (dx, dy, dz) in enumerate(zip(*dx_all.tolist(), strict=True)):
        norm = math.sqrt(dx * dx + dy * dy + dz * dz)
        if norm <= MIN_DODGE_DISPLACEMENT or ex * dx + ey * dy + ez * dz <= 0.0:
            continue  # no motion, or away from (or across) the target: pruned
        beta = min(1.0, length / norm)
        x1 = (fx + beta * dx, fy + beta * dy, fz + beta * dz)
        alpha = 1.0 - 2.0 * beta * norm / length
        if alpha > 0.0:  # trapezoid: a second waypoint, alpha L further toward the target
            x2 = (x1[0] + alpha * ex, x1[1] + alpha * ey, x1[2] + alpha * ez)
            rest = math.dist((tx, ty, tz), x2) + alpha * length
        else:
            x2 = None
            rest = math.dist((tx, ty, tz), x1)
        cost = delta_t_tilde * (beta + rest / norm)
        if cost < best_cost:
            best_cost = cost
            best = (i, norm, x1, x2)
    if best is None:
        return NO_DODGE
    i, norm, x1, x2 = best
    speed = min(max_speed, norm / delta_t_tilde)
    waypoints = (np.array(x1),) if x2 is None else (np.array(x1), np.array(x2))
    return Dodge(len(waypoints), waypoints, speed, directions[:, i] * psi[i], i, best_cost)
