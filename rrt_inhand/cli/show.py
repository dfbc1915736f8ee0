"""``rrt-inhand show P.json [--steps]``: summary table of a plan (and every step)."""

from __future__ import annotations

import math

from rrt_inhand.cli._args import EXIT_OK
from rrt_inhand.formats.angles import cone_deg, direction_deg


def register(sub) -> None:
    s = sub.add_parser("show", help="summarise a plan file")
    s.add_argument("plan")
    s.add_argument("--steps", action="store_true", help="also print every step")
    s.set_defaults(func=run)


def run(args) -> int:
    from rrt_inhand.cli.plan import print_summary
    from rrt_inhand.formats.plan import load_plan

    plan = load_plan(args.plan)
    print_summary(plan)
    if args.steps:
        print(f"{'#':>4} {'angle deg':>10} {'grasp x mm':>11} {'grasp y mm':>11} "
              f"{'dir deg':>9} {'cone lo':>9} {'cone hi':>9} {'margin':>8}")
        for i, st in enumerate(plan.steps):
            lo, hi = cone_deg(*st.cone)
            print(f"{i:>4} {math.degrees(st.angle):>10.3f} {st.grasp[0] * 1e3:>11.3f} "
                  f"{st.grasp[1] * 1e3:>11.3f} {direction_deg(st.theta, lo, hi):>9.3f} {lo:>9.3f} "
                  f"{hi:>9.3f} {math.degrees(st.margin):>8.4f}")
    return EXIT_OK
