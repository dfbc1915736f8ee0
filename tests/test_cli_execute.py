"""``rrt-inhand execute``: success, mode broken and fault exit codes; report and render files."""

from __future__ import annotations

import json
import math
import re
import socket
import subprocess
import sys

import pytest

from rrt_inhand import GreedyPlanner, PlanningProblem, load_scenario

pytest.importorskip("mujoco")
pytestmark = pytest.mark.mujoco


def run(*args):
    return subprocess.run([sys.executable, "-m", "rrt_inhand", *args], capture_output=True,
                          text=True, timeout=600)


@pytest.fixture(scope="module")
def s1_plans(tmp_path_factory):
    d = tmp_path_factory.mktemp("plans")
    scn = load_scenario("s1-single-pivot")
    out = {}
    for name, robust in (("robust", True), ("naive", False)):
        p = d / f"{name}.json"
        GreedyPlanner().solve(PlanningProblem(scn, robust=robust)).save(p)
        out[name] = p
    return out


def test_robust_plan_succeeds_with_report_and_render(tmp_path, s1_plans):
    # the true grasp 2 mm off across the peg: the contact holds and the end stays within the
    # task's 0.5 deg (measured +0.055 deg); 2 mm along the peg misses it (next test)
    rep, html = tmp_path / "r.json", tmp_path / "e.html"
    r = run("execute", str(s1_plans["robust"]), "--true-grasp", "0.060", "0.012",
            "--report", str(rep), "--render", str(html))
    assert r.returncode == 0, r.stderr
    report = json.loads(rep.read_text())
    assert report["outcome"] == "success"
    assert report["max_slip"] < 1e-3  # paper Table I: robust plan, negligible contact slip
    assert abs(report["goal_angle_error"]) <= report["goal_angle_tolerance"] == math.radians(0.5)
    assert report["plan_check"]["steps"] == 29
    assert html.stat().st_size > 100_000 and "<html" in html.read_text()[:2000].lower()
    assert "outcome" in r.stdout and "success" in r.stdout


def test_naive_plan_with_wrong_grasp_breaks_the_mode(tmp_path, s1_plans):
    # paper Table I: naive planning with the grasp 2 mm off slips millimetres -> exit 5
    rep = tmp_path / "r.json"
    r = run("execute", str(s1_plans["naive"]), "--true-grasp", "0.058", "0.012",
            "--report", str(rep))
    assert r.returncode == 5, r.stdout + r.stderr
    assert json.loads(rep.read_text())["outcome"] == "mode_broken"


def test_unreachable_robot_is_a_fault(s1_plans):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # closed again when the block ends: nothing listens
    r = run("execute", str(s1_plans["robust"]), "--robot", f"tcp://127.0.0.1:{port}")
    assert r.returncode == 4 and "robot fault" in r.stderr and "Traceback" not in r.stderr


def test_bad_robot_spec_exit_2(s1_plans):
    r = run("execute", str(s1_plans["robust"]), "--robot", "ftp://x")
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_s2_robust_rrt_plan_keeps_both_contacts_in_sim(tmp_path):
    # issue: the S2 robust plan executed by sim keeps both contacts (no separation over 1 mm)
    # and ends within 3 deg of the goal
    plan, rep = tmp_path / "s2.json", tmp_path / "r.json"
    r = run("plan", "s2-two-point", "--out", str(plan), "--seed", "0", "--time-limit", "120")
    assert r.returncode == 0, r.stderr
    r = run("execute", str(plan), "--report", str(rep))
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(rep.read_text())
    assert len(report["contacts"]) == 2
    assert all(c["max_gap"] < 1e-3 for c in report["contacts"])
    assert abs(report["angle_error"]) < 0.05  # rad, about 3 deg
    assert abs(report["final_angle"] - 85 * 3.141592653589793 / 180) < 0.05


def test_cli_robot_server_and_tcp_execute(s1_plans):
    srv = subprocess.Popen([sys.executable, "-m", "rrt_inhand", "robot-server", "--backend",
                            "kinematic", "--port", "0", "--once"], stdout=subprocess.PIPE,
                           text=True)
    try:
        line = srv.stdout.readline()
        assert line.startswith("listening on 127.0.0.1:")
        port = int(line.split(":")[1].split()[0])
        r = run("execute", str(s1_plans["robust"]), "--robot", f"tcp://127.0.0.1:{port}")
        assert r.returncode == 0, r.stdout + r.stderr
        assert "setpoints" in r.stdout
        # the kinematic robot measures no object: it says so and claims no contact numbers
        assert re.search(r"^outcome\s+unverified$", r.stdout, re.M)
        assert re.search(r"^max contact gap mm\s+-$", r.stdout, re.M)
        assert re.search(r"^final angle vs goal deg\s+-$", r.stdout, re.M)
        assert "contact vertex" not in r.stdout
        assert "measures no object" in r.stderr
        assert srv.wait(timeout=30) == 0  # --once: the server exits after the session
    finally:
        srv.kill()
        srv.wait(timeout=5)


