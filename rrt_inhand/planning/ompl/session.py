"""The Python side of one OMPL solve: propagator, validity checker, goal region, termination
condition (with progress reports) and the propagator log from which edges are recovered.

OMPL's tree edges carry no control: the propagator keeps a log keyed by result state (OMPL
coordinates), from which edges and solutions are recovered. Seeding: ``ompl.util.RNG.setSeed``
is called before any OMPL object of a solve is made, and every OMPL object is made fresh per
solve (see :mod:`rrt_inhand.planning.ompl`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from ompl import base as ob
from ompl import control as oc
from ompl import util as ou

from rrt_inhand.planning.ompl.controls import _cone_ok, _increment
from rrt_inhand.planning.ompl.problem import KinoProblem, PlannerOptions
from rrt_inhand.planning.ompl.spaces import Spaces, StateCodec, ompl_log_level

# OMPL solve() entry points: RRT and EST bind solve(PlannerTerminationCondition), KPIECE1 only
# inherits Planner.solve(callable, checkInterval).
_PLANNER_CLASSES: dict[str, tuple[type, bool]] = {
    "rrt": (oc.RRT, True),
    "kpiece": (oc.KPIECE1, False),
    "est": (oc.EST, True),
}

_UNSET = object()
_REPORT_EVERY_S = 0.25  # progress reports at most this often (s)


@dataclass(frozen=True)
class SearchProgress:
    """A progress report of the search: ``iterations`` so far (and the cap or ``None``),
    ``states`` explored (increments logged), ``solutions`` found, ``best_slip`` (m, in-hand slip
    of the best solution so far, ``None`` before the first) and ``time_left`` (s)."""

    iterations: int
    max_iterations: int | None
    states: int
    solutions: int
    best_slip: float | None
    time_left: float

    def __post_init__(self) -> None:
        if self.iterations < 0 or self.states < 0 or self.solutions < 0:
            raise ValueError("progress counts must be >= 0")


ProgressFn = Callable[[SearchProgress], None]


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


class Session:
    """Python side of one solve: propagator, validity checker, goal helper and the log."""

    def __init__(self, problem: KinoProblem, options: PlannerOptions,
                 progress: ProgressFn | None = None) -> None:
        self.problem = problem
        self.options = options
        self.codec = StateCodec(problem)
        self.n = problem.dim
        self.log: dict[tuple[float, ...], _Rec] = {}
        self.propagations = 0
        self.iterations = 0
        self.solutions = 0
        self.best_slip: float | None = None
        self.progress = progress
        self._next_report = 0.0
        self._nan = [math.nan] * self.n
        self.start_key = self.codec.key(problem.start)
        self.log[self.start_key] = _Rec(problem.start, None, math.nan, math.nan)

    def key_of_x(self, x: np.ndarray) -> tuple[float, ...]:
        """OMPL (scaled) coordinates of ``x`` as a hashable key."""
        return self.codec.key(x)

    def x_of_key(self, key: tuple[float, ...]) -> np.ndarray:
        """Exact physical state of a logged key, else the unscaled key."""
        rec = self.log.get(key)
        if rec is not None:
            return rec.x
        return self.codec.x(key)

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
        z = self.codec.z(x_next)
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
        now = time.perf_counter()
        if (limit is not None and self.iterations >= limit) or now >= deadline:
            return True
        self.iterations += 1
        if self.progress is not None and now >= self._next_report:
            self._next_report = now + _REPORT_EVERY_S
            self.report(deadline - now)
        return False

    def report(self, time_left: float) -> None:
        """Send a :class:`SearchProgress` to the progress callback (if any)."""
        if self.progress is not None:
            self.progress(SearchProgress(self.iterations, self.options.max_iterations,
                                         len(self.log), self.solutions, self.best_slip,
                                         max(time_left, 0.0)))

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

    def path_slip(self, keys: list[tuple]) -> float:
        """In-hand slip (m) along the logged increments through the states ``keys``."""
        total = 0.0
        prev = self.x_of_key(keys[0])
        for a, b in zip(keys[:-1], keys[1:], strict=True):
            for rec in self.chain(b, a, self.options.max_increments):
                total += math.hypot(rec.x[1] - prev[1], rec.x[2] - prev[2])
                prev = rec.x
        return total


class _Goal(ob.GoalSampleableRegion):
    """Goal region on scaled states with threshold 1 (:meth:`GoalSpec.distance`); goal
    samples put ``phi`` on the goal angle and the grasp in its tolerance disk (or anywhere in
    the bounds), other dimensions uniformly."""

    def __init__(self, si: oc.SpaceInformation, session: Session) -> None:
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
        codec = s.codec
        goal = s.problem.goal
        z = [self._rng.uniformReal(0.0, high) for high in codec.z_high]
        z[0] = (goal.angle - codec.lower[0]) / codec.scale[0]
        if goal.grasp is not None:
            r = goal.grasp_tolerance * math.sqrt(self._rng.uniform01())
            a = self._rng.uniformReal(-math.pi, math.pi)
            z[1] = codec.z_component(1, goal.grasp[0] + r * math.cos(a))
            z[2] = codec.z_component(2, goal.grasp[1] + r * math.sin(a))
        state[0 : s.n] = z

    def maxSampleCount(self) -> int:  # noqa: N802 (OMPL API)
        return 1 << 30


@dataclass
class RawOutcome:
    """Plain values from one OMPL run (no OMPL objects, so nothing leaks past the solve)."""

    solutions: list[list[tuple[float, ...]]]
    solution_durations: list[list[int]]
    vertex_keys: list[tuple[float, ...]]
    edge_list: list[tuple[int, int]]
    start_index: int
    planning_time: float
    status: str


def run_ompl(session: Session) -> RawOutcome:
    """Build fresh OMPL objects (after seeding), solve, and copy out plain values."""
    with ompl_log_level(ou.LOG_WARN):
        return _run_ompl_quiet(session)


def _make_planner(session: Session, spaces: Spaces):
    """Seeded problem definition (start, goal) and planner, set up."""
    options = session.options
    pdef = ob.ProblemDefinition(spaces.si)
    pdef.addStartState(spaces.state(session.start_key))
    goal = _Goal(spaces.si, session)
    pdef.setGoal(goal)
    cls, takes_ptc = _PLANNER_CLASSES[options.planner]
    planner = cls(spaces.si)
    if options.planner == "rrt":
        planner.setGoalBias(options.goal_bias)
        planner.setIntermediateStates(False)
    planner.setProblemDefinition(pdef)
    planner.setup()
    return pdef, goal, planner, takes_ptc


def _run_ompl_quiet(session: Session) -> RawOutcome:
    options, n = session.options, session.n
    with ompl_log_level(ou.LOG_NONE):  # silence "random number generation already started"
        ou.RNG.setSeed(options.seed + 1)
    spaces = Spaces(session.codec, options, session.propagate, session.is_valid)
    pdef, _goal, planner, takes_ptc = _make_planner(session, spaces)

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
        session.solutions = len(solutions)
        slip = session.path_slip(solutions[-1])
        session.best_slip = slip if session.best_slip is None else min(session.best_slip, slip)
        session.report(deadline - time.perf_counter())
    planning_time = time.perf_counter() - t0

    data = ob.PlannerData(spaces.si)
    planner.getPlannerData(data)
    vertex_keys = [tuple(data.getVertex(i).getState()[0:n]) for i in range(data.numVertices())]
    edge_list = [(i, j) for i in range(data.numVertices()) for j in data.getEdges(i)]
    start_index = data.getStartIndex(0)
    return RawOutcome(solutions, durations, vertex_keys, edge_list, start_index, planning_time, status)
