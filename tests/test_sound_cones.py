"""The sound robust motion cone, the default (issue 11; docs/robust-cones.md; MECHANICS.md 7, 9).

Sound: for every parameter point of the uncertainty box, the returned cone lies inside that
point's exact cone. Tight: each edge at most 0.05 deg inside the true worst case. The true worst
cases here are computed independently of contact_modes.sound: exact per-point cones (the closed-
form kernel, checked against the brute force in test_cone_bruteforce.py) at dense box samples
(vertices, 201 points along every box edge, random interior points) refined by
scipy.optimize.differential_evolution over the box.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from mechanics_reference import KINDS, random_case
from scipy.optimize import differential_evolution

from contact_modes import Cone, motion_cone
from contact_modes.cones import (
    ConeOracle,
    SoundOracle,
    box_vertices,
    check_robust_cone,
    robust_motion_cone,
    robust_motion_cone_result,
    robust_oracle,
    sound_oracle,
    uncertainty_dims,
    vertex_oracle,
)
from rrt_inhand.formats.scenario import scenario_from_dict

DEG = math.pi / 180.0
TIGHT = 0.05 * DEG  # the sound cone may be at most this much narrower per edge (issue 11)
NOROT = np.zeros((0, 0))  # model(): an axis-aligned sub-box (no rotation)


def r(deg: float) -> float:
    return math.radians(deg)


def _setup(scn):
    """The sound kernels' mode arguments, the point model's arguments after the angle and
    grasp, and the number of box dimensions, for scn's own mode."""
    orc = SoundOracle(scn, scn.mode)
    args = orc.vertices._args[:8]
    fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim = orc._extra[:9]
    return args, (fingers, kappa, base0, bdim, bhw, nv, ns, nc), ndim


# ------------------------------------------------------------------------------------------
# independent worst cases over the box
# ------------------------------------------------------------------------------------------

def _cones(scn, mode, angle, grasp, Z):
    lo, hi, st = ConeOracle(scn, mode, np.atleast_2d(Z)).cones(angle, grasp)
    return lo, hi


def _dense(d: int, rng: np.random.Generator, n_random: int, n_edge: int = 201) -> np.ndarray:
    V = box_vertices(d)
    pts = [V, rng.uniform(-1.0, 1.0, size=(n_random, d))]
    if d <= 6:
        t = np.linspace(-1.0, 1.0, n_edge)
        for v in V:
            for j in range(d):
                if v[j] < 0:  # each edge once
                    P = np.tile(v, (n_edge, 1))
                    P[:, j] = t
                    pts.append(P)
    return np.vstack(pts)


def true_worst_case(scn, angle, grasp, ref, seed=0, mode=None):
    """(max over the box of lo, min over the box of hi), unwrapped near ref (rad)."""
    mode = mode or scn.mode
    d = len(uncertainty_dims(scn))
    P = _dense(d, np.random.default_rng(seed), 20_000)
    lo, hi = _cones(scn, mode, angle, grasp, P)
    assert not np.isnan(lo).any()
    lu = ref + np.remainder(lo - ref + math.pi, 2 * math.pi) - math.pi
    hu = lu + (hi - lo)

    def edge(x, side):
        a, b = _cones(scn, mode, angle, grasp, np.asarray(x, float).T)
        au = ref + np.remainder(a - ref + math.pi, 2 * math.pi) - math.pi
        return -au if side == 0 else au + (b - a)

    best = [float(lu.max()), float(hu.min())]
    for side, x0 in ((0, P[int(np.argmax(lu))]), (1, P[int(np.argmin(hu))])):
        res = differential_evolution(edge, [(-1.0, 1.0)] * d, args=(side,), seed=seed, x0=x0,
                                     tol=1e-12, maxiter=300, popsize=20, polish=False,
                                     vectorized=True, updating="deferred")
        v = -res.fun if side == 0 else res.fun
        best[side] = max(best[side], v) if side == 0 else min(best[side], v)
    return best[0], best[1]


def violation(scn, mode, angle, grasp, cone: Cone, Z: np.ndarray) -> np.ndarray:
    """How far (rad) the cone reaches outside each point's exact cone (<= 0: inside; 10 for a
    point whose cone is empty)."""
    lo, hi = _cones(scn, mode, angle, grasp, Z)
    out = np.full(lo.shape, 10.0)
    ok = ~np.isnan(lo)
    w = hi[ok] - lo[ok]
    off = np.remainder(cone.lo - lo[ok], 2 * math.pi)
    inside = off <= w
    out[ok] = np.where(inside, off + cone.width - w, np.minimum(2 * math.pi - off, off - w))
    return out


# ------------------------------------------------------------------------------------------
# API: the default, the oracles
# ------------------------------------------------------------------------------------------

def test_sound_is_the_default_and_oracles_share_the_interface(s1):
    a, g = r(61), s1.grasp.position
    orc = sound_oracle(s1)
    assert isinstance(orc, SoundOracle) and robust_oracle(s1) is orc
    assert robust_oracle(s1, method="vertex") is vertex_oracle(s1)
    assert orc.scenario == s1 and orc.mode == s1.mode and len(orc) == 16
    assert orc.cone(a, g) == orc.intersection(a, g).cone == robust_motion_cone(s1, a)
    assert robust_motion_cone(s1, a) == robust_motion_cone(s1, a, method="sound")
    assert robust_motion_cone_result(s1, a).reason == "feasible"
    with pytest.raises(ValueError):
        robust_oracle(s1, method="box")
    # the sampling check now checks the sound default: no violation where the vertex rule has
    chk = check_robust_cone(s1, a, n_samples=500, rng=np.random.default_rng(7))
    assert chk.ok and chk.cone == robust_motion_cone(s1, a)
    assert not check_robust_cone(s1, a, n_samples=500, rng=np.random.default_rng(7),
                                 method="vertex").ok


# ------------------------------------------------------------------------------------------
# the known failures of the vertex rule (MECHANICS 7, issue 11)
# ------------------------------------------------------------------------------------------

