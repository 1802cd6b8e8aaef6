"""The simulated operator: standing humans whose hand goes onto the robot's path.

One truth feeds both the contact model (``body_capsules``) and the camera
(``keypoints_at``): keypoints [m, base frame] of every human at a time [s].

Each human stands in a fixed posture (``standing_keypoints``: anthropometric fractions of
the stature) and either follows keyframes or makes *intrusions*: when the TCP comes within
a trigger radius of a named point, the k-th intrusion draws its parameters from a
generator seeded by (seed, human id, k) only, so two runs whose robots move differently
still meet the same k-th intrusion (the benchmark pairs them). An intrusion moves the palm
from its rest position to a point on a named path segment with a minimum-jerk profile
(peak speed = the reach speed), holds it there, then retracts it the same way; the elbow
and wrist follow by a two-link arm solution. A contact (``withdraw``) cuts the hold short:
the hand retracts at once.

A person reaching over a table bends forward at the hips. With ``max_lean`` > 0 the upper
body (neck, head, shoulders, the other arm hanging from its shoulder) pitches forward
about the hip centre (the pelvis keypoint) with the same minimum-jerk fraction as the
palm, and back on the retract. The angle is the smallest flexion that brings the target
within ``COMFORT_REACH`` of the arm's straight reach (an easy reach, elbow a little bent),
capped at ``max_lean``; it depends only on the target, so only on (seed, k).

Reach data (Pheasant, *Bodyspace*, British adults 19-65, men 5th/50th/95th percentile):
stature 1625/1740/1855 mm; shoulder-grip length (acromion to the centre of the gripped
hand, arm straight) 610/665/715 mm. The model's shoulder-to-palm length,
``(UPPER_ARM_LENGTH + FOREARM_LENGTH + PALM_FRACTION * HAND_LENGTH) * stature`` =
0.381 stature, gives 0.662 m at 1.74 m and 0.706 m at 1.855 m, within 10 mm of the table.
The "arm reach" of about 0.83 m (95th percentile) quoted in safety work is a *forward
grip reach*, measured from the back of the shoulder blades: it adds the shoulder's depth
(about 0.12 m) to the shoulder-grip length, so the model's shoulder-based reach is the
comparable number.

Body radii are the *actual* body's (about the 50th percentile), not a safety envelope:
head 0.10, torso 0.15, shoulder girdle 0.06, upper arm 0.05, forearm 0.04, hand 0.035 [m].
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from protocol.skeleton import REQUIRED_KEYPOINTS, Human
from tools.sim.errors import ScenarioError

# Segment lengths and heights as fractions of the stature (Drillis and Contini's
# proportions, rounded): what a standing posture is built from.
HEAD_CENTRE_HEIGHT = 0.93  # [-] of stature
NECK_HEIGHT = 0.83  # [-]
SHOULDER_HEIGHT = 0.81  # [-]
PELVIS_HEIGHT = 0.53  # [-] hip-joint centre
SHOULDER_HALF_WIDTH = 0.115  # [-] half the biacromial breadth
UPPER_ARM_LENGTH = 0.186  # [-]
FOREARM_LENGTH = 0.146  # [-]
HAND_LENGTH = 0.108  # [-] wrist to fingertip
PALM_FRACTION = 0.45  # [-] of the hand length: wrist to palm centre (the hand keypoint)

#: Radii of the actual body [m] (see the module docstring).
BODY_RADII = {
    "head": 0.10,
    "torso": 0.15,
    "girdle": 0.06,
    "upper_arm": 0.05,
    "forearm": 0.04,
    "hand": 0.035,
}

#: A reach target must stay this far inside the arm's full stretch [m]: a fully straight
#: arm has no elbow direction.
REACH_SLACK = 0.005

#: The trunk leans until the target is this fraction of the straight-arm reach away [-]:
#: anthropometric grip reaches are "easy" reaches, made without a locked elbow.
COMFORT_REACH = 0.9

#: Largest trunk flexion a scenario may ask for [rad] (60 deg): beyond it a standing
#: person no longer reaches forward but bends down.
MAX_TRUNK_FLEXION = math.radians(60.0)

#: Bisection steps of the lean angle: 2^-30 of the range, far below a millimetre.
LEAN_BISECTION_STEPS = 30

#: The trigger re-arms once the TCP is this much farther than the trigger radius [m]:
#: hysteresis, so a TCP hovering at the radius does not fire twice.
REARM_HYSTERESIS = 0.05

#: Shortest reach or retract [s]: keeps a near-zero distance from dividing by zero.
MIN_MOVE_TIME = 0.05

#: Stream tag mixed into every intrusion's seed so other seeded streams never coincide.
INTRUSION_STREAM = 0x1A7


def _unit(vector: np.ndarray, where: str) -> np.ndarray:
    norm = float(np.linalg.norm(vector))
    if norm < 1e-9:
        raise ScenarioError(f"{where}: direction has zero length")
    return vector / norm


def standing_keypoints(
    feet: Sequence[float],
    facing: Sequence[float],
    stature: float = 1.75,
    floor_z: float = -0.75,
    lean: float = 0.0,
) -> dict[str, np.ndarray]:
    """Keypoints [m] of a person standing upright, arms hanging, palms at the thighs.

    feet: [x, y] of the point between the feet [m]; facing: [dx, dy] the way they look;
    stature [m]; floor_z: floor height in the base frame [m] (the table top is z = 0);
    lean [m]: the neck, head and shoulders shifted forward (the pelvis stays).
    """
    forward = np.array([facing[0], facing[1], 0.0], dtype=float)
    forward = _unit(forward, "facing")
    up = np.array([0.0, 0.0, 1.0])
    left = np.cross(up, forward)
    base = np.array([feet[0], feet[1], floor_z], dtype=float)

    def at(height: float, side: float = 0.0, ahead: float = 0.0) -> np.ndarray:
        return base + up * height * stature + left * side * stature + forward * ahead

    keypoints = {
        "head": at(HEAD_CENTRE_HEIGHT, ahead=lean),
        "neck": at(NECK_HEIGHT, ahead=lean),
        "pelvis": at(PELVIS_HEIGHT),
    }
    upper, fore = UPPER_ARM_LENGTH * stature, FOREARM_LENGTH * stature
    palm = PALM_FRACTION * HAND_LENGTH * stature
    for side, sign in (("left", 1.0), ("right", -1.0)):
        shoulder = at(SHOULDER_HEIGHT, sign * SHOULDER_HALF_WIDTH, ahead=lean)
        elbow = shoulder - up * upper
        wrist = elbow - up * fore
        keypoints[f"{side}_shoulder"] = shoulder
        keypoints[f"{side}_elbow"] = elbow
        keypoints[f"{side}_wrist"] = wrist
        keypoints[f"{side}_hand"] = wrist - up * palm
    return keypoints


def arm_chain(
    shoulder: np.ndarray, palm: np.ndarray, upper: float, fore_to_palm: float, forearm: float
) -> tuple[np.ndarray, np.ndarray]:
    """Elbow and wrist [m] of an arm whose palm centre is at ``palm`` (straight wrist).

    The elbow bends downwards (in the plane of the reach and the vertical), as a person
    reaching over a table does. The palm must be within reach (checked by the caller).
    """
    # Plain floats: this runs every control step while a hand moves.
    sx, sy, sz = float(shoulder[0]), float(shoulder[1]), float(shoulder[2])
    rx, ry, rz = float(palm[0]) - sx, float(palm[1]) - sy, float(palm[2]) - sz
    distance = math.sqrt(rx * rx + ry * ry + rz * rz)
    if distance < 1e-9:
        raise ScenarioError("reach: the palm target coincides with the shoulder")
    ux, uy, uz = rx / distance, ry / distance, rz / distance
    distance = min(distance, upper + fore_to_palm - 1e-9)
    # The bend direction: straight down, minus its part along the reach.
    bx, by, bz = uz * ux, uz * uy, -1.0 + uz * uz
    norm = math.sqrt(bx * bx + by * by + bz * bz)
    if norm < 1e-6:  # reaching straight up or down: bend along +x instead
        bx, by, bz = 1.0 - ux * ux, -ux * uy, -ux * uz
        norm = math.sqrt(bx * bx + by * by + bz * bz)
    bx, by, bz = bx / norm, by / norm, bz / norm
    a = (upper * upper - fore_to_palm * fore_to_palm + distance * distance) / (2.0 * distance)
    h = math.sqrt(max(0.0, upper * upper - a * a))
    elbow = np.array([sx + ux * a + bx * h, sy + uy * a + by * h, sz + uz * a + bz * h])
    wrist = elbow + (palm - elbow) * (forearm / fore_to_palm)
    return elbow, wrist


#: Keypoints that pitch with the trunk (the pelvis, hips and legs stay).
UPPER_BODY = ("head", "neck", "left_shoulder", "right_shoulder")


def trunk_rotation(left: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix [-] of a forward trunk flexion by ``angle`` [rad].

    ``left`` is the person's unit left axis (horizontal); a positive angle turns ``up``
    towards ``forward = left x up``.
    """
    c, s = math.cos(angle), math.sin(angle)
    x, y, z = float(left[0]), float(left[1]), float(left[2])
    t = 1.0 - c
    return np.array(
        [
            [c + x * x * t, x * y * t - z * s, x * z * t + y * s],
            [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
            [z * x * t - y * s, z * y * t + x * s, c + z * z * t],
        ]
    )


def leaned_keypoints(
    rest: Mapping[str, np.ndarray], left: np.ndarray, angle: float
) -> dict[str, np.ndarray]:
    """``rest`` with the upper body pitched forward by ``angle`` [rad] about the pelvis.

    Neck, head and shoulders rotate about the pelvis keypoint; each arm's elbow, wrist
    and hand move with their shoulder (the arm keeps hanging). ``left``: unit left axis.
    """
    keypoints = dict(rest)
    if angle == 0.0:
        return keypoints
    rotation = trunk_rotation(left, angle)
    pivot = rest["pelvis"]
    for name in UPPER_BODY:
        keypoints[name] = pivot + rotation @ (rest[name] - pivot)
    for side in ("left", "right"):
        shift = keypoints[f"{side}_shoulder"] - rest[f"{side}_shoulder"]
        for joint in ("elbow", "wrist", "hand"):
            name = f"{side}_{joint}"
            if name in rest:
                keypoints[name] = rest[name] + shift
    return keypoints


def _min_jerk(tau: float) -> float:
    """Minimum-jerk position fraction at normalised time ``tau`` in [0, 1] [-]."""
    tau = min(max(tau, 0.0), 1.0)
    return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))


