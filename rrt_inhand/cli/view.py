"""``rrt-inhand view PLAN [--tree T.json] [--html H.html] [--png P.png]``: a meshcat viewer,
a static page, or a picture of the page (headless Chromium).

:mod:`viz` (meshcat) is imported only when the command runs.
"""

from __future__ import annotations

import contextlib
import signal
import sys
from collections.abc import Iterator
from pathlib import Path

from rrt_inhand.cli._args import bounded, check_distinct, integer, output_path


def register(sub) -> None:
    """Add ``rrt-inhand view PLAN [--tree T.json] [--html out.html]`` to ``sub``."""
    s = sub.add_parser(
        "view", help="show a plan (and its search tree) in a local meshcat viewer",
        description="Without --html/--png: start a meshcat server on 127.0.0.1, print its URL "
                    "and serve until Ctrl-C. With --html: write a self-contained page and exit; "
                    "with --png: also (or only) a picture of that page (headless Chromium).")
    s.add_argument("plan", help="plan JSON file")
    s.add_argument("--tree", help="search tree JSON file (rrt-inhand plan --tree)")
    s.add_argument("--html", type=output_path(".html"),
                   help="write this self-contained HTML page instead of serving")
    s.add_argument("--png", type=output_path(".png"),
                   help="render the page to this picture with headless Chromium and exit")
    s.add_argument("--at-time", type=bounded(0.0, 1e6, what=" s"), default=None, metavar="S",
                   help="open the page (and take the picture) paused at this time (s) of the plan")
    s.add_argument("--size", type=integer(200, 4000), nargs=2, default=(1200, 700),
                   metavar=("W", "H"), help="picture size in px for --png (default 1200 700)")
    s.add_argument("--play", action="store_true", help="start the animation when the page opens")
    s.add_argument("--open", action="store_true", help="also open the viewer in a web browser")
    s.set_defaults(func=run)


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


def run(args) -> int:
    from rrt_inhand.formats.plan import load_plan
    from rrt_inhand.formats.tree import load_tree_json

    check_distinct([args.html, args.png], [args.plan, args.tree])
    plan = load_plan(args.plan)
    tree = load_tree_json(args.tree) if args.tree else None
    if args.html or args.png:
        import tempfile

        from viz.html import render_png, write_plan_html

        with tempfile.TemporaryDirectory(prefix="rrt-inhand-view-") as tmp:
            page = args.html or Path(tmp) / "page.html"
            write_plan_html(page, plan, tree, play=args.play, at_time=args.at_time)
            written = [str(args.html)] if args.html else []
            if args.png:
                render_png(page, args.png, size=tuple(args.size))
                written.append(str(args.png))
        print(f"wrote {', '.join(written)}", file=sys.stderr)
        return 0
    from viz.build import build_scene
    from viz.viewer import serve

    scene = build_scene(plan=plan, tree=tree, play=args.play)
    with interrupt_on_signals():
        serve(scene, open_browser=args.open, out=_say)
    return 0
