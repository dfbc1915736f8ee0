"""The parts of a scenario dict and a plan dict the executor reads, as validated values.

The scenario is the TOML-shaped dict of ``INTERFACES.md`` (SI units); the plan is the plan JSON
dict (``format = "rrt-inhand-plan"``, version 1) with ``gripper_world`` on every step, on
``start`` and on ``final``. Object pose at a step: ``R_world_obj = R(angle)``,
``p_world_obj = gripper_world - R(angle) @ grasp``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from contact_modes import Scenario
from rrt_inhand.errors import PlanFormatError, ScenarioError

__all__ = [
    "ContactSpec",
    "CornerSpec",
    "PlanPose",
    "PlanSpec",
    "PlanStep",
    "ScenarioSpec",
    "SurfaceSpec",
    "rot",
]


def rot(angle: float) -> np.ndarray:
    """The planar rotation ``R(angle)`` (2, 2), angle in rad, counter-clockwise positive."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _vec2(value: object, key: str, err=ScenarioError) -> tuple[float, float]:
    try:
        x, y = (float(c) for c in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        if err is ScenarioError:
            raise ScenarioError(key, value, "a pair [x, y] of numbers") from None
        raise PlanFormatError(f"{key}: got {value!r}, expected a pair [x, y] of numbers") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        if err is ScenarioError:
            raise ScenarioError(key, value, "finite numbers")
        raise PlanFormatError(f"{key}: got {value!r}, expected finite numbers")
    return (x, y)


def _num(d: Mapping, key: str, path: str, *, default: float | None = None,
         positive: bool = False, nonneg: bool = False) -> float:
    if key not in d:
        if default is None:
            raise ScenarioError(f"{path}{key}", None, "a number (key missing)")
        return float(default)
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ScenarioError(f"{path}{key}", v, "a finite number")
    if positive and v <= 0:
        raise ScenarioError(f"{path}{key}", v, "a positive number")
    if nonneg and v < 0:
        raise ScenarioError(f"{path}{key}", v, "a non-negative number")
    return float(v)


@dataclass(frozen=True)
class SurfaceSpec:
    """Environment half-plane: ``point`` (world, m), unit ``normal`` out of the environment."""

    name: str
    point: tuple[float, float]
    normal: tuple[float, float]
    friction: float


@dataclass(frozen=True)
class CornerSpec:
    """Environment convex corner (a box edge along z) at ``point`` (world, m)."""

    name: str
    point: tuple[float, float]
    friction: float


@dataclass(frozen=True)
class ScenarioSpec:
    """What the executor and the simulator need from a scenario dict.

    ``vertices`` (K, 2) object frame, CCW, m; ``mass`` kg; ``com`` object frame, m; grasp:
    ``grasp_position`` object frame m, ``grasp_friction`` mu_g, ``grasp_force`` N_g (N, per
    finger), ``patch_radius`` m, ``fingers``, ``kappa`` m (default 0.6 * patch_radius).
    """

    name: str
    vertices: np.ndarray
    mass: float
    com: tuple[float, float]
    grasp_position: tuple[float, float]
    grasp_friction: float
    grasp_force: float
    patch_radius: float
    fingers: int
    kappa: float
    surfaces: tuple[SurfaceSpec, ...]
    corners: tuple[CornerSpec, ...]

    def __post_init__(self) -> None:
        self.vertices.setflags(write=False)

    @property
    def grasp_limit_force(self) -> float:
        """``F = fingers * mu_g * N_g`` (N), MECHANICS section 2."""
        return self.fingers * self.grasp_friction * self.grasp_force

    @property
    def tau(self) -> np.ndarray:
        """Limit-surface semi-axes squared ``[F^2, F^2, (kappa F)^2]`` (paper eq. 1)."""
        f = self.grasp_limit_force
        return np.array([f * f, f * f, (self.kappa * f) ** 2])

    def surface(self, name: str) -> SurfaceSpec:
        for s in self.surfaces:
            if s.name == name:
                return s
        raise ScenarioError("surfaces", name, f"one of {[s.name for s in self.surfaces]}")

    def corner(self, name: str) -> CornerSpec:
        for c in self.corners:
            if c.name == name:
                return c
        raise ScenarioError("corners", name, f"one of {[c.name for c in self.corners]}")

    @classmethod
    def from_dict(cls, scenario: Mapping) -> ScenarioSpec:
        """Validate the scenario dict with the project's one scenario validator
        (:meth:`contact_modes.Scenario.from_dict`, :class:`ScenarioError` naming a bad key) and
        keep what the executor reads."""
        if not isinstance(scenario, Mapping):
            raise ScenarioError("<scenario>", type(scenario).__name__, "a mapping (TOML table)")
        return cls.from_scenario(Scenario.from_dict(dict(scenario)))

    @classmethod
    def from_scenario(cls, scn: Scenario) -> ScenarioSpec:
        g = scn.grasp
        if g.fingers not in (1, 2):
            raise ScenarioError("grasp.fingers", g.fingers, "1 or 2 (a parallel jaw)")
        return cls(name=scn.name, vertices=scn.object.vertices_array.astype(float),
                   mass=scn.object.mass, com=scn.object.com, grasp_position=g.position,
                   grasp_friction=g.friction, grasp_force=g.force, patch_radius=g.patch_radius,
                   fingers=g.fingers, kappa=float(g.kappa),
                   surfaces=tuple(SurfaceSpec(name=s.name, point=s.point, normal=s.normal,
                                              friction=s.friction) for s in scn.surfaces),
                   corners=tuple(CornerSpec(name=c.name, point=c.point, friction=c.friction)
                                 for c in scn.corners))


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
    def from_dict(cls, c: Mapping, key: str) -> ContactSpec:
        if not isinstance(c, Mapping):
            raise PlanFormatError(f"{key}: got {c!r}, expected a contact table")
        slide = c.get("slide", 0)
        if slide not in (-1, 0, 1) or isinstance(slide, bool):
            raise PlanFormatError(f"{key}.slide: got {slide!r}, expected -1, 0 or 1")
        if "vertex" in c:
            v = c["vertex"]
            if isinstance(v, bool) or not isinstance(v, int) or not isinstance(
                    c.get("surface"), str):
                raise PlanFormatError(f"{key}: got {dict(c)!r}, expected vertex int + surface")
            return cls(kind="vertex", slide=int(slide), vertex=v, surface=c["surface"])
        if "corner" in c:
            f = c.get("face")
            if not isinstance(c["corner"], str) or isinstance(f, bool) or not isinstance(f, int):
                raise PlanFormatError(f"{key}: got {dict(c)!r}, expected corner name + face int")
            along = c.get("along")
            return cls(kind="corner", slide=int(slide), corner=c["corner"], face=f,
                       along=None if along is None else float(along))
        raise PlanFormatError(f"{key}: got {dict(c)!r}, expected a 'vertex' or 'corner' contact")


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
    """The plan as the executor reads it: start, steps (flattened over segments), final."""

    start: PlanPose
    steps: tuple[PlanStep, ...]
    final: PlanPose
    robust: bool

    @property
    def poses(self) -> tuple[PlanPose, ...]:
        """Step start poses then ``final``: one per trajectory waypoint."""
        return tuple(s.pose for s in self.steps) + (self.final,)

    def contacts_at(self, waypoint: int) -> tuple[ContactSpec, ...]:
        """The mode's contacts on the segment leaving waypoint ``waypoint`` (last: final's)."""
        return self.steps[min(waypoint, len(self.steps) - 1)].contacts

    @classmethod
    def from_dict(cls, plan: Mapping) -> PlanSpec:
        """Validate a plan JSON dict; :class:`PlanFormatError` says what is wrong."""
        if not isinstance(plan, Mapping):
            raise PlanFormatError(f"plan: got {type(plan).__name__}, expected a JSON object")
        if plan.get("format") != "rrt-inhand-plan":
            raise PlanFormatError(f"format: got {plan.get('format')!r}, expected "
                                  "'rrt-inhand-plan'")
        if plan.get("version") != 1:
            raise PlanFormatError(f"version: got {plan.get('version')!r}, expected 1")
        segments = plan.get("segments")
        if not isinstance(segments, list) or not segments:
            raise PlanFormatError("segments: expected a non-empty list")
        steps = []
        for i, seg in enumerate(segments):
            if not isinstance(seg, Mapping) or not isinstance(seg.get("mode"), Mapping):
                raise PlanFormatError(f"segments[{i}]: expected a table with 'mode' and 'steps'")
            mode = seg["mode"]
            rotation = mode.get("rotation")
            if rotation not in ("cw", "ccw"):
                raise PlanFormatError(f"segments[{i}].mode.rotation: got {rotation!r}, "
                                      "expected 'cw' or 'ccw'")
            contacts = tuple(ContactSpec.from_dict(c, f"segments[{i}].mode.contacts[{j}]")
                             for j, c in enumerate(mode.get("contacts", [])))
            raw_steps = seg.get("steps")
            if not isinstance(raw_steps, list):
                raise PlanFormatError(f"segments[{i}].steps: expected a list")
            for j, st in enumerate(raw_steps):
                steps.append(PlanStep(pose=_pose(st, f"segments[{i}].steps[{j}]"), segment=i,
                                      rotation=rotation, contacts=contacts))
        if not steps:
            raise PlanFormatError("segments: the plan has no steps")
        final = _pose(plan.get("final"), "final")
        start = _pose(plan["start"], "start") if "start" in plan else steps[0].pose
        return cls(start=start, steps=tuple(steps), final=final,
                   robust=bool(plan.get("robust", False)))


def _pose(d: object, key: str) -> PlanPose:
    if not isinstance(d, Mapping):
        raise PlanFormatError(f"{key}: got {d!r}, expected a table with angle, grasp, "
                              "gripper_world")
    angle = d.get("angle")
    if isinstance(angle, bool) or not isinstance(angle, int | float) or not math.isfinite(angle):
        raise PlanFormatError(f"{key}.angle: got {angle!r}, expected a finite number (rad)")
    if "gripper_world" not in d:
        raise PlanFormatError(f"{key}: no 'gripper_world' (world gripper position, m)")
    return PlanPose(angle=float(angle), grasp=_vec2(d.get("grasp"), f"{key}.grasp",
                                                    PlanFormatError),
                    gripper_world=_vec2(d["gripper_world"], f"{key}.gripper_world",
                                        PlanFormatError))
