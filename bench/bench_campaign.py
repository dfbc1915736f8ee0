"""Benchmark: campaign throughput (draws/s) of the robust S1 plan, local and on Dask.

Run: ``python bench/bench_campaign.py [--draws N] [--seed S] [--plan P.json]``. Prints a table;
no assertions. The plan is ``rrt-inhand plan s1-single-pivot`` (RRT, seed 0) unless ``--plan``
is given. Each configuration runs the same ``N`` draws (the 16 box vertices, then uniform
draws): ``local`` (in-process), ``dask`` with a LocalCluster of 1 and of 2 worker processes
(1 thread each). "startup" is the LocalCluster start; "steady draws/s" leaves it out. The
load average is printed before and after: the numbers mean little on a busy machine. The rows
of all configurations are compared (they must be identical).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _plan(path: Path) -> None:
    subprocess.run([sys.executable, "-m", "rrt_inhand", "plan", "s1-single-pivot", "--out",
                    str(path)], cwd=ROOT, check=True, capture_output=True, timeout=600)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plan", type=Path, default=None)
    args = ap.parse_args()
    from rrt_inhand.experiments.campaign import CampaignConfig, read_rows, run_campaign

    tmp = Path(tempfile.mkdtemp(prefix="bench-campaign-"))
    plan_path = args.plan or tmp / "robust.json"
    if args.plan is None:
        _plan(plan_path)
    plan = json.loads(plan_path.read_text())
    configs = [("local", 1), ("dask", 1), ("dask", 2)]
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    results = []
    for engine, workers in configs:
        out = tmp / f"{engine}-{workers}"
        s = run_campaign(plan, out, CampaignConfig(draws=args.draws, engine=engine,
                                                   workers=workers, seed=args.seed))
        results.append((engine, workers, s, read_rows(out)))
        print(f"{engine} x{workers}: {s['draws_per_s']:.2f} draws/s", file=sys.stderr, flush=True)
    load1 = os.getloadavg()
    same = all(r[3] == results[0][3] for r in results)
    print(f"robust S1 plan ({plan_path.name}), {args.draws} draws, seed {args.seed}, "
          f"{os.cpu_count()} CPUs, load average {load0[0]:.1f} before, {load1[0]:.1f} after, "
          f"{time.perf_counter() - t0:.0f} s in all")
    print()
    print("| engine | workers | draws | wall s | startup s | draws/s | steady draws/s | mode kept "
          "| success |")
    print("|---|---|---|---|---|---|---|---|---|")
    for engine, workers, s, _ in results:
        steady = s["draws"] / max(s["wall_time_s"] - s["startup_s"], 1e-9)
        ok = s["counts"].get("success", 0)
        kept = round(s["mode_kept_rate"] * s["draws"])
        print(f"| {engine} | {workers} | {s['draws']} | {s['wall_time_s']:.1f} | "
              f"{s['startup_s']:.1f} | {s['draws_per_s']:.2f} | {steady:.2f} | "
              f"{kept}/{s['draws']} | {ok}/{s['draws']} |")
    print()
    print(f"rows identical across the three configurations: {'yes' if same else 'NO'}")


if __name__ == "__main__":  # dask's worker processes are spawned: they re-import this file
    main()
