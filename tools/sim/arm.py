"""``SimArm``: a simulated UR arm behind the fake controller's ``Arm`` interface.

One ``step(dt)`` per control frame (8 ms CB3, 2 ms e-Series). The servo is ideal: the
actual state is the commanded state of the step (no tracking error), so ``actual_*`` and
``target_*`` agree. What each motion command does (``movej``, ``movel``, ``movec``,
``servoj``, ``speedj``/``speedl``, ``stopj``/``stopl``, the speed slider) is stated in
``tools.sim.motion``, beside the motions that do it.

PFL: with an ``operator`` the arm checks its capsules against the actual body each step;
a touch raises a category-0 protective stop (halt at once, ``protective_stop_active()``),
and a ``RecoveryModel`` (if given) acknowledges, jogs back along the path and resumes
the interrupted move (see ``tools.sim.pfl``). A controller fault (a velocity command
into a joint limit, the tool out of the workspace) also halts in a protective stop, with
the message in ``fault``; only ``release_protective_stop()`` clears it. ``step`` raises
only for a bad ``dt``.

``step_listeners`` are called with the arm at the end of every step: a cell hooks the
camera (``Camera.frames_due(arm.time)``) or a recorder to the interpreter's clock there.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
import pinocchio as pin

from tools.fakeur.arcs import Arc, ArcError, check_mode
from tools.fakeur.arm import Arm
from tools.sim.capsules import CapsuleLayout, ToolGeometry
from tools.sim.errors import SimArmError, SimError
from tools.sim.kinematics import Kinematics, matrix_to_pose, pose_to_matrix, rigid_inverse
from tools.sim.models import URModel, get_model
from tools.sim.motion import (
    Command,
    JointLine,
    JointVelocity,
    Motion,
    PathMove,
    Servo,
    ToolArc,
    ToolLine,
    Twist,
    format_pose,
    plan_tool_line,
    scale_list,
)
from tools.sim.operator import Operator
from tools.sim.pfl import ContactMonitor, ProtectiveStop, RecoveryModel, plan_jog
from tools.sim.profiles import Trapezoid

#: A common UR home: upper arm up, forearm forward, tool pointing down [rad].
HOME_Q = (0.0, -math.pi / 2.0, math.pi / 2.0, -math.pi / 2.0, -math.pi / 2.0, 0.0)

#: Largest change of the effective speed fraction per second [1/s]: the slider ramps
#: instead of jumping (a jump would be an infinite acceleration).
SLIDER_RATE = 2.0

#: UR's default servoj gain [-]: the reference of the tracking time constant.
SERVO_GAIN_REFERENCE = 300.0

#: Floor of the inverse-kinematics tolerances [m, rad]: what double-precision closed-form
#: solutions reach; a tighter request cannot be honoured by any solver.
IK_TOLERANCE_FLOOR = 1e-9

#: Newton refinements of a closed-form solution that misses the tolerance [-]: the
#: error shrinks quadratically, so a few suffice.
IK_REFINE_ITERATIONS = 4


def _vector(values: Sequence[float], n: int, what: str) -> np.ndarray:
    # Plain floats first: this checks every pose and q the program passes, each frame.
    try:
        numbers = [float(v) for v in values]
    except (TypeError, ValueError):
        raise SimArmError(f"{what}: expected {n} numbers, got {values!r}") from None
    if len(numbers) != n:
        raise SimArmError(f"{what}: expected {n} numbers, got {len(numbers)}")
    if not all(map(math.isfinite, numbers)):
        raise SimArmError(f"{what}: values must be finite, got {numbers}")
    return np.array(numbers)


def _positive(value: float, what: str) -> float:
    number = float(value)
    if not (number > 0.0 and math.isfinite(number)):
        raise SimArmError(f"{what} must be a positive number, got {value!r}")
    return number


def _scale_to(vector: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """``vector`` scaled down uniformly so that ``|vector_i| <= bounds_i`` (direction kept)."""
    ratio = float(np.max(np.abs(vector) / bounds))
    return vector / ratio if ratio > 1.0 else vector


def _same_joints(a: np.ndarray, b: np.ndarray) -> bool:
    """``np.array_equal`` for two joint vectors, on plain floats (a few times cheaper)."""
    return a.tolist() == b.tolist()


def _same_key(a: tuple, b: tuple) -> bool:
    """Equal memo keys: bytes and floats by value, the TCP matrix by identity."""
    return a[:5] == b[:5] and a[5] is b[5]


# -- the arm --------------------------------------------------------------------------------
class SimArm(Arm):
    """A simulated UR arm (see the module docstring).

    model: a ``tools.sim.models`` name ("UR5", ...) or ``URModel``; q0: start joints
    [rad] (default ``HOME_Q``); tcp: flange -> TCP [m, rad]; tool: the tool capsule;
    operator: the simulated humans (enables PFL); recovery: the operator's recovery after
    a protective stop (None: the stop holds until ``release_protective_stop()``).
    """

    def __init__(
        self,
        model: str | URModel = "UR5",
        *,
        q0: Sequence[float] | None = None,
        tcp: Sequence[float] | None = None,
        tool: ToolGeometry | None = None,
        operator: Operator | None = None,
        recovery: RecoveryModel | None = None,
    ) -> None:
        self.ur = get_model(model)
        self.kin = Kinematics(self.ur)
        self.tool = tool or ToolGeometry()
        self._layout = CapsuleLayout(self.ur, self.tool)
        self.speed_limits = np.array(self.ur.speed_limits)
        self.acceleration_limits = np.full(6, self.ur.acceleration_limit)
        self.position_limits = np.full(6, self.ur.position_limit)
        self._q = self._checked_q(_vector(HOME_Q if q0 is None else q0, 6, "q0"), "q0")
        self._qd = np.zeros(6)
        self._q_prev = self._q.copy()
        self._tcp = np.eye(4)
        self._tcp_inv = np.eye(4)
        self._tcp_inv_inv = rigid_inverse(self._tcp_inv)
        if tcp is not None:
            self.set_tcp(tcp)
        self.time = 0.0  # [s] simulated time: the sum of every step's dt
        self._last_dt = 0.0
        self._fraction_target = 1.0
        self._fraction = 1.0
        self._motion: Motion | None = None
        self._command: Command | None = None
        self._fk_q: np.ndarray | None = None
        # (inputs, joints) of the last successful inverse_kin: see inverse_kin.
        self._ik_memo: tuple[tuple, tuple[float, ...]] | None = None
        self._segments_q: np.ndarray | None = None
        self._segments_cache: tuple[np.ndarray, np.ndarray] | None = None
        self._tcp_cache: np.ndarray | None = None
        self._prev_tcp: np.ndarray | None = None
        #: Called with the arm at the end of every step (after PFL): how a cell hooks the
        #: camera or a recorder to the interpreter's clock without touching it.
        self.step_listeners: list[Callable[[SimArm], None]] = []
        # PFL and recovery.
        self.operator = operator
        self.recovery = recovery
        self.contact = (
            ContactMonitor(operator, self._layout.lever_arms()) if operator is not None else None
        )
        self._stop = ProtectiveStop()

    # -- helpers -------------------------------------------------------------------------
    def _checked_q(self, q: np.ndarray, what: str) -> np.ndarray:
        limit = self.ur.position_limit
        # Plain floats: iterating a numpy array makes a scalar object per joint.
        values = q.tolist()
        if max(map(abs, values)) <= limit + 1e-9:
            return q
        for i, value in enumerate(values):
            if abs(value) > limit + 1e-9:
                raise SimArmError(
                    f"{what}: joint {i} at {value:.6f} rad is beyond the limit +-{limit:.6f} rad"
                )
        return q

    def _fk(self) -> None:
        if self._fk_q is None or not _same_joints(self._fk_q, self._q):
            self.kin.update(self._q)
            self._fk_q = self._q.copy()
            self._tcp_cache = None

    def _tcp_matrix(self) -> np.ndarray:
        self._fk()
        if self._tcp_cache is None:
            self._tcp_cache = self.kin.flange() @ self._tcp
        return self._tcp_cache

    @property
    def tcp_inv(self) -> np.ndarray:
        """The inverse of the active flange -> TCP offset (4x4) [m] (read only)."""
        return self._tcp_inv

    @property
    def speed_fraction(self) -> float:
        """The speed slider (0, 1] [-]; the effective value ramps at ``SLIDER_RATE``."""
        return self._fraction_target

    @speed_fraction.setter
    def speed_fraction(self, value: float) -> None:
        number = float(value)
        if not (0.0 < number <= 1.0):
            raise SimError(f"speed_fraction must be in (0, 1], got {value!r}")
        self._fraction_target = number

    @property
    def effective_speed_fraction(self) -> float:
        """The slider value motions use this step [-] (ramping towards ``speed_fraction``)."""
        return self._fraction

    def _segments(self) -> tuple[np.ndarray, np.ndarray]:
        """Capsule ends at the current q, computed once per distinct q (callers: read only)."""
        self._fk()
        if self._segments_cache is None or self._segments_q is not self._fk_q:
            self._segments_cache = self._layout.segments_from(self.kin.frame_points())
            self._segments_q = self._fk_q
        return self._segments_cache

    def _capsules(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Capsule ends and radii at the current q (callers: read only)."""
        starts, ends = self._segments()
        return starts, ends, self._layout.radii

    def link_capsules(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arm capsules now: starts, ends (9x3) [m] and radii (9) [m] (copies)."""
        starts, ends = self._segments()
        return starts.copy(), ends.copy(), self._layout.radii.copy()

    # -- state -------------------------------------------------------------------------
    def actual_q(self) -> list[float]:
        """Measured joint positions [rad]."""
        return self._q.tolist()

    def target_q(self) -> list[float]:
        """Commanded joint positions of this step [rad] (ideal servo: = actual)."""
        return self._q.tolist()

    def actual_qd(self) -> list[float]:
        """Measured joint velocities [rad/s]."""
        return self._qd.tolist()

    def actual_tcp_pose(self) -> list[float]:
        """Measured TCP pose in the base frame [m, rad]."""
        return matrix_to_pose(self._tcp_matrix())

    def target_tcp_pose(self) -> list[float]:
        """Commanded TCP pose of this step [m, rad] (ideal servo: = actual)."""
        return matrix_to_pose(self._tcp_matrix())

    def actual_tcp_speed(self) -> list[float]:
        """TCP twist in the base frame over the last step [m/s, rad/s]."""
        if self._last_dt <= 0.0 or not np.any(self._qd):
            return [0.0] * 6
        current = self._tcp_matrix()
        previous = self._prev_tcp
        if previous is None:
            previous = self.kin.flange_matrix(self._q_prev) @ self._tcp
            self._fk_q = None
        linear = (current[:3, 3] - previous[:3, 3]) / self._last_dt
        angular = pin.log3(current[:3, :3] @ previous[:3, :3].T) / self._last_dt
        return [*linear.tolist(), *angular.tolist()]

    # -- kinematics ----------------------------------------------------------------------
    def set_tcp(self, tcp_pose: Sequence[float]) -> None:
        """Set the flange -> TCP offset [m, rad]."""
        self._tcp = pose_to_matrix(_vector(tcp_pose, 6, "set_tcp"))
        self._tcp_inv = rigid_inverse(self._tcp)
        # inverse_kin measures its error with the inverse of the inverse (not _tcp, which
        # differs in the last bits): computed once per TCP, not once per call.
        self._tcp_inv_inv = rigid_inverse(self._tcp_inv)
        self._tcp_cache = None

    def forward_kin(
        self, q: Sequence[float] | None = None, tcp: Sequence[float] | None = None
    ) -> list[float]:
        """TCP pose at ``q`` (default: actual) with ``tcp`` (default: active) [m, rad]."""
        if q is None and tcp is None:
            return self.actual_tcp_pose()
        joints = self._q if q is None else _vector(q, 6, "get_forward_kin q")
        tool = self._tcp if tcp is None else pose_to_matrix(_vector(tcp, 6, "get_forward_kin tcp"))
        flange = self.kin.flange_matrix(joints)
        self._fk_q = None
        return matrix_to_pose(flange @ tool)

    def inverse_kin(
        self,
        pose: Sequence[float],
        qnear: Sequence[float] | None = None,
        max_position_error: float = 1e-10,
        max_orientation_error: float = 1e-10,
        tcp: Sequence[float] | None = None,
    ) -> list[float]:
        """Joint positions reaching ``pose``, the solution nearest ``qnear`` [rad].

        Raises ``SimArmError`` (an ``ArmError``) where UR raises a runtime error: no
        solution, or none within the requested position/orientation errors [m, rad].
        """
        target = _vector(pose, 6, "get_inverse_kin pose")
        near = self._q if qnear is None else _vector(qnear, 6, "get_inverse_kin qnear")
        # A program waiting on the path (delta 0) asks the same question every frame:
        # the answer is a pure function of these inputs and the active TCP.
        tool_vector = None if tcp is None else _vector(tcp, 6, "get_inverse_kin tcp")
        key = (
            target.tobytes(),
            near.tobytes(),
            float(max_position_error),
            float(max_orientation_error),
            None if tool_vector is None else tool_vector.tobytes(),
            self._tcp_inv if tcp is None else None,
        )
        if self._ik_memo is not None and _same_key(self._ik_memo[0], key):
            return list(self._ik_memo[1])
        if tool_vector is None:
            tool_inv, tool = self._tcp_inv, self._tcp_inv_inv
        else:
            tool_inv = rigid_inverse(pose_to_matrix(tool_vector))
            tool = rigid_inverse(tool_inv)
        wanted = pose_to_matrix(target)
        flange = wanted @ tool_inv
        best = self.kin.nearest_solution(flange, float(near[5]), near)
        if best is None:
            raise SimArmError(f"Inverse kinematics failed: no solution for {format_pose(target)}")
        q = np.array(best[1])
        position_tolerance = max(max_position_error, IK_TOLERANCE_FLOOR)
        orientation_tolerance = max(max_orientation_error, IK_TOLERANCE_FLOOR)
        for iteration in range(IK_REFINE_ITERATIONS + 1):
            reached = self.kin.flange_matrix(q)
            self._fk_q = None
            # sqrt(x . x) is what np.linalg.norm computes for a vector, without its wrapper.
            gap = (reached @ tool)[:3, 3] - wanted[:3, 3]
            position_error = math.sqrt(float(gap.dot(gap)))
            rotation_error = pin.log3(flange[:3, :3] @ reached[:3, :3].T)
            orientation_error = math.sqrt(float(rotation_error.dot(rotation_error)))
            within = position_error <= position_tolerance
            if within and orientation_error <= orientation_tolerance:
                break
            if iteration < IK_REFINE_ITERATIONS:
                # Near a singularity the closed form loses digits: Newton steps on the
                # 6-D error (damped least squares) win them back.
                q = q + self.kin.newton_step(q, flange[:3, 3] - reached[:3, 3], rotation_error)
        else:
            raise SimArmError(
                f"Inverse kinematics failed: best solution for {format_pose(target)} is "
                f"{position_error:.3g} m / {orientation_error:.3g} rad off"
            )
        result = q.tolist()
        self._ik_memo = (key, tuple(result))
        return result

    # -- motion commands ---------------------------------------------------------------
    def movej(self, q: Sequence[float], a: float, v: float, t: float, r: float) -> None:
        """Start a joint-space move to ``q`` [rad] with ``a`` [rad/s^2], ``v`` [rad/s]."""
        target = self._checked_q(_vector(q, 6, "movej q"), "movej")
        duration = max(0.0, float(t))
        if duration == 0.0:
            a, v = _positive(a, "movej a"), _positive(v, "movej v")
        path = JointLine(self._q.copy(), target)
        if path.length > 0.0:
            ratio = np.abs(path.dq) / path.length
            v = min(v, float(np.min(self.speed_limits / np.maximum(ratio, 1e-12))))
            a = min(a, float(np.min(self.acceleration_limits / np.maximum(ratio, 1e-12))))
        profile = Trapezoid.plan(path.length, v, a, duration)
        self._start(PathMove(path, profile, scaled=True),
                    Command("movej", target, a, v, self._q.copy()))  # fmt: skip

    def movel(self, pose: Sequence[float], a: float, v: float, t: float, r: float) -> None:
        """Start a linear tool move to ``pose`` [m, rad] with ``a`` [m/s^2], ``v`` [m/s]."""
        target_pose = _vector(pose, 6, "movel pose")
        duration = max(0.0, float(t))
        if duration == 0.0:
            a, v = _positive(a, "movel a"), _positive(v, "movel v")
        target = pose_to_matrix(target_pose)
        if not self.kin.flange_solutions(target @ self._tcp_inv):
            raise SimArmError(
                f"movel: no inverse kinematics solution for {format_pose(target_pose)}"
            )
        start = self._tcp_matrix().copy()
        here = self.kin.nearest(self.kin.flange_solutions(start @ self._tcp_inv,
                                                          float(self._q[5])), self._q)  # fmt: skip
        path = ToolLine(
            self.kin, self._tcp_inv, start, target, here[0] if here is not None else None
        )
        v, a = plan_tool_line(path, self._q, v, a, self.speed_limits, self.acceleration_limits,
                              self._checked_q)  # fmt: skip
        profile = Trapezoid.plan(path.length, v, a, duration)
        self._start(PathMove(path, profile, scaled=True),
                    Command("movel", target_pose, a, v, start))  # fmt: skip

    def movec(self, pose_via: Sequence[float], pose_to: Sequence[float], a: float, v: float,
              r: float, mode: int) -> None:  # fmt: skip
        """Start ``movec``: the circular arc through ``pose_via`` to ``pose_to`` [m, rad] at
        the tool speed ``v`` [m/s] with ``a`` [m/s^2]; ``mode`` 0 or 1 (``tools.fakeur.arcs``).

        The blend radius ``r`` is ignored (blend-free, like ``movel``).
        """
        via = _vector(pose_via, 6, "movec pose_via")
        to = _vector(pose_to, 6, "movec pose_to")
        a, v = _positive(a, "movec a"), _positive(v, "movec v")
        start = self._tcp_matrix().copy()
        try:
            arc = Arc(start[:3, 3], via[:3], to[:3])
            check_mode(int(mode))
        except ArcError as err:
            raise SimArmError(f"movec: {err}") from None
        here = self.kin.nearest(self.kin.flange_solutions(start @ self._tcp_inv,
                                                          float(self._q[5])), self._q)  # fmt: skip
        path = ToolArc(self.kin, self._tcp_inv, start, arc, pose_to_matrix(to), int(mode),
                        here[0] if here is not None else None)  # fmt: skip
        v, a = plan_tool_line(path, self._q, v, a, self.speed_limits, self.acceleration_limits,
                              self._checked_q)  # fmt: skip
        profile = Trapezoid.plan(path.length, v, a, 0.0)
        self._start(PathMove(path, profile, scaled=True),
                    Command("movec", matrix_to_pose(path.target), a, v, start))  # fmt: skip

    def _start(self, motion: PathMove, command: Command) -> None:
        self._motion = motion
        self._command = command
        self._qd = np.zeros(6)  # blend-free: each move starts from rest along its path

    def servoj(self, q: Sequence[float], t: float, lookahead_time: float, gain: float) -> None:
        """Track the joint target ``q`` [rad] for ``t`` [s] (see the module docstring)."""
        target = self._checked_q(_vector(q, 6, "servoj q"), "servoj")
        period = max(float(t), 1e-3)
        lookahead = min(max(float(lookahead_time), 0.03), 0.2)  # UR's documented range
        gain_value = min(max(float(gain), 100.0), 2000.0)  # UR's documented range
        time_constant = lookahead * SERVO_GAIN_REFERENCE / gain_value
        feed_forward = np.zeros(6)
        if isinstance(self._motion, Servo):
            # _scale_to's arithmetic on plain floats (element-wise, so the same bits).
            previous = self._motion.target.tolist()
            velocity = [(x - p) / period for x, p in zip(target.tolist(), previous, strict=True)]
            feed_forward = np.array(scale_list(velocity, self.speed_limits.tolist()))
        self._motion = Servo(
            target, feed_forward, time_constant, self.speed_limits, self.acceleration_limits
        )
        self._command = Command("servoj", target, 0.0, 0.0, None)

    def speedj(self, qd: Sequence[float], a: float, t: float) -> None:
        """Accelerate to the joint speed ``qd`` [rad/s] with ``a`` [rad/s^2]."""
        target = _scale_to(_vector(qd, 6, "speedj qd"), self.speed_limits)
        accel = min(_positive(a, "speedj a"), float(np.min(self.acceleration_limits)))
        self._motion = JointVelocity(target, accel, max(0.0, float(t)), scaled=True)
        self._command = Command("speedj", target, accel, 0.0, None)

    def speedl(self, xd: Sequence[float], a: float, t: float) -> None:
        """Accelerate to the tool twist ``xd`` [m/s, rad/s] with ``a`` [m/s^2]."""
        target = _vector(xd, 6, "speedl xd")
        accel = _positive(a, "speedl a")
        twist, pose = np.array(self.actual_tcp_speed()), self._tcp_matrix().copy()
        self._motion = Twist(self, target, accel, max(0.0, float(t)), True, twist, pose)
        self._command = Command("speedl", target, accel, 0.0, None)

    def stopj(self, a: float) -> None:
        """Decelerate to rest in joint space with ``a`` [rad/s^2] (leading joint)."""
        accel = _positive(a, "stopj a")
        if isinstance(self._motion, PathMove) and isinstance(self._motion.path, JointLine):
            self._motion = self._motion.brake(accel, self._fraction)
        else:
            self._motion = JointVelocity(np.zeros(6), accel, 0.0, scaled=False)
        self._command = Command("stopj", None, accel, 0.0, None)

    def stopl(self, a: float) -> None:
        """Decelerate to rest along the tool path with ``a`` [m/s^2]."""
        accel = _positive(a, "stopl a")
        if isinstance(self._motion, PathMove) and isinstance(self._motion.path, ToolLine):
            self._motion = self._motion.brake(accel, self._fraction)
        elif np.any(self._qd):
            twist, pose = np.array(self.actual_tcp_speed()), self._tcp_matrix().copy()
            self._motion = Twist(self, np.zeros(6), accel, 0.0, False, twist, pose)
        else:
            self._motion = None
        self._command = Command("stopl", None, accel, 0.0, None)

    def halt_motion(self) -> None:
        """Stop at once (the program ended, or the moving thread was killed)."""
        self._motion = None
        self._command = None
        self._stop.interrupted = None  # nothing left for a recovery to resume
        self._qd = np.zeros(6)

    def motion_done(self) -> bool:
        """True when the current move or stop has finished (the arm is at rest)."""
        return self._motion is None and not self._stop.active

    # -- time and safety ---------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance the arm by one control frame of ``dt`` [s].

        Never raises for what happens to the arm: where UR's controller faults (a
        velocity command driving a joint into its position limit, the tool out of the
        workspace) the arm halts in a protective stop, ``fault`` holds the message, and
        only ``release_protective_stop()`` clears it (no recovery model does).
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            raise SimError(f"step: dt must be a positive number of seconds, got {dt!r}")
        self.time += dt
        gap = self._fraction_target - self._fraction
        self._fraction += max(-SLIDER_RATE * dt, min(SLIDER_RATE * dt, gap))
        self._prev_tcp = (
            self._tcp_cache
            if self._fk_q is not None and _same_joints(self._fk_q, self._q)
            else None
        )
        self._q_prev = self._q.copy()
        self._last_dt = dt
        try:
            if self._stop.active:
                self._recovery_step(dt)
            elif self._motion is not None:
                q_new, qd_new, done = self._motion.advance(self._q, self._qd, dt, self._fraction)
                self._q = self._checked_q(q_new, "step")
                self._qd = qd_new
                if done:
                    self._motion = None
                    self._qd = np.zeros(6)
        except SimArmError as error:
            self._raise_fault(str(error))
        if self.contact is not None and self.operator is not None and self.operator.humans:
            tcp = self._tcp_matrix()
            self.operator.update(self.time, tcp[:3, 3])
            if self.contact.check_joints(self.time, self._q.tolist(), self._capsules):
                if not self._stop.active:
                    self._protective_stop()
        for listener in self.step_listeners:
            listener(self)

    def protective_stop_active(self) -> bool:
        """True while a protective stop holds the program paused."""
        return self._stop.active

    @property
    def fault(self) -> str | None:
        """The message of a controller fault holding the arm (None: no fault)."""
        return self._stop.fault

    @property
    def protective_stops(self) -> int:
        """Protective stops raised by contacts so far [-]."""
        return self._stop.stops

    def _raise_fault(self, message: str) -> None:
        """A controller fault: halt at once and hold until released by hand."""
        self._stop.raise_fault(message)
        self._motion = None
        self._command = None
        self._qd = np.zeros(6)

    def _protective_stop(self) -> None:
        """Category 0: halt at once, remember the interrupted command, wait for recovery."""
        self._stop.begin(self.time, self._command, self.recovery)
        if self.contact is not None:
            self.contact.protective_stops += 1
        self._motion = None
        self._qd = np.zeros(6)

    def _recovery_step(self, dt: float) -> None:
        stop = self._stop
        if stop.waiting(self.time):
            return
        if stop.jog is None:
            stop.jog = plan_jog(stop.interrupted, self.recovery, self._q, self._tcp_matrix,
                                self.kin, self._tcp_inv)  # fmt: skip
            if stop.jog is None:
                self._resume()
                return
        q_new, qd_new, done = stop.jog.advance(self._q, self._qd, dt, 1.0)
        self._q, self._qd = self._checked_q(q_new, "recovery jog"), qd_new
        if done:
            self._qd = np.zeros(6)
            self._resume()

    def _resume(self) -> None:
        """The operator resumes the program: the interrupted move restarts to its target."""
        command = self._stop.clear()
        if self.contact is not None:
            # A body still touching the arm now is a new contact once the arm moves.
            self.contact.touching = False
        self._motion = None
        self._command = None
        if command is None:
            return
        if command.kind in ("movel", "movec"):  # an interrupted arc ends on a line
            self.movel(command.target, command.a, command.v, 0.0, 0.0)
        elif command.kind == "movej":
            self.movej(command.target, command.a, command.v, 0.0, 0.0)

    def release_protective_stop(self) -> None:
        """Unlock the protective stop now (dashboard "unlock protective stop") and resume."""
        if self._stop.active:
            self._resume()
