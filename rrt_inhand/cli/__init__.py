"""rrt-inhand: plan, view, export, simulate and execute robust in-hand pivoting with extrinsic contacts.

The composition root: one module per command, each with ``register(subparsers)`` and
``run(args) -> exit code``. Building the parser imports only argparse; a command imports what it
needs when it runs (``rrt-inhand --help`` stays fast).

Exit codes: 0 success, 2 bad input (scenario, plan file, arguments), 3 no plan found or plan not
certified, 4 robot fault, 5 contact mode broken during execution, 6 task missed,
1 anything unexpected.
"""

from __future__ import annotations

import importlib
import math
import os
import sys
from collections.abc import Sequence

from rrt_inhand.cli._args import (
    EXIT_ERROR,
    EXIT_INPUT,
    EXIT_MODE_BROKEN,
    EXIT_NO_PLAN,
    EXIT_NOT_CERTIFIED,
    EXIT_ROBOT,
    EXIT_TASK_MISSED,
    Parser,
)
from rrt_inhand.errors import (
    ModeBroken,
    NoPlanFound,
    NotCertified,
    PlanFormatError,
    RobotError,
    RrtInhandError,
    ScenarioError,
    TaskMissed,
    UsageError,
)

# command modules, in the order of ``--help``
COMMANDS = ("scenarios", "cone", "modes", "plan", "certify", "show", "view", "figure", "execute",
            "robot_server", "franka_sim", "reproduce", "campaign")


def build_parser() -> Parser:
    p = Parser(prog="rrt-inhand", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True, parser_class=Parser)
    for name in COMMANDS:
        importlib.import_module(f"rrt_inhand.cli.{name}").register(sub)
    return p


# errors raised on purpose: (class, what the one line starts with, exit code); first match wins
_ERRORS = (
    ((ScenarioError, PlanFormatError, UsageError), "error", EXIT_INPUT),
    ((NotCertified,), "not certified", EXIT_NOT_CERTIFIED),
    ((ModeBroken,), "contact mode broken", EXIT_MODE_BROKEN),
    ((TaskMissed,), "task missed", EXIT_TASK_MISSED),
    ((RobotError,), "robot fault", EXIT_ROBOT),
    ((RrtInhandError, OSError), "error", EXIT_INPUT),
)


def _report(exc: BaseException) -> int:
    """One line on stderr for an error raised on purpose, and its exit code."""
    from contact_modes.errors import ContactModesError  # loaded already if it was raised

    if isinstance(exc, NoPlanFound):
        where = (f" (blocked at {math.degrees(exc.blocking_angle):.2f} deg)"
                 if exc.blocking_angle is not None else "")
        print(f"rrt-inhand: no plan: {exc}{where}", file=sys.stderr)
        return EXIT_NO_PLAN
    for kinds, what, code in (*_ERRORS, ((ContactModesError,), "error", EXIT_INPUT)):
        if isinstance(exc, kinds):
            print(f"rrt-inhand: {what}: {exc}", file=sys.stderr)
            return code
    raise exc


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["robot-server"]:
        # the server parses its own options (argparse cannot pass "--backend ..." through)
        from rrt_inhand.cli.robot_server import main as server_main

        return server_main(argv[1:])
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a bad option (2, one line already printed)
        return exc.code if isinstance(exc.code, int) else EXIT_INPUT
    try:
        return args.func(args)
    except KeyboardInterrupt:
        print("rrt-inhand: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - mapped to exit codes; unexpected ones re-raise
        return _report(exc)


def entry() -> None:
    """Console-script entry: run, flush, and leave without interpreter finalisation, which is
    where the OMPL bindings would print their "nanobind: leaked ..." report (noise, not an
    error). The command line also asks the mechanics to announce on stderr when they have to
    compile kernels (only without the built C library: numba on a cold cache;
    ``CONTACT_MODES_ANNOUNCE``, see ``contact_modes._jit``). Both are process-wide measures, so
    they live here and apply to the command line only."""
    os.environ.setdefault("CONTACT_MODES_ANNOUNCE", "1")
    try:
        code = main()
    except Exception:  # noqa: BLE001 - a bug: show it, exit 1
        import traceback

        traceback.print_exc()
        code = EXIT_ERROR
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)
