"""The live viewer (``rrt-inhand view PLAN``): the project's page on meshcat's own server.

Issue 15 "Controls never cover content" on the live path: with the Controls panel open, its
box (DOM geometry) and its pixels stay out of the state-space panels' screen region; the live
page draws what the static export draws (the same pixels at the same time: marker, axis
labels, start/goal, cones, arrows) and its marker moves with the clock.
"""

from __future__ import annotations

import base64
import html
import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
import umsgpack

from viz.build import build_scene
from viz.html import BAR_PX, PAGE_NODE, SIDE_PX, page_data, write_static_html
from viz.scene import Style
from viz.viewer import MeshcatViewer

CHROMIUM = "/usr/bin/chromium"
needs_chromium = pytest.mark.skipif(not os.path.exists(CHROMIUM),
                                    reason="headless Chromium not installed (/usr/bin/chromium)")
ROOT = "/meshcat/rrt_inhand"
STYLE = Style(marker_color=0x00FFFF)  # a marker colour found nowhere else on the page
SIZE = (800, 600)


@pytest.fixture(scope="module")
def s2_plan(s2):
    from rrt_inhand import GreedyPlanner, PlanningProblem

    return GreedyPlanner().solve(PlanningProblem(s2))


@pytest.fixture(scope="module")
def scene(s2_plan):
    return build_scene(plan=s2_plan, style=STYLE)


@pytest.fixture(scope="module")
def live(scene):
    """A running viewer showing the S2 scene (stopped, and its server waited for, at the end)."""
    with MeshcatViewer(timeout=60.0) as v:
        v.show(scene)
        yield v


def _chromium(url: str, out: Path, *, dump: bool) -> str | np.ndarray:
    """Headless Chromium on ``url`` in an 800 x 600 window: the DOM after the virtual-time
    budget (``dump``) or the screenshot's pixels.

    A DOM dump waits for the page's own ready marker: virtual time does not wait for the
    websocket, so on a loaded host the budget can run out before meshcat's server has sent the
    scene (seen once in a full run beside two busy processes). Then it is asked again with a
    doubled budget, at most three times."""
    from PIL import Image

    for attempt, budget in enumerate((4000, 8000, 16000)):
        cmd = [CHROMIUM, "--headless", "--no-sandbox", "--enable-unsafe-swiftshader",
               "--disable-gpu", "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync",
               f"--user-data-dir={out.parent / ('profile-' + out.stem + str(attempt))}",
               f"--window-size={SIZE[0]},{SIZE[1]}", f"--virtual-time-budget={budget}"]
        cmd += ["--dump-dom"] if dump else [f"--screenshot={out}"]
        res = subprocess.run(cmd + [url], capture_output=True, timeout=180, check=False)
        if not dump:
            break
        dom = res.stdout.decode("utf-8", "replace")
        if re.search(r'data-rrt-ready-ms="\d+"', dom):
            break
    if dump:
        return dom
    assert out.exists(), res.stderr.decode(errors="replace")[-2000:]
    img = np.asarray(Image.open(out).convert("RGB")).astype(int)
    assert img.shape == (SIZE[1], SIZE[0], 3)
    return img


def _layout(dom: str) -> dict[str, list[int]]:
    """The page's own report, written when every command is applied and the frame drawn."""
    assert re.search(r'data-rrt-ready-ms="\d+"', dom), "the page never got its data command"
    m = re.search(r'data-rrt-layout="([^"]*)"', dom)
    assert m, "no layout report"
    return json.loads(html.unescape(m.group(1)))


def _state_space_world_boxes(scene) -> list[np.ndarray]:
    """World boxes (x0, y0, x1, y1; m) of the state-space panels with their tick numbers and
    axis titles: each panel's frame and the centres of its labels (from the scene's own
    set_transform commands), padded by the label height (0.095 x the panel's size,
    viz.tree.draw_panel_axes)."""
    boxes = []
    for p in scene.info["panels"]:
        comp = ("gx", "gy")[p.component]
        pts = [[p.x0, p.y0], [p.x1, p.y1]]
        for t, path, data in scene.commands:
            if t == "set_transform" and re.search(rf"/state_space/{comp}/(tick|title)_", path):
                m = umsgpack.unpackb(data)["matrix"]  # column-major 4x4
                pts.append([m[12], m[13]])
        pts = np.array(pts)
        pad = 0.095 * max(p.y1 - p.y0, 0.5 * (p.x1 - p.x0))
        boxes.append(np.array([*(pts.min(axis=0) - pad), *(pts.max(axis=0) + pad)]))
    return boxes


