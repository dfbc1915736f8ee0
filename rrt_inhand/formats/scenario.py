"""Scenario files (TOML, docs/formats.md): the one reader and validator, and the built-ins.

Every reader in the project (the command line, plan files that embed their scenario, the
executor, the simulator, the pictures) builds its :class:`contact_modes.Scenario` here. The
validator refuses, with one :class:`ScenarioError` naming the key path:

- unknown keys at every level (with a "did you mean" when a known key is close), missing keys;
- booleans or strings where a number is expected, non-finite numbers, numbers outside their
  physical range (:data:`RANGES`);
- a polygon that is not simple, not counter-clockwise or has more than 64 vertices; a CoM or
  grasp centre off the object; a non-unit normal; unknown surface, corner, vertex or face
  names in a mode; an uncertainty box of more than 10 dimensions;
- files that are not regular UTF-8 files of at most 10 MB, or nest too deeply.

Whether the grip can hold the object at the task's start angle is a planning question
(:func:`check_can_hold`), not a property of the file: a cone query at another angle is valid.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Callable, Mapping
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from contact_modes import (
    ContactMode,
    Corner,
    CornerContact,
    GraspModel,
    ModelError,
    ObjectModel,
    Scenario,
    Surface,
    Task,
    VertexContact,
    gravity_load_ratio,
)
from contact_modes.geometry import is_simple_polygon, point_in_polygon, polygon_area
from contact_modes.scenario import uncertainty_shape
from rrt_inhand.errors import ScenarioError
from rrt_inhand.formats.files import MAX_NESTING, nesting_depth, read_text_file

__all__ = [
    "RANGES",
    "builtin_scenarios",
    "check_can_hold",
    "check_state",
    "load_scenario",
    "load_scenario_dict",
    "mode_from_dict",
    "scenario_from_dict",
    "scenario_to_dict",
]

_PKG = "rrt_inhand.formats"

# Physical ranges of the scenario's numbers (README, "Bad input"): (lo, hi, lo_open)
RANGES: dict[str, tuple[float, float, bool]] = {
    "length": (-10.0, 10.0, False),        # any coordinate, m
    "mass": (0.0, 100.0, True),            # kg
    "force": (0.0, 1e4, True),             # N
    "friction": (0.0, 10.0, False),        # environment mu
    "grasp_friction": (0.0, 10.0, True),   # mu_g: zero cannot hold anything
    "patch_radius": (0.0, 1.0, True),      # m
    "kappa": (0.0, 1.0, True),             # m
    "angle_deg": (-360.0, 360.0, False),
    "angle_tolerance_deg": (0.0, 90.0, True),
    "grasp_tolerance": (0.0, 1.0, True),   # m
}
MAX_VERTICES = 64
MAX_SURFACES = 32
MAX_CORNERS = 32
MAX_CONTACTS = 4
MAX_UNCERTAIN_DIMS = 10  # the vertex rule alone needs 2^n cone evaluations per query
MAX_NAME = 200
MAX_DESCRIPTION = 10_000
UNIT_TOL = 1e-6

_TOP = ("name", "description", "object", "grasp", "surfaces", "corners", "mode", "task",
        "uncertainty")
_OBJECT = ("vertices", "mass", "com")
_GRASP = ("position", "friction", "force", "patch_radius", "fingers", "kappa")
_SURFACE = ("name", "point", "normal", "friction")
_CORNER = ("name", "point", "friction")
_MODE = ("rotation", "contacts")
_VERTEX_CONTACT = ("vertex", "surface", "slide")
_CORNER_CONTACT = ("corner", "face", "along", "slide")
_TASK = ("start_angle_deg", "goal_angle_deg", "goal_angle_tolerance_deg", "goal_grasp",
         "goal_grasp_tolerance", "anchor", "goal_contacts", "grasp_region")


# ------------------------------------------------------------------------------------------
# value checks (each raises ScenarioError naming the key path)
# ------------------------------------------------------------------------------------------

def _keys(d: object, path: str, allowed: tuple[str, ...], required: tuple[str, ...] = ()
          ) -> Mapping:
    if not isinstance(d, Mapping):
        raise ScenarioError(path or "(file)", d, "a table")
    for k in d:
        if k not in allowed:
            where = f"{path}.{k}" if path else str(k)
            close = difflib.get_close_matches(str(k), allowed, n=1, cutoff=0.7)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(where, "(unknown key)", f"one of {', '.join(allowed)}{hint}")
    for k in required:
        if k not in d:
            raise ScenarioError(f"{path}.{k}" if path else k, None, "this key (missing)")
    return d


def _number(path: str, v: object, rng: str) -> float:
    lo, hi, lo_open = RANGES[rng]
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ScenarioError(path, v, "a number")
    left = "(" if lo_open else "["
    try:
        x = float(v)
    except OverflowError:
        raise ScenarioError(path, v, f"a number in {left}{lo:g}, {hi:g}]") from None
    if not math.isfinite(x):
        raise ScenarioError(path, v, "a finite number")
    if x > hi or x < lo or (lo_open and x == lo):
        raise ScenarioError(path, v, f"a number in {left}{lo:g}, {hi:g}]")
    return x


def _integer(path: str, v: object, lo: int, hi: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ScenarioError(path, v, "a whole number")
    if not lo <= v <= hi:
        raise ScenarioError(path, v, f"a whole number in [{lo}, {hi}]")
    return v


def _string(path: str, v: object, max_len: int = MAX_NAME, empty: bool = False) -> str:
    if not isinstance(v, str) or (not v and not empty):
        raise ScenarioError(path, v, "a non-empty string" if not empty else "a string")
    if len(v) > max_len:
        raise ScenarioError(path, v, f"a string of at most {max_len} characters")
    return v


def _vec2(path: str, v: object, rng: str = "length") -> tuple[float, float]:
    if not isinstance(v, list | tuple) or len(v) != 2:
        raise ScenarioError(path, v, "a pair of numbers [x, y]")
    return (_number(f"{path}[0]", v[0], rng), _number(f"{path}[1]", v[1], rng))


def _array(path: str, v: object, max_len: int, what: str) -> list:
    if not isinstance(v, list | tuple):
        raise ScenarioError(path, v, f"an array of {what}")
    if len(v) > max_len:
        raise ScenarioError(path, f"({len(v)} entries)", f"at most {max_len} {what}")
    return list(v)


def _polygon(path: str, v: object) -> np.ndarray:
    pts = _array(path, v, MAX_VERTICES, "[x, y] vertices")
    if len(pts) < 3:
        raise ScenarioError(path, v, "at least 3 vertices")
    arr = np.array([_vec2(f"{path}[{i}]", p) for i, p in enumerate(pts)])
    # O(n^2) pair test over at most MAX_VERTICES = 64 edges (2016 pairs): bounded work
    if not is_simple_polygon(arr):
        raise ScenarioError(path, pts, "a simple (non-self-intersecting) polygon")
    area = polygon_area(arr)
    if abs(area) < 1e-12:
        raise ScenarioError(path, pts, "a polygon with a non-zero area")
    if area < 0:
        raise ScenarioError(path, pts, "a counter-clockwise polygon (it is clockwise)")
    return arr


def _on_object(path: str, p: tuple[float, float], poly: np.ndarray) -> None:
    if not point_in_polygon(np.array(p), poly, tol=1e-9):
        raise ScenarioError(path, list(p), "a point on the object (inside its polygon, object "
                                           "frame, m)")


def _model(fn: Callable[[], Any]) -> Any:
    """Build a mechanics value, turning its :class:`ModelError` into a ScenarioError."""
    try:
        return fn()
    except ModelError as exc:
        raise ScenarioError(exc.key, exc.value, exc.expected) from None


# ------------------------------------------------------------------------------------------
# the tables
# ------------------------------------------------------------------------------------------

def _object(d: object) -> ObjectModel:
    o = _keys(d, "object", _OBJECT, _OBJECT)
    poly = _polygon("object.vertices", o["vertices"])
    mass = _number("object.mass", o["mass"], "mass")
    com = _vec2("object.com", o["com"])
    _on_object("object.com", com, poly)
    return _model(lambda: ObjectModel(tuple(map(tuple, poly.tolist())), mass, com))


def _grasp(d: object, poly: np.ndarray) -> GraspModel:
    g = _keys(d, "grasp", _GRASP, ("position", "friction", "force"))
    pos = _vec2("grasp.position", g["position"])
    _on_object("grasp.position", pos, poly)
    return _model(lambda: GraspModel(
        pos, _number("grasp.friction", g["friction"], "grasp_friction"),
        _number("grasp.force", g["force"], "force"),
        _number("grasp.patch_radius", g.get("patch_radius", 0.01), "patch_radius"),
        _integer("grasp.fingers", g.get("fingers", 2), 1, 2),
        None if g.get("kappa") is None else _number("grasp.kappa", g["kappa"], "kappa")))


def _surfaces(raw: object) -> tuple[Surface, ...]:
    out = []
    for i, s in enumerate(_array("surfaces", raw, MAX_SURFACES, "surface tables")):
        p = f"surfaces[{i}]"
        s = _keys(s, p, _SURFACE, _SURFACE)
        name = _string(f"{p}.name", s["name"])
        normal = _vec2(f"{p}.normal", s["normal"])
        if abs(math.hypot(*normal) - 1.0) > UNIT_TOL:
            raise ScenarioError(f"{p}.normal", list(normal), "a unit vector")
        out.append(_model(lambda name=name, s=s, p=p, normal=normal: Surface(
            name, _vec2(f"{p}.point", s["point"]), normal,
            _number(f"{p}.friction", s["friction"], "friction"))))
    _unique("surfaces", [s.name for s in out])
    return tuple(out)


def _corners(raw: object) -> tuple[Corner, ...]:
    out = []
    for i, c in enumerate(_array("corners", raw, MAX_CORNERS, "corner tables")):
        p = f"corners[{i}]"
        c = _keys(c, p, _CORNER, _CORNER)
        out.append(_model(lambda c=c, p=p: Corner(
            _string(f"{p}.name", c["name"]), _vec2(f"{p}.point", c["point"]),
            _number(f"{p}.friction", c["friction"], "friction"))))
    _unique("corners", [c.name for c in out])
    return tuple(out)


def _unique(path: str, names: list[str]) -> None:
    seen = set()
    for i, n in enumerate(names):
        if n in seen:
            raise ScenarioError(f"{path}[{i}].name", n, "a name not used by another entry")
        seen.add(n)


def _contact(c: object, p: str, obj: ObjectModel | None, surfaces: set[str] | None,
             corners: set[str] | None):
    if not isinstance(c, Mapping):
        raise ScenarioError(p, c, "a contact table {vertex, surface, slide} or "
                                  "{corner, face, along, slide}")
    slide = _integer(f"{p}.slide", c.get("slide", 0), -1, 1)
    n = len(obj.vertices) if obj is not None else 10**6
    if "vertex" in c:
        c = _keys(c, p, _VERTEX_CONTACT, ("vertex", "surface"))
        surface = _string(f"{p}.surface", c["surface"])
        if surfaces is not None and surface not in surfaces:
            raise ScenarioError(f"{p}.surface", surface, f"a surface name in {sorted(surfaces)}")
        return VertexContact(_integer(f"{p}.vertex", c["vertex"], 0, n - 1), surface, slide)
    if "corner" in c:
        c = _keys(c, p, _CORNER_CONTACT, ("corner", "face", "along"))
        corner = _string(f"{p}.corner", c["corner"])
        if corners is not None and corner not in corners:
            raise ScenarioError(f"{p}.corner", corner, f"a corner name in {sorted(corners)}")
        face = _integer(f"{p}.face", c["face"], 0, n - 1)
        along = _number(f"{p}.along", c["along"], "length")
        if obj is not None:
            _, _, length = obj.face(face)
            if not 0.0 <= along <= length:
                raise ScenarioError(f"{p}.along", along, f"a distance in [0, {length:g}] m")
        return CornerContact(corner, face, along, slide)
    raise ScenarioError(p, dict(c), "a vertex contact {vertex, surface, slide} or a corner "
                                    "contact {corner, face, along, slide}")


def mode_from_dict(d: object, path: str = "mode", obj: ObjectModel | None = None,
                   surfaces: set[str] | None = None, corners: set[str] | None = None
                   ) -> ContactMode:
    """A contact mode from its table ``{rotation, contacts}`` (scenario ``[mode]``, a plan
    segment's ``mode``); with ``obj``/``surfaces``/``corners`` the names are checked too."""
    m = _keys(d, path, _MODE, _MODE)
    rotation = m["rotation"]
    if rotation not in ("cw", "ccw"):
        raise ScenarioError(f"{path}.rotation", rotation, '"cw" or "ccw"')
    raw = _array(f"{path}.contacts", m["contacts"], MAX_CONTACTS, "contact tables")
    contacts = tuple(_contact(c, f"{path}.contacts[{i}]", obj, surfaces, corners)
                     for i, c in enumerate(raw))
    return _model(lambda: ContactMode(rotation, contacts))


def _task(d: object, obj: ObjectModel, start: ContactMode, names: dict) -> Task:
    t = _keys(d, "task", _TASK, ("start_angle_deg", "goal_angle_deg"))
    poly = obj.vertices_array
    goal_grasp = None
    if "goal_grasp" in t:
        goal_grasp = _vec2("task.goal_grasp", t["goal_grasp"])
        _on_object("task.goal_grasp", goal_grasp, poly)
    region = None
    if "grasp_region" in t:
        r = t["grasp_region"]
        if not isinstance(r, list | tuple) or len(r) != 2:
            raise ScenarioError("task.grasp_region", r, "[[xmin, ymin], [xmax, ymax]]")
        lo = _vec2("task.grasp_region[0]", r[0])
        hi = _vec2("task.grasp_region[1]", r[1])
        if not (lo[0] < hi[0] and lo[1] < hi[1]):
            raise ScenarioError("task.grasp_region", r, "xmin < xmax and ymin < ymax")
        region = (lo, hi)
    goal_contacts = None
    if "goal_contacts" in t:
        raw = t["goal_contacts"]
        gd = {"rotation": start.rotation, "contacts": raw} if isinstance(raw, list) else raw
        if isinstance(gd, Mapping) and "rotation" not in gd:
            gd = {"rotation": start.rotation, **gd}
        goal_contacts = mode_from_dict(gd, "task.goal_contacts", obj, **names)
    return _model(lambda: Task(
        start_angle=math.radians(_number("task.start_angle_deg", t["start_angle_deg"],
                                         "angle_deg")),
        goal_angle=math.radians(_number("task.goal_angle_deg", t["goal_angle_deg"],
                                        "angle_deg")),
        goal_angle_tolerance=math.radians(_number(
            "task.goal_angle_tolerance_deg", t.get("goal_angle_tolerance_deg", 0.5),
            "angle_tolerance_deg")),
        goal_grasp=goal_grasp,
        goal_grasp_tolerance=_number("task.goal_grasp_tolerance",
                                     t.get("goal_grasp_tolerance", 0.002), "grasp_tolerance"),
        anchor=_vec2("task.anchor", t["anchor"]) if "anchor" in t else None,
        goal_contacts=goal_contacts, grasp_region=region))


def _uncertainty_key_range(key: str) -> str:
    if key.endswith("friction"):
        return "friction"
    if key == "object.mass":
        return "mass"
    if key == "grasp.force":
        return "force"
    return "length"


def _uncertainty(d: object, n_vertices: int, surfaces: set[str], corners: set[str]
                 ) -> tuple[tuple[str, tuple[float, ...]], ...]:
    if d is None:
        return ()
    if not isinstance(d, Mapping):
        raise ScenarioError("uncertainty", d, "a table of half-widths")
    out = []
    dims = 0
    for key, hw in d.items():
        p = f"uncertainty.{key!s}"
        n = _uncertainty_shape(p, str(key), n_vertices, surfaces, corners)
        vals = hw if isinstance(hw, list | tuple) else [hw]
        if len(vals) != n:
            raise ScenarioError(p, hw, f"{n} half-width(s)")
        lo, hi, _ = RANGES[_uncertainty_key_range(str(key))]
        nums = []
        for i, v in enumerate(vals):
            q = f"{p}[{i}]" if n > 1 else p
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise ScenarioError(q, v, "a number (a half-width)")
            try:
                x = float(v)
            except OverflowError:
                raise ScenarioError(q, v, "a finite half-width") from None
            if not math.isfinite(x) or x < 0 or x > max(abs(lo), abs(hi)):
                raise ScenarioError(q, v, f"a half-width in [0, {max(abs(lo), abs(hi)):g}]")
            nums.append(x)
        dims += sum(1 for x in nums if x > 0)
        out.append((str(key), tuple(nums)))
    if dims > MAX_UNCERTAIN_DIMS:
        raise ScenarioError("uncertainty", f"({dims} non-zero half-widths)",
                            f"at most {MAX_UNCERTAIN_DIMS} uncertain dimensions (the box has "
                            "2^n vertices, so every cone query grows with 2^n)")
    return tuple(out)


def _uncertainty_shape(p: str, key: str, n_vertices: int, surfaces: set[str],
                       corners: set[str]) -> int:
    """Number of components of an uncertain parameter ``key`` (the mechanics' rule), or a
    ScenarioError naming ``p``, with "did you mean" for an unknown key close to a known one."""
    try:
        return uncertainty_shape(key, n_vertices, surfaces, corners)
    except ModelError as exc:
        known = ["grasp.position", "object.com", "object.mass", "grasp.friction", "grasp.force"]
        close = difflib.get_close_matches(key, known, n=1, cutoff=0.7)
        hint = f"; did you mean {close[0]!r}?" if close and exc.value == key else ""
        raise ScenarioError(p, "(unknown key)" if exc.value == key else exc.value,
                            exc.expected + hint) from None


# ------------------------------------------------------------------------------------------
# public
# ------------------------------------------------------------------------------------------

def scenario_from_dict(d: object) -> Scenario:
    """Validate a scenario given as its TOML-shaped table (a file, or embedded in a plan)."""
    if nesting_depth(d) > MAX_NESTING:
        raise ScenarioError.file("(scenario)", f"nested deeper than {MAX_NESTING} levels")
    top = _keys(d, "", _TOP, ("name", "object", "grasp", "mode", "task"))
    name = _string("name", top["name"])
    description = _string("description", top.get("description", ""), MAX_DESCRIPTION,
                          empty=True)
    obj = _object(top["object"])
    grasp = _grasp(top["grasp"], obj.vertices_array)
    surfaces = _surfaces(top.get("surfaces", []))
    corners = _corners(top.get("corners", []))
    names = {"surfaces": {s.name for s in surfaces}, "corners": {c.name for c in corners}}
    mode = mode_from_dict(top["mode"], "mode", obj, **names)
    task = _task(top["task"], obj, mode, names)
    unc = _uncertainty(top.get("uncertainty"), len(obj.vertices), names["surfaces"],
                       names["corners"])
    return _model(lambda: Scenario(name=name, description=description, object=obj,
                                   grasp=grasp, surfaces=surfaces, corners=corners, mode=mode,
                                   task=task, uncertainty=unc))


def scenario_to_dict(scn: Scenario) -> dict[str, Any]:
    """The TOML-shaped table of a scenario (the same keys as the file)."""
    t = scn.task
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
    g = scn.grasp
    return {
        "name": scn.name,
        "description": scn.description,
        "object": {"vertices": [list(v) for v in scn.object.vertices],
                   "mass": scn.object.mass, "com": list(scn.object.com)},
        "grasp": {"position": list(g.position), "friction": g.friction, "force": g.force,
                  "patch_radius": g.patch_radius, "fingers": g.fingers, "kappa": g.kappa},
        "surfaces": [{"name": s.name, "point": list(s.point), "normal": list(s.normal),
                      "friction": s.friction} for s in scn.surfaces],
        "corners": [{"name": c.name, "point": list(c.point), "friction": c.friction}
                    for c in scn.corners],
        "mode": scn.mode.to_dict(),
        "task": task,
        "uncertainty": {k: (list(v) if len(v) > 1 else v[0]) for k, v in scn.uncertainty},
    }


def check_state(scn: Scenario, grasp) -> None:
    """Raise :class:`ScenarioError` unless ``grasp`` (m, object frame) lies on the object."""
    _on_object("--grasp", (float(grasp[0]), float(grasp[1])), scn.object.vertices_array)


def check_can_hold(scn: Scenario) -> None:
    """Paper assumption 3 at the task's start: the grip must hold the object against gravity
    (``G^T D G < 1``); a :class:`ScenarioError` naming ``grasp.force`` otherwise."""
    ratio = gravity_load_ratio(scn, scn.task.start_angle, scn.grasp.position)
    if ratio >= 1.0:
        raise ScenarioError(
            "grasp.force", scn.grasp.force,
            f"a grip that holds the object against gravity at task.start_angle_deg "
            f"(G^T D G = {ratio:.3g} >= 1, paper assumption 3)")


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names mapped to their one-line descriptions."""
    out = {}
    folder = resources.files(_PKG) / "scenarios"
    for f in sorted(folder.iterdir(), key=lambda p: p.name):
        if f.name.endswith(".toml"):
            with f.open("rb") as fh:
                d = tomllib.load(fh)
            out[f.name[:-5]] = str(d.get("description", ""))
    return out


def _parse_toml(text: str, where: str) -> dict:
    try:
        d = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError.file(where, f"not valid TOML ({exc})") from None
    except RecursionError:
        raise ScenarioError.file(where, f"nested deeper than {MAX_NESTING} levels") from None
    if nesting_depth(d) > MAX_NESTING:  # also when the recursion limit let the parser through
        raise ScenarioError.file(where, f"nested deeper than {MAX_NESTING} levels")
    return d


def load_scenario_dict(path_or_name: str | Path) -> dict:
    """The raw TOML table of a scenario file or built-in scenario name."""
    p = Path(path_or_name)
    if p.suffix != ".toml" and not p.exists():
        names = builtin_scenarios()
        if str(path_or_name) in names:
            f = resources.files(_PKG) / "scenarios" / f"{path_or_name}.toml"
            return _parse_toml(f.read_text(encoding="utf-8"), str(path_or_name))
        close = difflib.get_close_matches(str(path_or_name), list(names), n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ScenarioError("(scenario)", str(path_or_name),
                            f"a .toml file or a built-in name: {', '.join(names)}{hint}")

    def err(message: str) -> ScenarioError:
        return ScenarioError.file(str(p), message.split(": ", 1)[-1])

    return _parse_toml(read_text_file(p, "scenario", err), str(p))


def load_scenario(path_or_name: str | Path) -> Scenario:
    """Read and validate a scenario (a TOML path or a built-in name, see ``rrt-inhand
    scenarios``). Raises :class:`ScenarioError` naming the offending key."""
    return scenario_from_dict(load_scenario_dict(path_or_name))
