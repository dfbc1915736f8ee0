"""Kinodynamic RRT (and KPIECE1, EST) in OMPL with the robust motion cone as the oracle, then
anytime local improvement of the solution under the same oracle.

The state vector and the callables are :mod:`rrt_inhand.planning.kino`'s. Validity: the
planning cone (robust by default, nominal with ``--naive``) is non-empty, the grasp centre is
on the object (and inside ``task.grasp_region``) and no vertex penetrates a surface except
the mode's contacts. Controls are ``u`` in ``[0, 1]`` mapped into ``[lo + m, hi - m]`` of the
cone at every increment's own start state, ``m = min(margin, 0.49 width)`` (see
:mod:`rrt_inhand.planning.ompl`), biased towards the cone's least-slip edge.

The first solution is then improved (:mod:`rrt_inhand.planning.ompl.improve`): directions are
pulled towards the least-slip direction inside the margin cone and re-propagated, a change kept
when the whole plan stays valid and reaches the goal with less in-hand slip, until convergence
or the time limit. Without a goal grasp this converges to the greedy least-slip plan with the
margin (1.04x the greedy plan's slip on S1 and S2 at 0.25 deg).

On a robust task the plan is finally re-aimed into the sound cone and hardened for open-loop
execution (:func:`rrt_inhand.planning.certify.harden`, docs/planning.md): that stage chooses
the directions anew and costs the slip certification demands (1.072x on S1, 1.154x on S2).
"""

from __future__ import annotations

import inspect
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from contact_modes.kinematics import Step
from rrt_inhand.errors import NoPlanFound
from rrt_inhand.formats.modegraph import ModeGraph
from rrt_inhand.formats.plan import Plan
from rrt_inhand.formats.tree import SearchTree
from rrt_inhand.planning import ompl as ob
from rrt_inhand.planning.certify import HARDEN_DRAWS, HARDEN_SEED, harden, rollout_points
from rrt_inhand.planning.greedy import GreedyPlanner
from rrt_inhand.planning.kino import KinoModel, is_multimode, state_to_x, x_to_state
from rrt_inhand.planning.multimode import MultiModePlanner
from rrt_inhand.planning.ompl.improve import ImproveOptions, improve
from rrt_inhand.planning.problem import PlanningProblem

__all__ = ["DEFAULT_MARGIN", "RRTPlanner", "RRTResult", "state_to_x", "x_to_state"]

DEFAULT_MARGIN = math.radians(0.25)
"""Default distance (rad) of every direction to both edges of its planning cone."""
MAX_MARGIN = math.radians(45.0)


def _search_tree(tree: ob.Tree, modes, solution_states: np.ndarray) -> SearchTree:
    paths = []
    for e in range(len(tree.edges)):
        xs = tree.edge_states(e)
        ph = xs[:, 0]
        c, s = np.cos(ph), np.sin(ph)
        gw = np.stack([xs[:, 3] + c * xs[:, 1] - s * xs[:, 2],
                       xs[:, 4] + s * xs[:, 1] + c * xs[:, 2]], axis=1)
        paths.append(gw)
    # solution vertices: tree vertices equal to the solution's control-boundary states
    index = {tuple(v.tolist()): i for i, v in enumerate(tree.vertices)}
    sol = tuple(index[k] for k in (tuple(x.tolist()) for x in solution_states) if k in index)
    labels = tuple(modes[int(tree.vertices[b, -2])].label() for _, b in tree.edges)
    return SearchTree(tree.vertices[:, :3].copy(), tree.edges.copy(), tuple(paths), labels, sol,
                      edge_controls=np.column_stack([tree.edge_u, tree.edge_increments]))


@dataclass(frozen=True)
class RRTResult:
    """The plan, the search tree (its ``solution``: the search's path, before improvement),
    the contact-mode graph of the transitions the search took, and the search's own solution
    as a plan (``search_plan``; the same as ``plan`` without improvement)."""

    plan: Plan
    tree: SearchTree
    graph: ModeGraph
    search_plan: Plan | None = None


