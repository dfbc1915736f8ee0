"""Generic OMPL kinodynamic planning over (object angle, grasp offset) states.

The mechanics plug in through three callables (see :class:`KinoProblem`):

- ``cone(x) -> (lo, hi) | None``: the (robust) motion cone at state ``x``, radians, world
  frame, ``lo`` in ``(-pi, pi]``, ``hi >= lo``; ``None`` means the state is invalid. Objects
  with ``.lo``/``.hi`` attributes (``contact_modes.cones.Cone``) are accepted too.
- ``step(x, theta, h) -> (x_next, gripper_delta)``: forward kinematics of one increment of
  object rotation ``h`` (rad, ``0 < h <= 1 deg``) with the gripper translating in the world
  direction ``theta`` (rad); ``gripper_delta`` is that translation (m, world frame, shape (2,)).
  ``x_next[0]`` must be ``x[0] +- h`` (the mode's rotation sign).
- ``valid(x) -> bool`` (optional): extra validity (grasp inside the polygon, no penetration).

State ``x = (phi, gx, gy, ...)``: object angle ``phi`` (rad), object-frame grasp offset
``(gx, gy)`` (m), optional further dimensions; every dimension has bounds.

How the oracle drives OMPL (ARCHITECTURE.md, "OMPL 2.0.1 from Python"): OMPL's
``ControlSampler`` cannot be subclassed from Python, so the control is ``u`` in ``[0, 1]`` plus
an integer number of increments (the OMPL duration, propagation step size 1). OMPL calls the
propagator once per increment, and the propagator maps ``u`` to the direction
``theta = lo' + u (hi' - lo')`` of the cone at *that increment's own start state*
(``[lo', hi'] = [lo + m, hi - m]`` with the margin option ``m``), optionally mixed with a
preferred direction. OMPL's uniform control sampler therefore samples exactly the cone, and
every increment's direction lies in the cone where it starts. An increment that would cross
the goal angle is shortened to land on it exactly; increments from a state on the goal angle
are invalid, so motions stop there.

OMPL's tree edges carry no control: the propagator keeps a log keyed by result state, from
which :class:`Tree` edges and the solution are recovered; the solution is then replayed
through ``step`` (:func:`replay`) so it is exact, not OMPL's interpolation.

OMPL sees scaled states ``z = (x - lower) / scale`` (``scale`` defaults to ``upper - lower``,
the unit cube), so its Euclidean metric and the KPIECE1/EST projection cells weigh angle and
grasp by ``scale``; callables always see physical ``x``.

Seeding: ``ompl.util.RNG.setSeed`` is called before any OMPL object of a solve is made, and
every OMPL object is made fresh per solve. ``RNG.setSeed`` re-seeds OMPL's seed generator
even after sampling started (it then logs a spurious error, which is silenced), so repeated
solves with the same seed in one process give bit-identical trees and plans (measured; see
``tests/test_ompl_backend.py``), as does a fresh process. A time limit makes a result depend
on the machine's speed; for reproducible results bound the iterations.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np
from ompl import base as ob
from ompl import control as oc
from ompl import util as ou

from rrt_inhand.errors import NoPlanFound

__all__ = [
    "ConeFn",
    "GoalSpec",
    "KinoProblem",
    "PLANNERS",
    "PlanResult",
    "PlanStats",
    "PlannerOptions",
    "PreferredFn",
    "StepFn",
    "Trajectory",
    "Tree",
    "ValidFn",
    "plan",
    "replay",
]

ConeFn = Callable[[np.ndarray], Any]
"""``cone(x) -> (lo, hi) | None`` (rad), or an object with ``lo``/``hi`` attributes."""
StepFn = Callable[[np.ndarray, float, float], tuple[np.ndarray, np.ndarray]]
"""``step(x, theta, h) -> (x_next, gripper_delta (2,) m)``; ``theta``, ``h`` in rad."""
ValidFn = Callable[[np.ndarray], bool]
"""``valid(x) -> bool``: extra state validity."""
PreferredFn = Callable[[np.ndarray], float]
"""``preferred(x) -> theta`` (rad): e.g. the least-slip direction inside the cone at ``x``."""

PLANNERS = ("rrt", "kpiece", "est")
"""Planner names accepted by :class:`PlannerOptions` (``oc.RRT``, ``oc.KPIECE1``, ``oc.EST``)."""

_TWO_PI = 2.0 * math.pi
_ONE_DEG = math.pi / 180.0
# OMPL solve() entry points: RRT and EST bind solve(PlannerTerminationCondition), KPIECE1 only
# inherits Planner.solve(callable, checkInterval).
_PLANNER_CLASSES: dict[str, tuple[type, bool]] = {
    "rrt": (oc.RRT, True),
    "kpiece": (oc.KPIECE1, False),
    "est": (oc.EST, True),
}


# --------------------------------------------------------------------------- problem ------
@dataclass(frozen=True)
class GoalSpec:
    """Goal region: object angle within a tolerance, optionally the grasp offset too.

    ``angle`` (rad) target ``phi``; ``angle_tolerance`` (rad, > 0, default 0.5 deg);
    ``grasp`` optional target ``(gx, gy)`` (m, object frame) compared with ``x[1:3]``;
    ``grasp_tolerance`` (m, > 0) radius around it.
    """

    angle: float
    angle_tolerance: float = math.radians(0.5)
    grasp: tuple[float, float] | None = None
    grasp_tolerance: float = 0.002

    def __post_init__(self) -> None:
        if not math.isfinite(self.angle):
            raise ValueError(f"goal angle must be finite, got {self.angle!r}")
        if not (math.isfinite(self.angle_tolerance) and self.angle_tolerance > 0.0):
            raise ValueError(f"angle_tolerance must be > 0 rad, got {self.angle_tolerance!r}")
        if not (math.isfinite(self.grasp_tolerance) and self.grasp_tolerance > 0.0):
            raise ValueError(f"grasp_tolerance must be > 0 m, got {self.grasp_tolerance!r}")
        if self.grasp is not None:
            g = tuple(float(v) for v in self.grasp)
            if len(g) != 2 or not all(math.isfinite(v) for v in g):
                raise ValueError(f"goal grasp must be two finite numbers, got {self.grasp!r}")
            object.__setattr__(self, "grasp", g)

    def distance(self, x: np.ndarray) -> float:
        """Normalised distance of state ``x`` to the goal: ``max(|dphi| / angle_tolerance,
        |dgrasp| / grasp_tolerance)``; the goal is satisfied iff it is ``<= 1``."""
        d = abs(float(x[0]) - self.angle) / self.angle_tolerance
        if self.grasp is not None:
            dg = math.hypot(float(x[1]) - self.grasp[0], float(x[2]) - self.grasp[1])
            d = max(d, dg / self.grasp_tolerance)
        return d

    def satisfied(self, x: np.ndarray) -> bool:
        """Whether state ``x`` lies in the goal region."""
        return self.distance(x) <= 1.0


def _frozen_vector(name: str, value: Any) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.ndim != 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 1-D vector, got {value!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class KinoProblem:
    """A single-mode kinodynamic planning problem for :func:`plan`.

    ``start``, ``lower``, ``upper``: state vectors of dimension ``n >= 3`` (``phi`` rad,
    grasp offset m, ...); ``lower < upper`` per dimension and the start and the goal angle
    inside the bounds. ``cone``, ``step``, ``valid``, ``preferred``: see the module docstring.
    The callables receive read-only float arrays and must be deterministic.
    ``scale`` (n,) optional, in state units (rad, m): the change of each coordinate that counts
    as distance 1 in the planner's metric; the KPIECE1/EST projection has cells of
    ``scale / projection_cells``. Default ``upper - lower``. Choose it so that meaningful
    changes of angle and grasp weigh alike (e.g. the angle range and the size of the region the
    grasp may reach).
    """

    start: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    cone: ConeFn
    step: StepFn
    goal: GoalSpec
    valid: ValidFn | None = None
    preferred: PreferredFn | None = None
    scale: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name in ("start", "lower", "upper"):
            object.__setattr__(self, name, _frozen_vector(name, getattr(self, name)))
        if self.scale is None:
            object.__setattr__(self, "scale", _frozen_vector("scale", self.upper - self.lower))
        else:
            object.__setattr__(self, "scale", _frozen_vector("scale", self.scale))
        n = self.start.shape[0]
        if n < 3:
            raise ValueError(f"state dimension must be >= 3 (phi, gx, gy), got {n}")
        if self.lower.shape != (n,) or self.upper.shape != (n,):
            raise ValueError(f"lower and upper must have shape ({n},)")
        if not np.all(self.lower < self.upper):
            raise ValueError(f"need lower < upper per dimension, got {self.lower}, {self.upper}")
        if self.scale.shape != (n,) or not np.all(self.scale > 0.0):
            raise ValueError(f"scale must be {n} positive numbers, got {self.scale}")
        if not np.all((self.lower <= self.start) & (self.start <= self.upper)):
            raise ValueError(f"start {self.start} outside the bounds")
        if not isinstance(self.goal, GoalSpec):
            raise ValueError(f"goal must be a GoalSpec, got {type(self.goal).__name__}")
        if not self.lower[0] <= self.goal.angle <= self.upper[0]:
            raise ValueError(f"goal angle {self.goal.angle} outside the phi bounds")
        for name in ("cone", "step"):
            if not callable(getattr(self, name)):
                raise ValueError(f"{name} must be callable")
        for name in ("valid", "preferred"):
            f = getattr(self, name)
            if f is not None and not callable(f):
                raise ValueError(f"{name} must be callable or None")
        # plain-float bounds for the hot validity check
        object.__setattr__(self, "_lower_t", tuple(self.lower.tolist()))
        object.__setattr__(self, "_upper_t", tuple(self.upper.tolist()))

    @property
    def dim(self) -> int:
        """State dimension ``n``."""
        return int(self.start.shape[0])


@dataclass(frozen=True)
class PlannerOptions:
    """Planner settings.

    - ``planner``: one of :data:`PLANNERS`.
    - ``seed``: int >= 0 (OMPL gets ``seed + 1``; OMPL rejects 0).
    - ``max_step``: increment of object rotation ``h`` (rad, ``0 < h <= 1 deg``).
    - ``min_increments``, ``max_increments``: control duration range (increments per motion).
    - ``time_limit`` (s) and ``max_iterations`` (planner iterations, ``None`` = unbounded):
      the budget, shared by all solutions collected.
    - ``goal_bias``: RRT's probability of extending toward a goal sample.
    - ``min_margin`` (rad, >= 0): directions keep this distance from both cone edges; states
      whose cone is narrower than ``2 min_margin`` are invalid.
    - ``preferred_weight`` in ``[0, 1]``: mixing weight ``w`` of the problem's preferred
      direction, ``theta = (1 - w) (lo' + u (hi' - lo')) + w p`` with ``p`` the preferred
      direction clamped into ``[lo', hi']`` (needs ``KinoProblem.preferred``).
    - ``preferred_power`` >= 1: with a preferred direction, first map ``u`` through a strictly
      increasing power law that crowds samples near ``p`` (at relative position ``a`` in the
      cone: ``v = a + (1 - a) ((u - a) / (1 - a))^k`` above ``a``, mirrored below) while still
      covering the cone; 1 = uniform.
    - ``solutions``: keep growing the tree until this many solutions are found (``None``: until
      the budget ends) and return the one with the largest least margin.
    - ``projection_cells``: cells per ``KinoProblem.scale`` along each of (phi, gx, gy) in the
      projection used by KPIECE1 and EST.
    """

    planner: str = "rrt"
    seed: int = 0
    max_step: float = _ONE_DEG
    min_increments: int = 1
    max_increments: int = 10
    time_limit: float = 10.0
    max_iterations: int | None = None
    goal_bias: float = 0.05
    min_margin: float = 0.0
    preferred_weight: float = 0.0
    preferred_power: float = 1.0
    solutions: int | None = 1
    projection_cells: int = 10

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {self.planner!r}")
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**32 - 1):
            raise ValueError(f"seed must be an int in [0, 2**32 - 2], got {self.seed!r}")
        if not (0.0 < self.max_step <= _ONE_DEG * (1.0 + 1e-12)):
            raise ValueError(f"max_step must be in (0, 1 deg] (rad), got {self.max_step!r}")
        if not (1 <= self.min_increments <= self.max_increments):
            raise ValueError("need 1 <= min_increments <= max_increments")
        if not (math.isfinite(self.time_limit) and self.time_limit > 0.0):
            raise ValueError(f"time_limit must be > 0 s, got {self.time_limit!r}")
        if self.max_iterations is not None and self.max_iterations < 1:
            raise ValueError(f"max_iterations must be >= 1 or None, got {self.max_iterations}")
        if not 0.0 <= self.goal_bias <= 1.0:
            raise ValueError(f"goal_bias must be in [0, 1], got {self.goal_bias!r}")
        if not (math.isfinite(self.min_margin) and self.min_margin >= 0.0):
            raise ValueError(f"min_margin must be >= 0 rad, got {self.min_margin!r}")
        if not (math.isfinite(self.preferred_power) and self.preferred_power >= 1.0):
            raise ValueError(f"preferred_power must be >= 1, got {self.preferred_power!r}")
        if not 0.0 <= self.preferred_weight <= 1.0:
            raise ValueError(f"preferred_weight must be in [0, 1], got {self.preferred_weight}")
        if self.solutions is not None and self.solutions < 1:
            raise ValueError(f"solutions must be >= 1 or None, got {self.solutions}")
        if self.projection_cells < 1:
            raise ValueError(f"projection_cells must be >= 1, got {self.projection_cells}")


# --------------------------------------------------------------------------- results ------
def _ro(a: Any, dtype: type = float) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Trajectory:
    """The increments of a plan, replayed exactly through ``step``.

    ``states`` (K+1, n): state at the start of each increment, then the final state.
    ``theta`` (K,) rad: gripper direction of each increment (world frame).
    ``gripper_delta`` (K, 2) m: gripper translation of each increment (world frame).
    ``cone`` (K, 2) rad: ``[lo, hi]`` of the cone at each increment's start state.
    ``rotation`` (K,) rad: object rotation of each increment (``max_step``, shorter when
    landing on the goal angle).
    ``controls_u`` (M,), ``controls_increments`` (M,): the OMPL controls (``u`` in [0, 1],
    number of increments) that generate the increments, in order.
    """

    states: np.ndarray
    theta: np.ndarray
    gripper_delta: np.ndarray
    cone: np.ndarray
    rotation: np.ndarray
    controls_u: np.ndarray
    controls_increments: np.ndarray

    @property
    def steps(self) -> int:
        """Number of increments ``K``."""
        return int(self.theta.shape[0])

    @property
    def final(self) -> np.ndarray:
        """Final state (n,)."""
        return self.states[-1]

    @property
    def margin(self) -> np.ndarray:
        """(K,) rad: distance of each direction to the nearer edge of its cone."""
        return np.minimum(self.theta - self.cone[:, 0], self.cone[:, 1] - self.theta)

    @property
    def least_margin(self) -> float:
        """Smallest margin over the increments (rad); ``inf`` for an empty trajectory."""
        return float(self.margin.min()) if self.steps else math.inf

    @property
    def slip(self) -> np.ndarray:
        """(K,) m: in-hand slip of each increment, ``|change of (gx, gy)|``."""
        return np.linalg.norm(np.diff(self.states[:, 1:3], axis=0), axis=1)

    @property
    def total_slip(self) -> float:
        """Sum of the per-increment slips (m)."""
        return float(self.slip.sum())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (SI units, radians): one entry per increment plus the final state."""
        steps = [
            {
                "state": self.states[k].tolist(),
                "theta": float(self.theta[k]),
                "gripper_delta": self.gripper_delta[k].tolist(),
                "cone": self.cone[k].tolist(),
                "rotation": float(self.rotation[k]),
            }
            for k in range(self.steps)
        ]
        controls = [
            {"u": float(u), "increments": int(c)}
            for u, c in zip(self.controls_u, self.controls_increments, strict=True)
        ]
        return {"steps": steps, "final": self.final.tolist(), "controls": controls}


@dataclass(frozen=True, eq=False)
class Tree:
    """The planner's tree (search graph) with the control of every edge.

    ``vertices`` (N, n) exact states; ``edges`` (E, 2) int ``(parent, child)`` vertex indices;
    ``edge_u`` (E,) control ``u``; ``edge_increments`` (E,) number of increments ``k_e``.
    Increments of all edges are stored flat, edge ``e`` owning rows
    ``edge_offsets[e]:edge_offsets[e + 1]``: ``increment_theta`` (S,) rad directions and
    ``increment_states`` (S, n) the state after each increment (its last row is the child).
    ``start_index`` is the start vertex, ``goal_indices`` the vertices in the goal region.
    """

    vertices: np.ndarray
    edges: np.ndarray
    edge_u: np.ndarray
    edge_increments: np.ndarray
    increment_theta: np.ndarray
    increment_states: np.ndarray
    start_index: int
    goal_indices: np.ndarray

    @property
    def edge_offsets(self) -> np.ndarray:
        """(E+1,) start row of each edge's increments in the flat arrays."""
        return np.concatenate(([0], np.cumsum(self.edge_increments))).astype(np.int64)

    def edge_states(self, e: int) -> np.ndarray:
        """(k_e + 1, n) states along edge ``e``, parent vertex first, child vertex last."""
        off = self.edge_offsets
        parent = self.vertices[self.edges[e, 0]][None, :]
        return np.vstack((parent, self.increment_states[off[e] : off[e + 1]]))

    def edge_thetas(self, e: int) -> np.ndarray:
        """(k_e,) directions (rad) of the increments of edge ``e``."""
        off = self.edge_offsets
        return self.increment_theta[off[e] : off[e + 1]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict of all arrays (nested lists)."""
        return {
            "vertices": self.vertices.tolist(),
            "edges": self.edges.tolist(),
            "edge_u": self.edge_u.tolist(),
            "edge_increments": self.edge_increments.tolist(),
            "increment_theta": self.increment_theta.tolist(),
            "increment_states": self.increment_states.tolist(),
            "start_index": self.start_index,
            "goal_indices": self.goal_indices.tolist(),
        }


@dataclass(frozen=True)
class PlanStats:
    """Per-plan numbers: ``planning_time`` (s, OMPL solving), ``iterations`` (planner loop
    iterations), ``propagations`` (increments computed), ``tree_vertices``,
    ``solutions_found`` and the least margin (rad) of each, and of the returned plan:
    ``steps``, ``total_slip`` (m), ``least_margin`` (rad)."""

    planner: str
    seed: int
    planning_time: float
    iterations: int
    propagations: int
    tree_vertices: int
    solutions_found: int
    candidate_least_margins: tuple[float, ...]
    steps: int
    total_slip: float
    least_margin: float

    @property
    def propagations_per_second(self) -> float:
        """Increments per second of planning time."""
        return self.propagations / self.planning_time if self.planning_time > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (``least_margin`` of an empty plan is ``None``)."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "planner": self.planner,
            "seed": self.seed,
            "planning_time": self.planning_time,
            "iterations": self.iterations,
            "propagations": self.propagations,
            "propagations_per_second": self.propagations_per_second,
            "tree_vertices": self.tree_vertices,
            "solutions_found": self.solutions_found,
            "candidate_least_margins": [num(m) for m in self.candidate_least_margins],
            "steps": self.steps,
            "total_slip": self.total_slip,
            "least_margin": num(self.least_margin),
        }


@dataclass(frozen=True, eq=False)
class PlanResult:
    """What :func:`plan` returns: the chosen trajectory, the whole tree and the numbers."""

    trajectory: Trajectory
    tree: Tree
    stats: PlanStats

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict with keys ``trajectory``, ``tree``, ``stats``."""
        return {
            "trajectory": self.trajectory.to_dict(),
            "tree": self.tree.to_dict(),
            "stats": self.stats.to_dict(),
        }


# --------------------------------------------------------------------------- control map --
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
    ``2 min_margin``), else ``None``."""
    for v, lo, hi in zip(x.tolist(), problem._lower_t, problem._upper_t, strict=True):
        if not lo <= v <= hi:  # also rejects NaN
            return None
    if problem.valid is not None and not problem.valid(x):
        return None
    cone = _interval(problem.cone(x))
    if cone is None or cone[1] - cone[0] < 2.0 * options.min_margin:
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


# --------------------------------------------------------------------------- OMPL glue ----
_UNSET = object()


class _Rec:
    """Propagator log entry for the state with key ``z``: exact state, parent key, control and
    increment that produced it, and the cone at it (once the validity checker computed it)."""

    __slots__ = ("x", "parent", "u", "theta", "cone")

    def __init__(self, x, parent, u, theta, cone=_UNSET) -> None:
        self.x = x
        self.parent = parent
        self.u = u
        self.theta = theta
        self.cone = cone


class _Session:
    """Python side of one solve: propagator, validity checker, goal helper and the log."""

    def __init__(self, problem: KinoProblem, options: PlannerOptions) -> None:
        self.problem = problem
        self.options = options
        self.n = problem.dim
        self.lower = problem.lower
        self.scale = problem.scale
        self.z_high = ((problem.upper - problem.lower) / problem.scale).tolist()
        self.log: dict[tuple[float, ...], _Rec] = {}
        self.propagations = 0
        self.iterations = 0
        self._nan = [math.nan] * self.n
        self.start_key = self.key_of_x(problem.start)
        self.log[self.start_key] = _Rec(problem.start, None, math.nan, math.nan)

    def key_of_x(self, x: np.ndarray) -> tuple[float, ...]:
        """OMPL (scaled) coordinates of ``x`` as a hashable key."""
        return tuple(((x - self.lower) / self.scale).tolist())

    def x_of_key(self, key: tuple[float, ...]) -> np.ndarray:
        """Exact physical state of a logged key, else the unscaled key."""
        rec = self.log.get(key)
        if rec is not None:
            return rec.x
        x = self.lower + np.array(key) * self.scale
        x.setflags(write=False)
        return x

    def cone_of(self, key: tuple[float, ...], x: np.ndarray):
        rec = self.log.get(key)
        if rec is not None and rec.cone is not _UNSET:
            return rec.cone
        return _cone_ok(self.problem, self.options, x)

    def propagate(self, start, control, _duration, result) -> None:
        """OMPL state propagator: one increment (the step size is 1 increment)."""
        self.propagations += 1
        n = self.n
        key = tuple(start[0:n])
        x = self.x_of_key(key)
        cone = self.cone_of(key, x)
        u = control[0]
        out = None if cone is None else _increment(self.problem, self.options, x, cone, u)
        if out is None:
            result[0:n] = self._nan
            return
        x_next, _delta, theta, _h = out
        z = ((x_next - self.lower) / self.scale).tolist()
        result[0:n] = z
        self.log[tuple(z)] = _Rec(x_next, key, u, theta)

    def is_valid(self, state) -> bool:
        """OMPL state validity: finite, in bounds, ``valid`` and a wide enough cone."""
        key = tuple(state[0 : self.n])
        if not math.isfinite(key[0]):
            return False
        rec = self.log.get(key)
        x = rec.x if rec is not None else self.x_of_key(key)
        cone = _cone_ok(self.problem, self.options, x)
        if rec is not None:
            if cone is None:
                if rec.parent is not None:
                    del self.log[key]
            else:
                rec.cone = cone
        return cone is not None

    def terminate(self, deadline: float) -> bool:
        """Termination condition: iteration budget or time limit reached."""
        limit = self.options.max_iterations
        if (limit is not None and self.iterations >= limit) or time.perf_counter() >= deadline:
            return True
        self.iterations += 1
        return False

    def chain(self, child: tuple, parent: tuple, max_len: int) -> list[_Rec]:
        """Log records of the increments from ``parent`` to ``child`` (in order)."""
        recs = []
        key = child
        while key != parent:
            rec = self.log.get(key)
            if rec is None or rec.parent is None or len(recs) >= max_len:
                raise RuntimeError("propagator log does not connect an OMPL edge (internal error)")
            recs.append(rec)
            key = rec.parent
        recs.reverse()
        return recs


class _Goal(ob.GoalSampleableRegion):
    """Goal region on scaled states with threshold 1 (:meth:`GoalSpec.distance`); goal
    samples put ``phi`` on the goal angle and the grasp in its tolerance disk (or anywhere in
    the bounds), other dimensions uniformly."""

    def __init__(self, si: oc.SpaceInformation, session: _Session) -> None:
        super().__init__(si)
        self.setThreshold(1.0)  # a threshold of 0 never counts as satisfied
        self._session = session
        self._rng = ou.RNG()

    def distanceGoal(self, state) -> float:  # noqa: N802 (OMPL API)
        s = self._session
        key = tuple(state[0 : s.n])
        if not math.isfinite(key[0]):
            return math.inf
        return s.problem.goal.distance(s.x_of_key(key))

    def sampleGoal(self, state) -> None:  # noqa: N802 (OMPL API)
        s = self._session
        goal = s.problem.goal
        z = [self._rng.uniformReal(0.0, high) for high in s.z_high]
        z[0] = (goal.angle - s.lower[0]) / s.scale[0]
        if goal.grasp is not None:
            r = goal.grasp_tolerance * math.sqrt(self._rng.uniform01())
            a = self._rng.uniformReal(-math.pi, math.pi)
            for i, c in (
                (1, goal.grasp[0] + r * math.cos(a)),
                (2, goal.grasp[1] + r * math.sin(a)),
            ):
                z[i] = min(max((c - s.lower[i]) / s.scale[i], 0.0), s.z_high[i])
        state[0 : s.n] = z

    def maxSampleCount(self) -> int:  # noqa: N802 (OMPL API)
        return 1 << 30


class _Projection(ob.ProjectionEvaluator):
    """Projection onto the scaled (phi, gx, gy) coordinates for KPIECE1/EST, cells of
    ``1 / cells`` (scaled units).

    Cell sizes must be user-configured, or ``StateSpace.setup`` replaces a registered default
    projection by its own; ``setCellSizes(dim, size)`` needs the cell-size vector sized first,
    which ``inferCellSizes`` does from the bounds.
    """

    def __init__(self, space: ob.StateSpace, z_high: list[float], cells: int) -> None:
        super().__init__(space)
        bounds = ob.RealVectorBounds(3)
        bounds.setLow(0.0)
        for i in range(3):
            bounds.setHigh(i, z_high[i])
        self.setBounds(bounds)
        self.inferCellSizes()
        for i in range(3):
            self.setCellSizes(i, 1.0 / cells)

    def getDimension(self) -> int:  # noqa: N802 (OMPL API)
        return 3

    def project(self, state, projection) -> None:
        projection[0] = state[0]
        projection[1] = state[1]
        projection[2] = state[2]


@contextmanager
def _ompl_log_level(level: ou.LogLevel):
    previous = ou.getLogLevel()
    ou.setLogLevel(level)
    try:
        yield
    finally:
        ou.setLogLevel(previous)


@dataclass
class _RawOutcome:
    """Plain values from one OMPL run (no OMPL objects, so nothing leaks past the solve)."""

    solutions: list[list[tuple[float, ...]]]
    solution_durations: list[list[int]]
    vertex_keys: list[tuple[float, ...]]
    edge_list: list[tuple[int, int]]
    start_index: int
    planning_time: float
    status: str


def _run_ompl(session: _Session) -> _RawOutcome:
    """Build fresh OMPL objects (after seeding), solve, and copy out plain values."""
    with _ompl_log_level(ou.LOG_WARN):
        return _run_ompl_quiet(session)


def _run_ompl_quiet(session: _Session) -> _RawOutcome:
    options, n = session.options, session.n
    with _ompl_log_level(ou.LOG_NONE):  # silence "random number generation already started"
        ou.RNG.setSeed(options.seed + 1)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    bounds.setLow(0.0)
    for i, high in enumerate(session.z_high):
        bounds.setHigh(i, high)
    space.setBounds(bounds)
    projection = None
    if options.planner != "rrt":
        projection = _Projection(space, session.z_high, options.projection_cells)
        space.registerDefaultProjection(projection)
    cspace = oc.RealVectorControlSpace(space, 1)
    cbounds = ob.RealVectorBounds(1)
    cbounds.setLow(0.0)
    cbounds.setHigh(1.0)
    cspace.setBounds(cbounds)
    si = oc.SpaceInformation(space, cspace)
    si.setStatePropagator(session.propagate)
    si.setStateValidityChecker(session.is_valid)
    si.setPropagationStepSize(1.0)
    si.setMinMaxControlDuration(options.min_increments, options.max_increments)
    si.setup()
    pdef = ob.ProblemDefinition(si)
    start = space.allocState()
    start[0:n] = list(session.start_key)
    pdef.addStartState(start)
    goal = _Goal(si, session)
    pdef.setGoal(goal)
    cls, takes_ptc = _PLANNER_CLASSES[options.planner]
    planner = cls(si)
    if options.planner == "rrt":
        planner.setGoalBias(options.goal_bias)
        planner.setIntermediateStates(False)
    planner.setProblemDefinition(pdef)
    planner.setup()

    solutions: list[list[tuple[float, ...]]] = []
    durations: list[list[int]] = []
    status = "unknown"
    t0 = time.perf_counter()
    deadline = t0 + options.time_limit

    def fn() -> bool:
        return session.terminate(deadline)

    wanted = math.inf if options.solutions is None else options.solutions
    while len(solutions) < wanted:
        result = planner.solve(ob.PlannerTerminationCondition(fn)) if takes_ptc else planner.solve(fn)
        status = result.asString()
        if not pdef.hasExactSolution():
            break
        path = pdef.getSolutionPath()
        solutions.append([tuple(s[0:n]) for s in path.getStates()])
        durations.append([int(round(d)) for d in path.getControlDurations()])
        pdef.clearSolutionPaths()
    planning_time = time.perf_counter() - t0

    data = ob.PlannerData(si)
    planner.getPlannerData(data)
    vertex_keys = [tuple(data.getVertex(i).getState()[0:n]) for i in range(data.numVertices())]
    edge_list = [(i, j) for i in range(data.numVertices()) for j in data.getEdges(i)]
    start_index = data.getStartIndex(0)
    return _RawOutcome(solutions, durations, vertex_keys, edge_list, start_index, planning_time, status)


# --------------------------------------------------------------------------- public -------
def _trajectory_from_keys(session: _Session, keys: list[tuple], durations: list[int]) -> Trajectory:
    """Recover the controls between consecutive solution states from the log and replay them."""
    us, ks = [], []
    for a, b, k in zip(keys[:-1], keys[1:], durations, strict=True):
        recs = session.chain(b, a, session.options.max_increments)
        if len(recs) != k or any(r.u != recs[0].u for r in recs):
            raise RuntimeError("OMPL solution path disagrees with the propagator log")
        us.append(recs[0].u)
        ks.append(k)
    traj = replay(session.problem, session.options, us, ks)
    if not np.array_equal(traj.final, session.x_of_key(keys[-1])):
        raise RuntimeError("replayed solution differs from the planned one (non-deterministic step?)")
    return traj


def _tree(session: _Session, raw: _RawOutcome) -> Tree:
    n = session.n
    vertices = [session.x_of_key(k) for k in raw.vertex_keys]
    edge_u, edge_k, thetas, states = [], [], [], []
    for parent, child in raw.edge_list:
        recs = session.chain(raw.vertex_keys[child], raw.vertex_keys[parent], session.options.max_increments)
        edge_u.append(recs[0].u)
        edge_k.append(len(recs))
        thetas.extend(r.theta for r in recs)
        states.extend(r.x for r in recs)
    goal = session.problem.goal
    return Tree(
        vertices=_ro(np.reshape(vertices, (-1, n))),
        edges=_ro(np.reshape(raw.edge_list, (-1, 2)), np.int64),
        edge_u=_ro(edge_u),
        edge_increments=_ro(edge_k, np.int64),
        increment_theta=_ro(thetas),
        increment_states=_ro(np.reshape(states, (-1, n))),
        start_index=int(raw.start_index),
        goal_indices=_ro([i for i, v in enumerate(vertices) if goal.satisfied(v)], np.int64),
    )


def plan(problem: KinoProblem, options: PlannerOptions | None = None) -> PlanResult:
    """Plan from ``problem.start`` into the goal region with OMPL.

    Returns the trajectory (among the ``options.solutions`` solutions found within the budget,
    the one with the largest least margin), the tree and the stats. Raises
    :class:`~rrt_inhand.errors.NoPlanFound` if the start is invalid or no solution is found
    within the budget (``blocking_angle``: the tree's angle closest to the goal, rad), and
    ``ValueError`` for inconsistent options. Exceptions from the callables propagate.
    """
    options = options or PlannerOptions()
    if options.preferred_weight > 0.0 and problem.preferred is None:
        raise ValueError("preferred_weight > 0 needs KinoProblem.preferred")
    session = _Session(problem, options)
    if _cone_ok(problem, options, problem.start) is None:
        raise NoPlanFound(
            "the start state is invalid (outside the bounds, rejected by valid(), or its cone is "
            f"empty or narrower than 2 * min_margin = {2 * options.min_margin:.4g} rad)",
            blocking_angle=float(problem.start[0]),
        )
    if problem.goal.satisfied(problem.start):
        traj = replay(problem, options, [], [])
        empty = np.zeros((0, 2), dtype=np.int64)
        tree = Tree(
            _ro(problem.start[None, :]),
            _ro(empty, np.int64),
            _ro([]),
            _ro([], np.int64),
            _ro([]),
            _ro(np.zeros((0, problem.dim))),
            0,
            _ro([0], np.int64),
        )
        stats = PlanStats(options.planner, options.seed, 0.0, 0, 0, 1, 1, (math.inf,), 0, 0.0, math.inf)
        return PlanResult(traj, tree, stats)

    raw = _run_ompl(session)
    tree = _tree(session, raw)
    if not raw.solutions:
        reached = tree.vertices[:, 0]
        best = float(reached[np.argmin(np.abs(reached - problem.goal.angle))])
        raise NoPlanFound(
            f"{options.planner}: no plan within {session.iterations} iterations / "
            f"{raw.planning_time:.2f} s ({raw.status}); {tree.vertices.shape[0]} states, the "
            f"closest at phi = {math.degrees(best):.3f} deg (goal "
            f"{math.degrees(problem.goal.angle):.3f} deg)",
            blocking_angle=best,
        )
    candidates = [
        _trajectory_from_keys(session, keys, durs)
        for keys, durs in zip(raw.solutions, raw.solution_durations, strict=True)
    ]
    margins = tuple(c.least_margin for c in candidates)
    best = candidates[int(np.argmax(margins))]
    stats = PlanStats(
        planner=options.planner,
        seed=options.seed,
        planning_time=raw.planning_time,
        iterations=session.iterations,
        propagations=session.propagations,
        tree_vertices=int(tree.vertices.shape[0]),
        solutions_found=len(candidates),
        candidate_least_margins=margins,
        steps=best.steps,
        total_slip=best.total_slip,
        least_margin=best.least_margin,
    )
    return PlanResult(best, tree, stats)
