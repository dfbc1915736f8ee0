"""Reference robot-side server of the streaming protocol (``docs/protocol.md``).

It serves one controlling client at a time and moves a backend:

- ``kinematic``: an ideal robot, the gripper is at the last applied setpoint;
- ``sim``: the MuJoCo robot of :mod:`rrt_inhand.execution.sim`, stepped in real time (the
  client's hello must carry the scenario; its ``sim`` object may set ``true_grasp``,
  ``true_com``, ``true_mass``, ``true_friction``, ``timestep``, ``preload_force``, ``depth``,
  each range-checked by :func:`~rrt_inhand.execution.protocol.parse_sim_options`).

Safety is judged here, on the server's own clock and the robot's own motion, never on what the
client claims:

- every field of every message is type- and range-checked before use (``malformed``);
- setpoints are applied one per control period ``1 / rate_hz`` at fixed ticks: setpoint ``k``
  at ``T_0 + k period + watchdog_s`` where ``T_0`` is the arrival of setpoint 0 (the
  ``watchdog_s`` playout delay absorbs the client's jitter); each passes
  :class:`~rrt_inhand.execution.driver.StreamGuard` (order, workspace, start offset from
  the MEASURED position, per-period step, second difference of the applied positions) when it
  arrives; the client's ``t`` only has to increase;
- a setpoint not received by its tick (the client stalled longer than ``watchdog_s``), one
  that arrives more than ``lead_tolerance_s`` before its slot, or a server loop that fell
  ``watchdog_s`` behind its ticks is a fault: nothing buffered is applied late;
- one controlling session: another client gets ``error busy`` at once; a session with no
  setpoint and no ``stop`` within ``idle_timeout_s`` of its ``welcome`` (or no hello within
  ``idle_timeout_s`` of connecting) ends (``idle_timeout``; heartbeats do not keep it);
- :meth:`RobotServer.shutdown` (SIGTERM/SIGINT in :func:`main`) holds the robot and sends
  ``error shutdown``; any other exception inside a session becomes ``error internal``;
- with a token (``--token-file``) the hello must carry it (constant-time compare); binding a
  non-loopback address requires one.

Any fault holds the robot still, discards the queued setpoints, sends an ``error`` and closes
the session; the server goes on serving. ``log_path`` (JSON lines) records every applied
setpoint, fault, refusal and stop.

Run it with ``python -m rrt_inhand.execution.server --backend kinematic --port 0`` (the CLI's
``rrt-inhand robot-server`` calls :func:`main`).
"""

from __future__ import annotations

import argparse
import contextlib
import hmac
import json
import math
import queue
import select
import signal
import socket
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from rrt_inhand.errors import RobotError
from rrt_inhand.execution import protocol as P
from rrt_inhand.execution.driver import (
    Limits,
    LimitViolation,
    RobotState,
    Setpoint,
    StartPose,
    StreamGuard,
)

__all__ = ["RobotServer", "main"]

_MAX_OUT = 1 << 18  # bytes queued for a client that does not read before it is dropped
_SNDBUF = 1 << 16  # bytes of kernel send buffer per client: states are not queued for seconds


class _KinematicBackend:
    """An ideal robot: the commanded position is the measured one; its velocity is the last
    applied step divided by the period."""

    name = "kinematic"

    def __init__(self, period: float) -> None:
        self.period = period
        self.p = np.zeros(2)
        self.v = np.zeros(2)

    def reset(self, scenario: Mapping | None, start: StartPose, sim: Mapping) -> None:
        if sim:
            raise RobotError("sim options need the sim backend")
        self.p = np.asarray(start.gripper_world, dtype=float)
        self.v = np.zeros(2)

    def apply(self, sp: Setpoint, tick: float) -> None:
        p = np.asarray(sp.p_world_gripper, dtype=float)
        self.v = (p - self.p) / self.period
        self.p = p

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

    commanded = position


