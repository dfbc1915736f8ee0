"""Self-contained static HTML pages of a :class:`viz.scene.Scene` (open offline, no server).

meshcat's own ``Visualizer.static_html()`` needs a running server and replays the commands
through asynchronous ``fetch()`` calls whose order is not guaranteed. This module writes the
same kind of page without a server: meshcat's bundled viewer JavaScript (``main.min.js``,
about 0.85 MB, no network access) inline, then the recorded commands as base64 msgpack
blobs decoded and applied in order, synchronously.
"""

from __future__ import annotations

import base64
import functools
import html
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import meshcat
import numpy as np

from rrt_inhand.errors import RrtInhandError

from .build import build_scene
from .scene import Scene

SIDE_PX = 240
"""Width (px) of the page's right column: meshcat's Controls panel, then the legend."""
BAR_PX = 40
"""Height (px) of the playback bar under the drawing (pages with an animation)."""

_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; overflow: hidden; background: {background};
  font: 12px sans-serif; }}
#meshcat-pane {{ position: absolute; left: 0; top: 0; right: {side}px; bottom: {bar}px;
  overflow: hidden; }}
#rrt-side {{ position: absolute; top: 0; right: 0; bottom: 0; width: {side}px; overflow-y: auto;
  background: #f4f4f4; border-left: 1px solid #ccc; box-sizing: border-box; }}
#rrt-side .dg.main {{ position: static !important; width: 100% !important; }}
#rrt-side .dg.main .close-button {{ width: 100% !important; position: relative !important; }}
#rrt-legend {{ padding: 6px 8px; }}
#rrt-legend span.sw {{ display: inline-block; width: 12px; height: 12px;
  margin-right: 4px; vertical-align: middle; }}
#rrt-bar {{ position: absolute; left: 0; bottom: 0; right: {side}px; height: {bar}px;
  display: {bar_display}; align-items: center; gap: 8px; padding: 0 8px; box-sizing: border-box;
  border-top: 1px solid #ccc; background: #f4f4f4; overflow: hidden; }}
#rrt-bar input[type=range] {{ flex: 1; }}
#rrt-play {{ width: 56px; }}
#rrt-bar input[type=range] {{ min-width: 60px; }}
#rrt-time {{ font-variant-numeric: tabular-nums; white-space: nowrap; overflow: hidden;
  text-overflow: ellipsis; min-width: 0; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="rrt-side">{legend}</div>
<div id="rrt-bar"><button id="rrt-play">play</button>
<input id="rrt-slider" type="range" min="0" max="{duration}" step="0.001" value="0">
<span id="rrt-time"></span></div>
<script>
{mainjs}
</script>
<script>
var pane = document.getElementById("meshcat-pane");
var viewer = new MeshCat.Viewer(pane);
var RRT = {{ bbox: {bbox}, fov: {fov}, margin: {margin}, times: {times}, angles: {angles},
  steps: {steps}, load_steps: {load_steps}, forces: {forces}, gravity: {gravity} }};
