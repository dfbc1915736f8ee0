"""``rrt-inhand robot-server ...``: the reference robot-side server (docs/protocol.md).

The server parses its own options (:func:`rrt_inhand.execution.server.main`); this module only
lists it in ``rrt-inhand --help``.
"""

from __future__ import annotations


def register(sub) -> None:
    sub.add_parser("robot-server", add_help=False,
                   help="reference robot-side server (docs/protocol.md); "
                        "rrt-inhand robot-server --help for its options")


def main(argv: list[str]) -> int:
    from rrt_inhand.execution import server

    return server.main(argv)

