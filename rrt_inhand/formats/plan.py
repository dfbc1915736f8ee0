"""Plans: the value, its JSON file (INTERFACES.md "Exported plan") and the CSV waypoint table."""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contact_modes import Cone, ContactMode, Scenario
from contact_modes.constants import MAX_STEP
from contact_modes.geometry import Vec2
from contact_modes.kinematics import Step
from rrt_inhand.errors import PlanFormatError, ScenarioError
from rrt_inhand.formats.files import atomic_write, read_json_file
from rrt_inhand.formats.scenario import mode_from_dict, scenario_from_dict, scenario_to_dict
from rrt_inhand.formats.trajectory import (
    DEFAULT_MAX_ACCEL,
    DEFAULT_MAX_SPEED,
    DEFAULT_RATE_HZ,
    time_parameterise,
)

FORMAT = "rrt-inhand-plan"
VERSION = 1
# stats that differ between identical runs stay out of the file (same seed, same bytes)
VOLATILE_STATS = ("planning_time_s",)


@dataclass(frozen=True)
class PlanStep:
    """One exported step (<= 1 deg of rotation): state at its start, the gripper translation over
    it (m, world), the planning cone there (rad) and the gripper's world position at its start."""

    angle: float
    grasp: tuple[float, float]
    gripper_delta: tuple[float, float]
    cone: tuple[float, float]
    gripper_world: tuple[float, float]

    @property
    def theta(self) -> float:
        """Gripper direction of the step (rad)."""
        return math.atan2(self.gripper_delta[1], self.gripper_delta[0])

    @property
    def margin(self) -> float:
        """Angular distance (rad) of the direction from the nearer cone edge."""
        return Cone(*self.cone).margin(self.theta)


@dataclass(frozen=True)
class Segment:
    mode: ContactMode
    steps: tuple[PlanStep, ...]


@dataclass(frozen=True)
class PlanPoint:
    angle: float
    grasp: tuple[float, float]
    gripper_world: tuple[float, float]


@dataclass(frozen=True)
class Plan:
    """A planned motion in one or more contact modes."""

    scenario: Scenario
    robust: bool
    segments: tuple[Segment, ...]
    final: PlanPoint
    stats: dict = field(default_factory=dict, compare=False)

    @property
    def steps(self) -> list[PlanStep]:
        return [s for seg in self.segments for s in seg.steps]

    @property
    def start(self) -> PlanPoint:
        s = self.segments[0].steps[0]
        return PlanPoint(s.angle, s.grasp, s.gripper_world)

    @property
    def modes(self) -> list[ContactMode]:
        return [seg.mode for seg in self.segments]

    def total_slip(self) -> float:
        """Total in-hand slip (m): the length of the grasp centre's path on the object."""
        pts = [s.grasp for s in self.steps] + [self.final.grasp]
        return float(np.sum(np.linalg.norm(np.diff(np.array(pts), axis=0), axis=1)))

    def least_margin(self) -> float:
        """Least margin (rad) between a step's direction and its cone's edges."""
        return min(s.margin for s in self.steps)

    # -- construction --------------------------------------------------------------------------
    @staticmethod
    def from_steps(scn: Scenario, robust: bool, steps: list[tuple[Step, Cone]],
                   stats: dict | None = None) -> Plan:
        """Build a plan from integrated kinematics steps and the cone used at each."""
        if not steps:
            raise ValueError("a plan needs at least one step")
        segments: list[Segment] = []
        cur_mode = None
        cur: list[PlanStep] = []
        for st, cone in steps:
            s0 = st.start
            ps = PlanStep(s0.angle, tuple(map(float, s0.grasp)),
                          (float(st.gripper_delta[0]), float(st.gripper_delta[1])),
                          (cone.lo, cone.hi), tuple(map(float, s0.gripper)))
            if cur_mode is None or s0.mode.key != cur_mode.key:
                if cur:
                    segments.append(Segment(cur_mode, tuple(cur)))
                cur_mode, cur = s0.mode, []
            cur.append(ps)
        segments.append(Segment(cur_mode, tuple(cur)))
        end = steps[-1][0].end
        final = PlanPoint(end.angle, tuple(map(float, end.grasp)), tuple(map(float, end.gripper)))
        plan = Plan(scn, robust, tuple(segments), final, dict(stats or {}))
        plan.stats.setdefault("steps", len(steps))
        plan.stats.setdefault("total_slip_m", plan.total_slip())
        plan.stats.setdefault("least_margin_deg", math.degrees(plan.least_margin()))
        return plan

    # -- JSON ----------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        def step_d(s: PlanStep) -> dict:
            return {"angle": s.angle, "grasp": list(s.grasp),
                    "gripper_delta": list(s.gripper_delta), "cone": list(s.cone),
                    "gripper_world": list(s.gripper_world)}

        st = self.start
        return {
            "format": FORMAT,
            "version": VERSION,
            "scenario": scenario_to_dict(self.scenario),
            "robust": self.robust,
            "start": {"angle": st.angle, "grasp": list(st.grasp),
                      "gripper_world": list(st.gripper_world)},
            "segments": [{"mode": seg.mode.to_dict(), "steps": [step_d(s) for s in seg.steps]}
                         for seg in self.segments],
            "final": {"angle": self.final.angle, "grasp": list(self.final.grasp),
                      "gripper_world": list(self.final.gripper_world)},
            "stats": _jsonable({k: v for k, v in self.stats.items() if k not in VOLATILE_STATS}),
        }

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, allow_nan=False)

    def save(self, path: str | Path) -> None:
        """Write the plan JSON atomically (a failed write leaves an existing file intact)."""
        atomic_write(path, self.to_json() + "\n")

    def waypoint_rows(self, max_speed: float = DEFAULT_MAX_SPEED,
                      max_accel: float = DEFAULT_MAX_ACCEL,
                      rate_hz: float = DEFAULT_RATE_HZ) -> list[dict]:
        """World waypoint table: time_s, gripper x/y (m), object angle (deg), mode label. The
        times are the executor's (:func:`rrt_inhand.formats.trajectory.time_parameterise` under
        the same limits, m/s, m/s^2, Hz), so the table ends when the execution does."""
        pts = [(s, seg) for seg in self.segments for s in seg.steps]
        wp = np.array([s.gripper_world for s, _ in pts] + [self.final.gripper_world])
        times = time_parameterise(wp, rate_hz=rate_hz, max_speed=max_speed,
                                  max_accel=max_accel).waypoint_times
        labels = [seg.mode.label() for _, seg in pts] + [self.segments[-1].mode.label()]
        angles = [s.angle for s, _ in pts] + [self.final.angle]
        return [{"time_s": float(t), "gripper_x_m": float(p[0]), "gripper_y_m": float(p[1]),
                 "object_angle_deg": math.degrees(a), "mode": m}
                for t, p, a, m in zip(times, wp, angles, labels, strict=True)]

    def save_csv(self, path: str | Path, max_speed: float = DEFAULT_MAX_SPEED) -> None:
        """Write :meth:`waypoint_rows` (the executor's timing) as CSV, atomically."""
        buf = io.StringIO()
        rows = self.waypoint_rows(max_speed)
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.9g}" if isinstance(v, float) else v) for k, v in r.items()})
        atomic_write(path, buf.getvalue())


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# ------------------------------------------------------------------------------------------
# loading with validation
# ------------------------------------------------------------------------------------------

