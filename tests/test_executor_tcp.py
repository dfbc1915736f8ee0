"""The streaming protocol end to end on loopback, and its fault matrix.

Every fault must end with the robot side stopped, a clear error on the client and no
out-of-limit setpoint applied (checked on the server's event log).
"""

from __future__ import annotations

import json
import socket
import threading
import time

import numpy as np
import pytest
from executor_cases import S1, pivot_plan, read_log, start_server

from rrt_inhand.errors import RobotError
from rrt_inhand.execution import Limits, Setpoint, StartPose, execute, trajectory_from_plan
from rrt_inhand.execution import protocol as P
from rrt_inhand.execution.driver import LimitGuard
from rrt_inhand.execution.server import RobotServer
from rrt_inhand.execution.tcp import RemoteError, TcpDriver

LIMITS = Limits(workspace=(-0.5, 0.5, -0.5, 0.5), max_speed=0.02, max_accel=0.2)


def _start_of(plan) -> StartPose:
    st = plan["start"]
    return StartPose(st["angle"], tuple(st["grasp"]), tuple(st["gripper_world"]))


@pytest.fixture
def server(tmp_path):
    """An in-process reference server (kinematic) serving one session in a thread."""
    srv = RobotServer("kinematic", limits=LIMITS, watchdog_s=0.1, idle_timeout_s=0.5,
                      log_path=tmp_path / "server.log")
    th = threading.Thread(target=srv.serve_one, kwargs={"timeout": 10.0}, daemon=True)
    th.start()
    srv.log_path = tmp_path / "server.log"
    yield srv
    srv.shutdown()
    th.join(timeout=5.0)
    srv.close()
    assert not th.is_alive()


def _applied(log) -> list[dict]:
    return [e for e in log if e["event"] == "applied"]


def _assert_stopped_and_within_limits(log, limits=LIMITS, start=None):
    events = [e["event"] for e in log]
    assert "stopped" in events, events[-5:]
    applied = _applied(log)
    if applied:
        guard = LimitGuard(limits, start or tuple(applied[0]["p"]))
        for e in applied:  # a fresh guard accepts every applied setpoint
            guard.check(Setpoint(e["seq"], e["t"], tuple(e["p"]), tuple(e["v"])))
        assert events.index("stopped") > max(i for i, e in enumerate(events) if e == "applied")


