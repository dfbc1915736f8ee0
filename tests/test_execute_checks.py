"""The executor's pre-flight check (issue 12): plans that contradict themselves or their
scenario are refused before anything is sent; the project's own plans pass.

Each corrupted plan is refused naming its step and what is wrong: in-process on a driver that
records every call (no connect, no send), on the kinematic robot through the command line, and
through TCP against the reference server (whose event log shows no setpoint applied).
"""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys

import numpy as np
import pytest
from executor_cases import S1, pivot_plan, read_log, start_server

from rrt_inhand import GreedyPlanner, PlanningProblem, load_scenario
from rrt_inhand.errors import PlanFormatError, PlanRefused
from rrt_inhand.execution import KinematicDriver, execute
from rrt_inhand.execution.check import (
    TOL_CONE,
    TOL_FK,
    TOL_SUM_REL,
    check_plan,
)
from rrt_inhand.formats.plan import plan_from_dict


class RecordingDriver(KinematicDriver):
    """The ideal robot, recording every call."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[str] = []

    def connect(self, scenario, start):
        self.calls.append("connect")
        return super().connect(scenario, start)

    def send(self, setpoint):
        self.calls.append("send")
        return super().send(setpoint)


@pytest.fixture(scope="module")
def s1_plan() -> dict:
    """S1's robust greedy plan (the paper's planner), as its JSON dict."""
    return GreedyPlanner().solve(PlanningProblem(load_scenario("s1-single-pivot"))).to_dict()


def _steps(d: dict) -> list[dict]:
    return [s for seg in d["segments"] for s in seg["steps"]]


def _points(d: dict) -> list[list[float]]:
    """Every gripper_world of the plan (start, steps, final), to shift the path in place."""
    return [d["start"]["gripper_world"], *[s["gripper_world"] for s in _steps(d)],
            d["final"]["gripper_world"]]


def reversed_deltas(d: dict) -> dict:
    for s in _steps(d):
        s["gripper_delta"] = [-s["gripper_delta"][0], -s["gripper_delta"][1]]
    return d


def mirrored(d: dict) -> dict:
    """The gripper path mirrored about x = 0 (world): positions and deltas."""
    for p in _points(d):
        p[0] = -p[0]
    for s in _steps(d):
        s["gripper_delta"][0] = -s["gripper_delta"][0]
    return d


def turned(d: dict, k: int = 10, by_deg: float = 90.0) -> dict:
    """Step ``k``'s delta turned by ``by_deg``; the path after it moved along so that
    gripper_world stays the running sum."""
    st = _steps(d)
    old = np.array(st[k]["gripper_delta"])
    c, s = math.cos(math.radians(by_deg)), math.sin(math.radians(by_deg))
    new = np.array([[c, -s], [s, c]]) @ old
    st[k]["gripper_delta"] = new.tolist()
    for p in [s_["gripper_world"] for s_ in st[k + 1:]] + [d["final"]["gripper_world"]]:
        p[0] += new[0] - old[0]
        p[1] += new[1] - old[1]
    return d


def into_table(d: dict, depth: float = 0.005) -> dict:
    for p in _points(d):
        p[1] -= depth
    return d


def not_running_sum(d: dict, k: int = 12, off: float = 0.001) -> dict:
    _steps(d)[k]["gripper_world"][0] += off
    return d


def stretched(d: dict, k: int = 5, by: float = 0.05) -> dict:
    """Step ``k``'s delta 5 % longer along its own direction with the grasp of step k + 1
    moved so that the object stays where it was and the path stays the running sum: only
    the forward kinematics can tell."""
    st = _steps(d)
    extra = by * np.array(st[k]["gripper_delta"])
    st[k]["gripper_delta"] = (np.array(st[k]["gripper_delta"]) + extra).tolist()
    st[k + 1]["gripper_delta"] = (np.array(st[k + 1]["gripper_delta"]) - extra).tolist()
    a = st[k + 1]["angle"]
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    st[k + 1]["gripper_world"] = (np.array(st[k + 1]["gripper_world"]) + extra).tolist()
    st[k + 1]["grasp"] = (np.array(st[k + 1]["grasp"]) + R.T @ extra).tolist()
    return d


def wrong_stored_cone(d: dict, k: int = 3) -> dict:
    lo, hi = _steps(d)[k]["cone"]
    _steps(d)[k]["cone"] = [hi + 0.1, hi + 0.2]
    return d


# (corruption, step named, words of the message); step 0..28 of S1's 29
CASES = {
    "reversed": (reversed_deltas, "segments[0].steps[0] ", "outside the robust motion cone"),
    "mirrored": (mirrored, "segments[0].steps[0] ", "outside the robust motion cone"),
    "turned": (turned, "segments[0].steps[10] ", "outside the robust motion cone"),
    "into_table": (into_table, "segments[0].steps[0] ", "vertex 0 on table penetrates by 5 mm"),
    "not_running_sum": (not_running_sum, "segments[0].steps[11] ", "not the running sum"),
    "stretched": (stretched, "segments[0].steps[5] ", "gives a gripper_delta"),
    "stored_cone": (wrong_stored_cone, "segments[0].steps[3] ", "outside the step's stored cone"),
}


def test_the_projects_plans_pass_and_what_the_check_measured(s1_plan):
    chk = check_plan(plan_from_dict(s1_plan))
    assert chk.steps == 29 and chk.cone == "robust"
    # RK2 reproduces the planner bit for bit (same integrator); the greedy direction sits on
    # the robust cone's edge (margin ~ -1e-16 rad, inside TOL_CONE)
    assert chk.max_fk_error < 1e-12 and -TOL_CONE < chk.min_margin < 1e-9
    # the planner's gripper rate and its poses disagree by the RK2 error, 0.16 um per step
    assert 1e-8 < chk.max_sum_error < 1e-6
    assert chk.max_sum_error == pytest.approx(chk.max_integrator_gap, rel=1e-9)
    assert chk.path_length == pytest.approx(0.0305, abs=5e-4) and chk.max_contact_gap < 1e-12


def test_an_independently_integrated_plan_agrees_with_the_check():
    # executor_cases integrates the pivot itself (8 midpoint substeps per degree, its own
    # mechanics): RK2 in one step reproduces it to 1e-7 m, inside TOL_FK = 1e-6 m
    chk = check_plan(plan_from_dict(pivot_plan(S1, 89, 60)))
    assert chk.cone == "nominal" and 1e-9 < chk.max_fk_error < 0.1 * TOL_FK
    assert chk.min_margin > math.radians(1.0)  # frac 0.5 of the arc: well inside the cone


def test_multi_mode_plan_from_the_rrt_passes():
    """M1 (`rrt-inhand plan m1-pivot-then-lean`): a guard switches the mode at 60 deg; each
    segment is checked in its own mode."""
    from rrt_inhand.planning.rrt import RRTPlanner

    plan = RRTPlanner(seed=0).solve(PlanningProblem(load_scenario("m1-pivot-then-lean"))).plan
    assert len(plan.segments) == 2
    chk = check_plan(plan)
    assert chk.steps == len(plan.steps) and chk.max_fk_error < 1e-9
    assert math.degrees(plan.segments[1].steps[0].angle) == pytest.approx(60.0, abs=1e-6)


@pytest.mark.parametrize("name", list(CASES))
def test_a_contradicting_plan_is_refused_before_the_robot_is_touched(s1_plan, name):
    corrupt, where, words = CASES[name]
    d = corrupt(copy.deepcopy(s1_plan))
    drv = RecordingDriver()
    with pytest.raises(PlanRefused) as info:
        execute(d, None, drv)
    msg = str(info.value)
    assert msg.startswith(f"plan refused: {where}") and words in msg, msg
    assert "\n" not in msg and msg.endswith("nothing was sent to the robot")
    assert drv.calls == [] and drv.applied == []  # not even connected
    rep = info.value.report
    assert rep.outcome == "refused" and rep.setpoints_sent == 0 and rep.setpoints_total > 0
    assert isinstance(info.value, PlanFormatError)  # exit 2 on the command line


def test_a_refused_plan_can_still_be_streamed_on_purpose(s1_plan):
    # probes of the robot (reproduce's straight 1 cm motions) are not plans: check=False
    d = reversed_deltas(copy.deepcopy(s1_plan))
    d = json.loads(json.dumps(d))
    drv = RecordingDriver()
    rep = execute(d, None, drv, check=False)
    assert rep.outcome == "unverified" and rep.plan_check is None
    assert drv.calls.count("send") == rep.setpoints_sent > 0


def test_tolerances_are_the_documented_ones():
    assert (TOL_SUM_REL, TOL_CONE, TOL_FK) == (1e-9, 1e-6, 1e-6)


# -- the command line: kinematic robot and TCP ---------------------------------------------
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "rrt_inhand", *args], capture_output=True,
                          text=True, timeout=300)


@pytest.fixture(scope="module")
def bad_files(s1_plan, tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    out = {}
    for name, (corrupt, _, _) in CASES.items():
        if name in ("stretched", "stored_cone"):
            continue  # the brief's five; the other two are covered in-process
        p = d / f"{name}.json"
        p.write_text(json.dumps(corrupt(copy.deepcopy(s1_plan))))
        out[name] = p
    good = d / "good.json"
    good.write_text(json.dumps(s1_plan))
    out["good"] = good
    return out


def test_cli_refuses_on_the_kinematic_robot_with_exit_2(bad_files, tmp_path):
    for name, path in bad_files.items():
        if name == "good":
            continue
        rep = tmp_path / f"{name}.report.json"
        r = _cli("execute", str(path), "--robot", "kinematic", "--report", str(rep))
        _, where, words = CASES[name]
        assert r.returncode == 2, (name, r.stderr)
        last = r.stderr.strip().splitlines()[-1]
        assert last.startswith(f"rrt-inhand: error: plan refused: {where}") and words in last
        assert "Traceback" not in r.stderr and "executing:" not in r.stderr
        report = json.loads(rep.read_text())
        assert report["outcome"] == "refused" and report["setpoints_sent"] == 0


def test_cli_refuses_through_tcp_and_the_server_applies_nothing(bad_files, tmp_path):
    proc, port, log_path = start_server(tmp_path, "--backend", "kinematic")
    try:
        for name, path in bad_files.items():
            if name == "good":
                continue
            r = _cli("execute", str(path), "--robot", f"tcp://127.0.0.1:{port}")
            _, where, words = CASES[name]
            assert r.returncode == 2 and words in r.stderr and where in r.stderr, (name, r.stderr)
        assert not any(e["event"] == "applied" for e in read_log(log_path))
        # the server was there all along: a good plan runs (unverified: it measures nothing)
        r = _cli("execute", str(bad_files["good"]), "--robot", f"tcp://127.0.0.1:{port}")
        assert r.returncode == 0 and "unverified" in r.stdout, r.stderr
        assert "measures no object" in r.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    applied = [e for e in read_log(log_path) if e["event"] == "applied"]
    assert len(applied) > 0 and applied[0]["seq"] == 0


def test_a_plan_run_in_a_scenario_it_does_not_fit_is_refused(s1_plan):
    drv = RecordingDriver()
    with pytest.raises(PlanRefused, match=r"segments\[0\]: its mode does not fit the scenario "
                       r"\(segments\[0\].mode.contacts.0.surface: got 'table'"):
        execute(s1_plan, load_scenario("s2-two-point"), drv)
    assert drv.calls == []
