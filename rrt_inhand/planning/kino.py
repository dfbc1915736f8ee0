"""The mechanics behind the OMPL layer: a :class:`PlanningProblem` as a
:class:`~rrt_inhand.planning.ompl.KinoProblem` (state vector, bounds, metric scale, and the
cone, step, validity and direction callables).

The state is ``x = (phi, gx, gy, ox, oy, along_1, ..., mode_index, slip)``: object angle (rad),
grasp centre in the object frame (m), the object frame's world origin (m; fixed by the contacts
except for a single sliding contact), the ``along`` coordinate of each corner contact (m), the
mode's index in the model's mode list and the in-hand slip accumulated so far (m, bounded by
the slip budget). Multi-mode tasks stop steps at guards and switch to the best feasible mode
there (a made contact is kept, the goal mode preferred), recording transitions in a
:class:`~rrt_inhand.formats.modegraph.ModeGraph`.
"""

from __future__ import annotations

import math

import numpy as np

from contact_modes import ContactMode, CornerContact, ModeError, Scenario, VertexContact
from contact_modes.guards import step_to_guard
from contact_modes.kinematics import State, arc_solver, step
from rrt_inhand.formats.modegraph import ModeGraph
from rrt_inhand.planning import ompl as ob
from rrt_inhand.planning.multimode import MultiModePlanner
from rrt_inhand.planning.problem import PlanningProblem

MARGIN_FRACTION = 0.49  # of a cone narrower than 2 margin: directions stay near its middle
_MEMO_SIZE = 4096  # cones remembered per model (states are revisited by propagator and checker)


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


def is_multimode(problem: PlanningProblem) -> bool:
    """Whether the task needs guards and mode switches: it names another end mode, or the
    environment has features the start mode does not touch."""
    scn = problem.scenario
    start = problem.start_state()
    t = scn.task
    touched = {c.surface if isinstance(c, VertexContact) else c.corner
               for c in start.mode.contacts}
    return ((t.goal_contacts is not None and t.goal_contacts.key != start.mode.key)
            or len(scn.surfaces) + len(scn.corners) > len(touched))