class _SimBackend:
    """The MuJoCo robot in real time: physics is stepped to the wall clock. After the tick of
    setpoint ``k`` the servo target moves linearly from ``c_{k-1}`` to ``c_k`` over one period
    (fed-forward velocity ``(c_k - c_{k-1}) / period``), then rests there: the robot never
    goes beyond an applied position and never uses the client's ``v``."""

    name = "sim"
    max_steps_per_call = 40

    def __init__(self, period: float) -> None:
        self.period = period
        self.driver = None
        self._wall0 = 0.0
        self._sim0 = 0.0
        self._c0 = np.zeros(2)  # segment start (robot frame), m
        self._c1 = np.zeros(2)  # segment end = the last applied position, m
        self._tick = -math.inf
        self.lag = 0.0  # s, how far physics trails the wall clock at worst

    def reset(self, scenario: Mapping | None, start: StartPose, sim: Mapping) -> None:
        from rrt_inhand.execution.sim import SimDriver, SimOptions
        from rrt_inhand.formats.scenario import scenario_from_dict

        if scenario is None:
            raise RobotError("the sim backend needs the scenario in the hello")
        try:
            scenario_from_dict(scenario)
            self.driver = SimDriver(SimOptions(**sim))
            self.driver.connect(scenario, start)
        except Exception as exc:  # noqa: BLE001 - any failure to build is the backend's
            raise RobotError(f"cannot build the simulated robot: "
                             f"{P.short(str(exc), 200)}") from None
        self._c0 = self._c1 = np.asarray(start.gripper_world, dtype=float)
        self._tick = -math.inf
        self._wall0 = time.monotonic()
        self._sim0 = self.driver.world.time

    def apply(self, sp: Setpoint, tick: float) -> None:
        self.advance(tick)
        self._c0, self._c1 = self._c1, np.asarray(sp.p_world_gripper, dtype=float)
        self._tick = tick

    def _target(self, tau: float) -> None:
        s = min(max((tau - self._tick) / self.period, 0.0), 1.0)
        p = self._c0 + s * (self._c1 - self._c0)
        v = (self._c1 - self._c0) / self.period if s < 1.0 else np.zeros(2)
        self.driver.world.set_target(p + self.driver.offset, v)

    def advance(self, now: float) -> None:
        w = self.driver.world
        h = w.model.opt.timestep
        want = self._sim0 + (now - self._wall0)
        n = int((want - w.time) / h)
        if n <= 0:
            return
        for _ in range(min(n, self.max_steps_per_call)):
            self._target(self._wall0 + (w.time + h - self._sim0))
            w.step(1)
        self.lag = max(self.lag, want - w.time)

    def hold(self) -> None:
        if self.driver is None or self.driver.world is None:
            return
        w = self.driver.world
        self._c0 = self._c1 = w.palm_position() - self.driver.offset
        self._tick = -math.inf
        w.set_target(w.palm_position(), np.zeros(2))

    def state(self, seq: int, t: float, stopped: bool) -> RobotState:
        return self.driver.state(seq, t, stopped)

    @property
    def position(self) -> tuple[float, float]:
        p = self.driver.world.palm_position() - self.driver.offset
        return (float(p[0]), float(p[1]))

    @property
    def commanded(self) -> tuple[float, float]:
        return (float(self._c1[0]), float(self._c1[1]))


class _Log:
    """JSON-lines event log written by a background thread, so that a slow disk never
    stalls the control loop; :meth:`sync` waits until everything logged so far is written."""

    def __init__(self, path: str | Path | None) -> None:
        self._f = open(path, "a", encoding="utf-8") if path else None  # noqa: SIM115
        self._q: queue.Queue = queue.Queue()
        self._thread = None
        if self._f is not None:
            self._thread = threading.Thread(target=self._writer, daemon=True,
                                            name="rrt-inhand-server-log")
            self._thread.start()

    def write(self, event: str, **fields) -> None:
        if self._f is not None:
            self._q.put({"event": event, "wall": time.time(), **fields})

    def _writer(self) -> None:
        while True:
            rec = self._q.get()
            try:
                if rec is None:
                    return
                lines = [json.dumps(rec)]
                while True:  # batch what is queued into one write
                    try:
                        more = self._q.get_nowait()
                    except queue.Empty:
                        break
                    if more is None:
                        self._q.task_done()
                        self._f.write("\n".join(lines) + "\n")
                        self._f.flush()
                        return
                    lines.append(json.dumps(more))
                    self._q.task_done()
                self._f.write("\n".join(lines) + "\n")
                self._f.flush()
            finally:
                self._q.task_done()

    def sync(self) -> None:
        if self._f is not None:
            self._q.join()

    def close(self) -> None:
        if self._f is not None:
            self._q.put(None)
            self._thread.join(timeout=5.0)
            self._f.close()
            self._f = None


