"""The ``rrt-inhand`` command line.

Exit codes: 0 success, 2 bad input (scenario, plan file, arguments), 3 no plan found,
4 robot fault, 5 contact mode broken during execution, 1 anything unexpected.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Callable, Sequence

from contact_modes import (
    linear_motion_cone,
    motion_cone_result,
    robust_motion_cone_result,
)

from .errors import (
    ModeBroken,
    ModeError,
    NoPlanFound,
    PlanFormatError,
    RobotError,
    RrtInhandError,
    ScenarioError,
)
from .scenario_io import builtin_scenarios, load_scenario

EXIT_OK, EXIT_ERROR, EXIT_INPUT, EXIT_NO_PLAN, EXIT_ROBOT, EXIT_MODE_BROKEN = 0, 1, 2, 3, 4, 5


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # argparse's own errors: one line, exit 2
        self.print_usage(sys.stderr)
        print(f"rrt-inhand: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_INPUT)


def _progress(label: str) -> Callable[[int, int], None]:
    """A stderr progress line, redrawn in place on a terminal, sparse otherwise."""
    tty = sys.stderr.isatty()

    def cb(i: int, n: int) -> None:
        if tty:
            print(f"\r{label}: {i}/{n}", end="" if i < n else "\n", file=sys.stderr, flush=True)
        elif i == n or i % max(1, n // 10) == 0:
            print(f"{label}: {i}/{n}", file=sys.stderr, flush=True)

    return cb


# ------------------------------------------------------------------------------------------
# scenarios, cone
# ------------------------------------------------------------------------------------------

def cmd_scenarios(args) -> int:
    names = builtin_scenarios()
    width = max(len(n) for n in names)
    for n, desc in names.items():
        print(f"{n:<{width}}  {desc}")
    return EXIT_OK


def _cone_entry(res) -> dict:
    c = res.cone if hasattr(res, "cone") else res
    if c is None:
        out = {"feasible": False, "cone_deg": None}
        if hasattr(res, "reason"):
            out["reason"] = res.reason
        return out
    lo, hi = c.degrees()
    return {"feasible": True, "cone_deg": [round(lo, 6), round(hi, 6)]}


def cone_query(scn, angle_deg: float | None = None, grasp=None,
               robust_method: str = "vertex") -> dict:
    """The ``cone`` query's JSON object (INTERFACES.md)."""
    a = math.radians(angle_deg) if angle_deg is not None else scn.task.start_angle
    g = scn.grasp.position if grasp is None else (float(grasp[0]), float(grasp[1]))
    out = {"angle_deg": round(math.degrees(a), 9), "grasp": [g[0], g[1]],
           "nominal": _cone_entry(motion_cone_result(scn, a, g)),
           "linear": _cone_entry(linear_motion_cone(scn, a, g))}
    if scn.is_uncertain:
        out["robust"] = _cone_entry(robust_motion_cone_result(scn, a, g, method=robust_method))
        out["robust"]["method"] = robust_method
    return out


def cmd_cone(args) -> int:
    scn = load_scenario(args.scenario)
    q = cone_query(scn, args.angle_deg, args.grasp, args.robust_method)
    if args.json:
        print(json.dumps(q))
        return EXIT_OK
    print(f"{scn.name} at {q['angle_deg']:.3f} deg, grasp ({q['grasp'][0]:.4f}, "
          f"{q['grasp'][1]:.4f}) m")
    print(f"{'cone':<9} {'feasible':<9} {'lo deg':>10} {'hi deg':>10} {'width deg':>10}")
    for k in ("nominal", "linear", "robust"):
        if k not in q:
            continue
        e = q[k]
        if e["feasible"]:
            lo, hi = e["cone_deg"]
            print(f"{k:<9} {'yes':<9} {lo:>10.3f} {hi:>10.3f} {hi - lo:>10.3f}")
        else:
            print(f"{k:<9} {'no':<9} {'-':>10} {'-':>10} {'-':>10}  {e.get('reason', '')}")
    return EXIT_OK


# ------------------------------------------------------------------------------------------
# plan, show
# ------------------------------------------------------------------------------------------

def _make_planner(args):
    from .greedy import GreedyPlanner

    if args.planner == "greedy":
        return GreedyPlanner()
    from .rrt import RRTPlanner

    return RRTPlanner(algorithm=args.planner, seed=args.seed, time_limit=args.time_limit,
                      max_iterations=args.iterations)


def cmd_plan(args) -> int:
    from .plan import Plan
    from .problem import PlanningProblem

    scn = load_scenario(args.scenario)
    problem = PlanningProblem(scn, robust=False if args.naive else None,
                              robust_method=args.robust_method)
    planner = _make_planner(args)
    print(f"planning {scn.name} ({'robust' if problem.robust else 'nominal'} cones, "
          f"{args.planner}) {math.degrees(scn.task.start_angle):.1f} -> "
          f"{math.degrees(scn.task.goal_angle):.1f} deg", file=sys.stderr)
    result = planner.solve(problem, progress=_progress("planning"))
    plan: Plan = result if isinstance(result, Plan) else result.plan
    plan.save(args.out)
    written = [args.out]
    if args.csv:
        plan.save_csv(args.csv)
        written.append(args.csv)
    tree = getattr(result, "tree", None)
    if args.tree:
        if tree is None:
            raise RrtInhandError(f"--tree: the {args.planner} planner builds no search tree")
        tree.save(args.tree)
        written.append(args.tree)
    if getattr(args, "graph", None):
        graph = getattr(result, "graph", None)
        if graph is None:
            raise RrtInhandError("--graph: this plan has no mode graph")
        graph.save(args.graph)
        written.append(args.graph)
    if args.html:
        from viz.html import write_plan_html

        write_plan_html(args.html, plan, tree)
        written.append(args.html)
    _print_summary(plan)
    print("wrote " + ", ".join(str(w) for w in written), file=sys.stderr)
    return EXIT_OK


