"""The plan page of a :class:`viz.scene.Scene`: self-contained static HTML (opens offline, no
server) and the same page for the live viewer.

meshcat's own ``Visualizer.static_html()`` needs a running server and replays the commands
through asynchronous ``fetch()`` calls whose order is not guaranteed. :func:`static_html`
writes the same kind of page without a server: meshcat's bundled viewer JavaScript
(``main.min.js``, about 0.85 MB, no network access) inline, then the recorded commands as
base64 msgpack blobs decoded and applied in order, synchronously. :func:`live_page_html` is
the same layout (Controls and legend in a right column, a playback bar under the drawing) fed
by meshcat's websocket instead; :mod:`viz.viewer` serves it.
"""

from __future__ import annotations

import base64
import functools
import html
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import meshcat
import numpy as np
import umsgpack

from rrt_inhand.errors import RrtInhandError

from .build import build_scene
from .scene import Scene

SIDE_PX = 240
"""Width (px) of the page's right column: meshcat's Controls panel, then the legend."""
BAR_PX = 40
"""Height (px) of the playback bar under the drawing (pages with an animation)."""

PAGE_NODE = "/rrt_inhand_page"
"""meshcat path of the live page's data command: a ``set_property`` (property ``"data"``, value
:func:`page_data`) sent after a scene's commands. The page takes it for itself (meshcat never
sees it): it fills the legend and the playback bar, fits the camera and marks the page ready."""

LIVE_PATH = "/rrt-inhand/"
"""URL path of the live viewer's page on its meshcat server (:mod:`viz.viewer`)."""

_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; overflow: hidden; background: {background};
  font: 12px sans-serif; }}
#meshcat-pane {{ position: absolute; left: 0; top: 0; right: {side}px; bottom: 0;
  overflow: hidden; }}
body.rrt-anim #meshcat-pane {{ bottom: {bar}px; }}
#rrt-side {{ position: absolute; top: 0; right: 0; bottom: 0; width: {side}px; overflow-y: auto;
  background: #f4f4f4; border-left: 1px solid #ccc; box-sizing: border-box; }}
#rrt-side .dg.main {{ position: static !important; width: 100% !important; }}
#rrt-side .dg.main .close-button {{ width: 100% !important; position: relative !important; }}
#rrt-legend {{ padding: 6px 8px; }}
#rrt-legend span.sw {{ display: inline-block; width: 12px; height: 12px;
  margin-right: 4px; vertical-align: middle; }}
#rrt-bar {{ position: absolute; left: 0; bottom: 0; right: {side}px; height: {bar}px;
  display: none; align-items: center; gap: 8px; padding: 0 8px; box-sizing: border-box;
  border-top: 1px solid #ccc; background: #f4f4f4; overflow: hidden; }}
body.rrt-anim #rrt-bar {{ display: flex; }}
#rrt-bar input[type=range] {{ flex: 1; min-width: 60px; }}
#rrt-play {{ width: 56px; }}
#rrt-time {{ font-variant-numeric: tabular-nums; white-space: nowrap; overflow: hidden;
  text-overflow: ellipsis; min-width: 0; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="rrt-side"><div id="rrt-legend"></div></div>
