"""The ``figure`` and ``view`` sub-commands (registered through :mod:`rrt_inhand.cli_ext`).

Both draw with :mod:`viz`, which this module imports only inside the command functions, so
that ``import rrt_inhand`` (and building the command-line parser) never pulls in matplotlib
or meshcat. The functions return an exit code and raise :class:`RrtInhandError` subclasses for
bad input; :func:`rrt_inhand.cli.main` maps those to exit codes.
"""

from __future__ import annotations

import contextlib
import math
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

from contact_modes.geometry import point_in_polygon

from .errors import PlanFormatError, RrtInhandError, ScenarioError
from .plan import read_json_file

FIGURE_KINDS = ("wrench", "motion", "robust", "plan")
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")


# ------------------------------------------------------------------------------------------
# figure
# ------------------------------------------------------------------------------------------

def register_figure(sub) -> None:
    """Add ``rrt-inhand figure KIND SCENARIO-or-PLAN --out F.png`` to ``sub``."""
    s = sub.add_parser(
        "figure", help="draw a paper-style figure: wrench / motion space, robust cone, or a plan",
        description="wrench, motion, robust: a scenario (built-in name or .toml) at one state "
                    "(paper Figs. 4-7); plan: a plan JSON file (trajectory, directions, cones).")
    s.add_argument("kind", choices=FIGURE_KINDS)
    s.add_argument("target", metavar="SCENARIO-or-PLAN",
                   help="scenario .toml file or built-in name; for 'plan' a plan JSON file")
    s.add_argument("--out", required=True, help="image file to write (.png, .pdf or .svg)")
    s.add_argument("--angle-deg", type=float, default=None,
                   help="object angle (deg; default: the task's start angle)")
    s.add_argument("--grasp", type=float, nargs=2, metavar=("X", "Y"), default=None,
                   help="in-hand grasp centre, object frame (m; default: the scenario's)")
    s.add_argument("--dpi", type=int, default=150, help="resolution of a .png (default 150)")
    s.set_defaults(func=cmd_figure)


def _check_figure_args(args) -> None:
    if Path(args.out).suffix.lower() not in FIGURE_SUFFIXES:
        raise RrtInhandError(f"--out {args.out!r}: expected a file name ending in "
                             f"{', '.join(FIGURE_SUFFIXES)}")
    parent = Path(args.out).parent
    if not parent.is_dir():
        raise RrtInhandError(f"--out {args.out!r}: no such directory {str(parent)!r}")
    if not 10 <= args.dpi <= 1200:
        raise RrtInhandError(f"--dpi: got {args.dpi}, expected 10 to 1200")
    if args.kind == "plan":
        if args.angle_deg is not None or args.grasp is not None:
            raise RrtInhandError("--angle-deg and --grasp do not apply to 'figure plan' "
                                 "(the plan gives its states)")
        return
    if args.angle_deg is not None and not math.isfinite(args.angle_deg):
        raise ScenarioError("--angle-deg", args.angle_deg, "a finite angle in degrees")
    if args.grasp is not None and not all(math.isfinite(x) for x in args.grasp):
        raise ScenarioError("--grasp", args.grasp, "a finite point (m, object frame)")


def cmd_figure(args) -> int:
    from .plan import load_plan
    from .scenario_io import load_scenario

    _check_figure_args(args)
    if args.kind == "plan":
        plan = load_plan(args.target)
        from viz import figures

        fig = figures.plan_figure(plan)
    else:
        scn = load_scenario(args.target)
        if args.grasp is not None and not point_in_polygon(
                args.grasp, scn.object.vertices_array):
            raise ScenarioError("--grasp", list(args.grasp),
                                "a point inside the object polygon (m, object frame)")
        angle = None if args.angle_deg is None else math.radians(args.angle_deg)
        from viz import figures

        fig = figures.FIGURES[args.kind](scn, angle, args.grasp)
    figures.save_figure(fig, args.out, dpi=args.dpi)
    print(f"wrote {args.out}", file=sys.stderr)
    return 0


# ------------------------------------------------------------------------------------------
# view
# ------------------------------------------------------------------------------------------

def register_view(sub) -> None:
    """Add ``rrt-inhand view PLAN [--tree T.json] [--html out.html]`` to ``sub``."""
    s = sub.add_parser(
        "view", help="show a plan (and its search tree) in a local meshcat viewer",
        description="Without --html: start a meshcat server on 127.0.0.1, print its URL and "
                    "serve until Ctrl-C. With --html: write a self-contained page and exit.")
    s.add_argument("plan", help="plan JSON file")
    s.add_argument("--tree", help="search tree JSON file (rrt-inhand plan --tree)")
    s.add_argument("--html", help="write this self-contained HTML page instead of serving")
    s.add_argument("--play", action="store_true", help="start the animation when the page opens")
    s.add_argument("--open", action="store_true", help="also open the viewer in a web browser")
    s.set_defaults(func=cmd_view)


def load_tree_json(path: str | Path) -> dict:
    """A search tree file as its JSON dict (validated when drawn); :class:`PlanFormatError`."""
    p = Path(path)
    d = read_json_file(p, "tree")
    if not isinstance(d, dict):
        raise PlanFormatError(f"{p}: expected a JSON object (a search tree)")
    return d


def _raise_interrupt(signum, frame) -> None:
    # once: a second Ctrl-C must not cut short the server's shutdown (bounded by its timeouts)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
    raise KeyboardInterrupt


@contextlib.contextmanager
def interrupt_on_signals() -> Iterator[None]:
    """While serving, the first SIGINT (Ctrl-C) or SIGTERM raises :class:`KeyboardInterrupt`, so
    that the viewer stops its server child either way (also when the shell started us with
    SIGINT ignored, as it does for background jobs); later ones are ignored until it is done."""
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        try:
            old[sig] = signal.signal(sig, _raise_interrupt)
        except ValueError:  # not the main thread: leave the handlers alone
            pass
    try:
        yield
    finally:
        for sig, h in old.items():
            signal.signal(sig, h)


def _say(line: str) -> None:
    print(line, flush=True)


def cmd_view(args) -> int:
    from .plan import load_plan

    plan = load_plan(args.plan)
    tree = load_tree_json(args.tree) if args.tree else None
    if args.html:
        from viz.html import write_plan_html

        write_plan_html(args.html, plan, tree, play=args.play)
        print(f"wrote {args.html}", file=sys.stderr)
        return 0
    from viz.build import build_scene
    from viz.viewer import serve

    scene = build_scene(plan=plan, tree=tree, play=args.play)
    with interrupt_on_signals():
        serve(scene, open_browser=args.open, out=_say)
    return 0
