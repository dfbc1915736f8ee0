"""The paper's greedy planner (paper Sec. IV; MECHANICS.md section 8), naive and robust.

Per step of object rotation (1 deg, the last one shortened to land on the goal angle), among
the nominal arc points whose gripper direction lies in the planning cone, take the one with the
least translational in-hand slip ``|W_xy| tau_3 / (tau_1 |W_m|)``. It only handles one mode and
ignores a goal grasp. The least-slip choice lies on a cone edge, so its margin is zero.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

from contact_modes.kinematics import ArcSolver, State, step
from rrt_inhand.errors import NoPlanFound
from rrt_inhand.formats.plan import Plan
from rrt_inhand.planning.problem import PlanningProblem


@dataclass(frozen=True)
class GreedyPlanner:
    """Greedy least-slip planner. ``edge_inset`` (rad) pulls the choice that far inside the cone
    (0 = the paper's planner)."""

    edge_inset: float = 0.0
    name: str = "greedy"

    def solve(self, problem: PlanningProblem, progress=None) -> Plan:
        t0 = time.perf_counter()
        scn = problem.scenario
        goal = scn.task.goal_angle
        state: State = problem.start_state()
        sign = problem.direction
        if sign != state.mode.omega:
            raise NoPlanFound(f"the mode rotates {state.mode.rotation}, the goal lies the "
                              "other way", state.angle)
        steps = []
        n_total = max(1, math.ceil(abs(goal - state.angle) / problem.step - 1e-9))
        while (goal - state.angle) * sign > 1e-12:
            cone = problem.cone(state.angle, state.grasp, state.mode)
            if cone is None:
                raise NoPlanFound(
                    f"the {'robust' if problem.robust else 'nominal'} cone is empty at "
                    f"{math.degrees(state.angle):.2f} deg", state.angle)
            inset = min(self.edge_inset, 0.49 * cone.width)
            best = ArcSolver(scn, state.angle, state.grasp, state.mode).least_slip(cone, inset)
            if best is None:
                raise NoPlanFound(f"no nominal arc point inside the cone at "
                                  f"{math.degrees(state.angle):.2f} deg", state.angle)
            h = min(problem.step, abs(goal - state.angle))
            stp = step(scn, state, best.theta, h, problem.integrator)
            reason = problem.invalid_reason(stp.end)
            if reason is not None:
                raise NoPlanFound(f"{reason} at {math.degrees(stp.end.angle):.2f} deg",
                                  stp.end.angle)
            steps.append((stp, cone))
            state = stp.end
            if progress is not None:
                progress(len(steps), n_total)
        return Plan.from_steps(scn, bool(problem.robust), steps, {
            "planner": self.name, "planning_time_s": time.perf_counter() - t0})
