"""One call from plain values (scenario dict, plan dict, tree) to a :class:`viz.scene.Scene`."""

from __future__ import annotations

import math
from typing import Any

import meshcat.geometry as mg
import numpy as np

from contact_modes import ContactModesError, Scenario
from rrt_inhand.errors import PlanFormatError, ScenarioError
from rrt_inhand.formats.scenario import mode_from_dict, scenario_from_dict
from rrt_inhand.formats.trajectory import Trajectory
from rrt_inhand.formats.tree import SearchTree, tree_from_dict

from .loads import StepLoads, step_loads
from .plan import PlanFrames, draw_plan, drawn_steps, force_scale, placed_plan_frames
from .plan import plan_times as _plan_times
from .scene import (
    Canvas,
    ScenarioGeometry,
    Scene,
    Style,
    draw_environment,
    draw_gripper,
    draw_object,
    fit_view,
    ribbon_mesh,
    rot2,
    setup_viewer,
)
from .tree import (
    draw_panel_axes,
    draw_panel_markers,
    draw_tree,
    faint,
    mode_colors,
    state_panels,
)


def plan_loads(scenario: Any, frames: PlanFrames, steps: np.ndarray) -> dict[int, StepLoads]:
    """:func:`viz.loads.step_loads` at the given steps of a plan (the planning cone is taken as
    the robust one when the plan says ``robust``). Steps whose mode the mechanics cannot handle
    are left out."""
    scn = scenario if isinstance(scenario, Scenario) else scenario_from_dict(scenario)
    surfaces = {s.name for s in scn.surfaces}
    corners = {c.name for c in scn.corners}
    modes = []
    for si, m in enumerate(frames.modes):
        try:
            modes.append(mode_from_dict(m, f"segments.{si}.mode", scn.object, surfaces, corners))
        except ScenarioError as exc:
            raise PlanFormatError(str(exc)) from None
    p_obj = frames.object_origin_world()
    out: dict[int, StepLoads] = {}
    for i in steps:
        i = int(i)
        d = frames.deltas[i]
        try:
            out[i] = step_loads(scn, modes[int(frames.segment[i])], float(frames.angles[i]),
                                frames.grasps[i], p_obj[i], math.atan2(d[1], d[0]),
                                frames.cones[i], frames.robust)
        except (ContactModesError, ValueError):
            continue
    return out


