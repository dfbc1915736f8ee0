"""``rrt-inhand execute P.json [--robot ...]``: stream a plan to a robot and report."""

from __future__ import annotations

import math
import sys

from rrt_inhand.cli._args import (
    EXIT_INPUT,
    EXIT_MODE_BROKEN,
    EXIT_OK,
    EXIT_ROBOT,
    EXIT_TASK_MISSED,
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
    s.add_argument("--robot", default="sim",
                   help="sim (default), kinematic, tcp://HOST:PORT or franka://HOST")
    s.add_argument("--task-frame", metavar="FRAME.toml",
                   help="franka: where the plan's world sits in the robot base frame "
                        "(default: the built-in FR3 frame; docs/franka.md)")
    s.add_argument("--dry-run", action="store_true",
                   help="franka: map and check the trajectory, print it (JSON, base frame; "
                        "--report gets every sample) and exit without connecting")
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


# exit code of each outcome (README "Executing plans"); refused and fault are raised and mapped
# by rrt_inhand.cli (PlanRefused -> 2, RobotError -> 4)
EXIT_BY_OUTCOME = {"success": EXIT_OK, "unverified": EXIT_OK, "refused": EXIT_INPUT,
                   "fault": EXIT_ROBOT, "mode_broken": EXIT_MODE_BROKEN,
                   "task_missed": EXIT_TASK_MISSED}
_TRUE_FLAGS = {"true_grasp": "--true-grasp", "true_com": "--true-com",
               "true_mass": "--true-mass", "true_friction": "--true-friction"}


def _parse_friction(items: list[str]) -> dict[str, float]:
    from rrt_inhand.errors import UsageError

    fr = {}
    for item in items:
        name, eq, mu = item.partition("=")
        try:
            v = float(mu)
        except ValueError:
            v = math.nan
        if not eq or not name or not math.isfinite(v):
            raise UsageError(f"--true-friction: expected NAME=MU, got {item!r}")
        fr[name] = v
    return fr


def _true_options(args, scenario) -> dict:
    """The simulator's true-value options, checked against the plan's scenario."""
    from rrt_inhand.errors import UsageError
    from rrt_inhand.execution.inputs import check_true_values

    given = {k: getattr(args, k) for k in _TRUE_FLAGS if getattr(args, k) is not None}
    if not given:
        return {}
    if args.robot != "sim":
        raise UsageError("--true-grasp/--true-com/--true-mass/--true-friction only apply "
                         "to --robot sim")
    options = {k: tuple(v) if isinstance(v, list) and k != "true_friction" else v
               for k, v in given.items()}
    if "true_friction" in options:
        options["true_friction"] = _parse_friction(options["true_friction"])
    try:
        check_true_values(scenario, **options)
    except ValueError as exc:
        key, _, rest = str(exc).partition(": ")
        raise UsageError(f"{_TRUE_FLAGS.get(key, key)}: {rest}") from None
    return options


def _franka_options(args) -> dict:
    from rrt_inhand.errors import UsageError

    if not args.robot.startswith("franka://"):
        if args.task_frame or args.dry_run:
            raise UsageError("--task-frame and --dry-run only apply to --robot franka://HOST")
        return {}
    from rrt_inhand.execution.franka import load_task_frame

    return {"task_frame": load_task_frame(args.task_frame)}


def _progress_printer(observations: list):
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

    return progress, tty


def _write_report(path, report) -> None:
    from rrt_inhand.formats.files import atomic_write

    if path and report is not None:
        atomic_write(path, report.to_json() + "\n")


def _run_on(args, plan, driver, observations):
    """Execute on ``driver``; the report (a refusal or fault is written, then re-raised)."""
    from rrt_inhand.errors import PlanRefused, RobotError
    from rrt_inhand.execution import execute

    progress, tty = _progress_printer(observations)
    print(f"executing {args.plan} on {args.robot}", file=sys.stderr)
    try:
        return execute(plan, None, driver, rate_hz=args.rate, max_speed=args.max_speed,
                       max_accel=args.max_accel, progress=progress)
    except (RobotError, PlanRefused) as exc:
        _write_report(args.report, getattr(exc, "report", None))
        raise
    finally:
        if tty:
            print(file=sys.stderr)
        driver.close()


def run(args) -> int:
    from rrt_inhand.errors import UsageError
    from rrt_inhand.execution import open_driver
    from rrt_inhand.formats.plan import load_plan

    check_distinct([args.report, args.render], [args.plan])
    plan = load_plan(args.plan)
    options = _true_options(args, plan.scenario) | _franka_options(args)
    try:
        driver = open_driver(args.robot, **options)
    except ValueError as exc:
        raise UsageError(f"--robot: {exc}") from None
    if args.dry_run:
        return _dry_run(args, plan, driver)
    observations: list = []
    report = _run_on(args, plan, driver, observations)
    _write_report(args.report, report)
    if args.render:
        if len(observations) < 2:
            raise UsageError("--render: this robot reports no object pose to draw")
        from viz.html import write_plan_html

        write_plan_html(args.render, _executed_plan_dict(plan, observations))
    _print_report(report)
    if report.outcome == "unverified":
        print("rrt-inhand: note: this robot measures no object: the contact mode and the task "
              "were not verified", file=sys.stderr)
    elif report.outcome in ("mode_broken", "task_missed"):
        what = "contact mode broken" if report.outcome == "mode_broken" else "task missed"
        print(f"rrt-inhand: {what}: {report.reason}", file=sys.stderr)
    return EXIT_BY_OUTCOME[report.outcome]


def _dry_run(args, plan, driver) -> int:
    """Map and check the whole trajectory (``RobotError``: refused), print it, no robot."""
    import json

    from rrt_inhand.execution import trajectory_from_plan
    from rrt_inhand.formats.files import atomic_write

    traj = trajectory_from_plan(plan.to_dict(), rate_hz=args.rate, max_speed=args.max_speed,
                                max_accel=args.max_accel)
    mapped = driver.prepare(traj).to_dict()
    mapped["task_frame"] = driver.tf.to_dict()
    mapped["limits"] = driver.flimits.to_dict()
    mapped["duration"] = float(traj.duration)
    if args.report:
        atomic_write(args.report, json.dumps(mapped, indent=2) + "\n")
    samples = mapped.pop("samples")
    mapped["samples"] = len(samples)
    print(json.dumps(mapped, indent=2))
    return EXIT_OK


def _print_report(report) -> None:
    def mm(v):
        return "-" if v is None else f"{v * 1e3:.3f}"

    rows = [("outcome", report.outcome), ("reason", report.reason or "-"),
            ("setpoints", f"{report.setpoints_sent}/{report.setpoints_total}"),
            ("duration s", f"{report.trajectory_duration:.2f}"),
            ("max contact gap mm", mm(report.max_gap)),
            ("max contact slip mm", mm(report.max_slip)),
            ("final angle vs goal deg", "-" if report.goal_angle_error is None
             else f"{math.degrees(report.goal_angle_error):+.3f} (tolerance "
                  f"{math.degrees(report.goal_angle_tolerance):.3f})"),
            ("final angle vs plan deg", "-" if report.angle_error is None
             else f"{math.degrees(report.angle_error):+.3f}"),
            ("grasp error vs plan mm", mm(report.grasp_error))]
    for c in report.contacts:
        rows.append((f"contact {c.label}", f"gap {c.max_gap * 1e3:.3f} mm, slip "
                     f"{c.max_slip * 1e3:.3f} mm, travel {c.travel * 1e3:.2f} mm "
                     f"(planned {c.planned_travel * 1e3:.2f})"))
    w = max(len(r[0]) for r in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")