class _Progress:
    """Adapts search and improvement reports to the CLI's ``cb(i, n, detail, force=False)``:
    ``i`` the iterations so far, ``n`` the iteration cap (0 when only the time limit bounds the
    search), ``detail`` states explored, best slip so far and time left; ``force`` marks a
    solution found or an improvement kept (a callback that throttles its output shows those)."""

    def __init__(self, cb) -> None:
        self.cb = cb
        self.iterations = 0
        self.cap = 0
        self.solutions = 0
        try:
            params = inspect.signature(cb).parameters
        except (TypeError, ValueError):
            params = {}
        self.takes_force = "force" in params or any(
            p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())

    def _send(self, detail: str, force: bool) -> None:
        if self.takes_force:
            self.cb(self.iterations, self.cap, detail, force=force)
        else:  # a plain cb(i, n, detail)
            self.cb(self.iterations, self.cap, detail)

    def search(self, p: ob.SearchProgress) -> None:
        self.iterations, self.cap = p.iterations, p.max_iterations or 0
        best = "none yet" if p.best_slip is None else f"{p.best_slip * 1e3:.3f} mm"
        found, self.solutions = p.solutions > self.solutions, p.solutions
        self._send(f"iterations; {p.states} states explored, best slip {best}, "
                   f"{p.time_left:.1f} s left", found)

    def improving(self, rollouts: int, slip: float, left: float) -> None:
        self._send(f"iterations; improving: {rollouts} rollouts, best slip "
                   f"{slip * 1e3:.3f} mm, {max(left, 0.0):.1f} s left", True)

    def final_stage(self, method: str, points: int):
        """A ``harden`` progress callback for the last stage (re-aim into the ``method`` cone
        and, with ``points`` box points, hardening; not bounded by the time limit), reporting
        steps done and slip so far."""
        how = (f"re-aim into the {method} cone and harden over {points} box points" if points
               else f"re-aim into the {method} cone")

        def cb(k: int, n: int, slip: float) -> None:
            self._send(f"iterations; {how}: step {k}/{n}, slip {slip * 1e3:.3f} mm", k == n)
        return cb

    def done(self, plan: Plan) -> None:
        n = max(self.iterations, 1)
        self.cb(n, n, f"done: slip {plan.total_slip() * 1e3:.3f} mm, least margin "
                f"{math.degrees(plan.least_margin()):.3f} deg")