def test_s1_61deg_sound_cone_within_005_deg_of_the_true_worst_case(s1):
    a, g = r(61), s1.grasp.position
    vertex = robust_motion_cone(s1, a, method="vertex")
    nominal = motion_cone(s1, a)
    sound = robust_motion_cone(s1, a)
    lo, hi = true_worst_case(s1, a, g, vertex.mid)
    # issue 11: vertex [-25.710, -23.177], true worst case [-24.650, -23.177], nominal
    # [-25.418, -20.149]
    assert vertex.degrees() == pytest.approx((-25.710, -23.177), abs=1e-3)
    assert (math.degrees(lo), math.degrees(hi)) == pytest.approx((-24.650, -23.177), abs=2e-3)
    assert nominal.degrees() == pytest.approx((-25.418, -20.149), abs=1e-3)
    # never wider than the truth, at most 0.05 deg narrower
    assert lo <= sound.lo <= lo + TIGHT
    assert hi - TIGHT <= sound.hi <= hi
    # inside the nominal cone (the vertex cone is not: it starts 0.29 deg below it)
    assert nominal.contains(sound.lo) and nominal.contains(sound.hi)
    assert not nominal.contains(vertex.lo)


@pytest.mark.parametrize("deg", [79, 80, 81, 82, 83, 84, 85])
def test_s2_79_to_85deg_sound_cone_within_005_deg_of_the_true_worst_case(s2, deg):
    a, g = r(deg), s2.grasp.position
    vertex = robust_motion_cone(s2, a, method="vertex")
    sound = robust_motion_cone(s2, a)
    lo, hi = true_worst_case(s2, a, g, vertex.mid)
    assert sound is not None
    assert lo <= sound.lo <= lo + TIGHT
    assert hi - TIGHT <= sound.hi <= hi
    if deg == 85:
        # the vertex rule's upper edge is 0.36 deg too wide here (issue 11)
        assert math.degrees(vertex.hi - hi) == pytest.approx(0.36, abs=0.01)


def test_s1_60_to_64deg_sound_is_within_tolerance_where_the_vertex_rule_fails(s1):
    g = s1.grasp.position
    worst_vertex_error = 0.0
    for deg in (60, 62, 63, 64):
        a = r(deg)
        vertex = robust_motion_cone(s1, a, method="vertex")
        sound = robust_motion_cone(s1, a)
        lo, hi = true_worst_case(s1, a, g, vertex.mid)
        assert lo <= sound.lo <= lo + TIGHT, deg
        assert hi - TIGHT <= sound.hi <= hi, deg
        worst_vertex_error = max(worst_vertex_error, lo - vertex.lo)
    assert math.degrees(worst_vertex_error) > 0.5  # the vertex rule is off by more than 0.5 deg


# ------------------------------------------------------------------------------------------
# MECHANICS 9 outcomes with the sound default
# ------------------------------------------------------------------------------------------

def test_s1_robust_outcomes_of_section_9_hold_with_the_sound_cone(s1):
    for deg in (89, 75, 60):
        assert robust_motion_cone(s1, r(deg)) is not None, deg
    res = robust_motion_cone_result(s1, r(90))
    assert res.cone is None
    assert "no admissible point" in res.reason and "vertex" in res.reason
    # narrowest at 60 deg: a few tenths of a degree wide (the vertex rule says 0.49)
    w = math.degrees(robust_motion_cone(s1, r(60)).width)
    assert 0.25 < w < math.degrees(robust_motion_cone(s1, r(60), method="vertex").width)


# ------------------------------------------------------------------------------------------
# properties: inside the nominal cone and every vertex cone
# ------------------------------------------------------------------------------------------

_BUILTIN = {"s1": ((60.0, 89.0), 16), "s2": ((20.0, 85.0), 32), "m1": ((60.0, 89.0), 16)}


def _inside(inner: Cone, outer: Cone, tol: float = 1e-12) -> bool:
    off = (inner.lo - outer.lo + tol) % (2 * math.pi)
    return off + inner.width <= outer.width + 2 * tol


