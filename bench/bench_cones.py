"""Benchmark: time per motion cone (nominal, robust with 16 and 32 vertices) and edge error
against a brute-force reference (dense sampling of the WS-LS arc plus bounded refinement).

Run: ``python bench/bench_cones.py [--repeat N] [--fresh N] [--accuracy] [--one-pass s1|s2]``.
Prints tables; no assertions. Targets (issue 2): nominal <= 20 us, robust 32-vertex <= 300 us,
error <= 0.01 deg. Issue 11: the sound robust cone (the default) against the vertex rule per
query on FRESH states (every query a distinct angle and grasp; nothing is cached per state),
and with ``--accuracy`` its under-width against the true worst case over the box (dense
samples plus differential evolution) on 1-deg grids of S1 and S2. ``--one-pass`` only runs the
fresh sound queries of one scenario once, for an instruction count under callgrind.
"""

from __future__ import annotations

import argparse
import math
import timeit

import numpy as np
from scipy import optimize

from contact_modes import motion_cone, nominal_oracle, robust_motion_cone, vertex_oracle
from contact_modes.cones import ConeOracle, box_vertices, sound_oracle, uncertainty_dims
from contact_modes.geometry import GRAVITY, rot
from rrt_inhand import load_scenario


def brute_force_edges(scn, angle, grasp, z=None, n=50_000):
    """Reference cone of a one-sticking-contact or two-sliding-contact mode, by sampling
    psi in [0, pi/2] (MECHANICS 3 and 5) and refining each extreme with a bounded 1-D search."""
    from contact_modes.cones import param_batch

    d = len(uncertainty_dims(scn))
    p = param_batch(scn, np.zeros((1, d)) if z is None else z[None, :])
    g = np.array(grasp) + p.grasp_off[0]
    R = rot(angle)
    tau = p.tau[0]
    m = p.mass[0]
    rc = R @ (p.com[0] - g)
    G = np.array([0.0, -m * GRAVITY, -m * GRAVITY * rc[0]])
    om = scn.mode.omega
    rays, rs, ns = [], [], []
    for c in scn.mode.contacts:
        s = scn.surface(c.surface)
        n_ = np.array(s.normal)
        t_ = np.array([n_[1], -n_[0]])
        mu = p.surf_mu[0][[x.name for x in scn.surfaces].index(c.surface)]
        r = R @ (p.verts[0][c.vertex] - g)
        rs.append(r)
        ns.append(n_)
        if c.slide == 0:
            rays += [n_ + mu * t_, n_ - mu * t_]
        else:
            rays.append(n_ - mu * c.slide * t_)
    rr = rs * (2 if len(rs) == 1 else 1)
    w = [np.array([f[0], f[1], r[0] * f[1] - r[1] * f[0]]) for f, r in zip(rays, rr, strict=True)]
    if len(rs) == 1:
        r = rs[0]
        e = np.array([om * r[1], -om * r[0], om])
    else:
        A = np.array(ns)
        b = np.array([-om * (n_ @ np.array([-r[1], r[0]])) for n_, r in zip(ns, rs, strict=True)])
        e = np.array([*np.linalg.solve(A, b), om])
    D = 1.0 / tau

    def direction(psi):
        u = np.array([math.cos(psi), math.sin(psi)])
        a = w[0] * u[0] + w[1] * u[1]
        qa, qb, qc = a @ (D * a), 2 * a @ (D * G), G @ (D * G) - 1
        s = (-qb + math.sqrt(qb * qb - 4 * qa * qc)) / (2 * qa)
        W = G + s * a
        dvec = (W[2] / (tau[2] * om)) * e[:2] - W[:2] / tau[0]
        return math.atan2(dvec[1], dvec[0]), om * W[2]

    psis = np.linspace(0, math.pi / 2, n)
    vals = np.array([direction(x) for x in psis])
    adm = vals[:, 1] > 0
    # candidate edge points: sampled extremes (refined), arc ends, and the W_m = 0 roots
    # (edge kind (b), MECHANICS 5) found by bisection between samples of opposite sign
    cands = [psis[i] for i in (0, n - 1) if adm[i]]
    for i in np.nonzero(adm[1:] != adm[:-1])[0]:
        cands.append(optimize.brentq(lambda x: direction(x)[1], psis[i], psis[i + 1],
                                     xtol=1e-15))
    idx = np.nonzero(adm)[0]
    ang = np.unwrap(vals[idx, 0])
    ref = ang[0]
    for i, sgn in ((int(np.argmin(ang)), 1.0), (int(np.argmax(ang)), -1.0)):
        j = idx[i]
        # stay on admissible samples: beyond them the direction is not in the cone
        lo_b = psis[j - 1] if j > 0 and adm[j - 1] else psis[j]
        hi_b = psis[j + 1] if j < n - 1 and adm[j + 1] else psis[j]
        if hi_b <= lo_b:
            continue
        r = optimize.minimize_scalar(
            lambda x, s=sgn: s * (ref + math.remainder(direction(x)[0] - ref, 2 * math.pi)),
            bounds=(lo_b, hi_b), method="bounded", options={"xatol": 1e-12})
        cands.append(float(r.x))
    # unwrap every candidate against the continuous sampled curve
    th = []
    for x in cands:
        k = int(np.clip(np.searchsorted(psis[idx], x), 0, len(idx) - 1))
        th.append(ang[k] + math.remainder(direction(x)[0] - ang[k], 2 * math.pi))
    th += [float(ang.min()), float(ang.max())]
    return min(th), max(th)


