"""The robot streaming protocol: newline-delimited JSON over TCP (``docs/protocol.md``).

Every message is one JSON object on one line (UTF-8, ``\\n``-terminated, at most
:data:`MAX_LINE` bytes) with a string ``type``. This module encodes and decodes messages and
validates every field a server or client uses (type AND range: a 400-digit integer, a bool
where a number belongs, ``1e400``, a nested list where a pair belongs are all
:class:`ProtocolError` ``malformed``, never another exception); it does no I/O except
:class:`LineReader`, which splits a byte stream into lines.
"""

from __future__ import annotations

import ipaddress
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass

from rrt_inhand.errors import RobotError
from rrt_inhand.execution.driver import Limits, RobotState, Setpoint, StartPose

__all__ = [
    "CLIENT_TYPES",
    "ERROR_CODES",
    "MAX_LINE",
    "PROTOCOL_VERSION",
    "SERVER_TYPES",
    "SIM_KEYS",
    "Hello",
    "LineReader",
    "ProtocolError",
    "Welcome",
    "decode",
    "encode",
    "error",
    "heartbeat",
    "hello",
    "hello_version",
    "parse_heartbeat",
    "parse_hello",
    "parse_setpoint",
    "parse_sim_options",
    "parse_state",
    "parse_stop",
    "parse_welcome",
    "setpoint",
    "state",
    "stop",
    "stopped",
    "welcome",
]

PROTOCOL_VERSION = 2
MAX_LINE = 1 << 20  # bytes; a hello carries the scenario
CLIENT_TYPES = ("hello", "setpoint", "heartbeat", "stop")
SERVER_TYPES = ("welcome", "state", "heartbeat", "stopped", "error")
ERROR_CODES = (
    "version", "malformed", "protocol", "auth", "rate", "out_of_order", "workspace", "speed",
    "accel", "start_offset", "ahead_of_time", "watchdog", "idle_timeout", "backend", "busy",
    "shutdown", "internal",
)
SIM_KEYS = ("true_grasp", "true_com", "true_mass", "true_friction", "timestep",
            "preload_force", "depth")

_INT_MAX = 2**53  # largest integer a JSON number carries exactly as a double
_COORD_MAX = 1e6  # m or m/s; anything larger is junk before any limit is consulted
_TIME_MAX = 1e9  # s
_STR_MAX = 256  # characters of a free-text field
_TOKEN_MAX = 4096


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


def short(v: object, n: int = 60) -> str:
    """``repr(v)`` cut to ``n`` characters (error messages never echo a megabyte back)."""
    try:
        r = repr(v)
    except Exception:  # noqa: BLE001 - a repr that fails is still reported
        r = f"<{type(v).__name__}>"
    return r if len(r) <= n else r[: n - 3] + "..."


def encode(msg: Mapping) -> bytes:
    """One message as a line of bytes (rejects NaN/inf)."""
    try:
        text = json.dumps(msg, separators=(",", ":"), allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ProtocolError("malformed", f"cannot encode message: {exc}") from exc
    return text.encode("utf-8") + b"\n"


def _reject_constant(name: str) -> float:
    raise ValueError(f"non-finite number {name}")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"number {text[:40]} overflows a double")
    return v


def decode(line: bytes) -> dict:
    """Parse one line into a message dict with a string ``type``; :class:`ProtocolError`
    ``malformed`` otherwise (invalid UTF-8 or JSON, too deep, not an object, no type,
    NaN/inf or a float literal that overflows)."""
    if len(line) > MAX_LINE:
        raise ProtocolError("malformed", f"line of {len(line)} bytes exceeds {MAX_LINE}")
    try:
        msg = json.loads(line.decode("utf-8"), parse_constant=_reject_constant,
                         parse_float=_finite_float)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise ProtocolError("malformed", f"not a JSON line: {short(str(exc), 120)}") from None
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


# -- field validators (type and range; ProtocolError "malformed") ----------------------------
def _bad(key: str, want: str, got: object) -> ProtocolError:
    return ProtocolError("malformed", f"'{key}' must be {want}, got {short(got)}")


