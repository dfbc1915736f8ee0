"""The solve: seed and run OMPL, recover the tree and the solutions from the propagator log,
replay them exactly and pick the plan."""

from __future__ import annotations

import math

import numpy as np

from rrt_inhand.errors import NoPlanFound
from rrt_inhand.planning.ompl.controls import _cone_ok, replay
from rrt_inhand.planning.ompl.problem import KinoProblem, PlannerOptions
from rrt_inhand.planning.ompl.results import PlanResult, PlanStats, Trajectory, Tree, _ro
from rrt_inhand.planning.ompl.session import ProgressFn, RawOutcome, Session, run_ompl


def _trajectory_from_keys(session: Session, keys: list[tuple], durations: list[int]) -> Trajectory:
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


def _tree(session: Session, raw: RawOutcome) -> Tree:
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


def plan(problem: KinoProblem, options: PlannerOptions | None = None,
         progress: ProgressFn | None = None) -> PlanResult:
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
    session = Session(problem, options, progress)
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

    raw = run_ompl(session)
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

