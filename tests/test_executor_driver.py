"""Driver values, the limit guard, the protocol codec and execute() on the ideal robot."""

from __future__ import annotations

import math

import numpy as np
import pytest
from executor_cases import S1, pivot_plan

from rrt_inhand.errors import PlanFormatError, RobotError, RrtInhandError
from rrt_inhand.execution import (
    ExecutionReport,
    KinematicDriver,
    Limits,
    LimitViolation,
    RobotState,
    Setpoint,
    execute,
    open_driver,
    trajectory_from_plan,
)
from rrt_inhand.execution import protocol as P
from rrt_inhand.execution.driver import LimitGuard, StartPose


def _sp(seq, t, p, v=(0.0, 0.0)):
    return Setpoint(seq=seq, t=t, p_world_gripper=p, v_world_gripper=v)


def test_robot_error_is_in_the_hierarchy():
    assert issubclass(RobotError, RrtInhandError)
    assert issubclass(LimitViolation, RobotError)
    assert issubclass(P.ProtocolError, RobotError)


def test_limit_guard_accepts_a_trajectory_and_names_each_violation():
    lim = Limits(workspace=(-0.1, 0.1, -0.1, 0.1), max_speed=0.01, max_accel=0.1)
    plan = pivot_plan(S1, 85, 80)
    tr = trajectory_from_plan(plan, max_speed=0.01, max_accel=0.1)
    g = LimitGuard(lim, tuple(tr.p[0]))
    for k in range(len(tr)):
        g.check(_sp(k, tr.t[k], tuple(tr.p[k]), tuple(tr.v[k])))
    cases = [
        ("workspace", [_sp(0, 0.0, (0.5, 0.0))]),
        ("start_offset", [_sp(0, 0.0, (0.01, 0.0))]),
        ("out_of_order", [_sp(1, 0.0, (0.0, 0.0))]),
        ("out_of_order", [_sp(0, 0.0, (0.0, 0.0)), _sp(2, 0.004, (0.0, 0.0))]),
        ("out_of_order", [_sp(0, 0.0, (0.0, 0.0)), _sp(1, 0.0, (0.0, 0.0))]),
        ("speed", [_sp(0, 0.0, (0.0, 0.0), (0.02, 0.0))]),
        ("speed", [_sp(0, 0.0, (0.0, 0.0)), _sp(1, 0.004, (0.001, 0.0))]),
        ("accel", [_sp(0, 0.0, (0.0, 0.0)), _sp(1, 0.004, (0.0, 0.0), (0.009, 0.0))]),
    ]
    for code, sps in cases:
        g = LimitGuard(lim, (0.0, 0.0))
        for sp in sps[:-1]:
            g.check(sp)
        with pytest.raises(LimitViolation) as info:
            g.check(sps[-1])
        assert info.value.code == code, (code, str(info.value))
        assert g.last is (sps[-2] if len(sps) > 1 else None)  # the bad one was not accepted


def test_execute_on_the_ideal_robot_applies_exactly_the_trajectory():
    plan = pivot_plan(S1, 85, 80)
    drv = KinematicDriver()
    seen = []
    report = execute(plan, None, drv, progress=seen.append, progress_every=10)
    tr = trajectory_from_plan(plan)
    assert isinstance(report, ExecutionReport) and report.outcome == "success"
    assert report.setpoints_sent == report.setpoints_total == len(tr) == len(drv.applied)
    assert np.array_equal(np.array([s.p_world_gripper for s in drv.applied]), tr.p)
    assert np.array_equal(np.array([s.t for s in drv.applied]), tr.t)
    assert drv.read_state().stopped
    # The ideal robot observes no object: no contact numbers, tracking is exact.
    assert report.contacts == () and report.final_angle is None
    assert report.max_tracking_error == 0.0
    assert [p.index for p in seen] == [*range(0, len(tr), 10), len(tr) - 1]
    assert seen[-1].total == len(tr)
    d = report.to_dict()
    assert d["outcome"] == "success" and d["contacts"] == [] and '"outcome"' in report.to_json()


