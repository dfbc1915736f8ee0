"""Benchmark: static HTML export of synthetic search trees (with an S1 plan) and their render
in headless Chromium.

Run: ``python bench/bench_viz.py [--edges 1000 3000 10000] [--repeat N] [--no-render]``.
Prints a table; no assertions. Target (issue 5): export of a 10,000-edge tree < 1 s.
Export = drawing (``viz.build.build_scene``) plus page text (``viz.html.static_html``) plus
writing the file. Render = one headless Chromium screenshot of the page (process start
included), skipped when ``/usr/bin/chromium`` is absent.
"""

from __future__ import annotations

import argparse
import math
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from viz.build import build_scene
from viz.html import static_html
from viz.scene import rot2
from viz.tree import synthetic_pivot_tree

CHROMIUM = Path("/usr/bin/chromium")

S1 = {
    "name": "bench-s1",
    "object": {"vertices": [[0.0, 0.0], [0.2, 0.0], [0.2, 0.082], [0.0, 0.082]],
               "mass": 0.085, "com": [0.1, 0.041]},
    "grasp": {"position": [0.06, 0.01], "patch_radius": 0.01},
    "surfaces": [{"name": "table", "point": [0.0, 0.0], "normal": [0.0, 1.0], "friction": 0.25}],
    "mode": {"rotation": "cw", "contacts": [{"vertex": 0, "surface": "table", "slide": 0}]},
    "task": {"start_angle_deg": 89.0, "goal_angle_deg": 60.0},
}


def s1_plan() -> dict:
    """S1 pivot 89 -> 60 deg about vertex 0 at the origin, grasp fixed at (0.06, 0.01)."""
    g = np.array([0.06, 0.01])
    a = np.radians(np.arange(89.0, 59.5, -1.0))
    steps = [{"angle": float(a0), "grasp": g.tolist(),
              "gripper_delta": (rot2(a1) @ g - rot2(a0) @ g).tolist(),
              "cone": [math.radians(-100.0), math.radians(-12.0)],
              "gripper_world": (rot2(a0) @ g).tolist()} for a0, a1 in zip(a[:-1], a[1:],
                                                                           strict=True)]
    return {"format": "rrt-inhand-plan", "version": 1, "scenario": S1, "robust": True,
            "segments": [{"mode": S1["mode"], "steps": steps}],
            "final": {"angle": float(a[-1]), "grasp": g.tolist(),
                      "gripper_world": (rot2(a[-1]) @ g).tolist()}}


def render(page: Path, tmp: Path) -> tuple[float, bool]:
    png = tmp / (page.stem + ".png")
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--enable-unsafe-swiftshader",
           "--disable-gpu", "--no-first-run", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", f"--user-data-dir={tmp / 'profile'}",
           "--window-size=800,600", "--virtual-time-budget=5000", f"--screenshot={png}",
           page.as_uri()]
    t0 = time.perf_counter()
    subprocess.run(cmd, capture_output=True, timeout=300, check=False)
    dt = time.perf_counter() - t0
    ok = False
    if png.exists():
        from PIL import Image

        img = np.asarray(Image.open(png).convert("RGB")).astype(int)
        ok = bool((np.abs(img - 255).sum(axis=2) > 30).mean() > 0.02)  # something drawn
    return dt, ok


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--edges", type=int, nargs="+", default=[1000, 3000, 10000])
    ap.add_argument("--repeat", type=int, default=3, help="export timings: best of N")
    ap.add_argument("--no-render", action="store_true")
    args = ap.parse_args()
    plan = s1_plan()
    print(f"{'edges':>7} {'build s':>8} {'html s':>7} {'export s':>9} {'size MB':>8} "
          f"{'commands':>8} {'render s':>9} {'drawn':>6}")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for n in args.edges:
            tree = synthetic_pivot_tree(n, seed=0)
            best = (math.inf, math.inf, math.inf)
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                scene = build_scene(plan=plan, tree=tree)
                t1 = time.perf_counter()
                page = static_html(scene)
                path = tmp / f"tree{n}.html"
                path.write_text(page, encoding="utf-8")
                t2 = time.perf_counter()
                best = min(best, (t2 - t0, t1 - t0, t2 - t1))
            size = path.stat().st_size / 1e6
            if args.no_render or not CHROMIUM.exists():
                rt, ok = "-", "-"
            else:
                r, drawn = render(path, tmp)
                rt, ok = f"{r:.2f}", "yes" if drawn else "NO"
            print(f"{n:>7} {best[1]:>8.3f} {best[2]:>7.3f} {best[0]:>9.3f} {size:>8.2f} "
                  f"{len(scene.commands):>8} {rt:>9} {ok:>6}")


if __name__ == "__main__":
    main()