(function () {{
  var side = document.getElementById("rrt-side");
  side.insertBefore(viewer.gui.domElement, side.firstChild);
  // the drawing's pane, not the window, sets the renderer size and the camera distance
  var resize = viewer.set_3d_pane_size.bind(viewer);
  viewer.set_3d_pane_size = function (w, h) {{
    resize(w === undefined ? pane.offsetWidth : w, h === undefined ? pane.offsetHeight : h);
  }};
  window.rrtFit = function () {{
    var w = Math.max(pane.offsetWidth, 1), h = Math.max(pane.offsetHeight, 1);
    var sx = Math.max(RRT.bbox[2] - RRT.bbox[0], 1e-3), sy = Math.max(RRT.bbox[3] - RRT.bbox[1], 1e-3);
    var half = 0.5 * Math.max(sy, sx / (w / h)) * (1 + 2 * RRT.margin);
    var d = Math.max(half / Math.tan(RRT.fov * Math.PI / 360), 0.2);
    viewer.handle_command({{type: "set_property", path: "/Cameras/default/rotated/<object>",
                           property: "position", value: [0, d, 1e-5 * d]}});
    viewer.set_3d_pane_size();
  }};
  var commands = [
{commands}
  ];
  for (var i = 0; i < commands.length; i++) {{
    var s = atob(commands[i]);
    var bytes = new Uint8Array(s.length);
    for (var j = 0; j < s.length; j++) {{ bytes[j] = s.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
  rrtFit();
  window.addEventListener("resize", rrtFit);
  viewer.render();  // the first frame, drawn synchronously
  document.body.setAttribute("data-rrt-ready-ms", performance.now().toFixed(0));
  var anim = viewer.animator;
  // keep the last pose when the animation ends (meshcat rewinds to the start)
  anim.update = function () {{
    if (!this.playing) return;
    this.mixer.update(this.clock.getDelta());
    this.viewer.set_dirty();
    this.display_progress(this.actions.reduce(function (a, x) {{ return Math.max(a, x.time); }}, 0));
    if (this.actions.every(function (x) {{ return x.paused; }})) this.pause();
  }};
  var play = document.getElementById("rrt-play"), slider = document.getElementById("rrt-slider");
  var label = document.getElementById("rrt-time");
  var T = RRT.times.length ? RRT.times[RRT.times.length - 1] : 0;
  function stepAt(t) {{
    var lo = 0, hi = RRT.times.length - 1;
    while (lo < hi) {{ var m = (lo + hi + 1) >> 1; if (RRT.times[m] <= t) lo = m; else hi = m - 1; }}
    return lo;
  }}
  function show() {{
    var t = anim.time || 0, k = stepAt(t);
    slider.value = t;
    var text = "t " + t.toFixed(2) + " / " + T.toFixed(2) + " s \u00b7 step " +
      Math.min(k, RRT.steps) + " / " + RRT.steps + " \u00b7 angle " + RRT.angles[k].toFixed(1) +
      " deg";
    var j = -1;
    for (var i = 0; i < RRT.load_steps.length && RRT.load_steps[i] <= Math.min(k, RRT.steps - 1); i++) j = i;
    if (j >= 0 && RRT.forces[j].length) {{
      text += " \u00b7 contact forces " + RRT.forces[j].map(function (f) {{ return f.toFixed(2); }})
        .join(", ") + " N, gravity " + RRT.gravity.toFixed(2) + " N";
    }}
    label.textContent = text;
    play.textContent = anim.playing ? "pause" : "play";
    requestAnimationFrame(show);
  }}
  play.onclick = function () {{
    if (anim.playing) {{ anim.pause(); return; }}
    if ((anim.time || 0) >= T - 1e-6) {{ anim.reset(); }}
    anim.play();
  }};
  slider.oninput = function () {{
    if (anim.playing) anim.pause();
    anim.seek(parseFloat(slider.value)); anim.display_progress(parseFloat(slider.value));
  }};
  if (RRT.times.length) requestAnimationFrame(show);
{seek}}})();
</script>
</body>
</html>
"""


@functools.cache
def _viewer_js() -> str:
    path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
    text = path.read_text(encoding="utf-8")
    if "</script" in text.lower():  # would end the inline script early
        raise RuntimeError(f"{path}: contains '</script', cannot be inlined")
    return text


def _legend_html(scene: Scene) -> str:
    rows = [f"<b>{html.escape(scene.title)}</b>"]
    for label, color in scene.legend:
        rows.append(f'<span class="sw" style="background:#{color:06x}"></span>'
                    f"{html.escape(str(label))}")
    return '<div id="rrt-legend">' + "<br>".join(rows) + "</div>"


def _js_numbers(values: Any, digits: int = 6) -> str:
    return "[" + ",".join(f"{float(v):.{digits}g}" for v in values) + "]"


def static_html(scene: Scene, *, legend: bool = True, at_time: float | None = None) -> str:
    """The scene as one self-contained HTML page (str), viewable offline in a browser.

    Layout: the drawing on the left; a right column ``SIDE_PX`` wide with meshcat's Controls
    panel and, below it, the legend (``legend``: title and colours), so neither ever covers the
    drawing; for an animated plan a playback bar (play/pause, time slider, time, step and
    object angle on the executor's clock) under the drawing. The camera is refitted to the
    pane's shape on load and on resize. ``at_time`` (s) opens the page paused at that time of
    the animation; ``None`` leaves the animation as the scene set it (waiting or playing).
    """
    seek = ""
    if at_time is not None:
        if not at_time >= 0:
            raise ValueError(f"at_time: got {at_time!r}, expected a time >= 0 in s")
        seek = (f"  anim.play(); anim.pause(); anim.seek({float(at_time)!r}); "
                f"anim.display_progress(Math.min({float(at_time)!r}, T));\n")
    blobs = ",\n".join(f'"{base64.b64encode(data).decode("ascii")}"'
                       for _, _, data in scene.commands)
    times = scene.info.get("times")
    has_anim = times is not None and len(times) > 1
    (x0, y0), (x1, y1) = scene.view.bbox
    angles = np.degrees(scene.info.get("angles", [])) if has_anim else []
    return _TEMPLATE.format(
        title=html.escape(scene.title), background=f"#{scene.background_color:06x}",
        legend=_legend_html(scene) if legend else "", mainjs=_viewer_js(), commands=blobs,
        seek=seek, side=SIDE_PX, bar=BAR_PX if has_anim else 0,
        bar_display="flex" if has_anim else "none",
        duration=f"{float(times[-1]):.6f}" if has_anim else "0",
        bbox=_js_numbers([x0, y0, x1, y1], 9), fov=f"{scene.view.fov_deg:.9g}",
        margin=f"{scene.view.margin:.9g}", times=_js_numbers(times if has_anim else [], 9),
        angles=_js_numbers(angles, 6), steps=int(scene.info.get("n_steps", 0)),
        **_force_data(scene.info.get("loads") or {}))


def _force_data(loads: dict) -> dict[str, str]:
    """The playback bar's force read-out: per step with loads, the contact forces' magnitudes
    (N, the arrows), and the gravity load (N)."""
    steps = sorted(loads)
    forces = ",".join(_js_numbers(np.linalg.norm(loads[i].contact_forces, axis=1), 6)
                      for i in steps)
    gravity = float(np.linalg.norm(loads[steps[0]].gravity)) if steps else 0.0
    return {"load_steps": "[" + ",".join(str(int(i)) for i in steps) + "]",
            "forces": f"[{forces}]", "gravity": f"{gravity:.6g}"}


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