class _Fault(Exception):
    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code
        self.message = message


class _End(Exception):
    def __init__(self, outcome: str) -> None:
        super().__init__(outcome)
        self.outcome = outcome


class _Session:
    """One controlling session (see the module docstring for the rules)."""

    def __init__(self, srv: RobotServer, conn: socket.socket) -> None:
        self.srv = srv
        self.conn = conn
        self.log = srv._log
        self.period = srv.period_s
        cls = _SimBackend if srv.backend_name == "sim" else _KinematicBackend
        self.backend = cls(self.period)
        self.reader = P.LineReader()
        self.out = bytearray()
        self.phase = "hello"  # -> ready -> streaming -> draining
        self.started = False
        self.guard: StreamGuard | None = None
        self.queue: deque[tuple[Setpoint, float]] = deque()
        self.slot0: float | None = None
        self.seq, self.t = -1, 0.0  # last applied
        self.opened = time.monotonic()
        self.welcomed = 0.0
        self.next_hb = math.inf
        self.stop_reason = ""

    # -- run -------------------------------------------------------------------------------------
    def run(self) -> str:
        """Serve until the session ends; returns the outcome."""
        try:
            while True:
                self._cycle()
        except _End as end:
            return end.outcome
        except _Fault as f:
            return self._fault(f.code, f.message)
        except P.ProtocolError as exc:
            return self._fault(exc.code, str(exc).split(": ", 1)[-1])
        except RobotError as exc:  # the backend failed (e.g. the simulation diverged)
            return self._fault("backend", P.short(str(exc), 300))
        except Exception as exc:  # noqa: BLE001 - a bug must not leave the robot moving
            self.log.write("internal", error=traceback.format_exc(limit=8))
            return self._fault("internal", f"server error {type(exc).__name__}: "
                               f"{P.short(str(exc), 200)}")
        finally:
            if self.started:
                with contextlib.suppress(Exception):
                    self.backend.hold()

    def _cycle(self) -> None:
        now = time.monotonic()
        if self.srv._stop.is_set():
            raise _Fault("shutdown", "the server is shutting down; the robot is held")
        self._deadlines(now)
        self._ticks(now)  # each due tick first steps the physics up to it, then applies
        if self.started:
            self.backend.advance(now)
        if self.phase != "hello" and now >= self.next_hb:  # nothing sent for heartbeat_s
            self._send(P.heartbeat(time.time(), self._state()))
        self._wait_and_read(self._timeout(now))

    def _timeout(self, now: float) -> float:
        wait = 0.002 if (self.started and self.backend.name == "sim") else 0.02
        if self.phase in ("streaming", "draining"):
            wait = min(wait, self._tick_time(self.seq + 1) - now)
        if self.phase != "hello":
            wait = min(wait, self.next_hb - now)
        return max(wait, 0.0)

    def _deadlines(self, now: float) -> None:
        idle = self.srv.idle_timeout_s
        if self.phase == "hello" and now - self.opened > idle:
            raise _Fault("idle_timeout", f"no hello within {idle} s of connecting")
        if self.phase == "ready" and now - self.welcomed > idle:
            raise _Fault("idle_timeout", f"no setpoint and no stop within {idle} s of the "
                         "welcome (heartbeats do not keep a session)")

    # -- the control ticks -------------------------------------------------------------------
    def _tick_time(self, k: int) -> float:
        return self.slot0 + k * self.period + self.srv.watchdog_s

    def _ticks(self, now: float) -> None:
        watchdog = self.srv.watchdog_s
        while self.phase in ("streaming", "draining"):
            if self.phase == "draining" and not self.queue:
                if self.seq >= 0 and now < self._tick_time(self.seq) + self.period:
                    return  # the robot is still moving to the last applied position
                self._finish_stop(self.stop_reason)
            k = self.seq + 1
            due = self._tick_time(k)
            if due > now:
                return
            if not self.queue:
                raise _Fault("watchdog", f"setpoint {k} was not received by its tick "
                             f"({now - due + watchdog:.3f} s after its slot; watchdog "
                             f"{watchdog} s): motion stopped")
            if now - due > watchdog:
                raise _Fault("watchdog", f"the server fell {now - due:.3f} s behind its "
                             f"control ticks; {len(self.queue)} buffered setpoints discarded")
            sp, arrival = self.queue.popleft()
            self.backend.apply(sp, due)
            self.seq, self.t = sp.seq, sp.t
            self.log.write("applied", seq=sp.seq, t=sp.t, p=list(sp.p_world_gripper),
                           v=list(sp.v_world_gripper), arrival=arrival, tick=due,
                           applied=now)
            self._send(P.state(self._state()))

    # -- I/O ---------------------------------------------------------------------------------
    def _send(self, msg: Mapping) -> None:
        self.next_hb = time.monotonic() + self.srv.heartbeat_s
        self.out += P.encode(msg)
        self._flush()
        if len(self.out) > _MAX_OUT:
            raise _Fault("watchdog", f"the client stopped reading ({len(self.out)} bytes "
                         "unsent)")

    def _flush(self) -> None:
        while self.out:
            try:
                n = self.conn.send(self.out)
            except (BlockingIOError, InterruptedError):
                return
            except OSError as exc:
                self._disconnected(f"send failed: {exc}")
            del self.out[:n]

    def _wait_and_read(self, timeout: float) -> None:
        srv = self.srv
        rlist = [self.conn, srv._wake_r]
        try:
            r, w, _ = select.select(rlist, [self.conn] if self.out else [], [], timeout)
        except (OSError, ValueError) as exc:
            self._disconnected(f"select failed: {exc}")
        if srv._wake_r in r:
            srv._drain_wake()
        if w:
            self._flush()
        if self.conn not in r:
            return
        try:
            data = self.conn.recv(1 << 16)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            self._disconnected("client disconnected")
        now = time.monotonic()
        for line in self.reader.feed(data):
            if line.strip():
                self._handle(line, now)

    def _disconnected(self, why: str) -> None:
        if self.started:
            self.backend.hold()
            self.log.write("stopped", reason=why, p=list(self._state(True).p_world_gripper),
                           discarded=len(self.queue))
        self.log.write("disconnect", reason=why)
        raise _End("disconnected")

    # -- messages ----------------------------------------------------------------------------
    def _handle(self, line: bytes, now: float) -> None:
        msg = P.decode(line)
        kind = msg["type"]
        handler = {"hello": self._on_hello, "setpoint": self._on_setpoint,
                   "heartbeat": self._on_heartbeat, "stop": self._on_stop}.get(kind)
        if handler is None:
            raise _Fault("protocol", f"unknown message type {P.short(kind)}")
        if kind != "hello" and self.phase == "hello":
            raise _Fault("protocol", f"expected hello, got {kind!r}")
        handler(msg, now)

    def _on_hello(self, msg: dict, now: float) -> None:
        srv = self.srv
        if self.phase != "hello":
            raise _Fault("protocol", "hello sent twice")
        version = P.hello_version(msg)
        if version != P.PROTOCOL_VERSION:
            raise _Fault("version", f"client speaks version {P.short(version)}, this server "
                         f"speaks {P.PROTOCOL_VERSION}")
        h = P.parse_hello(msg)
        srv._check_token(h.token)
        if h.rate_hz is not None and abs(h.rate_hz * self.period - 1.0) > 1e-9:
            raise _Fault("rate", f"client streams at {h.rate_hz:g} Hz, this robot runs at "
                         f"{1.0 / self.period:g} Hz")
        lim = srv.limits
        if not lim.contains(h.start.gripper_world):
            raise _Fault("workspace", f"start {h.start.gripper_world} m is outside the "
                         f"workspace {lim.workspace}")
        try:
            self.backend.reset(h.scenario, h.start, h.sim)
        except RobotError as exc:
            raise _Fault("backend", str(exc)) from None
        self.started = True
        measured = self.backend.position
        off = math.dist(measured, h.start.gripper_world)
        if off > lim.max_start_offset:
            raise _Fault("start_offset", f"the robot is {off:.6g} m from the hello's start, "
                         f"more than {lim.max_start_offset} m")
        self.guard = StreamGuard(lim, self.period, self.backend.commanded, measured)
        self.phase = "ready"
        self.welcomed = time.monotonic()
        self.next_hb = self.welcomed + srv.heartbeat_s
        self.log.write("welcome", start=h.start.to_dict(), backend=self.backend.name,
                       client=h.client)
        self._send(P.welcome(backend=self.backend.name, limits=lim, period_s=self.period,
                             watchdog_s=srv.watchdog_s, heartbeat_s=srv.heartbeat_s,
                             idle_timeout_s=srv.idle_timeout_s, state_=self._state()))

    def _on_setpoint(self, msg: dict, now: float) -> None:
        if self.phase == "draining":
            raise _Fault("protocol", "setpoint after stop")
        sp = P.parse_setpoint(msg)
        try:
            self.guard.check(sp)
        except LimitViolation as exc:
            raise _Fault(exc.code, str(exc).split(": ", 1)[-1]) from None
        if self.slot0 is None:
            self.slot0 = now
            self.phase = "streaming"
        slot = self.slot0 + sp.seq * self.period
        lead = self.srv.lead_tolerance_s
        if now < slot - lead:
            raise _Fault("ahead_of_time", f"setpoint {sp.seq} arrived {slot - now:.3f} s "
                         f"before its slot (one setpoint per {self.period:g} s; lead "
                         f"tolerance {lead} s)")
        if now > slot + self.srv.watchdog_s:
            raise _Fault("watchdog", f"setpoint {sp.seq} arrived {now - slot:.3f} s after its "
                         f"slot (watchdog {self.srv.watchdog_s} s): too late to apply")
        self.queue.append((sp, now))

    def _on_heartbeat(self, msg: dict, now: float) -> None:
        P.parse_heartbeat(msg)  # validated; it does not extend the idle deadline

    def _on_stop(self, msg: dict, now: float) -> None:
        reason, at_once = P.parse_stop(msg)
        if at_once or not self.queue or self.phase != "streaming":
            self._finish_stop(reason)
        self.phase = "draining"
        self.stop_reason = reason

    def _finish_stop(self, reason: str) -> None:
        discarded = len(self.queue)
        self.queue.clear()
        self.backend.hold()
        st = self._state(True)
        self.log.write("stopped", reason=f"client:{reason}", p=list(st.p_world_gripper),
                       discarded=discarded)
        self.srv._release(self.conn)
        self._send(P.stopped(reason, st))
        self._final_flush()
        raise _End("stopped")

    # -- faults ------------------------------------------------------------------------------
    def _state(self, stopped: bool = False) -> RobotState:
        return self.backend.state(self.seq, self.t, stopped)

    def _fault(self, code: str, message: str) -> str:
        self.log.write("fault", code=code, message=message)
        p = None
        if self.started:
            with contextlib.suppress(Exception):
                self.backend.hold()
                p = list(self._state(True).p_world_gripper)
        self.log.write("stopped", reason=f"fault:{code}", p=p, discarded=len(self.queue))
        self.queue.clear()
        self.srv._release(self.conn)  # held: a client reconnecting on the error is not busy
        with contextlib.suppress(Exception):
            self.out += P.encode(P.error(code, message))
            self._final_flush()
        return f"fault:{code}"

    def _final_flush(self, timeout: float = 0.2) -> None:
        deadline = time.monotonic() + timeout
        while self.out and time.monotonic() < deadline:
            try:
                _, w, _ = select.select([], [self.conn], [], deadline - time.monotonic())
                if w:
                    n = self.conn.send(self.out)
                    del self.out[:n]
            except (BlockingIOError, InterruptedError):
                continue
            except (OSError, ValueError):
                return