def test_cli_robot_server_bad_port_exit_2():
    r = run("robot-server", "--port", "99999")
    assert r.returncode == 2 and "port must be" in r.stderr and "Traceback" not in r.stderr


def test_grasp_displaced_on_the_object_keeps_the_mode_but_misses_the_task(tmp_path, s1_plans):
    # S1 robust greedy plan, true grasp 2 mm further along the peg (still on it): the vertex
    # sticks (slip ~8 um) but the peg ends 0.93 deg past the goal (measured +0.927 deg with the
    # default 0.5 ms step), beyond the task's 0.5 deg: task_missed, exit 6
    rep = tmp_path / "r.json"
    r = run("execute", str(s1_plans["robust"]), "--true-grasp", "0.062", "0.010",
            "--report", str(rep))
    assert r.returncode == 6, r.stdout + r.stderr
    report = json.loads(rep.read_text())
    assert report["outcome"] == "task_missed" and report["max_slip"] < 1e-4
    assert 0.8 < math.degrees(report["goal_angle_error"]) < 1.1
    assert "rrt-inhand: task missed: final angle" in r.stderr


def test_naive_plan_ending_off_the_goal_is_task_missed_not_success(tmp_path):
    # the case: the naive RRT plan (seed 0) with the grasp 2 mm along the peg keeps the
    # contact (13 um slip) and ends 0.92 deg off the goal (measured +0.920 deg; tolerance 0.5)
    plan, rep = tmp_path / "naive.json", tmp_path / "r.json"
    r = run("plan", "s1-single-pivot", "--naive", "--seed", "0", "--out", str(plan))
    assert r.returncode == 0, r.stderr
    r = run("execute", str(plan), "--true-grasp", "0.062", "0.010", "--report", str(rep))
    assert r.returncode == 6, r.stdout + r.stderr
    report = json.loads(rep.read_text())
    assert report["outcome"] == "task_missed" and report["max_slip"] < 1e-3
    assert math.degrees(report["goal_angle_error"]) == pytest.approx(0.92, abs=0.1)


@pytest.mark.parametrize("args, words", [
    (("--true-grasp", "5", "5"), "--true-grasp: (5, 5) m is not on the object"),
    (("--true-grasp", "0.21", "0.01"), "--true-grasp: (0.21, 0.01) m is not on the object"),
    (("--true-com", "0.1", "-0.01"), "--true-com: (0.1, -0.01) m is not on the object"),
    (("--true-mass", "-1"), "--true-mass: -1 is outside (0, 100] kg"),
    (("--true-mass", "1000"), "--true-mass: 1000 is outside (0, 100] kg"),
    (("--true-friction", "floor=0.3"), "--true-friction: unknown name 'floor'"),
    (("--true-friction", "grasp=0"), "--true-friction: grasp=0.0 is outside (0, 10]"),
    (("--true-friction", "table=-0.1"), "--true-friction: table=-0.1 is outside [0, 10]"),
    (("--true-friction", "table"), "--true-friction: expected NAME=MU"),
], ids=["grasp-far", "grasp-off-end", "com-off", "mass-neg", "mass-huge", "friction-name",
        "grasp-mu-0", "mu-neg", "no-value"])
def test_bad_true_values_exit_2_with_one_line_before_anything_runs(s1_plans, args, words):
    r = run("execute", str(s1_plans["robust"]), *args)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], r.stderr
    assert "Traceback" not in r.stderr and r.stdout == ""


def test_multi_mode_plan_executes_in_sim(tmp_path):
    # M1 (the RRT's two-segment plan): passes the check, both segments' contacts tracked;
    # measured: success, final angle +0.003 deg from the goal, contact slip 0.016 mm
    plan, rep = tmp_path / "m1.json", tmp_path / "r.json"
    r = run("plan", "m1-pivot-then-lean", "--seed", "0", "--out", str(plan))
    assert r.returncode == 0, r.stderr
    r = run("execute", str(plan), "--report", str(rep))
    assert r.returncode == 0, r.stdout + r.stderr
    report = json.loads(rep.read_text())
    assert report["outcome"] == "success"
    assert {c["segment"] for c in report["contacts"]} == {0, 1}
    assert abs(math.degrees(report["goal_angle_error"])) < 0.5
