"""The MuJoCo robot: model, pad limit surface, pivot execution, wrong estimates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from executor_cases import S1, lift_plan, pivot_plan, s1

from rrt_inhand.errors import ScenarioError
from rrt_inhand.execution import StartPose, execute

pytest.importorskip("mujoco")
from rrt_inhand.execution.sim import (  # noqa: E402
    SimDriver,
    SimOptions,
    SimWorld,
    build_mjcf,
    limit_surface_value,
)

pytestmark = pytest.mark.mujoco
FAST = {"timestep": 0.001}  # the tests' time step (0.5 ms is the default)


def test_model_grips_with_the_grip_force_and_preloads_the_contact():
    plan = pivot_plan(S1, 85, 80)
    st = plan["start"]
    drv = SimDriver(SimOptions(**FAST))
    state = drv.connect(S1, StartPose(st["angle"], tuple(st["grasp"]),
                                      tuple(st["gripper_world"])))
    w = drv.world
    assert w.pad_normal_forces() == pytest.approx([20.0, 20.0], rel=1e-3)
    assert drv.preload_reached >= 0.85 * 16.0 and drv.preload_travel < 1e-3
    # The robot frame starts where the plan starts; the object sits at the planned pose.
    assert math.dist(state.p_world_gripper, st["gripper_world"]) < 1e-5
    assert state.obj.angle == pytest.approx(st["angle"], abs=1e-4)
    assert math.dist(state.obj.grasp, st["grasp"]) < 2e-5
    assert state.env_normal_force >= 0.85 * 16.0
    xml = build_mjcf(S1, StartPose(st["angle"], tuple(st["grasp"]), tuple(st["gripper_world"])))
    for attr in ('cone="elliptic"', 'solver="Newton"', 'integrator="implicitfast"',
                 'noslip_iterations="100"', 'condim="4"', 'solref="0.002 1"',
                 'solimp="0.95 0.99 0.001"', 'friction="0.4 0.4 0.0024 0 0"',
                 'gravity="0 -9.81 0"'):
        assert attr in xml


@pytest.mark.parametrize("direction", [
    (1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, -1.0),
    (1.0, 1.0, 0.01), (-1.0, 0.3, -0.05), (0.3, -1.0, 0.08),
], ids=["fx", "-fy", "mz", "-mz", "fx+fy+mz", "mixed2", "mixed3"])
def test_pads_stick_inside_the_limit_surface_and_slip_outside(direction):
    """Paper eq. 1 with F = fingers mu_g N_g: a grasp wrench at 90% of the ellipsoid holds, at
    110% the object slips (gravity off, no environment, palm held)."""
    sc = s1()
    sc["surfaces"] = []
    sc["mode"]["contacts"] = []  # no environment: the mode names no contacts
    start = StartPose(math.radians(70.0), (0.06, 0.01), (0.0, 0.1))
    moved = {}
    for scale in (0.9, 1.1):
        w = SimWorld(sc, start, SimOptions(gravity=False, **FAST))
        w.advance(0.02)
        u = np.asarray(direction)
        wrench = scale * u / limit_surface_value(u, w.spec.grasp.tau())
        assert limit_surface_value(wrench, w.spec.grasp.tau()) == pytest.approx(scale)
        g0, a0 = w.grasp(), w.object_pose()[0]
        w.set_object_wrench(wrench)
        w.advance(0.2)
        moved[scale] = (float(np.linalg.norm(w.grasp() - g0)), abs(w.object_pose()[0] - a0))
    assert moved[0.9][0] < 1e-7 and moved[0.9][1] < 1e-6
    assert moved[1.1][0] > 1e-5 or moved[1.1][1] > 0.05


def test_s1_pivot_executes_as_planned():
    plan = pivot_plan(S1, 85, 65)
    report = execute(plan, None, SimDriver(SimOptions(**FAST)))
    assert report.outcome == "success", report.reason
    (contact,) = report.contacts
    assert contact.label == "vertex 0 on table" and contact.slide == 0
    assert contact.max_slip < 2e-5 and contact.max_gap < 2e-5
    assert abs(report.angle_error) < math.radians(0.05)
    assert report.grasp_error < 2e-5
    # The in-hand slip the mechanics predicted (about 1.6 mm) happened, within 3 %.
    np.testing.assert_allclose(report.in_hand_slip, report.planned_in_hand_slip, rtol=0.03)
    assert np.linalg.norm(report.planned_in_hand_slip) > 1e-3
    assert report.max_tracking_error < 2e-5 and report.realtime_factor > 1.0


def test_low_true_friction_breaks_the_mode_by_sliding():
    plan = pivot_plan(S1, 85, 65)
    report = execute(plan, None, SimDriver(SimOptions(true_friction={"table": 0.05}, **FAST)))
    assert report.outcome == "mode_broken"
    assert "vertex 0 on table slipped" in report.reason
    assert report.setpoints_sent < report.setpoints_total
    assert report.max_slip > 1e-3


def test_lifting_breaks_the_mode_by_separation():
    report = execute(lift_plan(S1, 85.0), None, SimDriver(SimOptions(**FAST)), check=False)
    assert report.outcome == "mode_broken" and "separated" in report.reason
    assert report.max_gap > 5e-4


def test_wrong_grasp_estimate_still_runs_and_reports_the_difference():
    plan = pivot_plan(S1, 85, 65)
    true_grasp = (0.063, 0.01)
    report = execute(plan, None, SimDriver(SimOptions(true_grasp=true_grasp, **FAST)),
                     stop_on_mode_broken=False)
    assert report.start_grasp == pytest.approx(true_grasp, abs=2e-5)
    assert report.grasp_error > 2e-3  # the object ends 3 mm off the plan's final grasp
    # the mode holds but the end misses the task (measured: 0.93 deg off, tolerance 0.5 deg)
    assert report.outcome == "task_missed" and "from the task's goal" in report.reason
    assert abs(report.goal_angle_error) > report.goal_angle_tolerance == math.radians(0.5)


def test_convex_mesh_objects_and_corners_build():
    sc = {
        "name": "pentagon-on-corner",
        "object": {"vertices": [[0, 0], [0.1, 0], [0.12, 0.04], [0.05, 0.08], [-0.02, 0.04]],
                   "mass": 0.1, "com": [0.05, 0.03]},
        "grasp": {"position": [0.05, 0.03], "friction": 0.4, "force": 20.0,
                  "patch_radius": 0.01, "fingers": 2},
        "corners": [{"name": "edge", "point": [0.05, 0.0], "friction": 0.3}],
        "mode": {"rotation": "cw", "contacts": [{"corner": "edge", "face": 0, "along": 0.05,
                                                 "slide": 0}]},
        "task": {"start_angle_deg": 0.0, "goal_angle_deg": -30.0},
    }
    start = StartPose(0.0, (0.05, 0.03), (0.05, 0.03))
    xml = build_mjcf(sc, start)
    assert 'type="mesh"' in xml and 'name="corner:edge"' in xml
    drv = SimDriver(SimOptions(preload_force=5.0, **FAST))
    state = drv.connect(sc, start)
    assert state.env_normal_force >= 5.0
    assert abs(state.obj.angle) < 1e-3 and math.dist(state.obj.grasp, (0.05, 0.03)) < 1e-4


@pytest.mark.parametrize("shifted", [False, True])
def test_a_longer_true_peg_is_seated_on_its_contacts_by_object_shift(shifted):
    """S2 with vertex 1 at x + 2 mm (the campaign's vertex draw): at the plan's start (40 deg)
    the object touches floor and wall only when shifted by -2 mm cos(40 deg) along x, the
    shift ``campaign._object_shift`` computes (both origins solved on the start contacts)."""
    from contact_modes.geometry import rot
    from contact_modes.kinematics import initial_state
    from rrt_inhand import load_scenario
    from rrt_inhand.experiments.campaign import sim_parameters
    from rrt_inhand.formats.scenario import scenario_to_dict

    sc = load_scenario("s2-two-point")
    st = initial_state(sc)
    g = np.asarray(st.origin) + rot(st.angle) @ np.asarray(st.grasp)
    start = {"angle": st.angle, "grasp": list(st.grasp), "gripper_world": g.tolist()}
    opts, true_scn, _ = sim_parameters(scenario_to_dict(sc), start, (0.0, 0.0, 1.0, 0.0, 0.0))
    assert opts["object_shift"] == pytest.approx((-0.002 * math.cos(math.radians(40)), 0.0),
                                                 abs=1e-12)
    kw = {"object_shift": opts["object_shift"]} if shifted else {}
    drv = SimDriver(SimOptions(preload_force=5.0, **kw, **FAST))
    state = drv.connect(true_scn, StartPose(st.angle, tuple(st.grasp), tuple(g)))
    R = rot(state.obj.angle)
    v1 = np.asarray(state.obj.p_world_obj) + R @ np.array(true_scn["object"]["vertices"][1])
    wall = sc.surface("wall")
    gap = float(np.asarray(wall.normal) @ (v1 - np.asarray(wall.point)))
    assert abs(gap) < 1e-4  # MuJoCo resolves a penetration either way ...
    if shifted:  # ... but only the seated peg starts at the planned angle and grasp
        assert abs(math.degrees(state.obj.angle) - 40.0) < 0.01
        assert math.dist(state.obj.grasp, st.grasp) < 2e-5
    else:  # the plan's pose puts the longer peg 1.5 mm into the wall: pushed out, it turns
        # by about 1 deg and moves about 1 mm in the hand before the plan starts (measured)
        assert abs(math.degrees(state.obj.angle) - 40.0) > 0.5
        assert math.dist(state.obj.grasp, st.grasp) > 5e-4


def test_non_convex_objects_and_unknown_friction_names_are_rejected():
    sc = s1()
    sc["object"]["vertices"] = [[0, 0], [0.2, 0], [0.1, 0.02], [0.2, 0.08], [0, 0.08]]
    with pytest.raises(ScenarioError, match="convex"):
        build_mjcf(sc, StartPose(1.5, (0.06, 0.01), (0.0, 0.06)))
    with pytest.raises(ScenarioError, match="true_friction"):
        build_mjcf(S1, StartPose(1.5, (0.06, 0.01), (0.0, 0.06)),
                   SimOptions(true_friction={"floor": 0.1}))


def test_paper_table_i_robust_plan_holds_where_the_naive_one_slips():
    """S1 greedy plans (MECHANICS 8) with the true grasp 2 mm off in x and y: the robust plan
    keeps the vertex stuck (ARCHITECTURE: under 0.1 mm), the naive one slides millimetres."""
    from rrt_inhand import GreedyPlanner, PlanningProblem, load_scenario

    scn = load_scenario("s1-single-pivot")
    results = {}
    for robust in (True, False):
        plan = GreedyPlanner().solve(PlanningProblem(scn, robust=robust))
        g = plan.start.grasp
        opts = SimOptions(true_grasp=(g[0] + 0.002, g[1] + 0.002), **FAST)
        results[robust] = execute(plan, scn, SimDriver(opts))
    # the robust plan keeps the contact, not the angle: 0.98 deg short of the goal (tolerance
    # 0.5 deg), so the task is missed although the mode held (Table I judges the slip only)
    assert results[True].outcome == "task_missed" and results[True].max_slip < 1e-4
    assert results[False].outcome == "mode_broken" and results[False].max_slip > 1e-3
    assert "vertex 0 on table slipped" in results[False].reason


@pytest.mark.parametrize("as_value", [False, True], ids=["table", "Scenario"])
def test_corner_box_follows_the_rotation_sense_for_any_scenario_input(as_value):
    """The corner box leaves free the side the face sweeps into: with the face direction e
    (world x here) and half-size h it sits at pc - h n - h e for cw and pc - h n + h e for ccw.
    Before the one scenario model, a Scenario value was always placed as cw."""
    import re

    from rrt_inhand.formats.scenario import scenario_from_dict

    base = {
        "name": "bar-on-corner",
        "object": {"vertices": [[0, 0], [0.2, 0], [0.2, 0.03], [0, 0.03]], "mass": 0.1,
                   "com": [0.1, 0.015]},
        "grasp": {"position": [0.15, 0.015], "friction": 0.4, "force": 20.0},
        "corners": [{"name": "edge", "point": [0.0, 0.0], "friction": 0.3}],
        "mode": {"rotation": "cw", "contacts": [{"corner": "edge", "face": 0, "along": 0.05,
                                                 "slide": 0}]},
        "task": {"start_angle_deg": 0.0, "goal_angle_deg": -30.0},
    }
    h = SimOptions().corner_size
    start = StartPose(0.0, (0.15, 0.015), (0.1, 0.015))
    centres = {}
    for rotation in ("cw", "ccw"):
        d = dict(base, mode=dict(base["mode"], rotation=rotation))
        xml = build_mjcf(scenario_from_dict(d) if as_value else d, start)
        pos = re.search(r'name="corner:edge" type="box" pos="([^"]+)"', xml).group(1)
        centres[rotation] = np.array([float(x) for x in pos.split()])
    # face 0 of the bar lies on the corner: inward normal n = (0, 1), direction e = (1, 0)
    assert centres["cw"][:2] == pytest.approx([-h, -h], abs=1e-9)
    assert centres["ccw"][:2] == pytest.approx([h, -h], abs=1e-9)
