"""Kinematics.nearest_solution against nearest(flange_solutions(...)): the same bits."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from tools.sim import MODELS
from tools.sim.kinematics import Kinematics

angles = st.floats(-2.0 * math.pi, 2.0 * math.pi, allow_nan=False)
joints = st.lists(angles, min_size=6, max_size=6)
# Wrist-singular and sign-flipped joints as often as ordinary ones: there branches tie.
special = st.sampled_from([0.0, -0.0, math.pi, -math.pi, math.pi / 2, -math.pi / 2])
mixed = st.lists(st.one_of(angles, special), min_size=6, max_size=6)


def bits(answer):
    """An answer with every float as its exact hex text (signed zeros included)."""
    if answer is None:
        return None
    branch, q = answer
    return branch, [value.hex() for value in q]


@settings(max_examples=150, deadline=None)
@given(st.sampled_from(sorted(MODELS)), mixed, st.lists(st.one_of(joints, mixed), max_size=4))
def test_nearest_solution_gives_nearests_answer_bit_for_bit(name, q, nears):
    kin = Kinematics(MODELS[name])
    flange = kin.flange_matrix(q)
    # Near the source, then far away: the hint branch changes between calls.
    for qnear in [q, *nears]:
        expected = kin.nearest(kin.flange_solutions(flange, qnear[5]), qnear)
        assert bits(kin.nearest_solution(flange, qnear[5], qnear)) == bits(expected)


@settings(max_examples=40, deadline=None)
@given(st.sampled_from(sorted(MODELS)), joints, st.floats(1.0, 3.0))
def test_an_unreachable_flange_has_no_nearest_solution(name, q, scale):
    kin = Kinematics(MODELS[name])
    flange = kin.flange_matrix(q)
    flange[:3, 3] *= (
        scale * MODELS[name].reach / max(1e-9, float((flange[:3, 3] ** 2).sum()) ** 0.5)
    )
    expected = kin.nearest(kin.flange_solutions(flange, q[5]), q)
    assert bits(kin.nearest_solution(flange, q[5], q)) == bits(expected)
