"""Benchmark: time per motion cone (nominal, robust with 16 and 32 vertices) and edge error
against a brute-force reference (dense sampling of the WS-LS arc plus bounded refinement).

Run: ``python bench/bench_cones.py [--repeat N]``. Prints a table; no assertions.
Targets (issue 2): nominal <= 20 us, robust 32-vertex <= 300 us, error <= 0.01 deg.
"""

from __future__ import annotations

import argparse
import math
import timeit

import numpy as np
from scipy import optimize

from contact_modes import motion_cone, nominal_oracle, robust_motion_cone, vertex_oracle
from contact_modes.cones import ConeOracle, box_vertices, uncertainty_dims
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


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=2000)
    args = ap.parse_args(argv)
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
    rows.append(("robust 16 vertices S1 (oracle)", time_us(
        lambda: v1.cone(a1, s1.grasp.position), args.repeat), err_vertices(s1, a1)))
    rows.append(("robust 16 vertices S1 (API)", time_us(lambda: robust_motion_cone(s1, a1),
                                                        args.repeat), math.nan))
    rows.append(("robust 32 vertices S2 (oracle)", time_us(
        lambda: v2.cone(a2, s2.grasp.position), args.repeat), err_vertices(s2, a2)))
    rows.append(("robust 32 vertices S2 (API)", time_us(lambda: robust_motion_cone(s2, a2),
                                                        args.repeat), math.nan))
    rows.append(("robust box S1 61deg (method=box)", time_us(
        lambda: robust_motion_cone(s1, math.radians(61), method="box"), 3), math.nan))
    print(f"| {'cone':<34} | {'time (us)':>10} | {'max edge error (deg)':>20} |")
    print(f"|{'-' * 36}|{'-' * 12}|{'-' * 22}|")
    for name, t, e in rows:
        es = "-" if math.isnan(e) else f"{e:.2e}"
        print(f"| {name:<34} | {t:>10.1f} | {es:>20} |")


if __name__ == "__main__":
    main()
