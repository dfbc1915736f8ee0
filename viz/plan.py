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
from rrt_inhand.formats.plan import Plan, plan_from_dict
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
    pose_matrix,
    rot2,
)
from .tree import StatePanel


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


def _places_itself(plan: dict[str, Any]) -> bool:
    """Whether a plan dict says where it is in the world (``start`` or per-step
    ``gripper_world``); other tools' files may give only the deltas."""
    start = plan.get("start")
    if isinstance(start, dict) and "gripper_world" in start:
        return True
    segs = plan.get("segments")
    try:
        return "gripper_world" in segs[0]["steps"][0]
    except (TypeError, KeyError, IndexError):
        return False


def plan_frames(plan: Plan | dict[str, Any],
                start_gripper_world: np.ndarray | None = None) -> PlanFrames:
    """The states of a plan as arrays. A dict is read with the one plan reader
    (:func:`rrt_inhand.formats.plan.plan_from_dict`, :class:`PlanFormatError` naming the key).

    A plan that does not say where it is in the world (no ``start.gripper_world`` and no
    per-step ``gripper_world``) is placed with its start at ``start_gripper_world`` (m).
    """
    shift = np.zeros(2)
    if isinstance(plan, dict):
        places = _places_itself(plan)
        if not places and start_gripper_world is None:
            raise PlanFormatError("start.gripper_world: missing, and the steps have no "
                                  "gripper_world (needed to place the plan in the world)")
        plan = plan_from_dict(plan)
        if not places:
            shift = np.asarray(start_gripper_world, dtype=float) - np.asarray(
                plan.start.gripper_world)
    steps = plan.steps
    seg = [i for i, sg in enumerate(plan.segments) for _ in sg.steps]
    f = plan.final
    return PlanFrames(
        angles=np.array([s.angle for s in steps] + [f.angle]),
        grasps=np.array([s.grasp for s in steps] + [f.grasp]),
        gripper_world=np.array([s.gripper_world for s in steps] + [f.gripper_world]) + shift,
        cones=np.array([s.cone for s in steps]), deltas=np.array([s.gripper_delta for s in steps]),
        segment=np.array(seg, dtype=int), modes=tuple(sg.mode.to_dict() for sg in plan.segments),
        robust=plan.robust)


def plan_start_gripper(geom: ScenarioGeometry, plan: Plan) -> np.ndarray:
    """World gripper position (m) at a plan's start when the plan does not give it: from the
    scenario's display pose (``ScenarioGeometry.start_pose``) at the first step's angle, and
    the first step's grasp."""
    first = plan.steps[0]
    grasp = np.asarray(first.grasp, dtype=float)
    phi, p = replace(geom, start_angle=first.angle, grasp_obj=grasp).start_pose()
    return p + rot2(phi) @ grasp


def placed_plan_frames(geom: ScenarioGeometry, plan: Plan | dict[str, Any]) -> PlanFrames:
    """:func:`plan_frames`, with a plan dict that does not say where it is in the world placed
    at the scenario's display pose (:func:`plan_start_gripper`)."""
    if isinstance(plan, Plan) or _places_itself(plan):
        return plan_frames(plan)
    value = plan_from_dict(plan)
    frames = plan_frames(value)
    shift = plan_start_gripper(geom, value) - frames.gripper_world[0]
    return replace(frames, gripper_world=frames.gripper_world + shift)


def _visibility_keys(active: np.ndarray, times: np.ndarray) -> list[tuple[float, bool]]:
    """Key frames (time, visible) of a node active in the intervals where ``active`` is true.

    ``active[i]`` covers ``[times[i], times[i+1])``; the node stays visible at the end if the
    last interval is active.
    """
    act = np.asarray(active, dtype=bool)
    change = np.flatnonzero(act[1:] != act[:-1]) + 1
    keys = [(float(times[0]), bool(act[0]))]
    keys += [(float(times[i]), bool(act[i])) for i in change]
    keys.append((float(times[-1]), bool(act[-1])))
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
    """Steps at which the cones, the direction and the loads get animation keys: all of them,
    or ``max_drawn`` spread evenly (the viewer interpolates between keys)."""
    return np.unique(np.linspace(0, n - 1, min(n, max_drawn)).round().astype(int))


