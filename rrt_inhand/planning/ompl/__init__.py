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

Modules: :mod:`~.problem` (callable types, goal, problem, options), :mod:`~.spaces` (state
codec, OMPL spaces), :mod:`~.controls` (the control map and :func:`replay`), :mod:`~.session`
(propagator, validity, goal, termination and progress callbacks, the log), :mod:`~.results`
(trajectory, tree, stats) and :mod:`~.solve` (:func:`plan`).

Seeding: ``ompl.util.RNG.setSeed`` is called before any OMPL object of a solve is made, and
every OMPL object is made fresh per solve. ``RNG.setSeed`` re-seeds OMPL's seed generator
even after sampling started (it then logs a spurious error, which is silenced), so repeated
solves with the same seed in one process give bit-identical trees and plans (measured; see
``tests/test_ompl_backend.py``), as does a fresh process. A time limit makes a result depend
on the machine's speed; for reproducible results bound the iterations.
"""


from rrt_inhand.planning.ompl.controls import replay
from rrt_inhand.planning.ompl.problem import (
    PLANNERS,
    ConeFn,
    GoalSpec,
    KinoProblem,
    PlannerOptions,
    PreferredFn,
    StepFn,
    ValidFn,
)
from rrt_inhand.planning.ompl.results import PlanResult, PlanStats, Trajectory, Tree
from rrt_inhand.planning.ompl.session import ProgressFn, SearchProgress
from rrt_inhand.planning.ompl.solve import plan

__all__ = [
    "ConeFn",
    "GoalSpec",
    "KinoProblem",
    "PLANNERS",
    "PlanResult",
    "PlanStats",
    "PlannerOptions",
    "PreferredFn",
    "ProgressFn",
    "SearchProgress",
    "StepFn",
    "Trajectory",
    "Tree",
    "ValidFn",
    "plan",
    "replay",
]
