"""rrt-inhand: plan, view, export, simulate and execute robust in-hand pivoting with extrinsic contacts.

Exit codes: 0 success, 2 bad input (scenario, plan file, arguments), 3 no plan found,
4 robot fault, 5 contact mode broken during execution, 1 anything unexpected.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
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
    if args.planner == "multimode":
        from .multimode import MultiModePlanner

        return MultiModePlanner()
    from .rrt import RRTPlanner

    # box cones cost ~17 ms a query on S1 (vertex cones ~0.05 ms): give the search more time
    limit = args.time_limit if args.time_limit is not None else (
        60.0 if args.robust_method == "box" else 10.0)
    return RRTPlanner(algorithm=args.planner, seed=args.seed, time_limit=limit,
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
# execute, robot-server
# ------------------------------------------------------------------------------------------

def _executed_plan_dict(plan, observations) -> dict:
    """A plan-shaped dict of the observed execution (for drawing it like a plan)."""
    d = plan.to_dict()
    planned = plan.steps
    steps = []
    for k, (gw, obs) in enumerate(observations[:-1]):
        nxt = observations[k + 1][0]
        near = min(planned, key=lambda s: abs(s.angle - obs.angle))
        steps.append({"angle": obs.angle, "grasp": list(obs.grasp),
                      "gripper_delta": [nxt[0] - gw[0], nxt[1] - gw[1]],
                      "cone": list(near.cone), "gripper_world": list(gw)})
    gw, obs = observations[-1]
    d["segments"] = [{"mode": d["segments"][0]["mode"], "steps": steps}]
    d["final"] = {"angle": obs.angle, "grasp": list(obs.grasp), "gripper_world": list(gw)}
    d["start"] = {"angle": steps[0]["angle"], "grasp": steps[0]["grasp"],
                  "gripper_world": steps[0]["gripper_world"]}
    return d


def cmd_execute(args) -> int:
    from .executor import execute, open_driver
    from .plan import atomic_write, load_plan

    plan = load_plan(args.plan)
    options = {}
    if args.robot == "sim":
        for key, val in (("true_grasp", args.true_grasp), ("true_com", args.true_com),
                         ("true_mass", args.true_mass)):
            if val is not None:
                options[key] = tuple(val) if isinstance(val, list) else val
        if args.true_friction:
            fr = {}
            for item in args.true_friction:
                name, _, mu = item.partition("=")
                try:
                    fr[name] = float(mu)
                except ValueError:
                    raise RrtInhandError(f"--true-friction: expected NAME=MU, got {item!r}") from None
            options["true_friction"] = fr
    elif any(v is not None for v in (args.true_grasp, args.true_com, args.true_mass)):
        raise RrtInhandError("--true-grasp/--true-com/--true-mass only apply to --robot sim")
    try:
        driver = open_driver(args.robot, **options)
    except ValueError as exc:
        raise RrtInhandError(f"--robot: {exc}") from None
    observations = []
    tty = sys.stderr.isatty()

    def progress(p) -> None:
        if p.state.obj is not None:
            observations.append((p.state.p_world_gripper, p.state.obj))
        if p.index == p.total or p.index % max(1, p.total // 10) < 25:
            gap = "-" if p.max_gap is None else f"{p.max_gap * 1e3:.2f}"
            slip = "-" if p.max_slip is None else f"{p.max_slip * 1e3:.2f}"
            lead = "\r" if tty else ""
            print(f"{lead}executing: {p.index}/{p.total}  t={p.t:.2f} s  "
                  f"gap {gap} mm  contact slip {slip} mm", end="" if tty else "\n",
                  file=sys.stderr, flush=True)

    print(f"executing {args.plan} on {args.robot}", file=sys.stderr)
    try:
        report = execute(plan, None, driver, rate_hz=args.rate, max_speed=args.max_speed,
                         max_accel=args.max_accel, progress=progress)
    except RobotError as exc:
        if tty:
            print(file=sys.stderr)
        rep = getattr(exc, "report", None)
        if args.report and rep is not None:
            atomic_write(args.report, rep.to_json() + "\n")
        raise
    finally:
        driver.close()
    if tty:
        print(file=sys.stderr)
    if args.report:
        atomic_write(args.report, report.to_json() + "\n")
    if args.render:
        if len(observations) < 2:
            raise RrtInhandError("--render: this robot reports no object pose to draw")
        from viz.html import write_plan_html

        write_plan_html(args.render, _executed_plan_dict(plan, observations))

    def mm(v):
        return "-" if v is None else f"{v * 1e3:.3f}"

    rows = [("outcome", report.outcome), ("reason", report.reason or "-"),
            ("setpoints", f"{report.setpoints_sent}/{report.setpoints_total}"),
            ("duration s", f"{report.trajectory_duration:.2f}"),
            ("max contact gap mm", mm(report.max_gap)),
            ("max contact slip mm", mm(report.max_slip)),
            ("final angle error deg", "-" if report.angle_error is None
             else f"{math.degrees(report.angle_error):.3f}"),
            ("grasp error vs plan mm", mm(report.grasp_error))]
    for c in report.contacts:
        rows.append((f"contact {c.label}", f"gap {c.max_gap * 1e3:.3f} mm, slip "
                     f"{c.max_slip * 1e3:.3f} mm, travel {c.travel * 1e3:.2f} mm "
                     f"(planned {c.planned_travel * 1e3:.2f})"))
    w = max(len(r[0]) for r in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
    if report.outcome == "mode_broken":
        return EXIT_MODE_BROKEN
    return EXIT_OK if report.ok else EXIT_ROBOT


def cmd_reproduce(args) -> int:
    from .reproduce import reproduce

    t0 = time.perf_counter()

    def log(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    reproduce(args.out, quick=args.quick, log=log)
    print(f"wrote {args.out}/report.md and {args.out}/results.json", file=sys.stderr)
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
    s.add_argument("--planner", choices=("rrt", "kpiece", "est", "greedy", "multimode"),
                   default="rrt", help="OMPL RRT (default; multi-mode when the task names an "
                   "end mode), KPIECE1, EST, the paper's greedy planner, or greedy multi-mode")
    s.add_argument("--naive", action="store_true", help="plan with the nominal cone")
    s.add_argument("--robust-method", choices=("vertex", "box"), default="vertex")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--time-limit", type=float, default=None,
                   help="seconds (default 10, 60 with --robust-method box)")
    s.add_argument("--iterations", type=int, default=None, help="iteration limit")
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("show", help="summarise a plan file")
    s.add_argument("plan")
    s.add_argument("--steps", action="store_true", help="also print every step")
    s.set_defaults(func=cmd_show)

    s = sub.add_parser("execute", help="stream a plan to a robot (MuJoCo-simulated by default)")
    s.add_argument("plan")
    s.add_argument("--robot", default="sim", help="sim (default), kinematic or tcp://HOST:PORT")
    s.add_argument("--report", help="write the execution report (JSON)")
    s.add_argument("--render", help="write a meshcat page of the executed motion (sim)")
    s.add_argument("--true-grasp", type=float, nargs=2, metavar=("X", "Y"),
                   help="simulated object's real grasp centre, object frame (m)")
    s.add_argument("--true-com", type=float, nargs=2, metavar=("X", "Y"),
                   help="simulated object's real CoM, object frame (m)")
    s.add_argument("--true-mass", type=float, help="simulated object's real mass (kg)")
    s.add_argument("--true-friction", action="append", metavar="NAME=MU",
                   help="real friction of a surface/corner (or 'grasp'); repeatable")
    s.add_argument("--rate", type=float, default=250.0, help="setpoint rate (Hz)")
    s.add_argument("--max-speed", type=float, default=0.01, help="m/s")
    s.add_argument("--max-accel", type=float, default=0.1, help="m/s^2")
    s.set_defaults(func=cmd_execute)

    s = sub.add_parser("reproduce", help="the paper's experiments in simulation, as a report")
    s.add_argument("--out", required=True, help="directory for report.md, results.json, PNGs")
    s.add_argument("--quick", action="store_true", help="every section at reduced size")
    s.set_defaults(func=cmd_reproduce)

    # listed for --help; main() hands "robot-server ..." to rrt_inhand.executor.server.main
    sub.add_parser("robot-server", help="reference robot-side server (docs/protocol.md); "
                   "rrt-inhand robot-server --help for its options")

    for register in _EXTENSIONS:
        register(sub)
    return p


# Sub-commands contributed by other modules of this package: functions (subparsers) -> None.
_EXTENSIONS: list[Callable] = []


def _load_extensions() -> None:
    from . import cli_ext

    _EXTENSIONS[:] = cli_ext.EXTENSIONS


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["robot-server"]:
        # the server parses its own options (argparse cannot pass "--backend ..." through)
        from .executor import server

        return server.main(argv[1:])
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