CONE_PARTS = 6
"""Each cone is drawn as this many triangles (apex at the gripper), one per equal sub-angle."""


def _quat_z(angle: float) -> list[float]:
    """meshcat's (x, y, z, w) quaternion of a rotation by ``angle`` (rad) about z."""
    return [0.0, 0.0, math.sin(0.5 * angle), math.cos(0.5 * angle)]


def _track(anim: ma.Animation, canvas: Canvas, path: str, prop: str, jstype: str,
           times: np.ndarray, values: list) -> None:
    for t, v in zip(times, values, strict=True):
        with anim.at_frame(canvas.vis, float(t)) as f:
            f[path].set_property(prop, jstype, v)


def cone_part_keys(lo: float, hi: float, radius: float) -> list[tuple[float, list[float]]]:
    """Rotation angle (rad) and scale ``[sx, sy, 1]`` of each of the :data:`CONE_PARTS` unit
    triangles ``(0, 0), (1, 1), (1, -1)`` that together cover the cone ``[lo, hi]`` (rad) out
    to ``radius`` (m): part ``j`` spans ``lo + [j, j + 1] w / CONE_PARTS`` (``w = hi - lo``),
    so its half-angle is ``b = w / (2 CONE_PARTS)`` and its scale ``[r cos b, r sin b, 1]``."""
    w = max(hi - lo, 0.0)
    b = 0.5 * w / CONE_PARTS
    scale = [radius * math.cos(b), max(radius * math.sin(b), 1e-9), 1.0]
    return [(lo + (2 * j + 1) * b, scale) for j in range(CONE_PARTS)]


def _draw_plan_nodes(canvas: Canvas, anim: ma.Animation, frames: PlanFrames, style: Style,
                     radius: float, keys: np.ndarray, t_keys: np.ndarray,
                     loads: dict[int, StepLoads]) -> None:
    """The cones (``gripper/cone/{nominal, robust}/part<j>``: the computed ones, else the
    plan's stored cone in the slot the plan's ``robust`` names) and the direction
    (``gripper/cone/direction``), keyed at the steps ``keys`` (times ``t_keys``; the last key
    repeats the last step at the plan's end)."""
    z = style.z_front
    unit = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [1.0, -1.0, 0.0]])
    tri = np.array([[0, 2, 1]], dtype=np.uint32)
    steps = np.append(keys, keys[-1])
    robust, nominal = [], []
    for i in steps:
        ld = loads.get(int(i))
        stored = (float(frames.cones[i][0]), float(frames.cones[i][1]))
        r = ld.robust if ld is not None else None
        nm = ld.nominal if ld is not None else None
        robust.append((r.lo, r.hi) if r is not None else (stored if frames.robust else None))
        nominal.append((nm.lo, nm.hi) if nm is not None else (
            None if frames.robust else stored))
    node = canvas.root["gripper"]["cone"]
    for name, cones, r, color, opacity, dz in (
            ("robust", robust, radius, style.cone_color, style.cone_opacity, 0.0),
            ("nominal", nominal, 1.25 * radius, style.nominal_cone_color,
             style.nominal_cone_opacity, -1e-3)):
        if all(c is None for c in cones):
            continue
        mat = mg.MeshBasicMaterial(color=color, opacity=opacity, transparent=True,
                                   depthWrite=False)
        first = next(c for c in cones if c is not None)
        parts = [cone_part_keys(*(c if c is not None else (first[0], first[0])), r)
                 for c in cones]
        for j in range(CONE_PARTS):
            part = node[name][f"part{j}"]
            # the depth offset sits in the node's position: the viewer sorts translucent
            # objects by position, so the nominal cone (behind) is blended first
            part.set_object(mg.TriangularMeshGeometry(unit + [0.0, 0.0, z], tri), mat)
            ang, scale = parts[0][j]
            m = mtf.rotation_matrix(ang, [0.0, 0.0, 1.0]) @ np.diag([*scale, 1.0])
            m[2, 3] = dz
            part.set_transform(m)
            path = part.path.lower()
            _track(anim, canvas, path, "quaternion", "quaternion", t_keys,
                   [_quat_z(p[j][0]) for p in parts])
            _track(anim, canvas, path, "scale", "vector3", t_keys, [p[j][1] for p in parts])
    d = frames.deltas[steps]
    theta = np.arctan2(d[:, 1], d[:, 0])
    seg = np.array([[0.0, 0.0, z + 1e-4], [1.25 * radius, 0.0, z + 1e-4]], dtype=np.float32)
    line = node["direction"]
    line.set_object(mg.LineSegments(mg.PointsGeometry(seg.T),
                                    mg.LineBasicMaterial(color=style.direction_color)))
    line.set_transform(mtf.rotation_matrix(float(theta[0]), [0.0, 0.0, 1.0]))
    _track(anim, canvas, line.path.lower(), "quaternion", "quaternion", t_keys,
           [_quat_z(float(a)) for a in theta])


