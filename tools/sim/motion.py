"""The simulated arm's motions: paths, the profiles along them, and the ``Motion`` protocol.

A motion is stepped once per control frame by ``advance(q, qd, dt, fraction)``: from the
arm's joints ``q`` [rad] and speeds ``qd`` [rad/s], a frame of ``dt`` [s] and the
effective speed fraction [-], it returns the new joints, speeds and whether it is done.
Everything else it needs is passed at construction: kinematics, the flange <- TCP
inverse, limits, or (for a tool twist) a ``ToolFrame``: a narrow, live view of the arm's
kinematics and active TCP. A motion never reads the arm's private state.

What the arm's commands do (decisions where UR's manual is silent are marked):

- ``movej``: a trapezoid on the leading joint (largest displacement) at ``v``, ``a``; the
  other joints are scaled so all finish together (a straight line in joint space).
- ``movel``: the TCP on a straight line, orientation interpolated along the geodesic, a
  trapezoid on the path length at ``v``, ``a``. A pure rotation uses ``v``, ``a`` as
  [rad/s, rad/s^2] (decision). The line is checked before it starts (inverse kinematics
  every ``PLAN_STEP``); the speed is lowered where a joint would exceed
  its speed limit (decision: UR slows near singularities). The blend radius ``r`` is
  ignored (blend-free).
- ``movec``: the TCP on the circular arc through the via point to the target
  (``tools.fakeur.arcs``; orientation by the manual's ``mode``), a trapezoid on the arc
  length at ``v``, ``a``, checked and slowed like ``movel``; blend-free. A protective
  stop during an arc resumes with a line to its end (decision).
- ``t`` > 0 fixes the duration of either move (``tools.sim.profiles.Trapezoid``). A new
  move starts from rest along its path (decision: moves are blend-free).
- ``servoj``: tracks its target with a feed-forward of the target's own rate plus a
  correction with time constant ``lookahead_time * 300 / gain`` (300 = UR's default
  gain, so lookahead 0.1 s and gain 300 give 0.1 s), bounded by the joint speed and
  acceleration limits (a model of UR's servo, not its exact algorithm).
- ``speedj``/``speedl``: ramp to the joint speed / tool twist at ``a`` (leading axis or
  linear part); after ``t`` > 0 the arm brakes to rest at the same ``a`` (decision;
  every frame that starts before ``t`` runs the speed, so a ``t`` under one frame moves
  the arm for one).
- ``stopj``: brake every joint at ``a`` (leading joint) along the current joint velocity;
  ``stopl``: brake along the current tool line (or tool twist) at ``a``.
- ``speed_fraction`` in (0, 1] (UR's speed slider) runs moves on a clock slowed by the
  fraction (so velocities scale by f and accelerations by f^2), scales ``speedj``/
  ``speedl`` targets and the ``servoj`` speed limit; it changes at most
  ``tools.sim.arm.SLIDER_RATE`` per second. Stops are never slowed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pinocchio as pin

from tools.fakeur.arcs import Arc
from tools.sim.errors import SimArmError
from tools.sim.kinematics import Kinematics, matrix_to_pose
from tools.sim.profiles import Decel, Trapezoid

#: Speed below which the arm counts as at rest [rad/s].
AT_REST = 1e-9


#: Path step between inverse-kinematics checks when a movel is planned [m].
PLAN_STEP = 0.005

#: Bounds on the number of planning samples per movel [-]: at least a few, and a cap so
#: a long line costs at most ~10 ms to plan.
MIN_PLAN_SAMPLES, MAX_PLAN_SAMPLES = 8, 400

#: A joint moving more than this between two planning samples means the line crosses a
#: singularity or a branch change [rad].
BRANCH_JUMP = 0.5


class Motion(Protocol):
    """What the arm steps each frame: a move, a stop, servo tracking or a speed ramp."""

    def advance(
        self, q: np.ndarray, qd: np.ndarray, dt: float, fraction: float
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """Joints [rad], speeds [rad/s] after ``dt`` [s] at ``fraction`` [-], and done."""
        ...


class ToolFrame(Protocol):
    """A live view of the arm's kinematics and active TCP (``set_tcp`` may change it)."""

    kin: Kinematics

    @property
    def tcp_inv(self) -> np.ndarray:
        """The inverse of the flange -> TCP offset (4x4) [m]."""
        ...


def format_pose(pose: Sequence[float]) -> str:
    """A pose [m, rad] as URScript writes it, for messages."""
    return "p[" + ", ".join(f"{float(v):.6g}" for v in pose) + "]"


