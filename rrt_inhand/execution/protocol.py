"""The robot streaming protocol: newline-delimited JSON over TCP (``docs/protocol.md``).

Every message is one JSON object on one line (UTF-8, ``\\n``-terminated, at most
:data:`MAX_LINE` bytes) with a string ``type``. This module encodes and decodes messages and
validates their fields; it does no I/O except :class:`LineReader`, which splits a byte stream
into lines.
"""

from __future__ import annotations

import ipaddress
import json
import math
from collections.abc import Mapping

from rrt_inhand.errors import RobotError
from rrt_inhand.execution.driver import Limits, RobotState, Setpoint, StartPose

__all__ = [
    "CLIENT_TYPES",
    "ERROR_CODES",
    "MAX_LINE",
    "PROTOCOL_VERSION",
    "SERVER_TYPES",
    "LineReader",
    "ProtocolError",
    "decode",
    "encode",
    "error",
    "heartbeat",
    "hello",
    "parse_hello",
    "parse_setpoint",
    "parse_state",
    "parse_welcome",
    "setpoint",
    "state",
    "stop",
    "stopped",
    "welcome",
]

PROTOCOL_VERSION = 1
MAX_LINE = 1 << 20  # bytes; a hello carries the scenario
CLIENT_TYPES = ("hello", "setpoint", "heartbeat", "stop")
SERVER_TYPES = ("welcome", "state", "heartbeat", "stopped", "error")
ERROR_CODES = (
    "version", "malformed", "protocol", "out_of_order", "workspace", "speed", "accel",
    "start_offset", "ahead_of_time", "watchdog", "idle_timeout", "backend", "busy",
)


class ProtocolError(RobotError):
    """A message broke the protocol; ``code`` is one of :data:`ERROR_CODES`."""

    def __init__(self, code: str, message: str) -> None:
        self.code = code
        super().__init__(f"{code}: {message}")


