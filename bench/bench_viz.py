"""Benchmark: static plan pages (viz.html) -- size, export time and how fast they open in
headless Chromium.

Run: ``python bench/bench_viz.py [--edges 1000 3000 10000] [--steps 45 500 2000] [--repeat N]
[--no-render]``. Prints two tables; no assertions.

1. Trees: synthetic RRT-like trees (``viz.tree.synthetic_pivot_tree``) of ``--edges`` edges,
   ``--points`` points per edge path, with the 45-step S2 plan (``s2-two-point``, robust
   greedy). Target (issue 15): a 10k-edge tree with a 45-step animation under 10 MB; export
   (issue 5) under 1 s.
2. Long plans: robust greedy plans of S1 (89 -> 60 deg) with ``--steps`` steps (29 deg / steps
   per step). Target (issue 15): a 2k-step plan page opens in under 5 s.

Export = drawing (``viz.build.build_scene``, with the cones and loads of at most 400 keyed
steps) plus page text (``viz.html.static_html``) plus writing the file. Open: headless
Chromium (``/usr/bin/chromium``) loads the page from disk; ``ready`` is the page's own
``performance.now()`` (ms since navigation) when all commands are applied and the first frame
is drawn (read back with ``--dump-dom``), ``wall`` the whole browser run including its start,
``empty`` the wall time of an empty page (the browser's own start-up) for comparison.
"""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import tempfile
import time
from pathlib import Path

from rrt_inhand import GreedyPlanner, PlanningProblem, load_scenario
from viz.build import build_scene
from viz.html import chromium_path, static_html
from viz.tree import synthetic_pivot_tree


def _chromium(page: Path, tmp: Path, dump: bool) -> tuple[float, float | None]:
    """(wall s, in-page ready ms or None) of one headless Chromium run on ``page``."""
    exe = chromium_path()
    cmd = [exe, "--headless", "--no-sandbox", "--enable-unsafe-swiftshader", "--disable-gpu",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", f"--user-data-dir={tmp / 'profile'}", "--window-size=1200,700"]
    cmd += ["--dump-dom"] if dump else [f"--screenshot={tmp / 'shot.png'}"]
    t0 = time.perf_counter()
    res = subprocess.run(cmd + [page.as_uri()], capture_output=True, text=True, timeout=300,
                         check=False)
    wall = time.perf_counter() - t0
    m = re.search(r'data-rrt-ready-ms="(\d+)"', res.stdout) if dump else None
    return wall, (float(m.group(1)) if m else None)


def _export(plan, tree, path: Path, repeat: int) -> tuple[float, float, int]:
    best, n = math.inf, 0
    for _ in range(repeat):
        t0 = time.perf_counter()
        scene = build_scene(plan=plan, tree=tree)
        path.write_text(static_html(scene), encoding="utf-8")
        best = min(best, time.perf_counter() - t0)
        n = len(scene.commands)
    return best, path.stat().st_size / 1e6, n


def _open(path: Path, tmp: Path, render: bool) -> str:
    if not render:
        return f"{'-':>9} {'-':>7}"
    wall, _ = _chromium(path, tmp, dump=False)
    _, ready = _chromium(path, tmp, dump=True)
    return f"{('-' if ready is None else f'{ready / 1e3:.2f}'):>9} {wall:>7.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--edges", type=int, nargs="+", default=[1000, 3000, 10000])
    ap.add_argument("--points", type=int, nargs="+", default=[5, 11],
                    help="points per tree edge path (the project's S2 trees have 2 to 11)")
    ap.add_argument("--steps", type=int, nargs="+", default=[45, 500, 2000])
    ap.add_argument("--repeat", type=int, default=2, help="export timings: best of N")
    ap.add_argument("--no-render", action="store_true")
    args = ap.parse_args()
    render = not args.no_render and chromium_path() is not None
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        if render:
            empty = tmp / "empty.html"
            empty.write_text("<!DOCTYPE html><html><body>empty</body></html>")
            print(f"empty page: wall {_chromium(empty, tmp, dump=False)[0]:.2f} s "
                  "(browser start-up)\n")
        s2_plan = GreedyPlanner().solve(PlanningProblem(load_scenario("s2-two-point")))
        print(f"trees with the {len(s2_plan.steps)}-step S2 plan")
        print(f"{'edges':>7} {'points':>6} {'export s':>9} {'size MB':>8} {'commands':>8} "
              f"{'ready s':>9} {'wall s':>7}")
        for k in args.points:
            for n in args.edges:
                page = tmp / f"tree{n}-{k}.html"
                tree = synthetic_pivot_tree(n, seed=0, points_per_edge=k)
                t, size, cmds = _export(s2_plan, tree, page, args.repeat)
                print(f"{n:>7} {k:>6} {t:>9.3f} {size:>8.2f} {cmds:>8} "
                      f"{_open(page, tmp, render)}")
        print("\nlong S1 plans (no tree)")
        print(f"{'steps':>7} {'export s':>9} {'size MB':>8} {'commands':>8} {'ready s':>9} "
              f"{'wall s':>7} {'duration s':>10}")
        s1 = load_scenario("s1-single-pivot")
        for n in args.steps:
            plan = GreedyPlanner().solve(PlanningProblem(s1, step=math.radians(29.0 / n)))
            page = tmp / f"plan{n}.html"
            t, size, cmds = _export(plan, None, page, args.repeat)
            dur = plan.waypoint_rows()[-1]["time_s"]
            print(f"{len(plan.steps):>7} {t:>9.3f} {size:>8.2f} {cmds:>8} "
                  f"{_open(page, tmp, render)} {dur:>10.2f}")


if __name__ == "__main__":
    main()
