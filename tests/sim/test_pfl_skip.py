"""The PFL skip (ContactMonitor.check_joints) against the full check, and its motion bound."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from tools.sim import load_scenario
from tools.sim.capsules import CapsuleLayout
from tools.sim.kinematics import Kinematics
from tools.sim.models import get_model
from tools.sim.pfl import ContactMonitor

SCENARIO = load_scenario("paper_hand")
MODEL = get_model(SCENARIO.model)
KIN = Kinematics(MODEL)
LAYOUT = CapsuleLayout(MODEL, SCENARIO.tool)
STEP = 0.008  # [s]

joints = st.lists(st.floats(-math.pi, math.pi), min_size=6, max_size=6)


def capsules_at(q):
    """Arm capsule ends and radii at ``q`` [rad], straight from the kinematics."""
    starts, ends = LAYOUT.segments(*KIN.dh_frames(q))
    return starts, ends, LAYOUT.radii


@settings(max_examples=60, deadline=None)
@given(joints, joints, st.floats(0.0, 1.0))
def test_no_capsule_end_moves_more_than_the_lever_bound(q0, q1, scale):
    q1 = [a + (b - a) * scale for a, b in zip(q0, q1, strict=True)]
    a0, b0, _ = capsules_at(q0)
    a1, b1, _ = capsules_at(q1)
    moved = max(
        float(np.max(np.linalg.norm(a1 - a0, axis=1))),
        float(np.max(np.linalg.norm(b1 - b0, axis=1))),
    )
    bound = sum(lever * abs(x - y) for lever, x, y in zip(LAYOUT.lever_arms(), q1, q0, strict=True))
    assert moved <= bound + 1e-12


def test_the_lever_bound_is_reached_by_the_base_joint_alone():
    # Turning only the base joint, the tool end, stretched out, moves by nearly lever_1 dq.
    q0 = [0.0, 0.0, 0.0, -math.pi / 2, 0.0, 0.0]
    q1 = [1e-4, *q0[1:]]
    a0, b0, _ = capsules_at(q0)
    a1, b1, _ = capsules_at(q1)
    moved = float(np.max(np.linalg.norm(b1 - b0, axis=1)))
    assert 0.5 * LAYOUT.lever_arms()[0] * 1e-4 < moved <= LAYOUT.lever_arms()[0] * 1e-4


def _walk(seed: int, sigma: float, steps: int):
    """A random joint walk with a drift from the scenario's home over A_up [rad]."""
    rng = np.random.default_rng(seed)
    q = np.array(SCENARIO.q_home, dtype=float)
    drift = rng.normal(0.0, sigma, 6)
    pause = rng.random(steps) < 0.3  # the arm often rests: identical joints
    for k in range(steps):
        if not pause[k]:
            q = q + drift + rng.normal(0.0, sigma, 6)
        yield q.tolist()


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0005, 0.01), st.integers(0, 2**31 - 1))
def test_check_joints_gives_the_full_checks_results_every_step(seed, sigma, window_seed):
    # Two identical operators (a contact makes the hand withdraw: each monitor its own).
    full_operator, skip_operator = SCENARIO.make_operator(seed), SCENARIO.make_operator(seed)
    full = ContactMonitor(full_operator)
    skip = ContactMonitor(skip_operator, LAYOUT.lever_arms())
    trigger = SCENARIO.points["A"]
    resets = np.random.default_rng(window_seed).random(400) < 0.02
    t = 0.0
    for k, q in enumerate(_walk(seed, sigma, 400)):
        t += STEP
        # The operator sees the gripper at A at once: the hand comes onto the path.
        for operator in (full_operator, skip_operator):
            operator.update(t, trigger)
        if resets[k]:
            assert skip.reset_window() == full.reset_window()
        arm = capsules_at(q)
        started_full = full.check(t, *arm)
        started_skip = skip.check_joints(t, q, lambda arm=arm: arm)
        assert started_skip == started_full
        assert skip.touching == full.touching
        assert skip.contacts == full.contacts
        assert skip.window_min_separation == full.window_min_separation
        assert skip.min_separation == full.min_separation


def _turn_base(monitor: ContactMonitor, turn: float, steps: int, start: int = 0) -> None:
    """Turn the base joint from home by ``turn`` [rad] per step, steps ``start + 1..``."""
    for k in range(start + 1, start + steps + 1):
        q = [SCENARIO.q_home[0] + k * turn, *SCENARIO.q_home[1:]]
        monitor.check_joints(k * STEP, q, lambda q=q: capsules_at(q))


def test_an_arm_turning_away_skips_and_reading_the_distance_stops_the_skip():
    skipped = []
    for turn in (0.004, -0.004):  # one way the arm leaves its closest approach
        monitor = ContactMonitor(SCENARIO.make_operator(0), LAYOUT.lever_arms())
        _turn_base(monitor, turn, 100)
        skipped.append(monitor.skipped_steps)
    assert max(skipped) > 20
    turn = 0.004 if skipped[0] > skipped[1] else -0.004
    monitor = ContactMonitor(SCENARIO.make_operator(0), LAYOUT.lever_arms())
    _turn_base(monitor, turn, 100)
    before = monitor.last_distance  # a reader wants every step from now on
    _turn_base(monitor, turn, 20, 100)
    assert monitor.skipped_steps == max(skipped)
    assert monitor.last_distance > before  # evaluated again, further away