#: Peak / mean speed of a minimum-jerk move [-]: duration = this * distance / peak speed.
MIN_JERK_PEAK_RATIO = 1.875


@dataclass(frozen=True, slots=True)
class Range:
    """A closed interval sampled uniformly (a fixed value when ``low == high``)."""

    low: float
    high: float

    def draw(self, rng: np.random.Generator) -> float:
        """One uniform sample (always consumes one draw, so streams stay aligned)."""
        value = float(rng.uniform(0.0, 1.0))
        return self.low + (self.high - self.low) * value


@dataclass(frozen=True, slots=True)
class IntrusionSpec:
    """How one human puts a hand on the path (every range drawn per intrusion).

    segment: the two end points [m] of the path segment the palm goes onto;
    u: where on it [-]; offset: added to the target point [m];
    trigger_point [m] and trigger_radius [m]: the TCP coming that close fires;
    delay [s] after the trigger before the hand moves; reach_speed and retract_speed:
    peak palm speeds [m/s]; hold [s]; probability [-] that a trigger makes an intrusion;
    max_lean [rad]: the largest forward trunk flexion of a reach (0: the trunk stays).
    """

    hand: str
    segment: tuple[np.ndarray, np.ndarray]
    u: Range
    offset: np.ndarray
    trigger_point: np.ndarray
    trigger_radius: float
    delay: Range
    reach_speed: Range
    hold: Range
    retract_speed: Range
    probability: float = 1.0
    max_lean: float = 0.0