@settings(derandomize=True, max_examples=40, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(key=st.sampled_from(sorted(_BUILTIN)), u=st.floats(0.0, 1.0),
       off=st.tuples(st.floats(-0.002, 0.002), st.floats(-0.002, 0.002)))
def test_sound_cone_inside_nominal_and_every_vertex_cone(s1, s2, m1, key, u, off):
    scn = {"s1": s1, "s2": s2, "m1": m1}[key]
    (a0, a1), nv = _BUILTIN[key]
    a = r(a0 + u * (a1 - a0))
    g = (scn.grasp.position[0] + off[0], scn.grasp.position[1] + off[1])
    sound = robust_motion_cone(scn, a, g)
    vertex = robust_motion_cone(scn, a, g, method="vertex")
    event(f"{key}: {'empty' if sound is None else 'non-empty'}")
    if sound is None:
        return
    assert vertex is not None  # a vertex with an empty cone makes the sound cone empty too
    nominal = motion_cone(scn, a, g)
    assert _inside(sound, nominal)
    assert _inside(sound, vertex)
    lo, hi, _ = vertex_oracle(scn).cones(a, g)
    assert len(lo) == nv and not np.isnan(lo).any()
    for lo_i, hi_i in zip(lo, hi, strict=True):
        assert _inside(sound, Cone(float(lo_i), float(hi_i)))


# ------------------------------------------------------------------------------------------
# soundness on random scenarios of all six mode kinds
# ------------------------------------------------------------------------------------------

def _uncertain_case(rng: np.random.Generator, kind: str) -> tuple[dict, float]:
    d, phi = random_case(rng, kind)
    h = float(rng.uniform(0.001, 0.004))
    unc = {"grasp.position": [h, h], "object.com": [float(rng.uniform(0.0005, 0.003))] * 2}
    extra = rng.integers(4)
    if extra == 1:
        unc["object.mass"] = 0.1 * d["object"]["mass"]
    elif extra == 2 and d["surfaces"]:
        s = d["surfaces"][0]
        unc[f"surfaces.{s['name']}.friction"] = 0.2 * s["friction"]
    elif extra == 3:
        c = d["mode"]["contacts"][0]
        k = c.get("vertex", c.get("face", 0))
        unc[f"object.vertices.{k}"] = [0.001, 0.001]
    d["uncertainty"] = unc
    return d, phi


N_RANDOM = 40  # per kind (240 scenarios; about 10 s)


@pytest.fixture(scope="module")
def random_outcomes():
    out = []
    for i, kind in enumerate(KINDS):
        rng = np.random.default_rng(5000 + i)
        n = 0
        while n < N_RANDOM:
            d, phi = _uncertain_case(rng, kind)
            scn = scenario_from_dict(d)
            vertex = robust_motion_cone(scn, phi, method="vertex")
            if vertex is None:
                continue  # robustly infeasible at the vertices already: nothing to check
            n += 1
            res = robust_motion_cone_result(scn, phi)
            out.append((kind, d, phi, scn, vertex, res))
    return out


def test_random_scenarios_no_box_point_excludes_part_of_the_sound_cone(random_outcomes):
    checked = 0
    for kind, d, phi, scn, vertex, res in random_outcomes:
        cone = res.cone
        if cone is None:
            continue
        checked += 1
        g = scn.grasp.position
        dim = len(uncertainty_dims(scn))
        P = _dense(dim, np.random.default_rng(1), 4000, n_edge=41)
        v = violation(scn, scn.mode, phi, g, cone, P)
        assert v.max() <= 1e-9, (kind, math.degrees(v.max()), P[int(np.argmax(v))], d)

        def f(x, scn=scn, phi=phi, g=g, cone=cone):
            return -violation(scn, scn.mode, phi, g, cone, np.asarray(x, float).T)

        best = differential_evolution(f, [(-1.0, 1.0)] * dim, seed=2, maxiter=25, popsize=8,
                                      x0=P[int(np.argmax(v))], polish=False, vectorized=True,
                                      updating="deferred", tol=1e-12)
        assert -best.fun <= 1e-9, (kind, math.degrees(-best.fun), best.x, d)
        # within the vertex cone, and not needlessly narrow where the vertex rule is right
        assert _inside(cone, vertex)
    assert checked >= len(random_outcomes) // 2


def test_random_scenarios_cover_all_kinds_and_are_mostly_certified(random_outcomes):
    kinds = {k for k, *_ in random_outcomes}
    assert kinds == set(KINDS)
    uncert = [res for *_, res in random_outcomes if "not certified" in res.reason]
    # an uncertified state is returned empty (sound, but conservative); keep it rare
    assert len(uncert) <= len(random_outcomes) // 6, [r.reason for r in uncert]


# ------------------------------------------------------------------------------------------
# a face's duals without its pinned dimensions (docs/robust-cones.md, section 2)
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("deg", [62.0, 83.0])
def test_a_faces_compact_duals_are_the_rows_of_the_full_ones(s2, deg):
    """edge_bound evaluates a face (pinned dimensions of zero width) with duals over its free
    dimensions only, the pinned values folded into the base parameters. Their rows must be the
    free rows of the full duals, whose pinned rows are zero: the model and the lower edge's
    candidate angle at the face's centre (the psi = 0 arc end), compared entry by entry (the
    full evaluation is the reference)."""
    import contact_modes.sound as SB

    orc = SoundOracle(s2, s2.mode)
    (omega, kind, ctype, cidx, eidx, along, slide, snormal) = orc.vertices._args[:8]
    fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim = orc._extra[:9]
    assert ndim == 5
    phi = r(deg)
    gx, gy = s2.grasp.position
    zlo = np.array([-0.5, 0.25, -1.0, 1.0, -1.0])  # CoM x at its upper face, CoM y at its lower
    zhi = np.array([0.25, 1.0, -0.5, 1.0, -1.0])
    free = np.array([0, 1, 2])
    base0m, bdimm = base0.copy(), bdim.copy()
    loc = {int(j): k for k, j in enumerate(free)}
    for k in range(base0.shape[0]):
        j = int(bdim[k])
        if j >= 0:
            if j in loc:
                bdimm[k] = loc[j]
            else:
                base0m[k] = base0[k] + bhw[k] * zlo[j]
                bdimm[k] = -1
    flag = np.zeros(1, dtype=np.int64)
    Mf = SB.model(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers,
                  base0, bdim, bhw, nv, ns, zlo, zhi, flag, True, NOROT, zlo)
    Mc = SB.model(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers,
                  base0m, bdimm, bhw, nv, ns, zlo[free], zhi[free], flag, True, NOROT,
                  zlo[free])
    assert flag[0] == 0
    assert Mf.shape[1] == 7 and Mc.shape[1] == 5  # value, 5 or 3 derivative rows, centre
    rows_f = np.r_[0, free + 1, 6]
    np.testing.assert_array_equal(Mc, Mf[:, rows_f, :])
    np.testing.assert_array_equal(Mf[:, [4, 5], :], 0.0)  # the pinned dimensions' rows
    pc = np.zeros(8)
    SB.point_cone(0.5 * (zlo + zhi), phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide,
                  snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc, pc)
    assert pc[6] == 0 and int(pc[2]) == SB.C_END0  # the lower edge there: the psi = 0 end
    ik = 1.0 / kappa**2
    outs = []
    pt = (phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers, kappa,
          base0, bdim, bhw, nv, ns, nc)
    for M, fmap in ((Mf, np.arange(5)), (Mc, free)):
        n = M.shape[1]
        WC, RC, LC = np.zeros((6, n, 2)), np.zeros((4, n, 2)), np.zeros((3, n, 2))
        A, amode, _, _ = SB.cand_angle(M, SB.C_END0, pc[3], 1, 0, omega, ik, pc[0], 1.0, flag,
                                       WC, RC, LC, 0, zlo, zhi,
                                       np.asarray(fmap, dtype=np.int64), len(fmap), pt)
        assert flag[0] == 0 and amode == 0
        outs.append(A)
    np.testing.assert_array_equal(outs[1], outs[0][rows_f])
    assert np.all(outs[0][[4, 5]] == 0.0)
    assert np.abs(outs[0][1:4]).min() > 1e-4  # a real face: the free rows are not zero


# ------------------------------------------------------------------------------------------
# exact corner bounds of a straddling W_m (docs/robust-cones.md, section 3)
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, lo_deg, hi_deg", [("s1", 60.0, 90.0), ("s2", 70.0, 85.0)])
def test_corner_bounds_of_a_straddling_wm_enclose_it_and_narrow_it(s1, s2, name, lo_deg, hi_deg):
    """_wm_tight meets an arc end's W_m enclosure (when it contains 0) with exact corner values
    plus the mean value slack. Over random sub-boxes and both ends, the result must still hold
    W_m at 300 random points of the box (point_wm, the same closed form in floats), and in some
    boxes it must be strictly narrower (the enclosure it is meant to tighten)."""
    import contact_modes.sound as SB

    scn = {"s1": s1, "s2": s2}[name]
    su = _setup(scn)
    ndim, ik = su[2], 1.0 / su[1][1] ** 2
    rng = np.random.default_rng(7)
    gx0, gy0 = scn.grasp.position
    narrowed = straddled = 0
    for _ in range(150):
        phi = r(rng.uniform(lo_deg, hi_deg))
        gx, gy = gx0 + rng.uniform(-0.002, 0.002), gy0 + rng.uniform(-0.002, 0.002)
        c = rng.uniform(-1.0, 1.0, ndim)
        w = rng.choice([0.25, 0.5, 1.0], ndim)
        zlo, zhi = np.maximum(c - w, -1.0), np.minimum(c + w, 1.0)
        M, pt = _model_at(scn, su, phi, zlo, zhi, (gx, gy))
        if M is None:
            continue
        flag = np.zeros(1, dtype=np.int64)
        fmap = np.arange(ndim, dtype=np.int64)
        for cp, sp, kd in ((1.0, 0.0, SB.C_END0), (0.0, 1.0, SB.C_END1)):
            _, _, wm = SB.psi_W(M, cp, sp, ik, flag)
            if flag[0] != 0 or not (wm[0, 0] <= 0.0 <= wm[0, 1]):
                flag[0] = 0
                continue
            straddled += 1
            before = wm[0].copy()
            SB._wm_tight(wm, kd, 0.0, zlo, zhi, fmap, ndim, pt)
            assert before[0] <= wm[0, 0] <= wm[0, 1] <= before[1]
            narrowed += wm[0, 1] - wm[0, 0] < before[1] - before[0]
            for z in zlo + rng.random((300, ndim)) * (zhi - zlo):
                v = SB.point_wm(z, kd, 0.0, *pt)
                if np.isfinite(v):
                    assert wm[0, 0] - 1e-12 <= v <= wm[0, 1] + 1e-12, (name, z, v, wm[0])
    assert straddled >= 10 and narrowed >= straddled // 2, (straddled, narrowed)


# ------------------------------------------------------------------------------------------
# the threshold test of an arc point's candidate (docs/robust-cones.md, section 2)
# ------------------------------------------------------------------------------------------

@pytest.mark.parametrize("name, lo_deg, hi_deg", [("s1", 60.0, 90.0), ("s2", 70.0, 85.0)])
def test_the_threshold_test_never_passes_below_an_admissible_point(s1, s2, name, lo_deg,
                                                                   hi_deg):
    """_thr_test says "sign * angle <= T at every admissible point of the sub-box". Over random
    sub-boxes, both arc ends and both edges, the candidate at 400 random points (point_candidate
    and point_wm, the closed forms in floats) gives its sampled worst case v over the admissible
    ones: the test must fail for T = v - 0.01 deg (a sampled point lies above: passing would be
    unsound). It must pass for T = v + 1 deg in half the boxes, and, where the end straddles
    W_m = 0 and the hull of its angle (all that is known there) reaches above T = v + 4 deg, in
    some of them (measured: 4 of 19 on S1, 7 of 88 on S2)."""
    import contact_modes.sound as SB

    scn = {"s1": s1, "s2": s2}[name]
    su = _setup(scn)
    omega, ndim, ik = su[0][0], su[2], 1.0 / su[1][1] ** 2
    rng = np.random.default_rng(11)
    gx0, gy0 = scn.grasp.position
    fmap = np.arange(ndim, dtype=np.int64)
    tried = passed = straddling = useful = 0
    for _ in range(150):
        phi = r(rng.uniform(lo_deg, hi_deg))
        gx, gy = gx0 + rng.uniform(-0.002, 0.002), gy0 + rng.uniform(-0.002, 0.002)
        c = rng.uniform(-1.0, 1.0, ndim)
        w = rng.choice([0.125, 0.25, 0.5, 1.0], ndim)
        zlo, zhi = np.maximum(c - w, -1.0), np.minimum(c + w, 1.0)
        M, pt = _model_at(scn, su, phi, zlo, zhi, (gx, gy))
        pc = np.zeros(8)
        SB.point_cone(0.5 * (zlo + zhi), *pt, pc)
        if pc[6] != 0 or M is None:
            continue
        flag = np.zeros(1, dtype=np.int64)
        n = M.shape[1]
        zs = zlo + rng.random((400, ndim)) * (zhi - zlo)
        for kd in (SB.C_END0, SB.C_END1):
            wms = np.array([SB.point_wm(z, kd, 0.0, *pt) for z in zs])
            ang = np.array([SB.point_candidate(z, kd, 0.0, 0.0, *pt) for z in zs])
            adm = np.isfinite(wms) & (wms * omega > 0.0) & np.isfinite(ang)
            if adm.sum() < 20:
                continue
            for sign, e_a in ((1.0, pc[0]), (-1.0, pc[1])):
                WC, RC, LC = np.zeros((6, n, 2)), np.zeros((4, n, 2)), np.zeros((3, n, 2))
                flag[0] = 0
                A, amode, _, wq = SB.cand_angle(M, kd, 0.0, 1, 0, omega, ik, e_a, sign, flag,
                                                WC, RC, LC, 0, zlo, zhi, fmap, ndim, pt)
                if flag[0] != 0 or amode == 2:
                    continue
                # the candidate on its enclosure's branch (sign * angle)
                mid = sign * 0.5 * (A[0, 0] + A[0, 1])
                v = sign * (mid + np.remainder(ang[adm] - mid + math.pi, 2 * math.pi) - math.pi)
                assert np.all(v <= A[0, 1] + 1e-9) and np.all(v >= A[0, 0] - 1e-9)
                vmax = float(v.max())
                tried += 1
                args = (A, M, wq, kd, 0.0, omega * ik, sign)
                shown, _ = SB._thr_test(*args, vmax - 0.01 * DEG, zlo, zhi, fmap, ndim, pt)
                assert not shown, (name, math.degrees(phi), kd, sign)
                t1 = vmax + 1.0 * DEG
                shown, ut = SB._thr_test(*args, t1, zlo, zhi, fmap, ndim, pt)
                if shown:
                    # its bound lies between the sampled worst case and T
                    assert vmax - 1e-12 <= ut <= t1, (name, math.degrees(ut - vmax))
                    passed += 1
                # where the end straddles, the hull of its angle must not settle T already
                t4 = vmax + 4.0 * DEG
                if amode == 1 and A[0, 1] > t4:
                    straddling += 1
                    useful += bool(SB._thr_test(*args, t4, zlo, zhi, fmap, ndim, pt)[0])
    assert tried >= 300, tried
    assert passed >= tried // 2, (tried, passed)
    assert straddling >= 15 and useful >= 3, (straddling, useful)


# ------------------------------------------------------------------------------------------
# the reductions (docs/robust-cones.md, section 2 "rows of s by reduction", section 3)
# ------------------------------------------------------------------------------------------

def _model_at(scn, su, phi, zlo, zhi, grasp=None):
    """The model duals over [zlo, zhi] at phi and grasp (the scenario's by default; None if
    the model flags) and point_candidate's arguments after br; su = _setup(scn)."""
    import contact_modes.sound as SB

    (omega, kind, ctype, cidx, eidx, along, slide, snormal), extra, _ = su
    fingers, kappa, base0, bdim, bhw, nv, ns, nc = extra
    gx0, gy0 = scn.grasp.position if grasp is None else grasp
    pt = (phi, gx0, gy0, omega, kind, ctype, cidx, eidx, along, slide, snormal, *extra)
    flag = np.zeros(1, dtype=np.int64)
    M = SB.model(phi, gx0, gy0, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                 fingers, base0, bdim, bhw, nv, ns, zlo, zhi, flag, True, NOROT, zlo)
    return (None if flag[0] != 0 else M), pt


def _sub_box(rng, ndim):
    c = rng.uniform(-1.0, 1.0, ndim)
    w = rng.choice([0.125, 0.25, 0.5, 1.0], ndim)
    return np.maximum(c - w, -1.0), np.minimum(c + w, 1.0)


def _fd_rows(f, zlo, zhi, z):
    """Central differences of f at z per local coordinate u_i = (z_i - c_i) / r_i."""
    rad = 0.5 * (zhi - zlo)
    g = np.empty(z.shape[0])
    for i in range(z.shape[0]):
        h = 1e-7
        zp, zm = z.copy(), z.copy()
        zp[i] += h
        zm[i] -= h
        g[i] = (f(zp) - f(zm)) / (2 * h) * rad[i]
    return g


@pytest.mark.parametrize("name, lo_deg, hi_deg", [("s1", 60.0, 89.0), ("s2", 70.0, 85.0)])
def test_reduced_rows_of_the_threshold_function_hold(s1, s2, name, lo_deg, hi_deg):
    """_red_rows meets the derivative rows of the threshold test's s = sign cross(u_T, k e -
    W_xy) with those of its two-dimensional reduction (only G_m and u_m vary on S1 and S2's
    boxes). Over random sub-boxes, both arc ends and random thresholds T, every derivative of s
    sampled by central differences (the floats of point_end_vec, an independent computation)
    at 25 points lies in the met rows; and the met rows are at most half as wide as the
    first-order rows in a good share of them (measured: S1 116 of 1 920 rows, S2 616 of
    2 400)."""
    import contact_modes.sound as SB

    scn = {"s1": s1, "s2": s2}[name]
    su = _setup(scn)
    omega, ndim, kappa = su[0][0], su[2], su[1][1]
    ik = 1.0 / kappa**2
    rng = np.random.default_rng(21)
    fmap = np.arange(ndim, dtype=np.int64)
    rows = halved = 0
    for _ in range(120):
        phi = r(rng.uniform(lo_deg, hi_deg))
        zlo, zhi = _sub_box(rng, ndim)
        M, pt = _model_at(scn, su, phi, zlo, zhi)
        if M is None:
            continue
        zs = zlo + rng.random((25, ndim)) * (zhi - zlo)
        flag = np.zeros(1, dtype=np.int64)
        for kd in (SB.C_END0, SB.C_END1):
            cp, sp = (1.0, 0.0) if kd == SB.C_END0 else (0.0, 1.0)
            flag[0] = 0
            wx, wy, wm = SB.psi_W(M, cp, sp, ik, flag)
            if flag[0] != 0:
                continue
            SB._wm_tight(wm, kd, 0.0, zlo, zhi, fmap, ndim, pt)
            wq = np.array([wx, wy, wm])
            for sign in (1.0, -1.0):
                T = rng.uniform(-math.pi, math.pi)
                ux, uy = math.cos(sign * T), math.sin(sign * T)
                k = SB.d_scale(wm, omega * ik)
                a = SB.d_sub(SB.d_scale(M[SB.S_E + 1], sign * ux), SB.d_scale(M[SB.S_E], sign * uy))
                b = SB.d_sub(SB.d_scale(wy, sign * ux), SB.d_scale(wx, sign * uy))
                sv = SB.d_sub(SB.d_mul(k, a), b)
                first = sv.copy()
                SB._red_rows(M, kd, 0.0, sign, ux, uy, wq, a, sv, omega * ik)

                def s_at(z, kd=kd, sign=sign, ux=ux, uy=uy, pt=pt):
                    ok, dx, dy = SB.point_end_vec(z, kd, 0.0, *pt)
                    assert ok
                    return sign * (ux * dy - uy * dx)

                for z in zs:
                    g = _fd_rows(s_at, zlo, zhi, z)
                    tol = 1e-6 * (1.0 + np.abs(g))
                    assert np.all(g >= sv[1:-1, 0] - tol) and np.all(g <= sv[1:-1, 1] + tol), \
                        (name, math.degrees(phi), kd, sign, g, sv[1:-1])
                wn = sv[1:-1, 1] - sv[1:-1, 0]
                wf = first[1:-1, 1] - first[1:-1, 0]
                rows += ndim
                halved += int(np.sum(wn <= 0.5 * wf))
    assert rows >= {"s1": 1800, "s2": 2300}[name]
    assert halved >= {"s1": 100, "s2": 550}[name], (rows, halved)


def test_analytic_rows_of_a_root_candidate_hold_and_tighten(s2):
    """_root_rows meets the rows of a W_m = 0 point's angle with their analytic form. On S2 at
    40-70 deg (where that point is the upper edge), over random sub-boxes and both branches,
    the derivatives of the candidate's angle sampled by central differences (point_candidate)
    at 25 points lie in the met rows, which are at most half as wide as root_angle's own in a
    good share of them (measured: 964 of 4 000 rows)."""
    import contact_modes.sound as SB

    su = _setup(s2)
    ndim = su[2]
    rng = np.random.default_rng(22)
    rows = halved = 0
    for _ in range(200):
        phi = r(rng.uniform(40.0, 70.0))
        zlo, zhi = _sub_box(rng, ndim)
        M, pt = _model_at(s2, su, phi, zlo, zhi)
        if M is None:
            continue
        flag = np.zeros(1, dtype=np.int64)
        ex, ey, delta, c12 = SB._root_line(M, flag)
        if flag[0] != 0:
            continue
        zs = zlo + rng.random((25, ndim)) * (zhi - zlo)
        for br in (1.0, -1.0):
            for sign in (1.0, -1.0):
                f3 = np.zeros(1, dtype=np.int64)
                B = SB.root_angle(M, ex, ey, delta, br, 0.0, sign, f3)
                if f3[0] != 0:
                    continue
                A = SB._root_rows(M, delta, br, sign, B.copy())

                def ang(z, br=br, sign=sign, pt=pt):
                    return sign * SB.point_candidate(z, SB.C_ROOT, 0.0, br, *pt)

                for z in zs:
                    g = _fd_rows(lambda y, z=z: ang(y) - ang(z), zlo, zhi, z)
                    if not np.all(np.isfinite(g)):
                        continue
                    g = np.remainder(g + math.pi, 2 * math.pi) - math.pi  # no wrap inside
                    tol = 1e-6 * (1.0 + np.abs(g))
                    assert np.all(g >= A[1:-1, 0] - tol) and np.all(g <= A[1:-1, 1] + tol), \
                        (math.degrees(phi), br, sign, g, A[1:-1])
                rows += ndim
                halved += int(np.sum(A[1:-1, 1] - A[1:-1, 0] <= 0.5 * (B[1:-1, 1] - B[1:-1, 0])))
    assert rows >= 3500
    assert halved >= 850, (rows, halved)


def test_arc_point_rows_hold_with_the_square_root_denominator():
    """psi_W's rows of the arc end W (the implicit rows, whose denominator W^T D u / IF is met
    with sqrt(disc) / IF, _den_sq) enclose W's derivatives sampled by central differences (the
    floats of _point_arc) on S2 with its mass, grasp friction and force and both surface
    frictions uncertain too (10 dimensions), so that G_y, u_xy and IF vary and
    the general form is exercised; and the met denominator is narrower than the direct sum
    on most of these sub-boxes (measured: on all 200 arc ends)."""
    import contact_modes.sound as SB
    from rrt_inhand.formats.scenario import load_scenario_dict

    d = load_scenario_dict("s2-two-point")
    d["uncertainty"].update({"surfaces.floor.friction": 0.02, "surfaces.wall.friction": 0.02,
                             "object.mass": 0.01, "grasp.force": 1.0, "grasp.friction": 0.02})
    scn = scenario_from_dict(d)
    su = _setup(scn)
    ndim, ik = su[2], 1.0 / su[1][1] ** 2
    rng = np.random.default_rng(24)
    boxes = narrower = 0
    for _ in range(100):
        phi = r(rng.uniform(60.0, 85.0))
        zlo, zhi = _sub_box(rng, ndim)
        zlo, zhi = 0.25 * zlo, 0.25 * zhi
        M, pt = _model_at(scn, su, phi, zlo, zhi)
        if M is None:
            continue
        flag = np.zeros(1, dtype=np.int64)
        for kd, j in ((SB.C_END0, SB.S_W1), (SB.C_END1, SB.S_W2)):
            cp, sp = (1.0, 0.0) if kd == SB.C_END0 else (0.0, 1.0)
            flag[0] = 0
            W = SB.psi_W(M, cp, sp, ik, flag)
            if flag[0] != 0:
                continue

            def w_at(z, c, kd=kd, pt=pt):
                L = np.empty((4, 3))
                st_, it1, it3, *_ = SB._point_loads(z, *pt, L)
                ok, wx, wy, wm = SB._point_arc(L, it1, it3, kd, 0.0)
                assert st_ == 0 and ok
                return (wx, wy, wm)[c]

            for z in zlo + rng.random((10, ndim)) * (zhi - zlo):
                for c in range(3):
                    g = _fd_rows(lambda y, c=c, w_at=w_at: w_at(y, c), zlo, zhi, z)
                    tol = 1e-6 * (1.0 + np.abs(g))
                    assert np.all(g >= W[c][1:-1, 0] - tol) and np.all(g <= W[c][1:-1, 1] + tol)
            u = [M[j + i] for i in range(3)]
            wx, wy, wm = W
            qlo, qhi = SB._den_sq(M, u[0], u[1], u[2], ik)
            # against the direct sum (W.u)_xy + W_m u_m / kappa^2
            dlo, dhi = SB._imul(ik * wm[0, 0], ik * wm[0, 1], u[2][0, 0], u[2][0, 1])
            alo, ahi = SB._imul(wx[0, 0], wx[0, 1], u[0][0, 0], u[0][0, 1])
            blo, bhi = SB._imul(wy[0, 0], wy[0, 1], u[1][0, 0], u[1][0, 1])
            if qlo > 0.0:
                boxes += 1
                narrower += math.sqrt(qhi) - math.sqrt(qlo) < (ahi + bhi + dhi) - (alo + blo + dlo)
    assert boxes >= 180 and narrower >= 0.9 * boxes, (boxes, narrower)


@settings(max_examples=200, deadline=None)
@given(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-2.0, 2.0),
       st.floats(-1.0, 1.0), st.floats(0.0, 1.0), st.floats(-1.0, 1.0), st.floats(0.0, 1.0))
