"""Benchmark: time from SIGTERM/SIGINT to the client receiving ``error shutdown``, and to the
server process exiting, while a session streams (kinematic backend, and sim if MuJoCo is
installed).

Run: ``python bench/bench_server_shutdown.py [--repeats N]``. Prints a table; no assertions.
The server runs in a subprocess on loopback; the client streams a straight line at 250 Hz
from a thread; the main thread sends the signal 0.3 s into the stream and waits for the error
on the socket (``time.perf_counter`` on both sides of the same machine).
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

import rrt_inhand.execution as ex
from rrt_inhand.execution import Setpoint, StartPose, time_parameterise
from rrt_inhand.execution import protocol as P
from rrt_inhand.execution.execute import wait_until

START = StartPose(1.5, (0.06, 0.01), (0.0, 0.06))


WATCHDOG = "0.3"  # s; generous so that a starved client on a busy machine does not fault first


def _server(backend: str) -> tuple[subprocess.Popen, int]:
    env = dict(os.environ)
    root = str(Path(ex.__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    proc = subprocess.Popen([sys.executable, "-m", "rrt_inhand.execution.server", "--backend",
                             backend, "--port", "0", "--watchdog", WATCHDOG],
                            stdout=subprocess.PIPE, text=True, env=env)
    line = proc.stdout.readline()
    return proc, int(line.split()[2].rsplit(":", 1)[1])


def once(backend: str, sig: int, scenario: dict | None) -> tuple[float, float]:
    """(signal -> error on the socket, signal -> process exit), s."""
    import socket

    proc, port = _server(backend)
    try:
        sock = socket.create_connection(("127.0.0.1", port), timeout=20.0)
        reader = P.LineReader()
        sock.sendall(P.encode(P.hello(START, scenario=scenario,
                                      sim={"timestep": 1e-3} if scenario else None)))
        pending: list[dict] = []

        def recv() -> dict | None:
            while not pending:
                data = sock.recv(1 << 16)
                if not data:
                    return None
                pending.extend(P.decode(x) for x in reader.feed(data) if x.strip())
            return pending.pop(0)

        first = recv()
        if first is None or first["type"] != "welcome":
            raise RuntimeError(f"no welcome: {first}")
        tr = time_parameterise(np.array([START.gripper_world, [0.03, 0.06]]), max_speed=0.01,
                               max_accel=0.1)
        done = threading.Event()

        def stream() -> None:
            t0 = time.perf_counter()
            for k in range(len(tr)):
                if done.is_set():
                    return
                wait_until(t0 + tr.t[k])
                try:
                    sock.sendall(P.encode(P.setpoint(Setpoint(k, tr.t[k], tuple(tr.p[k]),
                                                              tuple(tr.v[k])))))
                except OSError:
                    return

        th = threading.Thread(target=stream, daemon=True)
        th.start()
        time.sleep(0.3)
        t_sig = time.perf_counter()
        os.kill(proc.pid, sig)
        while True:
            msg = recv()
            if msg is None or msg["type"] == "error":
                break
        t_err = time.perf_counter()
        done.set()
        proc.wait(timeout=10)
        t_exit = time.perf_counter()
        th.join(timeout=5)
        sock.close()
        if msg is None or msg["code"] != "shutdown":
            raise RuntimeError(f"expected error shutdown, got {msg}")
        return t_err - t_sig, t_exit - t_sig
    finally:
        proc.kill()
        proc.wait(timeout=5)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=10)
    args = ap.parse_args()
    cases = [("kinematic", None)]
    try:
        import mujoco  # noqa: F401
        from executor_cases import S1  # type: ignore[import-not-found]

        cases.append(("sim", S1))
    except ImportError:
        pass
    rows = []
    for backend, scenario in cases:
        for sig in (signal.SIGTERM, signal.SIGINT):
            res, failed = [], 0
            for _ in range(args.repeats):
                try:
                    res.append(once(backend, sig, scenario))
                except RuntimeError:  # the session faulted before the signal (busy machine)
                    failed += 1
            r = np.array(res).reshape(-1, 2) * 1e3
            if not len(r):
                rows.append((f"{backend} {signal.Signals(sig).name}", "-", f"{failed} failed"))
                continue
            rows.append((f"{backend} {signal.Signals(sig).name}",
                         f"{np.median(r[:, 0]):.2f} / {r[:, 0].max():.2f}",
                         f"{np.median(r[:, 1]):.1f} / {r[:, 1].max():.1f}"
                         + (f" ({failed} runs faulted first)" if failed else "")))
    print(f"{'session, signal':<22}  {'to error ms (p50 / max)':<24}  to exit ms (p50 / max)")
    print(f"{'-' * 22}  {'-' * 24}  {'-' * 22}")
    for name, a, b in rows:
        print(f"{name:<22}  {a:<24}  {b}")
    print(f"({args.repeats} runs each, streaming at 250 Hz when the signal is sent)")


if __name__ == "__main__":
    main()
