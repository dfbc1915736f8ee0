"""Kinodynamic RRT (and KPIECE1, EST) in OMPL with the robust motion cone as the oracle.

The state is ``x = (phi, gx, gy, ox, oy, along_1, ...)``: object angle (rad), grasp centre in
the object frame (m), the object frame's world origin (m; fixed by the contacts except for a
single sliding contact) and the ``along`` coordinate of each corner contact (m). Validity: the
planning cone (robust by default, nominal with ``--naive``) is non-empty, the grasp centre is
on the object (and inside ``task.grasp_region``) and no vertex penetrates a surface except the
mode's contacts. Controls are ``u`` in ``[0, 1]`` mapped into the cone at every increment's own
start state (see :mod:`rrt_inhand.ompl_backend`), biased towards the cone's least-slip edge so
in-hand slip stays small.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from contact_modes import ContactMode, CornerContact, ModeError
from contact_modes.kinematics import State, arc_solver, step

from . import ompl_backend as ob
from .errors import NoPlanFound
from .greedy import GreedyPlanner
from .plan import Plan, atomic_write
from .problem import PlanningProblem

TREE_FORMAT = "rrt-inhand-tree"


# ------------------------------------------------------------------------------------------
# state <-> vector
# ------------------------------------------------------------------------------------------

def state_to_x(s: State) -> np.ndarray:
    alongs = [c.along for c in s.mode.contacts if isinstance(c, CornerContact)]
    return np.array([s.angle, s.grasp[0], s.grasp[1], s.origin[0], s.origin[1], *alongs])


def x_to_state(x: np.ndarray, mode: ContactMode) -> State:
    contacts = []
    k = 5
    for c in mode.contacts:
        if isinstance(c, CornerContact):
            contacts.append(CornerContact(c.corner, c.face, float(x[k]), c.slide))
            k += 1
        else:
            contacts.append(c)
    return State(float(x[0]), (float(x[1]), float(x[2])), (float(x[3]), float(x[4])),
                 ContactMode(mode.rotation, tuple(contacts)))


# ------------------------------------------------------------------------------------------
# the search tree as a value viz can draw
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class SearchTree:
    """The planner's tree. ``vertices`` (N, 3): phi (rad), gx, gy (m); ``edges`` (E, 2) parent,
    child; ``edge_paths``: per edge the (k+1, 2) world grasp-centre points along it (m);
    ``edge_controls`` (E, 2): u and increments; ``edge_modes``: mode label per edge;
    ``solution``: vertex indices of the solution path, start first."""

    vertices: np.ndarray
    edges: np.ndarray
    edge_paths: tuple[np.ndarray, ...]
    edge_controls: np.ndarray
    edge_modes: tuple[str, ...]
    solution: tuple[int, ...]

    def to_dict(self) -> dict:
        return {
            "format": TREE_FORMAT, "version": 1,
            "vertices": self.vertices.tolist(), "edges": self.edges.tolist(),
            "edge_paths": [p.tolist() for p in self.edge_paths],
            "edge_controls": self.edge_controls.tolist(),
            "edge_modes": list(self.edge_modes), "solution": list(self.solution),
        }

    def save(self, path: str | Path) -> None:
        atomic_write(path, json.dumps(self.to_dict()) + "\n")


def _search_tree(tree: ob.Tree, mode: ContactMode, solution_states: np.ndarray) -> SearchTree:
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
    label = mode.label()
    return SearchTree(tree.vertices[:, :3].copy(), tree.edges.copy(), tuple(paths),
                      np.column_stack([tree.edge_u, tree.edge_increments]),
                      tuple(label for _ in range(len(tree.edges))), sol)


# ------------------------------------------------------------------------------------------
# the planner
# ------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class RRTResult:
    plan: Plan
    tree: SearchTree


@dataclass(frozen=True)
class RRTPlanner:
    """OMPL kinodynamic planner over (angle, grasp) with the cone oracle.

    ``algorithm``: ``rrt`` (default), ``kpiece`` or ``est``; ``seed``: same seed, same plan;
    ``time_limit`` (s) and ``max_iterations`` bound the search; ``slip_weight`` in [0, 1] mixes
    each sampled direction towards the cone's least-slip edge; ``margin_fraction`` keeps
    directions that fraction of the cone's width (at most ``margin_cap`` rad) away from its
    edges; ``solutions``: stop after
    this many solutions and keep the one with the largest least margin. In-hand slip is
    bounded by a budget (a state coordinate accumulates it): ``slip_factor`` (2) times the
    robust greedy plan's slip on the same task, or ``slip_budget`` (m) if given.
    """

    algorithm: str = "rrt"
    seed: int = 0
    time_limit: float = 10.0
    max_iterations: int | None = None
    slip_weight: float = 0.7
    slip_power: float = 8.0
    margin_fraction: float = 0.1
    margin_cap: float = math.radians(0.25)
    solutions: int = 3
    max_increments: int = 10
    goal_bias: float = 0.2
    slip_factor: float = 2.0
    slip_budget: float | None = None
    name: str = "rrt"

    def solve(self, problem: PlanningProblem, progress=None) -> RRTResult:
        scn = problem.scenario
        mode = scn.mode
        start = problem.start_state()
        t = scn.task
        if problem.direction != mode.omega:
            raise NoPlanFound(f"the mode rotates {mode.rotation}, the goal lies the other way",
                              start.angle)
        budget = self._slip_budget(problem)
        # the last coordinate accumulates in-hand slip (m); its bound is the slip budget
        x0 = np.append(state_to_x(start), 0.0)
        n = len(x0)
        verts = scn.object.vertices_array
        lo_phi, hi_phi = sorted((t.start_angle, t.goal_angle))
        pad = math.radians(1.0)
        lower = np.array([lo_phi - pad, verts[:, 0].min(), verts[:, 1].min(), -5.0, -5.0]
                         + [0.0] * (n - 5))
        upper = np.array([hi_phi + pad, verts[:, 0].max(), verts[:, 1].max(), 5.0, 5.0]
                         + [scn.object.face(c.face)[2] for c in mode.contacts
                            if isinstance(c, CornerContact)] + [budget])
        size = float(np.max(np.ptp(verts, axis=0)))
        scale = np.array([max(hi_phi - lo_phi, pad), 0.05 * size, 0.05 * size, 10.0, 10.0]
                         + [1.0] * (n - 5))
        m_frac = self.margin_fraction

        m_cap = self.margin_cap
        goal_angle = t.goal_angle

        memo: dict = {}

        def cone(x):
            key = (float(x[0]), float(x[1]), float(x[2]))
            if key in memo:
                return memo[key]
            c = problem.cone(key[0], key[1:], mode)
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

        def step_fn(x, theta, h):
            s = x_to_state(x, mode)
            try:
                stp = step(scn, s, theta, h, problem.integrator)
            except ModeError:
                return np.full(n, math.nan), np.zeros(2)
            return np.append(state_to_x(stp.end), x[-1] + stp.slip), stp.gripper_delta

        def valid(x):
            return problem.invalid_reason(x_to_state(x, mode)) is None

        goal_grasp = None if t.goal_grasp is None else np.array(t.goal_grasp)

        def preferred(x):
            # without a goal grasp: the cone edge of least in-hand slip (the greedy planner's
            # side, MECHANICS 8); with one: the direction whose slip heads for the goal grasp
            c = cone(x)
            if c is None:
                return 0.0
            sol = arc_solver(scn, float(x[0]), float(x[1]), float(x[2]), mode)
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
                                 solutions=self.solutions, goal_bias=self.goal_bias)
        if progress is not None:
            progress(0, 1)
        t0 = time.perf_counter()
        res = ob.plan(kp, opts)
        elapsed = time.perf_counter() - t0
        traj = res.trajectory
        steps = []
        for k in range(traj.steps):
            s = x_to_state(traj.states[k], mode)
            stp = step(scn, s, float(traj.theta[k]), float(traj.rotation[k]), problem.integrator)
            c = problem.cone(s.angle, s.grasp, mode)
            steps.append((stp, c))
        plan = Plan.from_steps(scn, bool(problem.robust), steps, {
            "planner": self.algorithm, "seed": self.seed, "planning_time_s": elapsed,
            "slip_budget_m": budget,
            "iterations": res.stats.iterations, "tree_vertices": res.stats.tree_vertices,
            "solutions_found": res.stats.solutions_found})
        # control-boundary states of the solution, to mark its vertices in the tree
        bounds = np.cumsum(np.concatenate(([0], traj.controls_increments))).astype(int)
        tree = _search_tree(res.tree, mode, traj.states[bounds])
        if progress is not None:
            progress(1, 1)
        return RRTResult(plan, tree)

    def _slip_budget(self, problem: PlanningProblem) -> float:
        """In-hand slip the plan may use (m): ``slip_factor`` times the robust greedy plan's
        (times the distance to a goal grasp if that is larger); ``slip_budget`` overrides."""
        if self.slip_budget is not None:
            return float(self.slip_budget)
        t = problem.scenario.task
        ref = 0.0
        try:
            ref = GreedyPlanner().solve(problem).total_slip()
        except NoPlanFound:
            ref = 0.1 * float(np.max(np.ptp(problem.scenario.object.vertices_array, axis=0)))
        if t.goal_grasp is not None:
            g0 = problem.scenario.grasp.position
            ref = max(ref, math.hypot(t.goal_grasp[0] - g0[0], t.goal_grasp[1] - g0[1]))
        return self.slip_factor * ref

    def with_seed(self, seed: int) -> RRTPlanner:
        return replace(self, seed=seed)
