"""Benchmark: planner success, time, slip against the robust greedy plan and least margin over
seeds, and the command line's cold and warm start, printed as tables.

Run: ``python bench/bench_planning.py [--seeds 20] [--time-limit 10] [--planner rrt]
[--margin-deg 0.25] [--no-harden] [--certify] [--per-seed] [--cold-runs 3] [scenarios...]``.
``--certify`` certifies every plan as ``plan`` does and prints the certified greedy reference:
the robust greedy plan hardened with zero margin, the least-slip plan that passes open-loop
certification, whose slip and narrowest sound cone bound what a certified plan can reach.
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
from rrt_inhand.planning.certify import PLAN_DRAWS, certify, harden
from rrt_inhand.planning.multimode import MultiModePlanner
from rrt_inhand.planning.rrt import RRTPlanner

ROOT = Path(__file__).resolve().parents[1]

SCENARIOS = ("s1-single-pivot", "s2-two-point", "s2-goal-grasp", "m1-pivot-then-lean",
             "m2-edge-pivot-onto-table")


def _greedy_plan(problem: PlanningProblem):
    try:
        return GreedyPlanner().solve(problem)
    except NoPlanFound:  # multi-mode tasks: the greedy multi-mode planner is the reference
        return MultiModePlanner().solve(problem).plan


def certified_reference(problem: PlanningProblem, greedy):
    """The robust greedy plan hardened with zero margin (``certify.harden``): the per-step
    least-slip plan that passes open-loop certification, on the same 1 deg increments (``None``
    when it cannot be hardened, e.g. a goal grasp the greedy plan misses). Its slip bounds
    what a certified plan can reach; half its narrowest sound cone bounds the margin."""
    if not (problem.robust and problem.scenario.is_uncertain):
        return None
    return harden(greedy, margin=0.0)


def _solve(name: str, seed: int, problem: PlanningProblem, args):
    planner = RRTPlanner(algorithm=args.planner, seed=seed, time_limit=args.time_limit,
                         margin=math.radians(args.margin_deg), harden=not args.no_harden)
    t0 = time.perf_counter()
    try:
        plan = planner.solve(problem).plan
    except NoPlanFound:
        return None, time.perf_counter() - t0, None
    dt = time.perf_counter() - t0
    cert = certify(plan, draws=PLAN_DRAWS).certified if args.certify else None
    return plan, dt, cert


def _fmt(x: float | None, spec: str, width: int) -> str:
    return f"{'-':>{width}}" if x is None or math.isnan(x) else f"{x:>{width}{spec}}"


def planning_row(name: str, args, per_seed: list[str] | None = None) -> str:
    problem = PlanningProblem(load_scenario(name))
    gplan = _greedy_plan(problem)
    greedy = gplan.total_slip()
    ref = certified_reference(problem, gplan) if args.certify else None
    times, ratios, cratios, margins, ok, certified = [], [], [], [], 0, 0
    for seed in range(args.seeds):
        plan, dt, cert = _solve(name, seed, problem, args)
        times.append(dt)
        if plan is None:
            if per_seed is not None:
                per_seed.append(f"| {name:<24} | {seed:>4} | {'no plan':>8} | {dt:>6.2f} |")
            continue
        ok += 1
        certified += bool(cert)
        r = plan.total_slip() / greedy
        rc = None if ref is None else plan.total_slip() / ref.total_slip()
        m = math.degrees(plan.least_margin())
        ratios.append(r)
        margins.append(m)
        if rc is not None:
            cratios.append(rc)
        if per_seed is not None:
            per_seed.append(f"| {name:<24} | {seed:>4} | {plan.total_slip() * 1e3:>8.3f} | "
                            f"{dt:>6.2f} | {r:>11.4f} | {_fmt(rc, '.4f', 10)} | {m:>10.4f} | "
                            f"{'-' if cert is None else ('yes' if cert else 'NO'):>9} |")
    nan = float("nan")
    row = (f"| {name:<24} | {ok:>3}/{args.seeds:<3} | {statistics.median(times):>8.2f} | "
           f"{max(times):>6.2f} | {statistics.median(ratios) if ratios else nan:>12.3f} | "
           f"{max(ratios) if ratios else nan:>9.3f} | {min(margins) if margins else nan:>10.3f} |")
    if args.certify:
        row += (f" {certified:>4}/{ok:<4} | "
                f"{_fmt(max(cratios) if cratios else None, '.3f', 14)} |")
    if ref is not None:
        w = min(s_.cone[1] - s_.cone[0] for s_ in ref.steps)
        REFERENCES.append(
            f"{name}: robust greedy {greedy * 1e3:.3f} mm; certified greedy (hardened, margin 0) "
            f"{ref.total_slip() * 1e3:.3f} mm = {ref.total_slip() / greedy:.4f}x, its narrowest "
            f"sound cone {math.degrees(w):.4f} deg wide (a margin of at most "
            f"{math.degrees(w) / 2:.4f} deg there)")
    return row


REFERENCES: list[str] = []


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
    ap.add_argument("--no-harden", action="store_true", help="plan as `plan --no-harden`")
    ap.add_argument("--certify", action="store_true",
                    help="certify every plan (box vertices + 32 draws, as `plan` does) and "
                    "compare with the certified greedy reference")
    ap.add_argument("--per-seed", action="store_true", help="also print one row per seed")
    ap.add_argument("--cold-runs", type=int, default=3, help="0 skips the start-up table")
    ap.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    args = ap.parse_args(argv)
    print(f"{args.planner}, margin {args.margin_deg:g} deg, time limit {args.time_limit:g} s, "
          f"{args.seeds} seeds{', --no-harden' if args.no_harden else ''}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    head = (f"| {'scenario':<24} | success | median s | {'max s':>6} | {'slip/greedy':>12} | "
            f"{'worst':>9} | margin deg |")
    widths = [26, 9, 10, 8, 14, 11, 12]
    if args.certify:
        head += " certified | x cert. greedy |"
        widths += [11, 16]
    print(head)
    print("|" + "|".join("-" * w for w in widths) + "|")
    per_seed: list[str] | None = [] if args.per_seed else None
    for name in args.scenarios:
        print(planning_row(name, args, per_seed), flush=True)
    print("slip/greedy: median and worst ratio of a plan's in-hand slip to the robust greedy "
          "plan's; margin: the least margin (deg) over all plans, in the sound cone at the "
          "planned states" + ("; x cert. greedy: the worst ratio to the certified greedy "
                              "reference" if args.certify else ""))
    for line in REFERENCES:
        print(line)
    if per_seed:
        print()
        print(f"| {'scenario':<24} | seed | slip mm  | {'s':>6} | slip/greedy | x cert. gr | "
              f"margin deg | certified |")
        print("|" + "|".join("-" * w for w in (26, 6, 10, 8, 13, 12, 12, 11)) + "|")
        for row in per_seed:
            print(row)
    if args.cold_runs > 0:
        print()
        print(f"| {'plan s1-single-pivot':<26} | median s | {'max s':>6} | {'x warm':>8} |")
        print("|" + "|".join("-" * w for w in (28, 10, 8, 10)) + "|")
        for row in start_rows(args.cold_runs):
            print(row, flush=True)


if __name__ == "__main__":
    main()
