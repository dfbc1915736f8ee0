"""Scalar closed-form motion-cone kernel (MECHANICS.md sections 3-5). This Python source is the
reference: by default its C port (``_native/kernel.c``, the same operations in the same order)
runs, else numba compiles it, else it runs as plain Python (:mod:`contact_modes._jit`).
Everything here takes plain floats and small arrays so that numba can compile it; the public,
validated API lives in :mod:`contact_modes.cones`.

Notation: the load set ``WS = {G + t1 w1 + t2 w2 : t >= 0}`` (paper eq. 3) meets the limit
surface ``W^T D W = 1`` (eq. 1, ``D = diag(1/tau)``) in an arc of the ellipse
``t^T Q t + 2 b^T t + c = 0``, parameterised as ``t(th) = t_c + P (cos th, sin th)``. The gripper
direction per unit ``alpha`` is ``d = Md W`` (section 5), so it traces
``d_c + U cos th + V sin th``.
"""

from __future__ import annotations

import math

import numpy as np

from .constants import GRAVITY as G_ACC
from .constants import TWO_PI

# status codes (keep in sync with cones.STATUS_TEXT)
OK = 0
EMPTY = 1          # no admissible arc point (rotation cannot be kept with translation only)
CANNOT_HOLD = 2    # G^T D G >= 1: the grasp cannot hold the object against gravity
CONTRADICTION = 3  # a sliding contact's velocity contradicts its declared slide sign
DEGENERATE = 4     # unsupported or degenerate mode (parallel normals, no rotation DoF)
SPLIT = 5          # non-empty; admissible arc fell in two disjoint direction arcs, wider kept

KIND_NONE = 0
KIND_STICK = 1     # one sticking contact: two force rays, 1-D EMS
KIND_SLIDE2 = 2    # two sliding contacts: two force rays, 1-D EMS
KIND_SLIDE1 = 3    # one sliding contact: one force ray, 2-D EMS


def _wrap(a):
    """Angle wrapped into (-pi, pi]."""
    a = a + math.pi
    a = a - TWO_PI * math.floor(a / TWO_PI)
    if a <= 0.0:
        a += TWO_PI
    return a - math.pi


def _mod2pi(a):
    a = a - TWO_PI * math.floor(a / TWO_PI)
    if a >= TWO_PI:
        a -= TWO_PI
    return a


def _trig_roots(a, b, c):
    """Roots of ``a + b cos th + c sin th = 0`` as (n, r1, r2)."""
    r = math.hypot(b, c)
    if r <= 1e-300 or abs(a) > r:
        return 0, 0.0, 0.0
    base = math.atan2(c, b)
    delta = math.acos(max(-1.0, min(1.0, -a / r)))
    return 2, base + delta, base - delta


def contact_geometry(j, phi, gx, gy, ctype, cidx, eidx, along, snormal, verts, surf_mu, corner_mu):
    """World lever arm ``r`` (contact minus grasp centre), inward normal ``n`` and mu of contact j."""
    c = math.cos(phi)
    s = math.sin(phi)
    nv = verts.shape[0]
    if ctype[j] == 0:
        px = verts[cidx[j], 0]
        py = verts[cidx[j], 1]
        nx = snormal[j, 0]
        ny = snormal[j, 1]
        mu = surf_mu[eidx[j]]
    else:
        k = cidx[j]
        ax = verts[k, 0]
        ay = verts[k, 1]
        bx = verts[(k + 1) % nv, 0]
        by = verts[(k + 1) % nv, 1]
        ln = math.hypot(bx - ax, by - ay)
        ux = (bx - ax) / ln
        uy = (by - ay) / ln
        px = ax + along[j] * ux
        py = ay + along[j] * uy
        # inward normal of a CCW polygon's face, rotated to the world
        nx = c * (-uy) - s * ux
        ny = s * (-uy) + c * ux
        mu = corner_mu[eidx[j]]
    dx = px - gx
    dy = py - gy
    rx = c * dx - s * dy
    ry = s * dx + c * dy
    return rx, ry, nx, ny, mu


