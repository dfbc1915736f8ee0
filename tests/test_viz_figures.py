"""Paper-style figures (viz.figures): the drawn cones, arcs and paths are the computed ones, read
back from the plotted artists, and the rendered pictures are not blank."""

from __future__ import annotations

import math

import matplotlib.image as mpimg
import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.patches import Wedge

from contact_modes import Cone, linear_motion_cone, motion_cone, robust_motion_cone, rot, vertex_oracle
from rrt_inhand import GreedyPlanner, PlanningProblem, load_scenario
from viz import figures as F

DEG = math.pi / 180.0


@pytest.fixture(scope="module")
def heavy():
    return load_scenario("s1-heavy")


@pytest.fixture(scope="module")
def low_friction():
    return load_scenario("s1-low-friction")


@pytest.fixture(scope="module")
def s2_plan(s2):
    return GreedyPlanner().solve(PlanningProblem(s2))


def wedge(fig: Figure, gid: str) -> tuple[float, float]:
    w = F.find_artist(fig, gid)
    assert isinstance(w, Wedge)
    return w.theta1, w.theta2


def same_angle_deg(a, b, tol=1e-9) -> bool:
    d = (np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0
    return bool(np.all(np.abs(d) <= tol))


def picture(fig: Figure, tmp_path, name: str) -> np.ndarray:
    path = F.save_figure(fig, tmp_path / f"{name}.png", dpi=50)
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    return mpimg.imread(path)[..., :3]


def ink(img: np.ndarray) -> tuple[float, float]:
    """Fraction of non-white pixels, and the pixel standard deviation."""
    return float(np.mean(np.any(img < 0.97, axis=-1))), float(img.std())


# ------------------------------------------------------------------------------------------
# motion space: exact and linear wedges (paper Figs. 4b, 6b)
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, angle_deg, grasp", [
    ("s1-single-pivot", 70.0, None),
    ("s1-single-pivot", 75.0, (0.062, 0.012)),
    ("s1-heavy", 70.0, None),
    ("s2-two-point", 60.0, None),
])
def test_motion_wedges_are_the_computed_cones(name, angle_deg, grasp):
    scn = load_scenario(name)
    a = angle_deg * DEG
    fig = F.motion(scn, a, grasp)
    exact, lin = motion_cone(scn, a, grasp), linear_motion_cone(scn, a, grasp)
    assert wedge(fig, "exact-cone") == pytest.approx(exact.degrees(), abs=1e-9)
    assert wedge(fig, "linear-cone") == pytest.approx(lin.degrees(), abs=1e-9)
    # every drawn direction of an admissible arc point lies in the drawn exact wedge
    x, y = F.find_artist(fig, "arc-directions").get_data()
    lo, hi = (math.radians(v) for v in wedge(fig, "exact-cone"))
    c = Cone(lo, hi)
    assert len(x) > 100
    assert all(c.contains(math.atan2(v, u), tol=1e-9) for u, v in zip(x, y, strict=True))
    assert F.find_artists(fig, "wms") and F.find_artists(fig, "ems")


def test_heavy_linear_wedge_flips_to_the_lifting_side(heavy, s1):
    # MECHANICS 9 / paper Fig. 6: exact about (-99.5, -10.4), linear about (-10.4, 66.2)
    fig = F.motion(heavy, 70 * DEG)
    ex, li = wedge(fig, "exact-cone"), wedge(fig, "linear-cone")
    assert ex == pytest.approx((-99.5, -10.4), abs=0.1)
    assert li == pytest.approx((-10.4, 66.2), abs=0.1)
    assert li[0] == pytest.approx(ex[1], abs=1e-6)  # the shared edge
    assert 0.0 < li[1] < 180.0  # directions with positive y: lifting the object
    # the light S1 at the same angle: linear close to exact (a minor arc)
    fig1 = F.motion(s1, 70 * DEG)
    assert wedge(fig1, "linear-cone") == pytest.approx(wedge(fig1, "exact-cone"), abs=0.3)


def test_motion_empty_cone_draws_no_wedge(low_friction):
    fig = F.motion(low_friction, 90 * DEG)  # paper Fig. 5
    assert F.find_artists(fig, "exact-cone") == [] and F.find_artists(fig, "linear-cone") == []
    titles = " ".join(ax.get_title() for ax in fig.axes)
    assert "∅" in titles and "no admissible" in titles


# ------------------------------------------------------------------------------------------
# wrench space (paper Figs. 4a, 5a, 6a)
# ------------------------------------------------------------------------------------------

def arc_points(fig: Figure, gid: str) -> np.ndarray:
    return np.concatenate([np.column_stack(ln.get_data_3d()) for ln in F.find_artists(fig, gid)])


