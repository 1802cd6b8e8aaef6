"""Pose maths in plain Python: axis-angle rotations, homogeneous transforms.

A pose is ``[x, y, z, rx, ry, rz]`` [m, rad]: a position and a rotation vector (axis
times angle). Returned rotation vectors have an angle in [0, pi]. The tests check these
against pinocchio's SE3 (``pin.exp3``, ``pin.log3``).
"""

from __future__ import annotations

import math

Matrix = list[list[float]]

#: Below this angle [rad] the rotation formulas switch to their series expansions.
SMALL_ANGLE = 1e-9


def rotvec_to_matrix(rx: float, ry: float, rz: float) -> Matrix:
    """Rotation matrix of the rotation vector ``(rx, ry, rz)`` [rad] (Rodrigues)."""
    angle = math.sqrt(rx * rx + ry * ry + rz * rz)
    if angle < SMALL_ANGLE:
        return [[1.0, -rz, ry], [rz, 1.0, -rx], [-ry, rx, 1.0]]
    x, y, z = rx / angle, ry / angle, rz / angle
    c = math.cos(angle)
    s = math.sin(angle)
    v = 1.0 - c
    return [
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
        [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
        [z * x * v - y * s, z * y * v + x * s, c + z * z * v],
    ]


def matrix_to_rotvec(m: Matrix) -> list[float]:
    """Rotation vector [rad] of the rotation matrix ``m``, angle in [0, pi]."""
    # w = 2 sin(angle) axis, from the antisymmetric part; cos(angle) from the trace.
    wx = m[2][1] - m[1][2]
    wy = m[0][2] - m[2][0]
    wz = m[1][0] - m[0][1]
    cos_angle = (m[0][0] + m[1][1] + m[2][2] - 1.0) / 2.0
    sin_angle = math.sqrt(wx * wx + wy * wy + wz * wz) / 2.0
    angle = math.atan2(sin_angle, cos_angle)  # precise everywhere, unlike acos
    if angle < SMALL_ANGLE:
        return [wx / 2.0, wy / 2.0, wz / 2.0]
    if angle <= math.pi / 2:
        k = angle / (2.0 * sin_angle)
        return [wx * k, wy * k, wz * k]
    # Large angles: the antisymmetric part shrinks towards pi; take the axis from the
    # symmetric part, (R + R^T) / 2 - cos(angle) I = (1 - cos(angle)) a a^T, and its
    # sign from w (sin(angle) >= 0, so a . w >= 0).
    # Written out (the same operations in the same order as the loop form over i, j,
    # including its "- 0.0" off the diagonal): a third of the time, the same bits.
    scale = 1.0 - cos_angle
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = m
    d0 = ((m00 + m00) / 2.0 - cos_angle) / scale
    d1 = ((m11 + m11) / 2.0 - cos_angle) / scale
    d2 = ((m22 + m22) / 2.0 - cos_angle) / scale
    # The largest diagonal element, the first of equals (as max() picks).
    if d1 > d0:
        i, largest = (2, d2) if d2 > d1 else (1, d1)
    else:
        i, largest = (2, d2) if d2 > d0 else (0, d0)
    pivot = math.sqrt(max(largest, 0.0))
    if i == 0:
        row = ((m01 + m10) / 2.0 - 0.0) / scale, ((m02 + m20) / 2.0 - 0.0) / scale
        a0, a1, a2 = pivot, row[0] / pivot, row[1] / pivot
    elif i == 1:
        row = ((m10 + m01) / 2.0 - 0.0) / scale, ((m12 + m21) / 2.0 - 0.0) / scale
        a0, a1, a2 = row[0] / pivot, pivot, row[1] / pivot
    else:
        row = ((m20 + m02) / 2.0 - 0.0) / scale, ((m21 + m12) / 2.0 - 0.0) / scale
        a0, a1, a2 = row[0] / pivot, row[1] / pivot, pivot
    if a0 * wx + a1 * wy + a2 * wz < 0.0:
        a0, a1, a2 = -a0, -a1, -a2
    norm = math.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
    return [a0 / norm * angle, a1 / norm * angle, a2 / norm * angle]


def matmul(a: Matrix, b: Matrix) -> Matrix:
    """``a @ b`` for 3x3 matrices."""
    # Written out, in the order (and from the 0.0) of sum() over k: the same bits as the
    # generator form, without a generator per element.
    return [
        [0.0 + row[0] * b[0][j] + row[1] * b[1][j] + row[2] * b[2][j] for j in range(3)]
        for row in a
    ]


def transpose(a: Matrix) -> Matrix:
    """``a^T`` for a 3x3 matrix."""
    return [[a[j][i] for j in range(3)] for i in range(3)]


def apply(m: Matrix, v: list[float]) -> list[float]:
    """``m @ v`` for a 3x3 matrix and a 3-vector."""
    return [m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2] for i in range(3)]


