"""A plan's gripper waypoints -> the trajectory the executor streams.

The timing law itself (trapezoidal speed profile under speed, acceleration and corner limits)
and the executor's default limits live in :mod:`rrt_inhand.formats.trajectory`, so that the
CSV waypoint table and the plan animation use the same times; this module applies it to plans.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from rrt_inhand.execution.inputs import PlanSpec
from rrt_inhand.formats.trajectory import (
    DEFAULT_CORNER_SHARE,
    DEFAULT_MAX_ACCEL,
    DEFAULT_MAX_SPEED,
    DEFAULT_RATE_HZ,
    Trajectory,
    time_parameterise,
)

__all__ = ["Trajectory", "plan_waypoints", "time_parameterise", "trajectory_from_plan"]


def plan_waypoints(plan: Mapping | PlanSpec) -> np.ndarray:
    """Waypoints of a plan: every step's ``gripper_world``, then ``final``'s (M, 2) m.

    ``plan`` is the plan JSON dict (or a parsed :class:`PlanSpec`); a malformed plan raises
    :class:`PlanFormatError`.
    """
    spec = plan if isinstance(plan, PlanSpec) else PlanSpec.from_dict(plan)
    return np.asarray([pose.gripper_world for pose in spec.poses], dtype=float)


def trajectory_from_plan(
    plan: Mapping | PlanSpec,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    max_speed: float = DEFAULT_MAX_SPEED,
    max_accel: float = DEFAULT_MAX_ACCEL,
    corner_share: float = DEFAULT_CORNER_SHARE,
) -> Trajectory:
    """:func:`time_parameterise` applied to :func:`plan_waypoints` of ``plan``."""
    return time_parameterise(plan_waypoints(plan), rate_hz=rate_hz, max_speed=max_speed,
                             max_accel=max_accel, corner_share=corner_share)
