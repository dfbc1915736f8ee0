"""``rrt-inhand execute P.json [--robot ...]``: stream a plan to a robot and report."""

from __future__ import annotations

import math
import sys

from rrt_inhand.cli._args import (
    EXIT_MODE_BROKEN,
    EXIT_OK,
    EXIT_ROBOT,
    MAX_ACCEL,
    MAX_RATE_HZ,
    MAX_SPEED,
    bounded,
    check_distinct,
    length_m,
    output_path,
)
from rrt_inhand.formats.limits import DEFAULT_MAX_ACCEL, DEFAULT_MAX_SPEED, DEFAULT_RATE_HZ


def register(sub) -> None:
    s = sub.add_parser("execute", help="stream a plan to a robot (MuJoCo-simulated by default)")
    s.add_argument("plan")
    s.add_argument("--robot", default="sim", help="sim (default), kinematic or tcp://HOST:PORT")
    s.add_argument("--report", type=output_path(".json"), help="write the execution report (JSON)")
    s.add_argument("--render", type=output_path(".html"),
                   help="write a meshcat page of the executed motion (sim)")
    s.add_argument("--true-grasp", type=length_m, nargs=2, metavar=("X", "Y"),
                   help="simulated object's real grasp centre, object frame (m)")
    s.add_argument("--true-com", type=length_m, nargs=2, metavar=("X", "Y"),
                   help="simulated object's real CoM, object frame (m)")
    s.add_argument("--true-mass", type=bounded(0.0, 100.0, lo_open=True, what=" kg"),
                   help="simulated object's real mass (kg)")
    s.add_argument("--true-friction", action="append", metavar="NAME=MU",
                   help="real friction of a surface/corner (or 'grasp'); repeatable")
    s.add_argument("--rate", type=bounded(1.0, MAX_RATE_HZ, what=" Hz"), default=DEFAULT_RATE_HZ,
                   help="setpoint rate (Hz, 1 to 2000)")
    s.add_argument("--max-speed", type=bounded(0.0, MAX_SPEED, lo_open=True, what=" m/s"),
                   default=DEFAULT_MAX_SPEED, help="m/s")
    s.add_argument("--max-accel", type=bounded(0.0, MAX_ACCEL, lo_open=True, what=" m/s^2"),
                   default=DEFAULT_MAX_ACCEL, help="m/s^2")
    s.set_defaults(func=run)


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


def _true_options(args) -> dict:
    from rrt_inhand.errors import UsageError

    options: dict = {}
    if args.robot != "sim":
        if any(v is not None for v in (args.true_grasp, args.true_com, args.true_mass,
                                       args.true_friction)):
            raise UsageError("--true-grasp/--true-com/--true-mass/--true-friction only apply "
                             "to --robot sim")
        return options
    for key, val in (("true_grasp", args.true_grasp), ("true_com", args.true_com),
                     ("true_mass", args.true_mass)):
        if val is not None:
            options[key] = tuple(val) if isinstance(val, list) else val
    if args.true_friction:
        fr = {}
        for item in args.true_friction:
            name, _, mu = item.partition("=")
            try:
                v = float(mu)
            except ValueError:
                raise UsageError(f"--true-friction: expected NAME=MU, got {item!r}") from None
            if not (math.isfinite(v) and 0.0 <= v <= 10.0):
                raise UsageError(f"--true-friction {item!r}: expected a friction in [0, 10]")
            fr[name] = v
        options["true_friction"] = fr
    return options


def run(args) -> int:
    from rrt_inhand.errors import RobotError, UsageError
    from rrt_inhand.execution import execute, open_driver
    from rrt_inhand.formats.files import atomic_write
    from rrt_inhand.formats.plan import load_plan

    check_distinct([args.report, args.render], [args.plan])
    plan = load_plan(args.plan)
    options = _true_options(args)
    try:
        driver = open_driver(args.robot, **options)
    except ValueError as exc:
        raise UsageError(f"--robot: {exc}") from None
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
            raise UsageError("--render: this robot reports no object pose to draw")
        from viz.html import write_plan_html

        write_plan_html(args.render, _executed_plan_dict(plan, observations))
    _print_report(report)
    if report.outcome == "mode_broken":
        return EXIT_MODE_BROKEN
    return EXIT_OK if report.ok else EXIT_ROBOT


def _print_report(report) -> None:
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
