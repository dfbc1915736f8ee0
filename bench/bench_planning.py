"""Benchmark: planner success, time, slip against the robust greedy plan and least margin over
seeds, and the command line's cold and warm start, printed as tables.

Run: ``python bench/bench_planning.py [--seeds 20] [--time-limit 10] [--planner rrt]
[--margin-deg 0.25] [--cold-runs 3] [scenarios...]``.
Targets (issue 14): S1 and S2 slip / greedy <= 1.1 with least margin >= 0.2 deg on every seed;
s2-goal-grasp >= 95 % success, median <= 1 s; a first ``plan`` after install <= 2.5x a warm one
end to end. Time is wall-clock per solve, including the greedy reference that
sets the slip budget and the improvement; a machine shared with other jobs makes it noisy.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import time
from pathlib import Path

from rrt_inhand import GreedyPlanner, NoPlanFound, PlanningProblem, load_scenario
from rrt_inhand.planning.multimode import MultiModePlanner
from rrt_inhand.planning.rrt import RRTPlanner

ROOT = Path(__file__).resolve().parents[1]

SCENARIOS = ("s1-single-pivot", "s2-two-point", "s2-goal-grasp", "m1-pivot-then-lean",
             "m2-edge-pivot-onto-table")


def _greedy_slip(problem: PlanningProblem) -> float:
    try:
        return GreedyPlanner().solve(problem).total_slip()
    except NoPlanFound:  # multi-mode tasks: the greedy multi-mode planner is the reference
        return MultiModePlanner().solve(problem).plan.total_slip()


def planning_row(name: str, args) -> str:
    problem = PlanningProblem(load_scenario(name))
    greedy = _greedy_slip(problem)
    times, ratios, margins, ok = [], [], [], 0
    for seed in range(args.seeds):
        planner = RRTPlanner(algorithm=args.planner, seed=seed, time_limit=args.time_limit,
                             margin=math.radians(args.margin_deg))
        t0 = time.perf_counter()
        try:
            res = planner.solve(problem)
        except NoPlanFound:
            times.append(time.perf_counter() - t0)
            continue
        times.append(time.perf_counter() - t0)
        ok += 1
        ratios.append(res.plan.total_slip() / greedy)
        margins.append(math.degrees(res.plan.least_margin()))
    nan = float("nan")
    return (f"| {name:<24} | {ok:>3}/{args.seeds:<3} | {statistics.median(times):>8.2f} | "
            f"{max(times):>6.2f} | {statistics.median(ratios) if ratios else nan:>12.3f} | "
            f"{max(ratios) if ratios else nan:>9.3f} | {min(margins) if margins else nan:>10.3f} |")


def _cli(env: dict, out: Path, cwd: Path = ROOT) -> float:
    cmd = [sys.executable, "-m", "rrt_inhand", "plan", "s1-single-pivot", "--out", str(out)]
    t0 = time.perf_counter()
    subprocess.run(cmd, env=env, cwd=cwd, check=True, capture_output=True, timeout=900)
    return time.perf_counter() - t0


def _fresh_install(dest: Path) -> Path:
    """A copy of the committed sources with nothing cached (no ``.pyc``, no numba cache) and
    the C kernels compiled the way ``pip install`` compiles them (gcc, the pyproject's flags):
    the state of a machine right after an install. Run from ``dest``, Python imports it."""
    tree = dest / "src"
    tree.mkdir(parents=True)
    archive = subprocess.run(["git", "archive", "HEAD"], cwd=ROOT, check=True,
                             capture_output=True, timeout=120).stdout
    subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True, timeout=120)
    suffix = sysconfig.get_config_var("EXT_SUFFIX")
    nat = tree / "contact_modes" / "_native"
    subprocess.run(["gcc", "-O2", "-std=c99", "-ffp-contract=off", "-fno-fast-math", "-fPIC",
                    "-shared", str(nat / "kernel.c"), str(nat / "sound.c"), "-o",
                    str(tree / "contact_modes" / f"_native_lib{suffix}"), "-lm"],
                   check=True, timeout=300)
    return tree


def start_rows(runs: int) -> list[str]:
    """End-to-end ``plan s1-single-pivot`` times (s): the first run after an install (the C
    kernels, nothing cached), the same with numba on a cold cache (``CONTACT_MODES_JIT=numba``,
    what a build without a C compiler gets), and a warm run; then ``rrt-inhand --help``."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "p.json"
        base = {k: v for k, v in os.environ.items() if k != "CONTACT_MODES_JIT"}
        first, numba_cold = [], []
        for i in range(runs):
            tree = _fresh_install(Path(tmp) / f"install{i}")
            first.append(_cli({**base, "NUMBA_CACHE_DIR": str(Path(tmp) / f"nc{i}")}, out, tree))
            numba_cold.append(_cli({**base, "NUMBA_CACHE_DIR": str(Path(tmp) / f"nb{i}"),
                                    "CONTACT_MODES_JIT": "numba"}, out, tree))
        warm = [_cli(base, out) for _ in range(runs)]
        help_t = []
        for _ in range(runs):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "rrt_inhand", "--help"], cwd=ROOT, check=True,
                           capture_output=True, timeout=60)
            help_t.append(time.perf_counter() - t0)
    w = statistics.median(warm)
    for label, ts in (("first run after install", first), ("numba, cold cache", numba_cold),
                      ("warm", warm), ("rrt-inhand --help", help_t)):
        m = statistics.median(ts)
        rows.append(f"| {label:<26} | {m:>8.2f} | {max(ts):>6.2f} | {m / w:>8.2f} |")
    return rows


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--planner", default="rrt", choices=("rrt", "kpiece", "est"))
    ap.add_argument("--margin-deg", type=float, default=0.25)
    ap.add_argument("--cold-runs", type=int, default=3, help="0 skips the start-up table")
    ap.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    args = ap.parse_args(argv)
    print(f"{args.planner}, margin {args.margin_deg:g} deg, time limit {args.time_limit:g} s, "
          f"{args.seeds} seeds; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"| {'scenario':<24} | success | median s | {'max s':>6} | {'slip/greedy':>12} | "
          f"{'worst':>9} | margin deg |")
    print("|" + "|".join("-" * w for w in (26, 9, 10, 8, 14, 11, 12)) + "|")
    for name in args.scenarios:
        print(planning_row(name, args), flush=True)
    print("slip/greedy: median and worst ratio of a plan's in-hand slip to the robust greedy "
          "plan's; margin: the least margin (deg) over all plans")
    if args.cold_runs > 0:
        print()
        print(f"| {'plan s1-single-pivot':<26} | median s | {'max s':>6} | {'x warm':>8} |")
        print("|" + "|".join("-" * w for w in (28, 10, 8, 10)) + "|")
        for row in start_rows(args.cold_runs):
            print(row, flush=True)


if __name__ == "__main__":
    main()
