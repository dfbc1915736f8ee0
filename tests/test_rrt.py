"""The OMPL kinodynamic RRT with the robust cone as oracle (issue: RRT and plans as files)."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

from contact_modes.kinematics import initial_state, step
from rrt_inhand import GreedyPlanner, NoPlanFound, PlanningProblem, load_scenario
from rrt_inhand.planning.rrt import RRTPlanner, x_to_state


def _check_step_by_step(plan, problem):
    """Every step's direction lies in the cone at its state, every next state is the forward
    kinematics prediction (MECHANICS 6), and the cone stored is the one at that state."""
    scn = problem.scenario
    steps = plan.steps
    state = initial_state(scn)
    assert state.angle == steps[0].angle and state.grasp == steps[0].grasp
    for k, st in enumerate(steps):
        cone = problem.cone(st.angle, st.grasp, plan.segments[0].mode)
        assert cone is not None
        assert (cone.lo, cone.hi) == pytest.approx(st.cone, abs=1e-12)
        theta = math.atan2(st.gripper_delta[1], st.gripper_delta[0])
        assert cone.contains(theta, tol=1e-9), k
        nxt = steps[k + 1] if k + 1 < len(steps) else plan.final
        h = abs(nxt.angle - st.angle)
        assert 0 < h <= math.radians(1.0) + 1e-12
        pred = step(scn, state, theta, h, problem.integrator)
        np.testing.assert_allclose(pred.end.grasp, nxt.grasp, atol=1e-12)
        np.testing.assert_allclose(pred.gripper_delta, st.gripper_delta, atol=1e-12)
        np.testing.assert_allclose(state.gripper, st.gripper_world, atol=1e-12)
        state = pred.end
    assert plan.final.angle == scn.task.goal_angle  # the last increment lands on the goal


@pytest.fixture(scope="module")
def plans():
    out = {}
    for name, robust in (("s1-single-pivot", True), ("s2-two-point", True),
                         ("s3-edge-pivot", False)):
        scn = load_scenario(name)
        problem = PlanningProblem(scn, robust=robust)
        out[name] = (problem, RRTPlanner(seed=3, time_limit=60).solve(problem))
    return out


@pytest.mark.parametrize("name", ["s1-single-pivot", "s2-two-point", "s3-edge-pivot"])
def test_plan_checked_step_by_step(plans, name):
    problem, res = plans[name]
    assert res.plan.robust == problem.robust
    _check_step_by_step(res.plan, problem)


@pytest.mark.parametrize("name", ["s1-single-pivot", "s2-two-point"])
def test_slip_at_most_twice_the_robust_greedy_plan(plans, name):
    problem, res = plans[name]
    greedy = GreedyPlanner().solve(problem)
    # the budget comes from the greedy plan with the search's oracle (the vertex rule)
    search_greedy = GreedyPlanner().solve(problem.for_search())
    assert res.plan.total_slip() <= 2.0 * search_greedy.total_slip() + 1e-12
    assert res.plan.stats["slip_budget_m"] == pytest.approx(2.0 * search_greedy.total_slip())
    # margins: the RRT keeps away from the cone edges, the greedy plan sits on them
    assert res.plan.least_margin() > 0 and abs(greedy.least_margin()) < 1e-6


def test_tree_is_consistent(plans):
    problem, res = plans["s2-two-point"]
    tree, plan = res.tree, res.search_plan  # the tree holds the search's path
    assert tree.vertices.shape[1] == 3 and len(tree.edges) == len(tree.edge_paths)
    # the solution runs from the start vertex to the goal along tree edges
    sol = tree.solution
    np.testing.assert_array_equal(tree.vertices[sol[0]],
                                  [plan.start.angle, *plan.start.grasp])
    assert tree.vertices[sol[-1]][0] == problem.scenario.task.goal_angle
    edges = {tuple(e) for e in tree.edges.tolist()}
    assert all((a, b) in edges for a, b in zip(sol, sol[1:], strict=False))
    # world paths: finite, and the solution's paths join up into the plan's gripper path
    child_path = {int(b): p for (a, b), p in zip(tree.edges, tree.edge_paths, strict=True)}
    joined = np.vstack([child_path[v][:-1] for v in sol[1:]] + [child_path[sol[-1]][-1:]])
    expect = np.array([s.gripper_world for s in plan.steps] + [plan.final.gripper_world])
    np.testing.assert_allclose(joined, expect, atol=1e-12)
    d = tree.to_dict()
    assert set(d) >= {"vertices", "edges", "edge_paths", "edge_modes", "solution"}


def test_goal_grasp_variant_solved_by_rrt_missed_by_greedy():
    scn = load_scenario("s2-goal-grasp")
    problem = PlanningProblem(scn)
    greedy = GreedyPlanner().solve(problem)
    gg = np.array(scn.task.goal_grasp)
    assert np.linalg.norm(np.array(greedy.final.grasp) - gg) > scn.task.goal_grasp_tolerance
    res = RRTPlanner(seed=0, time_limit=60).solve(problem)
    assert np.linalg.norm(np.array(res.plan.final.grasp) - gg) <= scn.task.goal_grasp_tolerance
    assert res.plan.final.angle == scn.task.goal_angle


@pytest.mark.parametrize("algorithm", ["kpiece", "est"])
def test_other_ompl_planners(algorithm):
    scn = load_scenario("s1-single-pivot")
    problem = PlanningProblem(scn)
    res = RRTPlanner(algorithm=algorithm, seed=1, time_limit=60).solve(problem)
    _check_step_by_step(res.plan, problem)
    assert res.plan.stats["planner"] == algorithm


def test_low_friction_no_plan():
    scn = load_scenario("s1-low-friction")
    with pytest.raises(NoPlanFound) as ei:
        RRTPlanner(seed=0, time_limit=5).solve(PlanningProblem(scn, robust=False))
    assert math.degrees(ei.value.blocking_angle) == pytest.approx(90.0)


def test_state_vector_round_trip(s3):
    st = initial_state(s3)
    from rrt_inhand.planning.rrt import state_to_x

    back = x_to_state(state_to_x(st, s3, 0, 0.0), s3, [st.mode])
    assert back == st


def _run(*args):
    return subprocess.run([sys.executable, "-m", "rrt_inhand", *args], capture_output=True,
                          text=True, timeout=300)


def test_cli_same_seed_identical_files_and_exit_3(tmp_path):
    outs = []
    for i in range(2):
        p, c, t = tmp_path / f"p{i}.json", tmp_path / f"w{i}.csv", tmp_path / f"t{i}.json"
        r = _run("plan", "s1-single-pivot", "--out", str(p), "--csv", str(c), "--tree", str(t),
                 "--seed", "5", "--time-limit", "60")
        assert r.returncode == 0, r.stderr
        outs.append((p.read_bytes(), c.read_bytes(), t.read_bytes()))
    assert outs[0] == outs[1]
    r = _run("plan", "s1-low-friction", "--out", str(tmp_path / "x.json"), "--naive")
    assert r.returncode == 3
    assert "90.00 deg" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x.json").exists()
    show = _run("show", str(tmp_path / "p0.json"))
    assert show.returncode == 0 and "in-hand slip mm" in show.stdout


@pytest.mark.parametrize("name", ["s1-single-pivot", "s2-two-point"])
def test_default_plan_slips_at_most_1p1_greedy_with_margin(name):
    """Issue 14: the improved robust RRT plan slips <= 1.1x the robust greedy plan (the
    paper's planner, zero margin) and keeps >= 0.2 deg from every robust cone edge. Reference:
    the greedy planner pulled 0.25 deg inside the cone (an independent computation of the
    per-step least-slip plan with that margin), which the improvement converges to."""
    problem = PlanningProblem(load_scenario(name))
    greedy = GreedyPlanner().solve(problem).total_slip()
    # the reference in the vertex rule's cones (in the sound cone the inset greedy finds no
    # nominal arc point inside S2's 84 deg cone; the search's re-aim does)
    inset = GreedyPlanner(edge_inset=math.radians(0.25)).solve(
        PlanningProblem(problem.scenario, robust_method="vertex")).total_slip()
    for seed in (0, 7):
        plan = RRTPlanner(seed=seed, harden=False).solve(problem).plan
        assert plan.total_slip() <= 1.1 * greedy
        # every direction keeps min(0.25 deg, 0.49 x width) from its sound cone's edges: the
        # sound cone of S2 is only 0.29 deg wide at 85 deg (measured least margin 0.195 deg)
        for st in plan.steps:
            cw = st.cone[1] - st.cone[0]
            assert st.margin >= min(math.radians(0.25), 0.49 * cw) - 1e-9
        assert math.degrees(plan.least_margin()) >= (0.2 if name == "s1-single-pivot" else 0.19)
        # the search (in the sound cone, the default since 2026-12-25; the same slip and
        # margins as with the vertex rule's on both seeds) converged to the 0.25 deg inset greedy
        # plan of the vertex rule; re-aimed into the sound cone it moves by a few tenths of a
        # per cent
        assert plan.total_slip() == pytest.approx(inset, rel=0.01)
        assert plan.stats["improve_converged"] is True
        assert plan.final.angle == problem.scenario.task.goal_angle


def test_margin_zero_reaches_the_greedy_slip():
    problem = PlanningProblem(load_scenario("s1-single-pivot"))
    greedy = GreedyPlanner().solve(problem)
    plan = RRTPlanner(seed=1, margin=0.0, harden=False).solve(problem).plan
    assert plan.total_slip() <= greedy.total_slip() * (1 + 1e-12)
    assert len(plan.steps) == len(greedy.steps)
    _check_step_by_step(plan, problem)


@pytest.fixture(scope="module")
def certified_greedy():
    """Per scenario: the robust greedy plan and the certified greedy reference, the greedy
    plan hardened with zero margin (per step the least-slip direction that also keeps the
    mode open loop for the box points; an independent route to the plan's final stage)."""
    from rrt_inhand.planning.certify import harden

    out = {}
    for name in ("s1-single-pivot", "s2-two-point"):
        problem = PlanningProblem(load_scenario(name))
        greedy = GreedyPlanner().solve(problem)
        out[name] = (problem, greedy, harden(greedy, margin=0.0))
    return out


@pytest.mark.parametrize("name", ["s1-single-pivot", "s2-two-point"])
def test_hardened_default_plan_slip_ratio_and_least_margin(certified_greedy, name):
    """Issue 14 on the default (hardened, certified) plans, seeds 0 and 3. Measured (10 seeds,
    all alike; re-measured after the sound cone's tighter derivative bounds, 2026-12-19, its
    rotated face search, 2026-12-20, and its threshold test and reduced rows, 2026-12-25): S1
    slip / robust greedy 1.0731 at least margin 0.250 deg,
    meeting <= 1.1 and >= 0.2; S2 1.1536 at 0.1659 deg, not meeting them: no certified plan
    can (next test)."""
    from rrt_inhand.planning.certify import certify, harden

    problem, greedy, ref = certified_greedy[name]
    # without a goal grasp the final stage picks every direction anew at the re-integrated
    # state: the plan is the greedy plan hardened with the same margin, whatever the seed
    same = harden(greedy, margin=math.radians(0.25))
    for seed in (0, 3):
        plan = RRTPlanner(seed=seed).solve(problem).plan
        cert = certify(plan, draws=100, seed=5)
        assert cert.certified, cert.first_failure()
        ratio = plan.total_slip() / greedy.total_slip()
        least = math.degrees(plan.least_margin())
        assert plan.total_slip() == pytest.approx(same.total_slip(), rel=1e-9)
        np.testing.assert_allclose([s_.gripper_delta for s_ in plan.steps],
                                   [s_.gripper_delta for s_ in same.steps], rtol=0, atol=1e-12)
        # and it slips at most 0.7 % more than the certified greedy reference (margin 0)
        assert plan.total_slip() <= 1.007 * ref.total_slip()
        if name == "s1-single-pivot":
            assert ratio == pytest.approx(1.0731, abs=5e-4) and ratio <= 1.1
            assert least == pytest.approx(0.25, abs=1e-9)
        else:
            assert ratio == pytest.approx(1.1536, abs=5e-4)
            # the last step starts at 84 deg, where the sound cone is 0.3317 deg wide: its
            # direction sits in the middle, the largest margin that step can have
            last = plan.steps[-1]
            assert least == pytest.approx(math.degrees(last.cone[1] - last.cone[0]) / 2, abs=1e-9)
            assert least == pytest.approx(0.1659, abs=5e-4)
        _check_step_by_step(plan, problem)


def test_s2_target_is_out_of_reach_of_certified_plans(certified_greedy):
    """Why S2 misses 1.1x / 0.2 deg: open loop, the model at box vertex z = (-1, -1, +1, ., .)
    (grasp 3 mm lower and nearer the wall) leads the plan by up to 1.65 deg, and the lower
    edge of its cone there sits up to 1.7 deg inside the sound cone's. A certified plan must
    keep every direction inside it: the least-slip such plan (the greedy plan hardened with
    zero margin; a single step pulled 0.1 / 0.5 / 2 deg further in costs 1.3 / 6.6 / 22 um
    more in total, measured at every 4th step) slips 1.1505x the robust greedy plan, and at its
    last step (84 deg, grasp 0.60 mm further down than the greedy plan's) the sound cone is
    0.333 deg wide, so no direction there has 0.2 deg margin."""
    problem, greedy, ref = certified_greedy["s2-two-point"]
    assert ref.total_slip() / greedy.total_slip() == pytest.approx(1.1505, abs=5e-4)
    assert ref.total_slip() > 1.1 * greedy.total_slip()
    last = ref.steps[-1]
    assert math.degrees(last.angle) == pytest.approx(84.0)
    assert math.degrees(last.cone[1] - last.cone[0]) == pytest.approx(0.3331, abs=5e-4)
    # the greedy plan itself reaches 84 deg with a 0.433 deg sound cone, but is not certified
    g_last = greedy.steps[-1]
    assert math.degrees(g_last.cone[1] - g_last.cone[0]) == pytest.approx(0.4326, abs=5e-4)
    # certification alone (only the box vertices certify always replays, no true-cone margin)
    # demands nearly as much: 1.1431x, the last sound cone 0.3379 deg wide
    from rrt_inhand.planning.certify import harden

    bare = harden(greedy, draws=0, margin=0.0, true_margin=1e-9)
    assert bare.total_slip() / greedy.total_slip() == pytest.approx(1.1431, abs=5e-4)
    b_last = bare.steps[-1]
    assert math.degrees(b_last.cone[1] - b_last.cone[0]) == pytest.approx(0.3379, abs=5e-4)
    # on S1 the same reference stays within the target: 1.0659x
    _, g1, ref1 = certified_greedy["s1-single-pivot"]
    assert ref1.total_slip() / g1.total_slip() == pytest.approx(1.0659, abs=5e-4)


def test_margin_zero_reaches_the_certified_greedy_slip(certified_greedy):
    """``--margin-deg 0`` with hardening: the certified greedy reference exactly (S1)."""
    problem, _, ref = certified_greedy["s1-single-pivot"]
    plan = RRTPlanner(seed=2, margin=0.0).solve(problem).plan
    assert plan.total_slip() == pytest.approx(ref.total_slip(), rel=1e-9)


def test_margin_is_validated():
    for bad in (-1e-3, math.radians(45.0), math.nan):
        with pytest.raises(ValueError, match="margin"):
            RRTPlanner(margin=bad)


def test_progress_reports_iterations_states_slip_and_time_left():
    calls = []
    problem = PlanningProblem(load_scenario("s2-two-point"))
    RRTPlanner(seed=0).solve(problem, progress=lambda i, n, detail="": calls.append((i, n, detail)))
    assert len(calls) >= 2
    i, n, detail = calls[0]
    assert n == 0 and "states explored" in detail and "s left" in detail
    i, n, detail = calls[-1]
    assert i == n > 0 and detail.startswith("done: slip") and "least margin" in detail
    assert any("best slip" in d and "mm" in d for _, _, d in calls)
    # the final stage reports its steps: S2 has 45 steps and 2^5 box vertices
    hard = [d for _, _, d in calls if "harden over 32 box points" in d]
    assert hard and "step 45/45" in hard[-1]
    assert f"slip {calls[-1][2].split('slip ')[1].split(' mm')[0]} mm" in hard[-1]


def test_cli_margin_deg_option(tmp_path):
    out = tmp_path / "p.json"
    r = _run("plan", "s1-single-pivot", "--out", str(out), "--margin-deg", "45")
    assert r.returncode == 2 and "--margin-deg" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
    r = _run("plan", "s1-single-pivot", "--out", str(out), "--margin-deg", "0.5", "--seed", "2")
    assert r.returncode == 0, r.stderr
    import json

    plan = json.loads(out.read_text())
    assert plan["stats"]["margin_deg"] == 0.5
    assert plan["stats"]["least_margin_deg"] >= 0.5 - 1e-9


def test_one_robust_oracle_for_every_planner(s1):
    """PlanningProblem.cone, the RRT's model and the multi-mode planners all go through
    planning.problem.robust_cone / robust_arg (one place to switch the robust method)."""
    from contact_modes import vertex_oracle
    from rrt_inhand.planning.kino import KinoModel
    from rrt_inhand.planning.problem import DEFAULT_ROBUST_METHOD, robust_cone

    st = initial_state(s1)
    for method in ("sound", "vertex", "box"):
        problem = PlanningProblem(s1, robust_method=method)
        ref = robust_cone(s1, st.angle, st.grasp, st.mode, method)
        got = problem.cone(st.angle, st.grasp, st.mode)
        assert (got.lo, got.hi) == (ref.lo, ref.hi) and problem.robust_arg == method
        model = KinoModel(problem, False, 1.0, 0.0)
        assert model.cone(model.x0) == (ref.lo, ref.hi)
    # the vertex method is paper eq. 13, computed here directly from the oracle; the default
    # is the sound cone, the search's oracle too unless asked for the vertex rule
    direct = vertex_oracle(s1, st.mode).intersection(st.angle, st.grasp).cone
    ref = robust_cone(s1, st.angle, st.grasp, st.mode, "vertex")
    assert (direct.lo, direct.hi) == (ref.lo, ref.hi)
    assert DEFAULT_ROBUST_METHOD == "sound" and PlanningProblem(s1).for_search().robust_method \
        == "sound"
    assert PlanningProblem(s1, search_method="vertex").for_search().robust_method == "vertex"
    assert PlanningProblem(s1, robust=False).robust_arg is False
    with pytest.raises(ValueError, match="robust_method"):
        PlanningProblem(s1, robust_method="nope")
