"""The control map: ``u`` in [0, 1] to a direction inside the cone at the increment's own start
state (margin, preferred-direction mixing, goal landing), the validity-with-cone check, and
:func:`replay` of controls through ``step`` exactly as the propagator applies them."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from rrt_inhand.planning.ompl.problem import _TWO_PI, KinoProblem, PlannerOptions, _frozen_vector
from rrt_inhand.planning.ompl.results import Trajectory, _ro


def _interval(cone: Any) -> tuple[float, float] | None:
    """``(lo, hi)`` floats from a cone value (tuple or object with lo/hi), or ``None``."""
    if cone is None:
        return None
    if hasattr(cone, "lo"):
        return float(cone.lo), float(cone.hi)
    lo, hi = cone
    return float(lo), float(hi)


def _clamp_direction(p: float, lo: float, hi: float) -> float:
    """Direction ``p`` (rad) moved into ``[lo, hi]``: its branch in ``[lo, lo + 2 pi)`` if that
    lies in the interval, else the circularly nearer edge."""
    q = lo + math.fmod(p - lo, _TWO_PI)
    if q < lo:
        q += _TWO_PI
    if q <= hi:
        return q
    return hi if q - hi <= lo + _TWO_PI - q else lo


def _increment(
    problem: KinoProblem,
    options: PlannerOptions,
    x: np.ndarray,
    cone: tuple[float, float],
    u: float,
) -> tuple[np.ndarray, np.ndarray, float, float] | None:
    """One increment from state ``x`` with control ``u``; ``cone`` is ``problem.cone(x)``.

    Returns ``(x_next, gripper_delta, theta, h)`` or ``None`` if ``x`` is on the goal angle
    (motions stop there). An increment crossing the goal angle is shortened to land on it.
    """
    goal = problem.goal.angle
    phi = float(x[0])
    if phi == goal:
        return None
    lo, hi = cone
    m = options.min_margin
    lo_u, hi_u = lo + m, hi - m
    if hi_u < lo_u:  # only reachable when the validity check was bypassed
        lo_u = hi_u = 0.5 * (lo + hi)
    theta = lo_u + u * (hi_u - lo_u)
    w = options.preferred_weight
    if w > 0.0:
        p = _clamp_direction(float(problem.preferred(x)), lo_u, hi_u)
        k = options.preferred_power
        if k > 1.0 and hi_u > lo_u:
            # concentrate the samples near p with a strictly increasing map of u (distinct u
            # must give distinct directions: the propagator log is keyed by result state)
            a = (p - lo_u) / (hi_u - lo_u)
            if u <= a:
                v = a - a * ((a - u) / a) ** k if a > 0.0 else 0.0
            else:
                v = a + (1.0 - a) * ((u - a) / (1.0 - a)) ** k
            # a small uniform share keeps the map injective in floating point too
            theta = lo_u + (1e-3 * u + (1.0 - 1e-3) * v) * (hi_u - lo_u)
        theta = (1.0 - w) * theta + w * p
    theta = min(max(theta, lo_u), hi_u)
    h = options.max_step
    x_next, delta = problem.step(x, theta, h)
    x_next = np.array(x_next, dtype=float)
    phi_next = float(x_next[0])
    if phi_next == goal or (phi_next > goal) != (phi > goal):
        h = h * abs(goal - phi) / abs(phi_next - phi)
        x_next, delta = problem.step(x, theta, h)
        x_next = np.array(x_next, dtype=float)
        if abs(float(x_next[0]) - goal) > 1e-9:
            raise ValueError("step() must change phi by exactly +-h (goal landing failed)")
        x_next[0] = goal
    delta = np.array(delta, dtype=float)
    if x_next.shape != x.shape or delta.shape != (2,):
        raise ValueError(
            f"step() must return (x_next {x.shape}, gripper_delta (2,)), got {x_next.shape}, {delta.shape}"
        )
    x_next.setflags(write=False)
    delta.setflags(write=False)
    return x_next, delta, theta, h


def _cone_ok(problem: KinoProblem, options: PlannerOptions, x: np.ndarray):
    """The cone at ``x`` if ``x`` is a valid state (bounds, ``valid``, cone of width at least
    ``2 min_margin``), else ``None``. On the goal angle motions end, so no width is asked for
    there."""
    for v, lo, hi in zip(x.tolist(), problem._lower_t, problem._upper_t, strict=True):
        if not lo <= v <= hi:  # also rejects NaN
            return None
    if problem.valid is not None and not problem.valid(x):
        return None
    cone = _interval(problem.cone(x))
    if cone is None:
        return None
    if cone[1] - cone[0] < 2.0 * options.min_margin and float(x[0]) != problem.goal.angle:
        return None
    return cone


def replay(
    problem: KinoProblem,
    options: PlannerOptions,
    controls_u: Sequence[float],
    controls_increments: Sequence[int],
    start: np.ndarray | None = None,
) -> Trajectory:
    """Apply controls ``(u, increments)`` from ``start`` (default ``problem.start``) through
    ``problem.step`` exactly as the planner's propagator does.

    Raises ``ValueError`` if a state on the way is invalid or a control runs past the goal
    angle.
    """
    x = _frozen_vector("start", problem.start if start is None else start)
    states, thetas, deltas, cones, hs = [x], [], [], [], []
    for u, k in zip(controls_u, controls_increments, strict=True):
        for _ in range(int(k)):
            cone = _cone_ok(problem, options, x)
            if cone is None:
                raise ValueError(f"invalid state {x.tolist()} during replay")
            out = _increment(problem, options, x, cone, float(u))
            if out is None:
                raise ValueError("control continues past the goal angle")
            x, delta, theta, h = out
            states.append(x)
            thetas.append(theta)
            deltas.append(delta)
            cones.append(cone)
            hs.append(h)
    if _cone_ok(problem, options, x) is None:
        raise ValueError(f"invalid final state {x.tolist()} during replay")
    return Trajectory(
        states=_ro(states),
        theta=_ro(thetas),
        gripper_delta=_ro(np.reshape(deltas, (-1, 2))),
        cone=_ro(np.reshape(cones, (-1, 2))),
        rotation=_ro(hs),
        controls_u=_ro(list(controls_u)),
        controls_increments=_ro(list(controls_increments), np.int64),
    )

