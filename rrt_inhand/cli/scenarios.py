"""``rrt-inhand scenarios``: list the built-in scenarios."""

from __future__ import annotations

from rrt_inhand.cli._args import EXIT_OK


def register(sub) -> None:
    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=run)


def run(args) -> int:
    from rrt_inhand.formats.scenario import builtin_scenarios

    names = builtin_scenarios()
    width = max(len(n) for n in names)
    for n, desc in names.items():
        print(f"{n:<{width}}  {desc}")
    return EXIT_OK
