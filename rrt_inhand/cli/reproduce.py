"""``rrt-inhand reproduce [--quick] --out DIR``: the paper's experiments as a report."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rrt_inhand.cli._args import EXIT_OK


def register(sub) -> None:
    s = sub.add_parser("reproduce", help="the paper's experiments in simulation, as a report")
    s.add_argument("--out", required=True, type=Path,
                   help="directory for report.md, results.json, PNGs")
    s.add_argument("--quick", action="store_true", help="every section at reduced size")
    s.set_defaults(func=run)


def run(args) -> int:
    from rrt_inhand.errors import UsageError
    from rrt_inhand.experiments.reproduce import reproduce

    if args.out.exists() and not args.out.is_dir():
        raise UsageError(f"--out {str(args.out)!r} exists and is not a directory")
    t0 = time.perf_counter()

    def log(msg: str) -> None:
        print(f"[{time.perf_counter() - t0:6.1f} s] {msg}", file=sys.stderr, flush=True)

    reproduce(args.out, quick=args.quick, log=log)
    print(f"wrote {args.out}/report.md and {args.out}/results.json", file=sys.stderr)
    return EXIT_OK