@pytest.mark.parametrize("name, angle_deg", [("s1-single-pivot", 70.0), ("s1-heavy", 70.0),
                                             ("s1-low-friction", 90.0), ("s2-two-point", 60.0)])
def test_wrench_arc_lies_on_the_limit_surface_and_in_ws(name, angle_deg):
    from contact_modes.kinematics import ArcSolver

    scn = load_scenario(name)
    a = angle_deg * DEG
    sol = ArcSolver(scn, a, scn.grasp.position, scn.mode)
    G, w1, w2, e = sol.L
    fig = F.wrench(scn, a)
    g_line = np.column_stack(F.find_artist(fig, "gravity").get_data_3d())
    assert g_line[0] == pytest.approx([0, 0, 0]) and g_line[-1] == pytest.approx(G)
    assert G[1] == pytest.approx(-scn.object.mass * 9.81)
    for k, w in ((1, w1), (2, w2)):
        ray = np.column_stack(F.find_artist(fig, f"ray-w{k}").get_data_3d())
        assert ray[0] == pytest.approx(G)
        assert np.sum(ray[-1] ** 2 / sol.tau) == pytest.approx(1.0, abs=1e-9)  # ends on the LS
        d = ray[-1] - G
        assert np.linalg.norm(np.cross(d, w)) < 1e-9 * np.linalg.norm(d) * np.linalg.norm(w) + 1e-12
    segs = {gid: F.find_artists(fig, gid) for gid in ("ws-ls-arc", "ws-ls-arc-inadmissible")}
    pts = np.concatenate([arc_points(fig, g) for g, s in segs.items() if s])
    assert np.sum(pts ** 2 / sol.tau, axis=1) == pytest.approx(np.ones(len(pts)), abs=1e-9)
    A = np.column_stack([w1, w2])
    t, *_ = np.linalg.lstsq(A, (pts - G).T, rcond=None)
    assert np.abs(A @ t - (pts - G).T).max() < 1e-9  # in the plane of WS
    assert t.min() > -1e-9  # inside the friction cone: t >= 0
    if segs["ws-ls-arc"]:
        assert np.all(e[2] * arc_points(fig, "ws-ls-arc")[:, 2] >= -1e-12)
    if segs["ws-ls-arc-inadmissible"]:
        assert np.all(e[2] * arc_points(fig, "ws-ls-arc-inadmissible")[:, 2] <= 1e-12)
    # the cone is empty exactly when no admissible arc is drawn (paper Fig. 5)
    assert bool(segs["ws-ls-arc"]) == (motion_cone(scn, a) is not None)


# ------------------------------------------------------------------------------------------
# robust cone (paper Fig. 7b, c)
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, angle_deg", [("s2-two-point", 60.0), ("s1-single-pivot", 70.0),
                                             ("s1-single-pivot", 90.0)])
def test_robust_wedges_are_the_vertex_cones_and_their_intersection(name, angle_deg):
    scn = load_scenario(name)
    a = angle_deg * DEG
    fig = F.robust(scn, a)
    lo, hi, _ = vertex_oracle(scn).cones(a, scn.grasp.position)
    ok = np.isfinite(lo)
    for i in range(len(lo)):
        for gid in (f"vertex-cone-{i}", f"vertex-cone-2-{i}"):
            if ok[i]:
                assert wedge(fig, gid) == pytest.approx((math.degrees(lo[i]), math.degrees(hi[i])),
                                                        abs=1e-9)
            else:
                assert F.find_artists(fig, gid) == []
    rob, nom = robust_motion_cone(scn, a, method="vertex"), motion_cone(scn, a)  # the figure draws eq. 13
    assert wedge(fig, "nominal-cone") == pytest.approx(nom.degrees(), abs=1e-9)
    if rob is None:
        assert F.find_artists(fig, "robust-cone") == []
    else:
        r = wedge(fig, "robust-cone")
        assert r == pytest.approx(rob.degrees(), abs=1e-9)
        for i in np.nonzero(ok)[0]:  # the drawn robust wedge lies in every drawn vertex wedge
            v = Cone(*(math.radians(x) for x in wedge(fig, f"vertex-cone-{i}")))
            assert v.contains(math.radians(r[0]), 1e-9) and v.contains(math.radians(r[1]), 1e-9)


def test_robust_s1_upright_has_four_empty_vertex_cones(s1):
    # MECHANICS 9: at exactly 90 deg four of the 16 vertex cones are empty
    fig = F.robust(s1, 90 * DEG)
    drawn = [i for i in range(16) if F.find_artists(fig, f"vertex-cone-{i}")]
    assert len(drawn) == 12
    assert "4 empty" in fig.axes[0].get_title()