def test_execute_refuses_a_trajectory_beyond_the_robot_limits_before_moving():
    plan = pivot_plan(S1, 85, 80)
    drv = KinematicDriver(Limits(max_speed=0.005, max_accel=0.5))
    with pytest.raises(RobotError, match="speed limit 0.01 m/s exceeds") as info:
        execute(plan, None, drv, max_speed=0.01)
    assert drv.applied == [] and info.value.report.outcome == "fault"
    drv = KinematicDriver(Limits(workspace=(-0.01, 0.0005, 0.0, 0.1)))
    with pytest.raises(RobotError, match="leaves the robot's workspace"):
        execute(plan, None, drv)
    assert drv.applied == []


def test_kinematic_driver_stops_on_a_violation():
    drv = KinematicDriver(Limits(max_speed=0.01, max_accel=0.1))
    drv.connect(S1, StartPose(1.5, (0.06, 0.01), (0.0, 0.06)))
    drv.send(_sp(0, 0.0, (0.0, 0.06)))
    with pytest.raises(LimitViolation, match="speed"):
        drv.send(_sp(1, 0.004, (0.01, 0.06)))
    assert drv.read_state().stopped and len(drv.applied) == 1
    with pytest.raises(RobotError, match="stopped"):
        drv.send(_sp(1, 0.004, (0.0, 0.06)))


def test_bad_plans_fail_with_plan_format_error():
    with pytest.raises(PlanFormatError, match="format"):
        execute({"format": "other"}, S1, KinematicDriver())
    plan = pivot_plan(S1, 85, 83)
    plan["segments"][0]["mode"]["rotation"] = "sideways"
    with pytest.raises(PlanFormatError, match="rotation"):
        execute(plan, None, KinematicDriver())


def test_open_driver_specs():
    assert isinstance(open_driver("kinematic"), KinematicDriver)
    assert open_driver("tcp://127.0.0.1:5000").port == 5000
    with pytest.raises(ValueError, match="loopback"):
        open_driver("tcp://192.0.2.1:5000")
    with pytest.raises(ValueError, match="tcp://HOST:PORT"):
        open_driver("robot")


def test_protocol_round_trip_and_rejections():
    sp = _sp(3, 0.012, (0.1, -0.2), (0.001, 0.0))
    assert P.parse_setpoint(P.decode(P.encode(P.setpoint(sp)))) == sp
    st = RobotState(seq=3, t=0.012, p_world_gripper=(0.1, -0.2), stopped=True)
    assert P.parse_state(P.decode(P.encode(P.state(st)))) == st
    start = StartPose(1.2, (0.06, 0.01), (0.0, 0.06))
    h = P.parse_hello(P.decode(P.encode(P.hello(start, scenario=S1))))
    assert (h.version, h.start, h.scenario, h.sim) == (P.PROTOCOL_VERSION, start, S1, {})
    with pytest.raises(P.ProtocolError, match="malformed"):
        P.encode({"type": "state", "x": math.nan})
    for line in (b"not json", b"[1, 2]", b'{"seq": 1}', b'{"type": "setpoint", "t": NaN}',
                 b"\xff\xfe"):
        with pytest.raises(P.ProtocolError) as info:
            P.decode(line)
        assert info.value.code == "malformed"
    for msg in ({"type": "setpoint", "seq": -1, "t": 0.0, "p": [0, 0], "v": [0, 0]},
                {"type": "setpoint", "seq": True, "t": 0.0, "p": [0, 0], "v": [0, 0]},
                {"type": "setpoint", "seq": 0, "t": 0.0, "p": [0], "v": [0, 0]},
                {"type": "setpoint", "seq": 0, "t": "0", "p": [0, 0], "v": [0, 0]}):
        with pytest.raises(P.ProtocolError, match="malformed"):
            P.parse_setpoint(msg)
    welcome = P.welcome(backend="kinematic", limits=Limits(), period_s=0.004, watchdog_s=0.1,
                        heartbeat_s=0.2, idle_timeout_s=2.0, state_=st)
    assert P.parse_welcome(welcome).period_s == 0.004
    welcome["version"] = P.PROTOCOL_VERSION + 1
    with pytest.raises(P.ProtocolError, match="version"):
        P.parse_welcome(welcome)
    r = P.LineReader(max_line=16)
    assert r.feed(b'{"a":1}\n{"b"') == [b'{"a":1}'] and r.feed(b":2}\n") == [b'{"b":2}']
    with pytest.raises(P.ProtocolError, match="no newline"):
        r.feed(b"x" * 17)
