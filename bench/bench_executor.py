"""Benchmark: setpoint streaming jitter at 250 Hz on loopback, and the simulator's speed.

Run: ``python bench/bench_executor.py [--seconds S] [--rate HZ]``. Prints a table; no
assertions. Streams a straight line to the reference server (kinematic backend, in a
subprocess) through :class:`~rrt_inhand.execution.tcp.TcpDriver`, paced like ``execute``;
then executes the robust greedy S1 plan on the MuJoCo driver at two time steps and over TCP
on the sim backend.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import rrt_inhand.execution as ex
from rrt_inhand import GreedyPlanner, PlanningProblem, load_scenario
from rrt_inhand.execution import Setpoint, StartPose, execute, time_parameterise
from rrt_inhand.execution.execute import wait_until
from rrt_inhand.execution.tcp import TcpDriver


def _server(backend: str, log: Path) -> tuple[subprocess.Popen, int]:
    env = dict(os.environ)
    root = str(Path(ex.__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen([sys.executable, "-m", "rrt_inhand.execution.server", "--backend",
                             backend, "--port", "0", "--log", str(log)],
                            stdout=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    return proc, int(line.split()[2].rsplit(":", 1)[1])


def _ms(x) -> str:
    return f"{1e3 * x:.3f}"


def stream(seconds: float, rate: float, rows: list) -> None:
    n = int(seconds * rate)
    length = 0.01 * seconds * 0.8
    tr = time_parameterise(np.array([[0.0, 0.0], [length, 0.0]]), rate_hz=rate,
                           max_speed=0.01, max_accel=0.1)
    n = len(tr)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "server.log"
        proc, port = _server("kinematic", log)
        try:
            drv = TcpDriver(f"tcp://127.0.0.1:{port}", rate_hz=rate)
            drv.connect({}, StartPose(0.0, (0.0, 0.0), (0.0, 0.0)))
            sends = np.empty(n)
            t0 = time.perf_counter()
            for k in range(n):
                wait_until(t0 + tr.t[k])
                sends[k] = time.perf_counter()
                drv.send(Setpoint(k, float(tr.t[k]), tuple(tr.p[k]), tuple(tr.v[k])))
            drv.stop()
        finally:
            proc.terminate()
            proc.wait(timeout=5)
        with open(log, encoding="utf-8") as f:
            arrivals = np.array([e["arrival"] for e in map(json.loads, f)
                                 if e["event"] == "applied"])
    period = 1.0 / rate
    for name, ts in (("client send", sends), ("server arrival", arrivals)):
        iv = np.diff(ts)
        jit = np.abs(iv - period)
        rows.append((f"{name} interval ms (p50 / p99 / max)",
                     f"{_ms(np.percentile(iv, 50))} / {_ms(np.percentile(iv, 99))} / "
                     f"{_ms(iv.max())}"))
        rows.append((f"{name} |jitter| us (p50 / p99)",
                     f"{1e6 * np.percentile(jit, 50):.1f} / {1e6 * np.percentile(jit, 99):.1f}"))
    rtt = np.asarray(drv.round_trips)
    rows.append(("setpoint -> state round trip ms (p50 / p99)",
                 f"{_ms(np.percentile(rtt, 50))} / {_ms(np.percentile(rtt, 99))}"))
    rows.append(("setpoints streamed", f"{n} at {rate:g} Hz"))


def sim(rows: list) -> None:
    scn = load_scenario("s1-single-pivot")
    plan = GreedyPlanner().solve(PlanningProblem(scn)).to_dict()
    for h in (5e-4, 1e-3):
        drv = ex.open_driver("sim", timestep=h)
        t = time.perf_counter()
        rep = execute(plan, None, drv)
        wall = time.perf_counter() - t
        w = drv.world
        steps = round(w.time / h)
        rows.append((f"sim S1 robust plan, dt {h * 1e3:g} ms: real-time factor",
                     f"{drv.realtime_factor:.1f} (steps/s {steps / w.wall_time:.0f}, "
                     f"execute {wall:.2f} s for {rep.trajectory_duration:.2f} s, "
                     f"{rep.outcome}, slip {rep.max_slip * 1e6:.1f} um)"))
    with tempfile.TemporaryDirectory() as tmp:
        proc, port = _server("sim", Path(tmp) / "server.log")
        try:
            drv = TcpDriver(f"tcp://127.0.0.1:{port}", sim={"timestep": 5e-4})
            rep = execute(plan, None, drv)
        finally:
            proc.terminate()
            proc.wait(timeout=5)
    rtt = np.asarray(drv.round_trips)
    rows.append(("sim backend over TCP (real time, dt 0.5 ms)",
                 f"{rep.outcome}, slip {rep.max_slip * 1e6:.1f} um, angle error "
                 f"{math.degrees(rep.angle_error):.4f} deg, send p99 "
                 f"{_ms(rep.send_interval_p99)} ms, round trip p50/p99 "
                 f"{_ms(np.percentile(rtt, 50))}/{_ms(np.percentile(rtt, 99))} ms"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0)
    ap.add_argument("--rate", type=float, default=250.0)
    ap.add_argument("--no-sim", action="store_true")
    args = ap.parse_args()
    rows: list[tuple[str, str]] = []
    stream(args.seconds, args.rate, rows)
    if not args.no_sim:
        sim(rows)
    w = max(len(r[0]) for r in rows)
    print(f"{'measure':<{w}}  value")
    print(f"{'-' * w}  {'-' * 40}")
    for k, v in rows:
        print(f"{k:<{w}}  {v}")


if __name__ == "__main__":
    main()
