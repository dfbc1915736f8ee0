"""One call from plain values (scenario dict, plan dict, tree) to a :class:`viz.scene.Scene`."""

from __future__ import annotations

from typing import Any

import numpy as np

from rrt_inhand.errors import PlanFormatError
from rrt_inhand.formats.tree import SearchTree, tree_from_dict

from .plan import PlanFrames, draw_plan, plan_frames, plan_start_gripper
from .scene import (
    Canvas,
    ScenarioGeometry,
    Scene,
    Style,
    draw_environment,
    draw_gripper,
    draw_object,
    fit_view,
    rot2,
    setup_viewer,
)
from .tree import draw_tree, state_panels


def build_scene(scenario: Any = None, plan: Any = None, tree: Any = None, *,
                style: Style | None = None,
                play: bool = False, seconds_per_step: float = 0.1, state_space: bool = True,
                title: str | None = None) -> Scene:
    """Draw a scenario, optionally a plan (as an animation) and a search tree.

    ``scenario`` is the TOML-shaped dict (default: the plan's ``scenario``); ``plan`` the plan
    JSON dict (or a value with ``to_dict()`` giving it, e.g. ``rrt_inhand.formats.plan.Plan``);
    ``tree`` a :class:`SearchTree`, its JSON dict (:func:`rrt_inhand.formats.tree.tree_from_dict`) or a
    value with ``to_dict()`` giving that dict. The object and pads are drawn
    at the plan's first state (or the scenario's display start pose). ``play`` starts the
    animation when the page opens (otherwise it waits at its first frame; the viewer's
    "Open Controls" panel has play/pause and a time slider). ``state_space`` adds the tree's
    state-space panels beside the world drawing.
    """
    style = style or Style()
    if plan is not None and not isinstance(plan, dict) and hasattr(plan, "to_dict"):
        plan = plan.to_dict()  # rrt_inhand.formats.plan.Plan
    if tree is not None and not isinstance(tree, (dict, SearchTree)) and hasattr(tree, "to_dict"):
        tree = tree.to_dict()
    if scenario is None:
        if plan is None or not isinstance(plan, dict) or "scenario" not in plan:
            raise PlanFormatError("scenario: missing (give a scenario or a plan with one)")
        scenario = plan["scenario"]
    geom = ScenarioGeometry.from_dict(scenario)
    if isinstance(tree, dict):
        tree = tree_from_dict(tree)

    frames: PlanFrames | None = None
    if plan is not None:
        start = plan.get("start") if isinstance(plan, dict) else None
        needs_start = not (isinstance(start, dict) and "gripper_world" in start)
        frames = plan_frames(plan, plan_start_gripper(geom, plan) if needs_start else None)
        angle0 = float(frames.angles[0])
        p_obj0 = frames.object_origin_world()[0]
        grip0 = frames.gripper_world[0]
    else:
        angle0, p_obj0 = geom.start_pose()
        grip0 = p_obj0 + rot2(angle0) @ geom.grasp_obj

    # world extent: the object at every drawn pose, the environment's points, the tree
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
    world_lo, world_hi = lo - pad, hi + pad

    panels = ()
    view_lo, view_hi = world_lo.copy(), world_hi.copy()
    if tree is not None and state_space:
        panels = state_panels(tree, world_lo, world_hi)
        view_hi[0] = max(p.x1 for p in panels)
        top, bottom = max(p.y1 for p in panels), min(p.y0 for p in panels)
        h = top - bottom
        if style.labels:  # room for the labels above and below the panels
            top, bottom = top + 0.06 * h, bottom - 0.08 * h
        view_hi[1], view_lo[1] = max(view_hi[1], top), min(view_lo[1], bottom)
    view = fit_view(view_lo, view_hi, style)

    canvas = Canvas()
    setup_viewer(canvas, view, style)
    centroid = geom.polygon_world(angle0, p_obj0).mean(axis=0)
    draw_environment(canvas, geom, world_lo, world_hi, style, view, towards=centroid)
    draw_object(canvas, geom, angle0, p_obj0, style)
    draw_gripper(canvas, geom, grip0, style)
    legend: list[tuple[str, int]] = []
    if tree is not None:
        colors = draw_tree(canvas, tree, style, view.height_m, panels)
        legend += [(str(m), c) for m, c in colors.items()]
        if tree.solution:
            legend.append(("solution", style.solution_color))
    info: dict[str, Any] = {"world_box": (world_lo.tolist(), world_hi.tolist()),
                            "panels": panels, "start_pose": (angle0, p_obj0.tolist())}
    if frames is not None:
        anim = draw_plan(canvas, geom, frames, style, view, seconds_per_step=seconds_per_step)
        canvas.vis.set_animation(anim, play=play, repetitions=1)
        info["n_steps"] = frames.n_steps
        info["duration_s"] = frames.n_steps * seconds_per_step
    name = title or geom.name or "rrt-inhand"
    return Scene(commands=canvas.commands, view=view, legend=tuple(legend), title=name,
                 background_color=style.background_color, info=info)
