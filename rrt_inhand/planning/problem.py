"""A planning problem: scenario plus the choices that make its cone oracle (built once, solved
by any :class:`Planner`)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from contact_modes import Cone, ContactMode, Scenario, nominal_oracle, robust_oracle
from contact_modes.cones import box_robust_cone
from contact_modes.constants import MAX_STEP
from contact_modes.geometry import point_in_polygon
from contact_modes.kinematics import State, initial_state, penetration
from rrt_inhand.formats.scenario import check_can_hold

ROBUST_METHODS = ("sound", "vertex", "box")
"""How robust cones may be computed (``contact_modes``): ``sound``, the certified worst case
over the whole uncertainty box (docs/robust-cones.md); ``vertex``, the paper's eq. 13 at the
box vertices (not sound, for comparison); ``box``, a grid plus optimiser."""
DEFAULT_ROBUST_METHOD = "sound"
"""The robust cone of every exported plan, of the greedy planners and of certification."""
SEARCH_ROBUST_METHOD = DEFAULT_ROBUST_METHOD
"""The robust oracle inside the OMPL search: the sound cone as everywhere else (2.9-4.7x the
vertex rule per query on S1 and S2, docs/robust-cones.md section 6; planning medians within
1.0-1.4x of the vertex rule's, README). ``"vertex"`` stays selectable. The search's plan is
then re-integrated and hardened in the sound cone (planning.certify.harden)."""


def robust_cone(scenario: Scenario, angle: float, grasp, mode: ContactMode,
                method: str = DEFAULT_ROBUST_METHOD) -> Cone | None:
    """THE robust oracle of the planners (rad): the cone of ``mode`` at ``(angle, grasp)``
    valid for every scenario in the uncertainty box, by ``method`` (:data:`ROBUST_METHODS`);
    ``None`` when empty. The multi-mode planners pass ``method`` on to
    :func:`contact_modes.enumerate.mode_cone` through :attr:`PlanningProblem.robust_arg`."""
    if method == "box":
        return box_robust_cone(scenario, angle, grasp, mode).cone
    if method in ("sound", "vertex"):
        return robust_oracle(scenario, mode, method).intersection(angle, grasp).cone
    raise ValueError(f"robust method must be one of {ROBUST_METHODS}, not {method!r}")


@dataclass(frozen=True)
class PlanningProblem:
    """What to plan: the scenario and how cones are judged.

    ``robust`` plans with the robust cone (default when the scenario declares uncertainty);
    ``robust_method`` (:data:`ROBUST_METHODS`, default ``"sound"``) judges exported plans;
    ``search_method`` is the OMPL search's oracle (default ``"sound"`` too; ``"vertex"`` is
    faster and not sound) before the plan is re-aimed into the ``robust_method`` cone;
    ``step`` (rad) is the largest rotation increment of an exported step (<= 1 deg);
    ``penetration_tol`` (m) how far a non-contact vertex may sink into a surface.
    """

    scenario: Scenario
    robust: bool | None = None
    robust_method: str = DEFAULT_ROBUST_METHOD
    search_method: str = SEARCH_ROBUST_METHOD
    step: float = MAX_STEP
    integrator: str = "rk2"
    penetration_tol: float = 1e-4

    def __post_init__(self) -> None:
        if self.robust is None:
            object.__setattr__(self, "robust", self.scenario.is_uncertain)
        for name in ("robust_method", "search_method"):
            if getattr(self, name) not in ROBUST_METHODS:
                raise ValueError(f"{name} must be one of {ROBUST_METHODS}, not "
                                 f"{getattr(self, name)!r}")
        if not 0 < self.step <= MAX_STEP + 1e-12:
            raise ValueError("step must be in (0, 1 deg]")
        check_can_hold(self.scenario)  # paper assumption 3 at the task's start

    @property
    def direction(self) -> int:
        """Sign of the angle change from start to goal."""
        return 1 if self.scenario.task.goal_angle >= self.scenario.task.start_angle else -1

    def cone(self, angle: float, grasp, mode: ContactMode | None = None) -> Cone | None:
        """The planning cone at a state: robust (per ``robust_method``) or nominal (rad)."""
        m = self.scenario.mode if mode is None else mode
        if not self.robust:
            return nominal_oracle(self.scenario, m).intersection(angle, grasp).cone
        return robust_cone(self.scenario, angle, grasp, m, self.robust_method)

    def for_search(self) -> PlanningProblem:
        """The same problem judged by :attr:`search_method` (the OMPL search's oracle)."""
        return replace(self, robust_method=self.search_method)

    @property
    def robust_arg(self) -> bool | str:
        """The ``robust`` argument of ``contact_modes``' mode functions: ``False`` (nominal)
        or the robust method."""
        return self.robust_method if self.robust else False

    def start_state(self) -> State:
        return initial_state(self.scenario)

    def invalid_reason(self, state: State) -> str | None:
        """Why a state is not valid (grasp off the object or outside the region, penetration),
        or ``None``. The cone is checked separately."""
        scn = self.scenario
        g = np.array(state.grasp)
        if not point_in_polygon(g, scn.object.vertices_array):
            return "the grasp centre left the object"
        region = scn.task.grasp_region
        if region is not None and not (region[0][0] <= g[0] <= region[1][0]
                                       and region[0][1] <= g[1] <= region[1][1]):
            return "the grasp centre left task.grasp_region"
        pen = penetration(scn, state, self.penetration_tol)
        if pen:
            v, s, d = pen[0]
            return f"vertex {v} penetrates {s} by {d * 1e3:.2f} mm"
        return None

    def goal_error(self, state: State) -> tuple[float, float]:
        """(angle error rad, grasp error m or 0 without a goal grasp)."""
        t = self.scenario.task
        ea = abs(state.angle - t.goal_angle)
        eg = 0.0
        if t.goal_grasp is not None:
            eg = float(np.hypot(state.grasp[0] - t.goal_grasp[0], state.grasp[1] - t.goal_grasp[1]))
        return ea, eg

    def at_goal(self, state: State) -> bool:
        t = self.scenario.task
        ea, eg = self.goal_error(state)
        ok_mode = t.goal_contacts is None or state.mode.key == t.goal_contacts.key
        return ea <= t.goal_angle_tolerance and eg <= t.goal_grasp_tolerance and ok_mode


class Planner(Protocol):
    """Plug-in point: anything that turns a problem into a plan (or raises NoPlanFound)."""

    def solve(self, problem: PlanningProblem):  # -> rrt_inhand.formats.plan.Plan
        ...
