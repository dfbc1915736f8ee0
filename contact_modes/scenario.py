"""The scenario value: object, grasp, environment, starting mode, task and uncertainty box.

The value checks its own invariants (names unique, modes referring to existing vertices, faces,
surfaces and corners, uncertainty keys); reading and validating files is the application's job
(``rrt_inhand.formats.scenario``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .errors import ModelError
from .geometry import GRAVITY, Corner, GraspModel, ObjectModel, Surface, Vec2, _vec2, rot
from .modes import ContactMode, CornerContact, VertexContact


@dataclass(frozen=True)
class Task:
    """What to achieve. Angles in radians here (the file says degrees in ``*_deg`` keys)."""

    start_angle: float
    goal_angle: float
    goal_angle_tolerance: float = math.radians(0.5)
    goal_grasp: Vec2 | None = None
    goal_grasp_tolerance: float = 0.002
    anchor: Vec2 | None = None
    goal_contacts: ContactMode | None = None
    grasp_region: tuple[Vec2, Vec2] | None = None

    def __post_init__(self) -> None:
        for k in ("start_angle", "goal_angle", "goal_angle_tolerance", "goal_grasp_tolerance"):
            v = getattr(self, k)
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ModelError(f"task.{k}", v, "a finite number")
        if self.goal_angle_tolerance <= 0:
            raise ModelError("task.goal_angle_tolerance_deg", self.goal_angle_tolerance,
                                "a positive angle")
        if self.goal_grasp_tolerance <= 0:
            raise ModelError("task.goal_grasp_tolerance", self.goal_grasp_tolerance,
                                "a positive distance in m")
        if self.goal_grasp is not None:
            object.__setattr__(self, "goal_grasp", _vec2("task.goal_grasp", self.goal_grasp))
        if self.anchor is not None:
            object.__setattr__(self, "anchor", _vec2("task.anchor", self.anchor))
        if self.grasp_region is not None:
            try:
                lo, hi = self.grasp_region
            except (TypeError, ValueError):
                raise ModelError("task.grasp_region", self.grasp_region,
                                    "[[xmin, ymin], [xmax, ymax]]") from None
            lo = _vec2("task.grasp_region", lo)
            hi = _vec2("task.grasp_region", hi)
            if not (lo[0] < hi[0] and lo[1] < hi[1]):
                raise ModelError("task.grasp_region", self.grasp_region,
                                    "xmin < xmax and ymin < ymax")
            object.__setattr__(self, "grasp_region", (lo, hi))


def uncertainty_shape(key: str, n_vertices: int, surfaces: set[str], corners: set[str]) -> int:
    """Number of components of an uncertain parameter key, or raise for an unknown key."""
    if key in ("grasp.position", "object.com"):
        return 2
    if key in ("object.mass", "grasp.friction", "grasp.force"):
        return 1
    parts = key.split(".")
    if len(parts) == 3 and parts[:2] == ["object", "vertices"]:
        if parts[2].isdigit() and int(parts[2]) < n_vertices:
            return 2
        raise ModelError(f"uncertainty.{key}", parts[2], f"a vertex index < {n_vertices}")
    if len(parts) == 3 and parts[0] == "surfaces" and parts[2] == "friction":
        if parts[1] in surfaces:
            return 1
        raise ModelError(f"uncertainty.{key}", parts[1], f"a surface name in {sorted(surfaces)}")
    if len(parts) == 3 and parts[0] == "corners" and parts[2] == "friction":
        if parts[1] in corners:
            return 1
        raise ModelError(f"uncertainty.{key}", parts[1], f"a corner name in {sorted(corners)}")
    raise ModelError(
        f"uncertainty.{key}", key,
        "one of grasp.position, object.com, object.mass, grasp.friction, grasp.force, "
        "object.vertices.K, surfaces.NAME.friction, corners.NAME.friction",
    )


@dataclass(frozen=True)
class Scenario:
    """A complete problem description (INTERFACES.md, scenario file), SI units."""

    name: str
    object: ObjectModel
    grasp: GraspModel
    surfaces: tuple[Surface, ...]
    corners: tuple[Corner, ...]
    mode: ContactMode
    task: Task
    uncertainty: tuple[tuple[str, tuple[float, ...]], ...] = ()
    description: str = ""
    extra: dict = field(default_factory=dict, compare=False, hash=False)

    def __hash__(self) -> int:
        # cached: scenarios key the oracle caches on every cone query
        return self._hash  # type: ignore[attr-defined]

    def __post_init__(self) -> None:
        names = [s.name for s in self.surfaces]
        if len(set(names)) != len(names):
            raise ModelError("surfaces.name", names, "unique surface names")
        cnames = [c.name for c in self.corners]
        if len(set(cnames)) != len(cnames):
            raise ModelError("corners.name", cnames, "unique corner names")
        self.check_mode(self.mode, "mode")
        if self.task.goal_contacts is not None:
            self.check_mode(self.task.goal_contacts, "task.goal_contacts")
        unc = []
        for key, hw in self.uncertainty:
            n = uncertainty_shape(key, len(self.object.vertices), set(names), set(cnames))
            vals = tuple(float(v) for v in np.atleast_1d(np.asarray(hw, dtype=float)))
            if len(vals) != n:
                raise ModelError(f"uncertainty.{key}", hw, f"{n} half-width(s)")
            if any(not math.isfinite(v) or v < 0 for v in vals):
                raise ModelError(f"uncertainty.{key}", hw, "non-negative half-widths")
            unc.append((key, vals))
        object.__setattr__(self, "uncertainty", tuple(unc))
        object.__setattr__(self, "_hash", hash((self.name, self.object, self.grasp, self.surfaces,
                                                self.corners, self.mode, self.task,
                                                self.uncertainty)))

    # -- lookups -----------------------------------------------------------------------------
    def surface(self, name: str) -> Surface:
        for s in self.surfaces:
            if s.name == name:
                return s
        raise ModelError("surface", name, f"one of {[s.name for s in self.surfaces]}")

    def corner(self, name: str) -> Corner:
        for c in self.corners:
            if c.name == name:
                return c
        raise ModelError("corner", name, f"one of {[c.name for c in self.corners]}")

    def check_mode(self, mode: ContactMode, key: str = "mode") -> None:
        """Raise :class:`ModelError` if ``mode`` names vertices, faces or surfaces not here."""
        n = len(self.object.vertices)
        snames = {s.name for s in self.surfaces}
        cnames = {c.name for c in self.corners}
        for i, c in enumerate(mode.contacts):
            ck = f"{key}.contacts.{i}"
            if isinstance(c, VertexContact):
                if c.vertex >= n:
                    raise ModelError(f"{ck}.vertex", c.vertex, f"a vertex index < {n}")
                if c.surface not in snames:
                    raise ModelError(f"{ck}.surface", c.surface,
                                        f"a surface name in {sorted(snames)}")
            else:
                if c.face >= n:
                    raise ModelError(f"{ck}.face", c.face, f"a face index < {n}")
                if c.corner not in cnames:
                    raise ModelError(f"{ck}.corner", c.corner,
                                        f"a corner name in {sorted(cnames)}")
                _, _, length = self.object.face(c.face)
                if not (0.0 <= c.along <= length):
                    raise ModelError(f"{ck}.along", c.along, f"a distance in [0, {length:g}] m")

    @property
    def is_uncertain(self) -> bool:
        return any(v > 0 for _, hw in self.uncertainty for v in hw)

    def with_mode(self, mode: ContactMode) -> Scenario:
        return replace(self, mode=mode)


def gravity_load_ratio(scn: Scenario, angle: float, grasp: Vec2) -> float:
    """``G^T D G`` (dimensionless): gravity's load on the limit surface; >= 1 = cannot hold."""
    r = rot(angle) @ (np.array(scn.object.com) - np.array(grasp))
    w = scn.object.mass * GRAVITY
    G = np.array([0.0, -w, -w * r[0]])
    return float(np.sum(G * G / scn.grasp.tau()))


__all__ = ["CornerContact", "Scenario", "Task", "VertexContact", "gravity_load_ratio"]
