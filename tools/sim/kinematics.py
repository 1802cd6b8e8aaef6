"""UR kinematics: a pinocchio model built from the DH table, and closed-form inverse kinematics.

Frames: the *base* frame is DH frame 0 (the frame UR reports poses in), the *flange* is DH
frame 6, the TCP is ``flange * tcp``. Poses are ``[x, y, z, rx, ry, rz]`` [m, rad,
axis-angle with angle in [0, pi]].

The pinocchio model has one revolute-z joint per DH row: joint ``i`` sits at DH frame
``i-1`` (placement ``Tz(d) Tx(a) Rx(alpha)`` of the row before), so joint ``i+1``'s frame
shares origin and z axis with DH frame ``i``; the flange is an operational frame.

The inverse is the classic closed form of the UR family (wrist 1-2-3 axes not
intersecting, shoulder-elbow-wrist-1 axes parallel): two shoulder roots for ``q1``, two
wrist signs for ``q5``, ``q6`` from the orientation, then a planar two-link problem for
``q2, q3`` and ``q4`` from the remaining rotation: up to 8 solutions, each tagged with its
*branch* ``(shoulder, wrist, elbow)`` in {0, 1}^3 so a streaming caller (``movel``) can
stay on one branch.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from tools.sim.models import URModel

#: |sin q5| below which the wrist is singular and q6 is taken from the hint [-].
WRIST_SINGULAR = 1e-9

#: Slack accepted on |cos| > 1 before a pose counts as out of reach [-]: at the reach
#: boundary with the wrist singular, rounding in q6 moves the wrist by far more than the
#: bare rounding of the pose. A pose up to ~0.2 um beyond the reach thus gets a clamped
#: solution; ``SimArm.inverse_kin`` then checks (and refines) it against the tolerance.
COS_SLACK = 1e-6

#: One turn [rad].
TWO_PI = 2.0 * math.pi

#: Damping of the Newton refinement's least squares [-]: keeps a step finite at a
#: singularity without slowing convergence elsewhere.
NEWTON_DAMPING = 1e-6

Branch = tuple[int, int, int]


def dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """The standard DH transform ``Rz(theta) Tz(d) Tx(a) Rx(alpha)`` [m, rad] as 4x4."""
    ct, st = math.cos(theta), math.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


_HOMOGENEOUS_ROW = np.array([0.0, 0.0, 0.0, 1.0])


def pose_to_matrix(pose: Sequence[float]) -> np.ndarray:
    """UR pose [m, rad, axis-angle] -> 4x4 homogeneous transform."""
    matrix = np.empty((4, 4))
    matrix[:3, :3] = pin.exp3(np.array(pose[3:6], dtype=float))
    matrix[:3, 3] = pose[0:3]
    matrix[3] = _HOMOGENEOUS_ROW  # np.eye costs more than the rest of this function
    return matrix


def matrix_to_pose(matrix: np.ndarray) -> list[float]:
    """4x4 homogeneous transform -> UR pose [m, rad, axis-angle, angle in [0, pi]]."""
    rotvec = pin.log3(np.ascontiguousarray(matrix[:3, :3]))
    return [
        float(matrix[0, 3]),
        float(matrix[1, 3]),
        float(matrix[2, 3]),
        float(rotvec[0]),
        float(rotvec[1]),
        float(rotvec[2]),
    ]


def _wrap(angle: float) -> float:
    """Angle wrapped into (-pi, pi] [rad]."""
    wrapped = math.remainder(angle, TWO_PI)
    return math.pi if wrapped == -math.pi else wrapped


class Kinematics:
    """Forward (pinocchio) and inverse (closed form) kinematics of one UR model.

    Holds one pinocchio ``model``/``data`` pair: not for use from several threads.
    """

    def __init__(self, model: URModel) -> None:
        self.ur = model
        self.model = self._build(model)
        self.data = self.model.createData()
        self.flange_id = self.model.getFrameId("flange")
        self._a2, self._a3 = model.a2, model.a3
        self._d1, self._d4, self._d5, self._d6 = model.d1, model.d4, model.d5, model.d6
        self._hint_branch: Branch | None = None  # nearest_solution's last answer

    @staticmethod
    def _build(ur: URModel) -> pin.Model:
        model = pin.Model()
        model.name = ur.name
        parent = 0
        placement = pin.SE3.Identity()
        a, d, alpha = ur.dh_a, ur.dh_d, ur.dh_alpha
        names = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")
        for i, name in enumerate(names):
            parent = model.addJoint(
                parent,
                pin.JointModelRZ(),
                placement,
                f"{name}_joint",
                max_effort=np.array([1e3]),
                max_velocity=np.array([ur.speed_limits[i]]),
                min_config=np.array([-ur.position_limit]),
                max_config=np.array([ur.position_limit]),
            )
            placement = pin.SE3(dh_matrix(0.0, d[i], a[i], alpha[i]))
        model.addFrame(pin.Frame("flange", parent, 0, placement, pin.FrameType.OP_FRAME))
        return model

    # -- forward -------------------------------------------------------------------
    def update(self, q: Sequence[float]) -> None:
        """Run forward kinematics at ``q`` [rad]; ``flange``/``frames`` then read it."""
        pin.framesForwardKinematics(self.model, self.data, np.asarray(q, dtype=float))

    def flange(self) -> np.ndarray:
        """Flange placement (4x4, a copy) at the last ``update``."""
        return self.data.oMf[self.flange_id].homogeneous  # a new array, not a view

    def flange_matrix(self, q: Sequence[float]) -> np.ndarray:
        """Flange placement in the base frame at ``q`` [rad] (4x4, a copy)."""
        self.update(q)
        return self.flange()

    def dh_frames(self, q: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
        """Origins (7x3) [m] and z axes (7x3) of DH frames 0..6 at ``q`` [rad]."""
        self.update(q)
        return self.frames()

    def frames(self) -> tuple[np.ndarray, np.ndarray]:
        """Origins (7x3) [m] and z axes (7x3) of DH frames 0..6 at the last ``update``."""
        stacked = self.frame_points()
        return stacked[:7], stacked[7:]

    def frame_points(self) -> np.ndarray:
        """Origins then z axes of DH frames 0..6 (14x3) at the last ``update``."""
        oMi = self.data.oMi
        stack = np.array(
            [oMi[2].homogeneous, oMi[3].homogeneous, oMi[4].homogeneous,
             oMi[5].homogeneous, oMi[6].homogeneous,
             self.data.oMf[self.flange_id].homogeneous]
        )  # fmt: skip
        stacked = np.zeros((14, 3))
        stacked[7, 2] = 1.0
        stacked[1:7] = stack[:, :3, 3]
        stacked[8:14] = stack[:, :3, 2]
        return stacked

    def newton_step(
        self, q: np.ndarray, position_error: np.ndarray, rotation_error: np.ndarray
    ) -> np.ndarray:
        """Joint step [rad] reducing a flange error (world position [m], rotation [rad])."""
        jacobian = pin.computeFrameJacobian(
            self.model, self.data, np.asarray(q, dtype=float), self.flange_id,
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
        )  # fmt: skip
        error = np.concatenate((position_error, rotation_error))
        damped = jacobian @ jacobian.T + NEWTON_DAMPING**2 * np.eye(6)
        return jacobian.T @ np.linalg.solve(damped, error)

    # -- inverse -------------------------------------------------------------------
    def flange_solutions(
        self, flange: np.ndarray, q6_hint: float = 0.0, branch: Branch | None = None
    ) -> list[tuple[Branch, list[float]]]:
        """Every joint solution (wrapped to (-pi, pi]) reaching the flange placement.

        ``branch`` restricts the search to one ``(shoulder, wrist, elbow)`` branch.
        ``q6_hint`` [rad] is used for q6 at a wrist singularity (q6 is then free).
        """
        solutions: list[tuple[Branch, list[float]]] = []
        self._solve(flange, q6_hint, branch, None, solutions)
        return solutions

    def nearest_solution(
        self, flange: np.ndarray, q6_hint: float, qnear: Sequence[float]
    ) -> tuple[Branch, list[float]] | None:
        """``nearest(flange_solutions(flange, q6_hint), qnear)``, the same bits, cheaper.

        The branch of the last answer is solved first; every other branch stops as soon
        as one of its shifted joints alone costs more than the best so far (a sum of
        squares is never below one of its terms), so most are never solved in full.
        """
        best = _Best(np.asarray(qnear, dtype=float).tolist(), self.ur.position_limit)
        self._solve(flange, q6_hint, None, best, None, self._hint_branch)
        if best.branch is None:
            return None
        self._hint_branch = best.branch
        return best.branch, best.shifted

    def _solve(
        self,
        flange: np.ndarray,
        q6_hint: float,
        branch: Branch | None,
        best: _Best | None,
        out: list[tuple[Branch, list[float]]] | None,
        first: Branch | None = None,
    ) -> None:
        """The closed form: every solution into ``out``, or each offered to ``best``.

        With ``best``, a branch whose shoulder, wrist or elbow angle already loses to it
        is not solved further, and the branch ``first`` is solved before the others (the
        answer does not depend on the order; ``out`` is always in branch order).
        """
        s0, w0, e0 = (0, 0, 0) if first is None else first
        d1, d4, d5, d6 = self._d1, self._d4, self._d5, self._d6
        a2, a3 = self._a2, self._a3
        (xx, yx, zx, px), (xy, yy, zy, py), (xz, yz, zz, pz), _ = flange.tolist()
        # Wrist-2 centre: the flange pulled back along the tool axis.
        p5x, p5y = px - d6 * zx, py - d6 * zy
        radius = math.hypot(p5x, p5y)
        if radius < abs(d4) or radius == 0.0:
            return
        psi = math.atan2(p5y, p5x)
        phi = math.asin(max(-1.0, min(1.0, d4 / radius)))
        roots1 = (psi + phi, psi + math.pi - phi)
        for shoulder in (s0, 1 - s0):
            if branch is not None and branch[0] != shoulder:
                continue
            q1 = roots1[shoulder]
            s1, c1 = math.sin(q1), math.cos(q1)
            q1_wrapped = _wrap(q1)
            if best is not None and best.loses(best.term(q1_wrapped, 0), (shoulder,)):
                continue
            c5 = zx * s1 - zy * c1
            if abs(c5) > 1.0 + COS_SLACK:
                continue
            acos5 = math.acos(max(-1.0, min(1.0, c5)))
            for wrist in (w0, 1 - w0):
                if branch is not None and branch[1] != wrist:
                    continue
                q5 = acos5 if wrist == 0 else -acos5
                q5_wrapped = _wrap(q5)
                if best is not None and best.loses(best.term(q5_wrapped, 4), (shoulder, wrist)):
                    continue
                s5 = math.sin(q5)
                if abs(s5) < WRIST_SINGULAR:
                    q6 = q6_hint
                else:
                    q6 = math.atan2(-(yx * s1 - yy * c1) / s5, (xx * s1 - xy * c1) / s5)
                q6_wrapped = _wrap(q6)
                if best is not None and best.loses(best.term(q6_wrapped, 5), (shoulder, wrist)):
                    continue
                s6, c6 = math.sin(q6), math.cos(q6)
                # Frame 4 from the flange: origin p_F + d5 (s6 X + c6 Y) - d6 Z and x axis
                # c5 c6 X - c5 s6 Y - s5 Z (expanding T06 (T45 T56)^-1), then seen from
                # frame 1 (x along the arm plane, y up the base axis): a planar chain.
                o4x = px + d5 * (s6 * xx + c6 * yx) - d6 * zx
                o4y = py + d5 * (s6 * xy + c6 * yy) - d6 * zy
                o4z = pz + d5 * (s6 * xz + c6 * yz) - d6 * zz
                k1, k2, k3 = c5 * c6, -c5 * s6, -s5
                x4x = k1 * xx + k2 * yx + k3 * zx
                x4y = k1 * xy + k2 * yy + k3 * zy
                x4z = k1 * xz + k2 * yz + k3 * zz
                x = c1 * o4x + s1 * o4y
                y = o4z - d1
                c3 = (x * x + y * y - a2 * a2 - a3 * a3) / (2.0 * a2 * a3)
                if abs(c3) > 1.0 + COS_SLACK:
                    continue
                acos3 = math.acos(max(-1.0, min(1.0, c3)))
                q234 = math.atan2(x4z, c1 * x4x + s1 * x4y)
                for elbow in (e0, 1 - e0):
                    if branch is not None and branch[2] != elbow:
                        continue
                    q3 = acos3 if elbow == 0 else -acos3
                    tag = (shoulder, wrist, elbow)
                    q3_wrapped = _wrap(q3)
                    if best is not None and best.loses(best.term(q3_wrapped, 2), tag):
                        continue
                    s3 = math.sin(q3)
                    q2 = math.atan2(y, x) - math.atan2(a3 * s3, a2 + a3 * math.cos(q3))
                    q4 = q234 - q2 - q3
                    q = [q1_wrapped, _wrap(q2), q3_wrapped, _wrap(q4), q5_wrapped, q6_wrapped]
                    if best is None:
                        out.append((tag, q))
                    else:
                        best.offer(tag, q)

    def nearest(
        self, solutions: list[tuple[Branch, list[float]]], qnear: Sequence[float]
    ) -> tuple[Branch, list[float]] | None:
        """The solution nearest ``qnear`` [rad] once each joint is shifted by 2 pi k.

        Each joint picks the equivalent angle closest to ``qnear`` inside the position
        limits; solutions are compared by their Euclidean joint distance.
        """
        limit = self.ur.position_limit
        near_values = np.asarray(qnear, dtype=float).tolist()
        best = None
        best_cost = math.inf
        for branch, q in solutions:
            shifted = []
            cost = 0.0
            for angle, near in zip(q, near_values, strict=True):
                candidate = angle + TWO_PI * round((near - angle) / TWO_PI)
                if candidate > limit:
                    candidate -= TWO_PI
                elif candidate < -limit:
                    candidate += TWO_PI
                shifted.append(candidate)
                cost += (candidate - near) ** 2
                if cost >= best_cost:
                    break  # costs only grow joint by joint: this one cannot win
            else:
                best_cost = cost
                best = (branch, shifted)
        return best


class _Best:
    """The running answer of ``Kinematics.nearest_solution``: ``nearest``'s rule (least
    squared distance after the 2 pi shifts; on a tie the earlier branch) over solutions
    offered in any order."""

    __slots__ = ("branch", "cost", "limit", "near", "shifted")

    def __init__(self, near: list[float], limit: float) -> None:
        self.near = near
        self.limit = limit
        self.cost = math.inf
        self.branch: Branch | None = None
        self.shifted: list[float] = []

    def shift(self, angle: float, joint: int) -> float:
        """``angle`` [rad] moved by 2 pi k next to the joint's ``qnear``, as ``nearest``."""
        near = self.near[joint]
        candidate = angle + TWO_PI * round((near - angle) / TWO_PI)
        if candidate > self.limit:
            candidate -= TWO_PI
        elif candidate < -self.limit:
            candidate += TWO_PI
        return candidate

    def term(self, angle: float, joint: int) -> float:
        """One joint's share of the cost [rad^2]: no full cost is below it."""
        return (self.shift(angle, joint) - self.near[joint]) ** 2

    def loses(self, bound: float, prefix: tuple[int, ...]) -> bool:
        """True if every branch starting with ``prefix`` with a cost >= ``bound`` loses."""
        if self.branch is None or bound < self.cost:
            return False
        return bound > self.cost or prefix > self.branch[: len(prefix)]

    def offer(self, branch: Branch, q: list[float]) -> None:
        """Take ``q`` of ``branch`` if it beats the best so far."""
        shifted = []
        cost = 0.0
        for joint, angle in enumerate(q):
            candidate = self.shift(angle, joint)
            shifted.append(candidate)
            cost += (candidate - self.near[joint]) ** 2
        if cost < self.cost or (cost == self.cost and self.branch is not None
                                and branch < self.branch):  # fmt: skip
            self.cost, self.branch, self.shifted = cost, branch, shifted


def rigid_inverse(matrix: np.ndarray) -> np.ndarray:
    """Inverse of a rigid transform (transpose the rotation) [4x4]."""
    inverse = np.eye(4)
    rotation_t = matrix[:3, :3].T
    inverse[:3, :3] = rotation_t
    inverse[:3, 3] = -rotation_t @ matrix[:3, 3]
    return inverse