@dataclass(frozen=True, slots=True)
class IntrusionDraw:
    """The random parameters of the k-th intrusion: a function of (seed, id, k) only."""

    k: int
    happens: bool
    u: float  # [-]
    delay: float  # [s]
    reach_speed: float  # [m/s]
    hold: float  # [s]
    retract_speed: float  # [m/s]

    @classmethod
    def draw(cls, spec: IntrusionSpec, seed: int, human_id: int, k: int) -> IntrusionDraw:
        """Draw the k-th intrusion's parameters from its own generator."""
        rng = np.random.default_rng([INTRUSION_STREAM, seed, human_id, k])
        happens = float(rng.uniform()) < spec.probability
        return cls(
            k,
            happens,
            spec.u.draw(rng),
            spec.delay.draw(rng),
            spec.reach_speed.draw(rng),
            spec.hold.draw(rng),
            spec.retract_speed.draw(rng),
        )


@dataclass(slots=True)
class Intrusion:
    """One intrusion as it happens: times [s], palm points [m], trunk lean [rad].

    The retract (start, origin, duration) and the end are computed once, and again when
    a contact cuts the hold short (``withdraw_at``). ``lean`` is the trunk flexion at the
    target; the trunk follows the palm's minimum-jerk fraction out and back.
    """

    draw: IntrusionDraw
    triggered_at: float
    start: float
    rest: np.ndarray
    target: np.ndarray
    reach_time: float
    lean: float = 0.0
    withdrawn_at: float | None = None
    retract_start: float = 0.0
    retract_origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    retract_lean: float = 0.0
    retract_time: float = 0.0
    end: float = 0.0

    def __post_init__(self) -> None:
        self._plan_retract(self.start + self.reach_time + self.draw.hold, self.target, self.lean)

    def _plan_retract(self, start: float, origin: np.ndarray, lean: float) -> None:
        self.retract_start = start
        self.retract_origin = origin
        self.retract_lean = lean
        distance = float(np.linalg.norm(origin - self.rest))
        self.retract_time = max(
            MIN_MOVE_TIME, MIN_JERK_PEAK_RATIO * distance / self.draw.retract_speed
        )
        self.end = start + self.retract_time

    def withdraw_at(self, t: float) -> None:
        """A contact at ``t`` [s] during the reach or hold: retract from where the palm is."""
        if self.withdrawn_at is None and self.start <= t < self.retract_start:
            origin = self.palm(t).copy()
            lean = self.lean_at(t)
            self.withdrawn_at = t
            self._plan_retract(t, origin, lean)

    def palm(self, t: float) -> np.ndarray:
        """Palm centre at ``t`` [s] [m]."""
        if t <= self.start:
            return self.rest
        if t < self.retract_start:
            fraction = _min_jerk((t - self.start) / self.reach_time)
            return self.rest + (self.target - self.rest) * fraction
        fraction = _min_jerk((t - self.retract_start) / self.retract_time)
        return self.retract_origin + (self.rest - self.retract_origin) * fraction

    def lean_at(self, t: float) -> float:
        """Trunk flexion at ``t`` [s] [rad]."""
        if t <= self.start or self.lean == 0.0 and self.retract_lean == 0.0:
            return 0.0
        if t < self.retract_start:
            return self.lean * _min_jerk((t - self.start) / self.reach_time)
        fraction = _min_jerk((t - self.retract_start) / self.retract_time)
        return self.retract_lean * (1.0 - fraction)


