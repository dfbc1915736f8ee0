"""``rrt-inhand campaign PLAN --draws N [--engine local|dask] [--scheduler ADDR] [--workers K]
[--seed S] [--robot sim] --out DIR``: Monte Carlo execution of a plan over its uncertainty box."""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from rrt_inhand.cli._args import EXIT_OK, integer, progress, seed

MAX_DRAWS = 100_000  # == rrt_inhand.experiments.campaign.MAX_DRAWS (kept import-light)
MAX_WORKERS = 64
EXIT_INTERRUPTED = 130
_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc)://[^\s/]+(:\d{1,5})?$|^[A-Za-z0-9.\-\[\]:]+:\d{1,5}$")


def scheduler_address(text: str) -> str:
    """``tcp://HOST:PORT`` (or ``tls://``, or ``HOST:PORT``)."""
    if not _ADDRESS.match(text):
        raise argparse.ArgumentTypeError(f"{text!r} is not a scheduler address "
                                         "(expected tcp://HOST:PORT)")
    return text


scheduler_address.__name__ = "address"


def register(sub) -> None:
    s = sub.add_parser("campaign", help="execute a plan over its uncertainty box (Monte Carlo, "
                       "local or on Dask)")
    s.add_argument("plan", metavar="PLAN", help="plan JSON (rrt-inhand plan ... --out P.json)")
    s.add_argument("--draws", type=integer(1, MAX_DRAWS), required=True, metavar="N",
                   help=f"number of draws (1 to {MAX_DRAWS}; the box vertices come first)")
    s.add_argument("--engine", choices=("local", "dask"), default="local",
                   help="local: in this process (default); dask: a LocalCluster or --scheduler")
    s.add_argument("--scheduler", type=scheduler_address, default=None, metavar="ADDR",
                   help="address of a running dask scheduler (tcp://HOST:PORT); implies "
                        "--engine dask and starts no LocalCluster")
    s.add_argument("--workers", type=integer(1, MAX_WORKERS), default=None, metavar="K",
                   help=f"LocalCluster worker processes, 1 thread each (1 to {MAX_WORKERS}; "
                        "default 2)")
    s.add_argument("--seed", type=seed, default=0, metavar="S", help="campaign seed (0 to 2^32-1; default 0)")
    s.add_argument("--robot", choices=("sim",), default="sim",
                   help="the MuJoCo simulated robot (the only one a campaign can vary)")
    s.add_argument("--out", required=True, type=Path, metavar="DIR",
                   help="directory (created) for for draws.parquet (or .csv), summary.json, success_box.png")
    s.set_defaults(func=run)


def run(args) -> int:
    from rrt_inhand.errors import UsageError
    from rrt_inhand.experiments.campaign import (
        CampaignConfig,
        check_out_dir,
        run_campaign,
    )
    from rrt_inhand.formats.plan import load_plan

    engine = "dask" if args.scheduler is not None else args.engine
    if args.workers is not None and (engine != "dask" or args.scheduler is not None):
        raise UsageError("--workers sets the LocalCluster size: it needs --engine dask and no "
                         "--scheduler")
    check_out_dir(args.out)
    plan = load_plan(args.plan).to_dict()
    cfg = CampaignConfig(draws=args.draws, engine=engine, workers=args.workers or 2,
                         scheduler=args.scheduler, seed=args.seed, robot=args.robot)
    where = (args.scheduler or f"LocalCluster of {cfg.workers} workers") if engine == "dask" \
        else "this process"
    print(f"campaign: {args.plan}, {cfg.draws} draws on {where}", file=sys.stderr, flush=True)
    summary = run_campaign(plan, args.out, cfg, progress=progress("campaign"))
    counts = ", ".join(f"{k} {v}" for k, v in summary["counts"].items()) or "none"
    rate, kept = summary["success_rate"], summary["mode_kept_rate"]
    print(f"draws {summary['draws']}/{summary['draws_requested']}  success rate "
          f"{'-' if rate is None else f'{rate:.3f}'}  mode kept "
          f"{'-' if kept is None else f'{kept:.3f}'}  ({counts})  "
          f"{summary['wall_time_s']:.1f} s, {summary['draws_per_s'] or 0:.2f} draws/s")
    print(f"wrote {args.out}/{summary['rows_file']} and {args.out}/summary.json", file=sys.stderr)
    if summary["interrupted"]:
        print(f"rrt-inhand: interrupted: kept {summary['draws']} finished draws", file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_OK
