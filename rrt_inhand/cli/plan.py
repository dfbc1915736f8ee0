"""``rrt-inhand plan SCENARIO --out P.json [...]``: plan a reorientation and export it."""

from __future__ import annotations

import argparse
import math
import sys

from rrt_inhand.cli._args import (
    EXIT_OK,
    MAX_ITERATIONS,
    MAX_TIME_LIMIT_S,
    add_robust_method,
    bounded,
    check_distinct,
    integer,
    output_path,
    progress,
    seed,
)

MAX_MARGIN_DEG = 45.0


def register(sub) -> None:
    s = sub.add_parser("plan", help="plan a reorientation and export it")
    s.add_argument("scenario", help="scenario .toml file or built-in name")
    s.add_argument("--out", required=True, type=output_path(".json"), help="plan JSON file to write")
    s.add_argument("--csv", type=output_path(".csv"), help="also write the world waypoint table (CSV)")
    s.add_argument("--tree", type=output_path(".json"), help="also write the search tree (JSON)")
    s.add_argument("--graph", type=output_path(".json", ".graphml"),
                   help="also write the contact-mode graph (.json or .graphml)")
    s.add_argument("--html", type=output_path(".html"),
                   help="also write a self-contained meshcat page of plan and tree")
    s.add_argument("--planner", choices=("rrt", "kpiece", "est", "greedy", "multimode"),
                   default="rrt", help="OMPL RRT (default; multi-mode when the task names an "
                   "end mode), KPIECE1, EST, the paper's greedy planner, or greedy multi-mode")
    s.add_argument("--naive", action="store_true", help="plan with the nominal cone")
    add_robust_method(s)
    s.add_argument("--seed", type=seed, default=0, help="random seed, 0 to 2^32-1")
    s.add_argument("--time-limit", type=bounded(0.0, MAX_TIME_LIMIT_S, lo_open=True, what=" s"),
                   default=None, help="seconds (default 10, 60 with --robust-method box)")
    s.add_argument("--iterations", type=integer(1, MAX_ITERATIONS), default=None,
                   help="iteration limit")
    s.add_argument("--margin-deg", type=_margin_deg, default=None,
                   help="keep every direction this far inside both edges of its cone (deg, "
                   "in [0, 45); default 0.25 for the OMPL planners, 0 for greedy and multimode)")
    s.add_argument("--no-harden", action="store_true",
                   help="OMPL planners: skip re-aiming the robust plan so that it also keeps the "
                        "mode open loop at the box vertices (less slip, "
                        "usually not certified)")
    s.set_defaults(func=run)


_margin_range = bounded(-math.inf, math.inf)


def _margin_deg(text: str) -> float:
    """``--margin-deg``: a finite number in [0, 45)."""
    v = _margin_range(text)
    if not 0.0 <= v < MAX_MARGIN_DEG:
        raise argparse.ArgumentTypeError(f"{text} is outside [0, {MAX_MARGIN_DEG:g}) deg")
    return v


def _make_planner(args):
    from rrt_inhand.planning.greedy import GreedyPlanner

    inset = math.radians(args.margin_deg) if args.margin_deg is not None else None
    if args.planner == "greedy":
        return GreedyPlanner(edge_inset=inset or 0.0)
    if args.planner == "multimode":
        from rrt_inhand.planning.multimode import MultiModePlanner

        return MultiModePlanner(edge_inset=inset or 0.0)
    from rrt_inhand.planning.rrt import DEFAULT_MARGIN, RRTPlanner

    # box cones cost ~17 ms a query on S1 (vertex cones ~0.05 ms): give the search more time
    limit = args.time_limit if args.time_limit is not None else (
        60.0 if args.robust_method == "box" else 10.0)
    return RRTPlanner(algorithm=args.planner, seed=args.seed, time_limit=limit,
                      max_iterations=args.iterations,
                      margin=DEFAULT_MARGIN if inset is None else inset,
                      harden=not args.no_harden)


def run(args) -> int:
    from rrt_inhand.errors import UsageError
    from rrt_inhand.formats.plan import Plan
    from rrt_inhand.formats.scenario import load_scenario
    from rrt_inhand.planning.problem import PlanningProblem

    check_distinct([args.out, args.csv, args.tree, args.graph, args.html], [args.scenario])
    if args.tree and args.planner in ("greedy", "multimode"):
        raise UsageError(f"--tree: the {args.planner} planner builds no search tree")
    scn = load_scenario(args.scenario)
    problem = PlanningProblem(scn, robust=False if args.naive else None,
                              robust_method=args.robust_method)
    planner = _make_planner(args)
    print(f"planning {scn.name} ({'robust' if problem.robust else 'nominal'} cones, "
          f"{args.planner}) {math.degrees(scn.task.start_angle):.1f} -> "
          f"{math.degrees(scn.task.goal_angle):.1f} deg", file=sys.stderr)
    result = planner.solve(problem, progress=progress("planning"))
    plan: Plan = result if isinstance(result, Plan) else result.plan
    if problem.robust and scn.is_uncertain:
        from rrt_inhand.planning.certify import stamp

        stamp(plan)  # stats.certified: worst-case margins and open-loop rollouts over the box
    graph = getattr(result, "graph", None)
    if args.graph and graph is None:
        raise UsageError("--graph: this plan has no mode graph")
    plan.save(args.out)
    written = [args.out]
    if args.csv:
        plan.save_csv(args.csv)
        written.append(args.csv)
    tree = getattr(result, "tree", None)
    if args.tree:
        tree.save(args.tree)
        written.append(args.tree)
    if args.graph:
        graph.save(args.graph)
        written.append(args.graph)
    if args.html:
        from viz.html import write_plan_html

        write_plan_html(args.html, plan, tree)
        written.append(args.html)
    print_summary(plan)
    print("wrote " + ", ".join(str(w) for w in written), file=sys.stderr)
    return EXIT_OK


def print_summary(plan) -> None:
    """The plan's summary table on stdout (also ``rrt-inhand show``)."""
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
    if "certified" in s:
        m = s.get("worst_case_margin_deg")
        rows.append(("certified", f"{'yes' if s['certified'] else 'no'} (worst-case margin "
                                  f"{'-' if m is None else f'{m:.4f}'} deg, "
                                  f"{s.get('certify_rollouts', 0)} box points rolled out)"))
    if "planning_time_s" in s:
        rows.append(("planning time s", f"{s['planning_time_s']:.3f}"))
    if "seed" in s:
        rows.append(("seed", str(s["seed"])))
    w = max(len(r[0]) for r in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
