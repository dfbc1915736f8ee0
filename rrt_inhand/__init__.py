"""rrt-inhand: plan, export, simulate and execute robust in-hand pivoting with extrinsic contacts.

The package is layered (imports point one way): :mod:`rrt_inhand.formats` (file models and
validators) <- :mod:`rrt_inhand.planning` / :mod:`rrt_inhand.execution` <-
:mod:`rrt_inhand.experiments` <- :mod:`rrt_inhand.cli`; the mechanics live in
:mod:`contact_modes`, the pictures in :mod:`viz`.

The names below are loaded lazily on first use, so ``import rrt_inhand.execution`` never pulls
in the planners (or OMPL), and importing has no side effects.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "GreedyPlanner": "rrt_inhand.planning.greedy",
    "Planner": "rrt_inhand.planning.problem",
    "PlanningProblem": "rrt_inhand.planning.problem",
    "Plan": "rrt_inhand.formats.plan",
    "PlanStep": "rrt_inhand.formats.plan",
    "Segment": "rrt_inhand.formats.plan",
    "load_plan": "rrt_inhand.formats.plan",
    "plan_from_dict": "rrt_inhand.formats.plan",
    "builtin_scenarios": "rrt_inhand.formats.scenario",
    "load_scenario": "rrt_inhand.formats.scenario",
    "scenario_from_dict": "rrt_inhand.formats.scenario",
    "scenario_to_dict": "rrt_inhand.formats.scenario",
    "ModeBroken": "rrt_inhand.errors",
    "NoPlanFound": "rrt_inhand.errors",
    "NotCertified": "rrt_inhand.errors",
    "PlanFormatError": "rrt_inhand.errors",
    "RobotError": "rrt_inhand.errors",
    "RrtInhandError": "rrt_inhand.errors",
    "ScenarioError": "rrt_inhand.errors",
    "TaskMissed": "rrt_inhand.errors",
    "UsageError": "rrt_inhand.errors",
}

__all__ = sorted(_LAZY)


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'rrt_inhand' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