def scale_list(vector: list[float], bounds: list[float]) -> list[float]:
    """``vector`` scaled down uniformly so that ``|vector_i| <= bounds_i`` (direction
    kept), on plain floats."""
    # A loop, not max() over a generator: the same comparisons, a third of the time.
    ratio = abs(vector[0]) / bounds[0]
    for v, b in zip(vector, bounds, strict=True):
        scaled = abs(v) / b
        if scaled > ratio:
            ratio = scaled
    return [v / ratio for v in vector] if ratio > 1.0 else vector


class JointLine:
    """A straight line in joint space; the parameter is the leading joint's angle [rad]."""

    def __init__(self, q0: np.ndarray, q1: np.ndarray) -> None:
        self.q0 = q0
        self.dq = q1 - q0
        self.length = float(np.max(np.abs(self.dq)))

    def q_at(self, s: float, q_prev: np.ndarray) -> np.ndarray:
        """Joints [rad] at path parameter ``s``, the solution nearest ``q_prev``."""
        if self.length == 0.0:
            return self.q0.copy()
        return self.q0 + self.dq * (s / self.length)


class ToolLine:
    """A straight TCP line with geodesic orientation; the parameter is metres.

    (Radians of tool rotation when the line has no length.)
    """

    def __init__(
        self,
        kin: Kinematics,
        tcp_inv: np.ndarray,
        start: np.ndarray,
        target: np.ndarray,
        branch: tuple[int, int, int] | None,
    ) -> None:
        self.kin = kin
        self.tcp_inv = tcp_inv
        self.p0 = start[:3, 3].copy()
        self.dp = target[:3, 3] - self.p0
        self.r0 = start[:3, :3].copy()
        self.w = pin.log3(target[:3, :3] @ self.r0.T)
        self.target = target
        linear = float(np.linalg.norm(self.dp))
        angular = float(np.linalg.norm(self.w))
        self.rotation_only = linear < 1e-6
        self.length = angular if self.rotation_only else linear
        self.branch = branch

    def matrix_at(self, s: float) -> np.ndarray:
        """TCP pose (4x4) [m] at path parameter ``s``."""
        if self.length == 0.0:
            return self.target
        fraction = s / self.length
        matrix = np.eye(4)
        matrix[:3, :3] = pin.exp3(self.w * fraction) @ self.r0
        matrix[:3, 3] = self.p0 + self.dp * fraction
        return matrix

    #: The move this path belongs to, and what it is called in messages.
    kind, shape = "movel", "line"

    def q_at(self, s: float, q_prev: np.ndarray) -> np.ndarray:
        """Joints [rad] at path parameter ``s``, the solution nearest ``q_prev``."""
        flange = self.matrix_at(s) @ self.tcp_inv
        solutions = self.kin.flange_solutions(flange, float(q_prev[5]), self.branch)
        if not solutions:
            solutions = self.kin.flange_solutions(flange, float(q_prev[5]))
        if not solutions:
            raise SimArmError(
                f"{self.kind}: no inverse kinematics solution at {s:.4f} along the "
                f"{self.shape} to {format_pose(matrix_to_pose(self.target))}"
            )
        best = self.kin.nearest(solutions, q_prev)
        assert best is not None
        return np.array(best[1])


class ToolArc(ToolLine):
    """The TCP on ``movec``'s circular arc (``tools.fakeur.arcs``); the parameter is metres."""

    kind, shape = "movec", "arc"

    def __init__(self, kin: Kinematics, tcp_inv: np.ndarray, start: np.ndarray, arc: Arc,
                 target: np.ndarray, mode: int,
                 branch: tuple[int, int, int] | None) -> None:  # fmt: skip
        super().__init__(kin, tcp_inv, start, target, branch)
        self.arc = arc
        self.mode = mode
        self.length = arc.length
        self.rotation_only = False
        self.r_target = target[:3, :3].copy()
        end = np.eye(4)
        end[:3, :3] = arc.rotation_at(arc.length, self.r0, self.r_target, mode)
        end[:3, 3] = arc.position_at(arc.length)
        self.target = end  # in fixed mode the orientation is the arc's, not pose_to's

    def matrix_at(self, s: float) -> np.ndarray:
        """TCP pose (4x4) [m] at path parameter ``s``."""
        matrix = np.eye(4)
        matrix[:3, :3] = self.arc.rotation_at(s, self.r0, self.r_target, self.mode)
        matrix[:3, 3] = self.arc.position_at(s)
        return matrix


