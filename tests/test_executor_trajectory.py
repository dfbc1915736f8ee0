"""Time parameterisation: limits, waypoints, rest at both ends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from executor_cases import S1, pivot_plan
from hypothesis import given, settings
from hypothesis import strategies as st

from rrt_inhand.errors import PlanFormatError
from rrt_inhand.execution import plan_waypoints, time_parameterise, trajectory_from_plan


def _check(tr, wp, vmax, amax, rate):
    dt = 1.0 / rate
    assert tr.p.shape == (len(tr), 2) and tr.v.shape == (len(tr), 2)
    assert np.allclose(np.diff(tr.t), dt, rtol=0, atol=1e-12)
    assert np.all(np.linalg.norm(tr.v, axis=1) <= vmax * (1 + 1e-9))
    assert np.all(np.linalg.norm(np.diff(tr.v, axis=0), axis=1) <= amax * dt * (1 + 1e-9))
    assert np.all(np.linalg.norm(np.diff(tr.p, axis=0), axis=1) <= vmax * dt * (1 + 1e-9))
    assert np.allclose(tr.p[0], wp[0], atol=1e-15)
    if len(tr) > 1:
        assert np.allclose(tr.p[-1], wp[-1], atol=1e-15)
    else:  # all one point (repeated waypoints merge within 1e-12 m, chained at most twice)
        assert np.max(np.linalg.norm(wp - wp[0], axis=1)) <= 2e-12
    assert np.all(tr.v[0] == 0) and np.all(tr.v[-1] == 0)
    # The sampled path passes through every waypoint at its time (chord error < amax dt^2).
    for w, tw in zip(wp, tr.waypoint_times, strict=True):
        p = [np.interp(tw, tr.t, tr.p[:, i]) for i in range(2)]
        assert math.dist(p, w) <= amax * dt * dt


@settings(max_examples=60, deadline=None, derandomize=True, database=None)
@given(
    st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=1, max_size=10),
    st.sampled_from([1e-5, 1e-4, 1e-3, 1e-2]),
    st.floats(0.002, 0.05),
    st.floats(0.02, 1.0),
    st.sampled_from([100.0, 250.0, 500.0]),
)
def test_limits_and_waypoints_hold_for_any_polyline(steps, scale, vmax, amax, rate):
    wp = np.cumsum(np.asarray(steps) * scale, axis=0)
    tr = time_parameterise(wp, rate_hz=rate, max_speed=vmax, max_accel=amax)
    _check(tr, wp, vmax, amax, rate)
    assert tr.peak_speed() <= vmax * (1 + 1e-9) and tr.peak_accel() <= amax * (1 + 1e-9)


def test_straight_line_is_a_trapezoid_with_the_expected_duration():
    wp = np.array([[0.0, 0.0], [0.05, 0.0]])
    tr = time_parameterise(wp, rate_hz=250.0, max_speed=0.01, max_accel=0.1)
    a = 0.75 * 0.1  # the profile keeps a quarter of the acceleration for corners
    expected = 0.05 / 0.01 + 0.01 / a
    assert tr.meta["duration_exact"] == pytest.approx(expected, rel=1e-12)
    assert tr.duration == pytest.approx(math.ceil(expected * 250) / 250)
    assert tr.peak_speed() == pytest.approx(0.01)


def test_repeated_and_reversing_waypoints():
    wp = np.array([[0, 0], [0.01, 0], [0.01, 0], [0.0, 0.0], [0.0, 0.01]], dtype=float)
    tr = time_parameterise(wp, max_speed=0.02, max_accel=0.2)
    _check(tr, wp, 0.02, 0.2, 250.0)
    assert tr.waypoint_times[1] == tr.waypoint_times[2]
    # the zero-length segment 1 -> 2 is passed in no time: no sample lies on it
    assert list(np.unique(tr.waypoint_index)) == [0, 2, 3, 4]


def test_single_waypoint_is_one_sample_at_rest():
    tr = time_parameterise(np.array([[0.1, 0.2]]))
    assert len(tr) == 1 and tr.duration == 0.0 and np.all(tr.v == 0)


def test_trajectory_is_frozen():
    tr = time_parameterise(np.array([[0.0, 0.0], [0.01, 0.0]]))
    with pytest.raises(ValueError):
        tr.p[0, 0] = 1.0
    with pytest.raises(AttributeError):
        tr.rate_hz = 10.0


def test_plan_waypoints_are_the_steps_then_final():
    plan = pivot_plan(S1, 85, 80)
    wp = plan_waypoints(plan)
    assert wp.shape == (6, 2)
    assert np.allclose(wp[0], plan["segments"][0]["steps"][0]["gripper_world"])
    assert np.allclose(wp[-1], plan["final"]["gripper_world"])
    tr = trajectory_from_plan(plan, rate_hz=250.0, max_speed=0.01, max_accel=0.1)
    _check(tr, wp, 0.01, 0.1, 250.0)


def test_plan_without_gripper_world_is_a_plan_format_error():
    plan = pivot_plan(S1, 85, 83)
    del plan["segments"][0]["steps"][1]["gripper_world"]
    with pytest.raises(PlanFormatError, match=r"segments\[0\]\.steps\[1\].*gripper_world"):
        plan_waypoints(plan)
    plan = pivot_plan(S1, 85, 83)
    plan["version"] = 2
    with pytest.raises(PlanFormatError, match="version"):
        plan_waypoints(plan)


@pytest.mark.parametrize("bad", [{"max_speed": 0.0}, {"max_accel": -1.0}, {"rate_hz": 0.0}])
def test_bad_limits_are_rejected(bad):
    with pytest.raises(ValueError):
        time_parameterise(np.array([[0.0, 0.0], [0.01, 0.0]]), **bad)