def loads(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
          com, mass, verts, surf_mu, corner_mu, out):
    """Fill ``out`` (4, 3) with rows G, w1, w2, e (wrenches about the grasp centre; EMS twist).

    Returns a status code. ``w2`` is zero for :data:`KIND_SLIDE1`; ``e`` is then the rotation
    about the contact and the sliding direction is returned through ``out[3]``'s partner: the
    caller recomputes ``t`` from :func:`contact_geometry`.
    """
    c = math.cos(phi)
    s = math.sin(phi)
    dx = com[0] - gx
    dy = com[1] - gy
    rcx = c * dx - s * dy
    wg = mass * G_ACC
    out[0, 0] = 0.0
    out[0, 1] = -wg
    out[0, 2] = -wg * rcx
    if kind == KIND_STICK or kind == KIND_SLIDE1:
        rx, ry, nx, ny, mu = contact_geometry(0, phi, gx, gy, ctype, cidx, eidx, along, snormal,
                                              verts, surf_mu, corner_mu)
        tx = ny
        ty = -nx
        if kind == KIND_STICK:
            f1x = nx + mu * tx
            f1y = ny + mu * ty
            f2x = nx - mu * tx
            f2y = ny - mu * ty
        else:
            f1x = nx - mu * slide[0] * tx
            f1y = ny - mu * slide[0] * ty
            f2x = 0.0
            f2y = 0.0
        out[1, 0] = f1x
        out[1, 1] = f1y
        out[1, 2] = rx * f1y - ry * f1x
        out[2, 0] = f2x
        out[2, 1] = f2y
        out[2, 2] = rx * f2y - ry * f2x
        out[3, 0] = omega * ry
        out[3, 1] = -omega * rx
        out[3, 2] = omega
        return OK
    if kind == KIND_SLIDE2:
        r1x, r1y, n1x, n1y, mu1 = contact_geometry(0, phi, gx, gy, ctype, cidx, eidx, along,
                                                   snormal, verts, surf_mu, corner_mu)
        r2x, r2y, n2x, n2y, mu2 = contact_geometry(1, phi, gx, gy, ctype, cidx, eidx, along,
                                                   snormal, verts, surf_mu, corner_mu)
        t1x, t1y, t2x, t2y = n1y, -n1x, n2y, -n2x
        f1x = n1x - mu1 * slide[0] * t1x
        f1y = n1y - mu1 * slide[0] * t1y
        f2x = n2x - mu2 * slide[1] * t2x
        f2y = n2y - mu2 * slide[1] * t2y
        out[1, 0] = f1x
        out[1, 1] = f1y
        out[1, 2] = r1x * f1y - r1y * f1x
        out[2, 0] = f2x
        out[2, 1] = f2y
        out[2, 2] = r2x * f2y - r2y * f2x
        # EMS: normal velocity zero at both contacts, omega fixed (MECHANICS section 4)
        det = n1x * n2y - n1y * n2x
        if abs(det) < 1e-12:
            return DEGENERATE
        rhs1 = -omega * (n1x * (-r1y) + n1y * r1x)
        rhs2 = -omega * (n2x * (-r2y) + n2y * r2x)
        vx = (rhs1 * n2y - n1y * rhs2) / det
        vy = (n1x * rhs2 - rhs1 * n2x) / det
        vt1 = t1x * (vx - omega * r1y) + t1y * (vy + omega * r1x)
        vt2 = t2x * (vx - omega * r2y) + t2y * (vy + omega * r2x)
        if vt1 * slide[0] <= 1e-12 or vt2 * slide[1] <= 1e-12:
            return CONTRADICTION
        out[3, 0] = vx
        out[3, 1] = vy
        out[3, 2] = omega
        return OK
    return DEGENERATE