def draw_plan(canvas: Canvas, geom: ScenarioGeometry, frames: PlanFrames, style: Style,
              view: SceneView, *, times: np.ndarray | None = None, max_drawn: int = 400,
              loads: dict[int, StepLoads] | None = None,
              panels: tuple[StatePanel, ...] = ()) -> ma.Animation:
    """Contact markers, cones, load arrows, state markers and the
    :class:`meshcat.animation.Animation` of a plan.

    The object and gripper nodes must exist (``draw_object``, ``draw_gripper``); their static
    transforms should be the plan's first state. State ``i`` is shown at ``times[i]`` (s;
    default :func:`plan_times`). The cones (nominal and robust, from ``loads``: step ->
    :class:`StepLoads`, else the plan's stored cone), the step direction and the arrows of the
    contact forces and gravity are a few nodes whose rotations and scales are keyed at the steps
    of :func:`drawn_steps` (``max_drawn``): at those steps they show that step exactly, between
    them the viewer interpolates. In every state-space panel a marker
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
    keys = drawn_steps(n, max_drawn)
    t_keys = np.append(t[keys], t[-1])
    radius = style.cone_radius or 0.35 * float(np.max(np.ptp(geom.vertices_obj, axis=0)))
    _draw_plan_nodes(canvas, anim, frames, style, radius, keys, t_keys, loads or {})
    if loads:
        _draw_loads(canvas, anim, geom, style, view, keys, t_keys, loads)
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


def force_scale(loads: dict[int, StepLoads], geom: ScenarioGeometry) -> float:
    """Arrow length per newton (m/N): the largest drawn force is 40 % of the object's size."""
    fmax = max([float(np.max(np.linalg.norm(ld.contact_forces, axis=1), initial=0.0))
                for ld in loads.values()] +
               [float(np.linalg.norm(ld.gravity)) for ld in loads.values()] + [1e-9])
    return 0.4 * float(np.max(np.ptp(geom.vertices_obj, axis=0))) / fmax


