"""Client driver of the streaming protocol: ``tcp://HOST:PORT`` (``docs/protocol.md``).

A reader thread turns the server's messages into the latest :class:`RobotState` and records
the first error; a heartbeat thread answers the server's heartbeats (they do not keep an idle
session open: the server ends a session without setpoints after its ``idle_timeout_s``). Every
method raises :class:`~rrt_inhand.errors.RobotError` with the reason (the server's error code
and message, a lost connection, or missing feedback) once the session has failed.

The robot applies one setpoint per control period (``period_s`` of its welcome): ``send``
refuses setpoints whose times are not one period apart, and the states lag the sends by the
server's playout delay (``watchdog_s``).
"""

from __future__ import annotations

import contextlib
import math
import os
import socket
import threading
import time
from collections.abc import Mapping
from urllib.parse import urlsplit

from rrt_inhand.errors import RobotError
from rrt_inhand.execution import protocol as P
from rrt_inhand.execution.driver import Limits, RobotState, Setpoint, StartPose

__all__ = ["TcpDriver", "parse_url"]


def parse_url(url: str) -> tuple[str, int]:
    """``tcp://HOST:PORT`` -> (host, port); :class:`ValueError` otherwise."""
    parts = urlsplit(url)
    if parts.scheme != "tcp" or not parts.hostname or parts.port is None:
        raise ValueError(f"robot address must look like tcp://HOST:PORT, got {url!r}")
    return parts.hostname, parts.port


TOKEN_ENV = "RRT_INHAND_ROBOT_TOKEN_FILE"


def _token_from_env() -> str | None:
    path = os.environ.get(TOKEN_ENV)
    if not path:
        return None
    try:
        with open(path, encoding="utf-8") as f:
            token = f.read(1 << 16).strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{TOKEN_ENV}: cannot read {path}: {exc}") from None
    if not token:
        raise ValueError(f"{TOKEN_ENV}: {path} is empty")
    return token


class RemoteError(RobotError):
    """The robot reported an error; ``code`` is the protocol's error code."""

    def __init__(self, code: str, message: str) -> None:
        self.code = code
        super().__init__(f"robot reported {code}: {message}")