def _print_summary(plan) -> None:
    s = plan.stats
    rows = [
        ("scenario", plan.scenario.name),
        ("cones", "robust" if plan.robust else "nominal"),
        ("planner", s.get("planner", "?")),
        ("modes", " -> ".join(seg.mode.label() for seg in plan.segments)),
        ("angle deg", f"{math.degrees(plan.start.angle):.2f} -> "
                      f"{math.degrees(plan.final.angle):.2f}"),
        ("grasp mm", f"({plan.start.grasp[0] * 1e3:.2f}, {plan.start.grasp[1] * 1e3:.2f}) -> "
                     f"({plan.final.grasp[0] * 1e3:.2f}, {plan.final.grasp[1] * 1e3:.2f})"),
        ("steps", str(len(plan.steps))),
        ("in-hand slip mm", f"{plan.total_slip() * 1e3:.3f}"),
        ("least margin deg", f"{math.degrees(plan.least_margin()):.4f}"),
    ]
    if "planning_time_s" in s:
        rows.append(("planning time s", f"{s['planning_time_s']:.3f}"))
    if "seed" in s:
        rows.append(("seed", str(s["seed"])))
    w = max(len(r[0]) for r in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")


def cmd_show(args) -> int:
    from .plan import load_plan

    plan = load_plan(args.plan)
    _print_summary(plan)
    if args.steps:
        print(f"{'#':>4} {'angle deg':>10} {'grasp x mm':>11} {'grasp y mm':>11} "
              f"{'dir deg':>9} {'cone lo':>9} {'cone hi':>9} {'margin':>8}")
        for i, st in enumerate(plan.steps):
            lo, hi = (math.degrees(x) for x in st.cone)
            print(f"{i:>4} {math.degrees(st.angle):>10.3f} {st.grasp[0] * 1e3:>11.3f} "
                  f"{st.grasp[1] * 1e3:>11.3f} {math.degrees(st.theta):>9.3f} {lo:>9.3f} "
                  f"{hi:>9.3f} {math.degrees(st.margin):>8.4f}")
    return EXIT_OK


# ------------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="rrt-inhand", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)

    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=cmd_scenarios)

    s = sub.add_parser("cone", help="motion cones at one state (INTERFACES.md cone query)")
    s.add_argument("scenario", help="scenario .toml file or built-in name")
    s.add_argument("--angle-deg", type=float, default=None, help="object angle (deg)")
    s.add_argument("--grasp", type=float, nargs=2, metavar=("X", "Y"), default=None,
                   help="in-hand grasp centre, object frame (m)")
    s.add_argument("--robust-method", choices=("vertex", "box"), default="vertex",
                   help="vertex rule (paper eq. 13, default) or conservative box worst case")
    s.add_argument("--json", action="store_true", help="print the JSON object")
    s.set_defaults(func=cmd_cone)

    s = sub.add_parser("plan", help="plan a reorientation and export it")
    s.add_argument("scenario", help="scenario .toml file or built-in name")
    s.add_argument("--out", required=True, help="plan JSON file to write")
    s.add_argument("--csv", help="also write the world waypoint table (CSV)")
    s.add_argument("--tree", help="also write the search tree (JSON)")
    s.add_argument("--graph", help="also write the contact-mode graph (JSON or .graphml)")
    s.add_argument("--html", help="also write a self-contained meshcat page of plan and tree")
    s.add_argument("--planner", choices=("rrt", "kpiece", "est", "greedy"), default="rrt")
    s.add_argument("--naive", action="store_true", help="plan with the nominal cone")
    s.add_argument("--robust-method", choices=("vertex", "box"), default="vertex")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--time-limit", type=float, default=10.0, help="seconds (default 10)")
    s.add_argument("--iterations", type=int, default=None, help="iteration limit")
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("show", help="summarise a plan file")
    s.add_argument("plan")
    s.add_argument("--steps", action="store_true", help="also print every step")
    s.set_defaults(func=cmd_show)

    for register in _EXTENSIONS:
        register(sub)
    return p


# Sub-commands contributed by other modules of this package: functions (subparsers) -> None.
_EXTENSIONS: list[Callable] = []


def _load_extensions() -> None:
    from . import cli_ext

    _EXTENSIONS[:] = cli_ext.EXTENSIONS


def main(argv: Sequence[str] | None = None) -> int:
    _load_extensions()
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code = args.func(args)
    except (ScenarioError, PlanFormatError) as exc:
        print(f"rrt-inhand: error: {exc}", file=sys.stderr)
        code = EXIT_INPUT
    except NoPlanFound as exc:
        where = (f" (blocked at {math.degrees(exc.blocking_angle):.2f} deg)"
                 if exc.blocking_angle is not None else "")
        print(f"rrt-inhand: no plan: {exc}{where}", file=sys.stderr)
        code = EXIT_NO_PLAN
    except ModeBroken as exc:
        print(f"rrt-inhand: contact mode broken: {exc}", file=sys.stderr)
        code = EXIT_MODE_BROKEN
    except RobotError as exc:
        print(f"rrt-inhand: robot fault: {exc}", file=sys.stderr)
        code = EXIT_ROBOT
    except (ModeError, RrtInhandError, OSError) as exc:
        print(f"rrt-inhand: error: {exc}", file=sys.stderr)
        code = EXIT_INPUT
    except KeyboardInterrupt:
        print("rrt-inhand: interrupted", file=sys.stderr)
        code = 130
    return code


def entry() -> None:
    """Console-script entry: run, flush, and skip OMPL's nanobind leak report at exit."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