def test_the_range_of_a_quadratic_form_over_a_rectangle(qa, qb, qc, a0, da, b0, db):
    """_qf_range: the quadratic form's range over a rectangle, against a 101 x 101 grid: it
    encloses every grid value and is attained up to the grid's resolution."""
    import contact_modes.sound as SB

    lo, hi = SB._qf_range(qa, qb, qc, a0, a0 + da, b0, b0 + db)
    A, B = np.meshgrid(np.linspace(a0, a0 + da, 101), np.linspace(b0, b0 + db, 101))
    Q = qa * A * A + 2 * qb * A * B + qc * B * B
    scale = 1e-9 * (1.0 + np.abs(Q).max())
    assert lo <= Q.min() + scale and hi >= Q.max() - scale
    # attained: within the grid's step of a grid value (|dQ| <= |grad| * step)
    step = max(da, db) / 100.0
    slack = 4.0 * (abs(qa) + abs(qb) + abs(qc)) * 3.0 * step + scale
    assert lo >= Q.min() - slack and hi <= Q.max() + slack


def test_the_arc_parameter_is_least_at_a_corner_of_its_rectangle(s1, s2):
    """docs/robust-cones.md, section 2: with u_xy, G_xy and IF fixed, the arc parameter sigma
    of (G_m, u_m) = (a, b) has only maxima inside a rectangle, so its least value there is at a
    corner, and it never exceeds the in-plane root. Checked on a 41 x 41 grid of rectangles
    drawn around S1's and S2's arc ends (500 of them)."""
    import contact_modes.sound as SB

    checked = 0
    rng = np.random.default_rng(23)
    for scn in (s1, s2):
        su = _setup(scn)
        ndim, ik = su[2], 1.0 / su[1][1] ** 2
        for _ in range(250):
            phi = r(rng.uniform(40.0, 89.0))
            M, _ = _model_at(scn, su, phi, -np.ones(ndim), np.ones(ndim))
            if M is None:
                continue
            j = SB.S_W1 if rng.random() < 0.5 else SB.S_W2
            ux, uy = M[j][0, 0], M[j + 1][0, 0]
            gy, IF = M[SB.S_G + 1][0, 0], M[SB.S_IF][0, 0]
            alo, ahi = M[SB.S_G + 2][0]
            blo, bhi = M[j + 2][0]
            uu = ux * ux + uy * uy
            grid = np.array([[SB._sig_ab(a, b, gy, uu, uy, IF, ik)
                              for a in np.linspace(alo, ahi, 41)]
                             for b in np.linspace(blo, bhi, 41)])
            if not np.all(grid > 0.0):
                continue
            corners = [SB._sig_ab(a, b, gy, uu, uy, IF, ik) for a in (alo, ahi)
                       for b in (blo, bhi)]
            s0 = -(gy * gy * IF - 1.0) / (uy * gy * IF + math.sqrt(
                (uy * gy * IF) ** 2 - uu * IF * (gy * gy * IF - 1.0)))
            assert grid.min() >= min(corners) - 1e-12 * abs(min(corners))
            assert grid.max() <= s0 * (1.0 + 1e-12)
            checked += 1
    assert checked >= 400