def _screen_boxes(scene, pane: tuple[int, int]) -> list[np.ndarray]:
    """Pixel boxes (u0, v0, u1, v1) of :func:`_state_space_world_boxes` in a drawing pane of
    ``pane`` (w, h) px, the camera refitted to it as the page does (SceneView.for_aspect)."""
    w, h = pane
    view = scene.view.for_aspect(w / h)
    out = []
    for b in _state_space_world_boxes(scene):
        corners = np.array([[b[0], b[1], z] for z in (STYLE.z_tree, STYLE.z_front)]
                           + [[b[2], b[3], z] for z in (STYLE.z_tree, STYLE.z_front)])
        uv = view.project(corners, w, h)
        out.append(np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()]))
    return out


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def test_server_holds_the_scene_and_then_the_page_data(live, scene):
    """What a browser that connects gets: every drawn node of the scene (axis labels,
    start/goal markers, cone wedges, arrows, the marker), then the page's data command."""
    blobs = re.findall(r'base64,([A-Za-z0-9+/=]+)"', live.scene_html())
    held = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
    held_objects = {c["path"] for c in held if c["type"] == "set_object"}
    assert held_objects == {p for t, p, _ in scene.commands if t == "set_object"}
    for part in ("tree/state_space/gx/tick_a0", "tree/state_space/gx/title_g",
                 "tree/state_space/gy/title_a", "tree/state_space/gx/start",
                 "tree/state_space/gx/goal/line", "tree/state_space/gx/marker",
                 "markers/start", "markers/goal", "gripper/cone/nominal/part0",
                 "gripper/cone/robust/part5", "loads/force0/shaft", "loads/gravity"):
        assert f"{ROOT}/{part}" in held_objects, part
    assert sum(c["type"] == "set_animation" for c in held) == 1
    assert held[-1]["path"] == PAGE_NODE and held[-1]["value"] == page_data(scene)
    assert held[-1]["value"]["times"][-1] == pytest.approx(scene.info["duration_s"], rel=1e-9)


@pytest.mark.chromium
@needs_chromium
def test_opened_controls_stay_off_the_state_space_panels(live, scene, tmp_path):
    url = live.web_url + "?t=1"
    # DOM geometry, as the page reports it once the scene is drawn
    closed = _layout(_chromium(url, tmp_path / "closed.dom", dump=True))
    opened = _layout(_chromium(url + "&controls=open", tmp_path / "opened.dom", dump=True))
    assert closed["controls"][3] - closed["controls"][1] < 40  # only the "Open Controls" bar
    assert opened["controls"][3] - opened["controls"][1] > 300  # opened: Scene, Animations ...
    pane = opened["pane"]
    assert pane[:2] == [0, 0] and pane[2] <= opened["side"][0] <= opened["controls"][0]
    boxes = _screen_boxes(scene, (pane[2], pane[3]))
    for b in boxes:
        assert b[0] >= 0 and b[1] >= 0 and b[2] <= pane[2] and b[3] <= pane[3], (b, pane)
        assert not _overlap(b, opened["controls"]), (b, opened["controls"])

    # pixels: opening the Controls changes the right column and not one pixel of the drawing
    w, h = SIZE[0] - SIDE_PX, SIZE[1] - BAR_PX
    shut = _chromium(url, tmp_path / "closed.png", dump=False)
    open_ = _chromium(url + "&controls=open", tmp_path / "opened.png", dump=False)
    assert np.array_equal(open_[:h, :w], shut[:h, :w])
    side = np.abs(open_[:, w + 1:] - shut[:, w + 1:]).sum(axis=2) > 30
    assert side.mean() > 0.3, side.mean()
    # dat.GUI's dark rows fill the column from the top, over 300 px tall, and only there
    dark = np.all(open_ < 40, axis=2)
    rows = dark[:, w + 1:].mean(axis=1)
    assert (rows[:300] > 0.5).mean() > 0.9
    # the state-space panels are drawn, in full view: the plan's bold path in each of them
    plan = np.all(np.abs(open_[:h, :w] - [0xE6, 0x00, 0x7E]) <= 40, axis=2)
    ys, xs = np.nonzero(plan)
    for u0, v0, u1, v1 in _screen_boxes(scene, (w, h)):
        assert u1 < w
        assert (((xs >= u0) & (xs <= u1) & (ys >= v0) & (ys <= v1)).sum()) > 100