def _num(path: str, v) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise PlanFormatError(f"{path}: expected a finite number, got {v!r}")
    try:
        x = float(v)
    except OverflowError:
        raise PlanFormatError(f"{path}: expected a finite number, got an integer of "
                              f"{len(str(v))} digits") from None
    if not math.isfinite(x):
        raise PlanFormatError(f"{path}: expected a finite number, got {v!r}")
    return x


def _pair(path: str, v) -> tuple[float, float]:
    if not isinstance(v, list) or len(v) != 2:
        raise PlanFormatError(f"{path}: expected [x, y], got {v!r}")
    return (_num(f"{path}[0]", v[0]), _num(f"{path}[1]", v[1]))


_PLAN_KEYS = ("format", "version", "scenario", "robust", "start", "segments", "final", "stats")
_STEP_KEYS = ("angle", "grasp", "gripper_delta", "cone", "gripper_world")
_POINT_KEYS = ("angle", "grasp", "gripper_world")


def _known(d: dict, path: str, keys: tuple[str, ...]) -> None:
    for k in d:
        if k not in keys:
            raise PlanFormatError(f"{path}{'.' if path else ''}{k}: unknown key (expected one of "
                                  f"{', '.join(keys)})")


def _step_from_dict(s: Any, q: str) -> PlanStep:
    if not isinstance(s, dict):
        raise PlanFormatError(f"{q}: expected an object")
    _known(s, q, _STEP_KEYS)
    for k in ("angle", "grasp", "gripper_delta", "cone"):
        if k not in s:
            raise PlanFormatError(f"{q}.{k}: missing key")
    cone = _pair(f"{q}.cone", s["cone"])
    if cone[1] < cone[0] or abs(cone[0]) > math.pi + 1e-9 or cone[1] - cone[0] > 2 * math.pi:
        raise PlanFormatError(f"{q}.cone: expected [lo, hi] in radians, lo in (-pi, pi], "
                              f"hi >= lo, got {s['cone']!r}")
    angle = _num(f"{q}.angle", s["angle"])
    if abs(angle) > 4 * math.pi:
        raise PlanFormatError(f"{q}.angle: {angle!r} is not an angle in radians")
    gw = _pair(f"{q}.gripper_world", s["gripper_world"]) if "gripper_world" in s \
        else (math.nan, math.nan)
    return PlanStep(angle, _pair(f"{q}.grasp", s["grasp"]),
                    _pair(f"{q}.gripper_delta", s["gripper_delta"]), cone, gw)


