"""Reference robot-side server of the streaming protocol (``docs/protocol.md``).

It serves one client at a time on a loopback address and moves a backend:

- ``kinematic``: an ideal robot, the gripper is at the last applied setpoint;
- ``sim``: the MuJoCo robot of :mod:`rrt_inhand.execution.sim`, stepped in real time (the
  client's hello must carry the scenario; its ``sim`` object may set the :class:`SimOptions`
  fields ``true_grasp``, ``true_com``, ``true_mass``, ``true_friction``, ``timestep``,
  ``preload_force``).

Safety is enforced here, not trusted to the client: every setpoint passes
:class:`~rrt_inhand.execution.driver.LimitGuard` (sequence, time order, workspace box, speed,
acceleration, start offset) and must not run ahead of the wall clock by more than
``lead_tolerance_s``; a watchdog stops motion when setpoints stop arriving for
``watchdog_s`` while streaming, and the session ends when the client is silent for
``idle_timeout_s``. Any fault holds the robot still, sends an ``error`` and closes the
session; the rejected setpoint is never applied. ``log_path`` (JSON lines) records every
applied setpoint, fault and stop.

Run it with ``python -m rrt_inhand.execution.server --backend kinematic --port 0`` (the CLI's
``rrt-inhand robot-server`` calls :func:`main`).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import select
import signal
import socket
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from rrt_inhand.errors import RobotError, RrtInhandError
from rrt_inhand.execution import protocol as P
from rrt_inhand.execution.driver import (
    LimitGuard,
    Limits,
    LimitViolation,
    RobotState,
    Setpoint,
    StartPose,
)

__all__ = ["RobotServer", "main"]

_SIM_KEYS = ("true_grasp", "true_com", "true_mass", "true_friction", "timestep",
             "preload_force", "depth")




class _KinematicBackend:
    name = "kinematic"

    def __init__(self) -> None:
        self.p = np.zeros(2)
        self.v = np.zeros(2)

    def reset(self, scenario: Mapping | None, start: StartPose, sim: Mapping) -> None:
        self.p = np.asarray(start.gripper_world, dtype=float)
        self.v = np.zeros(2)

    def apply(self, sp: Setpoint, now: float) -> None:
        self.p = np.asarray(sp.p_world_gripper, dtype=float)
        self.v = np.asarray(sp.v_world_gripper, dtype=float)

    def advance(self, now: float) -> None:
        pass

    def hold(self) -> None:
        self.v = np.zeros(2)

    def state(self, seq: int, t: float, stopped: bool) -> RobotState:
        return RobotState(seq=seq, t=t, p_world_gripper=(float(self.p[0]), float(self.p[1])),
                          v_world_gripper=(float(self.v[0]), float(self.v[1])),
                          stopped=stopped)

    @property
    def position(self) -> tuple[float, float]:
        return (float(self.p[0]), float(self.p[1]))


class _SimBackend:
    """The MuJoCo robot in real time: physics is stepped to the wall clock; the servo target
    is the last setpoint extrapolated with its velocity for at most ``1.5`` periods."""

    name = "sim"
    max_steps_per_call = 40

    def __init__(self) -> None:
        self.driver = None
        self._wall0 = 0.0
        self._sim0 = 0.0
        self._p = np.zeros(2)
        self._v = np.zeros(2)
        self._arrival = 0.0
        self._period = 1.0 / 250.0
        self.lag = 0.0  # s, how far physics trails the wall clock at worst

    def reset(self, scenario: Mapping | None, start: StartPose, sim: Mapping) -> None:
        from rrt_inhand.execution.sim import SimDriver, SimOptions

        if scenario is None:
            raise RobotError("the sim backend needs the scenario in the hello")
        unknown = sorted(set(sim) - set(_SIM_KEYS))
        if unknown:
            raise RobotError(f"unknown sim options {unknown}; known: {list(_SIM_KEYS)}")
        opts = dict(sim)
        for k in ("true_grasp", "true_com"):
            if opts.get(k) is not None:
                opts[k] = tuple(opts[k])
        try:
            self.driver = SimDriver(SimOptions(**opts))
            self.driver.connect(scenario, start)
        except (TypeError, ValueError, RrtInhandError) as exc:
            raise RobotError(f"cannot build the simulated robot: {exc}") from exc
        self._p = np.asarray(start.gripper_world, dtype=float)
        self._v = np.zeros(2)
        self._wall0 = time.monotonic()
        self._sim0 = self.driver.world.time

    def set_rate(self, rate_hz: float) -> None:
        if rate_hz > 0:
            self._period = 1.0 / rate_hz

    def apply(self, sp: Setpoint, now: float) -> None:
        self.advance(now)
        self._p = np.asarray(sp.p_world_gripper, dtype=float)
        self._v = np.asarray(sp.v_world_gripper, dtype=float)
        self._arrival = now
        self._target(now)

    def _target(self, now: float) -> None:
        dt = min(max(now - self._arrival, 0.0), 1.5 * self._period)
        w = self.driver.world
        w.set_target(self._p + self._v * dt + self.driver.offset, self._v)

    def advance(self, now: float) -> None:
        w = self.driver.world
        h = w.model.opt.timestep
        want = self._sim0 + (now - self._wall0)
        n = int((want - w.time) / h)
        if n <= 0:
            return
        steps = min(n, self.max_steps_per_call)
        for i in range(steps):
            self._target(now - (steps - 1 - i) * h)
            w.step(1)
        self.lag = max(self.lag, want - w.time)

    def hold(self) -> None:
        if self.driver is None or self.driver.world is None:
            return
        w = self.driver.world
        self._p = w.palm_position() - self.driver.offset
        self._v = np.zeros(2)
        w.set_target(w.palm_position(), np.zeros(2))

    def state(self, seq: int, t: float, stopped: bool) -> RobotState:
        return self.driver.state(seq, t, stopped)

    @property
    def position(self) -> tuple[float, float]:
        p = self.driver.world.palm_position() - self.driver.offset
        return (float(p[0]), float(p[1]))


class _Log:
    def __init__(self, path: str | Path | None) -> None:
        self._f = open(path, "a", encoding="utf-8") if path else None  # noqa: SIM115
        self._lock = threading.Lock()

    def write(self, event: str, **fields) -> None:
        if self._f is None:
            return
        rec = {"event": event, "wall": time.time(), **fields}
        with self._lock:
            self._f.write(json.dumps(rec) + "\n")
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


class _SessionEnd(Exception):
    pass


class RobotServer:
    """The reference server. ``port`` 0 picks a free port (see :attr:`address`).

    Times in s, lengths in m. ``serve_forever`` handles sessions one after another until
    :meth:`shutdown`; ``serve_one`` handles exactly one. ``sessions`` counts finished ones and
    ``last_outcome`` is how the last one ended ("stopped", "fault:<code>", "disconnected").
    """

    def __init__(self, backend: str = "kinematic", *, host: str = "127.0.0.1", port: int = 0,
                 limits: Limits | None = None, watchdog_s: float = 0.1,
                 idle_timeout_s: float = 2.0, heartbeat_s: float = 0.2,
                 lead_tolerance_s: float = 0.15, log_path: str | Path | None = None) -> None:
        if backend not in ("kinematic", "sim"):
            raise ValueError(f"backend must be 'kinematic' or 'sim', got {backend!r}")
        if not P.is_loopback(host):
            raise ValueError(f"the reference server listens on loopback only, got {host!r}")
        for name, v in (("watchdog_s", watchdog_s), ("idle_timeout_s", idle_timeout_s),
                        ("heartbeat_s", heartbeat_s), ("lead_tolerance_s", lead_tolerance_s)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be positive, got {v!r}")
        self.backend_name = backend
        self.limits = limits or Limits()
        self.watchdog_s = watchdog_s
        self.idle_timeout_s = idle_timeout_s
        self.heartbeat_s = heartbeat_s
        self.lead_tolerance_s = lead_tolerance_s
        self._log = _Log(log_path)
        fam = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(fam, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((host, port))
        self._sock.listen(4)
        self._stop = threading.Event()
        self.sessions = 0
        self.last_outcome: str | None = None
        self.address: tuple[str, int] = self._sock.getsockname()[:2]
        self._log.write("listening", host=self.address[0], port=self.address[1],
                        backend=backend, limits=self.limits.to_dict())

    # -- lifecycle -------------------------------------------------------------------------------
    def shutdown(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self._stop.set()
        with contextlib.suppress(OSError):
            self._sock.close()
        self._log.close()

    def serve_forever(self) -> None:
        while not self._stop.is_set():
            self.serve_one(timeout=0.2)

    def serve_one(self, timeout: float | None = None) -> bool:
        """Wait up to ``timeout`` s (None: forever) for a client and serve it; True if one
        was served."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._stop.is_set():
            wait = 0.2 if deadline is None else min(0.2, deadline - time.monotonic())
            if wait <= 0:
                return False
            try:
                r, _, _ = select.select([self._sock], [], [], wait)
            except (OSError, ValueError):
                return False
            if r:
                conn, peer = self._sock.accept()
                try:
                    self._session(conn, peer)
                finally:
                    with contextlib.suppress(OSError):
                        conn.close()
                    self.sessions += 1
                return True
        return False

    # -- one session -----------------------------------------------------------------------------
    def _send(self, conn: socket.socket, msg: Mapping) -> None:
        try:
            conn.sendall(P.encode(msg))
        except OSError as exc:
            raise _SessionEnd(f"send failed: {exc}") from None

    def _session(self, conn: socket.socket, peer) -> None:  # noqa: C901 - to split
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        conn.settimeout(1.0)
        self._log.write("session", peer=list(peer[:2]))
        backend = _SimBackend() if self.backend_name == "sim" else _KinematicBackend()
        reader = P.LineReader()
        phase = "hello"  # -> ready -> streaming
        guard: LimitGuard | None = None
        last_seq, last_t = -1, 0.0
        now = time.monotonic()
        last_msg = now
        last_sp_wall: float | None = None
        first_sp: tuple[float, float] | None = None  # (t, wall)
        next_hb = now + self.heartbeat_s
        started = False

        def current_state(stopped: bool = False) -> RobotState:
            return backend.state(last_seq, last_t, stopped)

        def fault(code: str, message: str) -> None:
            self._log.write("fault", code=code, message=message)
            if started:
                backend.hold()
                st = current_state(True)
                self._log.write("stopped", reason=f"fault:{code}",
                                p=list(st.p_world_gripper))
            else:  # nothing ever moved
                self._log.write("stopped", reason=f"fault:{code}", p=None)
            with contextlib.suppress(_SessionEnd):
                self._send(conn, P.error(code, message))
            self.last_outcome = f"fault:{code}"
            raise _SessionEnd(code)

        try:
            while True:
                now = time.monotonic()
                if started:
                    backend.advance(now)
                # deadlines
                if phase == "streaming" and now - last_sp_wall > self.watchdog_s:
                    fault("watchdog", f"no setpoint for {now - last_sp_wall:.3f} s (watchdog "
                          f"{self.watchdog_s} s); motion stopped")
                if now - last_msg > self.idle_timeout_s:
                    fault("idle_timeout", f"client silent for {now - last_msg:.3f} s")
                if phase != "hello" and now >= next_hb:
                    if phase != "streaming":
                        self._send(conn, P.heartbeat(time.time(), current_state()))
                    next_hb = now + self.heartbeat_s
                # wait for input
                wait = 0.002 if (started and backend.name == "sim") else 0.02
                r, _, _ = select.select([conn], [], [], wait)
                if not r:
                    continue
                try:
                    data = conn.recv(1 << 16)
                except OSError:
                    data = b""
                now = time.monotonic()
                if not data:
                    if started:
                        backend.hold()
                        self._log.write("stopped", reason="client disconnected",
                                        p=list(current_state(True).p_world_gripper))
                    self._log.write("disconnect")
                    self.last_outcome = "disconnected"
                    return
                try:
                    lines = reader.feed(data)
                except P.ProtocolError as exc:
                    fault(exc.code, str(exc))
                for line in lines:
                    if not line.strip():
                        continue
                    last_msg = now
                    try:
                        msg = P.decode(line)
                    except P.ProtocolError as exc:
                        fault(exc.code, str(exc))
                    kind = msg["type"]
                    if kind not in P.CLIENT_TYPES:
                        fault("protocol", f"unknown message type {kind!r}")
                    if kind == "hello":
                        if phase != "hello":
                            fault("protocol", "hello sent twice")
                        try:
                            version, start, scenario, sim = P.parse_hello(msg)
                        except P.ProtocolError as exc:
                            fault(exc.code, str(exc))
                        if version != P.PROTOCOL_VERSION:
                            fault("version", f"client speaks version {version}, this server "
                                  f"speaks {P.PROTOCOL_VERSION}")
                        if not self.limits.contains(start.gripper_world):
                            fault("workspace", f"start {start.gripper_world} m is outside "
                                  f"the workspace {self.limits.workspace}")
                        try:
                            backend.reset(scenario, start, sim)
                        except RobotError as exc:
                            fault("backend", str(exc))
                        if hasattr(backend, "set_rate"):
                            rate = msg.get("rate_hz", 250.0)
                            if isinstance(rate, int | float) and not isinstance(rate, bool):
                                backend.set_rate(float(rate))
                        started = True
                        guard = LimitGuard(self.limits, backend.position)
                        phase = "ready"
                        self._log.write("welcome", start=start.to_dict(),
                                        backend=backend.name)
                        self._send(conn, P.welcome(backend=backend.name, limits=self.limits,
                                                   watchdog_s=self.watchdog_s,
                                                   heartbeat_s=self.heartbeat_s,
                                                   state_=current_state()))
                    elif phase == "hello":
                        fault("protocol", f"expected hello, got {kind!r}")
                    elif kind == "heartbeat":
                        pass
                    elif kind == "stop":
                        backend.hold()
                        st = current_state(True)
                        reason = str(msg.get("reason", ""))
                        self._log.write("stopped", reason=f"client:{reason}",
                                        p=list(st.p_world_gripper))
                        self._send(conn, P.stopped(reason, st))
                        self.last_outcome = "stopped"
                        return
                    else:  # setpoint
                        try:
                            sp = P.parse_setpoint(msg)
                        except P.ProtocolError as exc:
                            fault(exc.code, str(exc))
                        if first_sp is not None:
                            lead = (sp.t - first_sp[0]) - (now - first_sp[1])
                            if lead > self.lead_tolerance_s:
                                fault("ahead_of_time", f"setpoint {sp.seq} (t = {sp.t:.4f} s) "
                                      f"arrived {lead:.3f} s ahead of the wall clock")
                        try:
                            guard.check(sp)
                        except LimitViolation as exc:
                            fault(exc.code, str(exc))
                        if first_sp is None:
                            first_sp = (sp.t, now)
                        backend.apply(sp, now)
                        last_seq, last_t = sp.seq, sp.t
                        last_sp_wall = now
                        phase = "streaming"
                        self._log.write("applied", seq=sp.seq, t=sp.t,
                                        p=list(sp.p_world_gripper),
                                        v=list(sp.v_world_gripper), arrival=now)
                        self._send(conn, P.state(current_state()))
        except _SessionEnd:
            if started:
                backend.hold()
            return


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="rrt-inhand robot-server",
        description="Reference robot-side server of the rrt-inhand streaming protocol "
                    "(newline-delimited JSON over TCP, loopback only).")
    ap.add_argument("--backend", choices=("sim", "kinematic"), default="kinematic")
    ap.add_argument("--host", default="127.0.0.1", help="loopback address (default 127.0.0.1)")
    ap.add_argument("--port", type=_port, default=0, help="TCP port; 0 picks a free one")
    ap.add_argument("--max-speed", type=float, default=Limits.max_speed, help="m/s")
    ap.add_argument("--max-accel", type=float, default=Limits.max_accel, help="m/s^2")
    ap.add_argument("--workspace", type=float, nargs=4, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                    default=list(Limits().workspace), help="m")
    ap.add_argument("--max-start-offset", type=float, default=Limits.max_start_offset,
                    help="m")
    ap.add_argument("--watchdog", type=float, default=0.1, help="s without setpoints before "
                    "motion stops")
    ap.add_argument("--idle-timeout", type=float, default=2.0, help="s of client silence "
                    "before the session ends")
    ap.add_argument("--log", default=None, help="JSON-lines event log")
    ap.add_argument("--once", action="store_true", help="serve one session, then exit")
    return ap


