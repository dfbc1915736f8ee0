"""The scenario value: object, grasp, environment, starting mode, task and uncertainty box.

This module builds and validates the value from the TOML-shaped dict of INTERFACES.md; reading
files is the job of :func:`rrt_inhand.load_scenario`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .errors import ScenarioError
from .geometry import GRAVITY, Corner, GraspModel, ObjectModel, Surface, Vec2, _vec2, rot
from .modes import ContactMode, CornerContact, VertexContact

_TOP_KEYS = {"name", "description", "object", "grasp", "surfaces", "corners", "mode", "task",
             "uncertainty"}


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
                raise ScenarioError(f"task.{k}", v, "a finite number")
        if self.goal_angle_tolerance <= 0:
            raise ScenarioError("task.goal_angle_tolerance_deg", self.goal_angle_tolerance,
                                "a positive angle")
        if self.goal_grasp_tolerance <= 0:
            raise ScenarioError("task.goal_grasp_tolerance", self.goal_grasp_tolerance,
                                "a positive distance in m")
        if self.goal_grasp is not None:
            object.__setattr__(self, "goal_grasp", _vec2("task.goal_grasp", self.goal_grasp))
        if self.anchor is not None:
            object.__setattr__(self, "anchor", _vec2("task.anchor", self.anchor))
        if self.grasp_region is not None:
            try:
                lo, hi = self.grasp_region
            except (TypeError, ValueError):
                raise ScenarioError("task.grasp_region", self.grasp_region,
                                    "[[xmin, ymin], [xmax, ymax]]") from None
            lo = _vec2("task.grasp_region", lo)
            hi = _vec2("task.grasp_region", hi)
            if not (lo[0] < hi[0] and lo[1] < hi[1]):
                raise ScenarioError("task.grasp_region", self.grasp_region,
                                    "xmin < xmax and ymin < ymax")
            object.__setattr__(self, "grasp_region", (lo, hi))


def _uncertainty_shape(key: str, n_vertices: int, surfaces: set[str], corners: set[str]) -> int:
    """Number of components of an uncertain parameter key, or raise for an unknown key."""
    if key in ("grasp.position", "object.com"):
        return 2
    if key in ("object.mass", "grasp.friction", "grasp.force"):
        return 1
    parts = key.split(".")
    if len(parts) == 3 and parts[:2] == ["object", "vertices"]:
        if parts[2].isdigit() and int(parts[2]) < n_vertices:
            return 2
        raise ScenarioError(f"uncertainty.{key}", parts[2], f"a vertex index < {n_vertices}")
    if len(parts) == 3 and parts[0] == "surfaces" and parts[2] == "friction":
        if parts[1] in surfaces:
            return 1
        raise ScenarioError(f"uncertainty.{key}", parts[1], f"a surface name in {sorted(surfaces)}")
    if len(parts) == 3 and parts[0] == "corners" and parts[2] == "friction":
        if parts[1] in corners:
            return 1
        raise ScenarioError(f"uncertainty.{key}", parts[1], f"a corner name in {sorted(corners)}")
    raise ScenarioError(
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
            raise ScenarioError("surfaces.name", names, "unique surface names")
        cnames = [c.name for c in self.corners]
        if len(set(cnames)) != len(cnames):
            raise ScenarioError("corners.name", cnames, "unique corner names")
        self.check_mode(self.mode, "mode")
        if self.task.goal_contacts is not None:
            self.check_mode(self.task.goal_contacts, "task.goal_contacts")
        unc = []
        for key, hw in self.uncertainty:
            n = _uncertainty_shape(key, len(self.object.vertices), set(names), set(cnames))
            vals = tuple(float(v) for v in np.atleast_1d(np.asarray(hw, dtype=float)))
            if len(vals) != n:
                raise ScenarioError(f"uncertainty.{key}", hw, f"{n} half-width(s)")
            if any(not math.isfinite(v) or v < 0 for v in vals):
                raise ScenarioError(f"uncertainty.{key}", hw, "non-negative half-widths")
            unc.append((key, vals))
        object.__setattr__(self, "uncertainty", tuple(unc))
        object.__setattr__(self, "_hash", hash((self.name, self.object, self.grasp, self.surfaces,
                                                self.corners, self.mode, self.task,
                                                self.uncertainty)))
        # Paper assumption 3: the grasp must hold the object against gravity (G^T D G < 1).
        if gravity_load_ratio(self, self.task.start_angle, self.grasp.position) >= 1.0:
            raise ScenarioError(
                "grasp.force", self.grasp.force,
                "a grip that holds the object against gravity at task.start_angle_deg "
                "(G^T D G < 1, paper assumption 3)",
            )

    # -- lookups -----------------------------------------------------------------------------
    def surface(self, name: str) -> Surface:
        for s in self.surfaces:
            if s.name == name:
                return s
        raise ScenarioError("surface", name, f"one of {[s.name for s in self.surfaces]}")

    def corner(self, name: str) -> Corner:
        for c in self.corners:
            if c.name == name:
                return c
        raise ScenarioError("corner", name, f"one of {[c.name for c in self.corners]}")

    def check_mode(self, mode: ContactMode, key: str = "mode") -> None:
        """Raise :class:`ScenarioError` if ``mode`` names vertices, faces or surfaces not here."""
        n = len(self.object.vertices)
        snames = {s.name for s in self.surfaces}
        cnames = {c.name for c in self.corners}
        for i, c in enumerate(mode.contacts):
            ck = f"{key}.contacts.{i}"
            if isinstance(c, VertexContact):
                if c.vertex >= n:
                    raise ScenarioError(f"{ck}.vertex", c.vertex, f"a vertex index < {n}")
                if c.surface not in snames:
                    raise ScenarioError(f"{ck}.surface", c.surface,
                                        f"a surface name in {sorted(snames)}")
            else:
                if c.face >= n:
                    raise ScenarioError(f"{ck}.face", c.face, f"a face index < {n}")
                if c.corner not in cnames:
                    raise ScenarioError(f"{ck}.corner", c.corner,
                                        f"a corner name in {sorted(cnames)}")
                _, _, length = self.object.face(c.face)
                if not (0.0 <= c.along <= length):
                    raise ScenarioError(f"{ck}.along", c.along, f"a distance in [0, {length:g}] m")

    @property
    def is_uncertain(self) -> bool:
        return any(v > 0 for _, hw in self.uncertainty for v in hw)

    def with_mode(self, mode: ContactMode) -> Scenario:
        return replace(self, mode=mode)

    # -- (de)serialisation ---------------------------------------------------------------------
    @staticmethod
    def from_dict(d: dict[str, Any]) -> Scenario:
        """Build and validate a scenario from the TOML-shaped dict of INTERFACES.md."""
        if not isinstance(d, dict):
            raise ScenarioError("(file)", type(d).__name__, "a table")
        unknown = set(d) - _TOP_KEYS
        if unknown:
            raise ScenarioError(sorted(unknown)[0], "(unknown key)", f"one of {sorted(_TOP_KEYS)}")
        for k in ("name", "object", "grasp", "mode", "task"):
            if k not in d:
                raise ScenarioError(k, None, "this key (missing)")
        obj = _table(d, "object")
        _require(obj, "object", ("vertices", "mass", "com"))
        objm = ObjectModel(tuple(obj["vertices"]) if isinstance(obj["vertices"], list)
                           else obj["vertices"], obj["mass"], obj["com"])
        g = _table(d, "grasp")
        _require(g, "grasp", ("position", "friction", "force"))
        grasp = GraspModel(g["position"], g["friction"], g["force"], g.get("patch_radius", 0.01),
                           g.get("fingers", 2), g.get("kappa"))
        surfaces = []
        for i, s in enumerate(_list(d, "surfaces")):
            if not isinstance(s, dict):
                raise ScenarioError(f"surfaces.{i}", s, "a table")
            _require(s, f"surfaces.{i}", ("name", "point", "normal", "friction"))
            surfaces.append(Surface(s["name"], s["point"], s["normal"], s["friction"]))
        corners = []
        for i, c in enumerate(_list(d, "corners")):
            if not isinstance(c, dict):
                raise ScenarioError(f"corners.{i}", c, "a table")
            _require(c, f"corners.{i}", ("name", "point", "friction"))
            corners.append(Corner(c["name"], c["point"], c["friction"]))
        mode = ContactMode.from_dict(_table(d, "mode"), "mode")
        t = _table(d, "task")
        _require(t, "task", ("start_angle_deg", "goal_angle_deg"))
        task = Task(
            start_angle=math.radians(_num("task.start_angle_deg", t["start_angle_deg"])),
            goal_angle=math.radians(_num("task.goal_angle_deg", t["goal_angle_deg"])),
            goal_angle_tolerance=math.radians(
                _num("task.goal_angle_tolerance_deg", t.get("goal_angle_tolerance_deg", 0.5))),
            goal_grasp=t.get("goal_grasp"),
            goal_grasp_tolerance=_num("task.goal_grasp_tolerance",
                                      t.get("goal_grasp_tolerance", 0.002)),
            anchor=t.get("anchor"),
            goal_contacts=_goal_mode(t.get("goal_contacts"), mode),
            grasp_region=t.get("grasp_region"),
        )
        unc = d.get("uncertainty", {}) or {}
        if not isinstance(unc, dict):
            raise ScenarioError("uncertainty", unc, "a table of half-widths")
        return Scenario(
            name=str(d["name"]),
            description=str(d.get("description", "")),
            object=objm, grasp=grasp, surfaces=tuple(surfaces), corners=tuple(corners),
            mode=mode, task=task, uncertainty=tuple((k, v) for k, v in unc.items()),
        )

    def to_dict(self) -> dict[str, Any]:
        """The TOML-shaped dict (same keys as the scenario file)."""
        t = self.task
        task: dict[str, Any] = {
            "start_angle_deg": math.degrees(t.start_angle),
            "goal_angle_deg": math.degrees(t.goal_angle),
            "goal_angle_tolerance_deg": math.degrees(t.goal_angle_tolerance),
        }
        if t.goal_grasp is not None:
            task["goal_grasp"] = list(t.goal_grasp)
            task["goal_grasp_tolerance"] = t.goal_grasp_tolerance
        if t.anchor is not None:
            task["anchor"] = list(t.anchor)
        if t.goal_contacts is not None:
            task["goal_contacts"] = t.goal_contacts.to_dict()
        if t.grasp_region is not None:
            task["grasp_region"] = [list(t.grasp_region[0]), list(t.grasp_region[1])]
        g = self.grasp
        return {
            "name": self.name,
            "description": self.description,
            "object": {"vertices": [list(v) for v in self.object.vertices],
                       "mass": self.object.mass, "com": list(self.object.com)},
            "grasp": {"position": list(g.position), "friction": g.friction, "force": g.force,
                      "patch_radius": g.patch_radius, "fingers": g.fingers, "kappa": g.kappa},
            "surfaces": [{"name": s.name, "point": list(s.point), "normal": list(s.normal),
                          "friction": s.friction} for s in self.surfaces],
            "corners": [{"name": c.name, "point": list(c.point), "friction": c.friction}
                        for c in self.corners],
            "mode": self.mode.to_dict(),
            "task": task,
            "uncertainty": {k: (list(v) if len(v) > 1 else v[0]) for k, v in self.uncertainty},
        }


def gravity_load_ratio(scn: Scenario, angle: float, grasp: Vec2) -> float:
    """``G^T D G`` (dimensionless): gravity's load on the limit surface; >= 1 = cannot hold."""
    r = rot(angle) @ (np.array(scn.object.com) - np.array(grasp))
    w = scn.object.mass * GRAVITY
    G = np.array([0.0, -w, -w * r[0]])
    return float(np.sum(G * G / scn.grasp.tau()))


def _goal_mode(raw, start: ContactMode) -> ContactMode | None:
    """``task.goal_contacts``: a table like ``[mode]`` (rotation defaults to the start mode's)
    or just the list of contacts."""
    if raw is None:
        return None
    d = {"contacts": raw} if isinstance(raw, list) else raw
    if not isinstance(d, dict):
        raise ScenarioError("task.goal_contacts", raw, "a table like [mode] or a contact list")
    return ContactMode.from_dict({"rotation": start.rotation, **d}, "task.goal_contacts")


def _table(d: dict, key: str) -> dict:
    v = d.get(key)
    if not isinstance(v, dict):
        raise ScenarioError(key, v, "a table")
    return v


def _list(d: dict, key: str) -> list:
    v = d.get(key, [])
    if not isinstance(v, list):
        raise ScenarioError(key, v, "an array of tables")
    return v


def _require(d: dict, prefix: str, keys: tuple[str, ...]) -> None:
    for k in keys:
        if k not in d:
            raise ScenarioError(f"{prefix}.{k}", None, "this key (missing)")


def _num(key: str, v: object) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ScenarioError(key, v, "a finite number")
    return float(v)


__all__ = ["CornerContact", "Scenario", "Task", "VertexContact", "gravity_load_ratio"]