def _world_box(geom: ScenarioGeometry, frames: PlanFrames | None, tree: SearchTree | None,
               angle0: float, p_obj0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pts = [geom.polygon_world(angle0, p_obj0)]
    if frames is not None:
        p_all = frames.object_origin_world()
        idx = np.unique(np.linspace(0, frames.n_steps, min(frames.n_steps + 1, 200)).astype(int))
        pts += [geom.polygon_world(float(frames.angles[i]), p_all[i]) for i in idx]
    pts += [p[None] for _, p, _ in geom.surfaces] + [p[None] for _, p in geom.corners]
    if tree is not None and len(tree.world_points()):
        pts.append(tree.world_points())
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.08 * float(np.max(hi - lo))
    return lo - pad, hi + pad


def _normalise_inputs(scenario: Any, plan: Any, tree: Any):
    """(scenario, plan dict or None, SearchTree or None) from the accepted kinds of value."""
    if plan is not None and not isinstance(plan, dict) and hasattr(plan, "to_dict"):
        plan = plan.to_dict()  # rrt_inhand.formats.plan.Plan
    if tree is not None and not isinstance(tree, (dict, SearchTree)) and hasattr(tree, "to_dict"):
        tree = tree.to_dict()
    if scenario is None:
        if plan is None or not isinstance(plan, dict) or "scenario" not in plan:
            raise PlanFormatError("scenario: missing (give a scenario or a plan with one)")
        scenario = plan["scenario"]
    if isinstance(tree, dict):
        tree = tree_from_dict(tree)
    return scenario, plan, tree


def _first_pose(geom: ScenarioGeometry, plan: dict | None):
    """(frames or None, object angle, object origin, gripper position) of the first drawing."""
    if plan is None:
        angle0, p_obj0 = geom.start_pose()
        return None, angle0, p_obj0, p_obj0 + rot2(angle0) @ geom.grasp_obj
    frames = placed_plan_frames(geom, plan)
    return (frames, float(frames.angles[0]), frames.object_origin_world()[0],
            frames.gripper_world[0])


def _layout(geom, tree, states, world_lo, world_hi, style: Style, with_panels: bool):
    """The state-space panels (or ``()``) and the view that shows them with the world."""
    panels = ()
    view_lo, view_hi = world_lo.copy(), world_hi.copy()
    if with_panels:
        panels = state_panels(tree, world_lo, world_hi, states, geom.goal_angle)
        top, bottom = panels
        h = max(float(world_hi[1] - world_lo[1]), 0.5 * float(world_hi[0] - world_lo[0]))
        view_hi[0] = top.x1 + 0.03 * h
        view_hi[1] = max(view_hi[1], top.y1 + 0.03 * h)
        view_lo[1] = min(view_lo[1], bottom.y0 - 0.16 * h)
    return panels, fit_view(view_lo, view_hi, style)


def _draw_tree_and_space(canvas: Canvas, geom: ScenarioGeometry, tree: SearchTree | None,
                         frames: PlanFrames | None, states, panels, style: Style,
                         view) -> list[tuple[str, int]]:
    """The tree (world and panels), the plan's world path, the panels' axes and markers; the
    legend rows they need."""
    legend: list[tuple[str, int]] = []
    if tree is not None:
        colors = draw_tree(canvas, tree, style, view.height_m, panels, solution_states=states)
        legend += [(f"tree: {m}", faint(c)) for m, c in colors.items()]
        if panels and len(tree.vertices):
            legend.append(("tree vertices", style.vertex_color))
    elif panels:
        draw_tree(canvas, SearchTree(np.zeros((0, 3)), np.zeros((0, 2), dtype=int), (), ()),
                  style, view.height_m, panels, solution_states=states)
    if frames is not None and (tree is None or not tree.solution):
        # the plan's gripper (grasp centre) path in the world, as the tree's solution would be
        pts, faces = ribbon_mesh(frames.gripper_world, style.solution_width * view.height_m,
                                 style.z_tree + 6e-4)
        if len(faces):
            canvas.root["markers"]["path"].set_object(
                mg.TriangularMeshGeometry(pts, faces),
                mg.MeshBasicMaterial(color=style.solution_color))
    if (tree is not None and tree.solution) or frames is not None:
        legend.append(("plan" if frames is not None else "solution", style.solution_color))
    if panels:
        draw_panel_axes(canvas, panels, style)
        start_state = states[0] if states is not None else (
            tree.vertices[0] if tree is not None and len(tree.vertices) else None)
        draw_panel_markers(canvas, panels, style, start_state, geom.goal_angle, geom.goal_grasp)
        legend += [("start", style.start_color), ("goal angle", style.goal_color)]
    return legend


def _plan_legend(frames: PlanFrames, step_loads_: dict[int, StepLoads], geom, style: Style,
                 panels) -> list[tuple[str, int]]:
    legend: list[tuple[str, int]] = []
    if panels:
        legend.append(("current state", style.marker_color))
    lds = step_loads_.values()
    if any(ld.nominal is not None for ld in lds) or not frames.robust:
        legend.append(("nominal cone" if frames.robust or step_loads_ else
                       "nominal cone (planning)", style.nominal_cone_color))
    if frames.robust or any(ld.robust is not None for ld in lds):
        legend.append(("robust cone" if frames.robust else "robust cone (vertex rule)",
                       style.cone_color))
    legend.append(("gripper direction", style.direction_color))
    if step_loads_:
        k = force_scale(step_loads_, geom)
        legend += [(f"contact force ({1e3 * k:.1f} mm/N)", style.force_color),
                   ("gravity", style.gravity_color)]
    return legend


def build_scene(scenario: Any = None, plan: Any = None, tree: Any = None, *,
                style: Style | None = None, play: bool = False, state_space: bool = True,
                title: str | None = None, trajectory: Trajectory | None = None,
                max_drawn: int = 400, loads: bool = True) -> Scene:
    """Draw a scenario, optionally a plan (as an animation) and a search tree.

    ``scenario`` is the TOML-shaped dict (default: the plan's ``scenario``); ``plan`` the plan
    JSON dict (or a value with ``to_dict()`` giving it, e.g. ``rrt_inhand.formats.plan.Plan``);
    ``tree`` a :class:`SearchTree`, its JSON dict (:func:`rrt_inhand.formats.tree.tree_from_dict`)
    or a value with ``to_dict()`` giving that dict. The object and pads are drawn at the plan's
    first state (or the scenario's display start pose). The animation runs on the executor's
    clock (:func:`viz.plan.plan_times`; ``trajectory`` overrides it); ``play`` starts it when
    the page opens. ``state_space`` adds the state-space panels (angle against grasp x and
    grasp y, with ticks in deg and mm) beside the world drawing when there is a plan or a tree:
    the tree faint in its mode colours, the plan bold, start and goal, and a marker that follows
    the animation. ``loads`` draws, at the current step, the nominal and robust cones and the
    predicted contact forces and gravity (:mod:`viz.loads`), keyed at ``max_drawn`` steps.
    """
    style = style or Style()
    scenario, plan, tree = _normalise_inputs(scenario, plan, tree)
    geom = ScenarioGeometry.from_dict(scenario)
    frames, angle0, p_obj0, grip0 = _first_pose(geom, plan)
    world_lo, world_hi = _world_box(geom, frames, tree, angle0, p_obj0)
    states = None if frames is None else np.column_stack([frames.angles, frames.grasps])
    panels, view = _layout(geom, tree, states, world_lo, world_hi, style,
                           state_space and (tree is not None or frames is not None))

    canvas = Canvas()
    setup_viewer(canvas, view, style)
    centroid = geom.polygon_world(angle0, p_obj0).mean(axis=0)
    draw_environment(canvas, geom, world_lo, world_hi, style, view, towards=centroid)
    draw_object(canvas, geom, angle0, p_obj0, style)
    draw_gripper(canvas, geom, grip0, style)
    legend = _draw_tree_and_space(canvas, geom, tree, frames, states, panels, style, view)
    info: dict[str, Any] = {"world_box": (world_lo.tolist(), world_hi.tolist()),
                            "panels": panels, "start_pose": (angle0, p_obj0.tolist())}
    if frames is not None:
        times = _plan_times(frames, trajectory)
        step_loads_ = (plan_loads(scenario, frames, drawn_steps(frames.n_steps, max_drawn))
                       if loads else {})
        anim = draw_plan(canvas, geom, frames, style, view, times=times, max_drawn=max_drawn,
                         loads=step_loads_, panels=panels)
        canvas.vis.set_animation(anim, play=play, repetitions=1)
        info.update(n_steps=frames.n_steps, duration_s=float(times[-1]), times=times,
                    angles=frames.angles, loads=step_loads_)
        legend += _plan_legend(frames, step_loads_, geom, style, panels)
    name = title or geom.name or "rrt-inhand"
    return Scene(commands=canvas.commands, view=view, legend=tuple(legend), title=name,
                 background_color=style.background_color, info=info)


__all__ = ["build_scene", "mode_colors", "plan_loads"]
