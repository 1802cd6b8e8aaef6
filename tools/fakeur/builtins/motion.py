"""The Script Manual's motion module: moves, servo and speed control, stops, modes.

Decisions where the manual is silent (each is tested):

- ``movej`` accepts a pose (solved with inverse kinematics) and ``movel`` a joint
  vector (forward kinematics), as UR's do.
- ``speedj``/``speedl`` without ``t`` return after one frame (the arm keeps the speed
  until the next motion command or a stop).

Simplified behaviour (the simulated arm has no force control):

- ``force_mode``/``freedrive_mode``/``teach_mode`` record the mode (read back by
  ``get_freedrive_status``) and otherwise leave the arm under position control.
- ``servoc`` and ``movep`` move linearly to the pose like ``movel`` (blend radius
  ignored; ``movep``'s constant tool speed is the simulated arm's linear profile, at
  rest at both ends).
- ``movec`` moves on the circular arc through the start, via and target positions
  (``tools.fakeur.arcs``: ``mode`` 0 interpolates the orientation to ``pose_to``'s, 1
  keeps it fixed relative to the arc's tangent); collinear or coinciding points are a
  script error naming them. The blend radius is ignored.
- ``path_offset_*`` check their arguments; the offset is never applied
  (``path_offset_get`` returns a zero pose).
- ``tool_contact`` never detects a contact (returns 0 steps).
- ``protective_stop`` is accepted without effect (one warning).
- ``optimovej``/``optimovel`` move like ``movej``/``movel``, their fractions scaling
  ``OPTIMOVEJ_LIMITS``/``OPTIMOVEL_LIMITS``; ``direct_torque``, ``set_pos``,
  ``screw_driving`` and the safety and revolution settings are accepted without effect.
- ``force_mode_set_damping``/``_gain_scaling`` check the manual's ranges and store the
  value ``force_mode_get_*`` reads back; ``motion_version_*`` and ``jerk_gain_scaling_*``
  store and read back (neither changes the simulated profiles; the jerk gain warns
  once); ``get_target_tcp_*_along_path`` are the target pose and the TCP speed (no
  path offset is applied); ``pause_on_error_code`` and ``tool_wrench_limit_set`` are
  checked and accepted without effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from tools.fakeur.arcs import Arc, ArcError, check_mode
from tools.fakeur.builtins.common import accepted, as_joints, frames_for
from tools.fakeur.builtins.registry import declares_state, implements
from tools.fakeur.errors import ValueProblem
from tools.fakeur.values import Pose, as_bool, as_int, as_number, as_pose, as_vector


@dataclass
class MotionState:
    """The modes the program set (read back, never moving the arm) and the mc_* motions
    queued [-]."""

    force_mode: bool = False
    freedrive: bool = False
    teach: bool = False
    mc_motions: int = 0
    force_damping: float = 0.005
    force_gain_scaling: float = 1.0
    jerk_gain_scaling: float = 1.0
    motion_version: int = 1


#: This module's state in ``rt.states``.
STATE = declares_state(__name__, MotionState)


# -- motion ------------------------------------------------------------------------
def _until_done(rt, th):
    """Block the caller (owning the motion) until the arm reports the move finished."""
    th.in_motion = True
    try:
        yield None
        while not rt.arm.motion_done():
            yield None
    finally:
        th.in_motion = False


def _for_frames(th, frames: int):
    """Block the caller (owning the motion) for ``frames`` frames (at least one)."""
    th.in_motion = True
    try:
        yield max(frames, 1)
    finally:
        th.in_motion = False


@implements("movej")
def _movej(rt, th, q, a, v, t, r):
    rt.claim_motion(th)
    target = as_pose(q, "q")
    if type(q) is Pose:
        target = rt.arm.inverse_kin(target)
    rt.arm.movej(target, as_number(a, "a"), as_number(v, "v"), as_number(t, "t"), as_number(r, "r"))
    yield from _until_done(rt, th)


@implements("movel")
def _movel(rt, th, pose, a, v, t, r):
    rt.claim_motion(th)
    target = as_pose(pose, "pose")
    if type(pose) is not Pose:
        target = rt.arm.forward_kin(target)
    rt.arm.movel(target, as_number(a, "a"), as_number(v, "v"), as_number(t, "t"), as_number(r, "r"))
    yield from _until_done(rt, th)


@implements("servoj")
def _servoj(rt, th, q, a, v, t, lookahead_time, gain):
    rt.claim_motion(th)
    duration = as_number(t, "t")
    rt.arm.servoj(
        as_joints(rt, q, "q"),
        duration,
        as_number(lookahead_time, "lookahead_time"),
        as_number(gain, "gain"),
    )
    yield from _for_frames(th, frames_for(rt, duration))


@implements("speedj")
def _speedj(rt, th, qd, a, t):
    rt.claim_motion(th)
    duration = 0.0 if t is None else as_number(t, "t")
    rt.arm.speedj(as_joints(rt, qd, "qd"), as_number(a, "a"), duration)
    yield from _for_frames(th, frames_for(rt, duration))


@implements("speedl")
def _speedl(rt, th, xd, a, t, a_rot):
    rt.claim_motion(th)
    duration = 0.0 if t is None else as_number(t, "t")
    rt.arm.speedl(as_vector(xd, "xd", 6), as_number(a, "a"), duration)
    yield from _for_frames(th, frames_for(rt, duration))


@implements("stopj")
def _stopj(rt, th, a):
    rt.claim_motion(th)
    rt.arm.stopj(as_number(a, "a"))
    yield from _until_done(rt, th)


@implements("stopl")
def _stopl(rt, th, a, a_rot):
    rt.claim_motion(th)
    rt.arm.stopl(as_number(a, "a"))
    yield from _until_done(rt, th)


# -- modes, further moves, path offsets -------------------------------------------------
def _pose_target(rt, value, what: str) -> list[float]:
    """A pose, or joints turned into one by forward kinematics [m, rad]."""
    target = as_pose(value, what)
    return target if type(value) is Pose else rt.arm.forward_kin(target)


@implements("force_mode")
def _force_mode(rt, th, task_frame, selection_vector, wrench, type, limits):
    as_pose(task_frame, "task_frame")
    as_vector(selection_vector, "selection_vector", 6)
    as_vector(wrench, "wrench", 6)
    as_number(type, "type")
    as_vector(limits, "limits", 6)
    rt.states[STATE].force_mode = True


@implements("end_force_mode")
def _end_force_mode(rt, th):
    rt.states[STATE].force_mode = False


#: ``force_mode_set_damping``'s range [-]: 0 (no damping) to 1 (full), the manual's.
DAMPING_RANGE = (0.0, 1.0)

#: ``force_mode_set_gain_scaling``'s range [-]: 0 to 2, the manual's.
GAIN_SCALING_RANGE = (0.0, 2.0)


def _in_range(value, what: str, bounds: tuple[float, float]) -> float:
    """``value`` as a float within ``bounds`` (inclusive), else a ValueProblem."""
    number = float(as_number(value, what))
    if not bounds[0] <= number <= bounds[1]:
        raise ValueProblem(f"{what} must be between {bounds[0]:g} and {bounds[1]:g}, not {number}")
    return number


@implements("force_mode_set_damping")
def _force_mode_set_damping(rt, th, damping):
    rt.states[STATE].force_damping = _in_range(damping, "damping", DAMPING_RANGE)


@implements("force_mode_set_gain_scaling")
def _force_mode_set_gain_scaling(rt, th, scaling):
    rt.states[STATE].force_gain_scaling = _in_range(scaling, "scaling", GAIN_SCALING_RANGE)


@implements("force_mode_get_damping")
def _force_mode_get_damping(rt, th):
    """The damping ``force_mode_set_damping`` stored (0.005 until then) [-]."""
    return rt.states[STATE].force_damping


@implements("force_mode_get_gain_scaling")
def _force_mode_get_gain_scaling(rt, th):
    """The scaling ``force_mode_set_gain_scaling`` stored (1.0 until then) [-]."""
    return rt.states[STATE].force_gain_scaling


@implements("freedrive_mode")
def _freedrive_mode(rt, th, free_axes, feature):
    if free_axes is not None:
        as_vector(free_axes, "freeAxes", 6)
    if feature is not None:
        as_pose(feature, "feature")
    rt.states[STATE].freedrive = True


@implements("freedrive_mode_no_incorrect_payload_check")
def _freedrive_mode_no_incorrect_payload_check(rt, th):
    """Freedrive without the payload check: the fake checks no payload either way."""
    rt.states[STATE].freedrive = True


@implements("end_freedrive_mode")
def _end_freedrive_mode(rt, th):
    rt.states[STATE].freedrive = False


@implements("get_freedrive_status")
def _get_freedrive_status(rt, th):
    return 1 if rt.states[STATE].freedrive else 0


@implements("teach_mode")
def _teach_mode(rt, th):
    rt.states[STATE].teach = True


@implements("end_teach_mode")
def _end_teach_mode(rt, th):
    rt.states[STATE].teach = False


@implements("tool_contact")
def _tool_contact(rt, th, direction):
    as_vector(direction, "direction", 6)
    return 0


@implements("protective_stop")
def _protective_stop(rt, th):
    accepted(rt, "protective_stop", "the simulated arm has no safety system to trip")


@implements("servoc")
def _servoc(rt, th, pose, a, v, r):
    rt.claim_motion(th)
    rt.arm.movel(_pose_target(rt, pose, "pose"), as_number(a, "a"), as_number(v, "v"), 0.0, 0.0)
    yield from _until_done(rt, th)


@implements("movep")
def _movep(rt, th, pose, a, v, r):
    rt.claim_motion(th)
    rt.arm.movel(_pose_target(rt, pose, "pose"), as_number(a, "a"), as_number(v, "v"), 0.0, 0.0)
    yield from _until_done(rt, th)


def _movec_mode(value) -> int:
    """``movec``'s mode, 0 or 1, given as an int or a whole float (UR's external_control
    passes the integer it received divided by its scale, e.g. 1.0)."""
    number = as_number(value, "mode")
    whole = math.isfinite(number) and number == int(number)
    try:
        return check_mode(int(number) if whole else number)
    except ArcError as err:  # a user's value: a script error, not a bug
        raise ValueProblem(str(err)) from None


@implements("movec")
def _movec(rt, th, pose_via, pose_to, a, v, r, mode):
    via = _pose_target(rt, pose_via, "pose_via")
    to = _pose_target(rt, pose_to, "pose_to")
    try:
        mode = _movec_mode(mode)
        # The circle is checked here, before the arm is claimed, so that every arm
        # refuses collinear or coinciding points with the same message.
        Arc(rt.arm.actual_tcp_pose()[:3], via[:3], to[:3])
    except ArcError as err:
        raise ValueProblem(str(err)) from None
    rt.claim_motion(th)
    rt.arm.movec(via, to, as_number(a, "a"), as_number(v, "v"), as_number(r, "r"), mode)
    yield from _until_done(rt, th)


@implements("path_offset_enable")
def _path_offset_enable(rt, th):
    accepted(rt, "path_offset_enable", "the simulated arm follows its path without offset")


@implements("path_offset_disable")
def _path_offset_disable(rt, th, a):
    as_number(a, "a")


@implements("path_offset_set")
def _path_offset_set(rt, th, offset, type):
    as_vector(offset, "offset", 6)
    as_int(type, "type")
    accepted(rt, "path_offset_set", "the simulated arm follows its path without offset")


@implements("path_offset_get")
def _path_offset_get(rt, th, type):
    as_int(type, "type")
    return Pose([0.0] * 6)


@implements("path_offset_set_alpha_filter")
def _path_offset_set_alpha_filter(rt, th, alpha):
    as_number(alpha, "alpha")


@implements("path_offset_set_max_offset")
def _path_offset_set_max_offset(rt, th, trans_limit, rot_limit):
    as_number(trans_limit, "transLimit")
    as_number(rot_limit, "rotLimit")


# -- optimove, torque control and the rest -------------------------------------------
#: What ``optimovej``'s fractions ``a``, ``v`` in (0, 1] scale [rad/s^2, rad/s]: the
#: fake's choice (the manual gives fractions of the robot's limits, not the limits).
OPTIMOVEJ_LIMITS = (13.96, 3.14)

#: What ``optimovel``'s fractions scale [m/s^2, m/s]: the fake's choice, as above.
OPTIMOVEL_LIMITS = (10.0, 1.0)


def _fraction(value, what: str) -> float:
    fraction = float(as_number(value, what))
    if not 0.0 < fraction <= 1.0:
        raise ValueProblem(f"{what} is a fraction of the robot's limit in (0, 1], not {fraction}")
    return fraction


@implements("optimovej")
def _optimovej(rt, th, goal, a, v, r):
    target = as_pose(goal, "goal")
    if type(goal) is Pose:
        target = rt.arm.inverse_kin(target)
    accel = _fraction(a, "a") * OPTIMOVEJ_LIMITS[0]
    speed = _fraction(v, "v") * OPTIMOVEJ_LIMITS[1]
    rt.claim_motion(th)
    rt.arm.movej(target, accel, speed, 0.0, as_number(r, "r"))
    yield from _until_done(rt, th)


@implements("optimovel")
def _optimovel(rt, th, goal, a, v, r):
    target = _pose_target(rt, goal, "goal")
    accel = _fraction(a, "a") * OPTIMOVEL_LIMITS[0]
    speed = _fraction(v, "v") * OPTIMOVEL_LIMITS[1]
    rt.claim_motion(th)
    rt.arm.movel(target, accel, speed, 0.0, as_number(r, "r"))
    yield from _until_done(rt, th)


@implements("direct_torque")
def _direct_torque(rt, th, torques, friction_comp, viscous_scale, coulomb_scale):
    as_vector(torques, "torques", rt.arm.dof)
    as_bool(friction_comp, "friction_comp")
    for what, value in (("viscous_scale", viscous_scale), ("coulomb_scale", coulomb_scale)):
        if value is not None:
            as_vector(value, what, rt.arm.dof)
    accepted(rt, "direct_torque", "the simulated arm is position-controlled")


@implements("position_deviation_warning")
def _position_deviation_warning(rt, th, enabled, threshold):
    as_bool(enabled, "enabled")
    as_number(threshold, "threshold")
    accepted(rt, "position_deviation_warning", "the simulated arm follows its target exactly")


@implements("reset_revolution_counter")
def _reset_revolution_counter(rt, th, q_near):
    if q_near is not None:
        as_vector(q_near, "qNear", rt.arm.dof)
    accepted(rt, "reset_revolution_counter", "the simulated joints count no revolutions")


@implements("set_pos")
def _set_pos(rt, th, q):
    as_vector(q, "q", rt.arm.dof)
    accepted(rt, "set_pos", "the simulated arm is not teleported")


@implements("set_safety_mode_transition_hardness")
def _set_safety_mode_transition_hardness(rt, th, type):
    as_int(type, "type")
    accepted(rt, "set_safety_mode_transition_hardness", "there is no safety system")


@implements("high_holding_torque_disable")
def _high_holding_torque_disable(rt, th):
    accepted(rt, "high_holding_torque_disable", "the simulated joints have no holding torque")


@implements("screw_driving")
def _screw_driving(rt, th, f, v_limit):
    as_number(f, "f")
    as_number(v_limit, "v_limit")
    accepted(rt, "screw_driving", "the simulated arm has no force control")


@implements("end_screw_driving")
def _end_screw_driving(rt, th):
    pass


# -- Remote TCP and toolpath (mc_*) --------------------------------------------------
def _mc_accepted(rt, name: str) -> int:
    """Warn once that ``name`` has no effect; the id UR would give the queued motion."""
    accepted(rt, name, "the Remote TCP and toolpath motions are not simulated")
    state = rt.states[STATE]
    state.mc_motions += 1
    return state.mc_motions - 1


@implements("mc_initialize")
def _mc_initialize(rt, th, mode, tcp, doc):
    as_int(mode, "mode")
    as_pose(tcp, "tcp")
    as_int(doc, "doc")
    accepted(rt, "mc_initialize", "the Remote TCP and toolpath motions are not simulated")


@implements("mc_add_linear")
def _mc_add_linear(rt, th, pose, a, v, r):
    as_pose(pose, "pose")
    for what, value in (("a", a), ("v", v), ("r", r)):
        as_number(value, what)
    return _mc_accepted(rt, "mc_add_linear")


@implements("mc_add_circular")
def _mc_add_circular(rt, th, pose_via, pose_to, a, v, r, mode):
    as_pose(pose_via, "pose_via")
    as_pose(pose_to, "pose_to")
    for what, value in (("a", a), ("v", v), ("r", r)):
        as_number(value, what)
    _movec_mode(mode)
    return _mc_accepted(rt, "mc_add_circular")


@implements("mc_add_path")
def _mc_add_path(rt, th, path_id, a, v, r):
    as_int(path_id, "path_id")
    for what, value in (("a", a), ("v", v), ("r", r)):
        as_number(value, what)
    return _mc_accepted(rt, "mc_add_path")


@implements("mc_load_path")
def _mc_load_path(rt, th, nc_file, use_feed_rate):
    if type(nc_file) is not str:
        raise ValueProblem("nc_file must be a string (the path of a G-code file)")
    as_bool(use_feed_rate, "useFeedRate")
    return _mc_accepted(rt, "mc_load_path")


@implements("mc_run_motion")
def _mc_run_motion(rt, th, id):
    as_int(id, "id")
    accepted(rt, "mc_run_motion", "the Remote TCP and toolpath motions are not simulated")


@implements("mc_get_target_rtcp_speed")
def _mc_get_target_rtcp_speed(rt, th):
    return 0.0


@implements("mc_set_pcs")
def _mc_set_pcs(rt, th, pcs):
    as_pose(pcs, "pcs")


@implements("mc_set_speed_factor")
def _mc_set_speed_factor(rt, th, s):
    as_number(s, "s")


# -- the manual's names beyond the first tables ------------------------------------
@implements("get_target_tcp_pose_along_path")
def _get_target_tcp_pose_along_path(rt, th):
    """The target TCP pose [m, rad]: the fake applies no path offset or tracking."""
    return Pose(rt.arm.target_tcp_pose())


@implements("get_target_tcp_speed_along_path")
def _get_target_tcp_speed_along_path(rt, th):
    """The TCP speed [m/s, rad/s] (the actual one, as ``get_target_tcp_speed``)."""
    return list(rt.arm.actual_tcp_speed())


#: ``jerk_gain_scaling_set``'s range [-]: a fraction of the default jerk in (0, 1].
JERK_GAIN_RANGE = (0.0, 1.0)


@implements("jerk_gain_scaling_set")
def _jerk_gain_scaling_set(rt, th, gain):
    value = _in_range(gain, "gain", JERK_GAIN_RANGE)
    if value == 0.0:
        raise ValueProblem("gain must be above 0 (a fraction of the default jerk), not 0")
    rt.states[STATE].jerk_gain_scaling = value
    accepted(rt, "jerk_gain_scaling_set", "the simulated arm's profiles are not jerk-limited")


@implements("jerk_gain_scaling_get")
def _jerk_gain_scaling_get(rt, th):
    """The gain ``jerk_gain_scaling_set`` stored (1.0 until then) [-]."""
    return rt.states[STATE].jerk_gain_scaling


#: The motion versions ``motion_version_set`` accepts [-].
MOTION_VERSIONS = (1, 2)


@implements("motion_version_set")
def _motion_version_set(rt, th, version):
    value = as_int(version, "version")
    if value not in MOTION_VERSIONS:
        raise ValueProblem(f"version must be one of {MOTION_VERSIONS}, not {value}")
    rt.states[STATE].motion_version = value


@implements("motion_version_get")
def _motion_version_get(rt, th):
    """The version ``motion_version_set`` stored (1 until then) [-]."""
    return rt.states[STATE].motion_version


@implements("pause_on_error_code")
def _pause_on_error_code(rt, th, code, argument):
    as_int(code, "code")
    if argument is not None:
        as_int(argument, "argument")
    accepted(rt, "pause_on_error_code", "the fake raises no controller error codes")


@implements("tool_wrench_limit_set")
def _tool_wrench_limit_set(rt, th, frame_offset, fx, fy, fz, mx, my, mz):
    as_pose(frame_offset, "frame_offset")
    for what, value in zip(("Fx", "Fy", "Fz", "Mx", "My", "Mz"), (fx, fy, fz, mx, my, mz),
                           strict=True):  # fmt: skip
        if value is not None and as_number(value, what) < 0:
            raise ValueProblem(f"{what} is a limit and cannot be negative, not {value}")
    accepted(rt, "tool_wrench_limit_set", "the simulated arm's accelerations are not limited")


@implements("tool_wrench_limit_disable")
def _tool_wrench_limit_disable(rt, th):
    """Nothing to undo: ``tool_wrench_limit_set`` limits nothing in the fake."""