class RobotServer:
    """The reference server. ``port`` 0 picks a free port (see :attr:`address`).

    Times in s, lengths in m, ``rate_hz`` in Hz (the control rate; a hello must ask for the
    same). ``serve_forever`` handles sessions one after another until :meth:`shutdown`;
    ``serve_one`` handles exactly one. ``sessions`` counts finished ones and ``last_outcome``
    is how the last one ended ("stopped", "fault:<code>", "disconnected"); ``refused`` counts
    clients turned away busy. ``token`` (str): the shared secret a hello must carry; a
    non-loopback ``host`` needs one.
    """

    def __init__(self, backend: str = "kinematic", *, host: str = "127.0.0.1", port: int = 0,
                 limits: Limits | None = None, rate_hz: float = 250.0,
                 watchdog_s: float = 0.2, idle_timeout_s: float = 2.0,
                 heartbeat_s: float = 0.2, lead_tolerance_s: float = 0.15,
                 token: str | None = None, log_path: str | Path | None = None) -> None:
        if backend not in ("kinematic", "sim"):
            raise ValueError(f"backend must be 'kinematic' or 'sim', got {backend!r}")
        if token is not None and not (isinstance(token, str) and token.strip()):
            raise ValueError("the token must be a non-empty string")
        if not P.is_loopback(host) and token is None:
            raise ValueError(f"listening on {host!r} (not loopback) needs a token "
                             "(--token-file)")
        if not (isinstance(rate_hz, int | float) and 10.0 <= rate_hz <= 2000.0):
            raise ValueError(f"rate_hz must lie in [10, 2000] Hz, got {rate_hz!r}")
        for name, v in (("watchdog_s", watchdog_s), ("idle_timeout_s", idle_timeout_s),
                        ("heartbeat_s", heartbeat_s), ("lead_tolerance_s", lead_tolerance_s)):
            if not (isinstance(v, int | float) and math.isfinite(v) and 0 < v <= 3600):
                raise ValueError(f"{name} must be positive, got {v!r}")
        if watchdog_s < 2.0 / rate_hz:
            raise ValueError(f"watchdog_s must be at least two control periods "
                             f"({2.0 / rate_hz:g} s), got {watchdog_s}")
        self.backend_name = backend
        self.limits = limits or Limits()
        self.period_s = 1.0 / float(rate_hz)
        self.watchdog_s = float(watchdog_s)
        self.idle_timeout_s = float(idle_timeout_s)
        self.heartbeat_s = float(heartbeat_s)
        self.lead_tolerance_s = float(lead_tolerance_s)
        self._token = None if token is None else token.strip().encode("utf-8")
        self._log = _Log(log_path)
        fam = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(fam, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((host, port))
        self._sock.listen(16)
        self._sock.setblocking(False)
        self._wake_r, self._wake_w = socket.socketpair()
        self._wake_r.setblocking(False)
        self._wake_w.setblocking(False)
        self._stop = threading.Event()
        self._done = threading.Condition()
        self._lock = threading.Lock()
        self._active: socket.socket | None = None  # the connection that has the robot
        self._incoming: queue.Queue = queue.Queue()
        self._acceptor: threading.Thread | None = None
        self.sessions = 0
        self.refused = 0
        self.last_outcome: str | None = None
        self.address: tuple[str, int] = self._sock.getsockname()[:2]
        self._log.write("listening", host=self.address[0], port=self.address[1],
                        backend=backend, limits=self.limits.to_dict(), rate_hz=rate_hz,
                        watchdog_s=self.watchdog_s, token=self._token is not None)

    # -- lifecycle -------------------------------------------------------------------------------
    def shutdown(self) -> None:
        """Stop serving: a running session holds the robot and gets ``error shutdown`` at its
        next cycle (within one control period). Safe from a signal handler."""
        self._stop.set()
        with contextlib.suppress(OSError):
            self._wake_w.send(b"x")

    def close(self) -> None:
        self.shutdown()
        if self._acceptor is not None:
            self._acceptor.join(timeout=2.0)
        while not self._incoming.empty():
            conn, _ = self._incoming.get_nowait()
            with contextlib.suppress(OSError):
                conn.close()
        for s in (self._sock, self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                s.close()
        self._log.close()

    def wait_sessions(self, n: int, timeout: float) -> bool:
        """Block until ``n`` sessions have finished (True) or ``timeout`` s pass (False)."""
        with self._done:
            return self._done.wait_for(lambda: self.sessions >= n, timeout)

    def serve_forever(self) -> None:
        while not self._stop.is_set():
            self.serve_one(timeout=0.5)

    def serve_one(self, timeout: float | None = None) -> bool:
        """Wait up to ``timeout`` s (None: forever) for a client and serve it; True if one
        was served."""
        self._start_acceptor()
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self._stop.is_set():
            wait = 0.05 if deadline is None else min(0.05, deadline - time.monotonic())
            if wait <= 0:
                return False
            try:
                conn, peer = self._incoming.get(timeout=wait)
            except queue.Empty:
                continue
            self._serve(conn, peer)
            return True
        return False

    def _start_acceptor(self) -> None:
        with self._lock:
            if self._acceptor is None:
                self._acceptor = threading.Thread(target=self._accept_loop, daemon=True,
                                                  name="rrt-inhand-server-acceptor")
                self._acceptor.start()

    def _accept_loop(self) -> None:
        """Accept clients: the first while idle is handed to :meth:`serve_one`, any other gets
        ``error busy`` at once (even while a session is setting up its robot)."""
        while not self._stop.is_set():
            try:
                r, _, _ = select.select([self._sock], [], [], 0.05)
                if not r:
                    continue
                conn, peer = self._sock.accept()
            except (BlockingIOError, InterruptedError):
                continue
            except (OSError, ValueError):
                return
            with self._lock:
                hand_over = self._active is None
                if hand_over:
                    self._active = conn
            if hand_over:
                self._incoming.put((conn, peer))
            else:
                self._refuse_busy(conn, peer)

    def _serve(self, conn: socket.socket, peer) -> None:
        outcome = "internal"
        try:
            conn.setblocking(False)
            with contextlib.suppress(OSError):
                conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                conn.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, _SNDBUF)
            self._log.write("session", peer=[str(x) for x in peer[:2]])
            outcome = _Session(self, conn).run()
        except Exception:  # noqa: BLE001 - the server keeps serving whatever happened
            self._log.write("internal", error=traceback.format_exc(limit=8))
            outcome = "fault:internal"
        finally:
            self._release(conn)
            _linger_close(conn)
            self._log.sync()  # the session's events are on disk before it counts as ended
            with self._done:
                self.last_outcome = outcome
                self.sessions += 1
                self._done.notify_all()

    def _release(self, conn: socket.socket) -> None:
        """``conn``'s robot is held: the next client may take over (it is served once
        ``conn`` is closed, within 0.2 s) instead of being refused busy."""
        with self._lock:
            if self._active is conn:
                self._active = None

    def _drain_wake(self) -> None:
        with contextlib.suppress(OSError):
            while self._wake_r.recv(64):
                pass

    def _refuse_busy(self, conn: socket.socket, peer) -> None:
        self.refused += 1
        self._log.write("busy", peer=[str(x) for x in peer[:2]])
        with contextlib.suppress(OSError):
            conn.setblocking(False)
            conn.send(P.encode(P.error("busy", "another client controls the robot; try "
                                       "again when its session ends")))
        _linger_close(conn, 0.0)

    def _check_token(self, given: str | None) -> None:
        if self._token is None:
            return
        ok = given is not None and hmac.compare_digest(given.encode("utf-8"), self._token)
        if not ok:
            raise _Fault("auth", "missing or wrong token")


def _linger_close(conn: socket.socket, timeout: float = 0.2) -> None:
    """Half-close, then read and drop what the client still sends (up to ``timeout`` s, 1 MiB)
    so that closing does not reset the connection and lose the last message sent to it."""
    with contextlib.suppress(OSError):
        conn.shutdown(socket.SHUT_WR)
    deadline = time.monotonic() + timeout
    total = 0
    with contextlib.suppress(OSError, ValueError):
        while total < P.MAX_LINE:
            r, _, _ = select.select([conn], [], [], max(deadline - time.monotonic(), 0.0))
            if not r:
                break
            data = conn.recv(1 << 16)
            if not data:
                break
            total += len(data)
    with contextlib.suppress(OSError):
        conn.close()


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="rrt-inhand robot-server",
        description="Reference robot-side server of the rrt-inhand streaming protocol "
                    "(newline-delimited JSON over TCP; loopback unless --token-file).")
    ap.add_argument("--backend", choices=("sim", "kinematic"), default="kinematic")
    ap.add_argument("--host", default="127.0.0.1",
                    help="address to listen on (default 127.0.0.1; others need --token-file)")
    ap.add_argument("--port", type=_port, default=0, help="TCP port; 0 picks a free one")
    ap.add_argument("--rate-hz", type=float, default=250.0,
                    help="control rate, Hz (10 to 2000; a client must stream at it)")
    ap.add_argument("--max-speed", type=float, default=Limits.max_speed, help="m/s")
    ap.add_argument("--max-accel", type=float, default=Limits.max_accel, help="m/s^2")
    ap.add_argument("--workspace", type=float, nargs=4, metavar=("XMIN", "XMAX", "YMIN", "YMAX"),
                    default=list(Limits().workspace), help="m")
    ap.add_argument("--max-start-offset", type=float, default=Limits.max_start_offset,
                    help="m")
    ap.add_argument("--watchdog", type=float, default=0.2, help="s: playout delay; a setpoint "
                    "later than this after its slot stops the robot")
    ap.add_argument("--idle-timeout", type=float, default=2.0, help="s after the welcome "
                    "without a setpoint or stop before the session ends")
    ap.add_argument("--token-file", default=None, help="file holding a shared secret the "
                    "client's hello must carry")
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