def _as_float(v: object, key: str, lo: float, hi: float) -> float:
    """A JSON number in [lo, hi] as a float; ints are bounded before conversion."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise _bad(key, f"a number in [{lo:g}, {hi:g}]", v)
    if isinstance(v, int) and not -_INT_MAX <= v <= _INT_MAX:
        raise _bad(key, f"a number in [{lo:g}, {hi:g}]", v)
    x = float(v)
    if not (math.isfinite(x) and lo <= x <= hi):
        raise _bad(key, f"a number in [{lo:g}, {hi:g}]", v)
    return x


def number(d: Mapping, key: str, lo: float = -_COORD_MAX, hi: float = _COORD_MAX) -> float:
    """``d[key]``: a finite number in [lo, hi]."""
    return _as_float(d.get(key), key, lo, hi)


def integer(d: Mapping, key: str, lo: int = 0, hi: int = _INT_MAX) -> int:
    v = d.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise _bad(key, f"an integer in [{lo}, {hi}]", v)
    return v


def pair(d: Mapping, key: str, bound: float = _COORD_MAX) -> tuple[float, float]:
    """``d[key]``: ``[x, y]`` of finite numbers with ``|x|, |y| <= bound``."""
    v = d.get(key)
    if not isinstance(v, list) or len(v) != 2:
        raise _bad(key, "[x, y] of two numbers", v)
    return (_as_float(v[0], key, -bound, bound), _as_float(v[1], key, -bound, bound))


def text(d: Mapping, key: str, default: str | None = None, max_len: int = _STR_MAX) -> str | None:
    v = d.get(key, default)
    if v is None and default is None:
        return None
    if not isinstance(v, str) or len(v) > max_len:
        raise _bad(key, f"a string of at most {max_len} characters", v)
    return v


def flag(d: Mapping, key: str, default: bool = False) -> bool:
    v = d.get(key, default)
    if not isinstance(v, bool):
        raise _bad(key, "true or false", v)
    return v


def _mapping(d: Mapping, key: str) -> dict | None:
    v = d.get(key)
    if v is None:
        return None
    if not isinstance(v, dict):
        raise _bad(key, "an object", v)
    return v


# -- client -> server ------------------------------------------------------------------------
@dataclass(frozen=True)
class Hello:
    """A validated hello: ``rate_hz`` (Hz) None when the client did not say; ``sim`` the
    validated sim options; ``scenario`` the raw scenario object (its backend validates it)."""

    version: int
    start: StartPose
    scenario: dict | None
    sim: dict
    rate_hz: float | None
    token: str | None
    client: str


def hello(start: StartPose, *, scenario: Mapping | None = None, rate_hz: float = 250.0,
          sim: Mapping | None = None, version: int = PROTOCOL_VERSION,
          client: str = "rrt-inhand", token: str | None = None) -> dict:
    msg = {"type": "hello", "version": version, "client": client, "rate_hz": float(rate_hz),
           "start": start.to_dict()}
    if scenario is not None:
        msg["scenario"] = scenario
    if sim is not None:
        msg["sim"] = dict(sim)
    if token is not None:
        msg["token"] = token
    return msg


def hello_version(msg: Mapping) -> int:
    """The hello's ``version`` alone (checked before the rest, so that a client of another
    version gets ``version``, not ``malformed``)."""
    return integer(msg, "version", 0, _INT_MAX)


def parse_sim_options(d: Mapping) -> dict:
    """Validated sim-backend options (keys :data:`SIM_KEYS`): ``true_grasp``/``true_com``
    [x, y] within 1 m, ``true_mass`` in (0, 100] kg, ``true_friction`` {name: mu in [0, 10]}
    (at most 32), ``timestep`` in [1e-5, 5e-3] s, ``preload_force`` in [0, 1000] N or null,
    ``depth`` in (0, 1] m."""
    unknown = sorted(str(k) for k in set(d) - set(SIM_KEYS))
    if unknown:
        raise ProtocolError("malformed", f"unknown sim options {short(unknown)}; known: "
                            f"{list(SIM_KEYS)}")
    out: dict = {}
    for k in ("true_grasp", "true_com"):
        if d.get(k) is not None:
            out[k] = pair(d, k, 1.0)
    if d.get("true_mass") is not None:
        out["true_mass"] = number(d, "true_mass", 0.0, 100.0)
        if out["true_mass"] <= 0:
            raise _bad("true_mass", "a mass in (0, 100] kg", d["true_mass"])
    if d.get("true_friction") is not None:
        fr = d["true_friction"]
        if not isinstance(fr, dict) or len(fr) > 32:
            raise _bad("true_friction", "an object {name: mu} with at most 32 entries", fr)
        for name in fr:
            if len(name) > 64:
                raise _bad("true_friction", "names of at most 64 characters", name)
        out["true_friction"] = {name: _as_float(mu, f"true_friction.{name}", 0.0, 10.0)
                                for name, mu in fr.items()}
    if d.get("timestep") is not None:
        out["timestep"] = number(d, "timestep", 1e-5, 5e-3)
    if d.get("preload_force") is not None:
        out["preload_force"] = number(d, "preload_force", 0.0, 1000.0)
    if d.get("depth") is not None:
        out["depth"] = number(d, "depth", 0.0, 1.0)
        if out["depth"] <= 0:
            raise _bad("depth", "a depth in (0, 1] m", d["depth"])
    return out


def parse_hello(msg: Mapping) -> Hello:
    """Validate every field of a hello (after :func:`hello_version`)."""
    version = hello_version(msg)
    st = _mapping(msg, "start")
    if st is None:
        raise ProtocolError("malformed", "'start' must be an object with angle, grasp, "
                            "gripper_world")
    start = StartPose(angle=number(st, "angle", -1e3, 1e3), grasp=pair(st, "grasp", 10.0),
                      gripper_world=pair(st, "gripper_world", 1e3))
    rate = None if msg.get("rate_hz") is None else number(msg, "rate_hz", 0.0, 1e6)
    sim = _mapping(msg, "sim")
    return Hello(version=version, start=start, scenario=_mapping(msg, "scenario"),
                 sim=parse_sim_options(sim) if sim else {}, rate_hz=rate,
                 token=text(msg, "token", None, _TOKEN_MAX),
                 client=text(msg, "client", "") or "")


def setpoint(sp: Setpoint) -> dict:
    return {"type": "setpoint", "seq": sp.seq, "t": sp.t, "p": list(sp.p_world_gripper),
            "v": list(sp.v_world_gripper)}


def parse_setpoint(msg: Mapping) -> Setpoint:
    """``seq`` an integer in [0, 2^53], ``t`` in [-1e9, 1e9] s, ``p`` and ``v`` pairs within
    1e6 (the limits are checked by the server afterwards)."""
    return Setpoint(seq=integer(msg, "seq"), t=number(msg, "t", -_TIME_MAX, _TIME_MAX),
                    p_world_gripper=pair(msg, "p"), v_world_gripper=pair(msg, "v"))


def heartbeat(t_wall: float, state_: RobotState | None = None) -> dict:
    msg = {"type": "heartbeat", "t_wall": float(t_wall)}
    if state_ is not None:
        msg["state"] = state_.to_dict()
    return msg


def parse_heartbeat(msg: Mapping) -> None:
    """A client heartbeat: ``t_wall`` (optional, informative) must be a finite number."""
    if msg.get("t_wall") is not None:
        number(msg, "t_wall", -1e12, 1e12)


def stop(reason: str = "done", *, now: bool = False) -> dict:
    msg = {"type": "stop", "reason": str(reason)[:_STR_MAX]}
    if now:
        msg["now"] = True
    return msg


def parse_stop(msg: Mapping) -> tuple[str, bool]:
    """(reason, now) of a stop; ``now`` False: finish the setpoints already received."""
    return text(msg, "reason", "") or "", flag(msg, "now", False)


# -- server -> client ------------------------------------------------------------------------
@dataclass(frozen=True)
class Welcome:
    """A parsed welcome: the robot's limits, control period ``period_s`` (s), ``watchdog_s``
    (s, also the playout delay), ``heartbeat_s``, ``idle_timeout_s`` (s), its state, backend."""

    limits: Limits
    period_s: float
    watchdog_s: float
    heartbeat_s: float
    idle_timeout_s: float
    state: RobotState
    backend: str


def welcome(*, backend: str, limits: Limits, period_s: float, watchdog_s: float,
            heartbeat_s: float, idle_timeout_s: float, state_: RobotState,
            server: str = "rrt-inhand-reference") -> dict:
    return {"type": "welcome", "version": PROTOCOL_VERSION, "server": server,
            "backend": backend, "limits": limits.to_dict(), "period_s": period_s,
            "watchdog_s": watchdog_s, "heartbeat_s": heartbeat_s,
            "idle_timeout_s": idle_timeout_s, "state": state_.to_dict()}


def parse_welcome(msg: Mapping) -> Welcome:
    if msg.get("version") != PROTOCOL_VERSION:
        raise ProtocolError("version", f"server speaks version {short(msg.get('version'))}, "
                            f"this client {PROTOCOL_VERSION}")
    try:
        return Welcome(limits=Limits.from_dict(msg["limits"]),
                       period_s=number(msg, "period_s", 1e-5, 1.0),
                       watchdog_s=number(msg, "watchdog_s", 0.0, 1e3),
                       heartbeat_s=number(msg, "heartbeat_s", 0.0, 1e3),
                       idle_timeout_s=number(msg, "idle_timeout_s", 0.0, 1e6),
                       state=RobotState.from_dict(msg["state"]),
                       backend=str(msg.get("backend", "")))
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise ProtocolError("malformed", f"bad welcome: {short(exc, 120)}") from None


def state(state_: RobotState) -> dict:
    return {"type": "state", "state": state_.to_dict()}


def parse_state(msg: Mapping) -> RobotState:
    try:
        return RobotState.from_dict(msg["state"])
    except (KeyError, TypeError, ValueError, OverflowError) as exc:
        raise ProtocolError("malformed", f"bad state: {short(exc, 120)}") from None


def stopped(reason: str, state_: RobotState) -> dict:
    return {"type": "stopped", "reason": str(reason), "state": state_.to_dict()}


def error(code: str, message: str) -> dict:
    return {"type": "error", "code": code, "message": message,
            "versions": [PROTOCOL_VERSION]}
