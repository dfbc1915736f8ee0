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
import meshcat.transformations as mtf
import numpy as np

from rrt_inhand.errors import PlanFormatError
from rrt_inhand.formats.trajectory import Trajectory, time_parameterise

from .loads import StepLoads
from .scene import (
    Canvas,
    ScenarioGeometry,
    SceneView,
    Style,
    arrow_mesh,
    contact_key,
    disc_mesh,
    draw_contact_marker,
    merge_meshes,
    pose_matrix,
    rot2,
    wedge_mesh,
)
from .tree import StatePanel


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
    the segment of each step; ``modes`` the segments' mode dicts; ``robust`` whether the stored
    cones are robust ones (the plan's ``robust``).
    """

    angles: np.ndarray
    grasps: np.ndarray
    gripper_world: np.ndarray
    cones: np.ndarray
    deltas: np.ndarray
    segment: np.ndarray
    modes: tuple[dict[str, Any], ...]
    robust: bool = True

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
                      modes=tuple(modes), robust=bool(plan.get("robust", True)))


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


def plan_times(frames: PlanFrames, trajectory: Trajectory | None = None) -> np.ndarray:
    """Time (s) of every state of the plan: the executor's waypoint times
    (:func:`rrt_inhand.formats.trajectory.time_parameterise` with its default limits, or the
    given ``trajectory``), so the animation, the CSV table and an execution share one clock."""
    traj = trajectory or time_parameterise(frames.gripper_world)
    times = np.asarray(traj.waypoint_times, dtype=float)
    if times.shape != (frames.n_steps + 1,):
        raise ValueError(f"trajectory has {len(times)} waypoints, the plan {frames.n_steps + 1}")
    return times


def drawn_steps(n: int, max_drawn: int) -> np.ndarray:
    """Steps that get their own cone wedges and arrows: all, or ``max_drawn`` spread evenly."""
    return np.unique(np.linspace(0, n - 1, min(n, max_drawn)).round().astype(int))


def _direction_line(d: np.ndarray, radius: float, z: float) -> np.ndarray | None:
    nd = float(np.linalg.norm(d))
    if nd <= 0:
        return None
    tip = d / nd * radius
    return np.array([[0.0, 0.0, z], [tip[0], tip[1], z]], dtype=np.float32)


def draw_plan(canvas: Canvas, geom: ScenarioGeometry, frames: PlanFrames, style: Style,
              view: SceneView, *, times: np.ndarray | None = None, max_drawn: int = 400,
              loads: dict[int, StepLoads] | None = None,
              panels: tuple[StatePanel, ...] = ()) -> ma.Animation:
    """Contact markers, cone wedges, load arrows, state markers and the
    :class:`meshcat.animation.Animation` of a plan.

    The object and gripper nodes must exist (``draw_object``, ``draw_gripper``); their static
    transforms should be the plan's first state. State ``i`` is shown at ``times[i]`` (s;
    default :func:`plan_times`). At most ``max_drawn`` steps (:func:`drawn_steps`) get their
    wedges (``gripper/cone/stepNNNNN/{nominal, robust, direction}``) and arrows
    (``loads/stepNNNNN/{forces, gravity}``, from ``loads``: step -> :class:`StepLoads`); each
    shows until the next drawn step. In every state-space panel a marker
    (``tree/state_space/<gx|gy>/marker``) moves through the plan's states on the same clock.
    Returns the animation (not yet sent); its clips all span ``[0, times[-1]]``.
    """
    n = frames.n_steps
    t = plan_times(frames) if times is None else np.asarray(times, dtype=float)
    anim = ma.Animation(default_framerate=1)  # key "frames" are seconds
    p_obj = frames.object_origin_world()
    root = canvas.root.path.lower()
    for i in range(n + 1):
        with anim.at_frame(canvas.vis, float(t[i])) as f:
            f[f"{root}/object"].set_transform(pose_matrix(float(frames.angles[i]), p_obj[i]))
            f[f"{root}/gripper"].set_transform(pose_matrix(0.0, frames.gripper_world[i]))
    _draw_pose_outlines(canvas, geom, frames, style)
    _draw_contacts(canvas, anim, geom, frames, style, view, t)
    drawn = drawn_steps(n, max_drawn)
    owner = np.searchsorted(drawn, np.arange(n), side="right") - 1
    _draw_cones(canvas, anim, geom, frames, style, drawn, owner, t, loads or {})
    if loads:
        _draw_loads(canvas, anim, geom, style, view, drawn, owner, t, loads)
    _draw_state_markers(canvas, anim, frames, style, panels, t)
    return anim


def _draw_pose_outlines(canvas: Canvas, geom: ScenarioGeometry, frames: PlanFrames,
                        style: Style) -> None:
    """Outlines of the object at the plan's start (``markers/start``) and end (``markers/goal``)."""
    p_obj = frames.object_origin_world()
    z = 0.5 * style.object_depth + 3e-4
    for name, i, color in (("start", 0, style.start_color), ("goal", -1, style.goal_color)):
        poly = geom.polygon_world(float(frames.angles[i]), p_obj[i])
        pts = np.column_stack([poly, np.full(len(poly), z)]).astype(np.float32)
        canvas.root["markers"][name].set_object(
            mg.LineLoop(mg.PointsGeometry(pts.T), mg.LineBasicMaterial(color=color)))