class Raw:
    """A bare protocol client for sending what a well-behaved driver never would."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=2.0)
        self.reader = P.LineReader()
        self.pending: list[dict] = []

    def send(self, obj) -> None:
        self.sock.sendall(obj if isinstance(obj, bytes) else P.encode(obj))

    def hello(self, start: StartPose, **kw) -> dict:
        self.send(P.hello(start, **kw))
        return self.recv()

    def recv(self) -> dict | None:
        while not self.pending:
            data = self.sock.recv(1 << 16)
            if not data:
                return None
            self.pending += [P.decode(x) for x in self.reader.feed(data) if x.strip()]
        return self.pending.pop(0)

    def recv_until(self, kind: str) -> dict | None:
        while True:
            msg = self.recv()
            if msg is None or msg["type"] == kind:
                return msg

    def closed(self) -> bool:
        while True:
            try:
                if self.recv() is None:
                    return True
            except OSError:
                return True

    def close(self) -> None:
        self.sock.close()


# -- end to end ------------------------------------------------------------------------------
def test_end_to_end_setpoints_received_equal_the_trajectory(tmp_path):
    proc, port, log_path = start_server(tmp_path, "--backend", "kinematic")
    try:
        plan = pivot_plan(S1, 85, 80)
        report = execute(plan, None, TcpDriver(f"tcp://127.0.0.1:{port}"))
    finally:
        proc.terminate()
        assert proc.wait(timeout=5) == 0
    tr = trajectory_from_plan(plan)
    assert report.outcome == "unverified" and report.setpoints_sent == len(tr)  # measures no object
    log = read_log(log_path)
    applied = _applied(log)
    assert [e["seq"] for e in applied] == list(range(len(tr)))
    assert np.array_equal(np.array([e["p"] for e in applied]), tr.p)  # bit-exact over JSON
    assert np.array_equal(np.array([e["v"] for e in applied]), tr.v)
    assert np.array_equal(np.array([e["t"] for e in applied]), tr.t)
    assert log[-1]["event"] == "stopped" and log[-1]["reason"] == "client:done"
    # Paced at 250 Hz: the median interval is the period.
    assert report.send_interval_p50 == pytest.approx(0.004, abs=2e-4)
    iv = np.diff([e["arrival"] for e in applied])
    assert np.median(iv) == pytest.approx(0.004, abs=5e-4)


@pytest.mark.mujoco
def test_sim_backend_over_tcp_observes_the_object(tmp_path):
    pytest.importorskip("mujoco")
    proc, port, log_path = start_server(tmp_path, "--backend", "sim")
    try:
        plan = pivot_plan(S1, 85, 82)
        report = execute(plan, None, TcpDriver(f"tcp://127.0.0.1:{port}",
                                               sim={"timestep": 0.001}))
    finally:
        proc.terminate()
        proc.wait(timeout=5)
    assert report.outcome == "success", report.reason
    assert report.contacts and report.contacts[0].max_slip < 5e-5
    assert abs(report.angle_error) < np.radians(0.1)
    assert read_log(log_path)[-1]["reason"] == "client:done"


# -- fault matrix ----------------------------------------------------------------------------
def test_server_killed_mid_stream(tmp_path):
    proc, port, log_path = start_server(tmp_path, "--backend", "kinematic")
    plan = pivot_plan(S1, 85, 80)
    killed_at = []

    def kill(progress):
        if progress.index >= 50 and not killed_at:
            proc.kill()
            killed_at.append(time.perf_counter())

    try:
        with pytest.raises(RobotError, match="connection|closed") as info:
            execute(plan, None, TcpDriver(f"tcp://127.0.0.1:{port}"), progress=kill,
                    progress_every=1)
        detected = time.perf_counter() - killed_at[0]
    finally:
        proc.kill()
        proc.wait(timeout=5)
    report = info.value.report
    assert report.outcome == "fault" and 50 <= report.setpoints_sent < report.setpoints_total
    assert detected < 0.5
    tr = trajectory_from_plan(plan)
    applied = _applied(read_log(log_path))
    assert [e["seq"] for e in applied] == list(range(len(applied)))  # a prefix, in order
    assert np.array_equal(np.array([e["p"] for e in applied]), tr.p[: len(applied)])


def test_client_stall_beyond_the_watchdog_stops_the_robot(server):
    plan = pivot_plan(S1, 85, 80)
    tr = trajectory_from_plan(plan)
    drv = TcpDriver(f"tcp://127.0.0.1:{server.address[1]}")
    drv.connect(S1, _start_of(plan))
    t0 = time.perf_counter()
    for k in range(20):
        while time.perf_counter() < t0 + tr.t[k]:
            pass
        drv.send(Setpoint(k, tr.t[k], tuple(tr.p[k]), tuple(tr.v[k])))
    time.sleep(0.3)  # the client stalls: 75 periods
    with pytest.raises(RemoteError, match="watchdog") as info:
        drv.send(Setpoint(20, tr.t[20], tuple(tr.p[20]), tuple(tr.v[20])))
    assert info.value.code == "watchdog"
    drv.close()
    time.sleep(0.05)
    log = read_log(server.log_path)
    assert server.last_outcome == "fault:watchdog"
    assert [e["seq"] for e in _applied(log)] == list(range(20))
    _assert_stopped_and_within_limits(log)


@pytest.mark.parametrize("code", ["speed", "accel", "workspace", "start_offset"])
def test_setpoints_beyond_limits_are_rejected_and_never_applied(server, code):
    start = StartPose(1.5, (0.06, 0.01), (0.0, 0.06))
    drv = TcpDriver(f"tcp://127.0.0.1:{server.address[1]}")
    drv.connect(S1, start)
    p0 = np.array(start.gripper_world)
    v = (5e-4, 0.0)  # reached from rest in 4 ms at 0.125 m/s^2
    good = [Setpoint(0, 0.0, tuple(p0)), Setpoint(1, 0.004, tuple(p0 + [2e-6, 0]), v)]
    bad = {
        "speed": Setpoint(2, 0.008, tuple(p0 + [1e-3, 0]), v),  # 0.25 m/s
        "accel": Setpoint(2, 0.008, tuple(p0 + [4e-6, 0]), (-5e-4, 0)),  # 0.25 m/s^2
        "workspace": Setpoint(2, 0.008, (0.6, 0.06), v),
        "start_offset": Setpoint(0, 0.0, tuple(p0 + [5e-3, 0])),
    }[code]
    sent = good if code != "start_offset" else []
    with pytest.raises(RemoteError) as info:
        for sp in sent:
            drv.send(sp)
            time.sleep(0.004)
        drv.send(bad)
        drv.wait_for_seq(bad.seq, timeout=1.0)
    assert info.value.code == code
    drv.close()
    time.sleep(0.05)
    log = read_log(server.log_path)
    assert [e["seq"] for e in _applied(log)] == [sp.seq for sp in sent]
    assert any(e["event"] == "fault" and e["code"] == code for e in log)
    _assert_stopped_and_within_limits(log, start=start.gripper_world)


@pytest.mark.parametrize("lines, code", [
    ([b"this is not json\n"], "malformed"),
    ([b'{"type": "setpoint", "seq": "zero", "t": 0, "p": [0, 0.06], "v": [0, 0]}\n'],
     "malformed"),
    ([b'{"type": "setpoint", "seq": 0, "t": 0, "p": [0, 0.06], "v": [0, NaN]}\n'],
     "malformed"),
    ([b'{"type": "teleport"}\n'], "protocol"),
    ([b'{"type": "setpoint", "seq": 0, "t": 0.0, "p": [0.0, 0.06], "v": [0, 0]}\n',
      b'{"type": "setpoint", "seq": 0, "t": 0.004, "p": [0.0, 0.06], "v": [0, 0]}\n'],
     "out_of_order"),
    ([b'{"type": "setpoint", "seq": 0, "t": 0.0, "p": [0.0, 0.06], "v": [0, 0]}\n',
      b'{"type": "setpoint", "seq": 1, "t": 0.0, "p": [0.0, 0.06], "v": [0, 0]}\n'],
     "out_of_order"),
], ids=["not-json", "bad-field", "nan", "unknown-type", "repeated-seq", "time-not-increasing"])
def test_malformed_and_out_of_order_messages_end_the_session(server, lines, code):
    raw = Raw(server.address[1])
    assert raw.hello(StartPose(1.5, (0.06, 0.01), (0.0, 0.06)))["type"] == "welcome"
    for line in lines:
        raw.send(line)
    err = raw.recv_until("error")
    assert err is not None and err["code"] == code and err["message"]
    assert raw.closed()
    raw.close()
    time.sleep(0.05)
    assert server.last_outcome == f"fault:{code}"
    log = read_log(server.log_path)
    _assert_stopped_and_within_limits(log)
    assert len(_applied(log)) <= 1


def test_messages_before_hello_and_wrong_version_are_refused(tmp_path):
    for msg, code in (({"type": "setpoint", "seq": 0, "t": 0.0, "p": [0, 0], "v": [0, 0]},
                       "protocol"),
                      ({**P.hello(StartPose(1.5, (0.06, 0.01), (0.0, 0.06))), "version": 99},
                       "version")):
        srv = RobotServer("kinematic", log_path=tmp_path / f"{code}.log")
        th = threading.Thread(target=srv.serve_one, kwargs={"timeout": 5.0}, daemon=True)
        th.start()
        raw = Raw(srv.address[1])
        raw.send(msg)
        err = raw.recv()
        assert err["type"] == "error" and err["code"] == code
        assert err["versions"] == [P.PROTOCOL_VERSION]
        assert raw.closed()
        raw.close()
        th.join(timeout=5)
        srv.close()
        assert srv.last_outcome == f"fault:{code}"
        assert not _applied(read_log(tmp_path / f"{code}.log"))


def test_client_refuses_a_server_of_another_version():
    lst = socket.create_server(("127.0.0.1", 0))

    def fake():
        conn, _ = lst.accept()
        conn.recv(1 << 16)
        conn.sendall(P.encode({**P.welcome(
            backend="kinematic", limits=Limits(), watchdog_s=0.1, heartbeat_s=0.2,
            state_=P.parse_state({"state": {"seq": -1, "t": 0.0, "p": [0, 0]}})),
            "version": 7}))
        time.sleep(0.2)
        conn.close()

    th = threading.Thread(target=fake, daemon=True)
    th.start()
    drv = TcpDriver(f"tcp://127.0.0.1:{lst.getsockname()[1]}")
    with pytest.raises(RobotError, match="version"):
        drv.connect(S1, StartPose(1.5, (0.06, 0.01), (0.0, 0.0)))
    th.join(timeout=2)
    lst.close()


def test_bursting_setpoints_ahead_of_time_is_rejected(server):
    raw = Raw(server.address[1])
    raw.hello(StartPose(1.5, (0.06, 0.01), (0.0, 0.06)))
    burst = b"".join(P.encode(P.setpoint(Setpoint(k, 0.004 * k, (0.0, 0.06))))
                     for k in range(100))  # 0.4 s of trajectory sent at once
    raw.send(burst)
    err = raw.recv_until("error")
    assert err["code"] == "ahead_of_time"
    raw.close()
    time.sleep(0.05)
    log = read_log(server.log_path)
    # at most lead_tolerance_s (0.15 s) of trajectory, 0.004 s a setpoint, is applied first
    assert len(_applied(log)) <= 0.15 / 0.004 + 1
    _assert_stopped_and_within_limits(log)


def test_disconnect_without_stop_stops_the_robot(server):
    raw = Raw(server.address[1])
    raw.hello(StartPose(1.5, (0.06, 0.01), (0.0, 0.06)))
    raw.send(P.setpoint(Setpoint(0, 0.0, (0.0, 0.06))))
    assert raw.recv_until("state")["state"]["seq"] == 0
    raw.close()
    time.sleep(0.1)
    log = read_log(server.log_path)
    assert server.last_outcome == "disconnected"
    assert any(e["event"] == "stopped" and e["reason"] == "client disconnected" for e in log)


def test_idle_session_stays_alive_on_heartbeats_and_stop_is_confirmed(server):
    drv = TcpDriver(f"tcp://127.0.0.1:{server.address[1]}", heartbeat_s=0.1)
    st = drv.connect(S1, StartPose(1.5, (0.06, 0.01), (0.0, 0.06)))
    assert st.seq == -1 and drv.limits == LIMITS and drv.backend == "kinematic"
    time.sleep(0.8)  # longer than the server's idle timeout (0.5 s): heartbeats keep it open
    assert server.last_outcome is None
    state = drv.stop()
    assert state.stopped
    time.sleep(0.05)
    assert server.last_outcome == "stopped"
    assert json.dumps(read_log(server.log_path)[-1]).count("client:done") == 1


def test_execute_reports_a_stalled_client_as_a_fault_with_its_partial_report(server):
    plan = pivot_plan(S1, 85, 80)

    def stall(progress):
        if progress.index == 30:
            time.sleep(0.3)  # the executor itself stalls beyond the 0.1 s watchdog

    with pytest.raises(RemoteError, match="watchdog") as info:
        execute(plan, None, TcpDriver(f"tcp://127.0.0.1:{server.address[1]}"), progress=stall,
                progress_every=1)
    rep = info.value.report
    assert rep.outcome == "fault" and "watchdog" in rep.reason and rep.setpoints_sent == 31
    time.sleep(0.05)
    log = read_log(server.log_path)
    assert len(_applied(log)) == 31
    _assert_stopped_and_within_limits(log)


def test_server_cli_refuses_non_loopback_addresses(capsys):
    from rrt_inhand.execution.server import main

    assert main(["--host", "192.0.2.7", "--port", "0"]) == 2
    assert "loopback only" in capsys.readouterr().err
