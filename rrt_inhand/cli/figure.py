"""``rrt-inhand figure KIND SCENARIO-or-PLAN --out F.png``: the paper's Figs. 4-7 from the model.

:mod:`viz` (matplotlib) is imported only when the command runs.
"""

from __future__ import annotations

import math
import sys

from rrt_inhand.cli._args import add_state_options, check_distinct, integer, output_path
from rrt_inhand.errors import UsageError

FIGURE_KINDS = ("wrench", "motion", "robust", "plan")
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


def register(sub) -> None:
    s = sub.add_parser(
        "figure", help="draw a paper-style figure: wrench / motion space, robust cone, or a plan",
        description="wrench, motion, robust: a scenario (built-in name or .toml) at one state "
                    "(paper Figs. 4-7); plan: a plan JSON file (trajectory, directions, cones).")
    s.add_argument("kind", choices=FIGURE_KINDS)
    s.add_argument("target", metavar="SCENARIO-or-PLAN",
                   help="scenario .toml file or built-in name; for 'plan' a plan JSON file")
    s.add_argument("--out", required=True, type=output_path(*FIGURE_SUFFIXES),
                   help="image file to write (.png, .pdf or .svg)")
    add_state_options(s)
    s.add_argument("--dpi", type=integer(10, 1200), default=150,
                   help="resolution of a .png (10 to 1200, default 150)")
    s.set_defaults(func=run)


def run(args) -> int:
    from rrt_inhand.formats.plan import load_plan
    from rrt_inhand.formats.scenario import check_state, load_scenario

    check_distinct([args.out], [args.target])
    if args.kind == "plan":
        if args.angle_deg is not None or args.grasp is not None:
            raise UsageError("--angle-deg and --grasp do not apply to 'figure plan' "
                             "(the plan gives its states)")
        plan = load_plan(args.target)
        from viz import figures

        fig = figures.plan_figure(plan)
    else:
        scn = load_scenario(args.target)
        if args.grasp is not None:
            check_state(scn, args.grasp)
        angle = None if args.angle_deg is None else math.radians(args.angle_deg)
        from viz import figures

        fig = figures.FIGURES[args.kind](scn, angle, args.grasp)
    figures.save_figure(fig, args.out, dpi=args.dpi)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0
