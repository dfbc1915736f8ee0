"""Contact-mode enumeration, guards, the mode graph and the multi-mode planner (project issue 4).

Expected numbers come from MECHANICS.md sections 4-6 and 9 (M1) and from hand calculations
written out next to each test.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import networkx as nx
import numpy as np
import pytest

from contact_modes import ContactMode, Corner, CornerContact, Surface, VertexContact, motion_cone
from contact_modes.enumerate import (
    active_contacts,
    classify_modes,
    enumerate_modes,
    mode_cone,
    same_contacts,
)
from contact_modes.geometry import rot
from contact_modes.guards import BREAK, MAKE, project_state, step_to_guard
from contact_modes.kinematics import State, initial_state, step
from rrt_inhand import NoPlanFound, PlanFormatError, PlanningProblem, load_plan, load_scenario
from rrt_inhand.formats.modegraph import ModeGraph, transition_kind
from rrt_inhand.planning.multimode import MultiModePlanner

r = math.radians
LEAN = ContactMode("cw", (VertexContact(0, "table", -1), VertexContact(1, "wall", -1)))
PIVOT = ContactMode("cw", (VertexContact(0, "table", 0),))


def labels(modes):
    return {m.label() for m, _ in modes}


# -- enumeration --------------------------------------------------------------------------------

def test_flat_peg_on_table_active_contacts_and_consistency(s1):
    # The S1 peg lying flat (angle 0, vertex 0 at the origin): vertices 0 and 1 touch the table.
    cfg = (0.0, s1.grasp.position, (0.0, 0.0))
    assert active_contacts(s1, cfg) == [VertexContact(0, "table"), VertexContact(1, "table")]
    by_label = {c.mode.label(): c for c in classify_modes(s1, cfg)}
    assert len(by_label) == 2 * (2 * 3 + 4)  # 2 senses x (2 contacts x 3 slides + 4 pairs)
    # tipping cw about vertex 0 drives vertex 1 into the table (velocity (0, -0.2) m/rad),
    # tipping ccw about vertex 1 drives vertex 0 into it
    for s in ("stick", "slide-", "slide+"):
        assert "v1@table is in contact" in by_label[f"cw[v0@table:{s}]"].reason
        assert "v0@table is in contact" in by_label[f"ccw[v1@table:{s}]"].reason
    # both on one table: parallel normals leave the two-contact EMS undefined
    assert all("degenerate" in c.reason for k, c in by_label.items() if "," in k)
    # mu 0.25: a contact at v0 (r = (-0.06, -0.01) from the grasp) gives torque
    # fy (-0.06 +- 0.25 * 0.01) < 0, never the ccw torque the ccw pivot needs; at v1
    # (r = (0.14, -0.01)) never the cw one. Nothing is feasible.
    assert enumerate_modes(s1, cfg) == []


def test_flat_peg_high_friction_tips_about_vertex0(s1):
    # mu = 1, grasp (0.06, 0.07): a force (fx, fy) at v0 has torque -0.06 fy + 0.07 fx about the
    # grasp, ccw once fx > 6/7 fy: possible sticking, or sliding -1 (friction then pushes +x,
    # force (1, 1)), not sliding +1 (force (-1, 1)). At v1 the cw pivot needs fx < -2 fy: never.
    table = dataclasses.replace(s1.surfaces[0], friction=1.0)
    scn = dataclasses.replace(s1, surfaces=(table,))
    got = dict((m.label(), c) for m, c in enumerate_modes(scn, (0.0, (0.06, 0.07), (0.0, 0.0))))
    assert set(got) == {"ccw[v0@table:stick]", "ccw[v0@table:slide-]"}
    stick, slide = got["ccw[v0@table:stick]"], got["ccw[v0@table:slide-]"]
    # MECHANICS 5: the single sliding cone runs from d(W*) (the stick cone's edge) to slide * t
    assert slide.degrees()[0] == pytest.approx(stick.degrees()[0], abs=1e-6)
    assert slide.degrees()[1] == pytest.approx(180.0, abs=1e-9)  # -t = (-1, 0)


def test_vertex_in_a_wedge(s1):
    # Vertex 0 of the S1 peg (at 60 deg) sits where the table meets a 45 deg ramp (free space
    # y >= 0 and y >= x). Sliding right on the table or down the ramp runs into the other
    # surface; the two surfaces on one vertex cannot both slide (the point would be fixed).
    ramp = Surface("ramp", (0.0, 0.0), (-math.sqrt(0.5), math.sqrt(0.5)), 0.25)
    scn = dataclasses.replace(s1, surfaces=s1.surfaces + (ramp,))
    cfg = (r(60), s1.grasp.position, (0.0, 0.0))
    assert active_contacts(scn, cfg) == [VertexContact(0, "table"), VertexContact(0, "ramp")]
    by_label = {c.mode.label(): c for c in classify_modes(scn, cfg)}
    for rot_ in ("cw", "ccw"):
        assert "no sliding rate" in by_label[f"{rot_}[v0@table:slide+]"].reason
        assert "no sliding rate" in by_label[f"{rot_}[v0@ramp:slide-]"].reason
        for sa in ("slide-", "slide+"):
            for sb in ("slide-", "slide+"):
                assert "against its declared" in by_label[f"{rot_}[v0@table:{sa}, v0@ramp:{sb}]"].reason
    feas = labels(enumerate_modes(scn, cfg))
    assert feas == {"cw[v0@table:stick]", "cw[v0@table:slide-]", "cw[v0@ramp:stick]",
                    "cw[v0@ramp:slide+]"}
    # a sticking vertex does not move, so breaking the other surface there is consistent; the
    # cone is the plain single-contact cone
    c = mode_cone(scn, cfg, ContactMode("cw", (VertexContact(0, "table"),))).cone
    ref = motion_cone(scn, r(60), s1.grasp.position, ContactMode("cw", (VertexContact(0, "table"),)))
    assert c == ref


def test_corner_on_a_face(s3):
    # S3: the box edge touches face 0 of the peg 0.05 m from vertex 0 (MECHANICS 9)
    st = initial_state(s3)
    assert active_contacts(s3, st) == [CornerContact("box-edge", 0, 0.05, 0)]
    feas = labels(enumerate_modes(s3, st))
    assert "cw[box-edge@f0:stick]" in feas
    assert motion_cone(s3, 0.0) == dict(enumerate_modes(s3, st))[s3.mode]


def test_m1_modes_at_the_wall(m1):
    # MECHANICS 9, M1, at 60 deg: vertex 1 is on the wall; pivoting on cw would push it in; the
    # lean mode (both sliding -1) is feasible, nominal and robust
    st = initial_state(m1, r(60))
    assert active_contacts(m1, st) == [VertexContact(0, "table"), VertexContact(1, "wall")]
    res = mode_cone(m1, st, PIVOT)
    assert res.cone is None and "v1@wall is in contact" in res.reason
    for robust in (False, True):
        modes = dict(enumerate_modes(m1, st, robust=robust))
        assert LEAN in modes and PIVOT not in modes
        assert modes[LEAN].width > r(30)
    # off the wall, the pivot's cone is the plain motion cone (section 9: -100.33 .. -11.62)
    assert mode_cone(m1, initial_state(m1, r(70)), PIVOT).cone == motion_cone(m1, r(70))


def test_robust_enumeration_is_a_subset(m1):
    st = initial_state(m1, r(60))
    nom = labels(enumerate_modes(m1, st))
    rob = labels(enumerate_modes(m1, st, robust=True))
    assert rob <= nom and len(rob) >= 2


def test_same_contacts_ignores_order():
    a = ContactMode("cw", (VertexContact(0, "table", -1), VertexContact(1, "wall", -1)))
    b = ContactMode("cw", (VertexContact(1, "wall", -1), VertexContact(0, "table", -1)))
    assert same_contacts(a, b) and a.key != b.key
    assert not same_contacts(a, ContactMode("ccw", b.contacts))


# -- guards -------------------------------------------------------------------------------------

def test_m1_guard_vertex_meets_wall(m1):
    # MECHANICS 9: vertex 1's x is 0.2 cos(phi) with vertex 0 sticking at the origin: it meets the
    # wall x = 0.1 at exactly 60 deg. From 60.5 deg a 1 deg step crosses it after 0.5 deg.
    st = initial_state(m1, r(60.5))
    theta = motion_cone(m1, st.angle).mid
    stp, g = step_to_guard(m1, st, theta, r(1.0))
    assert g is not None and g.kind == MAKE and g.contact == VertexContact(1, "wall")
    assert abs(g.increment - r(0.5)) < 1e-6
    assert abs(g.state.angle - r(60)) < 1e-6
    assert stp.end == g.state
    assert g.state.vertices_world(m1)[1, 0] == pytest.approx(0.1, abs=1e-9)
    # a step that stays clear has no guard and is the plain step
    stp2, g2 = step_to_guard(m1, initial_state(m1, r(62)), theta, r(1.0))
    ref = step(m1, initial_state(m1, r(62)), theta, r(1.0))
    assert g2 is None and stp2.end.angle == ref.end.angle
    assert np.allclose(stp2.end.origin, ref.end.origin, atol=1e-15)


def test_m2_guard_far_end_meets_table():
    # m2: the edge sticks at 0.05 m from vertex 0, so vertex 1 (0.15 m further) meets the table
    # 0.1 m below when 0.15 sin(phi) = -0.1
    scn = load_scenario("m2-edge-pivot-onto-table")
    st = initial_state(scn, r(-41.3))
    theta = motion_cone(scn, st.angle).mid
    _, g = step_to_guard(scn, st, theta, r(1.0))
    assert g is not None and g.contact == VertexContact(1, "table")
    assert abs(g.state.angle - math.asin(-0.1 / 0.15)) < 1e-6


def test_corner_guard_make_and_break(s1):
    # A box edge at polar (0.15 m, 70 deg) from vertex 0: face 0 of the pivoting S1 peg (the line
    # from vertex 0 at angle phi) reaches it at phi = 70 deg, 0.15 m along the face.
    p = (0.15 * math.cos(r(70)), 0.15 * math.sin(r(70)))
    scn = dataclasses.replace(s1, corners=(Corner("edge", p, 0.3),))
    st = initial_state(scn, r(70.6))
    _, g = step_to_guard(scn, st, motion_cone(scn, st.angle).mid, r(1.0))
    assert g is not None and g.kind == MAKE
    assert g.contact.corner == "edge" and g.contact.face == 0
    assert abs(g.state.angle - r(70)) < 1e-6
    assert g.contact.along == pytest.approx(0.15, abs=1e-6)
    # the S3 peg sliding +1 over the edge, cw, 1.5 mm from vertex 0: the edge runs off face 0 at
    # its start (along = 0) after about 0.6 deg (2.6 mm/deg); plain steps 1e-6 rad either side
    # of the guard bracket the crossing
    s3 = load_scenario("s3-edge-pivot")
    mode = ContactMode("cw", (CornerContact("box-edge", 0, 0.0015, 1),))
    st = initial_state(s3, 0.0, mode=mode)
    theta = mode_cone(s3, st, mode).cone.at(0.5)
    stp, g = step_to_guard(s3, st, theta, r(1.0))
    assert g is not None and g.kind == BREAK and g.contact.key == ("corner", "box-edge", 0)
    assert r(0.3) < g.increment < r(0.9)
    assert g.state.mode.contacts[0].along == pytest.approx(0.0, abs=1e-9)
    before = step(s3, st, theta, g.increment - 1e-6).end.mode.contacts[0].along
    after = step(s3, st, theta, g.increment + 1e-6).end.mode.contacts[0].along
    assert before > 0.0 > after


def test_project_state_restores_two_contacts():
    scn = load_scenario("m2-edge-pivot-onto-table")
    mode = ContactMode("cw", (VertexContact(1, "table", -1), CornerContact("box-edge", 0, 0.07, -1)))
    phi = r(-50)
    # exact: along = 0.2 - 0.1 / sin(50 deg); perturb origin and along by ~0.1 mm
    exact_along = 0.2 - 0.1 / math.sin(r(50))
    st = State(phi, scn.grasp.position, (1e-4, -1e-4), mode)
    pr = project_state(scn, st)
    c = pr.mode.contacts[1]
    assert c.along == pytest.approx(exact_along, abs=1e-12)
    v = pr.vertices_world(scn)
    assert v[1, 1] == pytest.approx(-0.1, abs=1e-12)
    q = np.asarray(pr.origin) + rot(phi) @ np.array([c.along, 0.0])
    assert np.allclose(q, [0.0, 0.0], atol=1e-12)
    assert project_state(scn, pr) is pr  # already on the constraints


# -- mode graph ---------------------------------------------------------------------------------

def _graph():
    g = ModeGraph(name="test")
    corner = ContactMode("cw", (CornerContact("box-edge", 0, 0.05, 0),))
    lean = ContactMode("cw", (VertexContact(1, "table", -1), CornerContact("box-edge", 0, 0.05, -1)))
    st = State(r(-41.81), (0.15, 0.0135), (-0.0373, 0.0333), lean)
    g.add_transition(corner, lean, st, reason="v1@table reaches contact")
    g.add_transition(PIVOT, LEAN, State(r(60), (0.06, 0.01), (0.0, 0.0), LEAN))
    g.add_transition(PIVOT, LEAN, State(r(60.1), (0.06, 0.01), (0.0, 0.0), LEAN))
    g.add_transition(LEAN, ContactMode("cw", (VertexContact(0, "table", -1),)), kind="break")
    return g


@pytest.mark.parametrize("suffix", [".json", ".graphml"])
def test_mode_graph_round_trip(tmp_path, suffix):
    g = _graph()
    path = tmp_path / f"modes{suffix}"
    g.save(path)
    h = ModeGraph.load(path)
    assert h == g
    assert set(h.graph.nodes) == {PIVOT.key, LEAN.key} | {m.key for m in g.modes()}
    e = h.graph.edges[PIVOT.key, LEAN.key]
    assert e["kind"] == "make" and e["count"] == 2
    assert [s["angle"] for s in e["states"]] == [r(60), r(60.1)]
    assert h.graph.nodes[LEAN.key]["label"] == "cw[v0@table:slide-, v1@wall:slide-]"
    assert h.graph.graph["scenario"] == "test"
    corner_edge = [d for u, v, d in h.graph.edges(data=True) if u[1][0][0][0] == "corner"][0]
    assert corner_edge["states"][0]["reason"] == "v1@table reaches contact"
    for k, d in h.graph.nodes(data=True):
        assert ContactMode.from_dict(d["mode"]).key == k


def test_graphml_holds_only_strings_and_numbers(tmp_path):
    path = tmp_path / "modes.graphml"
    _graph().save(path)
    raw = nx.read_graphml(path)
    for _, d in list(raw.nodes(data=True)) + [(None, d) for *_, d in raw.edges(data=True)]:
        assert all(isinstance(v, (str, int, float)) for v in d.values())
    assert "cw[v0@table:stick]" in raw.nodes


def test_mode_graph_errors(tmp_path):
    p = tmp_path / "x.json"
    p.write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(PlanFormatError, match="format"):
        ModeGraph.load(p)
    with pytest.raises(PlanFormatError, match="no such"):
        ModeGraph.load(tmp_path / "missing.json")
    assert transition_kind(PIVOT, LEAN) == "make"
    assert transition_kind(LEAN, PIVOT) == "break"
    assert transition_kind(PIVOT, ContactMode("cw", (VertexContact(0, "table", -1),))) == "switch"


# -- multi-mode planner: M1 (MECHANICS section 9) ------------------------------------------------

def _world_gaps(scn, plan) -> np.ndarray:
    """Signed distances (m) of every vertex from every surface at every exported state."""
    pts = [(s.angle, s.grasp, s.gripper_world) for s in plan.steps]
    pts.append((plan.final.angle, plan.final.grasp, plan.final.gripper_world))
    out = []
    for a, g, gw in pts:
        R = rot(a)
        v = np.asarray(gw) - R @ np.asarray(g) + scn.object.vertices_array @ R.T
        out.append([srf.signed_distance(v) for srf in scn.surfaces])
    return np.array(out)  # (states, surfaces, vertices)


@pytest.mark.parametrize("robust", [False, True], ids=["nominal", "robust"])
def test_m1_multimode_plan(m1, robust):
    # MECHANICS 9, M1: v0 sticks from 89 deg until v1 meets the wall at 60 deg; then v0 slides
    # left on the table and v1 down the wall (both -1), cw, to 40 deg. The planner is given only
    # the starting mode.
    res = MultiModePlanner().solve(PlanningProblem(m1, robust=robust))
    plan = res.plan
    assert [seg.mode.key for seg in plan.segments] == [PIVOT.key, LEAN.key]
    (tr,) = res.transitions
    assert tr.kind == "make" and abs(tr.angle_deg - 60.0) <= 0.2
    assert math.degrees(plan.segments[1].steps[0].angle) == pytest.approx(60.0, abs=0.2)
    assert math.degrees(plan.final.angle) == pytest.approx(40.0, abs=1e-9)
    assert plan.robust is robust
    gaps = _world_gaps(m1, plan)
    assert gaps.min() > -1e-9  # no vertex inside the table or the wall
    lean = [i for i, s in enumerate(plan.steps) if s.angle < r(60) - 1e-9]
    assert np.abs(gaps[lean + [len(gaps) - 1], 1, 1]).max() < 1e-9  # v1 stays on the wall
    assert np.abs(gaps[:, 0, 0]).max() < 1e-9  # v0 stays on the table
    assert all(abs(b.angle - a.angle) <= r(1) + 1e-12
               for a, b in zip(plan.steps, plan.steps[1:], strict=False))
    # the graph: two modes, one make edge taken at the transition state
    assert set(res.graph.graph.nodes) == {PIVOT.key, LEAN.key}
    e = res.graph.graph.edges[PIVOT.key, LEAN.key]
    assert e["kind"] == "make" and e["states"][0]["angle"] == pytest.approx(tr.state.angle)
    assert plan.stats["modes"] == [PIVOT.label(), LEAN.label()]


def test_m1_guard_inside_a_step(m1):
    # from 89.3 deg the 1 deg steps straddle 60 deg: the guard ends a step exactly there
    scn = dataclasses.replace(m1, task=dataclasses.replace(m1.task, start_angle=r(89.3)))
    res = MultiModePlanner().solve(PlanningProblem(scn, robust=False))
    (tr,) = res.transitions
    assert tr.trigger == "guard" and abs(tr.state.angle - r(60)) < 1e-6
    last_pivot = res.plan.segments[0].steps[-1]
    assert math.degrees(last_pivot.angle) == pytest.approx(60.3, abs=1e-9)


def test_multimode_reports_no_plan():
    # S1 with mu_e = 0.1 at 90 deg: the pivot's cone is empty (paper Fig. 5) and no other cw
    # mode exists there
    with pytest.raises(NoPlanFound, match="no other mode") as ei:
        MultiModePlanner().solve(PlanningProblem(load_scenario("s1-low-friction")))
    assert ei.value.blocking_angle == pytest.approx(r(90))


def test_multimode_single_mode_scenarios_match_greedy(s1):
    from rrt_inhand import GreedyPlanner

    p = PlanningProblem(s1)
    mm = MultiModePlanner().solve(p).plan
    gr = GreedyPlanner().solve(p)
    assert len(mm.segments) == 1 and len(mm.steps) == len(gr.steps)
    assert mm.final.grasp == pytest.approx(gr.final.grasp, abs=1e-9)


# -- the built-in multi-mode scenario m2 ---------------------------------------------------------

def test_m2_edge_pivot_onto_table_plans(tmp_path):
    scn = load_scenario("m2-edge-pivot-onto-table")
    res = MultiModePlanner().solve(PlanningProblem(scn))
    plan = res.plan
    assert [seg.mode.label() for seg in plan.segments] == [
        "cw[box-edge@f0:stick]", "cw[v1@table:slide-, box-edge@f0:slide-]"]
    (tr,) = res.transitions
    assert tr.trigger == "guard" and abs(tr.state.angle - math.asin(-0.1 / 0.15)) < 1e-6
    assert math.degrees(plan.final.angle) == pytest.approx(-80.0, abs=1e-9)
    gaps = _world_gaps(scn, plan)
    assert gaps.min() > -1e-9
    second = [i for i, s in enumerate(plan.steps) if s.angle < tr.state.angle - 1e-9]
    assert np.abs(gaps[second, 0, 1]).max() < 1e-9  # vertex 1 stays on the table
    # the edge stays on face 0: at every state its distance from the face line is ~0
    for s in plan.steps:
        R = rot(s.angle)
        o = np.asarray(s.gripper_world) - R @ np.asarray(s.grasp)
        q = R.T @ (np.zeros(2) - o)
        assert abs(q[1]) < 1e-9 and 0.0 <= q[0] <= 0.2
    # the plan file keeps both segments and the corner's along at the second segment's start
    plan.save(tmp_path / "m2.json")
    back = load_plan(tmp_path / "m2.json")
    assert [seg.mode for seg in back.segments] == [seg.mode for seg in plan.segments]
    assert back.segments[1].mode.contacts[1].along == pytest.approx(0.05, abs=1e-12)
    res.graph.save(tmp_path / "m2.graphml")
    assert ModeGraph.load(tmp_path / "m2.graphml") == res.graph


# -- CLI ----------------------------------------------------------------------------------------

def _cli(capsys, *args):
    from rrt_inhand.cli import main

    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_modes_json(m1, capsys):
    code, stdout, err = _cli(capsys, "modes", "m1-pivot-then-lean", "--angle-deg", "60", "--json")
    assert code == 0, err
    q = json.loads(stdout)
    assert q["angle_deg"] == 60.0 and q["origin"] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert q["active"] == [{"vertex": 0, "surface": "table", "slide": 0},
                           {"vertex": 1, "surface": "wall", "slide": 0}]
    by = {m["label"]: m for m in q["modes"]}
    lean = by[LEAN.label()]
    ref = motion_cone(m1, r(60), None, LEAN).degrees()
    assert lean["nominal"]["cone_deg"] == pytest.approx(list(ref), abs=1e-5)
    assert lean["robust"]["feasible"] is True
    assert PIVOT.label() not in by
    everything = json.loads(_cli(capsys, "modes", "m1-pivot-then-lean", "--angle-deg", "60",
                                 "--all", "--json")[1])
    piv = {m["label"]: m for m in everything["modes"]}[PIVOT.label()]
    assert piv["nominal"]["feasible"] is False and "wall" in piv["nominal"]["reason"]


def test_cli_modes_table_and_errors(capsys):
    code, out, _ = _cli(capsys, "modes", "m2-edge-pivot-onto-table", "--angle-deg",
                        "-41.8103148957786")
    assert code == 0
    assert "active contacts: v1@table, box-edge@f0 (0.0500 m)" in out
    row = [ln for ln in out.splitlines() if ln.startswith("cw[v1@table:slide-, box-edge@f0:slide-]")]
    assert len(row) == 1 and "[" in row[0]
    code, _, err = _cli(capsys, "modes", "no-such-scenario")
    assert code == 2 and "no-such-scenario" in err


def test_cli_module_runs_modes():
    # the console entry point sees the sub-command too
    out = subprocess.run([sys.executable, "-m", "rrt_inhand", "modes", "s1-single-pivot",
                          "--angle-deg", "70", "--json"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    q = json.loads(out.stdout)
    assert [m["label"] for m in q["modes"]][0] == "cw[v0@table:stick]"
    assert q["modes"][0]["nominal"]["cone_deg"] == pytest.approx([-100.33, -11.62], abs=0.01)
