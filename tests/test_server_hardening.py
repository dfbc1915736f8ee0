"""The reference robot server cannot be crashed or tricked (issue 12, "Deliver: server").

Every attack the issue lists is reproduced here against a live loopback server: one bad line
ends the session with an ``error`` and a held robot and the server goes on serving; limits
are judged on the server's control period and the robot's own positions, never on the
client's ``t`` or ``v``; a second client is refused at once; idle and stalled sessions end;
SIGTERM/SIGINT hold the robot and tell the client. No timing assertions: every wait is on an
event (a message, a session count, a process exit) with a timeout.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading
from pathlib import Path

import numpy as np
import pytest
from executor_cases import S1, Raw, read_log, start_server
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rrt_inhand.execution import Limits, Setpoint, StartPose, time_parameterise
from rrt_inhand.execution import protocol as P
from rrt_inhand.execution.driver import LimitGuard, LimitViolation, StreamGuard
from rrt_inhand.execution.execute import wait_until
from rrt_inhand.execution.server import RobotServer, _KinematicBackend
from rrt_inhand.execution.tcp import RemoteError, TcpDriver

START = StartPose(1.5, (0.06, 0.01), (0.0, 0.06))
H = 0.004  # s, the server's control period at its default 250 Hz
HUGE = 10**400  # the issue's ~400-digit integer


class Serving:
    """An in-process server (serve_forever in a thread) with its log."""

    def __init__(self, tmp_path: Path, **kw) -> None:
        self.log_path = tmp_path / "server.log"
        kw.setdefault("idle_timeout_s", 1.0)
        kw.setdefault("watchdog_s", 0.2)  # playout delay: room for a starved test process
        self.srv = RobotServer(kw.pop("backend", "kinematic"), log_path=self.log_path, **kw)
        self.port = self.srv.address[1]
        self.th = threading.Thread(target=self.srv.serve_forever, daemon=True)
        self.th.start()

    def log(self) -> list[dict]:
        return read_log(self.log_path)

    def wait(self, n: int) -> None:
        assert self.srv.wait_sessions(n, timeout=10.0), f"session {n} did not end"

    def close(self) -> None:
        self.srv.shutdown()
        self.th.join(timeout=5.0)
        self.srv.close()
        assert not self.th.is_alive()


@pytest.fixture
def serving(tmp_path):
    s = Serving(tmp_path)
    yield s
    s.close()


def _session_works(s: Serving) -> None:
    """A clean hello -> setpoint -> stop session still succeeds (the server kept serving)."""
    n = s.srv.sessions
    raw = Raw(s.port)
    assert raw.hello(START)["type"] == "welcome"
    # one write: a test process starved between two sends must not look like a stall
    raw.send(P.encode(P.setpoint(Setpoint(0, 0.0, START.gripper_world))) + P.encode(P.stop()))
    msgs = raw.all_until_closed()
    raw.close()
    assert [m["type"] for m in msgs][-1] == "stopped", msgs
    s.wait(n + 1)
    assert s.srv.last_outcome == "stopped"


def _refused(s: Serving, lines: list, code: str, *, hello: bool = True) -> dict:
    """Send ``lines`` (after a good hello when ``hello``); expect one ``error`` ``code``, the
    session closed, the robot held (a ``stopped`` event after the fault) and nothing applied
    after the fault."""
    n = s.srv.sessions
    raw = Raw(s.port)
    if hello:
        assert raw.hello(START)["type"] == "welcome"
    for line in lines:
        raw.send(line)
    msgs = raw.all_until_closed()
    raw.close()
    errors = [m for m in msgs if m["type"] == "error"]
    assert len(errors) == 1 and msgs[-1] is errors[0], msgs
    assert errors[0]["code"] == code, errors[0]
    assert errors[0]["versions"] == [P.PROTOCOL_VERSION] and errors[0]["message"]
    s.wait(n + 1)
    assert s.srv.last_outcome == f"fault:{code}"
    log = s.log()
    i_fault = max(i for i, e in enumerate(log) if e["event"] == "fault")
    assert log[i_fault + 1]["event"] == "stopped"
    assert not any(e["event"] == "applied" for e in log[i_fault:])
    return errors[0]


def _line(obj) -> bytes:
    """JSON as the attacker writes it (NaN, huge ints allowed)."""
    return (json.dumps(obj) + "\n").encode()


def _hello(**changes) -> dict:
    msg = P.hello(START)
    for key, value in changes.items():
        *path, last = key.split(".")
        node = msg
        for k in path:
            node = node[k]
        node[last] = value
    return msg


def _sp(seq: int, t: float, p, v=(0.0, 0.0)) -> dict:
    return {"type": "setpoint", "seq": seq, "t": t, "p": list(p), "v": list(v)}


# -- one line must not kill it ---------------------------------------------------------------
@pytest.mark.parametrize("line, code", [
    (_line(_hello(**{"start.angle": HUGE})), "malformed"),
    (_line(_hello(**{"start.gripper_world": [HUGE, 0.06]})), "malformed"),
    (_line(_hello(version=HUGE)), "malformed"),
    (_line(_hello(rate_hz=HUGE)), "malformed"),
    (_line(_hello(rate_hz=1e300)), "malformed"),
    (_line(_hello(rate_hz=500.0)), "rate"),
    (_line(_hello(version=True)), "malformed"),
    (_line(_hello(**{"start.grasp": "0.06, 0.01"})), "malformed"),
    (_line(_hello(**{"start.grasp": [[0.06], [0.01]]})), "malformed"),
    (_line(_hello(**{"start.angle": float("nan")})), "malformed"),
    (b'{"type": "hello", "version": 2, "start": {"angle": 1e400}}\n', "malformed"),
    (b"[" * 100_000 + b"]" * 100_000 + b"\n", "malformed"),
    (_line(_hello(sim={"true_grasp": 5})), "malformed"),
    (_line(_hello(token=["x"])), "malformed"),
], ids=["angle-400-digits", "position-400-digits", "version-400-digits", "rate-400-digits",
        "rate-1e300", "rate-500", "version-bool", "pair-string", "pair-nested", "nan", "float-overflow",
        "nesting-100k", "sim-true-grasp-5", "token-list"])
def test_a_bad_hello_is_an_error_and_the_server_keeps_serving(serving, line, code):
    _refused(serving, [line], code, hello=False)
    _session_works(serving)


@pytest.mark.parametrize("line, code", [
    (_line(_sp(HUGE, 0.0, START.gripper_world)), "malformed"),
    (_line(_sp(0, HUGE, START.gripper_world)), "malformed"),
    (_line(_sp(0, 0.0, [HUGE, 0.06])), "malformed"),
    (_line(_sp(0, 0.0, START.gripper_world, [0.0, -HUGE])), "malformed"),
    (_line(_sp(True, 0.0, START.gripper_world)), "malformed"),
    (_line({**_sp(0, 0.0, START.gripper_world), "p": {"x": 0, "y": 0.06}}), "malformed"),
    (_line({"type": "stop", "reason": {"why": []}}), "malformed"),
    (_line({"type": "stop", "now": "yes"}), "malformed"),
    (_line({"type": "heartbeat", "t_wall": HUGE}), "malformed"),
    (_line({"type": ["setpoint"]}), "malformed"),
    (_line(P.hello(START)), "protocol"),
], ids=["seq-400-digits", "t-400-digits", "p-400-digits", "v-400-digits", "seq-bool",
        "p-object", "stop-reason-object", "stop-now-string", "heartbeat-400-digits",
        "type-list", "second-hello"])
def test_a_bad_message_in_session_is_an_error_and_the_server_keeps_serving(serving, line,
                                                                           code):
    _refused(serving, [line], code)
    _session_works(serving)


@pytest.mark.mujoco
@pytest.mark.parametrize("changes, code", [
    ({"sim": {"true_grasp": 5}}, "malformed"),
    ({"sim": {"true_mass": -1}}, "malformed"),
    ({"sim": {"timestep": HUGE}}, "malformed"),
    ({"sim": {"true_friction": {"table": float("nan")}}}, "malformed"),
    ({"sim": {"warp": 9}}, "malformed"),
    ({"rate_hz": 1e300}, "malformed"),
    ({"rate_hz": 251.0}, "rate"),
    ({"rate_hz": HUGE}, "malformed"),
    ({"scenario": {"object": [[[]]]}}, "backend"),
], ids=["true-grasp-5", "mass-negative", "timestep-huge", "friction-nan", "unknown-option",
        "rate-1e300", "rate-251", "rate-400-digits", "scenario-junk"])
def test_sim_backend_refuses_bad_options(tmp_path, changes, code):
    pytest.importorskip("mujoco")
    s = Serving(tmp_path, backend="sim")
    try:
        msg = {**P.hello(START, scenario=S1), **changes}
        _refused(s, [_line(msg)], code, hello=False)
    finally:
        s.close()


def test_an_exception_inside_a_session_is_an_internal_error_with_the_robot_held(
        serving, monkeypatch):
    calls = []

    def broken(self, sp, tick):
        calls.append(sp.seq)
        raise RuntimeError("actuator bus gone")

    monkeypatch.setattr(_KinematicBackend, "apply", broken)
    err = _refused(serving, [P.encode(P.setpoint(Setpoint(0, 0.0, START.gripper_world)))],
                   "internal")
    assert "actuator bus gone" in err["message"] and calls == [0]
    assert any(e["event"] == "internal" and "RuntimeError" in e["error"]
               for e in serving.log())
    monkeypatch.undo()
    _session_works(serving)


# -- limits on the server's clock ------------------------------------------------------------
def _stream(raw: Raw, setpoints: list[dict], then: bytes = b"") -> None:
    """Send at the server's period (like a well-paced client); ``then`` goes in the same write
    as the last setpoint."""
    import time

    t0 = time.perf_counter()
    for k, sp in enumerate(setpoints):
        wait_until(t0 + k * H)
        raw.send(_line(sp) + (then if k == len(setpoints) - 1 else b""))


def test_crawl_then_jump_is_refused(serving):
    # issue 12: t crawls by 1 us per setpoint for ~2.6 s of wall time, then t += 2 s and
    # p += 90 mm. With the client's clock, the jump is 45 mm/s (< 50 mm/s) and the old guard
    # accepts it; on the robot it is 90 mm in one 4 ms period (22.5 m/s).
    p0 = np.asarray(START.gripper_world)
    n = 100  # 0.4 s of crawl is enough to show it; the rule does not depend on the length
    sps = [_sp(k, 1e-6 * k, p0) for k in range(n)]
    jump = _sp(n, 1e-6 * (n - 1) + 2.0, p0 + [0.09, 0.0])
    old = LimitGuard(Limits(), tuple(p0))
    for sp in [*sps, jump]:
        old.check(P.parse_setpoint(sp))  # the client-clock guard lets all of it through
    raw = Raw(serving.port)
    assert raw.hello(START)["type"] == "welcome"
    _stream(raw, [*sps, jump])
    msgs = raw.all_until_closed()
    raw.close()
    err = msgs[-1]
    assert err["type"] == "error" and err["code"] == "speed", err
    assert "0.09 m in one period" in err["message"]
    serving.wait(1)
    applied = [e for e in serving.log() if e["event"] == "applied"]
    assert all(e["p"] == list(p0) for e in applied) and len(applied) <= n


def test_zig_zag_with_zero_velocity_is_refused(serving):
    # issue 12: zig-zag positions with v = 0 (~24 m/s^2 implied) were accepted. Step 0.19 mm
    # per 4 ms period = 47.5 mm/s, under the 50 mm/s speed limit; second difference
    # 2 * 0.19 mm = 0.38 mm -> 0.38e-3 / 0.004^2 = 23.75 m/s^2 >> 0.5 m/s^2.
    p0 = np.asarray(START.gripper_world)
    x = np.array([0.19e-3, 0.0])
    sps = [_sp(0, 0.0, p0)] + [_sp(k, H * k, p0 + (k % 2) * x) for k in range(1, 8)]
    old = LimitGuard(Limits(), tuple(p0))
    for sp in sps:
        old.check(P.parse_setpoint(sp))
    raw = Raw(serving.port)
    assert raw.hello(START)["type"] == "welcome"
    _stream(raw, sps)
    err = raw.all_until_closed()[-1]
    raw.close()
    assert err["type"] == "error" and err["code"] == "accel", err
    serving.wait(1)
    assert not [e for e in serving.log() if e["event"] == "applied" and e["seq"] >= 1]


@pytest.mark.parametrize("second, what", [
    (None, "velocity"),  # v_0 = max_speed on the first setpoint
    ((START.gripper_world[0] + 0.05 * H, START.gripper_world[1]), "position"),
], ids=["fed-forward", "position-step"])
def test_full_speed_from_rest_is_refused(serving, second, what):
    # issue 12: full speed from rest in the first setpoint was accepted. From rest the
    # velocity may grow by max_accel * period = 0.5 * 0.004 = 2 mm/s per period, not 50.
    p0 = START.gripper_world
    if second is None:
        sps = [_sp(0, 0.0, p0, (0.05, 0.0))]
    else:
        sps = [_sp(0, 0.0, p0), _sp(1, H, second, (0.0, 0.0))]
    err = _refused(serving, [_line(sp) for sp in sps], "accel")
    assert ("fed-forward" in err["message"]) == (what == "velocity")


def test_a_legal_ramp_from_rest_is_applied_exactly(serving):
    # constant acceleration a = 0.45 m/s^2 from rest: c_k = a h^2 k(k+1)/2, second
    # difference a h^2 (below 0.5 h^2), v_k = a h (k+1) -> all within the limits
    a, p0 = 0.45, np.asarray(START.gripper_world)
    sps = [_sp(k, H * k, p0 + [a * H * H * k * (k + 1) / 2, 0.0], (a * H * (k + 1), 0.0))
           for k in range(20)]
    raw = Raw(serving.port)
    assert raw.hello(START)["type"] == "welcome"
    _stream(raw, sps, then=P.encode(P.stop("done")))
    msgs = raw.all_until_closed()
    raw.close()
    assert msgs[-1]["type"] == "stopped", msgs[-1]
    serving.wait(1)
    applied = [e for e in serving.log() if e["event"] == "applied"]
    assert [e["p"] for e in applied] == [sp["p"] for sp in sps]
    ticks = np.array([e["tick"] for e in applied])
    assert np.allclose(np.diff(ticks), H, rtol=0, atol=1e-9)  # one per period, server clock


def test_stop_now_holds_at_once_and_discards_the_queue(serving):
    p0 = START.gripper_world
    raw = Raw(serving.port)
    assert raw.hello(START)["type"] == "welcome"
    # 40 ms of setpoints, queued behind the playout delay, and the stop in one write
    raw.send(b"".join(_line(_sp(k, k * H, p0)) for k in range(10))
             + P.encode(P.stop("operator", now=True)))
    msgs = raw.all_until_closed()
    raw.close()
    assert msgs[-1]["type"] == "stopped" and msgs[-1]["state"]["stopped"] is True
    serving.wait(1)
    log = serving.log()
    stop = [e for e in log if e["event"] == "stopped"][-1]
    applied = [e for e in log if e["event"] == "applied"]
    assert stop["reason"] == "client:operator" and stop["discarded"] + len(applied) == 10


def test_start_offset_is_judged_on_the_measured_position():
    # a robot held at (0, 0) that is measured 2 mm away refuses a first setpoint at (0, 0)
    g = StreamGuard(Limits(), H, commanded=(0.0, 0.0), measured=(0.002, 0.0))
    with pytest.raises(LimitViolation) as info:
        g.check(Setpoint(0, 0.0, (0.0, 0.0)))
    assert info.value.code == "start_offset" and "0.002 m" in str(info.value)
    g = StreamGuard(Limits(), H, commanded=(0.0, 0.0), measured=(0.0005, 0.0))
    g.check(Setpoint(0, 0.0, (0.0, 0.0)))  # 0.5 mm < max_start_offset 1 mm


def test_first_setpoint_away_from_the_robot_is_refused(serving):
    p = (START.gripper_world[0] + 0.002, START.gripper_world[1])
    err = _refused(serving, [_line(_sp(0, 0.0, p))], "start_offset")
    assert "0.002 m from where the robot is" in err["message"]


def test_client_time_only_orders_samples(serving):
    p0 = START.gripper_world
    _refused(serving, [_line(_sp(0, 5.0, p0)), _line(_sp(1, 5.0, p0))], "out_of_order")


# -- sessions ---------------------------------------------------------------------------------
def test_a_second_client_gets_busy_at_once_and_the_first_keeps_control(serving):
    first = Raw(serving.port)
    assert first.hello(START)["type"] == "welcome"
    second = Raw(serving.port)
    msgs = second.all_until_closed()
    second.close()
    assert [m["type"] for m in msgs] == ["error"] and msgs[0]["code"] == "busy"
    assert serving.srv.sessions == 0 and serving.srv.refused == 1
    first.send(P.encode(P.setpoint(Setpoint(0, 0.0, START.gripper_world)))
               + P.encode(P.stop("done")))
    assert first.all_until_closed()[-1]["type"] == "stopped"
    first.close()
    serving.wait(1)
    assert serving.srv.last_outcome == "stopped"
    assert [e["event"] for e in serving.log()].count("busy") == 1


def test_busy_is_at_once_even_while_the_first_session_sets_up_its_robot(serving,
                                                                        monkeypatch):
    entered, release = threading.Event(), threading.Event()
    reset = _KinematicBackend.reset

    def slow_reset(self, *a):
        entered.set()
        assert release.wait(10.0)
        reset(self, *a)

    monkeypatch.setattr(_KinematicBackend, "reset", slow_reset)
    first = Raw(serving.port, timeout=10.0)
    first.send(P.hello(START))
    assert entered.wait(5.0)  # the server is inside the first hello (like a slow sim build)
    second = Raw(serving.port)
    msgs = second.all_until_closed()
    second.close()
    assert [m.get("code") for m in msgs] == ["busy"]
    release.set()
    assert first.recv()["type"] == "welcome"
    first.close()
    serving.wait(1)


def test_a_client_may_reconnect_right_after_a_failed_session(serving):
    raw = Raw(serving.port)
    raw.send(_line(_hello(version=1)))
    assert raw.recv()["code"] == "version"
    raw.close()  # no wait for the server to finish its session: reconnect at once
    again = Raw(serving.port)
    assert again.hello(START)["type"] == "welcome"
    again.send(P.stop())
    assert again.all_until_closed()[-1]["type"] == "stopped"
    again.close()
    serving.wait(2)
    assert serving.srv.refused == 0 and serving.srv.last_outcome == "stopped"


def test_a_client_that_never_says_hello_is_dropped(tmp_path):
    s = Serving(tmp_path, idle_timeout_s=0.3)
    try:
        raw = Raw(s.port)
        raw.send(b'{"type": "heart')  # an unfinished line, then silence
        msgs = raw.all_until_closed()
        raw.close()
        assert msgs[-1]["code"] == "idle_timeout" and "no hello" in msgs[-1]["message"]
        s.wait(1)
        _session_works(s)
    finally:
        s.close()


_CLIENT = textwrap.dedent("""
    import sys
    import numpy as np
    from rrt_inhand.execution import Setpoint, StartPose, time_parameterise
    from rrt_inhand.execution.execute import wait_until
    from rrt_inhand.execution.tcp import TcpDriver
    import time
    tr = time_parameterise(np.array([[0.0, 0.06], [0.02, 0.06]]), max_speed=0.01,
                           max_accel=0.1)
    drv = TcpDriver("tcp://127.0.0.1:" + sys.argv[1], feedback_timeout=30.0)
    drv.connect({}, StartPose(1.5, (0.06, 0.01), (0.0, 0.06)))
    t0 = time.perf_counter()
    try:
        for k in range(len(tr)):
            wait_until(t0 + tr.t[k])
            drv.send(Setpoint(k, float(tr.t[k]), tuple(tr.p[k]), tuple(tr.v[k])))
            if k == 50:
                print("sent 50", flush=True)
        drv.stop()
    except Exception as exc:
        print("error", getattr(exc, "code", type(exc).__name__), flush=True)
        sys.exit(3)
