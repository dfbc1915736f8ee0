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
from contact_modes.geometry import rot
from rrt_inhand.errors import ScenarioError
from rrt_inhand.formats.plan import Plan, plan_from_dict
from rrt_inhand.formats.scenario import scenario_from_dict

__all__ = [
    "ContactSpec",
    "PlanPose",
    "PlanSpec",
    "PlanStep",
    "as_scenario",
    "check_true_values",
    "rot",
]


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


MAX_TRUE_MASS = 100.0  # kg
MAX_TRUE_FRICTION = 10.0


def check_true_values(scenario: Scenario, *, true_grasp=None, true_com=None, true_mass=None,
                      true_friction: Mapping[str, float] | None = None) -> None:
    """Check the simulated object's "true" values against ``scenario`` before a run:
    ``true_grasp`` and ``true_com`` (object frame, m) on the object (inside its polygon),
    ``true_mass`` in (0, :data:`MAX_TRUE_MASS`] kg, ``true_friction`` names among ``grasp``
    and the scenario's surfaces and corners with values in [0, :data:`MAX_TRUE_FRICTION`]
    (the grasp's above 0). :class:`ValueError` naming the value (``true_grasp: ...``)."""
    from contact_modes.geometry import point_in_polygon

    verts = scenario.object.vertices_array
    lo, hi = verts.min(axis=0), verts.max(axis=0)
    for name, v in (("true_grasp", true_grasp), ("true_com", true_com)):
        if v is None:
            continue
        p = np.asarray(v, dtype=float)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f"{name}: expected two finite numbers (m), got {v!r}")
        if not point_in_polygon(p, verts):
            raise ValueError(f"{name}: ({p[0]:g}, {p[1]:g}) m is not on the object (object "
                             f"frame; the object spans x {lo[0]:g}..{hi[0]:g}, "
                             f"y {lo[1]:g}..{hi[1]:g} m)")
    if true_mass is not None and not (isinstance(true_mass, int | float)
                                      and 0.0 < true_mass <= MAX_TRUE_MASS):
        raise ValueError(f"true_mass: {true_mass!r} kg is outside (0, {MAX_TRUE_MASS:g}] kg")
    known = ["grasp"] + [s.name for s in scenario.surfaces] + [c.name for c in scenario.corners]
    for key, mu in (true_friction or {}).items():
        if key not in known:
            raise ValueError(f"true_friction: unknown name {key!r} (expected one of "
                             f"{', '.join(known)})")
        floor = 0.0 if key == "grasp" else -math.inf  # a grasp without friction holds nothing
        if not (isinstance(mu, int | float) and not isinstance(mu, bool) and math.isfinite(mu)
                and 0.0 <= mu <= MAX_TRUE_FRICTION and mu > floor):
            span = "(0" if key == "grasp" else "[0"
            raise ValueError(f"true_friction: {key}={mu!r} is outside {span}, "
                             f"{MAX_TRUE_FRICTION:g}]")