# ------------------------------------------------------------------------------------------
# a face's rotated search (docs/robust-cones.md, section 2, rotated search of a face)
# ------------------------------------------------------------------------------------------

def _s2_face(s2):
    """S2's arguments and the face of its costly 80-85 deg sub-boxes: grasp x, y and vertex 1 x
    free, CoM x at its lower and CoM y at its upper bound, folded into the base values."""
    orc = SoundOracle(s2, s2.mode)
    args = orc.vertices._args[:8]
    fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim = orc._extra[:9]
    assert ndim == 5
    zlo = np.array([-1.0, -1.0, -1.0, -1.0, 1.0])
    zhi = np.array([1.0, 1.0, 1.0, -1.0, 1.0])
    base0m, bdimm = base0.copy(), bdim.copy()
    for k in range(base0.shape[0]):
        j = int(bdim[k])
        if j >= 3:
            base0m[k] = base0[k] + bhw[k] * zlo[j]
            bdimm[k] = -1
    return args, (fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim), zlo, zhi, base0m, bdimm


def test_a_rotated_sub_box_encloses_the_model_over_its_parallelepiped(s2):
    """model() over a parallelepiped z = zc + rot u, u in [-1, 1]^3 (the sub-boxes of a face's
    rotated search): at 40 random u in each of 6 random parallelepipeds, the model at the point
    (a zero-width box) lies in every slot's value enclosure, and its central difference along
    u_l in row l (the forward-mode rows are the derivatives along the rotated axes)."""
    import contact_modes.sound as SB

    args, extra, _, _, base0m, bdimm = _s2_face(s2)
    fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim = extra
    rng = np.random.default_rng(3)
    gx0, gy0 = s2.grasp.position
    checked = 0
    for _ in range(6):
        phi = r(rng.uniform(75.0, 85.0))
        gx, gy = gx0 + rng.uniform(-0.002, 0.002), gy0 + rng.uniform(-0.002, 0.002)
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        zc = rng.uniform(-0.5, 0.5, 3)
        rot = q * rng.uniform(0.05, 0.4, 3)  # column l: the image of u_l
        flag = np.zeros(1, dtype=np.int64)
        dum = np.zeros(3)
        M = SB.model(phi, gx, gy, *args, fingers, base0m, bdimm, bhw, nv, ns, dum, dum, flag,
                     True, rot, zc)
        assert flag[0] == 0 and M.shape == (SB.NSLOT, 5, 2)

        def at(z, phi=phi, gx=gx, gy=gy, flag=flag):
            return SB.model(phi, gx, gy, *args, fingers, base0m, bdimm, bhw, nv, ns, z, z,
                            flag, True, NOROT, z)[:, 0, 0]

        for u in rng.uniform(-1.0, 1.0, (40, 3)):
            v = at(zc + rot @ u)
            tol_v = 1e-9 * (1.0 + np.abs(v))
            assert np.all(M[:, 0, 0] - tol_v <= v) and np.all(v <= M[:, 0, 1] + tol_v)
            for li in range(3):
                h = 1e-5
                d = (at(zc + rot @ (u + h * np.eye(3)[li])) -
                     at(zc + rot @ (u - h * np.eye(3)[li]))) / (2 * h)
                tol_d = 1e-4 * (1.0 + np.abs(d))
                assert np.all(M[:, li + 1, 0] - tol_d <= d), li
                assert np.all(d <= M[:, li + 1, 1] + tol_d), li
            checked += 1
    assert flag[0] == 0 and checked == 240