def time_us(fn, repeat):
    n = max(1, repeat)
    return min(timeit.repeat(fn, number=n, repeat=5)) / n * 1e6


FRESH_SCENARIOS = (("s1-single-pivot", (60.0, 89.0)), ("s2-two-point", (40.0, 85.0)))


def fresh_states(scn, lo_deg, hi_deg, n, seed=0):
    """n distinct (angle, grasp) states: angles spread over the range, grasps offset by up to
    2 mm from the scenario's (so no two queries share a state)."""
    rng = np.random.default_rng(seed)
    ang = np.radians(rng.uniform(lo_deg, hi_deg, n))
    g0 = np.array(scn.grasp.position)
    gs = g0 + rng.uniform(-0.002, 0.002, size=(n, 2))
    return [(float(a), (float(g[0]), float(g[1]))) for a, g in zip(ang, gs, strict=True)]


def time_fresh(orcs, states, passes):
    """Per-query times (us), shape (len(orcs), len(states)): each state's best of ``passes``.

    The oracles take turns on each state, so a change of host speed (up to 1.5x within minutes
    on a shared machine) hits all of them alike and their ratio stays meaningful."""
    out = np.full((len(orcs), len(states)), np.inf)
    clock = timeit.default_timer
    for _ in range(max(1, passes)):
        for i, (a, g) in enumerate(states):
            for k, orc in enumerate(orcs):
                t = clock()
                orc.cone(a, g)
                out[k, i] = min(out[k, i], (clock() - t) * 1e6)
    return out


def fresh_table(n, passes=5):
    rows = []
    for name, rng_deg in FRESH_SCENARIOS:
        scn = load_scenario(name)
        states = fresh_states(scn, *rng_deg, n)
        v, snd = vertex_oracle(scn), sound_oracle(scn)
        v.cone(*states[0])
        snd.cone(*states[0])  # JIT warm-up, not timed below
        b0 = snd.stats.copy()
        for a, g in states:
            snd.cone(a, g)
        boxes = (snd.stats - b0)[0] / len(states)
        tv, ts = time_fresh((v, snd), states, passes)
        empty_s = sum(snd.cone(a, g) is None for a, g in states)
        empty_v = sum(v.cone(a, g) is None for a, g in states)
        rows.append((f"{name[:2].upper()} ({len(v)} vertices)", tv, ts, boxes, empty_v, empty_s))
    print(f"\nsound vs vertex rule, {n} fresh states each (us per query, each state's best of "
          f"{passes} passes, the two methods in turn)")
    print(f"| {'scenario':<17} | {'vertex mean':>11} | {'sound mean':>10} | {'sound median':>12} "
          f"| {'sound p90':>9} | {'sound max':>9} | {'ratio (mean)':>12} | {'boxes/query':>11} "
          f"| {'empty v/s':>9} |")
    print("|" + "|".join("-" * (w + 2) for w in (17, 11, 10, 12, 9, 9, 12, 11, 9)) + "|")
    for name, tv, ts, boxes, ev, es in rows:
        print(f"| {name:<17} | {tv.mean():>11.1f} | {ts.mean():>10.1f} | {np.median(ts):>12.1f} "
              f"| {np.percentile(ts, 90):>9.1f} | {ts.max():>9.1f} | {ts.mean() / tv.mean():>12.1f} "
              f"| {boxes:>11.1f} | {f'{ev}/{es}':>9} |")