def pose_trans(a: list[float], b: list[float]) -> list[float]:
    """``T_a * T_b``: ``b`` expressed in the frame ``a`` [m, rad]."""
    ra = rotvec_to_matrix(*a[3:])
    rb = rotvec_to_matrix(*b[3:])
    position = apply(ra, b[:3])
    return [a[0] + position[0], a[1] + position[1], a[2] + position[2]] + matrix_to_rotvec(
        matmul(ra, rb)
    )


def pose_inv(a: list[float]) -> list[float]:
    """``T_a^-1`` [m, rad]."""
    rt = transpose(rotvec_to_matrix(*a[3:]))
    position = apply(rt, a[:3])
    return [-position[0], -position[1], -position[2]] + matrix_to_rotvec(rt)


def pose_add(a: list[float], b: list[float]) -> list[float]:
    """Positions added, rotations composed ``R_a * R_b`` (UR's ``pose_add``)."""
    rotation = matmul(rotvec_to_matrix(*a[3:]), rotvec_to_matrix(*b[3:]))
    return [a[0] + b[0], a[1] + b[1], a[2] + b[2]] + matrix_to_rotvec(rotation)


def pose_sub(a: list[float], b: list[float]) -> list[float]:
    """Positions subtracted, rotation ``R_a * R_b^T`` (the inverse of ``pose_add``)."""
    rotation = matmul(rotvec_to_matrix(*a[3:]), transpose(rotvec_to_matrix(*b[3:])))
    return [a[0] - b[0], a[1] - b[1], a[2] - b[2]] + matrix_to_rotvec(rotation)


def point_dist(a: list[float], b: list[float]) -> float:
    """Distance between the positions of two poses [m]."""
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)


def pose_dist(a: list[float], b: list[float]) -> float:
    """Euclidean distance of the two 6-vectors [m and rad mixed].

    *Unverified*: the manual's formula was not available; this is the common reading
    (position and rotation-vector components together).
    """
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b, strict=True)))


#: The last ``interpolate_pose`` orientations and what depends on them alone:
#: ``(rotations of a and b, R_a, relative rotation vector or None)``.
_last_orientations: list = [None, None, None]


def interpolate_pose(a: list[float], b: list[float], alpha: float) -> list[float]:
    """Linear in position, geodesic in rotation: ``alpha`` 0 gives ``a``, 1 gives ``b``."""
    # A path asks with the same two orientations every step: their rotation and the
    # relative rotation are kept (not for zeros, whose sign changes bits; nor NaN).
    key = (a[3], a[4], a[5], b[3], b[4], b[5])
    kept = _last_orientations
    if key == kept[0] and 0.0 not in key:
        ra, relative = kept[1], kept[2]
    else:
        ra = rotvec_to_matrix(*a[3:])
        relative = None
        if a[3:] != b[3:]:
            rb = rotvec_to_matrix(*b[3:])
            relative = matrix_to_rotvec(matmul(transpose(ra), rb))
        kept[0], kept[1], kept[2] = key, ra, relative
    if relative is None:
        # One orientation (every straight tool path): the geodesic stands still. The
        # general formula gives the same rotation up to the last bits of R^T R.
        position = [a[i] + alpha * (b[i] - a[i]) for i in range(3)]
        return position + matrix_to_rotvec(ra)
    step = rotvec_to_matrix(*(alpha * w for w in relative))
    position = [a[i] + alpha * (b[i] - a[i]) for i in range(3)]
    return position + matrix_to_rotvec(matmul(ra, step))


def rpy_to_rotvec(roll: float, pitch: float, yaw: float) -> list[float]:
    """Rotation vector of ``Rz(yaw) Ry(pitch) Rx(roll)`` [rad]."""
    rx = rotvec_to_matrix(roll, 0.0, 0.0)
    ry = rotvec_to_matrix(0.0, pitch, 0.0)
    rz = rotvec_to_matrix(0.0, 0.0, yaw)
    return matrix_to_rotvec(matmul(rz, matmul(ry, rx)))


def rotvec_to_rpy(rx: float, ry: float, rz: float) -> list[float]:
    """Roll, pitch, yaw [rad] of a rotation vector (inverse of ``rpy_to_rotvec``)."""
    m = rotvec_to_matrix(rx, ry, rz)
    pitch = math.atan2(-m[2][0], math.hypot(m[0][0], m[1][0]))
    roll = math.atan2(m[2][1], m[2][2])
    yaw = math.atan2(m[1][0], m[0][0])
    return [roll, pitch, yaw]