def _read_token(path: str | None) -> str | None:
    if path is None:
        return None
    try:
        with open(path, encoding="utf-8") as f:
            token = f.read(_MAX_OUT).strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"--token-file: cannot read {path}: {exc}") from None
    if not token:
        raise ValueError(f"--token-file: {path} is empty")
    return token


def main(argv: Sequence[str] | None = None) -> int:
    """CLI entry point; prints ``listening on HOST:PORT`` on stdout once bound. Exit codes:
    0 after a clean shutdown (SIGINT/SIGTERM or ``--once``), 2 on bad arguments (one line)."""
    args = _parser().parse_args(argv)
    try:
        limits = Limits(workspace=tuple(args.workspace), max_speed=args.max_speed,
                        max_accel=args.max_accel, max_start_offset=args.max_start_offset)
        server = RobotServer(args.backend, host=args.host, port=args.port, limits=limits,
                             rate_hz=args.rate_hz, watchdog_s=args.watchdog,
                             idle_timeout_s=args.idle_timeout,
                             token=_read_token(args.token_file), log_path=args.log)
    except (ValueError, OSError) as exc:
        print(f"rrt-inhand robot-server: {exc}", file=sys.stderr)
        return 2

    def _term(signum, frame):  # noqa: ARG001
        server.shutdown()

    old = {s: signal.signal(s, _term) for s in (signal.SIGTERM, signal.SIGINT)}
    host, port = server.address
    print(f"listening on {host}:{port} (backend {args.backend})", flush=True)
    try:
        if args.once:
            while not server.serve_one(timeout=0.5) and not server._stop.is_set():
                pass
        else:
            server.serve_forever()
    finally:
        server.close()
        for s, h in old.items():
            signal.signal(s, h)
    return 0


if __name__ == "__main__":
    sys.exit(main())