def is_loopback(host: str) -> bool:
    """True for ``localhost`` and loopback addresses (the only ones the tools talk to by
    default)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def encode(msg: Mapping) -> bytes:
    """One message as a line of bytes (rejects NaN/inf)."""
    try:
        text = json.dumps(msg, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ProtocolError("malformed", f"cannot encode message: {exc}") from exc
    return text.encode("utf-8") + b"\n"


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name}")


def decode(line: bytes) -> dict:
    """Parse one line into a message dict with a string ``type``; :class:`ProtocolError`
    ``malformed`` otherwise (invalid UTF-8 or JSON, not an object, no type, NaN/inf)."""
    if len(line) > MAX_LINE:
        raise ProtocolError("malformed", f"line of {len(line)} bytes exceeds {MAX_LINE}")
    try:
        msg = json.loads(line.decode("utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError) as exc:
        raise ProtocolError("malformed", f"not a JSON line: {exc}") from None
    if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
        raise ProtocolError("malformed", "a message must be a JSON object with a string 'type'")
    return msg


class LineReader:
    """Accumulates received bytes and returns complete lines (without the newline)."""

    def __init__(self, max_line: int = MAX_LINE) -> None:
        self._buf = bytearray()
        self._max = max_line

    def feed(self, data: bytes) -> list[bytes]:
        self._buf.extend(data)
        lines = []
        while True:
            i = self._buf.find(b"\n")
            if i < 0:
                break
            lines.append(bytes(self._buf[:i]))
            del self._buf[: i + 1]
        if len(self._buf) > self._max:
            raise ProtocolError("malformed", f"no newline within {self._max} bytes")
        return lines


def _number(msg: Mapping, key: str) -> float:
    v = msg.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ProtocolError("malformed", f"'{key}' must be a finite number, got {v!r}")
    return float(v)


def _pair(msg: Mapping, key: str) -> tuple[float, float]:
    v = msg.get(key)
    if (not isinstance(v, list) or len(v) != 2
            or any(isinstance(c, bool) or not isinstance(c, int | float) for c in v)
            or not all(math.isfinite(c) for c in v)):
        raise ProtocolError("malformed", f"'{key}' must be [x, y] of finite numbers, got {v!r}")
    return (float(v[0]), float(v[1]))


# -- client -> server ------------------------------------------------------------------------
def hello(start: StartPose, *, scenario: Mapping | None = None, rate_hz: float = 250.0,
          sim: Mapping | None = None, version: int = PROTOCOL_VERSION,
          client: str = "rrt-inhand") -> dict:
    msg = {"type": "hello", "version": version, "client": client, "rate_hz": float(rate_hz),
           "start": start.to_dict()}
    if scenario is not None:
        msg["scenario"] = scenario
    if sim is not None:
        msg["sim"] = dict(sim)
    return msg


def parse_hello(msg: Mapping) -> tuple[int, StartPose, dict | None, dict]:
    """(version, start, scenario or None, sim options) of a hello; the version is checked by
    the caller (so that it can answer with the versions it speaks)."""
    v = msg.get("version")
    if isinstance(v, bool) or not isinstance(v, int):
        raise ProtocolError("malformed", f"'version' must be an integer, got {v!r}")
    st = msg.get("start")
    if not isinstance(st, Mapping):
        raise ProtocolError("malformed", "'start' must be an object with angle, grasp, "
                            "gripper_world")
    try:
        start = StartPose(angle=_number(st, "angle"), grasp=_pair(st, "grasp"),
                          gripper_world=_pair(st, "gripper_world"))
    except ProtocolError:
        raise
    scenario = msg.get("scenario")
    if scenario is not None and not isinstance(scenario, Mapping):
        raise ProtocolError("malformed", "'scenario' must be an object")
    sim = msg.get("sim") or {}
    if not isinstance(sim, Mapping):
        raise ProtocolError("malformed", "'sim' must be an object")
    return v, start, (dict(scenario) if scenario is not None else None), dict(sim)


def setpoint(sp: Setpoint) -> dict:
    return {"type": "setpoint", "seq": sp.seq, "t": sp.t, "p": list(sp.p_world_gripper),
            "v": list(sp.v_world_gripper)}


def parse_setpoint(msg: Mapping) -> Setpoint:
    seq = msg.get("seq")
    if isinstance(seq, bool) or not isinstance(seq, int) or seq < 0:
        raise ProtocolError("malformed", f"'seq' must be a non-negative integer, got {seq!r}")
    return Setpoint(seq=seq, t=_number(msg, "t"), p_world_gripper=_pair(msg, "p"),
                    v_world_gripper=_pair(msg, "v"))


def heartbeat(t_wall: float, state_: RobotState | None = None) -> dict:
    msg = {"type": "heartbeat", "t_wall": float(t_wall)}
    if state_ is not None:
        msg["state"] = state_.to_dict()
    return msg


def stop(reason: str = "done") -> dict:
    return {"type": "stop", "reason": str(reason)}


# -- server -> client ------------------------------------------------------------------------
def welcome(*, backend: str, limits: Limits, watchdog_s: float, heartbeat_s: float,
            state_: RobotState, server: str = "rrt-inhand-reference") -> dict:
    return {"type": "welcome", "version": PROTOCOL_VERSION, "server": server,
            "backend": backend, "limits": limits.to_dict(), "watchdog_s": watchdog_s,
            "heartbeat_s": heartbeat_s, "state": state_.to_dict()}


def parse_welcome(msg: Mapping) -> tuple[Limits, float, float, RobotState, str]:
    """(limits, watchdog_s, heartbeat_s, state, backend) of a welcome."""
    if msg.get("version") != PROTOCOL_VERSION:
        raise ProtocolError("version", f"server speaks version {msg.get('version')!r}, this "
                            f"client {PROTOCOL_VERSION}")
    try:
        limits = Limits.from_dict(msg["limits"])
        st = RobotState.from_dict(msg["state"])
        return (limits, float(msg["watchdog_s"]), float(msg["heartbeat_s"]), st,
                str(msg.get("backend", "")))
    except (KeyError, TypeError, ValueError) as exc:
        raise ProtocolError("malformed", f"bad welcome: {exc}") from None


def state(state_: RobotState) -> dict:
    return {"type": "state", "state": state_.to_dict()}


def parse_state(msg: Mapping) -> RobotState:
    try:
        return RobotState.from_dict(msg["state"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ProtocolError("malformed", f"bad state: {exc}") from None


def stopped(reason: str, state_: RobotState) -> dict:
    return {"type": "stopped", "reason": str(reason), "state": state_.to_dict()}


def error(code: str, message: str) -> dict:
    return {"type": "error", "code": code, "message": message,
            "versions": [PROTOCOL_VERSION]}