# ------------------------------------------------------------------------------------------
# plan figure (paper Fig. 7d)
# ------------------------------------------------------------------------------------------

def test_plan_figure_draws_the_plans_cones_directions_and_path(s2_plan):
    plan = s2_plan
    steps = plan.steps
    fig = F.plan_figure(plan)
    lo = F.find_artist(fig, "cone-lo")
    hi = F.find_artist(fig, "cone-hi")
    th = F.find_artist(fig, "direction")
    x = np.degrees([s.angle for s in steps])
    for line, want in ((lo, [s.cone[0] for s in steps]), (hi, [s.cone[1] for s in steps]),
                       (th, [s.theta for s in steps])):
        assert np.asarray(line.get_xdata()) == pytest.approx(x, abs=1e-12)
        assert same_angle_deg(line.get_ydata(), np.degrees(want))
    assert np.asarray(hi.get_ydata()) - np.asarray(lo.get_ydata()) == pytest.approx(
        np.degrees([s.cone[1] - s.cone[0] for s in steps]), abs=1e-9)
    # world: gripper path, direction arrows at the steps' starts, object outlines at their poses
    path = np.column_stack(F.find_artist(fig, "gripper-path").get_data())
    want_path = np.array([s.gripper_world for s in steps] + [plan.final.gripper_world])
    assert path == pytest.approx(want_path, abs=1e-12)
    q = F.find_artist(fig, "directions")
    idx = F.strided(len(steps), 20)
    assert len(idx) <= 20 and q.N == len(idx)
    assert q.get_offsets() == pytest.approx(want_path[idx], abs=1e-12)
    assert same_angle_deg(np.degrees(np.arctan2(q.V, q.U)), np.degrees([steps[i].theta for i in idx]),
                          tol=1e-6)
    s0 = steps[0]
    R = rot(s0.angle)
    poly0 = np.asarray(s0.gripper_world) - R @ np.asarray(s0.grasp) \
        + plan.scenario.object.vertices_array @ R.T
    assert F.find_artist(fig, "object-0").get_xy()[:4] == pytest.approx(poly0, abs=1e-12)
    grasp_mm = np.column_stack(F.find_artist(fig, "grasp-path").get_data())
    g = np.array([s.grasp for s in steps] + [plan.final.grasp])
    assert grasp_mm == pytest.approx((g - g[0]) * 1e3, abs=1e-9)


def test_plan_figure_accepts_the_plan_dict(s2_plan):
    fig = F.plan_figure(s2_plan.to_dict())
    assert len(F.find_artist(fig, "cone-lo").get_ydata()) == len(s2_plan.steps)


# ------------------------------------------------------------------------------------------
# pictures
# ------------------------------------------------------------------------------------------

def test_pictures_are_not_blank(tmp_path, heavy, s2, s2_plan):
    blank = ink(picture(Figure(figsize=(4, 3)), tmp_path, "blank"))
    assert blank[0] < 0.01 and blank[1] < 0.02  # the measure itself
    figs = {"wrench": F.wrench(heavy, 70 * DEG), "motion": F.motion(heavy, 70 * DEG),
            "robust": F.robust(s2, 60 * DEG), "plan": F.plan_figure(s2_plan)}
    imgs = {name: picture(fig, tmp_path, name) for name, fig in figs.items()}
    for name, img in imgs.items():
        frac, std = ink(img)
        assert 0.04 < frac < 0.9, (name, frac)
        assert std > 0.06, (name, std)
    # the motion picture shows the red linear wedge and the dark grey exact wedge
    img = imgs["motion"]
    red = (img[..., 0] > 0.75) & (img[..., 1] < 0.65) & (img[..., 2] < 0.65)
    grey = (np.ptp(img, axis=-1) < 0.03) & (img.mean(axis=-1) > 0.3) & (img.mean(axis=-1) < 0.6)
    assert red.mean() > 0.005 and grey.mean() > 0.01


def test_figures_validate_inputs(s1, tmp_path):
    with pytest.raises(TypeError):
        F.wrench({"name": "not a scenario"}, 0.0)
    with pytest.raises(F.ScenarioError):
        F.motion(s1, math.nan)
    with pytest.raises(ValueError, match="expected a name ending in"):
        F.save_figure(Figure(), tmp_path / "x.jpg")
    fig = F.wrench(s1, None)  # None: the task's start angle
    assert f"{math.degrees(s1.task.start_angle):.1f}°" in fig.axes[0].get_title()