def test_the_rotated_search_of_a_face_bounds_its_candidate(s2):
    """_face_rot on quarters of the face above (grasp x and vertex 1 x halved), for the upper
    edge's psi = pi/2 arc end at 80-85 deg (where S2's search spent most of its sub-boxes), on
    those where that arc end is admissible throughout: when it certifies, the candidate at 3000
    random points of the face outside the axis boxes it hands back is at most its bound, and
    that bound is at most L + tol; it must certify most of them."""
    import contact_modes.sound as SB

    args, extra, zlo0, zhi0, base0m, bdimm = _s2_face(s2)
    fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim = extra
    omega = args[0]
    ik = 1.0 / kappa**2
    tol = math.radians(0.04)
    rng = np.random.default_rng(4)
    gx0, gy0 = s2.grasp.position
    free = np.array([0, 1, 2])
    tried = certified = 0
    for _ in range(10):
        phi = r(rng.uniform(80.0, 85.0))
        gx, gy = gx0 + rng.uniform(-0.002, 0.002), gy0 + rng.uniform(-0.002, 0.002)
        pt = (phi, gx, gy, *args, fingers, kappa, base0, bdim, bhw, nv, ns, nc)
        for q0 in (-1.0, 0.0):
            for q2 in (-1.0, 0.0):
                zlo, zhi = zlo0.copy(), zhi0.copy()
                zlo[0], zhi[0], zlo[2], zhi[2] = q0, q0 + 1.0, q2, q2 + 1.0
                pc = np.empty(8)
                SB.point_cone(0.5 * (zlo + zhi), *pt, pc)
                assert pc[6] == 0
                ref = e_a = pc[1]  # the upper edge at the face's centre: its branch
                flag = np.zeros(1, dtype=np.int64)
                M = SB.model(phi, gx, gy, *args, fingers, base0m, bdimm, bhw, nv, ns, zlo[free],
                             zhi[free], flag, False, NOROT, zlo[free])
                WC, RC, LC = np.zeros((6, 5, 2)), np.zeros((4, 5, 2)), np.zeros((3, 5, 2))
                A, amode, _, _ = SB.cand_angle(M, SB.C_END1, 0.0, 1, 0, omega, ik, e_a, -1.0,
                                               flag, WC, RC, LC, 0, zlo, zhi, free, -1, pt)
                if flag[0] != 0 or amode != 0:
                    continue  # not admissible throughout: the search splits such a face first
                tried += 1
                Af = np.zeros((ndim + 2, 2))
                Af[0], Af[ndim + 1], Af[1:4] = A[0], A[4], A[1:4]
                zs = zlo + rng.random((3000, ndim)) * (zhi - zlo)
                vals = np.array([-(e_a + math.remainder(
                    SB.point_candidate(z, SB.C_END1, 0.0, 0, *pt) - e_a, 2 * math.pi))
                    for z in zs])
                L = np.nanmax(vals) - 0.5 * tol
                hlo, hhi = np.empty((SB.ROT_HAND, ndim)), np.empty((SB.ROT_HAND, ndim))
                stats = np.zeros(4, dtype=np.int64)
                rok, U, boxes, nh, L2 = SB._face_rot(
                    Af, 1, ref, L, tol, SB.ROT_BUDGET, SB.C_END1, 0.0, e_a, zlo, zhi, *pt[:12],
                    kappa, base0, bdim, bhw, nv, ns, nc, pt, stats, hlo, hhi)
                assert L2 >= L and boxes <= SB.ROT_BUDGET + 1
                if rok != 1:
                    continue
                certified += 1
                assert U <= L2 + tol
                handed = np.zeros(len(zs), dtype=bool)
                for k in range(nh):
                    handed |= np.all((zs >= hlo[k] - 1e-12) & (zs <= hhi[k] + 1e-12), axis=1)
                ok = np.isfinite(vals) & ~handed
                assert ok.sum() > 1000
                assert np.all(vals[ok] <= U + 1e-12), (math.degrees(phi), np.max(vals[ok]) - U)
    assert tried >= 5 and certified >= tried // 2, (tried, certified)