def _segment_from_dict(seg: Any, p: str, scn: Scenario) -> Segment:
    if not isinstance(seg, dict) or "mode" not in seg or "steps" not in seg:
        raise PlanFormatError(f"{p}: expected {{mode, steps}}")
    _known(seg, p, ("mode", "steps"))
    try:
        mode = mode_from_dict(seg["mode"], f"{p}.mode", scn.object,
                              {x.name for x in scn.surfaces}, {x.name for x in scn.corners})
    except ScenarioError as exc:
        raise PlanFormatError(str(exc)) from None
    if not isinstance(seg["steps"], list) or not seg["steps"]:
        raise PlanFormatError(f"{p}.steps: expected a non-empty list")
    return Segment(mode, tuple(_step_from_dict(s, f"{p}.steps[{j}]")
                               for j, s in enumerate(seg["steps"])))


def _with_gripper_world(segments: list[Segment], start: Any) -> tuple[list[Segment], Vec2 | None]:
    """Fill ``gripper_world`` from the running sum of the deltas when no step has it (files of
    other tools); a plan where only some steps have it is refused."""
    missing = [math.isnan(s.gripper_world[0]) for seg in segments for s in seg.steps]
    if not any(missing):
        return segments, None
    if not all(missing):
        i, j = _step_index(segments, missing.index(True))
        raise PlanFormatError(f"segments[{i}].steps[{j}].gripper_world: missing while other "
                              "steps have it (give it on every step or on none)")
    gw = start.get("gripper_world") if isinstance(start, dict) else None
    p0 = np.array(_pair("start.gripper_world", gw)) if gw is not None else np.zeros(2)
    rebuilt = []
    for seg in segments:
        ss = []
        for s in seg.steps:
            ss.append(PlanStep(s.angle, s.grasp, s.gripper_delta, s.cone,
                               (float(p0[0]), float(p0[1]))))
            p0 = p0 + np.array(s.gripper_delta)
        rebuilt.append(Segment(seg.mode, tuple(ss)))
    return rebuilt, (float(p0[0]), float(p0[1]))


def plan_from_dict(d: Any) -> Plan:
    """Validate a plan dict (format, version, keys, units, finite numbers, the embedded
    scenario) and build the value; :class:`PlanFormatError` names the key at fault."""
    if not isinstance(d, dict):
        raise PlanFormatError("plan: expected a JSON object")
    if d.get("format") != FORMAT:
        raise PlanFormatError(f"format: expected {FORMAT!r}, got {d.get('format')!r} "
                              "(not an rrt-inhand plan)")
    if d.get("version") != VERSION:
        raise PlanFormatError(f"version: this rrt-inhand reads plan version {VERSION}, "
                              f"the file is version {d.get('version')!r}")
    _known(d, "", _PLAN_KEYS)
    for k in ("scenario", "robust", "segments", "final"):
        if k not in d:
            raise PlanFormatError(f"{k}: missing key")
    try:
        scn = scenario_from_dict(d["scenario"])
    except ScenarioError as exc:
        raise PlanFormatError(f"scenario.{exc}") from None
    if not isinstance(d["robust"], bool):
        raise PlanFormatError(f"robust: expected true or false, got {d['robust']!r}")
    segs_raw = d["segments"]
    if not isinstance(segs_raw, list) or not segs_raw:
        raise PlanFormatError("segments: expected a non-empty list")
    segments = [_segment_from_dict(seg, f"segments[{i}]", scn) for i, seg in enumerate(segs_raw)]
    fin = d["final"]
    if not isinstance(fin, dict) or "angle" not in fin or "grasp" not in fin:
        raise PlanFormatError("final: expected {angle, grasp}")
    _known(fin, "final", _POINT_KEYS)
    steps_all = [s for seg in segments for s in seg.steps]
    # consecutive steps are small (<= 1 deg) by the format
    angles = [s.angle for s in steps_all] + [_num("final.angle", fin["angle"])]
    if np.any(np.abs(np.diff(angles)) > MAX_STEP + 1e-9):
        raise PlanFormatError("segments: a step rotates the object by more than 1 deg "
                              "(angles must be radians)")
    segments, fin_gw = _with_gripper_world(segments, d.get("start"))
    if fin_gw is None:
        last = steps_all[-1]
        fin_gw = _pair("final.gripper_world", fin["gripper_world"]) if "gripper_world" in fin \
            else (last.gripper_world[0] + last.gripper_delta[0],
                  last.gripper_world[1] + last.gripper_delta[1])
    final = PlanPoint(angles[-1], _pair("final.grasp", fin["grasp"]), fin_gw)
    stats = d.get("stats", {})
    return Plan(scn, d["robust"], tuple(segments), final, stats if isinstance(stats, dict) else {})


def _step_index(segments, k: int) -> tuple[int, int]:
    """(segment, step) of the ``k``-th step over all segments."""
    for i, seg in enumerate(segments):
        if k < len(seg.steps):
            return i, k
        k -= len(seg.steps)
    raise IndexError(k)


def load_plan(path: str | Path) -> Plan:
    """Read and validate a plan JSON file; raises :class:`PlanFormatError` with the key at fault."""
    return plan_from_dict(read_json_file(path, "plan", PlanFormatError))
