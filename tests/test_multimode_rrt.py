"""Multi-mode planning in the OMPL RRT: the propagator stops at guards and switches modes
(MECHANICS.md section 9, M1; the project's m2 scenario)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from contact_modes.kinematics import initial_state, penetration
from rrt_inhand import PlanningProblem, load_scenario
from rrt_inhand.formats.modegraph import ModeGraph
from rrt_inhand.planning.rrt import RRTPlanner


@pytest.mark.parametrize("robust", [False, True])
def test_m1_mode_sequence_and_transition_angle(robust):
    scn = load_scenario("m1-pivot-then-lean")
    problem = PlanningProblem(scn, robust=robust)
    res = RRTPlanner(seed=2, time_limit=120).solve(problem)
    plan = res.plan
    labels = [seg.mode.label() for seg in plan.segments]
    assert labels == ["cw[v0@table:stick]", "cw[v0@table:slide-, v1@wall:slide-]"]
    # the transition where vertex 1 meets the wall at x = 0.1: 0.2 cos(phi) = 0.1 -> 60 deg
    t_deg = math.degrees(plan.segments[1].steps[0].angle)
    assert t_deg == pytest.approx(60.0, abs=0.2)
    assert plan.final.angle == scn.task.goal_angle
    assert plan.segments[-1].mode.key == scn.task.goal_contacts.key
    # no state in which a vertex penetrates the wall (or the table) beyond 1e-6 m
    for seg in plan.segments:
        for st in seg.steps:
            s = initial_state(scn, angle=st.angle, grasp=st.grasp, mode=seg.mode)
            assert not penetration(scn, s, tol=1e-6)
            v1 = s.vertices_world(scn)[1]
            assert v1[0] <= 0.1 + 1e-6
    # the mode graph holds the transition, with the state where it was taken
    assert len(res.graph) >= 2
    edges = res.graph.transitions()
    assert any(src.key == plan.segments[0].mode.key and dst.key == plan.segments[1].mode.key
               for src, dst, _ in edges)


def test_m2_corner_then_table():
    scn = load_scenario("m2-edge-pivot-onto-table")
    res = RRTPlanner(seed=0, time_limit=120).solve(PlanningProblem(scn))
    segs = res.plan.segments
    assert len(segs) == 2 and len(segs[1].mode.contacts) == 2
    # vertex 1 (0.2 m along the peg) meets the table 0.1 m below the edge: asin(-2/3)
    assert math.degrees(segs[1].steps[0].angle) == pytest.approx(math.degrees(math.asin(-2 / 3)),
                                                                 abs=1e-6)


def test_cli_plan_writes_graph_json_and_graphml(tmp_path):
    for ext in ("json", "graphml"):
        g = tmp_path / f"g.{ext}"
        r = subprocess.run([sys.executable, "-m", "rrt_inhand", "plan", "m2-edge-pivot-onto-table",
                            "--out", str(tmp_path / "p.json"), "--graph", str(g), "--seed", "1",
                            "--time-limit", "120"], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
        graph = ModeGraph.load(g)
        assert len(graph) == 2 and len(graph.transitions()) == 1
    plan = json.loads((tmp_path / "p.json").read_text())
    assert len(plan["segments"]) == 2
    assert np.isfinite(plan["final"]["angle"])
