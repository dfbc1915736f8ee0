"""Anytime local improvement of a solution under the cone oracle (OMPL 2.0.1's optimising
control planners, ``oc.SST`` and ``oc.PDST``, have no constructor in the Python bindings).

A plan is re-expressed per increment ``k`` as the relative position ``u_k`` in ``[0, 1]`` of its
direction inside the margin cone ``[lo + m, hi - m]`` at the increment's own start state
(``m = min_margin``). A *rollout* re-propagates from the start through ``step`` with

    ``u_k = (1 - lam_k) u_ref_k + lam_k u*(x_k)``

where ``u_ref`` is the reference plan's position and ``u*(x)`` the position of the target
direction at the state reached (the least-slip direction inside the margin cone, from a
callable). Every increment's direction thus stays inside the margin cone where it starts. A
rollout is accepted when every state is valid (bounds, ``valid``, a cone of width at least
``2 m``), it ends in the goal region and its total in-hand slip ``sum |d(gx, gy)|`` is smaller.

The search: ``lam = 1`` everywhere (every increment takes the target direction where it
starts: the greedy least-slip plan with the margin; accepted, nothing is left to pull and the
search has converged); else a step-halving line search on one
global ``lam`` (1, then halved after each rejected rollout, kept after an accepted one, whose
plan becomes the new reference); then, level by level, the plan is cut into 2, 4, ... pieces
and each piece gets the same line search (a rollout restarts from the piece's first state). It
stops at convergence (a level gains less than ``rel_tol``), after ``max_levels`` levels, after
``max_rollouts`` or at the deadline. Without a deadline cut the result depends only on the
inputs (same seed, same plan).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from rrt_inhand.planning.ompl.controls import _cone_ok, _increment
from rrt_inhand.planning.ompl.problem import KinoProblem, PlannerOptions
from rrt_inhand.planning.ompl.results import Trajectory, _ro

TargetFn = Callable[[np.ndarray], float]
"""``target(x) -> theta`` (rad): the direction the improvement pulls towards at ``x``."""


@dataclass(frozen=True)
class ImproveOptions:
    """``bisections``: halvings per line search (``bisections + 1`` rollouts at most, finest
    step ``2^-bisections``); ``max_levels``: finest
    level (``2^level`` pieces); ``rel_tol``: a level gaining less than this fraction of the
    slip ends the search; ``max_rollouts`` bounds the work (with the deadline)."""

    bisections: int = 3
    max_levels: int = 1
    rel_tol: float = 1e-3
    max_rollouts: int = 400

    def __post_init__(self) -> None:
        if self.bisections < 1 or self.max_levels < 0 or self.max_rollouts < 1:
            raise ValueError("need bisections >= 1, max_levels >= 0, max_rollouts >= 1")
        if not (math.isfinite(self.rel_tol) and self.rel_tol >= 0.0):
            raise ValueError(f"rel_tol must be >= 0, got {self.rel_tol!r}")


@dataclass(frozen=True)
class Improvement:
    """The improved trajectory and how it went: ``rollouts`` made, ``accepted`` of them,
    ``slip_before`` / ``slip_after`` (m), ``converged`` (else the deadline or the rollout
    budget ended it)."""

    trajectory: Trajectory
    rollouts: int
    accepted: int
    slip_before: float
    slip_after: float
    converged: bool


ImproveProgress = Callable[[int, float, float], None]
"""``progress(rollouts, best_slip m, time_left s)``."""


def relative_positions(traj: Trajectory, margin: float) -> np.ndarray:
    """(K,) position of each direction in its margin cone, in ``[0, 1]``."""
    lo = traj.cone[:, 0] + margin
    hi = traj.cone[:, 1] - margin
    width = hi - lo
    safe = np.where(width > 0.0, width, 1.0)
    return np.clip(np.where(width > 0.0, (traj.theta - lo) / safe, 0.5), 0.0, 1.0)


class _Search:
    def __init__(self, problem: KinoProblem, options: PlannerOptions, target: TargetFn,
                 ref: Trajectory, deadline: float, opts: ImproveOptions,
                 progress: ImproveProgress | None) -> None:
        self.problem = problem
        self.options = replace(options, preferred_weight=0.0, preferred_power=1.0)
        self.m = options.min_margin
        self.target = target
        self.u_ref = relative_positions(ref, self.m)
        self.deadline = deadline
        self.opts = opts
        self.progress = progress
        self.rollouts = 0
        self.accepted = 0
        self._targets: dict[bytes, float] = {}
        self.best = ref
        self.cap = 2 * ref.steps + 16  # increments: guards may shorten some

    def out_of_budget(self) -> bool:
        return self.rollouts >= self.opts.max_rollouts or time.perf_counter() >= self.deadline

    def _u_star(self, x: np.ndarray, lo: float, hi: float) -> float:
        key = x.tobytes()
        th = self._targets.get(key)
        if th is None:
            th = float(self.target(x))
            self._targets[key] = th
        return min(max((th - lo) / (hi - lo), 0.0), 1.0) if hi > lo else 0.5

    def rollout(self, lam: np.ndarray, k0: int = 0) -> Trajectory | None:
        """Re-propagate from increment ``k0`` of the best plan with weights ``lam``; the
        trajectory if valid, in the goal and of less slip, else ``None``."""
        self.rollouts += 1
        b = self.best
        x = b.states[k0]
        states, thetas, deltas, cones, hs, us = (list(b.states[: k0 + 1]), list(b.theta[:k0]),
                                                  list(b.gripper_delta[:k0]), list(b.cone[:k0]),
                                                  list(b.rotation[:k0]), list(self.u_ref[:k0]))
        goal = self.problem.goal
        k = k0
        while float(x[0]) != goal.angle:
            cone = _cone_ok(self.problem, self.options, x)
            if cone is None or k >= self.cap:
                return None
            i = min(k, len(lam) - 1)
            lo, hi = cone[0] + self.m, cone[1] - self.m
            w = float(lam[i])
            u = (1.0 - w) * float(self.u_ref[min(k, len(self.u_ref) - 1)])
            if w > 0.0:
                u += w * self._u_star(x, lo, hi)
            out = _increment(self.problem, self.options, x, cone, min(max(u, 0.0), 1.0))
            if out is None:
                return None
            x, delta, theta, h = out
            states.append(x)
            thetas.append(theta)
            deltas.append(delta)
            cones.append(cone)
            hs.append(h)
            us.append(u)
            k += 1
        if _cone_ok(self.problem, self.options, x) is None or not goal.satisfied(x):
            return None
        traj = Trajectory(_ro(states), _ro(thetas), _ro(np.reshape(deltas, (-1, 2))),
                          _ro(np.reshape(cones, (-1, 2))), _ro(hs), _ro(us),
                          _ro(np.ones(len(us)), np.int64))
        return traj if traj.total_slip < self.best.total_slip else None

    def accept(self, traj: Trajectory) -> None:
        """Make ``traj`` the best plan and the new reference (``lam = 0`` reproduces it)."""
        self.best = traj
        self.u_ref = relative_positions(traj, self.m)
        self.accepted += 1
        if self.progress is not None:
            self.progress(self.rollouts, traj.total_slip, self.deadline - time.perf_counter())

    def raise_lam(self, a: int, b: int) -> bool:
        """Pull increments ``a:b`` towards the target: ``lam = 1`` first, halved after each
        rejected rollout, kept after an accepted one (the gains compound), ``bisections + 1``
        rollouts at most; whether it gained."""
        n = self.best.steps
        if a >= n:
            return False
        gained = False
        trial = 1.0
        for _ in range(self.opts.bisections + 1):
            if self.out_of_budget():
                break
            lam = np.zeros(self.best.steps)
            lam[a:b] = trial
            got = self.rollout(lam, a)
            if got is None:
                trial *= 0.5
                continue
            self.accept(got)
            gained = True
            if trial >= 1.0:
                break
        return gained

    def run(self) -> bool:
        """The search (module docstring); whether it converged."""
        n = self.best.steps
        if n == 0:
            return True
        ones = np.ones(n)
        got = self.rollout(ones)
        if got is not None:
            self.accept(got)
            return True
        self.raise_lam(0, n)
        for level in range(1, self.opts.max_levels + 1):
            before = self.best.total_slip
            pieces = 2 ** level
            n = self.best.steps
            for p in range(pieces):
                if self.out_of_budget():
                    return False
                self.raise_lam(p * n // pieces, (p + 1) * n // pieces)
            if before - self.best.total_slip <= self.opts.rel_tol * before:
                return True
        return True


def improve(problem: KinoProblem, options: PlannerOptions, trajectory: Trajectory,
            target: TargetFn, deadline: float, opts: ImproveOptions | None = None,
            progress: ImproveProgress | None = None) -> Improvement:
    """Improve ``trajectory`` (a solution of ``problem`` planned with ``options``) towards
    ``target`` directions until convergence, the rollout budget or ``deadline``
    (``time.perf_counter()`` seconds). See the module docstring."""
    opts = opts or ImproveOptions()
    search = _Search(problem, options, target, trajectory, deadline, opts, progress)
    converged = search.run()
    return Improvement(search.best, search.rollouts, search.accepted, trajectory.total_slip,
                       search.best.total_slip, converged)
