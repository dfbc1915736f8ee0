"""The plan as the executor walks it: waypoints (flattened over segments) with their contacts.

Built from the one plan reader (:mod:`rrt_inhand.formats.plan`); the scenario is the
mechanics' :class:`contact_modes.Scenario` from :mod:`rrt_inhand.formats.scenario`.
Object pose at a step: ``R_world_obj = R(angle)``,
``p_world_obj = gripper_world - R(angle) @ grasp``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from contact_modes import CornerContact, Scenario, VertexContact
from rrt_inhand.errors import ScenarioError
from rrt_inhand.formats.plan import Plan, plan_from_dict
from rrt_inhand.formats.scenario import scenario_from_dict

__all__ = [
    "ContactSpec",
    "PlanPose",
    "PlanSpec",
    "PlanStep",
    "as_scenario",
    "rot",
]


def rot(angle: float) -> np.ndarray:
    """The planar rotation ``R(angle)`` (2, 2), angle in rad, counter-clockwise positive."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def as_scenario(scenario: Mapping | Scenario) -> Scenario:
    """The mechanics scenario of a scenario table (validated by the one scenario reader) or
    the value itself."""
    if isinstance(scenario, Scenario):
        return scenario
    if not isinstance(scenario, Mapping):
        raise ScenarioError("(scenario)", type(scenario).__name__, "a scenario table")
    return scenario_from_dict(dict(scenario))


@dataclass(frozen=True)
class ContactSpec:
    """One environment contact of a mode.

    ``kind`` "vertex" (object ``vertex`` on ``surface``) or "corner" (environment ``corner`` on
    object face ``face``, ``along`` m from vertex ``face``); ``slide`` in {-1, 0, 1}.
    """

    kind: str
    slide: int
    vertex: int | None = None
    surface: str | None = None
    corner: str | None = None
    face: int | None = None
    along: float | None = None

    @property
    def label(self) -> str:
        if self.kind == "vertex":
            return f"vertex {self.vertex} on {self.surface}"
        return f"corner {self.corner} on face {self.face}"

    @classmethod
    def from_contact(cls, c: VertexContact | CornerContact) -> ContactSpec:
        if isinstance(c, VertexContact):
            return cls(kind="vertex", slide=c.slide, vertex=c.vertex, surface=c.surface)
        return cls(kind="corner", slide=c.slide, corner=c.corner, face=c.face, along=c.along)


@dataclass(frozen=True)
class PlanPose:
    """A planned state: object ``angle`` (rad), ``grasp`` (object frame, m) and the world
    gripper (grasp centre) position ``gripper_world`` (m)."""

    angle: float
    grasp: tuple[float, float]
    gripper_world: tuple[float, float]

    @property
    def p_world_obj(self) -> np.ndarray:
        """``gripper_world - R(angle) @ grasp`` (m)."""
        return np.asarray(self.gripper_world) - rot(self.angle) @ np.asarray(self.grasp)


@dataclass(frozen=True)
class PlanStep:
    """One step: its start pose, the segment index and the segment's mode."""

    pose: PlanPose
    segment: int
    rotation: str
    contacts: tuple[ContactSpec, ...]


@dataclass(frozen=True)
class PlanSpec:
    """The plan as the executor reads it: start, steps (flattened over segments), final;
    ``plan`` is the plan value it was built from (what the pre-flight check reads)."""

    start: PlanPose
    steps: tuple[PlanStep, ...]
    final: PlanPose
    robust: bool
    plan: Plan | None = field(default=None, compare=False, repr=False)

    @property
    def poses(self) -> tuple[PlanPose, ...]:
        """Step start poses then ``final``: one per trajectory waypoint."""
        return tuple(s.pose for s in self.steps) + (self.final,)

    def contacts_at(self, waypoint: int) -> tuple[ContactSpec, ...]:
        """The mode's contacts on the segment leaving waypoint ``waypoint`` (last: final's)."""
        return self.steps[min(waypoint, len(self.steps) - 1)].contacts

    @classmethod
    def from_dict(cls, plan: Mapping) -> PlanSpec:
        """Validate a plan JSON dict with the one plan reader (:class:`PlanFormatError`)."""
        return cls.from_plan(plan_from_dict(plan))

    @classmethod
    def from_plan(cls, plan: Plan) -> PlanSpec:
        steps = []
        for i, seg in enumerate(plan.segments):
            contacts = tuple(ContactSpec.from_contact(c) for c in seg.mode.contacts)
            for st in seg.steps:
                steps.append(PlanStep(pose=PlanPose(st.angle, st.grasp, st.gripper_world),
                                      segment=i, rotation=seg.mode.rotation, contacts=contacts))
        f, s0 = plan.final, plan.start
        return cls(start=PlanPose(s0.angle, s0.grasp, s0.gripper_world), steps=tuple(steps),
                   final=PlanPose(f.angle, f.grasp, f.gripper_world), robust=plan.robust,
                   plan=plan)