""")


def test_a_stalled_client_faults_and_its_late_setpoints_are_never_applied(serving):
    # issue 12: after SIGSTOP/SIGCONT of the client, stale setpoints were applied 0.54 s late
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    proc = subprocess.Popen([sys.executable, "-c", _CLIENT, str(serving.port)],
                            stdout=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout.readline().strip() == "sent 50"
        os.kill(proc.pid, signal.SIGSTOP)
        serving.wait(1)  # the server ends the session while the client is stopped
        os.kill(proc.pid, signal.SIGCONT)
        out, _ = proc.communicate(timeout=30)
    finally:
        proc.kill()
        proc.wait(timeout=5)
    # the client fails on its next send: with the server's error, or, if its first send after
    # SIGCONT reset the closed connection before it read that error, with a lost connection
    assert proc.returncode == 3 and out.split()[:1] == ["error"]
    assert out.split()[1] in ("watchdog", "RobotError"), out
    assert serving.srv.last_outcome == "fault:watchdog"
    log = serving.log()
    applied = [e for e in log if e["event"] == "applied"]
    assert [e["seq"] for e in applied] == list(range(len(applied))) and len(applied) > 50
    # every applied setpoint arrived before its tick and was applied at it, within the
    # watchdog - none late
    w = serving.srv.watchdog_s
    assert all(e["arrival"] <= e["tick"] and e["applied"] - e["tick"] <= w for e in applied)
    i_fault = next(i for i, e in enumerate(log) if e["event"] == "fault")
    assert log[i_fault]["code"] == "watchdog" and log[i_fault + 1]["event"] == "stopped"
    assert not [e for e in log[i_fault:] if e["event"] == "applied"]


def test_a_client_that_stops_reading_is_dropped(serving, monkeypatch):
    import socket

    import rrt_inhand.execution.server as server_mod

    monkeypatch.setattr(server_mod, "_MAX_OUT", 2000)  # bytes unsent before the drop
    monkeypatch.setattr(server_mod, "_SNDBUF", 4096)  # small kernel buffers: a quick test
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 2048)
    sock.settimeout(5.0)
    sock.connect(("127.0.0.1", serving.port))
    sock.sendall(P.encode(P.hello(START)))
    done = threading.Event()

    def stream():  # keeps streaming (holding still), never reads
        import time

        t0 = time.perf_counter()
        for k in range(5000):
            if done.is_set():
                return
            wait_until(t0 + k * H)
            try:
                sock.sendall(P.encode(P.setpoint(Setpoint(k, k * H, START.gripper_world))))
            except OSError:
                return

    th = threading.Thread(target=stream, daemon=True)
    th.start()
    try:
        serving.wait(1)
    finally:
        done.set()
        th.join(timeout=5)
        sock.close()
    fault = next(e for e in serving.log() if e["event"] == "fault")
    assert fault["code"] == "watchdog" and "stopped reading" in fault["message"], fault


def test_a_stalled_server_discards_what_it_buffered(tmp_path):
    # the other half of the SIGSTOP report: the SERVER stops and continues; what it finds
    # buffered is late and must not be applied
    proc, port, log_path = start_server(tmp_path, "--backend", "kinematic")
    try:
        drv = TcpDriver(f"tcp://127.0.0.1:{port}", feedback_timeout=30.0)
        drv.connect({}, START)
        import time

        t0 = time.perf_counter()
        with pytest.raises(RemoteError) as info:
            for k in range(2000):
                wait_until(t0 + k * H)
                drv.send(Setpoint(k, k * H, START.gripper_world))
                if k == 40:
                    os.kill(proc.pid, signal.SIGSTOP)
                if k == 150:  # 0.44 s later, beyond the 0.2 s watchdog
                    os.kill(proc.pid, signal.SIGCONT)
        assert info.value.code == "watchdog"
        drv.close()
    finally:
        os.kill(proc.pid, signal.SIGCONT)
        proc.terminate()
        assert proc.wait(timeout=10) == 0
    log = read_log(log_path)
    applied = [e for e in log if e["event"] == "applied"]
    assert all(e["applied"] - e["tick"] <= 0.2 for e in applied)
    assert all(e["arrival"] <= e["tick"] for e in applied)
    i_fault = next(i for i, e in enumerate(log) if e["event"] == "fault")
    assert not [e for e in log[i_fault:] if e["event"] == "applied"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_a_signal_holds_the_robot_tells_the_client_and_exits(tmp_path, sig):
    proc, port, log_path = start_server(tmp_path, "--backend", "kinematic", "--watchdog", "0.3")
    try:
        raw = Raw(port, timeout=10.0)
        assert raw.hello(START)["type"] == "welcome"
        done = threading.Event()

        tr = time_parameterise(np.array([START.gripper_world, [0.03, 0.06]]),
                               max_speed=0.01, max_accel=0.1)  # 3 s, one sample per period

        def stream():  # a moving session
            import time

            t0 = time.perf_counter()
            for k in range(len(tr)):
                if done.is_set():
                    return
                wait_until(t0 + tr.t[k])
                try:
                    raw.send(P.setpoint(Setpoint(k, tr.t[k], tuple(tr.p[k]), tuple(tr.v[k]))))
                except OSError:
                    return

        th = threading.Thread(target=stream, daemon=True)
        th.start()
        try:
            assert raw.recv_until("state")["state"]["seq"] == 0  # streaming
            assert raw.recv_until("state")["state"]["p"][0] > START.gripper_world[0]  # moving
            os.kill(proc.pid, sig)
            err = raw.recv_until("error")
        finally:
            done.set()
            th.join(timeout=5)
        assert err["code"] == "shutdown" and raw.closed()
        raw.close()
        assert proc.wait(timeout=10) == 0
    finally:
        proc.kill()
        proc.wait(timeout=5)
    log = read_log(log_path)
    assert [e["event"] for e in log][-2:] == ["fault", "stopped"]
    applied = [e for e in log if e["event"] == "applied"]
    assert log[-1]["reason"] == "fault:shutdown" and log[-1]["p"] == applied[-1]["p"]


# -- version and token ------------------------------------------------------------------------
def test_an_old_client_gets_a_clear_version_error(serving):
    err = _refused(serving, [P.encode(_hello(version=1))], "version", hello=False)
    assert "version 1" in err["message"] and f"speaks {P.PROTOCOL_VERSION}" in err["message"]
    assert P.PROTOCOL_VERSION == 2


def test_token_is_checked_in_hello(tmp_path):
    s = Serving(tmp_path, token="s3cret-token")
    try:
        _refused(s, [P.encode(P.hello(START))], "auth", hello=False)
        _refused(s, [P.encode(P.hello(START, token="s3cret-tokem"))], "auth", hello=False)
        drv = TcpDriver(f"tcp://127.0.0.1:{s.port}", token="s3cret-token")
        assert drv.connect({}, START).seq == -1
        assert drv.stop().stopped
        s.wait(3)
        assert s.srv.last_outcome == "stopped"
    finally:
        s.close()


def test_token_file_from_the_environment_reaches_the_hello(tmp_path, monkeypatch):
    (tmp_path / "tok").write_text("abc123\n")
    monkeypatch.setenv("RRT_INHAND_ROBOT_TOKEN_FILE", str(tmp_path / "tok"))
    assert TcpDriver("tcp://127.0.0.1:1").token == "abc123"


@pytest.mark.parametrize("args, needle", [
    (["--host", "0.0.0.0"], "needs a token (--token-file)"),
    (["--host", "0.0.0.0", "--token-file", "MISSING"], "cannot read"),
    (["--token-file", "EMPTY"], "is empty"),
    (["--rate-hz", "1e9"], "rate_hz must lie in [10, 2000]"),
])
def test_server_cli_refuses_bad_setups_with_one_line(tmp_path, capsys, args, needle):
    from rrt_inhand.execution.server import main

    (tmp_path / "EMPTY").write_text("  \n")
    args = [str(tmp_path / a) if a in ("MISSING", "EMPTY") else a for a in args]
    assert main([*args, "--port", "0"]) == 2
    err = capsys.readouterr().err
    assert needle in err and len(err.strip().splitlines()) == 1


def test_cli_server_with_a_token_file_serves_execute(tmp_path):
    from executor_cases import pivot_plan

    from rrt_inhand.execution import execute

    tok = tmp_path / "tok"
    tok.write_text("0123456789abcdef\n")
    proc, port, log_path = start_server(tmp_path, "--backend", "kinematic", "--watchdog", "0.3",
                                        "--token-file", str(tok))
    try:
        with pytest.raises(RemoteError, match="auth"):
            execute(pivot_plan(S1, 85, 84), None, TcpDriver(f"tcp://127.0.0.1:{port}"))
        rep = execute(pivot_plan(S1, 85, 84), None,
                      TcpDriver(f"tcp://127.0.0.1:{port}", token="0123456789abcdef"))
    finally:
        proc.terminate()
        assert proc.wait(timeout=10) == 0
    assert rep.setpoints_sent == rep.setpoints_total > 10
    assert read_log(log_path)[-1]["reason"] == "client:done"


# -- fuzz --------------------------------------------------------------------------------------
_KEYS = ("seq", "t", "p", "v", "version", "start", "rate_hz", "sim", "scenario", "token",
         "reason", "now", "t_wall", "client")
_leaf = (st.none() | st.booleans() | st.integers(min_value=-HUGE, max_value=HUGE)
         | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12))
_json = st.recursive(_leaf, lambda c: st.lists(c, max_size=3)
                     | st.dictionaries(st.text(max_size=6), c, max_size=3), max_leaves=8)
_kind = st.sampled_from([*P.CLIENT_TYPES, "teleport"]) | st.text(max_size=4)
_random = st.builds(lambda kind, f: {**f, "type": kind}, _kind,
                    st.dictionaries(st.sampled_from(_KEYS), _json, max_size=5))


def _mutate(base: dict, path: tuple, value) -> dict:
    msg = json.loads(json.dumps(base))
    node = msg
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return msg


_HELLO = P.hello(START)
_SP0 = P.setpoint(Setpoint(0, 0.0, START.gripper_world))
_hello_paths = st.sampled_from([("version",), ("rate_hz",), ("start",), ("start", "angle"),
                                ("start", "grasp"), ("start", "gripper_world"), ("sim",),
                                ("scenario",), ("token",), ("client",), ("type",)])
_sp_paths = st.sampled_from([("seq",), ("t",), ("p",), ("v",), ("type",)])
_session = st.one_of(
    st.lists(_random, min_size=1, max_size=3),
    st.builds(lambda p, v: [_mutate(_HELLO, p, v)], _hello_paths, _json),
    st.builds(lambda p, v, extra: [_HELLO, _mutate(_SP0, p, v), *extra], _sp_paths, _json,
              st.lists(_random, max_size=2)),
)


@pytest.fixture(scope="module")
def fuzz_server(tmp_path_factory):
    s = Serving(tmp_path_factory.mktemp("fuzz"), idle_timeout_s=0.5)
    yield s
    s.close()


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(msgs=_session)
def test_fuzzed_sessions_never_crash_the_server(fuzz_server, msgs):
    s = fuzz_server
    n = s.srv.sessions
    raw = Raw(s.port, timeout=5.0)
    try:
        for m in [*msgs, {"type": "stop", "reason": "fuzz", "now": True}]:
            raw.send(_line(m))
    except OSError:  # the server may close after an error before everything was sent
        pass
    replies = raw.all_until_closed()
    raw.close()
    s.wait(n + 1)
    assert replies, msgs
    assert all(r["type"] in P.SERVER_TYPES for r in replies)
    last = replies[-1]
    assert last["type"] in ("error", "stopped"), replies
    if last["type"] == "error":
        assert last["code"] in P.ERROR_CODES and last["code"] != "internal", last
    log = s.log()
    assert not [e for e in log if e["event"] == "internal"]
    assert log[-1]["event"] in ("stopped", "disconnect"), log[-3:]


def test_after_the_fuzz_the_server_still_serves(fuzz_server):
    _session_works(fuzz_server)
