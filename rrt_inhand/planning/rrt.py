"""Kinodynamic RRT (and KPIECE1, EST) in OMPL with the robust motion cone as the oracle.

The state is ``x = (phi, gx, gy, ox, oy, along_1, ...)``: object angle (rad), grasp centre in
the object frame (m), the object frame's world origin (m; fixed by the contacts except for a
single sliding contact) and the ``along`` coordinate of each corner contact (m). Validity: the
planning cone (robust by default, nominal with ``--naive``) is non-empty, the grasp centre is
on the object (and inside ``task.grasp_region``) and no vertex penetrates a surface except the
mode's contacts. Controls are ``u`` in ``[0, 1]`` mapped into the cone at every increment's own
start state (see :mod:`rrt_inhand.planning.ompl`), biased towards the cone's least-slip edge so
in-hand slip stays small.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace

import numpy as np

from contact_modes import ContactMode, CornerContact, ModeError, Scenario, VertexContact
from contact_modes.guards import step_to_guard
from contact_modes.kinematics import State, Step, arc_solver, step
from rrt_inhand.errors import NoPlanFound
from rrt_inhand.formats.modegraph import ModeGraph
from rrt_inhand.formats.plan import Plan
from rrt_inhand.formats.tree import SearchTree
from rrt_inhand.planning import ompl as ob
from rrt_inhand.planning.greedy import GreedyPlanner
from rrt_inhand.planning.multimode import MultiModePlanner
from rrt_inhand.planning.problem import PlanningProblem

# ------------------------------------------------------------------------------------------
# state <-> vector
# ------------------------------------------------------------------------------------------

def state_to_x(s: State, scn: Scenario, mode_index: int = 0, slip: float = 0.0) -> np.ndarray:
    """The planner's vector: angle, grasp, origin, one ``along`` slot per scenario corner (0
    when that corner is not in contact), the mode's index in the planner's mode list, and the
    in-hand slip accumulated so far (m)."""
    alongs = [0.0] * len(scn.corners)
    names = [c.name for c in scn.corners]
    for c in s.mode.contacts:
        if isinstance(c, CornerContact):
            alongs[names.index(c.corner)] = c.along
    return np.array([s.angle, s.grasp[0], s.grasp[1], s.origin[0], s.origin[1], *alongs,
                     float(mode_index), slip])


def x_to_state(x: np.ndarray, scn: Scenario, modes: list[ContactMode]) -> State:
    """Inverse of :func:`state_to_x` (``modes`` is the planner's mode list)."""
    mode = modes[int(x[-2])]
    names = [c.name for c in scn.corners]
    contacts = tuple(CornerContact(c.corner, c.face, float(x[5 + names.index(c.corner)]), c.slide)
                     if isinstance(c, CornerContact) else c for c in mode.contacts)
    return State(float(x[0]), (float(x[1]), float(x[2])), (float(x[3]), float(x[4])),
                 ContactMode(mode.rotation, contacts))


def _search_tree(tree: ob.Tree, modes: list[ContactMode], solution_states: np.ndarray
                 ) -> SearchTree:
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


# ------------------------------------------------------------------------------------------
# the planner
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RRTResult:
    """The plan, the search tree and the contact-mode graph of the transitions the search took."""

    plan: Plan
    tree: SearchTree
    graph: ModeGraph


@dataclass(frozen=True)
class RRTPlanner:
    """OMPL kinodynamic planner over (angle, grasp) with the cone oracle.

    ``algorithm``: ``rrt`` (default), ``kpiece`` or ``est``; ``seed``: same seed, same plan;
    ``time_limit`` (s) and ``max_iterations`` bound the search; ``slip_weight`` in [0, 1] mixes
    each sampled direction towards the cone's least-slip edge; ``margin_fraction`` keeps
    directions that fraction of the cone's width (at most ``margin_cap`` rad) away from its
    edges; ``solutions``: stop after
    this many solutions and keep the one with the largest least margin (default 2, 1 for
    multi-mode searches, whose propagations cost more). In-hand slip is
    bounded by a budget (a state coordinate accumulates it): ``slip_factor`` (2) times the
    robust greedy plan's slip on the same task, or ``slip_budget`` (m) if given.
    """

    algorithm: str = "rrt"
    seed: int = 0
    time_limit: float = 10.0
    max_iterations: int | None = None
    slip_weight: float = 0.85
    slip_power: float = 8.0
    margin_fraction: float = 0.1
    margin_cap: float = math.radians(0.25)
    solutions: int | None = None
    max_increments: int = 10
    goal_bias: float = 0.2
    slip_factor: float = 2.0
    slip_budget: float | None = None
    name: str = "rrt"

    def solve(self, problem: PlanningProblem, progress=None) -> RRTResult:  # noqa: C901 - to split
        scn = problem.scenario
        start = problem.start_state()
        t = scn.task
        if problem.direction != start.mode.omega:
            raise NoPlanFound(f"the mode rotates {start.mode.rotation}, the goal lies the "
                              "other way", start.angle)
        # multi-mode when the task names another end mode or the environment has features the
        # start mode does not touch: the propagator then stops steps at guards and switches to
        # the best feasible mode there (a made contact is kept, the goal mode preferred)
        touched = {c.surface if isinstance(c, VertexContact) else c.corner
                   for c in start.mode.contacts}
        multi = ((t.goal_contacts is not None and t.goal_contacts.key != start.mode.key)
                 or len(scn.surfaces) + len(scn.corners) > len(touched))
        mm = MultiModePlanner()
        modes: list[ContactMode] = [start.mode]
        index = {start.mode.key: 0}
        graph = ModeGraph(name=scn.name)
        graph.add_mode(start.mode)
        # a zero budget (a task the greedy plan does without slip) would collapse the bounds
        budget = max(self._slip_budget(problem, mm if multi else None), 1e-4)
        x0 = state_to_x(start, scn, 0, 0.0)
        n = len(x0)
        verts = scn.object.vertices_array
        lo_phi, hi_phi = sorted((t.start_angle, t.goal_angle))
        pad = math.radians(1.0)
        nc = len(scn.corners)
        lower = np.array([lo_phi - pad, verts[:, 0].min(), verts[:, 1].min(), -5.0, -5.0]
                         + [0.0] * nc + [0.0, 0.0])
        longest = max(scn.object.face(k)[2] for k in range(len(verts)))
        upper = np.array([hi_phi + pad, verts[:, 0].max(), verts[:, 1].max(), 5.0, 5.0]
                         + [longest] * nc + [64.0, budget])
        size = float(np.max(np.ptp(verts, axis=0)))
        # metric weights: angle and grasp matter, the origin, alongs and mode index hardly
        scale = np.array([max(hi_phi - lo_phi, pad), 0.05 * size, 0.05 * size, 10.0, 10.0]
                         + [1.0] * nc + [1e3, 10.0])
        m_frac, m_cap = self.margin_fraction, self.margin_cap
        goal_angle = t.goal_angle
        goal_key = None if t.goal_contacts is None else t.goal_contacts.key

        def to_state(x) -> State:
            return x_to_state(x, scn, modes)

        def known(x) -> bool:
            # planners that sample states (EST, KPIECE1) also ask about random mode indices
            k = float(x[-2])
            return k == int(k) and 0 <= k < len(modes)

        def mode_index(m: ContactMode) -> int:
            if m.key not in index:
                index[m.key] = len(modes)
                modes.append(m)
            return index[m.key]

        def planning_cone(state: State):
            if multi:
                return mm.cone(problem, state).cone
            return problem.cone(state.angle, state.grasp, state.mode)

        memo: dict = {}

        def cone(x):
            key = tuple(x.tolist()[:5] + [float(x[-2])])
            if key in memo:
                return memo[key]
            if not known(x):
                return None
            c = planning_cone(to_state(x))
            if c is None:
                # motions end on the goal angle and never leave it: no cone needed there
                out = (0.0, 0.0) if key[0] == goal_angle else None
            else:
                m = min(m_frac * c.width, m_cap)
                out = (c.lo + m, c.hi - m)
            if len(memo) > 4096:
                memo.clear()
            memo[key] = out
            return out

        def switch(state: State, guard) -> State:
            for m, _ in mm._candidates(problem, state, guard):
                new = mm._enter(problem, state, m)
                graph.add_transition(state.mode, new.mode, new,
                                     reason=None if guard is None else guard.reason)
                return new
            return state

        def step_fn(x, theta, h):
            s0 = to_state(x)
            try:
                if multi:
                    stp, guard = step_to_guard(scn, s0, theta, h, problem.integrator)
                else:
                    stp, guard = step(scn, s0, theta, h, problem.integrator), None
            except ModeError:
                return np.full(n, math.nan), np.zeros(2)
            end = stp.end
            if multi and (guard is not None or planning_cone(end) is None):
                end = switch(end, guard)
            return (state_to_x(end, scn, mode_index(end.mode), float(x[-1]) + stp.slip),
                    stp.gripper_delta)

        def valid(x):
            if not known(x):
                return False
            s_ = to_state(x)
            if goal_key is not None and float(x[0]) == goal_angle and s_.mode.key != goal_key:
                return False  # the task asks to end in another mode
            return problem.invalid_reason(s_) is None

        goal_grasp = None if t.goal_grasp is None else np.array(t.goal_grasp)

        def preferred(x):
            # without a goal grasp: the cone edge of least in-hand slip (the greedy planner's
            # side, MECHANICS 8); with one: the direction whose slip heads for the goal grasp
            c = cone(x)
            if c is None:
                return 0.0
            sol = arc_solver(scn, float(x[0]), float(x[1]), float(x[2]), to_state(x).mode)
            if goal_grasp is None:
                cands = c
            else:
                cands = [c[0] + f * (c[1] - c[0]) for f in (0.0, 0.25, 0.5, 0.75, 1.0)]
                R = np.array([[math.cos(x[0]), -math.sin(x[0])], [math.sin(x[0]), math.cos(x[0])]])
                need = (goal_grasp - x[1:3]) / max(abs(goal_angle - float(x[0])), 1e-3)
            best, best_cost = c[0], math.inf
            for th in cands:
                try:
                    dec = sol.decompose(th)
                except ModeError:
                    continue
                if goal_grasp is None:
                    cost = dec.slip
                else:
                    cost = float(np.hypot(*(-(R.T @ dec.v_h[:2]) - need)))
                if cost < best_cost:
                    best, best_cost = th, cost
            return best

        goal = ob.GoalSpec(t.goal_angle, 1e-9, t.goal_grasp, t.goal_grasp_tolerance)
        kp = ob.KinoProblem(x0, lower, upper, cone, step_fn, goal, valid, preferred, scale)
        weight = self.slip_weight if t.goal_grasp is None else 0.5 * self.slip_weight
        opts = ob.PlannerOptions(planner=self.algorithm, seed=self.seed,
                                 max_step=problem.step, max_increments=self.max_increments,
                                 time_limit=self.time_limit, max_iterations=self.max_iterations,
                                 preferred_weight=weight, preferred_power=self.slip_power,
                                 solutions=self.solutions or (1 if multi else 2),
                                 goal_bias=self.goal_bias)
        if progress is not None:
            progress(0, 1)
        t0 = time.perf_counter()
        res = ob.plan(kp, opts)
        elapsed = time.perf_counter() - t0
        traj = res.trajectory
        steps = []
        for k in range(traj.steps):
            s0, s1 = to_state(traj.states[k]), to_state(traj.states[k + 1])
            slip = float(np.hypot(s1.grasp[0] - s0.grasp[0], s1.grasp[1] - s0.grasp[1]))
            steps.append((Step(s0, float(traj.theta[k]), np.array(traj.gripper_delta[k]), slip,
                               s1), planning_cone(s0)))
        plan = Plan.from_steps(scn, bool(problem.robust), steps, {
            "planner": self.algorithm, "seed": self.seed, "planning_time_s": elapsed,
            "slip_budget_m": budget,
            "iterations": res.stats.iterations, "tree_vertices": res.stats.tree_vertices,
            "solutions_found": res.stats.solutions_found})
        # control-boundary states of the solution, to mark its vertices in the tree
        bounds = np.cumsum(np.concatenate(([0], traj.controls_increments))).astype(int)
        tree = _search_tree(res.tree, modes, traj.states[bounds])
        if progress is not None:
            progress(1, 1)
        if multi:
            plan.stats["modes"] = [seg.mode.label() for seg in plan.segments]
        return RRTResult(plan, tree, graph)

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