def true_worst(scn, a, g, ref, seed=0):
    """Independent worst case of each edge over the box: exact per-point cones at the vertices,
    201 points along every box edge and 20000 random points, refined by differential evolution."""
    from scipy.optimize import differential_evolution

    d = len(uncertainty_dims(scn))
    V = box_vertices(d)
    t = np.linspace(-1, 1, 201)
    pts = [V, np.random.default_rng(seed).uniform(-1, 1, (20000, d))]
    for v in V:
        for j in range(d):
            if v[j] < 0:
                P = np.tile(v, (len(t), 1))
                P[:, j] = t
                pts.append(P)
    P = np.vstack(pts)

    def edges(Z):
        lo, hi, _ = ConeOracle(scn, scn.mode, np.atleast_2d(Z)).cones(a, g)
        lu = ref + np.remainder(lo - ref + math.pi, 2 * math.pi) - math.pi
        return lu, lu + (hi - lo)

    lu, hu = edges(P)
    if np.isnan(lu).any():
        return None
    best = [lu.max(), hu.min()]
    for side, x0 in ((0, P[np.argmax(lu)]), (1, P[np.argmin(hu)])):
        f = (lambda x: -edges(np.asarray(x).T)[0]) if side == 0 else \
            (lambda x: edges(np.asarray(x).T)[1])
        r = differential_evolution(f, [(-1, 1)] * d, seed=seed, x0=x0, tol=1e-12, maxiter=300,
                                   popsize=20, polish=False, vectorized=True, updating="deferred")
        best[side] = max(best[side], -r.fun) if side == 0 else min(best[side], r.fun)
    return float(best[0]), float(best[1])


