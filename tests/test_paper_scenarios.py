"""Every expected outcome of MECHANICS.md section 9 (the paper's scenarios in our conventions)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from contact_modes import (
    ContactMode,
    VertexContact,
    linear_motion_cone,
    motion_cone,
    motion_cone_result,
    robust_motion_cone,
    vertex_oracle,
)
from contact_modes.cones import box_vertices, uncertainty_dims
from rrt_inhand import GreedyPlanner, NoPlanFound, PlanningProblem, load_scenario

r = math.radians


def _close(cone, lo_deg, hi_deg, tol=0.01):
    assert cone is not None
    lo, hi = cone.degrees()
    assert lo == pytest.approx(lo_deg, abs=tol) and hi == pytest.approx(hi_deg, abs=tol)


# -- S1: single line pivot (paper Sec. III example, Figs. 3-5) -------------------------------

def test_s1_cone_at_70deg(s1):
    # MECHANICS 9: mu_e = 0.25, phi = 70 -> about -100.33 to -11.62 deg (paper Fig. 4)
    _close(motion_cone(s1, r(70)), -100.33, -11.62)


def test_s1_low_friction_infeasible_at_90deg():
    # paper Fig. 5 and Sec. V-A: mu_e = 0.1 at 90 deg -> empty (the contact slips)
    scn = load_scenario("s1-low-friction")
    res = motion_cone_result(scn, r(90))
    assert res.cone is None
    assert "no translation" in res.reason


def test_s1_nominal_nonempty_over_the_whole_task(s1):
    # MECHANICS 9: mu_e = 0.25 -> nominal cone non-empty for all phi in [60, 90]
    for a in np.arange(60.0, 90.01, 0.25):
        assert motion_cone(s1, r(a)) is not None, a


def test_s1_linear_cone_close_at_70deg(s1):
    # MECHANICS 9: linear cone about (-100.1, -11.6), close to the exact one (minor arc)
    _close(linear_motion_cone(s1, r(70)), -100.14, -11.62)


def test_heavy_variant_linear_cone_flips():
    # paper Fig. 6: m = 0.4, mu_e = 0.5, phi = 70: exact about (-99.5, -10.4), linear about
    # (-10.4, 66.2): it flips to the other side of the shared edge and lifts the object (+y)
    scn = load_scenario("s1-heavy")
    _close(motion_cone(scn, r(70)), -99.54, -10.37)
    lin = linear_motion_cone(scn, r(70))
    _close(lin, -10.37, 66.16)
    assert math.sin(lin.mid) > 0  # its middle direction lifts the peg


def test_s1_robust_nonempty_from_60_to_89(s1):
    # MECHANICS 9: robust (+-3 mm grasp and CoM) non-empty for every phi in [60, 89] at the
    # initial grasp
    assert len(uncertainty_dims(s1)) == 4
    for a in np.arange(60.0, 89.01, 0.25):
        assert robust_motion_cone(s1, r(a)) is not None, a


def test_s1_four_vertex_cones_empty_at_90deg(s1):
    # MECHANICS 9: at exactly 90 deg four of the 16 vertex cones are empty, those with grasp
    # offset (-3, +3) mm
    orc = vertex_oracle(s1)
    lo, hi, st = orc.cones(r(90), s1.grasp.position)
    empty = np.isnan(lo)
    assert empty.sum() == 4
    offs = orc.params.grasp_off[empty]
    np.testing.assert_allclose(offs, np.tile([-0.003, 0.003], (4, 1)), atol=1e-12)
    assert robust_motion_cone(s1, r(90)) is None


def test_s1_robust_cone_narrows_near_60(s1):
    # MECHANICS 9 (computed with the vertex rule): about 0.5 deg wide at the initial grasp at
    # 60 deg; over the whole box it is narrower: the true worst case is 0.31-0.35 deg wide
    # (tests/test_sound_cones.py computes it independently), the sound cone 0.319 deg
    c = robust_motion_cone(s1, r(60), method="vertex")
    assert math.degrees(c.width) == pytest.approx(0.5, abs=0.1)
    sound = robust_motion_cone(s1, r(60))
    assert 0.26 < math.degrees(sound.width) < math.degrees(c.width)


def test_s1_robust_greedy_plan(s1):
    # MECHANICS 9: the robust greedy plan 89 -> 60 succeeds; its cone is ~2.4 deg wide at the end
    # (the 2.4 deg is the vertex rule's; the sound cone there is 1.36 deg wide)
    plan = GreedyPlanner().solve(PlanningProblem(s1, robust_method="vertex"))
    assert plan.robust
    assert math.degrees(plan.final.angle) == pytest.approx(60.0, abs=1e-9)
    assert len(plan.steps) == 29
    last = plan.steps[-1]
    assert math.degrees(last.cone[1] - last.cone[0]) == pytest.approx(2.4, abs=0.3)
    sound = GreedyPlanner().solve(PlanningProblem(s1))
    assert len(sound.steps) == 29 and math.degrees(sound.final.angle) == pytest.approx(60.0)
    last = sound.steps[-1]
    assert 1.0 < math.degrees(last.cone[1] - last.cone[0]) < 2.4


def test_s1_low_friction_greedy_fails_at_90():
    with pytest.raises(NoPlanFound) as ei:
        GreedyPlanner().solve(PlanningProblem(load_scenario("s1-low-friction"), robust=False))
    assert math.degrees(ei.value.blocking_angle) == pytest.approx(90.0)


# -- S2: two-point pivot (paper Fig. 7) -------------------------------------------------------

def test_s2_box_has_five_dimensions(s2):
    # MECHANICS 7: grasp (2) + bottom length (1) + CoM (2) -> 32 vertices
    assert len(uncertainty_dims(s2)) == 5 and len(box_vertices(5)) == 32


def test_s2_empty_near_zero_nonempty_from_19(s2):
    # MECHANICS 9 / paper Sec. V-A: "starting at 0 fails" (a contact separates)
    for a in np.arange(0.0, 10.01, 0.5):
        assert motion_cone(s2, r(a)) is None, a
    for a in np.arange(19.0, 85.01, 0.5):
        assert motion_cone(s2, r(a)) is not None, a


def test_s2_robust_greedy_plan_succeeds_but_only_just(s2):
    # MECHANICS 9 (vertex rule): succeeds with 1 deg steps; with 0.25 deg steps the state at
    # 84.75 deg has an empty robust cone. With the sound cone the 1 deg plan still succeeds and
    # the 0.25 deg one is blocked a step earlier (84.5 deg): the whole box is stricter.
    for method, blocked in (("vertex", 84.75), ("sound", 84.5)):
        plan = GreedyPlanner().solve(PlanningProblem(s2, robust_method=method))
        assert len(plan.steps) == 45 and math.degrees(plan.final.angle) == pytest.approx(85.0)
        with pytest.raises(NoPlanFound) as ei:
            GreedyPlanner().solve(PlanningProblem(s2, step=r(0.25), robust_method=method))
        assert math.degrees(ei.value.blocking_angle) == pytest.approx(blocked, abs=1e-6)


# -- S3: pivot over a box edge (paper Fig. 9) -------------------------------------------------

def test_s3_nominal_greedy_plan(s3):
    plan = GreedyPlanner().solve(PlanningProblem(s3, robust=False))
    assert math.degrees(plan.final.angle) == pytest.approx(-89.0)
    assert len(plan.steps) == 89


# -- M1: pivot, then lean on the wall ----------------------------------------------------------

@pytest.mark.parametrize("robust", [False, True])
def test_m1_greedy_plans_exist_in_both_modes(m1, robust):
    # MECHANICS 9: vertex 0 sticks 89 -> 60 deg; then vertex 0 slides -1 on the table and
    # vertex 1 slides -1 down the wall to 40 deg
    first = dataclasses.replace(m1, task=dataclasses.replace(m1.task, goal_angle=r(60)))
    p1 = GreedyPlanner().solve(PlanningProblem(first, robust=robust))
    # vertex 1 reaches the wall (x = 0.1) exactly at 60 deg: x = 0.2 cos(phi)
    v1 = 0.2 * math.cos(p1.final.angle)
    assert v1 == pytest.approx(0.1, abs=1e-9)
    lean = ContactMode("cw", (VertexContact(0, "table", -1), VertexContact(1, "wall", -1)))
    second = dataclasses.replace(
        m1, mode=lean, grasp=dataclasses.replace(m1.grasp, position=p1.final.grasp),
        task=dataclasses.replace(m1.task, start_angle=r(60), goal_angle=r(40)))
    p2 = GreedyPlanner().solve(PlanningProblem(second, robust=robust))
    assert math.degrees(p2.final.angle) == pytest.approx(40.0)