<div id="rrt-bar"><button id="rrt-play">play</button>
<input id="rrt-slider" type="range" min="0" max="0" step="0.001" value="0">
<span id="rrt-time"></span></div>
{viewer_script}
<script>
var pane = document.getElementById("meshcat-pane");
var viewer = new MeshCat.Viewer(pane);
var rrt = (function () {{
  var side = document.getElementById("rrt-side"), legendBox = document.getElementById("rrt-legend");
  var play = document.getElementById("rrt-play"), slider = document.getElementById("rrt-slider");
  var label = document.getElementById("rrt-time");
  var query = new URLSearchParams(location.search);
  var D = {{ bbox: [-0.5, -0.5, 0.5, 0.5], fov: 12, margin: 0.06, times: [], angles: [], steps: 0,
    load_steps: [], forces: [], gravity: 0 }};
  var T = 0, ticking = false;
  // meshcat's Controls panel lives in the right column, never over the drawing (also when
  // meshcat builds a new one, as its "load scene" does)
  function dock() {{
    var el = viewer.gui.domElement;
    if (el.parentNode !== side) side.insertBefore(el, side.firstChild);
  }}
  var rebuild = viewer.create_scene_tree.bind(viewer);
  viewer.create_scene_tree = function () {{ rebuild(); dock(); }};
  dock();
  if (query.get("controls") === "open") viewer.gui.open();
  // the drawing's pane, not the window, sets the renderer size and the camera distance
  var resize = viewer.set_3d_pane_size.bind(viewer);
  viewer.set_3d_pane_size = function (w, h) {{
    resize(w === undefined ? pane.offsetWidth : w, h === undefined ? pane.offsetHeight : h);
  }};
  function fit() {{
    var w = Math.max(pane.offsetWidth, 1), h = Math.max(pane.offsetHeight, 1);
    var sx = Math.max(D.bbox[2] - D.bbox[0], 1e-3), sy = Math.max(D.bbox[3] - D.bbox[1], 1e-3);
    var half = 0.5 * Math.max(sy, sx / (w / h)) * (1 + 2 * D.margin);
    var d = Math.max(half / Math.tan(D.fov * Math.PI / 360), 0.2);
    viewer.handle_command({{type: "set_property", path: "/Cameras/default/rotated/<object>",
                           property: "position", value: [0, d, 1e-5 * d]}});
    viewer.set_3d_pane_size();
  }}
  window.rrtFit = fit;
  window.addEventListener("resize", fit);
  // keep the last pose when the animation ends (meshcat rewinds to the start)
  Object.getPrototypeOf(viewer.animator).update = function () {{
    if (!this.playing) return;
    this.mixer.update(this.clock.getDelta());
    this.viewer.set_dirty();
    this.display_progress(this.actions.reduce(function (a, x) {{ return Math.max(a, x.time); }}, 0));
    if (this.actions.every(function (x) {{ return x.paused; }})) this.pause();
  }};
  function stepAt(t) {{
    var lo = 0, hi = D.times.length - 1;
    while (lo < hi) {{ var m = (lo + hi + 1) >> 1; if (D.times[m] <= t) lo = m; else hi = m - 1; }}
    return lo;
  }}
  function show() {{
    var anim = viewer.animator, t = anim.time || 0, k = stepAt(t);
    slider.value = t;
    var text = "t " + t.toFixed(2) + " / " + T.toFixed(2) + " s \\u00b7 step " +
      Math.min(k, D.steps) + " / " + D.steps + " \\u00b7 angle " + D.angles[k].toFixed(1) +
      " deg";
    var j = -1;
    for (var i = 0; i < D.load_steps.length && D.load_steps[i] <= Math.min(k, D.steps - 1); i++) j = i;
    if (j >= 0 && D.forces[j].length) {{
      text += " \\u00b7 contact forces " + D.forces[j].map(function (f) {{ return f.toFixed(2); }})
        .join(", ") + " N, gravity " + D.gravity.toFixed(2) + " N";
    }}
    label.textContent = text;
    play.textContent = anim.playing ? "pause" : "play";
    requestAnimationFrame(show);
  }}
  function seek(t) {{
    var anim = viewer.animator;
    anim.play(); anim.pause(); anim.seek(t); anim.display_progress(Math.min(t, T));
  }}
  play.onclick = function () {{
    var anim = viewer.animator;
    if (anim.playing) {{ anim.pause(); return; }}
    if ((anim.time || 0) >= T - 1e-6) {{ anim.reset(); }}
    anim.play();
  }};
  slider.oninput = function () {{
    var anim = viewer.animator, t = parseFloat(slider.value);
    if (anim.playing) anim.pause();
    anim.seek(t); anim.display_progress(t);
  }};
  function box(el) {{
    var r = el.getBoundingClientRect();
    return [r.left, r.top, r.right, r.bottom].map(Math.round);
  }}
  // ``data``: viz.html.page_data of the scene; ``at``: open paused at this time (s) or null
  function start(data, at) {{
    D = data;
    document.title = D.title;
    legendBox.textContent = "";
    D.legend.forEach(function (row, i) {{
      var line = document.createElement(i ? "div" : "b");
      if (i) {{
        var sw = document.createElement("span");
        sw.className = "sw";
        sw.style.background = "#" + ("00000" + row[1].toString(16)).slice(-6);
        line.appendChild(sw);
      }}
      line.appendChild(document.createTextNode(row[0]));
      legendBox.appendChild(line);
    }});
    var animated = D.times.length > 1;
    T = animated ? D.times[D.times.length - 1] : 0;
    document.body.classList.toggle("rrt-anim", animated);
    slider.max = T;
    fit();
    var t = query.has("t") ? parseFloat(query.get("t")) : at;
    if (animated && t !== null && t >= 0) seek(t);
    viewer.render();  // the first frame, drawn synchronously
    document.body.setAttribute("data-rrt-layout", JSON.stringify(
      {{pane: box(pane), controls: box(viewer.gui.domElement), side: box(side)}}));
    document.body.setAttribute("data-rrt-ready-ms", performance.now().toFixed(0));
    if (animated && !ticking) {{ ticking = true; requestAnimationFrame(show); }}
  }}
  return {{ start: start }};
}})();
{feed}
</script>
</body>
</html>
"""

# the static page: meshcat's viewer inline, then the recorded commands applied in order
_STATIC_FEED = """var commands = [
{commands}
];
for (var i = 0; i < commands.length; i++) {{
  var s = atob(commands[i]);
  var bytes = new Uint8Array(s.length);
  for (var j = 0; j < s.length; j++) {{ bytes[j] = s.charCodeAt(j); }}
  viewer.handle_command_bytearray(bytes);
}}
var RRT_DATA = {data};
rrt.start(RRT_DATA, {at});"""

# the live page: the commands come over meshcat's websocket; the page's data command last
_LIVE_FEED = """(function () {{
  var handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {{
    if (cmd.path === {node}) {{
      if (cmd.type === "set_property") rrt.start(cmd.value, null);
      return;
    }}
    handle(cmd);
  }};
  viewer.connect();  // ws://<this page's host>/: meshcat's server sends what it holds
}})();"""


@functools.cache
def _viewer_js() -> str:
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    text = path.read_text(encoding="utf-8")
    if "</script" in text.lower():  # would end the inline script early
        raise RuntimeError(f"{path}: contains '</script', cannot be inlined")
    return text


def _g(values: Any, digits: int) -> list[float]:
    return [float(f"{float(v):.{digits}g}") for v in values]


def page_data(scene: Scene, *, legend: bool = True) -> dict[str, Any]:
    """What the page script needs besides the meshcat commands (plain JSON/msgpack values).

    ``title``; ``legend``: a ``[title, 0]`` row, then ``[label, 0xRRGGBB]`` rows (none at all
    when ``legend`` is false); ``bbox``, ``fov``, ``margin``:
    the drawing's world box and the camera (the page refits the camera distance to its pane);
    ``times`` (s, the executor's clock) and ``angles`` (deg) per plan state, ``steps``; the
    read-out of the playback bar: ``load_steps``, ``forces`` (N, the contact-force arrows'
    magnitudes per step with loads) and ``gravity`` (N).
    """
    times = scene.info.get("times")
    has_anim = times is not None and len(times) > 1
    (x0, y0), (x1, y1) = scene.view.bbox
    rows = ([[scene.title, 0]] + [[str(label), int(color)] for label, color in scene.legend]
            if legend else [])
    loads = scene.info.get("loads") or {}
    steps = sorted(loads)
    return {
        "title": scene.title, "legend": rows, "bbox": _g([x0, y0, x1, y1], 9),
        "fov": float(scene.view.fov_deg), "margin": float(scene.view.margin),
        "times": _g(times, 9) if has_anim else [],
        "angles": _g(np.degrees(scene.info.get("angles", [])), 6) if has_anim else [],
        "steps": int(scene.info.get("n_steps", 0)),
        "load_steps": [int(i) for i in steps],
        "forces": [_g(np.linalg.norm(loads[i].contact_forces, axis=1), 6) for i in steps],
        "gravity": float(f"{float(np.linalg.norm(loads[steps[0]].gravity)):.6g}") if steps else 0.0,
    }


def _page(title: str, background: int, viewer_script: str, feed: str) -> str:
    return _TEMPLATE.format(title=html.escape(title), background=f"#{background:06x}",
                            side=SIDE_PX, bar=BAR_PX, viewer_script=viewer_script, feed=feed)


def static_html(scene: Scene, *, legend: bool = True, at_time: float | None = None) -> str:
    """The scene as one self-contained HTML page (str), viewable offline in a browser.

    Layout: the drawing on the left; a right column ``SIDE_PX`` wide with meshcat's Controls
    panel and, below it, the legend (``legend``: title and colours), so neither ever covers the
    drawing; for an animated plan a playback bar (play/pause, time slider, time, step and
    object angle on the executor's clock) under the drawing. The camera is refitted to the
    pane's shape on load and on resize. ``at_time`` (s) opens the page paused at that time of
    the animation; ``None`` leaves the animation as the scene set it (waiting or playing).
    The page's URL query ``?t=S`` opens it paused at ``S`` s and ``?controls=open`` with the
    Controls open (both also on the live page, :func:`live_page_html`).
    """
    if at_time is not None and not at_time >= 0:
        raise ValueError(f"at_time: got {at_time!r}, expected a time >= 0 in s")
    blobs = ",\n".join(f'"{base64.b64encode(data).decode("ascii")}"'
                       for _, _, data in scene.commands)
    data = json.dumps(page_data(scene, legend=legend), separators=(",", ":"))
    feed = _STATIC_FEED.format(commands=blobs, data=data.replace("</", "<\\/"),
                               at="null" if at_time is None else repr(float(at_time)))
    return _page(scene.title, scene.background_color,
                 f"<script>\n{_viewer_js()}\n</script>", feed)


def live_page_html(background: int = 0xFFFFFF) -> str:
    """The live viewer's page (:mod:`viz.viewer` serves it at ``LIVE_PATH``): the layout of
    :func:`static_html` (Controls and legend in the right column, the playback bar under the
    drawing), meshcat's viewer script from the same server (``/static/main.min.js``, nothing
    from the internet), the scene from meshcat's websocket and, last, the ``PAGE_NODE``
    command with :func:`page_data`."""
    return _page("rrt-inhand", background, '<script src="/static/main.min.js"></script>',
                 _LIVE_FEED.format(node=json.dumps(PAGE_NODE)))


def page_data_command(scene: Scene, *, legend: bool = True) -> tuple[str, str, bytes]:
    """The ``(type, path, msgpack bytes)`` command that hands :func:`page_data` to a live page."""
    cmd = {"type": "set_property", "path": PAGE_NODE, "property": "data",
           "value": page_data(scene, legend=legend)}
    return "set_property", PAGE_NODE, umsgpack.packb(cmd)


def write_static_html(scene: Scene, path: str | os.PathLike[str], *, legend: bool = True,
                      at_time: float | None = None) -> Path:
    """Write :func:`static_html` to ``path`` (UTF-8); return the path."""
    out = Path(path)
    out.write_text(static_html(scene, legend=legend, at_time=at_time), encoding="utf-8")
    return out


def write_plan_html(path: str | os.PathLike[str], plan: Any, tree: Any = None, *,
                    legend: bool = True, at_time: float | None = None,
                    **build_kwargs: Any) -> Path:
    """Draw a plan (and optionally its search tree) and write the static page to ``path``.

    ``plan`` and ``tree`` are as for :func:`viz.build.build_scene` (dicts or values with
    ``to_dict()``); ``build_kwargs`` go to it, ``legend`` and ``at_time`` to
    :func:`static_html`. Backs ``rrt-inhand plan ... --html PAGE``.
    """
    scene = build_scene(plan=plan, tree=tree, **build_kwargs)
    return write_static_html(scene, path, legend=legend, at_time=at_time)


class RenderError(RrtInhandError):
    """Headless Chromium is missing or did not write the picture."""


def chromium_path() -> str | None:
    """The headless browser used for pictures: ``chromium`` on the PATH or /usr/bin/chromium."""
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found:
        return found
    return "/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None


def render_png(page: str | os.PathLike[str], png: str | os.PathLike[str], *,
               size: tuple[int, int] = (1200, 700), budget_ms: int = 5000,
               timeout: float = 120.0) -> Path:
    """Screenshot a static page (file) with headless Chromium into ``png`` (``size`` px).

    The browser runs with a private profile in a temporary directory, no network services and
    SwiftShader WebGL (ARCHITECTURE.md); ``budget_ms`` is its virtual-time budget. Raises
    :class:`RenderError` when Chromium is missing, fails or times out (``timeout`` s).
    """
    exe = chromium_path()
    if exe is None:
        raise RenderError("headless Chromium not found (install the Debian package 'chromium')")
    out = Path(png).resolve()
    with tempfile.TemporaryDirectory(prefix="rrt-inhand-chromium-") as profile:
        tmp_png = Path(profile) / "shot.png"
        cmd = [exe, "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-gpu",
               "--no-first-run", "--disable-background-networking", "--disable-component-update",
               "--disable-sync", f"--user-data-dir={profile}/p",
               f"--window-size={int(size[0])},{int(size[1])}", "--hide-scrollbars",
               f"--virtual-time-budget={int(budget_ms)}", f"--screenshot={tmp_png}",
               Path(page).resolve().as_uri()]
        try:
            res = subprocess.run(cmd, capture_output=True, timeout=timeout, check=False)
        except subprocess.TimeoutExpired:
            raise RenderError(f"headless Chromium did not finish within {timeout:g} s") from None
        if not tmp_png.exists():
            tail = res.stderr.decode(errors="replace").strip().splitlines()[-1:] or [""]
            raise RenderError(f"headless Chromium wrote no picture (exit {res.returncode}): "
                              f"{tail[0][:200]}")
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(tmp_png, out)
    return out
