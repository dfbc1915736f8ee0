"""``rrt-inhand franka-sim SCENARIO``: franky-sim's MuJoCo FR3 with the scenario in the scene.

Serves the libfranka protocol on a loopback address (the first free 127.x address, or
``--host``) with the scenario's object and environment placed by the task frame, the object in
the hand at the start pose, and the object state on UDP port 1339 of the same address (see
:mod:`rrt_inhand.execution.franka_sim`). Runs until Ctrl-C or SIGTERM (a clean stop, exit 0).
"""

from __future__ import annotations

import ipaddress

from rrt_inhand.cli._args import EXIT_OK


def _loopback(text: str) -> str:
    import argparse

    try:
        ip = ipaddress.IPv4Address(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an IPv4 address") from None
    if not ip.is_loopback:
        raise argparse.ArgumentTypeError(f"{text}: the simulator serves loopback (127.x) only")
    return text


def _lockstep(text: str) -> float:
    import argparse

    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not 0.0 <= v <= 100.0:
        raise argparse.ArgumentTypeError(f"--lockstep-ms must be a number in [0, 100], got "
                                         f"{text!r}")
    return v


def register(sub) -> None:
    s = sub.add_parser("franka-sim", help="simulated Franka FR3 (franky-sim, MuJoCo) with a "
                       "scenario's object, for --robot franka://HOST")
    s.add_argument("scenario", help="built-in scenario name or TOML file")
    s.add_argument("--host", type=_loopback, default=None,
                   help="loopback address to bind (default: the first free one from 127.0.0.1)")
    s.add_argument("--task-frame", help="task-frame TOML (default: the built-in FR3 frame)")
    s.add_argument("--plan", help="take the start pose from this plan (default: the "
                   "scenario's task start, which is where its plans start)")
    s.add_argument("--render", action="store_true", help="open MuJoCo's viewer")
    s.add_argument("--lockstep-ms", type=_lockstep, default=10.0, metavar="MS",
                   help="during a motion, wait up to MS ms (wall) for the client's command "
                        "before each tick (default 10; 0 = never, as a real robot)")
    s.add_argument("--check", action="store_true",
                   help="no server: check the task frame kinematically (IK reach, arm vs "
                        "environment, hand body vs object) at the start, or along --plan; "
                        "exit 2 with the problems")
    s.set_defaults(func=run)


def run(args) -> int:
    import importlib.util

    from rrt_inhand.errors import UsageError

    if importlib.util.find_spec("franky_sim") is None:
        raise UsageError("franka-sim needs franky-sim: pip install 'rrt-inhand[franka]'")
    from rrt_inhand.execution.driver import StartPose
    from rrt_inhand.execution.franka import load_task_frame
    from rrt_inhand.execution.franka_sim import serve, start_pose_from_scenario
    from rrt_inhand.formats.scenario import load_scenario_dict

    scenario = load_scenario_dict(args.scenario)
    tf = load_task_frame(args.task_frame)
    poses = [start_pose_from_scenario(scenario)]
    if args.plan:
        from rrt_inhand.execution.inputs import PlanSpec
        from rrt_inhand.formats.plan import load_plan

        spec = PlanSpec.from_plan(load_plan(args.plan))
        poses = [StartPose(p.angle, p.grasp, p.gripper_world) for p in spec.poses]
    if args.check:
        from rrt_inhand.execution.franka_sim import check_clearance

        problems = check_clearance(scenario, poses, tf)
        for line in problems:
            print(f"franka-sim --check: {line}")
        if problems:
            raise UsageError(f"the task frame does not fit {len(problems)} of {len(poses)} "
                             "poses (see above)")
        print(f"franka-sim --check: {len(poses)} poses clear")
        return EXIT_OK
    serve(scenario, poses[0], tf, host=args.host, render=args.render,
          lockstep=args.lockstep_ms * 1e-3)
    return EXIT_OK