def arc_setup(G, w1, w2, tau, arc):
    """Ellipse of ``WS ∩ LS`` in t-space; fills ``arc`` (10,) = tc1 tc2 P11 P12 P21 P22 th0 L.

    Returns a status code. ``th0`` is the parameter of the ``psi = 0`` end (``t = (s0, 0)``) and
    the arc runs counter-clockwise over ``[th0, th0 + L]`` to the ``psi = pi/2`` end.
    """
    d1 = 1.0 / tau[0]
    d2 = 1.0 / tau[1]
    d3 = 1.0 / tau[2]
    q11 = d1 * w1[0] * w1[0] + d2 * w1[1] * w1[1] + d3 * w1[2] * w1[2]
    q12 = d1 * w1[0] * w2[0] + d2 * w1[1] * w2[1] + d3 * w1[2] * w2[2]
    q22 = d1 * w2[0] * w2[0] + d2 * w2[1] * w2[1] + d3 * w2[2] * w2[2]
    b1 = d1 * w1[0] * G[0] + d2 * w1[1] * G[1] + d3 * w1[2] * G[2]
    b2 = d1 * w2[0] * G[0] + d2 * w2[1] * G[1] + d3 * w2[2] * G[2]
    cc = d1 * G[0] * G[0] + d2 * G[1] * G[1] + d3 * G[2] * G[2] - 1.0
    if cc >= 0.0:
        return CANNOT_HOLD
    detq = q11 * q22 - q12 * q12
    if detq <= 1e-12 * q11 * q22:
        return DEGENERATE
    tc1 = -(q22 * b1 - q12 * b2) / detq
    tc2 = -(q11 * b2 - q12 * b1) / detq
    k = (q22 * b1 * b1 - 2.0 * q12 * b1 * b2 + q11 * b2 * b2) / detq - cc
    sk = math.sqrt(k)
    l11 = math.sqrt(q11)
    l21 = q12 / l11
    l22 = math.sqrt(max(q22 - l21 * l21, 1e-300))
    arc[0] = tc1
    arc[1] = tc2
    arc[2] = sk / l11
    arc[3] = -sk * l21 / (l11 * l22)
    arc[4] = 0.0
    arc[5] = sk / l22
    s0 = (-b1 + math.sqrt(b1 * b1 - q11 * cc)) / q11
    s1 = (-b2 + math.sqrt(b2 * b2 - q22 * cc)) / q22
    # theta of a t-space point: u = L^T (t - t_c) / sqrt(k)
    th0 = math.atan2(l22 * (0.0 - tc2), l11 * (s0 - tc1) + l21 * (0.0 - tc2))
    th1 = math.atan2(l22 * (s1 - tc2), l11 * (0.0 - tc1) + l21 * (s1 - tc2))
    arc[6] = th0
    arc[7] = _mod2pi(th1 - th0)
    arc[8] = s0
    arc[9] = s1
    return OK


def direction_ellipse(G, w1, w2, e, tau, arc, dell):
    """Fill ``dell`` (12,) with d_c, U, V (gripper directions) and g_c, g_u, g_v (admissibility
    ``omega * W_m``) so that ``d(th) = d_c + U cos th + V sin th``."""
    tc1, tc2, p11, p12, p21, p22 = arc[0], arc[1], arc[2], arc[3], arc[4], arc[5]
    om = e[2]
    kx = e[0] / (tau[2] * om)
    ky = e[1] / (tau[2] * om)
    it1 = 1.0 / tau[0]
    for i in range(3):
        if i == 0:
            a1, a2, a0 = tc1, tc2, 1.0
        elif i == 1:
            a1, a2, a0 = p11, p21, 0.0
        else:
            a1, a2, a0 = p12, p22, 0.0
        wx = a0 * G[0] + a1 * w1[0] + a2 * w2[0]
        wy = a0 * G[1] + a1 * w1[1] + a2 * w2[1]
        wm = a0 * G[2] + a1 * w1[2] + a2 * w2[2]
        dell[2 * i] = -wx * it1 + wm * kx
        dell[2 * i + 1] = -wy * it1 + wm * ky
        dell[6 + i] = om * wm


def seg_range(dell, a, b, res):
    """Unwrapped direction-angle range over th in [a, b]: res (4,) = lo, hi and the th of the
    min and of the max."""
    dcx, dcy, ux, uy, vx, vy = dell[0], dell[1], dell[2], dell[3], dell[4], dell[5]
    # interior extremes: (d_c x V) cos - (d_c x U) sin + U x V = 0
    cA = dcx * vy - dcy * vx
    cB = -(dcx * uy - dcy * ux)
    cC = ux * vy - uy * vx
    nr, r1, r2 = _trig_roots(cC, cA, cB)
    pts = np.empty(4)
    pts[0] = a
    pts[1] = b
    pts[2] = b
    pts[3] = b
    if nr == 2:
        for idx in range(2):
            r = r1 if idx == 0 else r2
            x = a + _mod2pi(r - a)
            if x < b:
                pts[2 + idx] = x
    pts.sort()
    ca = math.cos(pts[0])
    sa = math.sin(pts[0])
    px = dcx + ux * ca + vx * sa
    py = dcy + uy * ca + vy * sa
    a0 = math.atan2(py, px)
    cum = 0.0
    lo = 0.0
    hi = 0.0
    tlo = pts[0]
    thi = pts[0]
    for i in range(1, 4):
        if pts[i] <= pts[i - 1]:
            continue
        ci = math.cos(pts[i])
        si = math.sin(pts[i])
        qx = dcx + ux * ci + vx * si
        qy = dcy + uy * ci + vy * si
        dl = math.atan2(px * qy - py * qx, px * qx + py * qy)
        m = 0.5 * (pts[i] + pts[i - 1])
        cm = math.cos(m)
        sm = math.sin(m)
        mx = dcx + ux * cm + vx * sm
        my = dcy + uy * cm + vy * sm
        tx = -ux * sm + vx * cm
        ty = -uy * sm + vy * cm
        sg = mx * ty - my * tx
        if sg > 0.0 and dl < 0.0:
            dl += TWO_PI
        elif sg < 0.0 and dl > 0.0:
            dl -= TWO_PI
        cum += dl
        if cum < lo:
            lo = cum
            tlo = pts[i]
        if cum > hi:
            hi = cum
            thi = pts[i]
        px = qx
        py = qy
    res[0] = a0 + lo
    res[1] = a0 + hi
    res[2] = tlo
    res[3] = thi


