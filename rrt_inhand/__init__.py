"""rrt-inhand: plan, export, simulate and execute robust in-hand pivoting with extrinsic contacts.

Planning and files live here; the mechanics in :mod:`contact_modes`, pictures in :mod:`viz`.
"""

from .errors import (
    ModeBroken,
    ModeError,
    NoPlanFound,
    PlanFormatError,
    RobotError,
    RrtInhandError,
    ScenarioError,
)
from .greedy import GreedyPlanner
from .plan import Plan, PlanStep, Segment, load_plan, plan_from_dict
from .problem import Planner, PlanningProblem
from .scenario_io import builtin_scenarios, load_scenario

__all__ = [
    "GreedyPlanner",
    "ModeBroken",
    "ModeError",
    "NoPlanFound",
    "Plan",
    "PlanFormatError",
    "PlanStep",
    "Planner",
    "PlanningProblem",
    "RobotError",
    "RrtInhandError",
    "ScenarioError",
    "Segment",
    "builtin_scenarios",
    "load_plan",
    "load_scenario",
    "plan_from_dict",
]
