"""What :func:`rrt_inhand.planning.ompl.plan` is asked: the callables' types, the goal region,
the problem (start, bounds, oracle callables, metric scale) and the planner options."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from contact_modes.constants import DEG, TWO_PI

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

_TWO_PI = TWO_PI
_ONE_DEG = DEG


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

