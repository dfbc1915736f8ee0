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
from pathlib import Path
from typing import Any

import meshcat

from .build import build_scene
from .scene import Scene

_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; background: {background}; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#rrt-legend {{ position: absolute; left: 8px; bottom: 8px; padding: 4px 8px;
  font: 12px sans-serif; background: rgba(255, 255, 255, 0.85); border-radius: 3px; }}
#rrt-legend span.sw {{ display: inline-block; width: 12px; height: 12px;
  margin-right: 4px; vertical-align: middle; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{legend}
<script>
{mainjs}
</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var commands = [
{commands}
  ];
  for (var i = 0; i < commands.length; i++) {{
    var s = atob(commands[i]);
    var bytes = new Uint8Array(s.length);
    for (var j = 0; j < s.length; j++) {{ bytes[j] = s.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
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


def static_html(scene: Scene, *, legend: bool = True, at_time: float | None = None) -> str:
    """The scene as one self-contained HTML page (str), viewable offline in a browser.

    ``legend`` adds a small box (bottom left) with the title and the legend's colours.
    ``at_time`` (s) opens the page paused at that time of the scene's animation (the
    viewer's controls can still play it); ``None`` leaves the animation as the scene set it.
    """
    seek = ""
    if at_time is not None:
        if not at_time >= 0:
            raise ValueError(f"at_time: got {at_time!r}, expected a time >= 0 in s")
        seek = (f"  viewer.animator.play(); viewer.animator.pause(); "
                f"viewer.animator.seek({float(at_time)!r});\n")
    blobs = ",\n".join(f'"{base64.b64encode(data).decode("ascii")}"'
                       for _, _, data in scene.commands)
    return _TEMPLATE.format(title=html.escape(scene.title),
                            background=f"#{scene.background_color:06x}",
                            legend=_legend_html(scene) if legend else "",
                            mainjs=_viewer_js(), commands=blobs, seek=seek)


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