def accuracy_table():
    print("\nsound cone against the true worst case over the box (deg; 1-deg grids, initial grasp)")
    print(f"| {'scenario':<8} | {'states':>6} | {'max under-width per edge':>24} | "
          f"{'max over-width (must be <= 0)':>29} | {'vertex rule max over-width':>26} |")
    print("|" + "|".join("-" * (w + 2) for w in (8, 6, 24, 29, 26)) + "|")
    for name, (a0, a1) in (("s1-single-pivot", (60, 89)), ("s2-two-point", (40, 85))):
        scn = load_scenario(name)
        g = scn.grasp.position
        under, over, vover = 0.0, -math.inf, 0.0
        n = 0
        for deg in range(a0, a1 + 1):
            a = math.radians(deg)
            v = robust_motion_cone(scn, a, method="vertex")
            c = robust_motion_cone(scn, a)
            if v is None:
                continue
            tw = true_worst(scn, a, g, v.mid)
            if tw is None or c is None:
                continue
            lo, hi = tw
            clo = lo + math.remainder(c.lo - lo, 2 * math.pi)
            chi = clo + c.width
            n += 1
            under = max(under, clo - lo, hi - chi)
            over = max(over, lo - clo, chi - hi)
            vlo = lo + math.remainder(v.lo - lo, 2 * math.pi)
            vover = max(vover, lo - vlo, vlo + v.width - hi)
        print(f"| {name[:2].upper():<8} | {n:>6} | {math.degrees(under):>24.4f} | "
              f"{math.degrees(over):>29.2e} | {math.degrees(vover):>26.3f} |")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2000)
    ap.add_argument("--fresh", type=int, default=300, help="fresh states per scenario (sound)")
    ap.add_argument("--passes", type=int, default=5,
                    help="passes over the fresh states; each state's best time is kept")
    ap.add_argument("--accuracy", action="store_true", help="sound vs true worst case (slow)")
    ap.add_argument("--one-pass", choices=("s1", "s2"), metavar="{s1,s2}",
                    help="only one query per fresh state of S1 or S2 (sound), nothing printed: "
                         "for an instruction count under callgrind (docs/robust-cones.md, 6)")
    args = ap.parse_args(argv)
    if args.one_pass:
        name, rng = FRESH_SCENARIOS[0 if args.one_pass == "s1" else 1]
        scn = load_scenario(name)
        orc = sound_oracle(scn)
        for a, g in fresh_states(scn, *rng, args.fresh):
            orc.cone(a, g)
        return
    s1 = load_scenario("s1-single-pivot")
    s2 = load_scenario("s2-two-point")
    a1, a2 = math.radians(70), math.radians(60)
    motion_cone(s1, a1)
    robust_motion_cone(s1, a1)
    robust_motion_cone(s2, a2)  # JIT warm-up
    o1, v1, v2 = nominal_oracle(s1), vertex_oracle(s1), vertex_oracle(s2)
    rows = []

    def err_nominal(scn, a):
        c = motion_cone(scn, a)
        lo, hi = brute_force_edges(scn, a, scn.grasp.position)
        return max(abs(math.degrees(c.lo - lo)), abs(math.degrees(c.hi - hi)))

    def err_vertices(scn, a):
        zs = box_vertices(len(uncertainty_dims(scn)))
        lo, hi, _ = ConeOracle(scn, scn.mode, zs).cones(a, scn.grasp.position)
        e = 0.0
        for z, l_, h_ in zip(zs, lo, hi, strict=True):
            bl, bh = brute_force_edges(scn, a, scn.grasp.position, z, n=5_000)
            e = max(e, abs(math.degrees(math.remainder(l_ - bl, 2 * math.pi))),
                    abs(math.degrees(math.remainder(h_ - bh, 2 * math.pi))))
        return e

    rows.append(("nominal S1 70deg (oracle)", time_us(lambda: o1.cone(a1, s1.grasp.position),
                                                       args.repeat), err_nominal(s1, a1)))
    rows.append(("nominal S1 70deg (motion_cone)", time_us(lambda: motion_cone(s1, a1),
                                                           args.repeat), err_nominal(s1, a1)))
    rows.append(("nominal S2 60deg (motion_cone)", time_us(lambda: motion_cone(s2, a2),
                                                           args.repeat), err_nominal(s2, a2)))
    rows.append(("robust 16 vertices S1 (vertex oracle)", time_us(
        lambda: v1.cone(a1, s1.grasp.position), args.repeat), err_vertices(s1, a1)))
    rows.append(("robust sound S1 70deg (API)", time_us(lambda: robust_motion_cone(s1, a1),
                                                        max(1, args.repeat // 100)), math.nan))
    rows.append(("robust 32 vertices S2 (vertex oracle)", time_us(
        lambda: v2.cone(a2, s2.grasp.position), args.repeat), err_vertices(s2, a2)))
    rows.append(("robust sound S2 60deg (API)", time_us(lambda: robust_motion_cone(s2, a2),
                                                        max(1, args.repeat // 100)), math.nan))
    rows.append(("robust box S1 61deg (method=box)", time_us(
        lambda: robust_motion_cone(s1, math.radians(61), method="box"), 3), math.nan))
    rows.append(("robust 16 vertices S1 (vertex API)", time_us(
        lambda: robust_motion_cone(s1, a1, method="vertex"), args.repeat), math.nan))
    print(f"| {'cone':<34} | {'time (us)':>10} | {'max edge error (deg)':>20} |")
    print(f"|{'-' * 36}|{'-' * 12}|{'-' * 22}|")
    for name, t, e in rows:
        es = "-" if math.isnan(e) else f"{e:.2e}"
        print(f"| {name:<34} | {t:>10.1f} | {es:>20} |")
    fresh_table(args.fresh, args.passes)
    if args.accuracy:
        accuracy_table()


if __name__ == "__main__":
    main()
