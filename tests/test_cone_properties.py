"""Properties of motion cones and their decompositions (MECHANICS.md sections 2-7, 9; paper
Sec. III-IV), checked with hypothesis against the independent model in mechanics_reference.py.

(a) every direction inside a cone decomposes into a load on the limit surface (eq. 1), contact
    forces inside their friction cones (eq. 3), alpha, beta >= 0 (eq. 2) and a purely
    translational gripper twist in that direction (Sec. III-C);
(b) directions a little outside are rejected, and no admissible arc point has them;
(c) the robust cone (eq. 13) lies inside every vertex cone;
(d) the linear-cone baseline: close on S1 at 70 deg, flipped on the heavy variant (Fig. 6).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from mechanics_reference import (
    KINDS,
    cone_bruteforce,
    decompose_bruteforce,
    linear_cone_bruteforce,
    loads,
    ls_value,
    random_case,
    wrap,
)

from contact_modes import (
    Cone,
    ConeOracle,
    ContactMode,
    ModeError,
    linear_motion_cone,
    motion_cone,
    robust_motion_cone,
)
from contact_modes.cones import box_vertices
from contact_modes.kinematics import ArcSolver
from rrt_inhand.formats.scenario import load_scenario_dict, scenario_from_dict

DEG = math.pi / 180.0
TOL = 0.01 * DEG
PROPS = settings(derandomize=True, max_examples=250, deadline=None, database=None,
                 suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])

# built-in scenarios, their modes and angle ranges (deg) where cones exist (MECHANICS 9)
BUILTIN = {
    "s1": ("s1-single-pivot", None, (60.0, 90.0)),
    "s1-heavy": ("s1-heavy", None, (55.0, 90.0)),
    "s2": ("s2-two-point", None, (20.0, 85.0)),
    "s3": ("s3-edge-pivot", None, (-89.0, 0.0)),
    "m1-lean": ("m1-pivot-then-lean", "goal", (40.0, 60.0)),
    "s1-slide": ("s1-single-pivot", {"rotation": "cw",
                                     "contacts": [{"vertex": 0, "surface": "table", "slide": 1}]},
                 (40.0, 90.0)),
}
_DICTS = {name: load_scenario_dict(name) for name, _, _ in BUILTIN.values()}
_SCN = {name: scenario_from_dict(d) for name, d in _DICTS.items()}


@st.composite
def cases(draw):
    """(scenario dict, Scenario, angle rad, mode dict, ContactMode): a built-in at a random angle
    and grasp offset, or a random scenario of mechanics_reference.random_case."""
    if draw(st.booleans()):
        key = draw(st.sampled_from(sorted(BUILTIN)))
        name, mode_d, (a0, a1) = BUILTIN[key]
        d = _DICTS[name]
        scn = _SCN[name]
        mode_d = d["task"]["goal_contacts"] if mode_d == "goal" else (mode_d or d["mode"])
        phi = math.radians(draw(st.floats(a0, a1)))
        off = draw(st.tuples(st.floats(-0.003, 0.003), st.floats(-0.003, 0.003)))
        grasp = (d["grasp"]["position"][0] + off[0], d["grasp"]["position"][1] + off[1])
        return d, scn, phi, mode_d, ContactMode.from_dict(mode_d), grasp
    seed = draw(st.integers(0, 2**31 - 1))
    kind = draw(st.sampled_from(KINDS))
    d, phi = random_case(np.random.default_rng(seed), kind)
    return d, scenario_from_dict(d), phi, d["mode"], ContactMode.from_dict(d["mode"]), \
        tuple(d["grasp"]["position"])


def _close(a, b, tol=1e-9):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.allclose(a, b, rtol=tol, atol=tol * max(1.0, float(np.abs(b).max()))), (a, b)


# -- (a) inside: decomposition is mechanically valid ----------------------------------------------

@PROPS
@given(case=cases(), u=st.floats(0.005, 0.995))
def test_inside_directions_decompose_validly(case, u):
    d, scn, phi, mode_d, mode, grasp = case
    cone = motion_cone(scn, phi, grasp, mode)
    event("empty cone" if cone is None else f"checked {loads(d, phi, grasp, mode_d).kind}")
    if cone is None:
        return
    theta = cone.at(u)
    dec = ArcSolver(scn, phi, grasp, mode).decompose(theta)
    L = loads(d, phi, grasp, mode_d)  # independent loads, rays and EMS (MECHANICS 3-4)
    tau = L.tau
    # load on the limit surface, W^T D W = 1 (eq. 1, MECHANICS 2)
    assert abs(float(ls_value(dec.W, tau)) - 1.0) < 1e-9
    # W = G + t1 w1 + t2 w2 with t >= 0 (eq. 3)
    t = np.asarray(dec.t, float)
    assert (t >= -1e-12).all()
    W = L.G + sum(tk * wk for tk, wk in zip(t, L.w, strict=False))
    _close(dec.W, W)
    # the actual force at each contact lies in its friction cone (sliding: on the edge that
    # opposes the slide)
    if L.kind == "stick":
        c = L.contacts[0]
        f = t[0] * (c.n + c.mu * c.t) + t[1] * (c.n - c.mu * c.t)
        fn, ft = float(f @ c.n), float(f @ c.t)
        assert fn > 0 and abs(ft) <= c.mu * fn * (1 + 1e-9) + 1e-12
    else:
        for tk, c in zip(t, L.contacts, strict=False):
            f = tk * (c.n - c.mu * c.slide * c.t)
            fn, ft = float(f @ c.n), float(f @ c.t)
            assert fn >= -1e-12
            assert abs(ft + c.mu * c.slide * fn) <= 1e-9 * max(1.0, abs(fn))
            assert ft * c.slide <= 1e-12
    # maximal dissipation: v_h = alpha W / tau, alpha >= 0 (eq. 2)
    assert dec.alpha >= 0
    _close(dec.v_h, dec.alpha * dec.W / tau)
    # admissible: W_m e_omega > 0; per radian |omega| = 1 (MECHANICS 5-6)
    assert dec.W[2] * L.e[2] > 0
    assert abs(abs(dec.v_w[2]) - 1.0) < 1e-12
    # object twist in the world = beta e (+ slide-rate * slide * t for one sliding contact)
    beta = dec.v_w[2] / L.e[2]
    assert beta >= 0
    v_w = beta * L.e
    if L.kind == "slide1":
        c = L.contacts[0]
        assert dec.slide_rate >= 0
        v_w[:2] += dec.slide_rate * c.slide * c.t
        vp = c.point_velocity(v_w)
        assert abs(float(vp @ c.n)) < 1e-9 and float(vp @ c.t) * c.slide >= 0
    else:
        assert dec.slide_rate == 0
        for c in L.contacts:
            vp = c.point_velocity(v_w)
            if c.slide == 0:
                assert np.abs(vp).max() < 1e-9
            else:
                assert abs(float(vp @ c.n)) < 1e-9 and float(vp @ c.t) * c.slide > 0
    _close(dec.v_w, v_w)
    # gripper twist v_w - v_h: no rotation (beta e_om = alpha W_m / tau_3), direction theta
    v_g = dec.v_w - dec.v_h
    assert abs(v_g[2]) < 1e-9
    _close(v_g[:2], dec.gripper)
    assert np.linalg.norm(v_g[:2]) > 0
    assert abs(float(wrap(math.atan2(v_g[1], v_g[0]) - theta))) < 1e-9
    # the brute force finds the same (least-slip) arc point
    if L.kind != "slide1":
        ref = decompose_bruteforce(d, phi, theta, grasp, mode_d)
        assert ref is not None
        _close(ref.W, dec.W, 1e-7)
        _close(ref.gripper, dec.gripper, 1e-6)


# -- (b) outside: rejected, and no admissible arc point has the direction ---------------------

@PROPS
@given(case=cases(), side=st.sampled_from(["lo", "hi"]), beyond_deg=st.sampled_from([0.05, 0.5, 5.0]))
def test_outside_directions_are_rejected(case, side, beyond_deg):
    d, scn, phi, mode_d, mode, grasp = case
    cone = motion_cone(scn, phi, grasp, mode)
    skip = cone is None or cone.split or cone.width > 2 * math.pi - 2 * beyond_deg * DEG
    event("skipped" if skip else "checked")
    if skip:
        return
    theta = cone.lo - beyond_deg * DEG if side == "lo" else cone.hi + beyond_deg * DEG
    with pytest.raises(ModeError):
        ArcSolver(scn, phi, grasp, mode).decompose(theta)
    ref = cone_bruteforce(d, phi, grasp, mode_d)
    assert not ref.contains(theta, tol=-0.04 * DEG)
    if loads(d, phi, grasp, mode_d).kind != "slide1":
        assert decompose_bruteforce(d, phi, theta, grasp, mode_d) is None


def test_empty_cone_rejects_every_direction():
    # S1 on mu = 0.1 at 90 deg is empty (paper Fig. 5): no direction decomposes
    d = load_scenario_dict("s1-low-friction")
    scn = scenario_from_dict(d)
    phi = math.radians(90)
    assert motion_cone(scn, phi) is None and cone_bruteforce(d, phi).empty
    solver = ArcSolver(scn, phi, scn.grasp.position, scn.mode)
    for theta in np.linspace(-math.pi, math.pi, 73):
        with pytest.raises(ModeError):
            solver.decompose(float(theta))
        assert decompose_bruteforce(d, phi, float(theta)) is None


# -- (c) vertex-rule cone inside every vertex cone (paper eq. 13, MECHANICS 7); the sound default
#        is checked in test_sound_cones.py ------------------------------------------------------

def _vertex_dicts(d: dict, Z: np.ndarray, grasp) -> list[tuple[dict, tuple[float, float]]]:
    """The scenario at the box vertices Z, perturbed by hand from the [uncertainty] table."""
    dims = [(k, i, v) for k, hw in d.get("uncertainty", {}).items()
            for i, v in enumerate(np.atleast_1d(hw)) if v > 0]
    assert Z.shape[1] == len(dims)
    out = []
    for z in Z:
        dz = {k: np.zeros(2) for k, _, _ in dims}
        for (k, i, v), zj in zip(dims, z, strict=True):
            dz[k][i] += zj * v
        dv = {**d, "object": {**d["object"], "vertices": [list(p) for p in d["object"]["vertices"]],
                              "com": list(d["object"]["com"])}}
        g = np.array(grasp, float)
        for k, delta in dz.items():
            if k == "grasp.position":
                g = g + delta
            elif k == "object.com":
                dv["object"]["com"] = list(np.array(dv["object"]["com"]) + delta)
            elif k.startswith("object.vertices."):
                j = int(k.rsplit(".", 1)[1])
                dv["object"]["vertices"][j] = list(np.array(dv["object"]["vertices"][j]) + delta)
            else:
                raise AssertionError(f"unhandled uncertainty key {k}")
        out.append((dv, (float(g[0]), float(g[1]))))
    return out


ROBUST = {"s1": ("s1-single-pivot", (60.0, 89.0)), "s2": ("s2-two-point", (20.0, 85.0)),
          "s1-heavy": ("s1-heavy", (60.0, 85.0)), "m1": ("m1-pivot-then-lean", (60.0, 89.0))}


@settings(derandomize=True, max_examples=60, deadline=None, database=None)
@given(key=st.sampled_from(sorted(ROBUST)), a=st.floats(0.0, 1.0),
       off=st.tuples(st.floats(-0.002, 0.002), st.floats(-0.002, 0.002)))
def test_robust_cone_inside_every_vertex_cone(key, a, off):
    name, (a0, a1) = ROBUST[key]
    d = _DICTS.get(name) or load_scenario_dict(name)
    scn = _SCN.get(name) or scenario_from_dict(d)
    phi = math.radians(a0 + a * (a1 - a0))
    grasp = (scn.grasp.position[0] + off[0], scn.grasp.position[1] + off[1])
    Z = box_vertices(int(sum(np.count_nonzero(np.atleast_1d(v)) for v in d["uncertainty"].values())))
    lo, hi, status = ConeOracle(scn, scn.mode, Z).cones(phi, grasp)
    robust = robust_motion_cone(scn, phi, grasp, method="vertex")
    event(f"{key} robust {'empty' if robust is None else 'non-empty'}")
    # each vertex cone equals the brute force at that vertex (parameters perturbed by hand)
    refs = []
    for i, (dv, gv) in enumerate(_vertex_dicts(d, Z, grasp)):
        ref = cone_bruteforce(dv, phi, gv)
        refs.append(ref)
        assert np.isnan(lo[i]) == ref.empty, (i, Z[i], ref.reason, status[i])
        if not ref.empty:
            assert abs(float(wrap(lo[i] - ref.kept()[0]))) < TOL
            assert abs((hi[i] - lo[i]) - (ref.kept()[1] - ref.kept()[0])) < TOL
    if robust is None:
        # some vertex is empty or the vertex arcs have no common direction (checked on a grid)
        if not any(r.empty for r in refs):
            grid = np.arange(-180.0, 180.0, 0.002) * DEG
            common = np.ones(grid.shape, bool)
            for r in refs:
                klo, khi = r.kept()
                common &= np.mod(grid - klo, 2 * math.pi) <= khi - klo
            assert common.sum() * 0.002 < 0.01, common.sum()
        return
    for i in range(len(Z)):
        vc = Cone(float(lo[i]), float(hi[i]))
        assert vc.contains(robust.lo, tol=1e-12) and vc.contains(robust.hi, tol=1e-12)
        off_i = vc.offset(robust.lo)  # where the robust cone starts inside vertex cone i
        off_i = off_i - 2 * math.pi if off_i > vc.width + 1e-9 else off_i
        assert off_i >= -1e-12 and off_i + robust.width <= vc.width + 1e-12
        # against the brute-force vertex cone too, within 0.01 deg
        klo, khi = refs[i].kept()
        off_lo = (robust.lo - klo + TOL) % (2 * math.pi)
        assert off_lo + robust.width <= (khi - klo) + 2 * TOL
    # its edges are vertex edges (an intersection of arcs)
    assert np.min(np.abs(wrap(lo - robust.lo))) < 1e-12
    assert np.min(np.abs(wrap(hi - robust.hi))) < 1e-12


# -- (d) linear-cone baseline (MECHANICS 5 and 9, paper Fig. 6) -------------------------------

def test_linear_cone_close_on_s1_at_70deg():
    d = _DICTS["s1-single-pivot"]
    scn = _SCN["s1-single-pivot"]
    phi = math.radians(70)
    exact, lin = motion_cone(scn, phi), linear_motion_cone(scn, phi)
    assert exact.degrees() == pytest.approx((-100.33, -11.62), abs=0.01)
    assert lin.degrees() == pytest.approx((-100.14, -11.62), abs=0.01)
    assert abs(lin.lo - exact.lo) < 0.3 * DEG and abs(lin.hi - exact.hi) < 0.3 * DEG
    ref = linear_cone_bruteforce(d, phi)
    assert max(abs(lin.lo - ref[0]), abs(lin.hi - ref[1])) < TOL


def test_linear_cone_flips_on_the_heavy_variant():
    d = _DICTS["s1-heavy"]
    scn = _SCN["s1-heavy"]
    phi = math.radians(70)
    exact, lin = motion_cone(scn, phi), linear_motion_cone(scn, phi)
    assert exact.degrees() == pytest.approx((-99.5, -10.4), abs=0.05)
    assert lin.degrees() == pytest.approx((-10.4, 66.2), abs=0.05)
    # they share one edge and lie on opposite sides of it
    assert abs(lin.lo - exact.hi) < 1e-9
    assert not exact.contains(lin.mid) and not lin.contains(exact.mid)
    # the linear cone's motions lift the object (+y), the exact cone's push it down
    assert math.sin(lin.mid) > 0 > math.sin(exact.mid)
    # "most of its elements have positive y-motion" (paper Fig. 6): all above 0 deg, 86 %
    assert np.mean([math.sin(lin.at(u)) > 0 for u in np.linspace(0.0, 1.0, 1001)]) > 0.85
    ref = linear_cone_bruteforce(d, phi)
    assert max(abs(lin.lo - ref[0]), abs(lin.hi - ref[1])) < TOL
    # the exact arc is a superior arc here: the brute-force exact cone agrees with the kernel
    rex = cone_bruteforce(d, phi)
    assert max(abs(exact.lo - rex.kept()[0]), abs(exact.hi - rex.kept()[1])) < TOL


@PROPS
@given(case=cases())
def test_linear_cone_matches_bruteforce(case):
    d, scn, phi, mode_d, mode, grasp = case
    lin = linear_motion_cone(scn, phi, grasp, mode)
    ref = linear_cone_bruteforce(d, phi, grasp, mode_d)
    if ref is None or lin is None:
        # emptiness agrees, unless the non-empty one is a sliver
        assert (ref is None and lin is None) or (lin.width if lin else ref[1] - ref[0]) < TOL
        return
    assert abs(float(wrap(lin.lo - ref[0]))) < TOL and abs(lin.width - (ref[1] - ref[0])) < TOL