class TcpDriver:
    """Streams setpoints to a robot server (real time: the caller paces them).

    ``feedback_timeout`` (s): longest silence from the server before the run is declared
    lost; ``heartbeat_s`` (s): idle heartbeat period; ``sim``: options forwarded in the hello
    (sim backend only); ``token``: the server's shared secret (default: the file named by the
    environment variable ``RRT_INHAND_ROBOT_TOKEN_FILE``, if set). Remote hosts need
    ``allow_remote=True``. ``round_trips`` collects the time (s) from sending each setpoint to
    receiving its state (it includes the server's playout delay).
    """

    realtime = True

    def __init__(self, url: str, *, connect_timeout: float = 2.0,
                 feedback_timeout: float = 0.5, heartbeat_s: float = 0.2,
                 rate_hz: float = 250.0, sim: Mapping | None = None,
                 allow_remote: bool = False, token: str | None = None) -> None:
        self.host, self.port = parse_url(url)
        if not allow_remote and not P.is_loopback(self.host):
            raise ValueError(f"{url}: only loopback robots are allowed (allow_remote=True to "
                             "override)")
        self.connect_timeout = connect_timeout
        self.feedback_timeout = feedback_timeout
        self.heartbeat_s = heartbeat_s
        self.rate_hz = rate_hz
        self.sim = dict(sim) if sim else None
        if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
        self.token = token if token is not None else _token_from_env()
        self.welcome: P.Welcome | None = None
        self.period_s = 1.0 / rate_hz
        self._last_sent: Setpoint | None = None
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()  # socket writes
        self._cv = threading.Condition()
        self._state: RobotState | None = None
        self._error: RobotError | None = None
        self._stopped_msg: dict | None = None
        self._welcome: dict | None = None
        self._last_rx = 0.0
        self._last_tx = 0.0
        self._closed = threading.Event()
        self._threads: list[threading.Thread] = []
        self._limits: Limits | None = None
        self.backend = ""
        self.server_watchdog_s = 0.0
        self.states_received = 0
        self.round_trips: list[float] = []  # s, setpoint sent -> its state received
        self._sent_at: dict[int, float] = {}

    # -- internals -------------------------------------------------------------------------------
    def _fail(self, err: RobotError) -> None:
        with self._cv:
            if self._error is None:
                self._error = err
            self._cv.notify_all()

    def _raise_if_failed(self) -> None:
        if self._error is not None:
            raise self._error

    def _write(self, msg: Mapping) -> None:
        if self._sock is None:
            raise RobotError("not connected to the robot")
        data = P.encode(msg)
        try:
            with self._lock:
                self._sock.sendall(data)
                self._last_tx = time.monotonic()
        except OSError as exc:
            self._fail(RobotError(f"connection to the robot at {self.host}:{self.port} lost "
                                  f"while sending: {exc}"))
            self._raise_if_failed()

    def _reader(self) -> None:
        reader = P.LineReader()
        sock = self._sock
        while not self._closed.is_set():
            try:
                data = sock.recv(1 << 16)
            except TimeoutError:
                continue
            except OSError as exc:
                if not self._closed.is_set():
                    self._fail(RobotError(f"connection to the robot lost: {exc}"))
                return
            if not data:
                if not self._closed.is_set() and self._stopped_msg is None:
                    self._fail(RobotError(f"the robot at {self.host}:{self.port} closed the "
                                          "connection"))
                with self._cv:
                    self._cv.notify_all()
                return
            try:
                lines = reader.feed(data)
                msgs = [P.decode(line) for line in lines if line.strip()]
            except P.ProtocolError as exc:
                self._fail(RobotError(f"the robot sent a malformed message: {exc}"))
                return
            for msg in msgs:
                self._handle(msg)

    def _handle(self, msg: dict) -> None:
        kind = msg["type"]
        with self._cv:
            self._last_rx = time.monotonic()
            try:
                if kind == "error":
                    err = RemoteError(str(msg.get("code", "unknown")),
                                      str(msg.get("message", "")))
                    if self._error is None:
                        self._error = err
                elif kind in ("state", "stopped") or (kind == "heartbeat" and "state" in msg):
                    self._state = P.parse_state(msg)
                    if kind == "state":
                        self.states_received += 1
                        sent = self._sent_at.pop(self._state.seq, None)
                        if sent is not None and len(self.round_trips) < 100_000:
                            self.round_trips.append(self._last_rx - sent)
                    if kind == "stopped":
                        self._stopped_msg = msg
                elif kind == "welcome":
                    self._welcome = msg
            except P.ProtocolError as exc:
                if self._error is None:
                    self._error = RobotError(f"the robot sent a malformed {kind}: {exc}")
            self._cv.notify_all()

    def _heartbeats(self) -> None:
        while not self._closed.wait(self.heartbeat_s / 2):
            if self._error is not None:
                return
            if time.monotonic() - self._last_tx >= self.heartbeat_s:
                with contextlib.suppress(RobotError):
                    self._write(P.heartbeat(time.time()))

    # -- Driver ----------------------------------------------------------------------------------
    @property
    def limits(self) -> Limits:
        if self._limits is None:
            raise RobotError("not connected to the robot")
        return self._limits

    def connect(self, scenario: Mapping, start: StartPose) -> RobotState:
        """Open the session (hello/welcome); returns the robot's state at the start."""
        if self._sock is not None:
            raise RobotError("already connected; close() first")
        try:
            sock = socket.create_connection((self.host, self.port), timeout=self.connect_timeout)
        except OSError as exc:
            raise RobotError(f"cannot reach the robot at {self.host}:{self.port}: {exc}") from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(0.2)
        self._sock = sock
        self._closed.clear()
        self._error = None
        self._welcome = None
        self._stopped_msg = None
        t = threading.Thread(target=self._reader, name="rrt-inhand-tcp-reader", daemon=True)
        t.start()
        self._threads = [t]
        self._last_sent = None
        self._write(P.hello(start, scenario=scenario, rate_hz=self.rate_hz, sim=self.sim,
                            token=self.token))
        deadline = time.monotonic() + max(self.connect_timeout, 10.0)
        with self._cv:
            while self._welcome is None and self._error is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cv.wait(left)
        if self._error is not None:
            err = self._error
            self.close()
            raise err
        if self._welcome is None:
            self.close()
            raise RobotError(f"the robot at {self.host}:{self.port} did not answer the hello")
        try:
            wel = P.parse_welcome(self._welcome)
        except P.ProtocolError as exc:
            self.close()
            raise RobotError(f"bad welcome from the robot: {exc}") from exc
        self._limits, self.server_watchdog_s, self.backend = wel.limits, wel.watchdog_s, \
            wel.backend
        self.period_s = wel.period_s
        self.welcome = wel
        with self._cv:
            self._state = wel.state
        st = wel.state
        hb = threading.Thread(target=self._heartbeats, name="rrt-inhand-tcp-heartbeat",
                              daemon=True)
        hb.start()
        self._threads.append(hb)
        return st

    def send(self, setpoint: Setpoint) -> RobotState:
        """Send one setpoint; returns the latest state received (it lags by the round trip)."""
        self._raise_if_failed()
        if self._stopped_msg is not None:
            raise RobotError("the robot has stopped; connect again to run")
        prev = self._last_sent
        if prev is not None and not math.isclose(setpoint.t - prev.t, self.period_s,
                                                 rel_tol=1e-6, abs_tol=1e-9):
            raise RobotError(f"setpoint {setpoint.seq} is {setpoint.t - prev.t:.6g} s after "
                             f"the previous one; the robot applies one per {self.period_s:g} s "
                             "(time-parameterise at its rate)")
        self._sent_at[setpoint.seq] = time.monotonic()
        self._write(P.setpoint(setpoint))
        self._last_sent = setpoint
        if time.monotonic() - self._last_rx > self.feedback_timeout:
            self._fail(RobotError(f"no feedback from the robot for more than "
                                  f"{self.feedback_timeout} s"))
        self._raise_if_failed()
        return self._state

    def read_state(self) -> RobotState:
        self._raise_if_failed()
        if self._state is None:
            raise RobotError("not connected to the robot")
        return self._state

    def wait_for_seq(self, seq: int, timeout: float = 1.0) -> RobotState:
        """Block until the robot reports setpoint ``seq`` applied (or fail)."""
        deadline = time.monotonic() + timeout
        with self._cv:
            while self._error is None and (self._state is None or self._state.seq < seq):
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._cv.wait(left)
        self._raise_if_failed()
        if self._state is None or self._state.seq < seq:
            raise RobotError(f"the robot did not confirm setpoint {seq} within {timeout} s")
        return self._state

    def stop(self, reason: str = "done", timeout: float = 1.0, *, now: bool = False
             ) -> RobotState:
        """Ask the robot to halt; waits for its ``stopped`` and closes the session. The robot
        first applies the setpoints it has received (at most its playout delay of motion)
        unless ``now``; ``timeout`` (s) is on top of that delay."""
        self._raise_if_failed()
        if self._stopped_msg is None:
            self._write(P.stop(reason, now=now))
            deadline = time.monotonic() + timeout + 2.0 * self.server_watchdog_s
            with self._cv:
                while self._stopped_msg is None and self._error is None:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    self._cv.wait(left)
            self._raise_if_failed()
            if self._stopped_msg is None:
                raise RobotError(f"the robot did not confirm the stop within {timeout} s")
        st = self._state
        self.close()
        return st

    def close(self) -> None:
        self._closed.set()
        sock, self._sock = self._sock, None
        if sock is not None:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            with contextlib.suppress(OSError):
                sock.close()
        for t in self._threads:
            if t is not threading.current_thread():
                t.join(timeout=1.0)
        self._threads = []
