"""A multi-mode planner: greedy least-slip stepping in the current contact mode, with guards and
mode re-enumeration at contact events (MECHANICS.md sections 4-6 and 8; section 9's M1).

Inside a mode every step (at most ``problem.step``, 1 deg) takes, like the paper's greedy
planner, the nominal arc point of least in-hand slip whose direction lies in the planning cone
(robust or nominal, counting the active contacts the mode breaks:
:func:`contact_modes.enumerate.mode_cone`); a single sliding contact, whose slip is the same for
every direction, takes the middle of its cone. Steps go through
:func:`contact_modes.guards.step_to_guard`, so a step ends exactly where a vertex meets a
surface, a corner meets a face or a corner runs off its face.

A transition happens at such a guard, when the cone becomes empty, or when a step would leave
the state invalid: the feasible modes at that state are enumerated
(:func:`contact_modes.enumerate.enumerate_modes`), those rotating towards the goal and
respecting the guard (a made contact is kept, a broken one dropped) are ranked (the task's
``goal_contacts`` first, then by cone width) and the first that can take a step is taken. Every
transition is recorded in a :class:`~rrt_inhand.formats.modegraph.ModeGraph`.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from contact_modes import Cone, ConeResult, ContactMode, ModeError
from contact_modes import _kernel as K
from contact_modes.cones import mode_kind
from contact_modes.enumerate import enumerate_modes, mode_cone, same_contacts
from contact_modes.guards import BREAK, MAKE, Guard, project_state, step_to_guard
from contact_modes.kinematics import ArcSolver, State, solve_origin
from rrt_inhand.errors import NoPlanFound
from rrt_inhand.formats.modegraph import ModeGraph, transition_kind
from rrt_inhand.formats.plan import Plan
from rrt_inhand.planning.problem import PlanningProblem

MIN_STEP = 1e-12  # rad: shorter pieces (a guard right at a step's start) are not exported


@dataclass(frozen=True)
class Transition:
    """A mode change the planner made: from ``src`` to ``dst`` at ``state`` (in ``dst``), its
    ``kind`` (make / break / switch), what triggered it (``"guard"``, ``"empty cone"``,
    ``"invalid step"``, ``"start"``) and a one-line reason."""

    src: ContactMode
    dst: ContactMode
    kind: str
    state: State
    trigger: str
    reason: str

    @property
    def angle_deg(self) -> float:
        return math.degrees(self.state.angle)


@dataclass(frozen=True)
class MultiModeResult:
    """The plan (one segment per mode), the mode graph and the transitions in order."""

    plan: Plan
    graph: ModeGraph
    transitions: tuple[Transition, ...]


@dataclass(frozen=True)
class MultiModePlanner:
    """Greedy multi-mode planner.

    ``edge_inset`` (rad) pulls each direction that far inside its cone (0 = the paper's
    greedy choice); ``contact_tol`` (m) decides which contacts are active when modes are
    enumerated; ``max_transitions`` bounds the number of mode changes.
    """

    edge_inset: float = 0.0
    contact_tol: float = 1e-6
    max_transitions: int = 20
    name: str = "multimode"

    def __post_init__(self) -> None:
        if self.edge_inset < 0:
            raise ValueError(f"edge_inset must be >= 0 rad, got {self.edge_inset}")
        if not self.contact_tol > 0:
            raise ValueError(f"contact_tol must be > 0 m, got {self.contact_tol}")
        if self.max_transitions < 0:
            raise ValueError(f"max_transitions must be >= 0, got {self.max_transitions}")

    # -- pieces ---------------------------------------------------------------------------------
    @staticmethod
    def _robust(problem: PlanningProblem):
        return problem.robust_arg

    def cone(self, problem: PlanningProblem, state: State) -> ConeResult:
        """The planning cone of the state's mode (rad), counting the active contacts it breaks,
        with the reason when it is empty."""
        return mode_cone(problem.scenario, state, state.mode, self.contact_tol,
                         self._robust(problem))

    def direction(self, problem: PlanningProblem, state: State, cone: Cone) -> float | None:
        """The step direction (rad): least slip inside the cone, or the middle for a single
        sliding contact. ``None`` when no nominal arc point lies in the cone."""
        scn = problem.scenario
        try:
            kind = mode_kind(state.mode)
        except ModeError:
            return None
        if kind == K.KIND_SLIDE1:
            th = cone.mid
            try:
                ArcSolver(scn, state.angle, state.grasp, state.mode).decompose(th)
            except ModeError:
                return None
            return th
        inset = min(self.edge_inset, 0.49 * cone.width)
        best = ArcSolver(scn, state.angle, state.grasp, state.mode).least_slip(cone, inset)
        return None if best is None else best.theta

    def _try_step(self, problem: PlanningProblem, state: State, h: float):
        """One guarded step from ``state``: (step, guard, cone) or a reason string."""
        res = self.cone(problem, state)
        cone = res.cone
        if cone is None:
            return f"empty cone ({res.reason})"
        theta = self.direction(problem, state, cone)
        if theta is None:
            return "empty cone (no nominal arc point inside the planning cone)"
        try:
            stp, guard = step_to_guard(problem.scenario, state, theta, h, problem.integrator)
        except ModeError as exc:
            return f"invalid step ({exc})"
        if stp.end is not stp.start:
            why = problem.invalid_reason(stp.end)
            if why is not None:
                return f"invalid step ({why})"
        return stp, guard, cone

    # -- transitions ----------------------------------------------------------------------------
    def _enter(self, problem: PlanningProblem, state: State, mode: ContactMode) -> State:
        """The state re-expressed in ``mode`` (origin re-solved from the new contacts)."""
        o = solve_origin(problem.scenario, state.angle, mode, guess=state.origin)
        return project_state(problem.scenario,
                             State(state.angle, state.grasp, (float(o[0]), float(o[1])), mode))

    def _candidates(self, problem: PlanningProblem, state: State, guard: Guard | None
                    ) -> list[tuple[ContactMode, Cone]]:
        scn = problem.scenario
        goal = scn.task.goal_contacts
        out = []
        for m, c in enumerate_modes(scn, state, self.contact_tol, self._robust(problem)):
            if m.omega != problem.direction or m.key == state.mode.key:
                continue
            keys = {x.key for x in m.contacts}
            if guard is not None and guard.kind == MAKE and guard.contact.key not in keys:
                continue
            if guard is not None and guard.kind == BREAK and guard.contact.key in keys:
                continue
            if goal is not None and same_contacts(m, goal):
                m = _in_order_of(m, goal)
            out.append((m, c))
        out.sort(key=lambda mc: (not (goal is not None and mc[0].key == goal.key), -mc[1].width))
        return out

    def _transition(self, problem: PlanningProblem, state: State, trigger: str, reason: str,
                    guard: Guard | None, h: float):
        """Pick the next mode at ``state``: (new state, Transition, first step result)."""
        tried = []
        for mode, _ in self._candidates(problem, state, guard):
            new = self._enter(problem, state, mode)
            got = self._try_step(problem, new, h)
            tried.append(mode.label())
            if isinstance(got, str):
                continue
            stp, g, _ = got
            if g is not None and g.increment <= MIN_STEP:
                continue  # would stop again at once
            kind = transition_kind(state.mode, mode)
            return new, Transition(state.mode, mode, kind, new, trigger, reason), got
        raise NoPlanFound(
            f"{reason} at {math.degrees(state.angle):.4f} deg in {state.mode.label()} and no "
            f"other mode can continue (tried: {', '.join(tried) or 'none feasible'})", state.angle)

    # -- the loop -------------------------------------------------------------------------------
    def solve(self, problem: PlanningProblem, progress=None) -> MultiModeResult:
        t0 = time.perf_counter()
        scn = problem.scenario
        goal = scn.task.goal_angle
        sign = problem.direction
        state = problem.start_state()
        start_mode = state.mode
        graph = ModeGraph(name=scn.name)
        graph.add_mode(state.mode)
        steps: list = []
        transitions: list[Transition] = []
        n_total = max(1, math.ceil(abs(goal - state.angle) / problem.step - 1e-9))
        pending = None  # a first step already computed by a transition

        def change(trigger: str, reason: str, guard: Guard | None, h: float):
            nonlocal state, pending
            if len(transitions) >= self.max_transitions:
                raise NoPlanFound(f"more than {self.max_transitions} mode transitions "
                                  f"(last: {reason})", state.angle)
            new, tr, got = self._transition(problem, state, trigger, reason, guard, h)
            transitions.append(tr)
            graph.add_transition(tr.src, tr.dst, new, tr.kind, reason)
            state, pending = new, got

        if state.mode.omega != sign:
            change("start", f"the start mode rotates {state.mode.rotation}, the goal lies the "
                   "other way", None, min(problem.step, abs(goal - state.angle)))
        while (goal - state.angle) * sign > 1e-12:
            h = min(problem.step, abs(goal - state.angle))
            got = pending if pending is not None else self._try_step(problem, state, h)
            pending = None
            if isinstance(got, str):
                change(got.split(" (")[0], got, None, h)
                continue
            stp, guard, cone = got
            if guard is None or guard.increment > MIN_STEP:
                steps.append((stp, cone))
            state = stp.end
            if progress is not None:
                progress(min(len(steps), n_total), n_total)
            if guard is not None:
                change("guard", guard.reason, guard, min(problem.step, abs(goal - state.angle)))
        if not problem.at_goal(state):
            want = scn.task.goal_contacts
            raise NoPlanFound(
                f"reached {math.degrees(state.angle):.3f} deg in {state.mode.label()}"
                + (f", the task asks for {want.label()}" if want is not None else ""), state.angle)
        stats = {
            "planner": self.name,
            "planning_time_s": time.perf_counter() - t0,
            "transitions": [{"from": t.src.label(), "to": t.dst.label(), "kind": t.kind,
                             "trigger": t.trigger, "angle_deg": t.angle_deg} for t in transitions],
            "modes": [m.label() for m in [start_mode, *(t.dst for t in transitions)]],
        }
        plan = Plan.from_steps(scn, bool(problem.robust), steps, stats)
        return MultiModeResult(plan, graph, tuple(transitions))


def _in_order_of(mode: ContactMode, ref: ContactMode) -> ContactMode:
    """``mode``'s contacts (with their continuous coordinates) in the order ``ref`` lists them."""
    by_key = {c.key: c for c in mode.contacts}
    return ContactMode(mode.rotation, tuple(by_key[c.key] for c in ref.contacts))


__all__ = ["MultiModePlanner", "MultiModeResult", "Transition"]