def _arrow_parts(width: float, z: float) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Unit shaft (x in [0, 1], ``width`` wide) and a head (``4 width`` long, ``3 width``
    wide, base at x = 0) along +x, for arrows scaled at run time."""
    shaft = np.array([[0.0, -0.5 * width, z], [1.0, -0.5 * width, z], [1.0, 0.5 * width, z],
                      [0.0, 0.5 * width, z]])
    head = np.array([[0.0, -1.5 * width, z], [4.0 * width, 0.0, z], [0.0, 1.5 * width, z]])
    return ((shaft, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)),
            (head, np.array([[0, 1, 2]], dtype=np.uint32)))


def _draw_loads(canvas: Canvas, anim: ma.Animation, geom: ScenarioGeometry, style: Style,
                view: SceneView, keys: np.ndarray, t_keys: np.ndarray,
                loads: dict[int, StepLoads]) -> None:
    """Arrows of the environment's contact forces (``loads/force<k>``, at the contacts,
    pointing the way they push the object) and of gravity (``loads/gravity``, at the CoM),
    :func:`force_scale` m per N; keyed like the cones."""
    k_scale = force_scale(loads, geom)
    width = 0.006 * view.height_m
    head_len = 4.0 * width
    z = style.z_front + 2e-4
    steps = np.append(keys, keys[-1])
    lds = [loads.get(int(i)) for i in steps]
    n_slots = max((len(ld.contact_forces) for ld in lds if ld is not None), default=0)
    (shaft, shaft_f), (head, head_f) = _arrow_parts(width, z)
    force_mat = mg.MeshBasicMaterial(color=style.force_color)
    for slot in range(n_slots):
        node = canvas.root["loads"][f"force{slot}"]
        node["shaft"].set_object(mg.TriangularMeshGeometry(shaft, shaft_f), force_mat)
        node["head"].set_object(mg.TriangularMeshGeometry(head, head_f), force_mat)
        have = np.array([ld is not None and slot < len(ld.contact_forces) for ld in lds])
        pos, quat, sh_scale, hd_pos, hd_scale = [], [], [], [], []
        last = next(i for i, h in enumerate(have) if h)
        for i in range(len(lds)):
            j = i if have[i] else last
            last = j
            p, f = lds[j].contact_points[slot], lds[j].contact_forces[slot]
            length = k_scale * float(np.linalg.norm(f))
            h = min(head_len, 0.5 * length)
            pos.append([float(p[0]), float(p[1]), 0.0])
            quat.append(_quat_z(math.atan2(float(f[1]), float(f[0]))))
            sh_scale.append([max(length - h, 1e-9), 1.0, 1.0])
            hd_pos.append([length - h, 0.0, 0.0])
            hd_scale.append([max(h / head_len, 1e-9)] * 2 + [1.0])
        path = node.path.lower()
        node.set_transform(mtf.translation_matrix(pos[0]) @ mtf.quaternion_matrix(
            [quat[0][3], *quat[0][:3]]))
        _track(anim, canvas, path, "position", "vector3", t_keys, pos)
        _track(anim, canvas, path, "quaternion", "quaternion", t_keys, quat)
        _track(anim, canvas, f"{path}/shaft", "scale", "vector3", t_keys, sh_scale)
        _track(anim, canvas, f"{path}/head", "position", "vector3", t_keys, hd_pos)
        _track(anim, canvas, f"{path}/head", "scale", "vector3", t_keys, hd_scale)
        node["shaft"].set_transform(np.diag([*sh_scale[0], 1.0]))
        hm = np.diag([*hd_scale[0], 1.0])
        hm[:3, 3] = hd_pos[0]
        node["head"].set_transform(hm)
        _set_visibility(anim, node, have[:-1], t_keys, canvas)
    with_g = [ld for ld in lds if ld is not None]
    if with_g:
        node = canvas.root["loads"]["gravity"]
        pts, faces = arrow_mesh(np.zeros(2), k_scale * with_g[0].gravity, width, z)
        node.set_object(mg.TriangularMeshGeometry(pts, faces),
                        mg.MeshBasicMaterial(color=style.gravity_color))
        com = [ld.com if ld is not None else with_g[0].com for ld in lds]
        node.set_transform(mtf.translation_matrix([float(com[0][0]), float(com[0][1]), 0.0]))
        _track(anim, canvas, node.path.lower(), "position", "vector3", t_keys,
               [[float(c[0]), float(c[1]), 0.0] for c in com])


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
