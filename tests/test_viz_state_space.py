"""The plan page a person reads: one clock, state-space axes and markers, cones and loads."""

from __future__ import annotations

import csv
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import umsgpack

from rrt_inhand.execution import trajectory_from_plan
from rrt_inhand.formats.trajectory import DEFAULT_MAX_ACCEL, DEFAULT_MAX_SPEED, DEFAULT_RATE_HZ
from viz.build import build_scene
from viz.html import BAR_PX, SIDE_PX, write_static_html
from viz.scene import Style
from viz.tree import nice_ticks

CHROMIUM = "/usr/bin/chromium"
needs_chromium = pytest.mark.skipif(not os.path.exists(CHROMIUM),
                                    reason="headless Chromium not installed (/usr/bin/chromium)")
ROOT = "/meshcat/rrt_inhand"


@pytest.fixture(scope="module")
def s2_plan(s2):
    from rrt_inhand import GreedyPlanner, PlanningProblem

    return GreedyPlanner().solve(PlanningProblem(s2))


@pytest.fixture(scope="module")
def s2_scene(s2_plan):
    return build_scene(plan=s2_plan)


def _cross(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _objects(scene) -> dict[str, dict]:
    out = {}
    for t, p, data in scene.commands:
        if t == "set_object":
            out[p] = umsgpack.unpackb(data)["object"]
    return out


def _label_text(obj: dict) -> str:
    return obj["textures"][0]["text"]


def test_animation_csv_and_executor_share_one_clock(s2_plan, s2_scene, tmp_path):
    # the executor's defaults live in one place: 250 Hz, 10 mm/s, 0.1 m/s^2
    assert (DEFAULT_RATE_HZ, DEFAULT_MAX_SPEED, DEFAULT_MAX_ACCEL) == (250.0, 0.01, 0.1)
    traj = trajectory_from_plan(s2_plan.to_dict())
    rows = s2_plan.waypoint_rows()
    anim = next(umsgpack.unpackb(d) for t, _, d in s2_scene.commands if t == "set_animation")
    ends = {a["path"]: max(k["time"] for tr in a["clip"]["tracks"] for k in tr["keys"])
            / a["clip"]["fps"] for a in anim["animations"]}
    # every clip (object, gripper, markers, wedges, arrows) ends when the executor does
    assert len(ends) > 10
    assert all(v == pytest.approx(traj.duration, abs=1e-12) for v in ends.values()), ends
    assert rows[-1]["time_s"] == traj.duration == s2_scene.info["duration_s"]
    assert [r["time_s"] for r in rows] == pytest.approx(list(traj.waypoint_times), abs=1e-12)
    p = tmp_path / "w.csv"
    s2_plan.save_csv(p)
    with p.open() as f:
        last = list(csv.DictReader(f))[-1]
    assert float(last["time_s"]) == pytest.approx(traj.duration, abs=1e-8)
    # the straight-line law: a 45-step plan at 10 mm/s lasts its path length / 10 mm/s plus
    # the ramps, never less than that length at top speed
    length = float(np.sum(np.linalg.norm(np.diff(traj.waypoints, axis=0), axis=1)))
    assert traj.duration >= length / DEFAULT_MAX_SPEED


def test_nice_ticks_are_round_and_inside():
    assert nice_ticks(37.8, 87.3, 6).tolist() == [40.0, 50.0, 60.0, 70.0, 80.0]
    assert nice_ticks(50.7, 55.2, 4).tolist() == [52.0, 54.0]
    t = nice_ticks(-0.013, 0.021, 4)
    assert np.all((t >= -0.013) & (t <= 0.021)) and np.allclose(np.diff(t), 0.01)


def test_scene_tree_holds_axes_markers_cones_and_arrows(s2_plan, s2_scene):
    objs = _objects(s2_scene)
    texts = {p.rsplit("/", 1)[1]: _label_text(o) for p, o in objs.items()
             if "/state_space/gx/" in p and ("tick" in p or "title" in p)}
    angles = [v for k, v in texts.items() if k.startswith("tick_a")]
    # S2 runs 40 -> 85 deg (MECHANICS 9): ticks every 10 deg inside the padded range
    assert angles == ["40", "50", "60", "70", "80"]
    assert texts["title_g"] == "grasp x (mm)"
    grasp_ticks = [float(v) for k, v in texts.items() if k.startswith("tick_g")]
    gx_mm = 1e3 * np.array([s.grasp[0] for s in s2_plan.steps])
    assert grasp_ticks and min(grasp_ticks) <= gx_mm.max() and max(grasp_ticks) >= gx_mm.min()
    bottom = {p.rsplit("/", 1)[1]: o for p, o in objs.items() if "/state_space/gy/" in p}
    assert _label_text(bottom["title_a"]) == "object angle (deg)"
    assert _label_text(bottom["title_g"]) == "grasp y (mm)"
    for comp in ("gx", "gy"):
        for part in ("start", "goal/line", "marker", "solution", "frame"):
            assert f"{ROOT}/tree/state_space/{comp}/{part}" in objs, (comp, part)
    assert {f"{ROOT}/markers/start", f"{ROOT}/markers/goal"} <= set(objs)
    # the cones, the direction, the contact forces (two sliding contacts) and gravity
    for part in ("gripper/cone/nominal/part0", "gripper/cone/robust/part5",
                 "gripper/cone/direction", "loads/force0/shaft", "loads/force0/head",
                 "loads/force1/shaft", "loads/gravity"):
        assert f"{ROOT}/{part}" in objs, part
    n = len(s2_plan.steps)
    # the robust wedge is the plan's cone; the nominal one contains it (paper Sec. IV)
    ld = s2_scene.info["loads"][n // 2]
    lo, hi = s2_plan.steps[n // 2].cone
    assert (ld.robust.lo, ld.robust.hi) == (lo, hi)
    assert ld.nominal.lo <= lo + 1e-9 and hi <= ld.nominal.hi + 1e-9
    legend = dict(s2_scene.legend)
    assert {"nominal cone", "robust cone", "start", "goal angle", "current state",
            "gravity"} <= set(legend)


def test_marker_track_follows_the_plan_states(s2_plan, s2_scene):
    anim = next(umsgpack.unpackb(d) for t, _, d in s2_scene.commands if t == "set_animation")
    clip = next(a["clip"] for a in anim["animations"]
                if a["path"] == f"{ROOT}/tree/state_space/gx/marker")
    keys = clip["tracks"][0]["keys"]
    top = s2_scene.info["panels"][0]
    states = np.array([[s.angle, *s.grasp] for s in s2_plan.steps]
                      + [[s2_plan.final.angle, *s2_plan.final.grasp]])
    assert [k["time"] for k in keys] == pytest.approx(list(s2_scene.info["times"]))
    assert np.allclose([k["value"][:2] for k in keys], top.map(states), atol=1e-12)


def test_predicted_loads_balance_and_give_the_step_direction(s2_plan, s2_scene):
    """Independent check of MECHANICS 3-5 at every drawn step: the contact forces plus gravity
    are the load W (force and moment about the grasp centre), W lies on the limit surface,
    each sliding contact's force lies on its friction cone edge against its motion, and the
    gripper direction d(W) = (W_m / (tau_3 e_w)) e_xy - W_xy / tau_1 has the step's angle."""
    scn = s2_plan.scenario
    F = scn.grasp.fingers * scn.grasp.friction * scn.grasp.force
    tau = np.array([F * F, F * F, (0.6 * scn.grasp.patch_radius * F) ** 2])
    loads = s2_scene.info["loads"]
    steps = s2_plan.steps
    assert len(loads) == len(steps)
    for k, ld in loads.items():
        st = steps[k]
        c, s = math.cos(st.angle), math.sin(st.angle)
        g_world = np.array(st.gripper_world)
        total = ld.contact_forces.sum(axis=0) + ld.gravity
        moment = sum(_cross(p - g_world, f)
                     for p, f in zip(ld.contact_points, ld.contact_forces, strict=True))
        moment += _cross(ld.com - g_world, ld.gravity)
        assert np.allclose(total, ld.W[:2], atol=1e-9) and moment == pytest.approx(ld.W[2])
        assert float(np.sum(ld.W ** 2 / tau)) == pytest.approx(1.0, abs=1e-9)
        assert ld.gravity == pytest.approx([0.0, -scn.object.mass * 9.81])
        assert ld.com == pytest.approx(g_world + np.array([[c, -s], [s, c]]) @ (
            np.array(scn.object.com) - np.array(st.grasp)))
        for (fx, fy), contact in zip(ld.contact_forces, s2_plan.segments[0].mode.contacts,
                                     strict=True):
            surf = scn.surface(contact.surface)
            n = np.array(surf.normal)
            t = np.array([n[1], -n[0]])
            fn, ft = fx * n[0] + fy * n[1], fx * t[0] + fy * t[1]
            assert fn > 0 and ft == pytest.approx(-contact.slide * surf.friction * fn)
        # EMS of the two sliding contacts (MECHANICS 4): e with e_w = +1 (ccw)
        p1, p2 = ld.contact_points
        n1 = np.array(scn.surface("floor").normal)
        n2 = np.array(scn.surface("wall").normal)
        r1, r2 = p1 - g_world, p2 - g_world
        A = np.array([n1, n2])
        b = -np.array([n1 @ [-r1[1], r1[0]], n2 @ [-r2[1], r2[0]]])
        e_xy = np.linalg.solve(A, b)
        d = (ld.W[2] / tau[2]) * e_xy - ld.W[:2] / tau[0]
        assert math.atan2(d[1], d[0]) == pytest.approx(st.theta, abs=1e-7)


# ---------------------------------------------------------------------------------------------
# headless Chromium


def _shot(page: Path, out: Path, budget_ms: int, extra_js: str = "") -> np.ndarray:
    from PIL import Image

    if extra_js:
        text = page.read_text(encoding="utf-8").replace("</body>",
                                                        f"<script>{extra_js}</script></body>")
        page = page.with_name(page.stem + "-js.html")
        page.write_text(text, encoding="utf-8")
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-gpu",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={out.parent / ('profile-' + out.stem)}",
           "--window-size=800,600", f"--virtual-time-budget={budget_ms}",
           f"--screenshot={out}", page.as_uri()]
    res = subprocess.run(cmd, capture_output=True, timeout=180, check=False)
    assert out.exists(), res.stderr.decode(errors="replace")[-2000:]
    return np.asarray(Image.open(out).convert("RGB")).astype(int)


def _pane(scene):
    w, h = 800 - SIDE_PX, 600 - BAR_PX
    return scene.view.for_aspect(w / h), w, h


@pytest.mark.chromium
@needs_chromium
def test_marker_moves_with_the_playing_animation(s2_plan, tmp_path):
    style = Style(marker_color=0x00FFFF)
    scene = build_scene(plan=s2_plan, style=style, play=True)
    page = write_static_html(scene, tmp_path / "play.html")
    view, w, h = _pane(scene)
    top = scene.info["panels"][0]
    box = view.project(np.array([[top.x0, top.y0, style.z_front], [top.x1, top.y1,
                                                                   style.z_front]]), w, h)
    (u0, v1), (u1, v0) = box
    states = np.array([[s.angle, *s.grasp] for s in s2_plan.steps]
                      + [[s2_plan.final.angle, *s2_plan.final.grasp]])
    path = view.project(np.column_stack([top.map(states), np.full(len(states), style.z_front)]),
                        w, h)
    centres = []
    for budget in (1000, 3000):
        img = _shot(page, tmp_path / f"t{budget}.png", budget)[:h, :w]
        m = np.all(np.abs(img - [0, 255, 255]) <= 40, axis=2)
        ys, xs = np.nonzero(m)
        inside = (xs >= u0 - 6) & (xs <= u1 + 6) & (ys >= v0 - 6) & (ys <= v1 + 6)
        assert inside.sum() > 10  # the marker of the top panel (the bottom one has its own)
        c = np.array([xs[inside].mean(), ys[inside].mean()])
        # on the plan's path through the panel
        assert np.min(np.hypot(*(path - c).T)) < 4.0
        centres.append(c)
    # S2 turns 40 -> 85 deg: later on the clock, further right on the angle axis
    assert centres[1][0] > centres[0][0] + 8


@pytest.mark.chromium
@needs_chromium
def test_opened_controls_do_not_cover_the_drawing(s2_plan, tmp_path):
    scene = build_scene(plan=s2_plan)
    page = write_static_html(scene, tmp_path / "page.html", at_time=1.0)
    _, w, h = _pane(scene)
    closed = _shot(page, tmp_path / "closed.png", 3000)
    opened = _shot(page, tmp_path / "opened.png", 3000,
                   "viewer.gui.open(); viewer.gui.__folders.Scene.open();")
    side = np.abs(opened[:, w + 1:] - closed[:, w + 1:]).sum(axis=2) > 30
    assert side.mean() > 0.05  # the panel did open, in the right column
    assert np.array_equal(opened[:h, :w], closed[:h, :w])  # the drawing did not change


def test_page_reads_out_the_forces_of_the_arrows(s2_scene, tmp_path):
    import json
    import re

    from viz.html import static_html

    page = static_html(s2_scene)
    m = re.search(r"^var RRT_DATA = (.*);$", page, flags=re.M)
    assert m, "force read-out data missing"
    data = json.loads(m.group(1))
    steps, forces, gravity = data["load_steps"], data["forces"], data["gravity"]
    loads = s2_scene.info["loads"]
    assert steps == sorted(loads)
    for k, f in zip(steps, forces, strict=True):
        assert f == pytest.approx(np.linalg.norm(loads[k].contact_forces, axis=1), rel=1e-5)
    assert gravity == pytest.approx(0.085 * 9.81, rel=1e-5)  # S2's 0.085 kg (MECHANICS 9)