@pytest.mark.chromium
@needs_chromium
def test_live_page_draws_the_static_page_and_its_marker_moves(live, scene, tmp_path):
    w, h = SIZE[0] - SIDE_PX, SIZE[1] - BAR_PX
    view = scene.view.for_aspect(w / h)
    top = scene.info["panels"][0]
    (u0, v1), (u1, v0) = view.project(np.array([[top.x0, top.y0, STYLE.z_front],
                                                [top.x1, top.y1, STYLE.z_front]]), w, h)
    # screen u of each plan state in the top panel (u depends on the angle only)
    ang = np.asarray(scene.info["angles"])
    xw = top.map(np.column_stack([ang, np.zeros((len(ang), 2))]))[:, 0]
    path = view.project(np.column_stack([xw, np.zeros(len(ang)), np.full(len(ang), STYLE.z_front)]),
                        w, h)[:, 0]
    centres = []
    for t in (1.0, 4.0):
        page = write_static_html(scene, tmp_path / f"static-{t:g}.html", at_time=t)
        static = _chromium(page.as_uri(), tmp_path / f"static-{t:g}.png", dump=False)
        img = _chromium(f"{live.web_url}?t={t:g}", tmp_path / f"live-{t:g}.png", dump=False)
        # the same picture: drawing, legend, Controls bar and the playback bar's read-out
        differ = np.abs(img - static).sum(axis=2) > 30
        assert differ.mean() < 1e-3, differ.mean()
        # the marker of the top panel, at the state of time t on the executor's clock
        m = np.all(np.abs(img[:h, :w] - [0, 255, 255]) <= 40, axis=2)
        ys, xs = np.nonzero(m)
        inside = (xs >= u0 - 6) & (xs <= u1 + 6) & (ys >= v0 - 6) & (ys <= v1 + 6)
        assert inside.sum() > 10
        c = xs[inside].mean()
        k = int(np.searchsorted(scene.info["times"], t, side="right")) - 1
        # between the angles of the states before and after t (linear keys in between)
        lo, hi = sorted(path[k:k + 2])
        assert lo - 4 <= c <= hi + 4, (t, c, lo, hi)
        centres.append(c)
    # S2 turns 40 -> 85 deg: later on the clock, further right on the angle axis
    assert centres[1] > centres[0] + 8


@pytest.mark.chromium
@needs_chromium
def test_showing_another_scene_replaces_the_first(scene, s1, tmp_path):
    """``show`` twice on one server (an S2 scene, then S1's): the server holds exactly the
    second scene's nodes and page data, and a browser connecting afterwards draws the second
    scene's static page, with nothing of the first left over."""
    from rrt_inhand import GreedyPlanner, PlanningProblem

    other = build_scene(plan=GreedyPlanner().solve(PlanningProblem(s1)), style=STYLE)
    with MeshcatViewer(timeout=60.0) as v:
        v.show(scene)
        v.show(other)
        blobs = re.findall(r'base64,([A-Za-z0-9+/=]+)"', v.scene_html())
        held = [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]
        assert {c["path"] for c in held if c["type"] == "set_object"} == \
            {p for t, p, _ in other.commands if t == "set_object"}
        assert held[-1]["path"] == PAGE_NODE and held[-1]["value"] == page_data(other)
        assert sum(c["type"] == "set_animation" for c in held) == 1
        img = _chromium(f"{v.web_url}?t=1", tmp_path / "live.png", dump=False)
    page = write_static_html(other, tmp_path / "static.html", at_time=1.0)
    static = _chromium(page.as_uri(), tmp_path / "static.png", dump=False)
    first = _chromium(write_static_html(scene, tmp_path / "first.html", at_time=1.0).as_uri(),
                      tmp_path / "first.png", dump=False)
    differ = np.abs(img - static).sum(axis=2) > 30
    assert differ.mean() < 1e-3, differ.mean()
    # and the two scenes do look different (S1 pivots a lying peg, S2 an upright one)
    assert (np.abs(img - first).sum(axis=2) > 30).mean() > 0.02