@dataclass(slots=True)
class Keyframes:
    """Keyframed motion: keypoints [m] at times [s], linearly interpolated.

    With ``period`` [s] > 0 the motion repeats; otherwise the last frame is held.
    """

    times: np.ndarray
    frames: list[dict[str, np.ndarray]]
    period: float = 0.0

    def at(self, t: float) -> dict[str, np.ndarray]:
        """Keypoints at ``t`` [s]."""
        if self.period > 0.0:
            t = self.times[0] + math.fmod(t - self.times[0], self.period)
            if t < self.times[0]:
                t += self.period
        if t <= self.times[0]:
            return self.frames[0]
        if t >= self.times[-1]:
            return self.frames[-1]
        i = int(np.searchsorted(self.times, t, side="right")) - 1
        w = (t - self.times[i]) / (self.times[i + 1] - self.times[i])
        a, b = self.frames[i], self.frames[i + 1]
        return {name: a[name] + (b[name] - a[name]) * w for name in a}


@dataclass(slots=True)
class HumanSim:
    """One simulated person: rest keypoints [m] and either intrusions or keyframes."""

    id: int
    rest: dict[str, np.ndarray]
    stature: float = 1.75  # [m]
    intrusions: IntrusionSpec | None = None
    keyframes: Keyframes | None = None
    history: list[Intrusion] = field(default_factory=list)
    next_k: int = 0
    armed: bool = True
    _left: np.ndarray | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        missing = [n for n in REQUIRED_KEYPOINTS if n not in self.rest]
        if missing:
            raise ScenarioError(f"human {self.id}: posture lacks {', '.join(missing)}")
        if self.intrusions is not None:
            spec = self.intrusions
            if spec.hand not in ("left", "right"):
                raise ScenarioError(f"human {self.id}: hand must be left or right")
            for name in (f"{spec.hand}_shoulder", f"{spec.hand}_wrist"):
                if name not in self.rest:
                    raise ScenarioError(f"human {self.id}: posture lacks {name}")
            if not (0.0 <= spec.max_lean <= MAX_TRUNK_FLEXION):
                raise ScenarioError(
                    f"human {self.id}: max_lean {spec.max_lean} rad is outside "
                    f"[0, {MAX_TRUNK_FLEXION:.3f}] rad"
                )
            if spec.max_lean > 0.0 and "pelvis" not in self.rest:
                raise ScenarioError(f"human {self.id}: a leaning reach needs the pelvis")
            limit = self.arm_reach - REACH_SLACK
            for u in (spec.u.low, spec.u.high):
                target = self._target(u)
                lean = self.lean_for(target)
                shoulder = self._shoulder(lean)
                distance = float(np.linalg.norm(target - shoulder))
                if distance > limit:
                    raise ScenarioError(
                        f"human {self.id}: intrusion target at u={u} is {distance:.3f} m "
                        f"from the {spec.hand} shoulder (trunk lean {lean:.2f} rad), "
                        f"beyond the reach {limit:.3f} m"
                    )

    @property
    def upper_arm(self) -> float:
        """Upper-arm length [m]."""
        return UPPER_ARM_LENGTH * self.stature

    @property
    def forearm(self) -> float:
        """Forearm length [m]."""
        return FOREARM_LENGTH * self.stature

    @property
    def palm_offset(self) -> float:
        """Wrist to palm centre [m]."""
        return PALM_FRACTION * HAND_LENGTH * self.stature

    @property
    def arm_reach(self) -> float:
        """Shoulder to palm centre, arm straight [m]."""
        return self.upper_arm + self.forearm + self.palm_offset

    @property
    def left_axis(self) -> np.ndarray:
        """The person's unit left axis [-] (horizontal, from the right shoulder)."""
        if self._left is None:  # the rest posture never changes
            across = self.rest["left_shoulder"] - self.rest["right_shoulder"]
            across = np.array([across[0], across[1], 0.0])
            self._left = _unit(across, f"human {self.id}: shoulders")
        return self._left

    def _shoulder(self, lean: float) -> np.ndarray:
        """The intruding shoulder [m] with the trunk flexed by ``lean`` [rad]."""
        assert self.intrusions is not None
        shoulder = self.rest[f"{self.intrusions.hand}_shoulder"]
        if lean == 0.0:
            return shoulder
        pivot = self.rest["pelvis"]
        return pivot + trunk_rotation(self.left_axis, lean) @ (shoulder - pivot)

    def lean_for(self, target: np.ndarray) -> float:
        """Trunk flexion [rad] that brings ``target`` [m] within the comfortable reach.

        The smallest angle in [0, max_lean] with the shoulder at most
        ``COMFORT_REACH * arm_reach`` from the target (bisection: the distance falls
        while the shoulder swings towards a target ahead of it); ``max_lean`` if none.
        """
        assert self.intrusions is not None
        top = self.intrusions.max_lean
        comfort = COMFORT_REACH * self.arm_reach

        def near(angle: float) -> bool:
            return float(np.linalg.norm(target - self._shoulder(angle))) <= comfort

        if top == 0.0 or near(0.0):
            return 0.0
        if not near(top):
            return top
        low, high = 0.0, top
        for _ in range(LEAN_BISECTION_STEPS):
            middle = 0.5 * (low + high)
            if near(middle):
                high = middle
            else:
                low = middle
        return high

    def _target(self, u: float) -> np.ndarray:
        assert self.intrusions is not None
        a, b = self.intrusions.segment
        return a + (b - a) * u + self.intrusions.offset

    def _rest_palm(self) -> np.ndarray:
        assert self.intrusions is not None
        hand = self.intrusions.hand
        if f"{hand}_hand" in self.rest:
            return self.rest[f"{hand}_hand"]
        wrist, elbow = self.rest[f"{hand}_wrist"], self.rest[f"{hand}_elbow"]
        return wrist + (wrist - elbow) / np.linalg.norm(wrist - elbow) * self.palm_offset

    # -- reacting to the robot -------------------------------------------------------
    def update(self, t: float, tcp: np.ndarray, seed: int) -> None:
        """Fire or re-arm the trigger for the TCP position ``tcp`` [m] at ``t`` [s]."""
        spec = self.intrusions
        if spec is None:
            return
        offset = tcp - spec.trigger_point
        distance = math.sqrt(float(offset @ offset))
        if self.armed:
            if distance <= spec.trigger_radius:
                self.armed = False
                draw = IntrusionDraw.draw(spec, seed, self.id, self.next_k)
                self.next_k += 1
                if draw.happens:
                    rest = self._rest_palm()
                    target = self._target(draw.u)
                    reach_distance = float(np.linalg.norm(target - rest))
                    reach_time = max(
                        MIN_MOVE_TIME, MIN_JERK_PEAK_RATIO * reach_distance / draw.reach_speed
                    )
                    lean = self.lean_for(target)
                    self.history.append(
                        Intrusion(draw, t, t + draw.delay, rest, target, reach_time, lean)
                    )
        elif distance > spec.trigger_radius + REARM_HYSTERESIS and (
            not self.history or t >= self.history[-1].end
        ):
            self.armed = True

    def withdraw(self, t: float) -> None:
        """A contact at ``t`` [s]: the hand of a running intrusion retracts at once."""
        if not self.history:
            return
        self.history[-1].withdraw_at(t)

    def active_intrusion(self, t: float) -> Intrusion | None:
        """The intrusion moving the hand at ``t`` [s], if any."""
        for intrusion in reversed(self.history):
            if intrusion.start <= t < intrusion.end:
                return intrusion
            if intrusion.end <= t:
                return None
        return None

    # -- the truth ---------------------------------------------------------------------
    def keypoints_at(self, t: float) -> dict[str, np.ndarray]:
        """Every keypoint at ``t`` [s] [m] (``t`` no later than the last update)."""
        if self.keyframes is not None:
            return self.keyframes.at(t)
        intrusion = self.active_intrusion(t)
        if intrusion is None or self.intrusions is None:
            return self.rest
        hand = self.intrusions.hand
        palm = intrusion.palm(t)
        fore_to_palm = self.forearm + self.palm_offset
        lean = intrusion.lean_at(t)
        keypoints = leaned_keypoints(self.rest, self.left_axis, lean) if lean else dict(self.rest)
        elbow, wrist = arm_chain(
            keypoints[f"{hand}_shoulder"], palm, self.upper_arm, fore_to_palm, self.forearm
        )
        keypoints[f"{hand}_elbow"] = elbow
        keypoints[f"{hand}_wrist"] = wrist
        keypoints[f"{hand}_hand"] = palm
        return keypoints