def _draw_contacts(canvas: Canvas, anim: ma.Animation, geom: ScenarioGeometry,
                   frames: PlanFrames, style: Style, view: SceneView, t: np.ndarray) -> None:
    """One marker per distinct contact, visible during the segments using it."""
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
        _set_visibility(anim, node, in_segment[frames.segment], t, canvas)


def _draw_cones(canvas: Canvas, anim: ma.Animation, geom: ScenarioGeometry, frames: PlanFrames,
                style: Style, drawn: np.ndarray, owner: np.ndarray, t: np.ndarray,
                loads: dict[int, StepLoads]) -> None:
    """Per drawn step: the nominal cone (wide, grey), the robust cone (green) and the step's
    direction (black line), in the gripper's world-aligned frame."""
    radius = style.cone_radius or 0.35 * float(np.max(np.ptp(geom.vertices_obj, axis=0)))
    z = style.z_front
    robust_mat = mg.MeshBasicMaterial(color=style.cone_color, opacity=style.cone_opacity,
                                      transparent=True, depthWrite=False)
    nominal_mat = mg.MeshBasicMaterial(color=style.nominal_cone_color,
                                       opacity=style.nominal_cone_opacity, transparent=True,
                                       depthWrite=False)
    line_mat = mg.LineBasicMaterial(color=style.direction_color)
    for j, step in enumerate(drawn):
        node = canvas.root["gripper"]["cone"][f"step{step:05d}"]
        ld = loads.get(int(step))
        robust = (float(frames.cones[step][0]), float(frames.cones[step][1]))
        if ld is not None and ld.robust is not None:
            robust = (ld.robust.lo, ld.robust.hi)
        if ld is not None and ld.nominal is not None:
            pts, faces = wedge_mesh(ld.nominal.lo, ld.nominal.hi, 1.25 * radius, z=z - 2e-4)
            node["nominal"].set_object(mg.TriangularMeshGeometry(pts, faces), nominal_mat)
        pts, faces = wedge_mesh(robust[0], robust[1], radius, z=z)
        node["robust"].set_object(mg.TriangularMeshGeometry(pts, faces), robust_mat)
        seg = _direction_line(frames.deltas[step], 1.25 * radius, z + 1e-4)
        if seg is not None:
            node["direction"].set_object(mg.LineSegments(mg.PointsGeometry(seg.T), line_mat))
        _set_visibility(anim, node, owner == j, t, canvas)


def force_scale(loads: dict[int, StepLoads], geom: ScenarioGeometry) -> float:
    """Arrow length per newton (m/N): the largest drawn force is 40 % of the object's size."""
    fmax = max([float(np.max(np.linalg.norm(ld.contact_forces, axis=1), initial=0.0))
                for ld in loads.values()] +
               [float(np.linalg.norm(ld.gravity)) for ld in loads.values()] + [1e-9])
    return 0.4 * float(np.max(np.ptp(geom.vertices_obj, axis=0))) / fmax


def _draw_loads(canvas: Canvas, anim: ma.Animation, geom: ScenarioGeometry, style: Style,
                view: SceneView, drawn: np.ndarray, owner: np.ndarray, t: np.ndarray,
                loads: dict[int, StepLoads]) -> None:
    """Per drawn step: the environment's contact forces (arrows at the contacts, pointing the way
    they push the object) and gravity (at the CoM), ``force_scale`` m per N."""
    k = force_scale(loads, geom)
    width = 0.006 * view.height_m
    z = style.z_front + 2e-4
    force_mat = mg.MeshBasicMaterial(color=style.force_color)
    gravity_mat = mg.MeshBasicMaterial(color=style.gravity_color)
    for j, step in enumerate(drawn):
        ld = loads.get(int(step))
        if ld is None:
            continue
        node = canvas.root["loads"][f"step{step:05d}"]
        parts = [arrow_mesh(p, k * f, width, z)
                 for p, f in zip(ld.contact_points, ld.contact_forces, strict=True)]
        pts, faces = merge_meshes([m for m in parts if len(m[1])])
        if len(faces):
            node["forces"].set_object(mg.TriangularMeshGeometry(pts, faces), force_mat)
        pts, faces = arrow_mesh(ld.com, k * ld.gravity, width, z)
        if len(faces):
            node["gravity"].set_object(mg.TriangularMeshGeometry(pts, faces), gravity_mat)
        _set_visibility(anim, node, owner == j, t, canvas)


def _draw_state_markers(canvas: Canvas, anim: ma.Animation, frames: PlanFrames, style: Style,
                        panels: tuple[StatePanel, ...], t: np.ndarray) -> None:
    states = np.column_stack([frames.angles, frames.grasps])
    for panel in panels:
        node = canvas.root["tree"]["state_space"][("gx", "gy")[panel.component]]["marker"]
        r = 0.035 * (panel.y1 - panel.y0)
        pts, faces = disc_mesh(r, style.z_front + 3e-4)
        node.set_object(mg.TriangularMeshGeometry(pts, faces),
                        mg.MeshBasicMaterial(color=style.marker_color))
        xy = panel.map(states)
        node.set_transform(mtf.translation_matrix([xy[0, 0], xy[0, 1], 0.0]))
        path = node.path.lower()
        for i in range(len(t)):
            with anim.at_frame(canvas.vis, float(t[i])) as f:
                f[path].set_transform(mtf.translation_matrix([xy[i, 0], xy[i, 1], 0.0]))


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