class KinoModel:
    """Callables of the kinodynamic problem over the state vector (see the module docstring).

    ``budget`` (m) bounds the accumulated slip; ``margin`` (rad): :meth:`cone` hands the OMPL
    layer the planning cone shrunk by ``min(margin, 0.49 width)`` at each edge, so every
    direction keeps ``margin`` from both edges, or sits near the middle of a cone narrower than
    ``2 margin`` (e.g. the 0.18 deg cones of an edge pivot).
    """

    def __init__(self, problem: PlanningProblem, multi: bool, budget: float, margin: float) -> None:
        scn = problem.scenario
        self.problem = problem
        self.scn = scn
        self.multi = multi
        self.margin = margin
        self.budget = budget
        self.mm = MultiModePlanner()
        start = problem.start_state()
        self.modes: list[ContactMode] = [start.mode]
        self._index = {start.mode.key: 0}
        self.graph = ModeGraph(name=scn.name)
        self.graph.add_mode(start.mode)
        self.recording = True  # transitions go into the graph (off while the plan is improved)
        self.x0 = state_to_x(start, scn, 0, 0.0)
        t = scn.task
        self.goal_angle = t.goal_angle
        self.goal_key = None if t.goal_contacts is None else t.goal_contacts.key
        self.goal_grasp = None if t.goal_grasp is None else np.array(t.goal_grasp)
        self._memo: dict = {}

    # -- bounds and metric ---------------------------------------------------------------------
    def bounds(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(lower, upper, scale) of the state vector: angle padded 1 deg around the task,
        grasp within the object's box, slip within the budget; the metric weighs angle and
        grasp, hardly the origin, alongs and mode index."""
        scn, t = self.scn, self.scn.task
        verts = scn.object.vertices_array
        lo_phi, hi_phi = sorted((t.start_angle, t.goal_angle))
        pad = math.radians(1.0)
        nc = len(scn.corners)
        lower = np.array([lo_phi - pad, verts[:, 0].min(), verts[:, 1].min(), -5.0, -5.0]
                         + [0.0] * nc + [0.0, 0.0])
        longest = max(scn.object.face(k)[2] for k in range(len(verts)))
        upper = np.array([hi_phi + pad, verts[:, 0].max(), verts[:, 1].max(), 5.0, 5.0]
                         + [longest] * nc + [64.0, self.budget])
        size = float(np.max(np.ptp(verts, axis=0)))
        scale = np.array([max(hi_phi - lo_phi, pad), 0.05 * size, 0.05 * size, 10.0, 10.0]
                         + [1.0] * nc + [1e3, 10.0])
        return lower, upper, scale

    def kino_problem(self, goal: ob.GoalSpec) -> ob.KinoProblem:
        lower, upper, scale = self.bounds()
        return ob.KinoProblem(self.x0, lower, upper, self.cone, self.step, goal, self.valid,
                              self.preferred, scale)

    # -- states and modes ----------------------------------------------------------------------
    def to_state(self, x) -> State:
        return x_to_state(x, self.scn, self.modes)

    def known(self, x) -> bool:
        """Whether ``x``'s mode index names a mode of the list (EST and KPIECE1 sample states
        and ask about random indices too)."""
        k = float(x[-2])
        return k == int(k) and 0 <= k < len(self.modes)

    def mode_index(self, m: ContactMode) -> int:
        if m.key not in self._index:
            self._index[m.key] = len(self.modes)
            self.modes.append(m)
        return self._index[m.key]

    # -- the oracle ----------------------------------------------------------------------------
    def planning_cone(self, state: State):
        """The planning cone (rad) at a state: the mode's cone counting broken contacts in
        multi-mode tasks, else :meth:`PlanningProblem.cone` (the one oracle of the planners)."""
        if self.multi:
            return self.mm.cone(self.problem, state).cone
        return self.problem.cone(state.angle, state.grasp, state.mode)

    def cone(self, x):
        """``(lo + m, hi - m)`` of the planning cone at ``x`` (rad, ``m`` the margin, see the
        class), or ``None``; on the goal angle the motion ends, so an empty cone there is
        ``(0, 0)``."""
        key = tuple(x.tolist()[:5] + [float(x[-2])])
        if key in self._memo:
            return self._memo[key]
        if not self.known(x):
            return None
        c = self.planning_cone(self.to_state(x))
        if c is None:
            out = (0.0, 0.0) if key[0] == self.goal_angle else None
        else:
            m = min(self.margin, MARGIN_FRACTION * c.width)
            out = (c.lo + m, c.hi - m)
        if len(self._memo) > _MEMO_SIZE:
            self._memo.clear()
        self._memo[key] = out
        return out

    def switch(self, state: State, guard) -> State:
        """The state in the best feasible next mode at a guard or an empty cone."""
        for m, _ in self.mm._candidates(self.problem, state, guard):
            new = self.mm._enter(self.problem, state, m)
            if self.recording:
                self.graph.add_transition(state.mode, new.mode, new,
                                          reason=None if guard is None else guard.reason)
            return new
        return state

    def step(self, x, theta, h):
        """One increment: ``(x_next, gripper_delta)``; NaNs when the kinematics refuses."""
        s0 = self.to_state(x)
        problem = self.problem
        try:
            if self.multi:
                stp, guard = step_to_guard(self.scn, s0, theta, h, problem.integrator)
            else:
                stp, guard = step(self.scn, s0, theta, h, problem.integrator), None
        except ModeError:
            return np.full(len(x), math.nan), np.zeros(2)
        end = stp.end
        if self.multi and (guard is not None or self.planning_cone(end) is None):
            end = self.switch(end, guard)
        return (state_to_x(end, self.scn, self.mode_index(end.mode), float(x[-1]) + stp.slip),
                stp.gripper_delta)

    def valid(self, x) -> bool:
        if not self.known(x):
            return False
        s_ = self.to_state(x)
        if self.goal_key is not None and float(x[0]) == self.goal_angle and s_.mode.key != self.goal_key:
            return False  # the task asks to end in another mode
        return self.problem.invalid_reason(s_) is None

    # -- directions ----------------------------------------------------------------------------
    def preferred(self, x) -> float:
        """The sampling bias (rad): without a goal grasp the least-slip edge of the cone (the
        greedy planner's side, MECHANICS 8); with one, the direction whose slip heads for the
        goal grasp."""
        c = self.cone(x)
        if c is None:
            return 0.0
        if self.goal_grasp is None:
            return self._least_cost(x, c, None)
        cands = [c[0] + f * (c[1] - c[0]) for f in (0.0, 0.25, 0.5, 0.75, 1.0)]
        return self._least_cost(x, cands, self._grasp_need(x))

    def least_slip(self, x) -> float:
        """The direction (rad) of least in-hand slip inside ``[lo + margin, hi - margin]`` at
        ``x``: the better edge unless the middle slips less."""
        c = self.cone(x)
        if c is None:
            return 0.0
        return self._least_cost(x, (c[0], c[1], 0.5 * (c[0] + c[1])), None)

    def _grasp_need(self, x) -> np.ndarray:
        return (self.goal_grasp - x[1:3]) / max(abs(self.goal_angle - float(x[0])), 1e-3)

    def _least_cost(self, x, cands, need) -> float:
        sol = arc_solver(self.scn, float(x[0]), float(x[1]), float(x[2]), self.to_state(x).mode)
        if need is not None:
            R = np.array([[math.cos(x[0]), -math.sin(x[0])], [math.sin(x[0]), math.cos(x[0])]])
        best, best_cost = cands[0], math.inf
        for th in cands:
            try:
                dec = sol.decompose(th)
            except ModeError:
                continue
            cost = dec.slip if need is None else float(np.hypot(*(-(R.T @ dec.v_h[:2]) - need)))
            if cost < best_cost:
                best, best_cost = th, cost
        return best
