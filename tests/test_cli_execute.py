"""``rrt-inhand execute``: success, mode broken and fault exit codes; report and render files."""

from __future__ import annotations

import json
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
    rep, html = tmp_path / "r.json", tmp_path / "e.html"
    r = run("execute", str(s1_plans["robust"]), "--true-grasp", "0.058", "0.012",
            "--report", str(rep), "--render", str(html))
    assert r.returncode == 0, r.stderr
    report = json.loads(rep.read_text())
    assert report["outcome"] == "success"
    assert report["max_slip"] < 1e-3  # paper Table I: robust plan, negligible contact slip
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
        assert srv.wait(timeout=30) == 0  # --once: the server exits after the session
    finally:
        srv.kill()
        srv.wait(timeout=5)


def test_cli_robot_server_bad_port_exit_2():
    r = run("robot-server", "--port", "99999")
    assert r.returncode == 2 and "port must be" in r.stderr and "Traceback" not in r.stderr