class PathMove:
    """A path followed with a 1-D profile (a move, or a brake on the same path)."""

    def __init__(self, path: JointLine | ToolLine, profile: Trapezoid | Decel, scaled: bool):
        self.path = path
        self.profile = profile
        self.scaled = scaled
        self.tau = 0.0

    def position(self) -> float:
        """Path parameter reached [m, rad or rad of the leading joint]."""
        return self.profile.position(self.tau)

    def speed(self, fraction: float) -> float:
        """Path speed now at the speed ``fraction`` [per s]."""
        return self.profile.speed(self.tau) * (fraction if self.scaled else 1.0)

    def advance(
        self, q: np.ndarray, qd: np.ndarray, dt: float, fraction: float
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """One frame: joints [rad], speeds [rad/s], done (see ``Motion``)."""
        self.tau += dt * (fraction if self.scaled else 1.0)
        q_new = self.path.q_at(self.profile.position(self.tau), q)
        done = self.tau >= self.profile.duration
        return q_new, (q_new - q) / dt, done

    def brake(self, a: float, fraction: float) -> PathMove:
        """This path, braked to rest at ``a`` (or as is, if it stops sooner on its own)."""
        s, v = self.position(), self.speed(fraction)
        if v * v / (2.0 * a) >= self.path.length - s:
            return self
        return PathMove(self.path, Decel(s, v, a), scaled=False)


class _SpeedRamp:
    """What speedj and speedl share: a target speed held for ``duration`` [s] (0: until
    replaced), then a stop; ``scaled`` follows the speed slider."""

    def __init__(self, target: np.ndarray, accel: float, duration: float, scaled: bool):
        self.target = target
        self.accel = accel
        self.duration = duration
        self.scaled = scaled
        self.elapsed = 0.0
        self.stopping = not np.any(target)

    def _goal(self, current: np.ndarray, dt: float, fraction: float) -> np.ndarray:
        """This frame's goal speed (the target, or zero once stopping), ``dt`` [s] on."""
        # A frame that starts before ``duration`` runs the speed, so a speed command shorter
        # than a frame (the ROS driver's speedj.urscript: 0.9 of the step) still moves the
        # arm for the frame it was commanded in: whole frames, rounded up, as it blocks.
        if self.duration > 0.0 and self.elapsed >= self.duration - 1e-12:
            self.stopping = True
        self.elapsed += dt
        if self.stopping:
            return 0.0 * current
        return self.target * (fraction if self.scaled else 1.0)


class JointVelocity(_SpeedRamp):
    """Ramp the joint velocity to a target at ``accel`` (leading joint); speedj and stopj."""

    def advance(
        self, q: np.ndarray, qd: np.ndarray, dt: float, fraction: float
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """One frame: joints [rad], speeds [rad/s], done (see ``Motion``)."""
        delta = self._goal(qd, dt, fraction) - qd
        lead = float(np.max(np.abs(delta)))
        if lead > self.accel * dt:
            delta = delta * (self.accel * dt / lead)
        qd_new = qd + delta
        q_new = q + 0.5 * (qd + qd_new) * dt
        done = self.stopping and not np.any(qd_new)
        return q_new, qd_new, done


class Servo:
    """servoj tracking (see the module docstring)."""

    def __init__(self, target: np.ndarray, feed_forward: np.ndarray, tc: float,
                 speed_limits: np.ndarray, accel_limits: np.ndarray):  # fmt: skip
        self.target = target
        self.feed_forward = feed_forward
        self.time_constant = tc
        self.speed_limits = speed_limits
        self.accel_limits = accel_limits
        # Plain floats for advance(): six joints cost less in Python than in numpy calls.
        self._target = target.tolist()
        self._feed_forward = feed_forward.tolist()
        self._speed_limits = speed_limits.tolist()
        self._accel_limits = accel_limits.tolist()

    def advance(
        self, q: np.ndarray, qd: np.ndarray, dt: float, fraction: float
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """One frame: joints [rad], speeds [rad/s], done (see ``Motion``)."""
        q_now, qd_now = q.tolist(), qd.tolist()
        target, accel = self._target, self._accel_limits
        tc = max(dt, self.time_constant)
        desired = []
        for i in range(6):
            error = target[i] - q_now[i]
            correction = error / tc
            # Never ask for more speed than can be braked away before the target.
            brakeable = math.sqrt(2.0 * accel[i] * abs(error))
            magnitude = min(abs(correction), brakeable)
            step = magnitude if correction > 0.0 else -magnitude if correction < 0.0 else 0.0
            desired.append(self._feed_forward[i] + step)
        desired = scale_list(desired, [limit * fraction for limit in self._speed_limits])
        change = scale_list(
            [desired[i] - qd_now[i] for i in range(6)], [limit * dt for limit in accel]
        )
        qd_new = [qd_now[i] + change[i] for i in range(6)]
        q_new = [q_now[i] + qd_new[i] * dt for i in range(6)]
        done = max(abs(target[i] - q_new[i]) for i in range(6)) < 1e-12 and not any(
            abs(v) > AT_REST for v in qd_new
        )
        if done:
            return self.target.copy(), np.zeros(6), True
        return np.array(q_new), np.array(qd_new), False


class Twist(_SpeedRamp):
    """Ramp the tool twist to a target at ``accel``; speedl and stopl off a tool line.

    ``twist`` [m/s, rad/s] and ``pose`` (4x4) [m] are the tool's now; ``frame`` is read
    each frame (the TCP may change during the ramp).
    """

    def __init__(self, frame: ToolFrame, target: np.ndarray, accel: float, duration: float,
                 scaled: bool, twist: np.ndarray, pose: np.ndarray):  # fmt: skip
        super().__init__(target, accel, duration, scaled)
        self.frame = frame
        self.twist = twist
        self.pose = pose

    def advance(
        self, q: np.ndarray, qd: np.ndarray, dt: float, fraction: float
    ) -> tuple[np.ndarray, np.ndarray, bool]:
        """One frame: joints [rad], speeds [rad/s], done (see ``Motion``)."""
        delta = self._goal(self.twist, dt, fraction) - self.twist
        linear = float(np.linalg.norm(delta[:3]))
        lead = linear if linear > 1e-12 else float(np.linalg.norm(delta[3:]))
        if lead > self.accel * dt:
            delta = delta * (self.accel * dt / lead)
        twist_new = self.twist + delta
        mean = 0.5 * (self.twist + twist_new)
        self.twist = twist_new
        self.pose[:3, 3] += mean[:3] * dt
        self.pose[:3, :3] = pin.exp3(mean[3:] * dt) @ self.pose[:3, :3]
        frame = self.frame
        flange = self.pose @ frame.tcp_inv
        best = frame.kin.nearest(frame.kin.flange_solutions(flange, float(q[5])), q)
        if best is None:
            raise SimArmError(
                f"speedl: the tool left the workspace at {format_pose(matrix_to_pose(self.pose))}"
            )
        q_new = np.array(best[1])
        qd_new = (q_new - q) / dt
        done = self.stopping and not np.any(self.twist)
        return q_new, qd_new, done


@dataclass(frozen=True, slots=True)
class Command:
    """What the program asked for, kept so a protective stop can resume it."""

    kind: str
    target: Any
    a: float
    v: float
    start: Any


def plan_tool_line(
    path: ToolLine,
    q0: np.ndarray,
    v: float,
    a: float,
    speed_limits: np.ndarray,
    acceleration_limits: np.ndarray,
    check: Callable[[np.ndarray, str], np.ndarray],
) -> tuple[float, float]:
    """Walk the line once: reachable, no branch jump; the speed capped by joint limits.

    From the joints ``q0`` [rad], for the speed ``v`` and acceleration ``a`` asked for
    (per path unit); ``check(q, what)`` raises for joints beyond their limits. Returns
    the speed and acceleration the joint limits [rad/s, rad/s^2] allow.
    """
    if path.length == 0.0:
        return v, a
    samples = min(MAX_PLAN_SAMPLES, max(MIN_PLAN_SAMPLES, math.ceil(path.length / PLAN_STEP)))
    q = q0.copy()
    ds = path.length / samples
    worst = np.zeros(6)  # [rad per path unit] largest joint rate along the line
    for k in range(1, samples + 1):
        q_next = path.q_at(k * ds, q)
        jump = np.abs(q_next - q)
        if float(np.max(jump)) > BRANCH_JUMP:
            joint = int(np.argmax(jump))
            raise SimArmError(
                f"{path.kind}: the {path.shape} to "
                f"{format_pose(matrix_to_pose(path.target))} crosses a singularity "
                f"(joint {joint} jumps {jump[joint]:.3f} rad at {k * ds:.4f} along it)"
            )
        check(q_next, path.kind)
        worst = np.maximum(worst, jump / ds)
        q = q_next
    if np.any(worst > 0.0):
        safe = np.where(worst > 1e-12, worst, 1e-12)
        v = min(v, float(np.min(speed_limits / safe)))
        a = min(a, float(np.min(acceleration_limits / safe)))
    return v, a