@dataclass(frozen=True)
class RRTPlanner:
    """OMPL kinodynamic planner over (angle, grasp) with the cone oracle, then local
    improvement.

    ``algorithm``: ``rrt`` (default), ``kpiece`` or ``est``; ``seed``: same seed, same plan;
    ``time_limit`` (s, search and improvement together, after the greedy reference) and
    ``max_iterations`` bound the search; ``margin`` (rad, in [0, 45 deg)) keeps every direction
    that far inside both edges of its cone, or near the middle (0.49 of the width from each
    edge) of a cone narrower than ``2 margin``;
    ``slip_weight`` in [0, 1] mixes each sampled direction towards the cone's least-slip
    edge (``slip_power`` crowds samples there); ``max_increments``: longest motion (1 deg
    increments; 20 needs half the iterations of 10 on S1, S2, M1, m2 and the goal-grasp
    variant); ``solutions``: stop the search after this many
    and improve the one with the largest least margin (default 1); ``improve``: run the
    improvement. In-hand slip is bounded by a budget (a state coordinate accumulates it):
    ``slip_factor`` (2) times the robust greedy plan's slip on the same task, or
    ``slip_budget`` (m) if given. ``harden``: on robust plans, re-aim the directions so that
    the plan also keeps the mode open loop for the box vertices
    (:func:`rrt_inhand.planning.certify.harden`, ``HARDEN_DRAWS`` random box points besides).
    """

    algorithm: str = "rrt"
    seed: int = 0
    time_limit: float = 10.0
    max_iterations: int | None = None
    margin: float = DEFAULT_MARGIN
    slip_weight: float = 0.85
    slip_power: float = 8.0
    solutions: int | None = None
    max_increments: int = 20
    goal_bias: float = 0.2
    slip_factor: float = 2.0
    slip_budget: float | None = None
    harden: bool = True
    improve: bool = True
    improve_options: ImproveOptions = ImproveOptions()
    name: str = "rrt"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.margin) and 0.0 <= self.margin < MAX_MARGIN):
            raise ValueError(f"margin must be in [0, 45 deg) (rad), got {self.margin!r}")
        if not (math.isfinite(self.time_limit) and self.time_limit > 0):
            raise ValueError(f"time_limit must be > 0 s, got {self.time_limit!r}")

    # -- the steps of a solve --------------------------------------------------------------------
    def solve(self, problem: PlanningProblem, progress=None) -> RRTResult:
        start = problem.start_state()
        if problem.direction != start.mode.omega:
            raise NoPlanFound(f"the mode rotates {start.mode.rotation}, the goal lies the "
                              "other way", start.angle)
        t0 = time.perf_counter()
        multi = is_multimode(problem)
        final, problem = problem, problem.for_search()  # the search's oracle
        budget = max(self._slip_budget(problem, MultiModePlanner() if multi else None), 1e-4)
        deadline = time.perf_counter() + self.time_limit  # search and improvement
        model = KinoModel(problem, multi, budget, self.margin)
        t = problem.scenario.task
        kp = model.kino_problem(ob.GoalSpec(t.goal_angle, 1e-9, t.goal_grasp,
                                            t.goal_grasp_tolerance))
        opts = self._options(problem, deadline - time.perf_counter())
        report = None if progress is None else _Progress(progress)
        res = ob.plan(kp, opts, None if report is None else report.search)
        traj, imp = res.trajectory, None
        if self.improve:
            model.recording = False  # rollouts explore, they are not the search's transitions
            imp = improve(kp, opts, traj, model.least_slip, deadline, self.improve_options,
                          None if report is None else report.improving)
            traj = imp.trajectory
        plan = self._plan(problem, model, traj, res.stats, budget, imp,
                          time.perf_counter() - t0)
        if final.robust and final.scenario.is_uncertain:
            plan = self._into_final_cone(plan, final, report)
            plan.stats["planning_time_s"] = time.perf_counter() - t0  # the re-aim included
        search_plan = plan if imp is None else self._plan(problem, model, res.trajectory,
                                                           res.stats, budget, None, 0.0)
        if multi:
            _record_plan_transitions(model.graph, plan)
        # control-boundary states of the search's solution, to mark its vertices in the tree
        raw = res.trajectory
        bounds = np.cumsum(np.concatenate(([0], raw.controls_increments))).astype(int)
        tree = _search_tree(res.tree, model.modes, raw.states[bounds])
        if report is not None:
            report.done(plan)
        return RRTResult(plan, tree, model.graph, search_plan)

    def _options(self, problem: PlanningProblem, time_left: float) -> ob.PlannerOptions:
        goal_grasp = problem.scenario.task.goal_grasp is not None
        weight = 0.5 * self.slip_weight if goal_grasp else self.slip_weight
        return ob.PlannerOptions(planner=self.algorithm, seed=self.seed,
                                 max_step=problem.step, max_increments=self.max_increments,
                                 time_limit=max(time_left, 1e-3),
                                 max_iterations=self.max_iterations,
                                 preferred_weight=weight, preferred_power=self.slip_power,
                                 solutions=self.solutions or 1, goal_bias=self.goal_bias)

    def _plan(self, problem: PlanningProblem, model: KinoModel, traj: ob.Trajectory,
              stats: ob.PlanStats, budget: float, imp, elapsed: float) -> Plan:
        steps = []
        for k in range(traj.steps):
            s0, s1 = model.to_state(traj.states[k]), model.to_state(traj.states[k + 1])
            slip = float(np.hypot(s1.grasp[0] - s0.grasp[0], s1.grasp[1] - s0.grasp[1]))
            steps.append((Step(s0, float(traj.theta[k]), np.array(traj.gripper_delta[k]), slip,
                               s1), model.planning_cone(s0)))
        info = {"planner": self.algorithm, "seed": self.seed, "planning_time_s": elapsed,
                "slip_budget_m": budget,
                "margin_deg": math.degrees(self.margin),
                "iterations": stats.iterations, "tree_vertices": stats.tree_vertices,
                "solutions_found": stats.solutions_found, "search_slip_m": stats.total_slip}
        if imp is not None:
            info.update({"improve_rollouts": imp.rollouts, "improve_accepted": imp.accepted,
                         "improve_converged": imp.converged})
        plan = Plan.from_steps(problem.scenario, bool(problem.robust), steps, info)
        if model.multi:
            plan.stats["modes"] = [seg.mode.label() for seg in plan.segments]
        return plan

    def _into_final_cone(self, plan: Plan, final: PlanningProblem,
                         report: _Progress | None = None) -> Plan:
        """Re-aim the search's plan into the exported robust cone (``final.robust_method``,
        the sound cone by default) and, with ``harden``, so that it also keeps the mode open
        loop for the box vertices (:func:`planning.certify.harden`).
        Without a goal grasp every direction is chosen anew there, so the result depends on
        the search's plan only through its rotation increments (1 deg each on one-mode tasks)."""
        method = final.robust_method
        points = len(rollout_points(final.scenario, HARDEN_DRAWS, HARDEN_SEED))

        def cb(n: int):
            return None if report is None else report.final_stage(method, n)
        out = (harden(plan, draws=HARDEN_DRAWS, method=method, margin=self.margin,
                      progress=cb(points)) if self.harden else None)
        if out is None:
            out = harden(plan, method=method, rollouts=False, margin=self.margin, progress=cb(0))
        if out is None:
            raise NoPlanFound(f"the search's plan leaves the {method} robust cone and cannot "
                              "be re-aimed into it", plan.start.angle)
        return out

    def _slip_budget(self, problem: PlanningProblem, multimode=None) -> float:
        """In-hand slip the plan may use (m): ``slip_factor`` times the robust greedy plan's
        (times the distance to a goal grasp if that is larger); ``slip_budget`` overrides."""
        if self.slip_budget is not None:
            return float(self.slip_budget)
        t = problem.scenario.task
        ref = 0.0
        try:
            ref = (multimode.solve(problem).plan if multimode is not None
                   else GreedyPlanner().solve(problem)).total_slip()
        except NoPlanFound:
            ref = 0.1 * float(np.max(np.ptp(problem.scenario.object.vertices_array, axis=0)))
        if t.goal_grasp is not None:
            g0 = problem.scenario.grasp.position
            ref = max(ref, math.hypot(t.goal_grasp[0] - g0[0], t.goal_grasp[1] - g0[1]))
        return self.slip_factor * ref

    def with_seed(self, seed: int) -> RRTPlanner:
        return replace(self, seed=seed)


def _record_plan_transitions(graph: ModeGraph, plan: Plan) -> None:
    """Add the plan's own mode changes to the graph when the search never took them."""
    segs = plan.segments
    for a, b in zip(segs[:-1], segs[1:], strict=False):
        if not graph.graph.has_edge(a.mode.key, b.mode.key):
            graph.add_transition(a.mode, b.mode, None, reason="improved plan")
