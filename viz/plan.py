"""A plan (the plan JSON dict of INTERFACES.md) as a meshcat animation.

Per state ``i`` (the start of step ``i``, then ``final``): object pose
``R_world_obj = R(angle)``, ``p_world_objorigin = gripper_world - R(angle) @ grasp`` (m), the
gripper (world-aligned, origin at the grasp centre) at ``gripper_world``. The animation moves
the object and the finger pads, shows the active contacts of the current segment's mode and
the step's motion cone as a wedge at the gripper (with the chosen direction as a line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import meshcat.animation as ma
import meshcat.geometry as mg
import numpy as np

from rrt_inhand.errors import PlanFormatError

from .scene import (
    Canvas,
    ScenarioGeometry,
    SceneView,
    Style,
    contact_key,
    draw_contact_marker,
    pose_matrix,
    rot2,
    wedge_mesh,
)


def _vec(value: object, key: str, n: int = 2) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise PlanFormatError(f"{key}: got {value!r}, expected {n} numbers") from None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise PlanFormatError(f"{key}: got {value!r}, expected {n} finite numbers")
    return a


def _num(value: object, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlanFormatError(f"{key}: got {value!r}, expected a finite number")
    return float(value)


@dataclass(frozen=True, eq=False)
class PlanFrames:
    """The states of a plan as arrays: ``n`` steps give ``n + 1`` states (the last is final).

    ``angles`` (n+1,) rad; ``grasps`` (n+1, 2) object frame, m; ``gripper_world`` (n+1, 2) m;
    ``cones`` (n, 2) rad ``[lo, hi]``; ``deltas`` (n, 2) m (world); ``segment`` (n,) index of
    the segment of each step; ``modes`` the segments' mode dicts.
    """

    angles: np.ndarray
    grasps: np.ndarray
    gripper_world: np.ndarray
    cones: np.ndarray
    deltas: np.ndarray
    segment: np.ndarray
    modes: tuple[dict[str, Any], ...]

    def __post_init__(self) -> None:
        n = len(self.cones)
        shapes = {"angles": (n + 1,), "grasps": (n + 1, 2), "gripper_world": (n + 1, 2),
                  "cones": (n, 2), "deltas": (n, 2), "segment": (n,)}
        for name, shape in shapes.items():
            a = np.asarray(getattr(self, name))
            if a.shape != shape:
                raise PlanFormatError(f"PlanFrames.{name}: shape {a.shape}, expected {shape}")
            a = a.copy()
            a.flags.writeable = False
            object.__setattr__(self, name, a)

    @property
    def n_steps(self) -> int:
        """Number of steps."""
        return len(self.cones)

    def object_origin_world(self) -> np.ndarray:
        """``p_world_objorigin`` (n+1, 2) m: gripper position minus the rotated grasp."""
        c, s = np.cos(self.angles), np.sin(self.angles)
        g = self.grasps
        rg = np.column_stack([c * g[:, 0] - s * g[:, 1], s * g[:, 0] + c * g[:, 1]])
        return self.gripper_world - rg


def plan_frames(plan: dict[str, Any], start_gripper_world: np.ndarray | None = None) -> PlanFrames:
    """Read a plan dict into :class:`PlanFrames`.

    Each step's ``gripper_world`` is used when present; otherwise the gripper path is the
    running sum of ``gripper_delta`` from ``start.gripper_world`` (or ``start_gripper_world``).
    Raises :class:`PlanFormatError` naming the offending key.
    """
    if not isinstance(plan, dict):
        raise PlanFormatError(f"plan: got {type(plan).__name__}, expected a dict")
    if plan.get("format", "rrt-inhand-plan") != "rrt-inhand-plan":
        raise PlanFormatError(f"format: got {plan.get('format')!r}, expected 'rrt-inhand-plan'")
    segments = plan.get("segments")
    if not isinstance(segments, list) or not segments:
        raise PlanFormatError("segments: expected a non-empty list")
    final = plan.get("final")
    if not isinstance(final, dict):
        raise PlanFormatError("final: expected a dict with angle and grasp")
    start = plan.get("start") if isinstance(plan.get("start"), dict) else {}
    angles, grasps, grip, cones, deltas, seg, modes = [], [], [], [], [], [], []
    for si, s in enumerate(segments):
        if not isinstance(s, dict) or not isinstance(s.get("steps"), list):
            raise PlanFormatError(f"segments.{si}: expected a dict with a 'steps' list")
        mode = s.get("mode", {})
        if not isinstance(mode, dict):
            raise PlanFormatError(f"segments.{si}.mode: expected a dict")
        modes.append(mode)
        for ki, st in enumerate(s["steps"]):
            key = f"segments.{si}.steps.{ki}"
            if not isinstance(st, dict):
                raise PlanFormatError(f"{key}: expected a dict")
            angles.append(_num(st.get("angle"), f"{key}.angle"))
            grasps.append(_vec(st.get("grasp"), f"{key}.grasp"))
            cones.append(_vec(st.get("cone"), f"{key}.cone"))
            deltas.append(_vec(st.get("gripper_delta"), f"{key}.gripper_delta"))
            grip.append(None if "gripper_world" not in st
                        else _vec(st["gripper_world"], f"{key}.gripper_world"))
            seg.append(si)
    if not angles:
        raise PlanFormatError("segments: the plan has no steps")
    angles.append(_num(final.get("angle"), "final.angle"))
    grasps.append(_vec(final.get("grasp"), "final.grasp"))
    grip.append(None if "gripper_world" not in final
                else _vec(final["gripper_world"], "final.gripper_world"))
    if any(g is None for g in grip):
        if "gripper_world" in start:
            g0 = _vec(start["gripper_world"], "start.gripper_world")
        elif grip[0] is not None:
            g0 = grip[0]
        elif start_gripper_world is not None:
            g0 = np.asarray(start_gripper_world, dtype=float)
        else:
            raise PlanFormatError("start.gripper_world: missing, and the steps have no "
                                  "gripper_world (needed to place the plan in the world)")
        path = g0 + np.vstack([np.zeros(2), np.cumsum(np.array(deltas), axis=0)])
        grip = [path[i] if g is None else g for i, g in enumerate(grip)]
    return PlanFrames(angles=np.array(angles), grasps=np.array(grasps),
                      gripper_world=np.array(grip), cones=np.array(cones),
                      deltas=np.array(deltas), segment=np.array(seg, dtype=int),
                      modes=tuple(modes))


def plan_start_gripper(geom: ScenarioGeometry, plan: dict[str, Any]) -> np.ndarray:
    """World gripper position (m) at a plan's start when the plan does not give it.

    From the scenario's display pose (``ScenarioGeometry.start_pose``) at the first step's
    angle, and the first step's grasp. Raises :class:`PlanFormatError` without a first step.
    """
    try:
        first = plan["segments"][0]["steps"][0]
        angle = _num(first["angle"], "segments.0.steps.0.angle")
        grasp = _vec(first["grasp"], "segments.0.steps.0.grasp")
    except (KeyError, IndexError, TypeError):
        raise PlanFormatError("segments.0.steps.0: expected a first step with angle and grasp") \
            from None
    phi, p = replace(geom, start_angle=angle, grasp_obj=grasp).start_pose()
    return p + rot2(phi) @ grasp


def _visibility_keys(active: np.ndarray, times: np.ndarray) -> list[tuple[float, bool]]:
    """Key frames (time, visible) of a node active in the intervals where ``active`` is true.

    ``active[i]`` covers ``[times[i], times[i+1])``; the node stays visible at the end if the
    last interval is active.
    """
    keys = [(float(times[0]), bool(active[0]))]
    for i in range(1, len(active)):
        if active[i] != active[i - 1]:
            keys.append((float(times[i]), bool(active[i])))
    keys.append((float(times[-1]), bool(active[-1])))
    return keys


def draw_plan(canvas: Canvas, geom: ScenarioGeometry, frames: PlanFrames, style: Style,
              view: SceneView, *, seconds_per_step: float = 0.1, fps: int = 30,
              max_cones: int = 400) -> ma.Animation:
    """Contact markers, cone wedges and the :class:`meshcat.animation.Animation` of a plan.

    The object and gripper nodes must exist (``draw_object``, ``draw_gripper``); their static
    transforms should be the plan's first state. Each step lasts ``seconds_per_step``; at most
    ``max_cones`` wedges are drawn (steps are subsampled evenly, each wedge then covers the
    steps until the next drawn one). Returns the animation (not yet sent).
    """
    n = frames.n_steps
    frame_of_state = np.arange(n + 1) * seconds_per_step * fps
    anim = ma.Animation(default_framerate=fps)
    p_obj = frames.object_origin_world()

    for i in range(n + 1):
        with anim.at_frame(canvas.vis, float(frame_of_state[i])) as f:
            f[f"{canvas.root.path.lower()}/object"].set_transform(
                pose_matrix(float(frames.angles[i]), p_obj[i]))
            f[f"{canvas.root.path.lower()}/gripper"].set_transform(
                pose_matrix(0.0, frames.gripper_world[i]))

    # active contacts: one marker per distinct contact, visible during the segments using it
    markers: dict[str, tuple[dict[str, Any], np.ndarray]] = {}
    for si, mode in enumerate(frames.modes):
        for c in mode.get("contacts", []) or []:
            if not isinstance(c, dict):
                raise PlanFormatError(f"segments.{si}.mode.contacts: expected dicts")
            k = contact_key(c)
            if k not in markers:
                markers[k] = (c, np.zeros(len(frames.modes), dtype=bool))
            markers[k][1][si] = True
    for _k, (c, in_segment) in markers.items():
        node = draw_contact_marker(canvas, geom, c, style, view)
        active = in_segment[frames.segment]
        _set_visibility(anim, node, active, frame_of_state, canvas)

    # motion cones: one wedge per drawn step, in the gripper's (world-aligned) frame
    radius = style.cone_radius or 0.35 * float(np.max(np.ptp(geom.vertices_obj, axis=0)))
    drawn = np.unique(np.linspace(0, n - 1, min(n, max_cones)).round().astype(int))
    cone_material = mg.MeshBasicMaterial(color=style.cone_color, opacity=style.cone_opacity,
                                         transparent=True, depthWrite=False)
    line_material = mg.LineBasicMaterial(color=style.direction_color)
    owner = np.searchsorted(drawn, np.arange(n), side="right") - 1
    for j, step in enumerate(drawn):
        node = canvas.root["gripper"]["cone"][f"step{step:05d}"]
        lo, hi = (float(x) for x in frames.cones[step])
        pts, faces = wedge_mesh(lo, hi, radius, z=style.z_front)
        node["wedge"].set_object(mg.TriangularMeshGeometry(pts, faces), cone_material)
        d = frames.deltas[step]
        nd = float(np.linalg.norm(d))
        if nd > 0:
            tip = d / nd * radius
            seg = np.array([[0.0, 0.0, style.z_front + 1e-4],
                            [tip[0], tip[1], style.z_front + 1e-4]], dtype=np.float32)
            node["direction"].set_object(mg.LineSegments(mg.PointsGeometry(seg.T), line_material))
        _set_visibility(anim, node, owner == j, frame_of_state, canvas)
    return anim


def _set_visibility(anim: ma.Animation, node: Any, active: np.ndarray, times: np.ndarray,
                    canvas: Canvas) -> None:
    node.set_property("visible", bool(active[0]))
    keys = _visibility_keys(active, times)
    if len(keys) <= 2 and all(v == keys[0][1] for _, v in keys):
        return  # constant: the static property is enough
    path = node.path.lower()
    for t, v in keys:
        with anim.at_frame(canvas.vis, t) as f:
            f[path].set_property("visible", "boolean", v)
