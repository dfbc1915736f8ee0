"""``certify``: worst-case margins over the whole box and open-loop rollouts (issue 11)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from contact_modes import motion_cone
from contact_modes.cones import ConeOracle
from contact_modes.uncertainty import box_dims, scenario_at
from rrt_inhand.cli import main
from rrt_inhand.formats.plan import plan_from_dict
from rrt_inhand.planning.certify import certify, harden, rollout
from rrt_inhand.planning.greedy import GreedyPlanner
from rrt_inhand.planning.problem import PlanningProblem
from rrt_inhand.planning.rrt import RRTPlanner


@pytest.fixture(scope="module")
def s1_rrt(s1):
    return RRTPlanner(seed=0, harden=False).solve(PlanningProblem(s1)).plan


@pytest.fixture(scope="module")
def s1_hard(s1):
    return RRTPlanner(seed=0).solve(PlanningProblem(s1)).plan  # hardened by default


def test_default_plan_is_hardened_and_no_harden_plan_is_only_re_aimed(s1_rrt, s1_hard):
    assert s1_hard.stats["hardened"]["points"] == 16  # the 2^4 box vertices
    assert s1_rrt.stats["hardened"]["points"] == 0  # only re-aimed into the sound cone
    # both lie in the sound robust cone with the planner's margin at every planned state
    for plan in (s1_rrt, s1_hard):
        assert min(m.margin for m in certify(plan, draws=0).steps) >= math.radians(0.25) - 1e-9
    assert harden(s1_rrt) is not None


def test_scenario_at_a_box_point_gives_that_points_cone(s2):
    # independent path: the oracle evaluates box points in the kernel from the nominal
    # scenario; scenario_at builds the certain scenario there and the nominal cone of it
    rng = np.random.default_rng(3)
    a = math.radians(60.0)
    for z in rng.uniform(-1, 1, size=(5, box_dims(s2))):
        true, off = scenario_at(s2, z)
        g = (s2.grasp.position[0] + off[0], s2.grasp.position[1] + off[1])
        lo, hi, _ = ConeOracle(s2, s2.mode, z[None, :]).cones(a, s2.grasp.position)
        c = motion_cone(true, a, g)
        assert c.lo == pytest.approx(lo[0], abs=1e-12) and c.hi == pytest.approx(hi[0], abs=1e-12)


def test_nominal_rollout_reproduces_the_plan(s1_hard):
    # with the true parameters equal to the nominal ones, replaying the gripper motions ends
    # where the plan says (the plan's states are the model's predictions)
    r = rollout(s1_hard, np.zeros(box_dims(s1_hard.scenario)), "nominal")
    assert r.ok
    assert r.final_angle == pytest.approx(s1_hard.final.angle, abs=1e-6)


def test_hardened_rrt_plan_is_certified_with_independent_draws(s1_hard, s1_rrt):
    cert = certify(s1_hard, draws=100, seed=0)
    assert cert.certified, cert.first_failure()
    assert len(cert.rollouts) == 16 + 100
    # every step keeps a positive margin in the robust cone at its planned state
    assert cert.least_margin > math.radians(0.1)
    assert all(r.worst_margin > 0 for r in cert.rollouts)
    # the same angles, one step per planned step; in-hand slip changed by a few per cent
    # (measured 1.043 -> 1.074 times the robust greedy plan's on S1)
    assert [s.angle for s in s1_hard.steps] == pytest.approx([s.angle for s in s1_rrt.steps])
    assert s1_hard.total_slip() == pytest.approx(s1_rrt.total_slip(), rel=0.1)


def test_unhardened_plan_breaks_open_loop_at_a_box_vertex(s1_rrt):
    # measured: at the vertex z = -1 (grasp and CoM 3 mm off) the object lags the plan by
    # ~1.1 deg after 19 steps and the direction leaves that model's cone by ~0.15 deg
    cert = certify(s1_rrt, draws=0)
    assert not cert.certified and all(s.ok for s in cert.steps)
    bad = [r for r in cert.rollouts if not r.ok]
    assert bad and all(r.kind == "vertex" for r in bad)
    assert "box point z = (-1.000, -1.000, -1.000, -1.000)" in cert.first_failure()


def test_greedy_plan_sits_on_the_cone_edge_and_is_not_certified(s1):
    plan = GreedyPlanner().solve(PlanningProblem(s1))
    cert = certify(plan, draws=0)
    assert not cert.certified
    assert abs(cert.least_margin) < 1e-9  # MECHANICS 8: the least-slip choice is on an edge
    assert "edge" in cert.first_failure()


def _turned(plan, k: int, beyond: float) -> dict:
    d = plan.to_dict()
    steps = [s for seg in d["segments"] for s in seg["steps"]]
    s = steps[k]
    length = math.hypot(*s["gripper_delta"])
    # beyond the upper edge of the robust cone (the default method) at the step's state
    cone = PlanningProblem(plan.scenario).cone(s["angle"], s["grasp"], plan.segments[0].mode)
    theta = cone.hi + beyond
    s["gripper_delta"] = [length * math.cos(theta), length * math.sin(theta)]
    # keep gripper_world the running sum of the deltas
    p = np.array(steps[0]["gripper_world"])
    for st in steps:
        st["gripper_world"] = p.tolist()
        p = p + np.array(st["gripper_delta"])
    d["final"]["gripper_world"] = p.tolist()
    return d


def test_cli_certifies_the_plan_and_rejects_a_step_turned_out_of_its_cone(tmp_path, s1_hard,
                                                                          capsys):
    good = tmp_path / "good.json"
    s1_hard.save(good)
    assert main(["certify", str(good), "--draws", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["certified"] is True and out["rollouts"]["count"] == 36
    assert out["least_margin_deg"] == pytest.approx(
        math.degrees(min(s.margin for s in s1_hard.steps)), abs=1e-9)
    bad = tmp_path / "bad.json"
    d = _turned(s1_hard, 7, math.radians(0.3))
    plan_from_dict(d)  # still a valid plan file
    bad.write_text(json.dumps(d))
    assert main(["certify", str(bad), "--draws", "0"]) == 3
    err = capsys.readouterr().err
    assert "not certified: step 7" in err and "0.300 deg outside the robust cone" in err


def test_certify_bad_input(tmp_path, capsys):
    p = tmp_path / "p.json"
    p.write_text('{"format": "rrt-inhand-plan", "version": 2}')
    assert main(["certify", str(p)]) == 2
    assert "version" in capsys.readouterr().err
    assert main(["certify", str(p), "--draws", "-1"]) == 2