def admissible_pieces(arc, dell, pieces):
    """Admissible sub-intervals of the arc (``omega W_m > 0``); fills pieces (2, 2), returns count."""
    th0 = arc[6]
    ln = arc[7]
    bps = np.empty(4)
    bps[0] = 0.0
    bps[1] = ln
    bps[2] = ln
    bps[3] = ln
    nr, r1, r2 = _trig_roots(dell[6], dell[7], dell[8])
    if nr == 2:
        for idx in range(2):
            r = r1 if idx == 0 else r2
            x = _mod2pi(r - th0)
            if 0.0 < x < ln:
                bps[1 + idx] = x
    bps.sort()
    n = 0
    for i in range(3):
        a = bps[i]
        b = bps[i + 1]
        if b - a <= 1e-12:
            continue
        m = th0 + 0.5 * (a + b)
        g = dell[6] + dell[7] * math.cos(m) + dell[8] * math.sin(m)
        if g > 0.0:
            if n > 0 and abs(pieces[n - 1, 1] - (th0 + a)) < 1e-12:
                pieces[n - 1, 1] = th0 + b  # tangency root: merge
            else:
                pieces[n, 0] = th0 + a
                pieces[n, 1] = th0 + b
                n += 1
    return n


def cone_from_loads(L, tau, res, work):
    """Motion cone for the loads in ``L`` (rows G, w1, w2, e): res = (lo, hi). Returns status."""
    arc = work[0:10]
    dell = work[10:22]
    st = arc_setup(L[0], L[1], L[2], tau, arc)
    if st != OK:
        return st
    direction_ellipse(L[0], L[1], L[2], L[3], tau, arc, dell)
    pieces = np.empty((2, 2))
    n = admissible_pieces(arc, dell, pieces)
    if n == 0:
        return EMPTY
    r = np.empty(4)
    seg_range(dell, pieces[0, 0], pieces[0, 1], r)
    lo = r[0]
    hi = r[1]
    status = OK
    if n == 2:
        seg_range(dell, pieces[1, 0], pieces[1, 1], r)
        lo2 = r[0]
        hi2 = r[1]
        # try to join the two direction arcs on the circle
        shift = lo + _mod2pi(lo2 - lo)
        hi2s = hi2 + (shift - lo2)
        if shift <= hi:
            hi = max(hi, hi2s)
        elif hi2s - TWO_PI >= lo:
            lo = min(lo, shift - TWO_PI)
            hi = max(hi, hi2s - TWO_PI)
        else:
            status = SPLIT
            if hi2 - lo2 > hi - lo:
                lo = lo2
                hi = hi2
    res[0] = lo
    res[1] = hi
    return status