def body_capsules(
    keypoints: Mapping[str, np.ndarray],
) -> tuple[list[np.ndarray], list[np.ndarray], list[float]]:
    """Capsules (starts, ends [m], radii [m]) of one human's actual body."""
    starts, ends, radii = [], [], []

    def add(a: np.ndarray, b: np.ndarray, radius: float) -> None:
        starts.append(a)
        ends.append(b)
        radii.append(radius)

    add(keypoints["head"], keypoints["head"], BODY_RADII["head"])
    add(keypoints["neck"], keypoints["pelvis"], BODY_RADII["torso"])
    add(keypoints["left_shoulder"], keypoints["right_shoulder"], BODY_RADII["girdle"])
    for side in ("left", "right"):
        shoulder = keypoints[f"{side}_shoulder"]
        elbow = keypoints[f"{side}_elbow"]
        wrist = keypoints[f"{side}_wrist"]
        add(shoulder, elbow, BODY_RADII["upper_arm"])
        add(elbow, wrist, BODY_RADII["forearm"])
        hand = keypoints.get(f"{side}_hand")
        if hand is not None:
            # The hand keypoint is the palm centre; the capsule runs on to the fingertips.
            add(wrist, wrist + (hand - wrist) / PALM_FRACTION, BODY_RADII["hand"])
    return starts, ends, radii


