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
    # The ideal robot measures no object: it ran, but nothing about contacts or task is known.
    assert isinstance(report, ExecutionReport) and report.outcome == "unverified"
    assert "measures no object" in report.reason and not report.ok
    assert report.setpoints_sent == report.setpoints_total == len(tr) == len(drv.applied)
    assert np.array_equal(np.array([s.p_world_gripper for s in drv.applied]), tr.p)
    assert np.array_equal(np.array([s.t for s in drv.applied]), tr.t)
    assert drv.read_state().stopped
    # No contact numbers, no task numbers; tracking is exact.
    assert report.contacts == () and report.final_angle is None
    assert report.goal_angle_error is None and report.max_gap is None
    assert report.max_tracking_error == 0.0
    assert [p.index for p in seen] == [*range(0, len(tr), 10), len(tr) - 1]
    assert seen[-1].total == len(tr)
    d = report.to_dict()
    assert d["outcome"] == "unverified" and d["contacts"] == [] and '"outcome"' in report.to_json()
    # the pre-flight check ran: pivot_plan's independent integration agrees with RK2
    assert d["plan_check"]["steps"] == 5 and d["plan_check"]["max_fk_error"] < 1e-6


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
    v, s, scen, sim = P.parse_hello(P.decode(P.encode(P.hello(start, scenario=S1))))
    assert v == P.PROTOCOL_VERSION and s == start and scen == S1 and sim == {}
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
    welcome = P.welcome(backend="kinematic", limits=Limits(), watchdog_s=0.1, heartbeat_s=0.2,
                        state_=st)
    welcome["version"] = 2
    with pytest.raises(P.ProtocolError, match="version"):
        P.parse_welcome(welcome)
    r = P.LineReader(max_line=16)
    assert r.feed(b'{"a":1}\n{"b"') == [b'{"a":1}'] and r.feed(b":2}\n") == [b'{"b":2}']
    with pytest.raises(P.ProtocolError, match="no newline"):
        r.feed(b"x" * 17)


# -- outcomes and the true values (issue 12) -----------------------------------------------
def _final(angle_deg: float, grasp=(0.06, 0.01)) -> RobotState:
    from rrt_inhand.execution import ObjectObservation

    obs = ObjectObservation(angle=math.radians(angle_deg), p_world_obj=(0.0, 0.0), grasp=grasp)
    return RobotState(seq=10, t=1.0, p_world_gripper=(0.0, 0.0), stopped=True, obj=obs)


def test_judge_follows_the_task_tolerances():
    from contact_modes.scenario import Task
    from rrt_inhand.execution.execute import judge

    task = Task(start_angle=math.radians(89), goal_angle=math.radians(60))  # 0.5 deg default
    assert judge(task, _final(60.49), None)[0] == "success"
    out, why = judge(task, _final(60.92), None)
    assert out == "task_missed" and "0.920 deg from the task's goal 60.000 deg" in why
    assert "tolerance 0.500 deg" in why
    assert judge(task, _final(59.4), None)[0] == "task_missed"
    # the mode comes first; a robot that measures nothing verifies nothing
    assert judge(task, _final(70.0), "vertex 0 on table slipped") == (
        "mode_broken", "vertex 0 on table slipped")
    out, why = judge(task, None, None)
    assert out == "unverified" and "measures no object" in why
    # a goal grasp with its tolerance (m)
    tg = Task(start_angle=0.0, goal_angle=math.radians(60), goal_grasp=(0.05, 0.01),
              goal_grasp_tolerance=0.002)
    assert judge(tg, _final(60.0, (0.0515, 0.01)), None)[0] == "success"
    out, why = judge(tg, _final(60.0, (0.0525, 0.01)), None)
    assert out == "task_missed" and "2.500 mm from the task's goal grasp" in why


def test_report_outcomes_are_the_documented_ones():
    from rrt_inhand.cli.execute import EXIT_BY_OUTCOME
    from rrt_inhand.execution.execute import OUTCOMES

    assert EXIT_BY_OUTCOME == {"success": 0, "unverified": 0, "refused": 2, "fault": 4,
                               "mode_broken": 5, "task_missed": 6}
    assert set(OUTCOMES) == set(EXIT_BY_OUTCOME)
    with pytest.raises(ValueError, match="outcome must be one of"):
        ExecutionReport(outcome="ok", reason="", setpoints_sent=0, setpoints_total=0,
                        trajectory_duration=0.0, wall_time=0.0)


def test_true_values_are_checked_against_the_scenario():
    from rrt_inhand.execution.inputs import check_true_values
    from rrt_inhand.formats.scenario import scenario_from_dict

    sc = scenario_from_dict(S1)  # a 0.2 x 0.082 m peg
    check_true_values(sc, true_grasp=(0.062, 0.01), true_com=(0.1, 0.04), true_mass=0.1,
                      true_friction={"table": 0.0, "grasp": 0.4})
    bad = [({"true_grasp": (5, 5)}, "true_grasp: (5, 5) m is not on the object"),
           ({"true_grasp": (math.nan, 0.0)}, "true_grasp: expected two finite numbers"),
           ({"true_com": (0.1, 0.09)}, "true_com: (0.1, 0.09) m is not on the object"),
           ({"true_mass": -1.0}, "true_mass: -1.0 kg is outside (0, 100] kg"),
           ({"true_mass": 0.0}, "true_mass: 0.0 kg is outside"),
           ({"true_friction": {"floor": 0.3}}, "unknown name 'floor' (expected one of grasp, "
                                               "table)"),
           ({"true_friction": {"grasp": 0.0}}, "grasp=0.0 is outside (0, 10]"),
           ({"true_friction": {"table": 11.0}}, "table=11.0 is outside [0, 10]"),
           ({"true_friction": {"table": "0.3"}}, "table='0.3' is outside")]
    for kw, words in bad:
        with pytest.raises(ValueError) as info:
            check_true_values(sc, **kw)
        assert words in str(info.value), (kw, str(info.value))


def test_open_driver_is_extended_by_one_entry(monkeypatch):
    import rrt_inhand.execution as ex

    made = []
    monkeypatch.setitem(ex.SCHEMES, "franka",
                        (lambda spec, **kw: made.append((spec, kw)) or KinematicDriver(),
                         "franka://HOST"))
    assert isinstance(open_driver("franka://192.0.2.7", limits=None), KinematicDriver)
    assert made == [("franka://192.0.2.7", {"limits": None})]
    with pytest.raises(ValueError, match="'tcp://HOST:PORT' or 'franka://HOST'"):
        open_driver("ftp://x")
