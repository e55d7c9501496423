"""The move-time metric: the profile formula, vectorisation, and the metric axioms."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from attention.planning import ProfileMetric, axis_time, move_time_matrix

pytestmark = pytest.mark.ideal_only("builds no servo")

# Subnormal angles are not poses a head can tell apart (sqrt(5e-324 / a) underflows to 0).
pose = st.tuples(st.floats(-3, 3, allow_subnormal=False), st.floats(-2, 2, allow_subnormal=False))
metrics = st.builds(
    ProfileMetric,
    st.floats(0.1, 10), st.floats(0.1, 50), st.floats(0.1, 10), st.floats(0.1, 50),
    st.sampled_from([0.0, 0.05, 0.3]),
    pan_excess=st.sampled_from([0.0, 0.02]), tilt_excess=st.sampled_from([0.0, 0.1]))


def test_axis_time_matches_the_reference_formula():
    v, a = 2.0, 8.0
    # triangle below v^2/a = 0.5 rad, trapezoid above; continuous at the switch
    assert axis_time(0.0, v, a) == 0.0
    assert axis_time(0.125, v, a) == pytest.approx(2 * math.sqrt(0.125 / 8))
    assert axis_time(0.5, v, a) == pytest.approx(2 * v / a)
    assert axis_time(0.5 - 1e-12, v, a) == pytest.approx(2 * v / a)
    assert axis_time(2.0, v, a) == pytest.approx(2.0 / 2 + 2 / 8)


def test_reference_example_in_register_units():
    # dynamixel.md: D = 1024 pulses (90 deg), V = 100, A = 20 -> 975 ms.
    rad_per_pulse = 2 * math.pi / 4096
    v = 100 * 0.229 * 2 * math.pi / 60            # rev/min units of 0.229
    a = 20 * 214.577 * 2 * math.pi / 3600         # rev/min^2 units of 214.577
    t = float(axis_time(1024 * rad_per_pulse, v, a))
    assert t == pytest.approx(0.975, abs=0.01)


def test_slower_joint_decides_and_excess_only_for_real_moves():
    m = ProfileMetric(2.0, 8.0, 1.0, 2.0, excess=0.1)
    a, b = np.array([0.0, 0.0]), np.array([1.0, 1.0])
    t_pan = float(axis_time(1.0, 2.0, 8.0))
    t_tilt = float(axis_time(1.0, 1.0, 2.0))
    assert m(a, b) == pytest.approx(max(t_pan, t_tilt) + 0.1)
    assert m(a, a) == 0.0
    M = m.matrix(np.array([a, b]), np.array([a, b]))
    assert M[0, 0] == 0.0 and M[1, 1] == 0.0
    assert M[0, 1] == pytest.approx(m(a, b))


def test_per_joint_excess_and_from_model():
    class Model:                      # the attribute names of attention.movetime.MoveTimeModel
        pan_velocity, pan_acceleration = 2.0, 8.0
        tilt_velocity, tilt_acceleration = 1.0, 4.0
        pan_excess, tilt_excess = 0.05, 0.2

    m = ProfileMetric.from_model(Model())
    t_pan = float(axis_time(0.4, 2.0, 8.0))
    assert m((0, 0), (0.4, 0)) == pytest.approx(t_pan + 0.05)            # tilt does not move
    assert m((0, 0), (0.4, 0.01)) == pytest.approx(
        max(t_pan + 0.05, float(axis_time(0.01, 1.0, 4.0)) + 0.2))


def test_infinite_limits_and_validation():
    assert ProfileMetric(2.0, math.inf, 2.0, math.inf)((0, 0), (1, 0)) == pytest.approx(0.5)
    assert ProfileMetric(math.inf, 8.0, math.inf, 8.0)((0, 0), (2, 0)) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        ProfileMetric(0.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError):
        ProfileMetric(math.inf, math.inf, 1.0, 1.0)
    with pytest.raises(ValueError):
        ProfileMetric(1.0, 1.0, 1.0, 1.0, excess=-1.0)


def test_matrix_for_plain_callables():
    m = ProfileMetric(2.0, 8.0, 2.0, 8.0)
    A = np.array([[0.0, 0.0], [0.3, -0.2], [1.0, 0.5]])
    assert np.allclose(move_time_matrix(lambda a, b: m(a, b), A, A), m.matrix(A, A))


@settings(max_examples=300, deadline=None)
@given(metrics, pose, pose, pose)
def test_metric_axioms(m, p, q, r):
    p, q, r = np.array(p), np.array(q), np.array(r)
    assert m(p, p) == 0.0
    assert m(p, q) == pytest.approx(m(q, p), abs=1e-12)
    if not np.array_equal(p, q):
        assert m(p, q) > 0
    assert m(p, r) <= m(p, q) + m(q, r) + 1e-9


@settings(max_examples=200, deadline=None)
@given(st.floats(0.1, 10), st.floats(0.1, 50), st.floats(0, 5), st.floats(0, 5))
def test_axis_time_is_monotone_and_subadditive(v, a, x, y):
    tx, ty, txy = (float(axis_time(d, v, a)) for d in (x, y, x + y))
    assert txy <= tx + ty + 1e-9
    assert txy >= max(tx, ty) - 1e-12