class Operator:
    """All simulated humans of a scenario, stepped with the robot.

    ``seed`` [-] seeds every intrusion (with the human id and the intrusion index).
    """

    def __init__(self, humans: Sequence[HumanSim], seed: int = 0) -> None:
        ids = [h.id for h in humans]
        if len(set(ids)) != len(ids):
            raise ScenarioError(f"humans: duplicate ids {ids}")
        self.humans = list(humans)
        self.seed = int(seed)
        self.time = -math.inf
        self._by_id = {h.id: h for h in self.humans}
        self._static = all(h.intrusions is None and h.keyframes is None for h in self.humans)
        self._cache_t: float | None = None
        self._cache: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._rest_arrays: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        # Per human: ((intrusion, palm [m], lean [rad]), capsules) of the last moving pose.
        self._owner_rows: dict[int, np.ndarray] = {}
        self._pose_cache: dict[int, tuple[tuple, tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
        # Everybody at rest: one set of capsules serves every such step.
        self._rest_cache: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None = None

    def update(self, t: float, tcp: Sequence[float]) -> None:
        """Advance to ``t`` [s] seeing the TCP at ``tcp`` [m] (fires intrusion triggers)."""
        self.time = t
        point = np.asarray(tcp, dtype=float)
        for human in self.humans:
            human.update(t, point, self.seed)

    def withdraw(self, t: float, human_id: int) -> None:
        """Tell human ``human_id`` that its body touched the robot at ``t`` [s]."""
        human = self._by_id.get(human_id)
        if human is not None:
            human.withdraw(t)
            self._cache_t = None

    def keypoints_at(self, t: float) -> list[tuple[int, dict[str, np.ndarray]]]:
        """(id, keypoints [m]) of every human at ``t`` [s]."""
        return [(h.id, h.keypoints_at(t)) for h in self.humans]

    def humans_at(self, t: float) -> tuple[Human, ...]:
        """The humans at ``t`` [s] as ``protocol.skeleton.Human`` records."""
        return tuple(
            Human(hid, {k: tuple(float(c) for c in v) for k, v in kps.items()})
            for hid, kps in self.keypoints_at(t)
        )

    def body_capsules(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every body capsule at ``t`` [s]: starts, ends (Nx3) [m], radii (N) [m], owner ids."""
        if self._cache is not None and (self._static or self._cache_t == t):
            return self._cache
        moving = any(
            h.keyframes is not None or h.active_intrusion(t) is not None for h in self.humans
        )
        if not moving and self._rest_cache is not None:
            return self._rest_cache
        starts, ends, radii, owners = [], [], [], []
        for human in self.humans:
            a, b, r = self._human_capsules(human, t)
            starts.append(a)
            ends.append(b)
            radii.append(r)
            owners.append(self._owners(human.id, len(r)))
        if not self.humans:
            empty = np.zeros((0, 3))
            self._cache = (empty, empty, np.zeros(0), np.zeros(0, dtype=int))
        elif len(self.humans) == 1:
            self._cache = (starts[0], ends[0], radii[0], owners[0])
        else:
            self._cache = (
                np.vstack(starts),
                np.vstack(ends),
                np.concatenate(radii),
                np.concatenate(owners),
            )
        self._cache_t = t
        if not moving:
            self._rest_cache = self._cache
        return self._cache

    def _owners(self, human_id: int, count: int) -> np.ndarray:
        """``count`` copies of ``human_id`` (kept: a human's capsule count is fixed)."""
        owners = self._owner_rows.get(human_id)
        if owners is None or len(owners) != count:
            owners = np.full(count, human_id)
            owners.flags.writeable = False  # shared by every step's result
            self._owner_rows[human_id] = owners
        return owners

    def _human_capsules(
        self, human: HumanSim, t: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One human's capsules: the rest set, with the intruding arm's three replaced."""
        if human.keyframes is not None:
            a, b, r = body_capsules(human.keyframes.at(t))
            return np.array(a), np.array(b), np.array(r)
        rest = self._rest_arrays.get(human.id)
        if rest is None:
            a, b, r = body_capsules(human.rest)
            rest = (np.array(a), np.array(b), np.array(r))
            self._rest_arrays[human.id] = rest
        intrusion = human.active_intrusion(t)
        if intrusion is None or human.intrusions is None:
            return rest
        # The capsules depend on t only through the palm and the trunk lean: while both
        # hold still (the hand on the path), the same arrays serve every step.
        palm = intrusion.palm(t)
        lean = intrusion.lean_at(t)
        key = (intrusion, palm.tolist(), lean)
        kept = self._pose_cache.get(human.id)
        if kept is not None and kept[0][0] is intrusion and kept[0][1:] == key[1:]:
            return kept[1]
        capsules = self._moving_capsules(human, t, intrusion, palm, lean, rest)
        self._pose_cache[human.id] = (key, capsules)
        return capsules

    def _moving_capsules(
        self,
        human: HumanSim,
        t: float,
        intrusion: Intrusion,
        palm: np.ndarray,
        lean: float,
        rest: tuple[np.ndarray, np.ndarray, np.ndarray],
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One intruding human's capsules at ``t`` [s] (palm [m], lean [rad] at ``t``)."""
        assert human.intrusions is not None
        if lean != 0.0:
            # The whole upper body moves: rebuild every capsule from the keypoints.
            a, b, r = body_capsules(human.keypoints_at(t))
            return np.array(a), np.array(b), rest[2]
        hand = human.intrusions.hand
        shoulder = human.rest[f"{hand}_shoulder"]
        elbow, wrist = arm_chain(
            shoulder, palm, human.upper_arm, human.forearm + human.palm_offset, human.forearm
        )
        starts, ends = rest[0].copy(), rest[1].copy()
        # Rows of that side in body_capsules' order: upper arm, forearm, hand.
        row = 3 if hand == "left" else 3 + (3 if "left_hand" in human.rest else 2)
        ends[row] = elbow
        starts[row + 1], ends[row + 1] = elbow, wrist
        if f"{hand}_hand" in human.rest:
            starts[row + 2], ends[row + 2] = wrist, wrist + (palm - wrist) / PALM_FRACTION
        return starts, ends, rest[2]

    def intrusion_count(self) -> int:
        """How many intrusions have started or are scheduled so far [-]."""
        return sum(len(h.history) for h in self.humans)

    def intrusions(self) -> list[tuple[int, Intrusion]]:
        """(human id, intrusion) for every intrusion so far, in order per human."""
        return [(h.id, i) for h in self.humans for i in h.history]
