"""Benchmark: planner success rate and planning time over seeds, printed as a table.

Run: ``python bench/bench_planning.py [--seeds 20] [--time-limit 10] [--planner rrt]``.
Targets: S1 and S2 robust 100 %, median <= 1 s; the goal-grasp variant >= 95 %, median <= 5 s
(issue 3); M1 and m2 (multi-mode) >= 95 %, median <= 5 s (issue 4). Time is wall-clock per solve,
including the greedy reference that sets the slip
budget.
"""

from __future__ import annotations

import argparse
import statistics
import time

from rrt_inhand import GreedyPlanner, NoPlanFound, PlanningProblem, load_scenario
from rrt_inhand.planning.multimode import MultiModePlanner
from rrt_inhand.planning.rrt import RRTPlanner

SCENARIOS = ("s1-single-pivot", "s2-two-point", "s2-goal-grasp", "m1-pivot-then-lean",
             "m2-edge-pivot-onto-table")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--planner", default="rrt", choices=("rrt", "kpiece", "est"))
    ap.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    args = ap.parse_args(argv)
    print(f"| {'scenario':<18} | {'planner':<7} | {'success':>8} | {'median s':>8} | "
          f"{'max s':>6} | {'slip / greedy':>13} | {'least margin deg':>16} |")
    print("|" + "|".join("-" * w for w in (20, 9, 10, 10, 8, 15, 18)) + "|")
    for name in args.scenarios:
        scn = load_scenario(name)
        problem = PlanningProblem(scn)
        try:
            greedy = GreedyPlanner().solve(problem).total_slip()
        except NoPlanFound:  # multi-mode tasks: the greedy multi-mode planner is the reference
            greedy = MultiModePlanner().solve(problem).plan.total_slip()
        times, ratios, margins, ok = [], [], [], 0
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            try:
                res = RRTPlanner(algorithm=args.planner, seed=seed,
                                 time_limit=args.time_limit).solve(problem)
            except NoPlanFound:
                times.append(time.perf_counter() - t0)
                continue
            times.append(time.perf_counter() - t0)
            ok += 1
            ratios.append(res.plan.total_slip() / greedy)
            margins.append(res.plan.least_margin() * 57.29577951308232)
        print(f"| {name:<18} | {args.planner:<7} | {ok:>3}/{args.seeds:<4} | "
              f"{statistics.median(times):>8.2f} | {max(times):>6.2f} | "
              f"{(max(ratios) if ratios else float('nan')):>13.2f} | "
              f"{(statistics.median(margins) if margins else float('nan')):>16.3f} |")
    print("slip / greedy: the largest ratio of a plan's in-hand slip to the robust greedy plan's;"
          " least margin: median over plans")


if __name__ == "__main__":
    main()