def _port(text: str) -> int:
    try:
        p = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"port must be 0-65535, got {p}")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; prints ``listening on HOST:PORT`` on stdout once bound. Exit codes:
    0 after a clean shutdown (SIGINT/SIGTERM or ``--once``), 2 on bad arguments."""
    args = _parser().parse_args(argv)
    try:
        limits = Limits(workspace=tuple(args.workspace), max_speed=args.max_speed,
                        max_accel=args.max_accel, max_start_offset=args.max_start_offset)
        server = RobotServer(args.backend, host=args.host, port=args.port, limits=limits,
                             watchdog_s=args.watchdog, idle_timeout_s=args.idle_timeout,
                             log_path=args.log)
    except (ValueError, OSError) as exc:
        print(f"rrt-inhand robot-server: {exc}", file=sys.stderr)
        return 2

    def _term(signum, frame):  # noqa: ARG001
        server.shutdown()

    old = signal.signal(signal.SIGTERM, _term)
    host, port = server.address
    print(f"listening on {host}:{port} (backend {args.backend})", flush=True)
    try:
        if args.once:
            while not server.serve_one(timeout=0.5) and not server._stop.is_set():
                pass
        else:
            server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
        signal.signal(signal.SIGTERM, old)
    return 0


if __name__ == "__main__":
    sys.exit(main())