def cone_slide1(L, tau, tx, ty, sl, res):
    """Cone for one sliding contact (2-D EMS): spanned by d(W*) and slide * t."""
    G = L[0]
    w1 = L[1]
    e = L[3]
    d1 = 1.0 / tau[0]
    d2 = 1.0 / tau[1]
    d3 = 1.0 / tau[2]
    q11 = d1 * w1[0] * w1[0] + d2 * w1[1] * w1[1] + d3 * w1[2] * w1[2]
    b1 = d1 * w1[0] * G[0] + d2 * w1[1] * G[1] + d3 * w1[2] * G[2]
    cc = d1 * G[0] * G[0] + d2 * G[1] * G[1] + d3 * G[2] * G[2] - 1.0
    if cc >= 0.0:
        return CANNOT_HOLD
    s = (-b1 + math.sqrt(b1 * b1 - q11 * cc)) / q11
    wx = G[0] + s * w1[0]
    wy = G[1] + s * w1[1]
    wm = G[2] + s * w1[2]
    om = e[2]
    if om * wm <= 0.0:
        return EMPTY
    dx = -wx / tau[0] + wm * e[0] / (tau[2] * om)
    dy = -wy / tau[0] + wm * e[1] / (tau[2] * om)
    a1 = math.atan2(dy, dx)
    a2 = math.atan2(sl * ty, sl * tx)
    dl = _wrap(a2 - a1)
    if abs(dl) >= math.pi - 1e-9 or abs(dl) < 1e-12:
        return DEGENERATE
    if dl > 0.0:
        res[0] = a1
        res[1] = a1 + dl
    else:
        res[0] = a2
        res[1] = a2 - dl
    return OK


def cones_batch(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                grasp_off, com, mass, verts, surf_mu, corner_mu, tau, lo, hi, status):
    """Motion cones for every parameter point (row) of the batch arrays; fills lo, hi, status."""
    n = mass.shape[0]
    L = np.empty((4, 3))
    work = np.empty(22)
    res = np.empty(2)
    for i in range(n):
        px = gx + grasp_off[i, 0]
        py = gy + grasp_off[i, 1]
        st = loads(phi, px, py, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                   com[i], mass[i], verts[i], surf_mu[i], corner_mu[i], L)
        if st == OK:
            if kind == KIND_SLIDE1:
                _, _, nx, ny, _ = contact_geometry(0, phi, px, py, ctype, cidx, eidx, along,
                                                   snormal, verts[i], surf_mu[i], corner_mu[i])
                st = cone_slide1(L, tau[i], ny, -nx, slide[0], res)
            else:
                st = cone_from_loads(L, tau[i], res, work)
        status[i] = st
        if st == OK or st == SPLIT:
            lo[i] = _wrap(res[0])
            hi[i] = lo[i] + (res[1] - res[0])
        else:
            lo[i] = math.nan
            hi[i] = math.nan


NO_COMMON = 6  # every point's cone is non-empty but they share no direction


def intersect_batch(lo, hi, status):
    """Intersection of the arcs ``[lo_i, hi_i]`` on the circle (paper eq. 13).

    Returns (lo, hi, status, split). When the intersection falls in several pieces the widest
    is kept (each piece starts at some ``lo_j``). An empty member makes it empty.
    """
    n = lo.shape[0]
    split = False
    for i in range(n):
        if status[i] != OK and status[i] != SPLIT:
            return math.nan, math.nan, status[i], False
        if status[i] == SPLIT:
            split = True
    if n == 1:
        return lo[0], hi[0], OK, split
    best = -1.0
    best_j = -1
    for j in range(n):
        reach = 1e300
        ok = True
        for i in range(n):
            off = _mod2pi(lo[j] - lo[i])
            w = hi[i] - lo[i]
            if off > w + 1e-15:
                ok = False
                break
            reach = min(reach, w - off)
        if ok and reach > best:
            best = reach
            best_j = j
    if best_j < 0:
        return math.nan, math.nan, NO_COMMON, split
    start = _wrap(lo[best_j])
    return start, start + max(best, 0.0), OK, split


def robust_batch(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                 grasp_off, com, mass, verts, surf_mu, corner_mu, tau, lo, hi, status):
    """Cones at every parameter point and their intersection: (lo, hi, status, split)."""
    cones_batch(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                grasp_off, com, mass, verts, surf_mu, corner_mu, tau, lo, hi, status)
    return intersect_batch(lo, hi, status)


def _maybe_jit():
    from ._jit import install  # the C library, or numba (cached on disk), or plain Python
    from .native import KERNEL_WRAPPERS

    install(globals(), ("_wrap", "_mod2pi", "_trig_roots", "contact_geometry", "loads", "arc_setup",
                        "direction_ellipse", "seg_range", "admissible_pieces", "cone_from_loads",
                        "cone_slide1", "cones_batch", "intersect_batch", "robust_batch"),
            KERNEL_WRAPPERS)


_maybe_jit()
