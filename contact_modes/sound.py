"""Sound robust motion cones: each edge's worst case over the WHOLE uncertainty box, certified by
branch and bound with interval forward-mode derivatives of the closed forms (docs/robust-cones.md).

The reference for its C port ``_native/sound.c`` (the default backend, the same bits), like
:mod:`contact_modes._kernel`. Notation (MECHANICS.md 3-5): box coordinates
``z`` in ``[-1, 1]^D``; per point the cone is ``[lo(z), hi(z)]``. The lower edge's worst case is
``max_z lo(z)``, the upper edge's ``min_z hi(z)``; we bound ``f(z) = lo(z)`` (side 0) and
``f(z) = -hi(z)`` (side 1) from above.

Interval "duals" are arrays of shape ``(D + 2, 2)``: row 0 encloses the value over a sub-box,
rows ``1..D`` enclose the partial derivatives with respect to the sub-box's local coordinates
``u = (z - centre) / radius`` in ``[-1, 1]``, row ``D + 1`` holds the exact value at the centre
(``[:, 0]`` lower, ``[:, 1]`` upper bound). After each nonlinear operation the value enclosure
is intersected with the mean value form ``centre value + sum_i [-1, 1] max |d/du_i|``. There is
no directed rounding (docs/robust-cones.md, assumption A1).
"""

from __future__ import annotations

import math

import numpy as np

from . import _kernel as K

# candidate edge kinds (MECHANICS 5)
C_END0 = 0     # psi = 0 arc end (also W* of one sliding contact)
C_END1 = 1     # psi = pi/2 arc end
C_ROOT = 2     # W_m = 0 point of the arc (direction -W_xy)
C_TAN = 3      # interior extreme at a fixed psi (stationary along the arc)
C_SLIDE = 4    # slide * t edge of one sliding contact
C_NONE = -1

# results of the certified search
R_OK = 0
R_EMPTY = 1        # an evaluated box point has an empty (or split) cone: the robust cone is empty
R_UNCERTIFIED = 2  # the search ran out of its box budget: returned empty, to stay sound
# a face's rotated search (docs/robust-cones.md section 2), values measured on the benchmark
ROT_MIN_FREE = 3   # free dimensions of a face for it (2-D faces: 12.1 -> 23.9 sub-boxes on S1)
ROT_BUDGET = 96    # its sub-boxes before it gives up
ROT_HAND = 16      # the axis boxes it may hand back
ROT_EXT = 0.25     # the largest half-extent (z units) of a handed-back axis box

# slots of the model array
S_G = 0      # 0..2 G
S_W1 = 3     # 3..5 w1
S_W2 = 6     # 6..8 w2
S_E = 9      # 9..10 e_xy (e_om = omega)
S_IF = 11    # 1 / F^2 (so 1/tau1 = S_IF, 1/tau3 = S_IF / kappa^2)
S_VT = 12    # 12..13 slide-signed tangential EMS velocities (two sliding contacts)
S_T = 14     # 14..15 slide * t (one sliding contact)
NSLOT = 16


# ------------------------------------------------------------------------------------------
# interval arithmetic (no directed rounding: see docs/robust-cones.md, "floating point")
# ------------------------------------------------------------------------------------------

def _imul(alo, ahi, blo, bhi):
    p1 = alo * blo
    p2 = alo * bhi
    p3 = ahi * blo
    p4 = ahi * bhi
    return min(min(p1, p2), min(p3, p4)), max(max(p1, p2), max(p3, p4))


def _tighten(out):
    """Intersect the value enclosure with the mean value form c + sum_i g_i u_i, |u_i| <= 1."""
    n = out.shape[0]
    sm = 0.0
    for i in range(1, n - 1):
        sm += max(abs(out[i, 0]), abs(out[i, 1]))
    c = out[n - 1, 0]
    if c - sm > out[0, 0]:
        out[0, 0] = c - sm
    if c + sm < out[0, 1]:
        out[0, 1] = c + sm
    return out


def d_const(c, n):
    out = np.zeros((n, 2))
    out[0, 0] = c
    out[0, 1] = c
    out[n - 1, 0] = c
    out[n - 1, 1] = c
    return out


def d_add(a, b):
    return a + b


def d_sub(a, b):
    n = a.shape[0]
    out = np.empty_like(a)
    out[:, 0] = a[:, 0] - b[:, 1]
    out[:, 1] = a[:, 1] - b[:, 0]
    c = a[n - 1, 0] - b[n - 1, 0]
    out[n - 1, 0] = c
    out[n - 1, 1] = c
    return out


def d_scale(a, k):
    n = a.shape[0]
    out = np.empty_like(a)
    if k >= 0.0:
        out[:, 0] = a[:, 0] * k
        out[:, 1] = a[:, 1] * k
    else:
        out[:, 0] = a[:, 1] * k
        out[:, 1] = a[:, 0] * k
    c = a[n - 1, 0] * k
    out[n - 1, 0] = c
    out[n - 1, 1] = c
    return out


def d_addc(a, c):
    n = a.shape[0]
    out = a.copy()
    out[0, 0] += c
    out[0, 1] += c
    out[n - 1, 0] += c
    out[n - 1, 1] += c
    return out


def d_mul(a, b):
    n = a.shape[0]
    out = np.empty_like(a)
    lo, hi = _imul(a[0, 0], a[0, 1], b[0, 0], b[0, 1])
    out[0, 0] = lo
    out[0, 1] = hi
    for i in range(1, n - 1):
        l1, h1 = _imul(a[0, 0], a[0, 1], b[i, 0], b[i, 1])
        l2, h2 = _imul(a[i, 0], a[i, 1], b[0, 0], b[0, 1])
        out[i, 0] = l1 + l2
        out[i, 1] = h1 + h2
    c = a[n - 1, 0] * b[n - 1, 0]
    out[n - 1, 0] = c
    out[n - 1, 1] = c
    return _tighten(out)


def _isq(lo, hi):
    if lo >= 0.0:
        return lo * lo, hi * hi
    if hi <= 0.0:
        return hi * hi, lo * lo
    return 0.0, max(lo * lo, hi * hi)


def d_sq(a):
    n = a.shape[0]
    out = np.empty_like(a)
    lo, hi = _isq(a[0, 0], a[0, 1])
    out[0, 0] = lo
    out[0, 1] = hi
    for i in range(1, n - 1):
        l1, h1 = _imul(a[0, 0], a[0, 1], a[i, 0], a[i, 1])
        out[i, 0] = 2.0 * l1
        out[i, 1] = 2.0 * h1
    c = a[n - 1, 0] * a[n - 1, 0]
    out[n - 1, 0] = c
    out[n - 1, 1] = c
    return _tighten(out)


def d_recip(a, flag):
    n = a.shape[0]
    out = np.empty_like(a)
    lo = a[0, 0]
    hi = a[0, 1]
    if not (lo > 0.0 or hi < 0.0):
        flag[0] = 1
        return d_const(1.0, n)
    out[0, 0] = 1.0 / hi
    out[0, 1] = 1.0 / lo
    q2lo, q2hi = _isq(out[0, 0], out[0, 1])  # 1 / v^2
    for i in range(1, n - 1):
        l1, h1 = _imul(a[i, 0], a[i, 1], q2lo, q2hi)
        out[i, 0] = -h1
        out[i, 1] = -l1
    c = 1.0 / a[n - 1, 0]
    out[n - 1, 0] = c
    out[n - 1, 1] = c
    return _tighten(out)


def d_div(a, b, flag):
    return d_mul(a, d_recip(b, flag))


def d_sqrt(a, flag):
    n = a.shape[0]
    out = np.empty_like(a)
    lo = a[0, 0]
    hi = a[0, 1]
    if not lo > 0.0:
        flag[0] = 1
        return d_const(1.0, n)
    out[0, 0] = math.sqrt(lo)
    out[0, 1] = math.sqrt(hi)
    klo = 0.5 / out[0, 1]
    khi = 0.5 / out[0, 0]
    for i in range(1, n - 1):
        l1, h1 = _imul(a[i, 0], a[i, 1], klo, khi)
        out[i, 0] = l1
        out[i, 1] = h1
    c = math.sqrt(a[n - 1, 0])
    out[n - 1, 0] = c
    out[n - 1, 1] = c
    return _tighten(out)


def d_atan(a):
    n = a.shape[0]
    out = np.empty_like(a)
    out[0, 0] = math.atan(a[0, 0])
    out[0, 1] = math.atan(a[0, 1])
    s2lo, s2hi = _isq(a[0, 0], a[0, 1])
    klo = 1.0 / (1.0 + s2hi)
    khi = 1.0 / (1.0 + s2lo)
    for i in range(1, n - 1):
        l1, h1 = _imul(a[i, 0], a[i, 1], klo, khi)
        out[i, 0] = l1
        out[i, 1] = h1
    c = math.atan(a[n - 1, 0])
    out[n - 1, 0] = c
    out[n - 1, 1] = c
    return _tighten(out)


def d_meet(a, b):
    """Intersection of two enclosures of the same function."""
    out = a.copy()
    for i in range(a.shape[0]):
        out[i, 0] = max(a[i, 0], b[i, 0])
        out[i, 1] = min(a[i, 1], b[i, 1])
    return out


# ------------------------------------------------------------------------------------------
# the model (MECHANICS 3-4) in interval duals over a sub-box
# ------------------------------------------------------------------------------------------

def _bvar(k, base0, bdim, bhw, zlo, zhi, n, rot, zc):
    """Base parameter k over the sub-box: nominal + half-width * z of its dimension. Derivatives
    are with respect to the local coordinates u = (z - centre) / radius in [-1, 1]. With a
    rotation (rot non-empty) the sub-box is the parallelepiped z = zc + rot u, u in [-1, 1]^D
    (a face's rotated search, docs/robust-cones.md section 2): row l is half-width * rot[j, l]."""
    out = np.zeros((n, 2))
    j = bdim[k]
    if j < 0:
        out[0, 0] = base0[k]
        out[0, 1] = base0[k]
        out[n - 1, 0] = base0[k]
        out[n - 1, 1] = base0[k]
    elif rot.shape[0] > 0:
        c = base0[k] + bhw[k] * zc[j]
        w = 0.0
        for li in range(n - 2):
            g = bhw[k] * rot[j, li]
            out[li + 1, 0] = g
            out[li + 1, 1] = g
            w += abs(g)
        out[0, 0] = c - w
        out[0, 1] = c + w
        out[n - 1, 0] = c
        out[n - 1, 1] = c
    else:
        out[0, 0] = base0[k] + bhw[k] * zlo[j]
        out[0, 1] = base0[k] + bhw[k] * zhi[j]
        g = bhw[k] * 0.5 * (zhi[j] - zlo[j])
        out[j + 1, 0] = g
        out[j + 1, 1] = g
        c = base0[k] + bhw[k] * 0.5 * (zlo[j] + zhi[j])
        out[n - 1, 0] = c
        out[n - 1, 1] = c
    return out


def _contact(j, c, s, gxd, gyd, ctype, cidx, eidx, along, snormal, nv, ns, base0, bdim, bhw,
             zlo, zhi, n, flag, rot, zc):
    """Duals of the world lever arm r, inward normal n and mu of contact j (see
    _kernel.contact_geometry). Base layout: 0 gx, 1 gy, 2 cx, 3 cy, 4 m, 5 mu_g, 6 N_g,
    7.. vertices (x, y), then surface mus, then corner mus."""
    if ctype[j] == 0:
        k = cidx[j]
        px = _bvar(7 + 2 * k, base0, bdim, bhw, zlo, zhi, n, rot, zc)
        py = _bvar(8 + 2 * k, base0, bdim, bhw, zlo, zhi, n, rot, zc)
        nx = d_const(snormal[j, 0], n)
        ny = d_const(snormal[j, 1], n)
        mu = _bvar(7 + 2 * nv + eidx[j], base0, bdim, bhw, zlo, zhi, n, rot, zc)
    else:
        k = cidx[j]
        k2 = (k + 1) % nv
        ax = _bvar(7 + 2 * k, base0, bdim, bhw, zlo, zhi, n, rot, zc)
        ay = _bvar(8 + 2 * k, base0, bdim, bhw, zlo, zhi, n, rot, zc)
        bx = _bvar(7 + 2 * k2, base0, bdim, bhw, zlo, zhi, n, rot, zc)
        by = _bvar(8 + 2 * k2, base0, bdim, bhw, zlo, zhi, n, rot, zc)
        dx = d_sub(bx, ax)
        dy = d_sub(by, ay)
        il = d_recip(d_sqrt(d_add(d_sq(dx), d_sq(dy)), flag), flag)
        ux = d_mul(dx, il)
        uy = d_mul(dy, il)
        px = d_add(ax, d_scale(ux, along[j]))
        py = d_add(ay, d_scale(uy, along[j]))
        nx = d_sub(d_scale(uy, -c), d_scale(ux, s))
        ny = d_sub(d_scale(ux, c), d_scale(uy, s))
        mu = _bvar(7 + 2 * nv + ns + eidx[j], base0, bdim, bhw, zlo, zhi, n, rot, zc)
    dxp = d_sub(px, gxd)
    dyp = d_sub(py, gyd)
    rx = d_sub(d_scale(dxp, c), d_scale(dyp, s))
    ry = d_add(d_scale(dxp, s), d_scale(dyp, c))
    return rx, ry, nx, ny, mu


def _cross_m(rx, ry, fx, fy):
    return d_sub(d_mul(rx, fy), d_mul(ry, fx))


def model(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers,
          base0, bdim, bhw, nv, ns, zlo, zhi, flag, vt, rot, zc):
    """All model quantities over the sub-box [zlo, zhi] (or the parallelepiped zc + rot u, see
    _bvar): array (NSLOT, D + 2, 2).

    vt False leaves the two sliding contacts' tangential velocities (S_VT) at zero: only the
    topology certificate reads them, and a face that carries an end candidate skips it."""
    n = zlo.shape[0] + 2
    M = np.zeros((NSLOT, n, 2))
    c = math.cos(phi)
    s = math.sin(phi)
    gxd = d_addc(_bvar(0, base0, bdim, bhw, zlo, zhi, n, rot, zc), gx)
    gyd = d_addc(_bvar(1, base0, bdim, bhw, zlo, zhi, n, rot, zc), gy)
    cx = _bvar(2, base0, bdim, bhw, zlo, zhi, n, rot, zc)
    cy = _bvar(3, base0, bdim, bhw, zlo, zhi, n, rot, zc)
    ms = _bvar(4, base0, bdim, bhw, zlo, zhi, n, rot, zc)
    mug = _bvar(5, base0, bdim, bhw, zlo, zhi, n, rot, zc)
    fng = _bvar(6, base0, bdim, bhw, zlo, zhi, n, rot, zc)
    F = d_scale(d_mul(mug, fng), fingers)
    M[S_IF] = d_recip(d_sq(F), flag)
    rcx = d_sub(d_scale(d_sub(cx, gxd), c), d_scale(d_sub(cy, gyd), s))
    wg = d_scale(ms, K.G_ACC)
    M[S_G + 1] = d_scale(wg, -1.0)
    M[S_G + 2] = d_scale(d_mul(wg, rcx), -1.0)
    if kind == K.KIND_STICK or kind == K.KIND_SLIDE1:
        rx, ry, nx, ny, mu = _contact(0, c, s, gxd, gyd, ctype, cidx, eidx, along, snormal, nv,
                                      ns, base0, bdim, bhw, zlo, zhi, n, flag, rot, zc)
        tx = ny
        ty = d_scale(nx, -1.0)
        if kind == K.KIND_STICK:
            f1x = d_add(nx, d_mul(mu, tx))
            f1y = d_add(ny, d_mul(mu, ty))
            f2x = d_sub(nx, d_mul(mu, tx))
            f2y = d_sub(ny, d_mul(mu, ty))
        else:
            f1x = d_sub(nx, d_scale(d_mul(mu, tx), slide[0]))
            f1y = d_sub(ny, d_scale(d_mul(mu, ty), slide[0]))
            f2x = d_const(0.0, n)
            f2y = d_const(0.0, n)
            M[S_T] = d_scale(tx, slide[0])
            M[S_T + 1] = d_scale(ty, slide[0])
        M[S_W1] = f1x
        M[S_W1 + 1] = f1y
        M[S_W1 + 2] = _cross_m(rx, ry, f1x, f1y)
        M[S_W2] = f2x
        M[S_W2 + 1] = f2y
        M[S_W2 + 2] = _cross_m(rx, ry, f2x, f2y)
        M[S_E] = d_scale(ry, omega)
        M[S_E + 1] = d_scale(rx, -omega)
        M[S_VT] = d_const(1.0, n)
        M[S_VT + 1] = d_const(1.0, n)
        return M
    r1x, r1y, n1x, n1y, mu1 = _contact(0, c, s, gxd, gyd, ctype, cidx, eidx, along, snormal, nv,
                                       ns, base0, bdim, bhw, zlo, zhi, n, flag, rot, zc)
    r2x, r2y, n2x, n2y, mu2 = _contact(1, c, s, gxd, gyd, ctype, cidx, eidx, along, snormal, nv,
                                       ns, base0, bdim, bhw, zlo, zhi, n, flag, rot, zc)
    t1x = n1y
    t1y = d_scale(n1x, -1.0)
    t2x = n2y
    t2y = d_scale(n2x, -1.0)
    f1x = d_sub(n1x, d_scale(d_mul(mu1, t1x), slide[0]))
    f1y = d_sub(n1y, d_scale(d_mul(mu1, t1y), slide[0]))
    f2x = d_sub(n2x, d_scale(d_mul(mu2, t2x), slide[1]))
    f2y = d_sub(n2y, d_scale(d_mul(mu2, t2y), slide[1]))
    M[S_W1] = f1x
    M[S_W1 + 1] = f1y
    M[S_W1 + 2] = _cross_m(r1x, r1y, f1x, f1y)
    M[S_W2] = f2x
    M[S_W2 + 1] = f2y
    M[S_W2 + 2] = _cross_m(r2x, r2y, f2x, f2y)
    det = d_sub(d_mul(n1x, n2y), d_mul(n1y, n2x))
    idet = d_recip(det, flag)
    # rhs_k = -omega (n_k . perp(r_k)) = -omega (-n_x r_y + n_y r_x)
    rhs1 = d_scale(d_sub(d_mul(n1y, r1x), d_mul(n1x, r1y)), -omega)
    rhs2 = d_scale(d_sub(d_mul(n2y, r2x), d_mul(n2x, r2y)), -omega)
    vx = d_mul(d_sub(d_mul(rhs1, n2y), d_mul(n1y, rhs2)), idet)
    vy = d_mul(d_sub(d_mul(n1x, rhs2), d_mul(rhs1, n2x)), idet)
    M[S_E] = vx
    M[S_E + 1] = vy
    if not vt:
        return M
    # tangential velocities of the contact points, times the declared slide sign
    v1 = d_add(d_mul(t1x, d_sub(vx, d_scale(r1y, omega))),
               d_mul(t1y, d_add(vy, d_scale(r1x, omega))))
    v2 = d_add(d_mul(t2x, d_sub(vx, d_scale(r2y, omega))),
               d_mul(t2y, d_add(vy, d_scale(r2x, omega))))
    M[S_VT] = d_scale(v1, slide[0])
    M[S_VT + 1] = d_scale(v2, slide[1])
    return M


def _gravity_c(M, ik, flag):
    """c = G^T D G - 1 (must be < 0, MECHANICS 3)."""
    it1 = M[S_IF]
    it3 = d_scale(it1, ik)
    return d_addc(d_add(d_mul(d_sq(M[S_G + 1]), it1), d_mul(d_sq(M[S_G + 2]), it3)), -1.0)


def psi_W(M, cp, sp, ik, flag):
    """Arc point at fixed psi (t = s (cos psi, sin psi), MECHANICS 3): W_x, W_y, W_m."""
    it1 = M[S_IF]
    it3 = d_scale(it1, ik)
    if cp == 1.0 and sp == 0.0:  # the arc ends: u is a ray's wrench
        ux = M[S_W1]
        uy = M[S_W1 + 1]
        um = M[S_W1 + 2]
    elif cp == 0.0 and sp == 1.0:
        ux = M[S_W2]
        uy = M[S_W2 + 1]
        um = M[S_W2 + 2]
    else:
        ux = d_add(d_scale(M[S_W1], cp), d_scale(M[S_W2], sp))
        uy = d_add(d_scale(M[S_W1 + 1], cp), d_scale(M[S_W2 + 1], sp))
        um = d_add(d_scale(M[S_W1 + 2], cp), d_scale(M[S_W2 + 2], sp))
    q = d_add(d_mul(d_add(d_sq(ux), d_sq(uy)), it1), d_mul(d_sq(um), it3))
    b = d_add(d_mul(d_mul(uy, M[S_G + 1]), it1), d_mul(d_mul(um, M[S_G + 2]), it3))
    cc = _gravity_c(M, ik, flag)
    if not cc[0, 1] < 0.0:
        flag[0] = 1
    disc = d_sub(d_sq(b), d_mul(q, cc))
    sv = d_div(d_scale(cc, -1.0), d_add(b, d_sqrt(disc, flag)), flag)
    wx = d_mul(sv, ux)
    wy = d_add(M[S_G + 1], d_mul(sv, uy))
    wm = d_add(M[S_G + 2], d_mul(sv, um))
    if flag[0] != 0 or not (um[0, 0] > 0.0 or um[0, 1] < 0.0):
        return wx, wy, wm
    # Conditioning: the limit surface is flat in the moment (tau3 << tau1), so W_m is nearly
    # pinned, W_m = +-kappa F sqrt(1 - |W_xy|^2 / F^2), while G_m and s u_m cancel. One round of
    # the equivalent forms, each a valid enclosure of the same function, met (intersected); a
    # second round gave 1.5 % fewer sub-boxes on S1 for 8 % more instructions (S1 and S2).
    kf = d_scale(d_recip(d_sqrt(it1, flag), flag), math.sqrt(1.0 / ik))
    f2 = np.zeros(1, dtype=np.int64)
    ratio = d_addc(d_scale(d_mul(d_add(d_sq(wx), d_sq(wy)), it1), -1.0), 1.0)
    if wm[0, 0] > 0.0 or wm[0, 1] < 0.0:
        r = d_mul(kf, d_sqrt(ratio, f2))
        if f2[0] == 0:
            wm = d_meet(wm, r if wm[0, 0] > 0.0 else d_scale(r, -1.0))
    s2 = d_div(d_sub(wm, M[S_G + 2]), um, f2)
    if f2[0] == 0:
        sv = d_meet(sv, s2)
        wx = d_meet(wx, d_mul(sv, ux))
        wy = d_meet(wy, d_add(M[S_G + 1], d_mul(sv, uy)))
        wm = d_meet(wm, d_add(M[S_G + 2], d_mul(sv, um)))
    return _implicit_rows(M, ux, uy, um, sv, wx, wy, wm, ik)


def _meet_row(d, i, lo, hi):
    """Intersect row i of dual d with [lo, hi] (both enclose the same quantity)."""
    if lo > d[i, 0]:
        d[i, 0] = lo
    if hi < d[i, 1]:
        d[i, 1] = hi
    if d[i, 0] > d[i, 1]:  # rounding only
        m = 0.5 * (d[i, 0] + d[i, 1])
        d[i, 0] = m
        d[i, 1] = m


def _den_sq(M, ux, uy, um, ik):
    """Enclosure of (W^T D u / IF)^2 at the arc point (the exit root), from the discriminant
    b^2 - q c of its quadratic with the 1 / kappa^4 terms cancelled (docs/robust-cones.md,
    section 3): |u_xy|^2 F^2 - cross(u_xy, G_xy)^2 + (u_m^2 F^2 - |u_m G_xy - G_m u_xy|^2)
    / kappa^2, with G_x = 0 and F^2 = 1 / IF."""
    flo = 1.0 / M[S_IF][0, 1]  # F^2 (IF > 0)
    fhi = 1.0 / M[S_IF][0, 0]
    x2lo, x2hi = _isq(ux[0, 0], ux[0, 1])
    y2lo, y2hi = _isq(uy[0, 0], uy[0, 1])
    m2lo, m2hi = _isq(um[0, 0], um[0, 1])
    plo, phi_ = _imul((x2lo + y2lo) + ik * m2lo, (x2hi + y2hi) + ik * m2hi, flo, fhi)
    gy = M[S_G + 1][0]
    gm = M[S_G + 2][0]
    clo, chi = _imul(ux[0, 0], ux[0, 1], gy[0], gy[1])  # cross(u_xy, G_xy)
    c2lo, c2hi = _isq(clo, chi)
    alo, ahi = _imul(gm[0], gm[1], ux[0, 0], ux[0, 1])  # -(u_m G_x - G_m u_x)
    a2lo, a2hi = _isq(alo, ahi)
    alo, ahi = _imul(um[0, 0], um[0, 1], gy[0], gy[1])
    blo, bhi = _imul(gm[0], gm[1], uy[0, 0], uy[0, 1])
    e2lo, e2hi = _isq(alo - bhi, ahi - blo)  # (u_m G_y - G_m u_y)^2
    nlo = c2lo + ik * (a2lo + e2lo)
    nhi = c2hi + ik * (a2hi + e2hi)
    return plo - nhi, phi_ - nlo


def _implicit_rows(M, ux, uy, um, sv, wx, wy, wm, ik):
    """Second enclosure of the derivative rows of the arc point W = G + s u, from the implicit
    function theorem on W^T D W = 1, D = diag(1, 1, 1 / kappa^2) / F^2 (docs/robust-cones.md,
    section 3): s_i = -(W^T D q_i + IF_i / (2 IF)) / W^T D u with q_i = G_i + s u_i, since
    W^T D_i W = IF_i / IF on the surface; and W_m,i = (q_m,i (W.u)_xy - u_m P_i) / (W^T D u) / IF,
    where the two 1 / kappa^2 terms cancel exactly. Met with the rows of the direct forms.
    The denominator W^T D u / IF is also met with its square-root form (_den_sq)."""
    n = wx.shape[0]
    if not M[S_IF][0, 0] > 0.0:
        return wx, wy, wm
    alo, ahi = _imul(wx[0, 0], wx[0, 1], ux[0, 0], ux[0, 1])
    blo, bhi = _imul(wy[0, 0], wy[0, 1], uy[0, 0], uy[0, 1])
    wulo = alo + blo  # (W . u)_xy
    wuhi = ahi + bhi
    kwlo = ik * wm[0, 0]  # ik > 0
    kwhi = ik * wm[0, 1]
    clo, chi = _imul(kwlo, kwhi, um[0, 0], um[0, 1])
    dlo = wulo + clo  # W^T D u / IF
    dhi = wuhi + chi
    # At the exit root W^T D u = sqrt(b^2 - q c) > 0: the direct form above sums two wide,
    # correlated terms (S2 at 78-85 deg: 166 -> 144 sub-boxes per query with this meet)
    qlo, qhi = _den_sq(M, ux, uy, um, ik)
    if qlo > 0.0:
        dlo = max(dlo, math.sqrt(qlo))
        dhi = min(dhi, math.sqrt(qhi))
        if dlo > dhi:  # rounding only
            dlo = 0.5 * (dlo + dhi)
            dhi = dlo
    if not (dlo > 0.0 or dhi < 0.0):
        return wx, wy, wm
    idlo = min(1.0 / dlo, 1.0 / dhi)
    idhi = max(1.0 / dlo, 1.0 / dhi)
    f2lo, f2hi = _isq(M[S_IF][0, 0], M[S_IF][0, 1])
    hlo = 0.5 / f2hi  # 1 / (2 IF^2)
    hhi = 0.5 / f2lo
    ox = wx.copy()
    oy = wy.copy()
    om = wm.copy()
    for i in range(1, n - 1):
        alo, ahi = _imul(sv[0, 0], sv[0, 1], ux[i, 0], ux[i, 1])
        qxlo = M[S_G][i, 0] + alo
        qxhi = M[S_G][i, 1] + ahi
        alo, ahi = _imul(sv[0, 0], sv[0, 1], uy[i, 0], uy[i, 1])
        qylo = M[S_G + 1][i, 0] + alo
        qyhi = M[S_G + 1][i, 1] + ahi
        alo, ahi = _imul(sv[0, 0], sv[0, 1], um[i, 0], um[i, 1])
        qmlo = M[S_G + 2][i, 0] + alo
        qmhi = M[S_G + 2][i, 1] + ahi
        alo, ahi = _imul(wx[0, 0], wx[0, 1], qxlo, qxhi)
        blo, bhi = _imul(wy[0, 0], wy[0, 1], qylo, qyhi)
        clo, chi = _imul(M[S_IF][i, 0], M[S_IF][i, 1], hlo, hhi)
        plo = (alo + blo) + clo
        phi_ = (ahi + bhi) + chi
        alo, ahi = _imul(kwlo, kwhi, qmlo, qmhi)
        slo, shi = _imul(plo + alo, phi_ + ahi, idlo, idhi)
        slo, shi = -shi, -slo  # s_i
        alo, ahi = _imul(slo, shi, ux[0, 0], ux[0, 1])
        _meet_row(ox, i, qxlo + alo, qxhi + ahi)
        alo, ahi = _imul(slo, shi, uy[0, 0], uy[0, 1])
        _meet_row(oy, i, qylo + alo, qyhi + ahi)
        alo, ahi = _imul(slo, shi, um[0, 0], um[0, 1])
        _meet_row(om, i, qmlo + alo, qmhi + ahi)
        alo, ahi = _imul(qmlo, qmhi, wulo, wuhi)
        blo, bhi = _imul(um[0, 0], um[0, 1], plo, phi_)
        clo, chi = _imul(alo - bhi, ahi - blo, idlo, idhi)
        _meet_row(om, i, clo, chi)
    return _tighten(ox), _tighten(oy), _tighten(om)


def psi_point(M, cp, sp, omega, ik, flag):
    """Arc point at fixed psi: d' = tau1 d (x, y) and the admissibility g = omega W_m
    (MECHANICS 5). ``ik = 1 / kappa^2``."""
    wx, wy, wm = psi_W(M, cp, sp, ik, flag)
    k = d_scale(wm, omega * ik)
    dx = d_sub(d_mul(k, M[S_E]), wx)
    dy = d_sub(d_mul(k, M[S_E + 1]), wy)
    return dx, dy, d_scale(wm, omega)


def psi_vform(M, cp, sp, omega, ik, flag):
    """The same direction as d' for admissible points, as v = e - kappa^2 omega W_xy / W_m: no
    cancellation between the large rotation part and the slide part."""
    wx, wy, wm = psi_W(M, cp, sp, ik, flag)
    iw = d_scale(d_recip(wm, flag), omega / ik)
    vx = d_sub(M[S_E], d_mul(wx, iw))
    vy = d_sub(M[S_E + 1], d_mul(wy, iw))
    return vx, vy, d_scale(wm, omega)


def _root_line(M, flag):
    """The line W_m = 0 of the load plane, in the xy plane: unit direction u (of
    w2m f1 - w1m f2), signed distance delta = cross(u, P) of its points P from the origin, and
    cross(f1, f2). Written without dividing by a moment (MECHANICS 5, edge kind b)."""
    w1m = M[S_W1 + 2]
    w2m = M[S_W2 + 2]
    f1x = M[S_W1]
    f1y = M[S_W1 + 1]
    f2x = M[S_W2]
    f2y = M[S_W2 + 1]
    ux = d_sub(d_mul(w2m, f1x), d_mul(w1m, f2x))
    uy = d_sub(d_mul(w2m, f1y), d_mul(w1m, f2y))
    iu = d_recip(d_sqrt(d_add(d_sq(ux), d_sq(uy)), flag), flag)
    ex = d_mul(ux, iu)
    ey = d_mul(uy, iu)
    c12 = d_sub(d_mul(f1x, f2y), d_mul(f1y, f2x))
    # cross(u, G_xy) - G_m cross(f1, f2), G_x = 0
    num = d_sub(d_mul(ux, M[S_G + 1]), d_mul(M[S_G + 2], c12))
    delta = d_mul(num, iu)
    return ex, ey, delta, c12


def root_disc(M, ik, flag):
    """F^2 - delta^2: positive iff the line W_m = 0 meets the limit surface (twice)."""
    ex, ey, delta, c12 = _root_line(M, flag)
    return d_sub(d_recip(M[S_IF], flag), d_sq(delta))


def root_point(M, br, ik, flag):
    """Intersection (branch br = +-1 along the line's direction) of the line W_m = 0 with the
    limit surface, |W_xy| = F: W_xy = delta n + mu u, mu = br sqrt(F^2 - delta^2). Returns the
    direction -W_xy and the t coordinates of the point (W_xy = G_xy + t1 f1 + t2 f2)."""
    ex, ey, delta, c12 = _root_line(M, flag)
    return root_from_line(M, ex, ey, delta, c12, br, flag)


def root_angle(M, ex, ey, delta, br, e_a, sign, flag):
    """sign * angle of the root direction -W_xy as angle(u) + [pi if br > 0] + br atan(delta /
    sqrt(F^2 - delta^2)): the same function as the angle of root_from_line's direction, written
    as a sum so that its two parts keep their own (well conditioned) derivatives."""
    n = ex.shape[0]
    mu = d_sqrt(d_sub(d_recip(M[S_IF], flag), d_sq(delta)), flag)
    if flag[0] != 0:
        return d_const(0.0, n)
    at = d_atan(d_mul(delta, d_recip(mu, flag)))
    cx = ex[n - 1, 0]
    cy = ey[n - 1, 0]
    au = angle_dual(ex, ey, cx, cy, 0.0, 1.0, flag)  # angle of u from its centre direction
    if flag[0] != 0:
        return d_const(0.0, n)
    th_u = math.atan2(cy, cx)
    c_dir = th_u + (math.pi if br > 0 else 0.0) + br * at[n - 1, 0]
    th_c = e_a + K._wrap(c_dir - e_a)
    out = d_add(au, d_scale(d_addc(at, -at[n - 1, 0]), br))
    return d_scale(d_addc(out, th_c), sign)


def _root_rows(M, delta, br, sign, A):
    """Meet the derivative rows of the root candidate's A = sign * angle with their analytic
    form (docs/robust-cones.md, section 3): d angle / du_i = cross(u, u_i) / |u|^2 + br
    (delta_i F - delta F_i) / (F sqrt(F^2 - delta^2)), delta_i = (num_i - delta (u . u_i) /
    |u|) / |u|, with u = w2m f1 - w1m f2 and num = cross(u, G_xy) - G_m cross(f1, f2) not
    normalised (_root_line) and F = IF^-1/2, F_i = -F IF_i / (2 IF). delta: _root_line's."""
    n = A.shape[0]
    if not M[S_IF][0, 0] > 0.0:
        return A
    w1m = M[S_W1 + 2]
    w2m = M[S_W2 + 2]
    ux = d_sub(d_mul(w2m, M[S_W1]), d_mul(w1m, M[S_W2]))
    uy = d_sub(d_mul(w2m, M[S_W1 + 1]), d_mul(w1m, M[S_W2 + 1]))
    c12 = d_sub(d_mul(M[S_W1], M[S_W2 + 1]), d_mul(M[S_W1 + 1], M[S_W2]))
    num = d_sub(d_mul(ux, M[S_G + 1]), d_mul(M[S_G + 2], c12))
    x2lo, x2hi = _isq(ux[0, 0], ux[0, 1])
    y2lo, y2hi = _isq(uy[0, 0], uy[0, 1])
    u2lo = x2lo + y2lo
    u2hi = x2hi + y2hi
    if not u2lo > 0.0:
        return A
    iulo = 1.0 / math.sqrt(u2hi)  # 1 / |u|
    iuhi = 1.0 / math.sqrt(u2lo)
    flo = 1.0 / math.sqrt(M[S_IF][0, 1])  # F
    fhi = 1.0 / math.sqrt(M[S_IF][0, 0])
    d2lo, d2hi = _isq(delta[0, 0], delta[0, 1])
    m2lo = flo * flo - d2hi
    if not m2lo > 0.0:
        return A
    imlo = 1.0 / (fhi * math.sqrt(fhi * fhi - d2lo))  # 1 / (F sqrt(F^2 - delta^2))
    imhi = 1.0 / (flo * math.sqrt(m2lo))
    hlo = -0.5 / M[S_IF][0, 0]  # -1 / (2 IF)
    hhi = -0.5 / M[S_IF][0, 1]
    out = A.copy()
    for i in range(1, n - 1):
        alo, ahi = _imul(ux[0, 0], ux[0, 1], uy[i, 0], uy[i, 1])
        blo, bhi = _imul(uy[0, 0], uy[0, 1], ux[i, 0], ux[i, 1])
        t1lo, t1hi = _imul(alo - bhi, ahi - blo, 1.0 / u2hi, 1.0 / u2lo)
        alo, ahi = _imul(ux[0, 0], ux[0, 1], ux[i, 0], ux[i, 1])
        blo, bhi = _imul(uy[0, 0], uy[0, 1], uy[i, 0], uy[i, 1])
        qlo, qhi = _imul(delta[0, 0], delta[0, 1], alo + blo, ahi + bhi)
        qlo, qhi = _imul(qlo, qhi, iulo, iuhi)
        dlo, dhi = _imul(num[i, 0] - qhi, num[i, 1] - qlo, iulo, iuhi)  # delta_i
        glo, ghi = _imul(M[S_IF][i, 0], M[S_IF][i, 1], hlo, hhi)
        glo, ghi = _imul(glo, ghi, flo, fhi)  # F_i
        p1lo, p1hi = _imul(dlo, dhi, flo, fhi)
        p2lo, p2hi = _imul(delta[0, 0], delta[0, 1], glo, ghi)
        rlo, rhi = _imul(p1lo - p2hi, p1hi - p2lo, imlo, imhi)
        if br > 0.0:
            lo = t1lo + rlo
            hi = t1hi + rhi
        else:
            lo = t1lo - rhi
            hi = t1hi - rlo
        if sign < 0.0:
            lo, hi = -hi, -lo
        _meet_row(out, i, lo, hi)
    return _tighten(out)


def root_from_line(M, ex, ey, delta, c12, br, flag):
    mu = d_scale(d_sqrt(d_sub(d_recip(M[S_IF], flag), d_sq(delta)), flag), br)
    # n = (-u_y, u_x): cross(u, n) = 1
    wx = d_sub(d_mul(mu, ex), d_mul(delta, ey))
    wy = d_add(d_mul(mu, ey), d_mul(delta, ex))
    ic = d_recip(c12, flag)
    px = wx
    py = d_sub(wy, M[S_G + 1])
    t1 = d_mul(d_sub(d_mul(px, M[S_W2 + 1]), d_mul(py, M[S_W2])), ic)
    t2 = d_mul(d_sub(d_mul(M[S_W1], py), d_mul(M[S_W1 + 1], px)), ic)
    return d_scale(wx, -1.0), d_scale(wy, -1.0), t1, t2


def angle_dual(dx, dy, ux, uy, th_a, sign, flag):
    """sign * (th_a + angle of (dx, dy) from the unit direction (ux, uy)); needs the direction
    within 90 deg of (ux, uy) over the sub-box."""
    cr = d_sub(d_scale(dy, ux), d_scale(dx, uy))
    dt = d_add(d_scale(dx, ux), d_scale(dy, uy))
    if not dt[0, 0] > 0.0:
        flag[0] = 1
        return d_const(0.0, dx.shape[0])
    a = d_addc(d_atan(d_div(cr, dt, flag)), th_a)
    return d_scale(a, sign)


# ------------------------------------------------------------------------------------------
# exact cone at one point, with the kind and arc position of each edge
# ------------------------------------------------------------------------------------------

def _point_loads(z, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers,
                 kappa, base0, bdim, bhw, nv, ns, nc, L):
    """The model at the box point z, in floats: fills the loads L (4, 3) and returns (kernel
    status, 1/F^2, 1/F^2/kappa^2, the grasp point, vertices, surface and corner frictions)."""
    nb = base0.shape[0]
    p = np.empty(nb)
    for k in range(nb):
        p[k] = base0[k] + (bhw[k] * z[bdim[k]] if bdim[k] >= 0 else 0.0)
    com = np.array([p[2], p[3]])
    verts = np.empty((nv, 2))
    for k in range(nv):
        verts[k, 0] = p[7 + 2 * k]
        verts[k, 1] = p[8 + 2 * k]
    smu = np.zeros(max(ns, 1))
    for k in range(ns):
        smu[k] = p[7 + 2 * nv + k]
    cmu = np.zeros(max(nc, 1))
    for k in range(nc):
        cmu[k] = p[7 + 2 * nv + ns + k]
    f = fingers * p[5] * p[6]
    it1 = 1.0 / (f * f)
    it3 = it1 / (kappa * kappa)
    px = gx + p[0]
    py = gy + p[1]
    st = K.loads(phi, px, py, omega, kind, ctype, cidx, eidx, along, slide, snormal, com, p[4],
                 verts, smu, cmu, L)
    return st, it1, it3, px, py, verts, smu, cmu


def _point_arc(L, it1, it3, kd, ps):
    """The arc point at psi (an arc end, or a fixed psi for kd = C_TAN) from the loads, in
    floats (psi_W's ray quadratic): (defined, W_x, W_y, W_m)."""
    cp = 1.0 if kd == C_END0 else (0.0 if kd == C_END1 else math.cos(ps))
    sp = 0.0 if kd == C_END0 else (1.0 if kd == C_END1 else math.sin(ps))
    ux = cp * L[1, 0] + sp * L[2, 0]
    uy = cp * L[1, 1] + sp * L[2, 1]
    um = cp * L[1, 2] + sp * L[2, 2]
    q = (ux * ux + uy * uy) * it1 + um * um * it3
    b = uy * L[0, 1] * it1 + um * L[0, 2] * it3
    cc = L[0, 1] * L[0, 1] * it1 + L[0, 2] * L[0, 2] * it3 - 1.0
    if not cc < 0.0:
        return False, 0.0, 0.0, 0.0
    sv = -cc / (b + math.sqrt(b * b - q * cc))
    return True, sv * ux, L[0, 1] + sv * uy, L[0, 2] + sv * um


def point_candidate(z, kd, ps, br, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide,
                    snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc):
    """Direction angle (atan2, rad) of candidate kd at the point z, in floats: the same
    formulas as the interval model (psi_W's ray quadratic, root_from_line, slide t). NaN if
    undefined there."""
    L = np.empty((4, 3))
    st, it1, it3, px, py, verts, smu, cmu = _point_loads(
        z, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers, kappa,
        base0, bdim, bhw, nv, ns, nc, L)
    if st != K.OK:
        return math.nan
    if kd == C_SLIDE:
        _, _, nx, ny, _ = K.contact_geometry(0, phi, px, py, ctype, cidx, eidx, along, snormal,
                                             verts, smu, cmu)
        return math.atan2(-slide[0] * nx, slide[0] * ny)
    if kd == C_ROOT:
        w1m = L[1, 2]
        w2m = L[2, 2]
        ux = w2m * L[1, 0] - w1m * L[2, 0]
        uy = w2m * L[1, 1] - w1m * L[2, 1]
        nu = math.hypot(ux, uy)
        ex = ux / nu
        ey = uy / nu
        c12 = L[1, 0] * L[2, 1] - L[1, 1] * L[2, 0]
        delta = (ux * L[0, 1] - L[0, 2] * c12) / nu
        m2 = 1.0 / it1 - delta * delta
        if not m2 > 0.0:
            return math.nan
        mu = br * math.sqrt(m2)
        wx = mu * ex - delta * ey
        wy = mu * ey + delta * ex
        return math.atan2(-wy, -wx)
    ok, wx, wy, wm = _point_arc(L, it1, it3, kd, ps)
    if not ok:
        return math.nan
    k = wm * omega / (kappa * kappa)
    return math.atan2(k * L[3, 1] - wy, k * L[3, 0] - wx)


def point_wm(z, kd, ps, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
             fingers, kappa, base0, bdim, bhw, nv, ns, nc):
    """W_m of the arc point at psi (an arc end, or a fixed psi for kd = C_TAN) at the box point
    z, in floats: the formulas of point_candidate. NaN if undefined there."""
    L = np.empty((4, 3))
    st, it1, it3, _, _, _, _, _ = _point_loads(
        z, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers, kappa,
        base0, bdim, bhw, nv, ns, nc, L)
    if st != K.OK:
        return math.nan
    ok, _, _, wm = _point_arc(L, it1, it3, kd, ps)
    return wm if ok else math.nan


def point_end_vec(z, kd, ps, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                  fingers, kappa, base0, bdim, bhw, nv, ns, nc):
    """The direction vector k e - W_xy of the arc point at psi (an arc end, or a fixed psi for
    kd = C_TAN) at the box point z, in floats, with k = omega W_m / kappa^2 of either sign: the
    formulas of point_candidate before its atan2. (defined, d_x, d_y)."""
    L = np.empty((4, 3))
    st, it1, it3, _, _, _, _, _ = _point_loads(
        z, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers, kappa,
        base0, bdim, bhw, nv, ns, nc, L)
    if st != K.OK:
        return False, 0.0, 0.0
    ok, wx, wy, wm = _point_arc(L, it1, it3, kd, ps)
    if not ok:
        return False, 0.0, 0.0
    k = wm * omega / (kappa * kappa)
    return True, k * L[3, 0] - wx, k * L[3, 1] - wy


def _anchor(glo, ghi, lo, hi):
    """Where along one dimension [lo, hi] of a sub-box to evaluate a function to bound it from
    above, given its derivative interval [glo, ghi] per unit of the local coordinate, and the
    mean value slack that adds: the face a sign-definite derivative points to (no slack), or else
    the centre or a face, whichever slack is least (centre max(-glo, ghi), upper face -2 glo,
    lower face 2 ghi)."""
    if glo > 0.0:
        return hi, 0.0
    if ghi < 0.0:
        return lo, 0.0
    s_c = max(-glo, ghi)
    s_h = -2.0 * glo
    s_l = 2.0 * ghi
    if s_c <= s_h and s_c <= s_l:
        return 0.5 * (lo + hi), s_c
    if s_h <= s_l:
        return hi, s_h
    return lo, s_l


def _wm_tight(wm, kd, ps, zlo, zhi, fmap, nl, pt):
    """Meet W_m's value enclosure, when it contains 0 (the arc point straddles its
    admissibility switch), with a bound from each side: W_m's exact value at the corner its
    derivative rows point to, plus the mean value slack of the dimensions whose rows contain 0
    (anchored at the centre or a face, as the candidates are). wm's rows are over the free
    dimensions fmap[:nl]; pt holds point_wm's arguments after ps (docs/robust-cones.md,
    section 3)."""
    if nl < 0 or not (wm[0, 0] <= 0.0 and wm[0, 1] >= 0.0):
        return  # nl < 0: a rotated sub-box, whose corners are not those of [zlo, zhi]
    ndim = zlo.shape[0]
    z = np.empty(ndim)
    for side in range(2):
        for i in range(ndim):
            z[i] = 0.5 * (zlo[i] + zhi[i])
        slk = 0.0
        for li in range(nl):
            i = fmap[li]
            # the rows of W_m for the upper bound, of -W_m for the lower one
            glo = wm[li + 1, 0] if side == 0 else -wm[li + 1, 1]
            ghi = wm[li + 1, 1] if side == 0 else -wm[li + 1, 0]
            z[i], s = _anchor(glo, ghi, zlo[i], zhi[i])
            slk += s
        w = point_wm(z, kd, ps, *pt)
        if not math.isfinite(w):
            continue
        if side == 0:
            if w + slk < wm[0, 1]:
                wm[0, 1] = w + slk
        elif w - slk > wm[0, 0]:
            wm[0, 0] = w - slk


def point_cone(z, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers,
               kappa, base0, bdim, bhw, nv, ns, nc, out):
    """Exact cone at box point z. out (8,) = lo, hi (unwrapped raw), kind_lo, psi_lo, kind_hi,
    psi_hi, status, unused. Two-piece cones report status SPLIT (not certifiable here)."""
    nb = base0.shape[0]
    p = np.empty(nb)
    for k in range(nb):
        p[k] = base0[k] + (bhw[k] * z[bdim[k]] if bdim[k] >= 0 else 0.0)
    com = np.array([p[2], p[3]])
    verts = np.empty((nv, 2))
    for k in range(nv):
        verts[k, 0] = p[7 + 2 * k]
        verts[k, 1] = p[8 + 2 * k]
    smu = np.zeros(max(ns, 1))
    for k in range(ns):
        smu[k] = p[7 + 2 * nv + k]
    cmu = np.zeros(max(nc, 1))
    for k in range(nc):
        cmu[k] = p[7 + 2 * nv + ns + k]
    f = fingers * p[5] * p[6]
    tau = np.array([f * f, f * f, (kappa * f) ** 2])
    px = gx + p[0]
    py = gy + p[1]
    L = np.empty((4, 3))
    st = K.loads(phi, px, py, omega, kind, ctype, cidx, eidx, along, slide, snormal, com, p[4],
                 verts, smu, cmu, L)
    out[6] = st
    if st != K.OK:
        return
    res = np.empty(4)
    if kind == K.KIND_SLIDE1:
        _, _, nx, ny, _ = K.contact_geometry(0, phi, px, py, ctype, cidx, eidx, along, snormal,
                                             verts, smu, cmu)
        st = K.cone_slide1(L, tau, ny, -nx, slide[0], res)
        out[6] = st
        if st != K.OK:
            return
        a2 = math.atan2(slide[0] * -nx, slide[0] * ny)
        d_is_lo = abs(K._wrap(res[0] - a2)) > 1e-12
        out[0] = res[0]
        out[1] = res[1]
        out[2] = C_END0 if d_is_lo else C_SLIDE
        out[4] = C_SLIDE if d_is_lo else C_END0
        out[3] = 0.0
        out[5] = 0.0
        return
    work = np.empty(22)
    arc = work[0:10]
    dell = work[10:22]
    st = K.arc_setup(L[0], L[1], L[2], tau, arc)
    out[6] = st
    if st != K.OK:
        return
    K.direction_ellipse(L[0], L[1], L[2], L[3], tau, arc, dell)
    pieces = np.empty((2, 2))
    npc = K.admissible_pieces(arc, dell, pieces)
    if npc == 0:
        out[6] = K.EMPTY
        return
    if npc == 2:
        out[6] = K.SPLIT
        return
    K.seg_range(dell, pieces[0, 0], pieces[0, 1], res)
    out[0] = res[0]
    out[1] = res[1]
    th0 = arc[6]
    th1 = arc[6] + arc[7]
    a = pieces[0, 0]
    b = pieces[0, 1]
    for side in range(2):
        th = res[2 + side]
        if abs(th - th0) < 1e-14 and abs(a - th0) < 1e-14:
            kd = C_END0
            ps = 0.0
        elif abs(th - th1) < 1e-12 and abs(b - th1) < 1e-12:
            kd = C_END1
            ps = 0.5 * math.pi
        elif abs(th - a) < 1e-14 or abs(th - b) < 1e-14:
            kd = C_ROOT
            ps = 0.0
        else:
            kd = C_TAN
            t1 = arc[0] + arc[2] * math.cos(th) + arc[3] * math.sin(th)
            t2 = arc[1] + arc[4] * math.cos(th) + arc[5] * math.sin(th)
            ps = math.atan2(t2, t1)
        out[2 + 2 * side] = kd
        out[3 + 2 * side] = ps


# ------------------------------------------------------------------------------------------
# branch and bound per edge
# ------------------------------------------------------------------------------------------

def _cand_dir(M, kd, ps, kw, br, omega, ik, flag):
    """Direction (d_x, d_y) duals of candidate kind kd; admissibility not checked here."""
    if kd == C_ROOT:
        dx, dy, _, _ = root_point(M, br, ik, flag)
        return dx, dy
    if kd == C_SLIDE:
        return M[S_T], M[S_T + 1]
    cp = 1.0 if kd == C_END0 else (0.0 if kd == C_END1 else math.cos(ps))
    sp = 0.0 if kd == C_END0 else (1.0 if kd == C_END1 else math.sin(ps))
    dx, dy, _ = psi_point(M, cp, sp, omega, ik, flag)
    return dx, dy


def _turn_rows(A, k, M, wx, wy, dx, dy, sign):
    """Meet the derivative rows of A = sign * angle of d = k e - W_xy with a second enclosure,
    d(angle)/du_i = cross(d, d_i) / |d|^2, expanded as k^2 cross(e, e_i) - k (cross(e, W_i) +
    cross(W, e_i)) - k_i cross(W, e) + cross(W, W_i): the k k_i cross(e, e) term cancels
    exactly, so the fast turn of the direction with k near W_m = 0 keeps its certified sign
    (docs/robust-cones.md, section 3)."""
    n = A.shape[0]
    x2lo, x2hi = _isq(dx[0, 0], dx[0, 1])
    y2lo, y2hi = _isq(dy[0, 0], dy[0, 1])
    d2lo = x2lo + y2lo
    if not d2lo > 0.0:
        return A
    d2hi = x2hi + y2hi
    ilo = 1.0 / d2hi
    ihi = 1.0 / d2lo
    ex = M[S_E]
    ey = M[S_E + 1]
    k2lo, k2hi = _isq(k[0, 0], k[0, 1])
    plo, phi_ = _imul(wx[0, 0], wx[0, 1], ey[0, 0], ey[0, 1])
    qlo, qhi = _imul(wy[0, 0], wy[0, 1], ex[0, 0], ex[0, 1])
    cwlo = plo - qhi  # cross(W, e)
    cwhi = phi_ - qlo
    out = A.copy()
    for i in range(1, n - 1):
        plo, phi_ = _imul(ex[0, 0], ex[0, 1], ey[i, 0], ey[i, 1])
        qlo, qhi = _imul(ey[0, 0], ey[0, 1], ex[i, 0], ex[i, 1])
        t1lo, t1hi = _imul(k2lo, k2hi, plo - qhi, phi_ - qlo)
        plo, phi_ = _imul(ex[0, 0], ex[0, 1], wy[i, 0], wy[i, 1])
        qlo, qhi = _imul(ey[0, 0], ey[0, 1], wx[i, 0], wx[i, 1])
        rlo, rhi = _imul(wx[0, 0], wx[0, 1], ey[i, 0], ey[i, 1])
        slo, shi = _imul(wy[0, 0], wy[0, 1], ex[i, 0], ex[i, 1])
        t2lo, t2hi = _imul(k[0, 0], k[0, 1], (plo - qhi) + (rlo - shi), (phi_ - qlo) + (rhi - slo))
        t3lo, t3hi = _imul(k[i, 0], k[i, 1], cwlo, cwhi)
        plo, phi_ = _imul(wx[0, 0], wx[0, 1], wy[i, 0], wy[i, 1])
        qlo, qhi = _imul(wy[0, 0], wy[0, 1], wx[i, 0], wx[i, 1])
        nlo = ((t1lo - t2hi) - t3hi) + (plo - qhi)
        nhi = ((t1hi - t2lo) - t3lo) + (phi_ - qlo)
        glo, ghi = _imul(nlo, nhi, ilo, ihi)
        if sign < 0.0:
            glo, ghi = -ghi, -glo
        _meet_row(out, i, glo, ghi)
    return _tighten(out)


def _thr_bound(T, sg, dmax):
    """T + asin(sg / dmax) for sg <= 0 (T when dmax is not a positive finite number)."""
    if not (dmax > 0.0 and dmax < 1e300):
        return T
    q = sg / dmax
    if q < -1.0:
        q = -1.0
    return T + math.asin(q)


def _sig_ab(a, b, gy, uu, uy, IF, ik):
    """The arc parameter s of the exit point W = G + s u on the limit surface for G_m = a and
    u_m = b, with G_xy = (0, gy), u_xy (|u_xy|^2 = uu) and IF = 1 / F^2 fixed (_red_rows); -1
    where G is not inside the surface."""
    q = (uu + ik * b * b) * IF
    h = (uy * gy + ik * a * b) * IF
    c = (gy * gy + ik * a * a) * IF - 1.0
    disc = h * h - q * c
    if not (c < 0.0 and disc > 0.0):
        return -1.0
    return -c / (h + math.sqrt(disc))


def _qf_take(lo, hi, v):
    """[lo, hi] widened to hold v."""
    return min(lo, v), max(hi, v)


def _qf_range(qa, qb, qc, alo, ahi, blo, bhi):
    """Range of the quadratic form qa a^2 + 2 qb a b + qc b^2 over [alo, ahi] x [blo, bhi]: its
    corners, its stationary points along the edges, and 0 (its only interior stationary value)
    when the origin is inside."""
    lo = math.inf
    hi = -math.inf
    for ia in range(2):
        a = alo if ia == 0 else ahi
        for ib in range(2):
            b = blo if ib == 0 else bhi
            lo, hi = _qf_take(lo, hi, qa * a * a + 2.0 * qb * a * b + qc * b * b)
        if qc != 0.0:
            b = -qb * a / qc
            if blo < b < bhi:
                lo, hi = _qf_take(lo, hi, qa * a * a + 2.0 * qb * a * b + qc * b * b)
    for ib in range(2):
        b = blo if ib == 0 else bhi
        if qa != 0.0:
            a = -qb * b / qa
            if alo < a < ahi:
                lo, hi = _qf_take(lo, hi, qa * a * a + 2.0 * qb * a * b + qc * b * b)
    if alo <= 0.0 <= ahi and blo <= 0.0 <= bhi:
        lo, hi = _qf_take(lo, hi, 0.0)
    return lo, hi


def _quad_range(c0, c1, c2, xlo, xhi):
    """Range of c0 + c1 x + c2 x^2 over [xlo, xhi]."""
    lo = c0 + c1 * xlo + c2 * xlo * xlo
    hi = lo
    lo, hi = _qf_take(lo, hi, c0 + c1 * xhi + c2 * xhi * xhi)
    if c2 != 0.0:
        x = -c1 / (2.0 * c2)
        if xlo < x < xhi:
            lo, hi = _qf_take(lo, hi, c0 + c1 * x + c2 * x * x)
    return lo, hi


def _iscale(lo, hi, k):
    """k [lo, hi] (as d_scale)."""
    if k >= 0.0:
        return lo * k, hi * k
    return hi * k, lo * k


def _lin2(alo, ahi, blo, bhi, cp, sp):
    """cp [alo, ahi] + sp [blo, bhi] (d_scale then d_add)."""
    l1, h1 = _iscale(alo, ahi, cp)
    l2, h2 = _iscale(blo, bhi, sp)
    return l1 + l2, h1 + h2


def _red_rows(M, kd, ps, sign, ux_t, uy_t, wq, ah, sv, kscale):
    """Meet the derivative rows of the threshold function s = k a - b of _thr_test (sv, in
    place) with those of its two-dimensional reduction (docs/robust-cones.md, section 2, rows
    of s by reduction). Where u_xy, G_xy and IF are fixed on the sub-box (their enclosures are
    points), the arc point depends on the sub-box only through a = G_m and b = u_m, and with
    sigma the arc parameter and q_i = G_m,i + sigma u_m,i,
    s_i = (ik / Den) (omega (W.u)_xy a_hat + C W_m) q_i + k a_hat_i
        = ik (omega a_hat (W.u)_xy q_i / Den + W_m (C q_i / Den + omega a_hat_i)),
    Den = W^T D u / IF = sqrt(D0 + Q(a, b) / kappa^2) (Q a quadratic form), a_hat = sign
    cross(u_T, e) (ah) and C = sign cross(u_T, u_xy). The factors are bounded over the
    rectangle of (a, b): there sigma is least at a corner and at most its value for
    u_m = G_m = 0, W_m grows with a and with b, and Q's range is exact; (W.u)_xy q_i is a
    quadratic in sigma. Nothing happens where the reduction does not apply."""
    cp = 1.0 if kd == C_END0 else (0.0 if kd == C_END1 else math.cos(ps))
    sp = 0.0 if kd == C_END0 else (1.0 if kd == C_END1 else math.sin(ps))
    for j in (S_G, S_G + 1, S_IF):
        if M[j][0, 0] != M[j][0, 1]:
            return
    for j in (S_W1, S_W1 + 1):
        if cp != 0.0 and M[j][0, 0] != M[j][0, 1]:
            return
        if sp != 0.0 and M[j + 3][0, 0] != M[j + 3][0, 1]:
            return
    IF = M[S_IF][0, 0]
    if not (M[S_G][0, 0] == 0.0 and IF > 0.0):
        return
    ux = M[S_W1][0, 0] * cp + M[S_W2][0, 0] * sp
    uy = M[S_W1 + 1][0, 0] * cp + M[S_W2 + 1][0, 0] * sp
    gy = M[S_G + 1][0, 0]
    alo = M[S_G + 2][0, 0]
    ahi = M[S_G + 2][0, 1]
    blo, bhi = _lin2(M[S_W1 + 2][0, 0], M[S_W1 + 2][0, 1], M[S_W2 + 2][0, 0],
                     M[S_W2 + 2][0, 1], cp, sp)
    ik = abs(kscale)  # kscale = omega / kappa^2, omega = +-1
    omega = 1.0 if kscale > 0.0 else -1.0
    uu = ux * ux + uy * uy
    # the arc parameter over the rectangle: no interior minimum (its stationary points, where
    # W_m = 0, are maxima), so the least at a corner; at most the in-plane root (W_m = 0)
    smin = math.inf
    s_ll = 0.0
    s_hh = 0.0
    for ia in range(2):
        a = alo if ia == 0 else ahi
        for ib in range(2):
            b = blo if ib == 0 else bhi
            sg = _sig_ab(a, b, gy, uu, uy, IF, ik)
            if not sg > 0.0:
                return
            smin = min(smin, sg)
            if ia == 0 and ib == 0:
                s_ll = sg
            if ia == 1 and ib == 1:
                s_hh = sg
    q0 = uu * IF
    h0 = uy * gy * IF
    c0 = gy * gy * IF - 1.0
    d0 = h0 * h0 - q0 * c0
    if not (c0 < 0.0 and d0 > 0.0):
        return
    smax = -c0 / (h0 + math.sqrt(d0))
    gu = uy * gy  # (G . u)_xy
    if not gu + smin * uu > 0.0:
        return  # (W . u)_xy > 0 on the rectangle: W_m grows with a and with b
    wmlo = max(alo + s_ll * blo, wq[2][0, 0])
    wmhi = min(ahi + s_hh * bhi, wq[2][0, 1])
    if ux != 0.0:  # the arc parameter over the sub-box itself, from W_x = s u_x
        t1 = wq[0][0, 0] / ux
        t2 = wq[0][0, 1] / ux
        smin = max(smin, min(t1, t2))
        smax = min(smax, max(t1, t2))
    if not (smin <= smax and wmlo <= wmhi):
        return
    wulo = gu + smin * uu
    wuhi = gu + smax * uu
    qlo, qhi = _qf_range(-uu, uy * gy, 1.0 / IF - gy * gy, alo, ahi, blo, bhi)
    dd0 = uu / IF - ux * ux * gy * gy
    dlo = dd0 + ik * qlo
    if not dlo > 0.0:
        return
    dnlo = math.sqrt(dlo)
    dnhi = math.sqrt(dd0 + ik * qhi)
    cs = sign * (ux_t * uy - uy_t * ux)
    p1, p2 = _imul(wulo, wuhi, omega * ah[0, 0], omega * ah[0, 1])
    p3, p4 = _imul(wmlo, wmhi, cs, cs)
    glo, ghi = _imul(p1 + p3, p2 + p4, 1.0 / dnhi, 1.0 / dnlo)
    idlo = 1.0 / dnhi
    idhi = 1.0 / dnlo
    n = sv.shape[0]
    for i in range(1, n - 1):
        mlo, mhi = _lin2(M[S_W1 + 2][i, 0], M[S_W1 + 2][i, 1], M[S_W2 + 2][i, 0],
                         M[S_W2 + 2][i, 1], cp, sp)  # u_m's row
        gmlo = M[S_G + 2][i, 0]
        gmhi = M[S_G + 2][i, 1]
        qlo, qhi = _imul(smin, smax, mlo, mhi)
        qlo += gmlo  # q_i = G_m,i + s u_m,i
        qhi += gmhi
        # (g / Den) q_i + omega W_m a_hat_i
        t1lo, t1hi = _imul(glo, ghi, qlo, qhi)
        t2lo, t2hi = _imul(wmlo, wmhi, omega * ah[i, 0], omega * ah[i, 1])
        _meet_row(sv, i, ik * (t1lo + t2lo), ik * (t1hi + t2hi))
        # the same grouped by W_m, omega a_hat (W.u)_xy q_i / Den + W_m (C q_i / Den +
        # omega a_hat_i), with (W.u)_xy q_i exact as a quadratic in s when G_m,i and u_m,i are
        # points (S2 at 78-85 deg: 110 -> 72 sub-boxes per query)
        if gmlo == gmhi and mlo == mhi:
            plo, phi_ = _quad_range(gu * gmlo, gu * mlo + uu * gmlo, uu * mlo, smin, smax)
        else:
            plo, phi_ = _imul(wulo, wuhi, qlo, qhi)
        a1lo, a1hi = _imul(plo, phi_, omega * ah[0, 0], omega * ah[0, 1])
        a1lo, a1hi = _imul(a1lo, a1hi, idlo, idhi)
        rlo, rhi = _imul(qlo, qhi, idlo, idhi)
        rlo, rhi = _imul(rlo, rhi, cs, cs)
        if omega > 0.0:
            rlo += ah[i, 0]
            rhi += ah[i, 1]
        else:
            rlo -= ah[i, 1]
            rhi -= ah[i, 0]
        a2lo, a2hi = _imul(wmlo, wmhi, rlo, rhi)
        _meet_row(sv, i, ik * (a1lo + a2lo), ik * (a1hi + a2hi))


def _thr_test(A, M, wq, kd, ps, kscale, sign, T, zlo, zhi, fmap, nl, pt):
    """The threshold test of an arc point's candidate (an end or a fixed psi) over a sub-box
    (docs/robust-cones.md, threshold test): with u_T the direction at sign * T and
    s(z) = sign * cross(u_T, k e - W_xy), k = omega W_m / kappa^2 of either sign (an analytic
    function on the whole sub-box), s <= 0 on the sub-box and the candidate's angle enclosure A
    within (T - pi, T + pi) give sign * angle <= T at every admissible point. s <= 0 is shown
    by its value enclosure, or by its exact value at the face point its derivative rows select
    plus the mean value slack of the others, at most sg < 0; with |d| <= dmax on the sub-box,
    the candidate is then at most T + asin(sg / dmax). Returns (shown, that bound).
    wq: the arc point's wrench duals (rows over the free dimensions fmap[:nl]); pt:
    point_end_vec's arguments after ps."""
    if not (A[0, 0] > T - math.pi and A[0, 1] < T + math.pi):
        return False, T
    th = sign * T
    ux = math.cos(th)
    uy = math.sin(th)
    k = d_scale(wq[2], kscale)
    a = d_sub(d_scale(M[S_E + 1], sign * ux), d_scale(M[S_E], sign * uy))
    b = d_sub(d_scale(wq[1], sign * ux), d_scale(wq[0], sign * uy))
    sv = d_sub(d_mul(k, a), b)
    # |d| <= dmax on the sub-box; then s <= sg < 0 gives sign * angle <= T + asin(sg / dmax)
    p1, p2 = _imul(k[0, 0], k[0, 1], M[S_E, 0, 0], M[S_E, 0, 1])
    p3, p4 = _imul(k[0, 0], k[0, 1], M[S_E + 1, 0, 0], M[S_E + 1, 0, 1])
    xlo = p1 - wq[0, 0, 1]
    xhi = p2 - wq[0, 0, 0]
    ylo = p3 - wq[1, 0, 1]
    yhi = p4 - wq[1, 0, 0]
    dmax = math.hypot(max(abs(xlo), abs(xhi)), max(abs(ylo), abs(yhi)))
    if sv[0, 1] <= 0.0:
        return True, _thr_bound(T, sv[0, 1], dmax)
    n = sv.shape[0]
    if not sv[n - 1, 0] < 0.0 or nl < 0:  # nl < 0: no axis sub-box to anchor in
        return False, T
    _red_rows(M, kd, ps, sign, ux, uy, wq, a, sv, kscale)
    ndim = zlo.shape[0]
    zf = np.empty(ndim)
    for i in range(ndim):
        zf[i] = zlo[i]
    slack = 0.0
    for li in range(nl):
        i = fmap[li]
        zf[i], g = _anchor(sv[li + 1, 0], sv[li + 1, 1], zlo[i], zhi[i])
        slack += g
    ok, dx, dy = point_end_vec(zf, kd, ps, *pt)
    if not ok:
        return False, T
    sf = sign * (ux * dy - uy * dx)
    if not sf + slack <= 0.0:
        return False, T
    return True, _thr_bound(T, sf + slack, dmax)


def cand_angle(M, kd, ps, kw, br, omega, ik, e_a, sign, flag, WC, RC, LC, cached, zlo, zhi, fmap,
               nl, pt):
    """sign * (unwrapped angle) of candidate kd over the sub-box, on the branch of e_a at the
    centre, and a mode: 0 value and derivative enclosures valid; 1 only the value enclosure is
    valid, and only over the part of the sub-box where the arc point is admissible (it straddles
    W_m = 0 there); 2 the arc point is inadmissible on the whole sub-box (no constraint).
    Fourth item: an arc point's wrench duals W_x, W_y, W_m (for _thr_test; zeros otherwise)."""
    n = M.shape[1]
    wq = np.zeros((3, n, 2))
    if kd == C_ROOT or kd == C_SLIDE:
        if (cached & 2) != 0 and kd == C_ROOT:
            ib = 0 if br > 0 else 1
            dx = RC[2 * ib]
            dy = RC[2 * ib + 1]
        else:
            dx, dy = _cand_dir(M, kd, ps, kw, br, omega, ik, flag)
        if flag[0] != 0:
            return d_const(0.0, n), 0, -1, wq
        f1 = np.zeros(1, dtype=np.int64)
        A = _angle_at(dx, dy, e_a, sign, f1)
        if kd == C_ROOT:
            f3 = np.zeros(1, dtype=np.int64)
            if (cached & 2) != 0:
                B = root_angle(M, LC[0], LC[1], LC[2], br, e_a, sign, f3)
                dl = LC[2]
            else:
                ex, ey, delta, c12 = _root_line(M, f3)
                B = root_angle(M, ex, ey, delta, br, e_a, sign, f3)
                dl = delta
            if f3[0] == 0:
                # the rows also in their analytic form (S2 at 40-70 deg: 10.2 -> 4.6
                # sub-boxes per query)
                if f1[0] == 0:
                    return _root_rows(M, dl, br, sign, d_meet(A, B)), 0, -1, wq
                return _root_rows(M, dl, br, sign, B), 0, -1, wq
        if f1[0] == 0:
            return A, 0, -1, wq
        return _angle_rect(dx, dy, e_a, sign, flag), 1, -1, wq
    cp = 1.0 if kd == C_END0 else (0.0 if kd == C_END1 else math.cos(ps))
    sp = 0.0 if kd == C_END0 else (1.0 if kd == C_END1 else math.sin(ps))
    if (cached & 1) != 0 and kd == C_END0:
        wx = WC[0]
        wy = WC[1]
        wm = WC[2]
    elif (cached & 1) != 0 and kd == C_END1:
        wx = WC[3]
        wy = WC[4]
        wm = WC[5]
    else:
        wx, wy, wm = psi_W(M, cp, sp, ik, flag)
        if flag[0] == 0:
            _wm_tight(wm, kd, ps, zlo, zhi, fmap, nl, pt)
    if flag[0] != 0:
        return d_const(0.0, n), 0, -1, wq
    wq[0] = wx
    wq[1] = wy
    wq[2] = wm
    k = d_scale(wm, omega * ik)
    if not k[0, 1] > 0.0:
        return d_const(-1e300, n), 2, -1, wq
    if not k[0, 0] > 0.0:
        # Straddles the admissibility switch W_m = 0: bound only the admissible part, k >= 0.
        # For fixed e and W the direction of k e - W turns monotonically with k (a point moving
        # on a line), so its extremes over k in [0, k_hi] are at the two ends.
        hint = 0
        best = -1.0
        for i in range(1, n - 1):
            w = max(abs(k[i, 0]), abs(k[i, 1]))
            if w > best:
                best = w
                hint = i - 1
        ka = d_const(0.0, n)
        kb = d_const(k[0, 1], n)
        # anchor: the centre's W direction (k = 0 end)
        ax = -wx[n - 1, 0]
        ay = -wy[n - 1, 0]
        nrm = math.hypot(ax, ay)
        if not nrm > 0.0:
            flag[0] = 1
            return d_const(0.0, n), 0, hint, wq
        ax /= nrm
        ay /= nrm
        th_a = e_a + K._wrap(math.atan2(ay, ax) - e_a)
        A = _angle_any(d_sub(d_mul(ka, M[S_E]), wx), d_sub(d_mul(ka, M[S_E + 1]), wy), ax, ay,
                       th_a, e_a, sign, flag)
        B = _angle_any(d_sub(d_mul(kb, M[S_E]), wx), d_sub(d_mul(kb, M[S_E + 1]), wy), ax, ay,
                       th_a, e_a, sign, flag)
        A[0, 0] = min(A[0, 0], B[0, 0])
        A[0, 1] = max(A[0, 1], B[0, 1])
        return A, 1, hint, wq
    dx = d_sub(d_mul(k, M[S_E]), wx)
    dy = d_sub(d_mul(k, M[S_E + 1]), wy)
    ax = dx[n - 1, 0]
    ay = dy[n - 1, 0]
    nrm = math.hypot(ax, ay)
    if not nrm > 0.0:
        flag[0] = 1
        return d_const(0.0, n), 0, -1, wq
    ax /= nrm
    ay /= nrm
    th_a = e_a + K._wrap(math.atan2(ay, ax) - e_a)
    f1 = np.zeros(1, dtype=np.int64)
    A = angle_dual(dx, dy, ax, ay, th_a, sign, f1)
    # the same direction without cancellation: v = e - kappa^2 omega W_xy / W_m
    f2 = np.zeros(1, dtype=np.int64)
    iw = d_scale(d_recip(wm, f2), omega / ik)
    vx = d_sub(M[S_E], d_mul(wx, iw))
    vy = d_sub(M[S_E + 1], d_mul(wy, iw))
    B = angle_dual(vx, vy, ax, ay, th_a, sign, f2)
    if f1[0] != 0 and f2[0] != 0:
        return _angle_rect(dx, dy, e_a, sign, flag), 1, -1, wq
    if f1[0] != 0:
        return _turn_rows(B, k, M, wx, wy, dx, dy, sign), 0, -1, wq
    if f2[0] != 0:
        return _turn_rows(A, k, M, wx, wy, dx, dy, sign), 0, -1, wq
    return _turn_rows(d_meet(A, B), k, M, wx, wy, dx, dy, sign), 0, -1, wq


def _angle_rect(dx, dy, e_a, sign, flag):
    """Value-only enclosure of sign * angle of (dx, dy): the corners of the rectangle of the two
    enclosures (the extremes of a convex set's angles are at its corners), unwrapped at the
    centre direction on the branch of e_a. Fails if the rectangle reaches the origin."""
    n = dx.shape[0]
    x0 = dx[0, 0]
    x1 = dx[0, 1]
    y0 = dy[0, 0]
    y1 = dy[0, 1]
    out = d_const(0.0, n)
    if x0 <= 0.0 <= x1 and y0 <= 0.0 <= y1:
        flag[0] = 1
        return out
    a = math.atan2(dy[n - 1, 0], dx[n - 1, 0])
    th_a = e_a + K._wrap(a - e_a)
    lo = 1e300
    hi = -1e300
    for i in range(4):
        cx = x0 if i % 2 == 0 else x1
        cy = y0 if i < 2 else y1
        t = th_a + K._wrap(math.atan2(cy, cx) - a)
        lo = min(lo, t)
        hi = max(hi, t)
    if sign > 0.0:
        out[0, 0] = lo
        out[0, 1] = hi
    else:
        out[0, 0] = -hi
        out[0, 1] = -lo
    return out


def _angle_any(dx, dy, ax, ay, th_a, e_a, sign, flag):
    """angle_dual, or the corner (value-only) enclosure when the direction leaves 90 deg."""
    f1 = np.zeros(1, dtype=np.int64)
    A = angle_dual(dx, dy, ax, ay, th_a, sign, f1)
    if f1[0] == 0:
        return A
    return _angle_rect(dx, dy, e_a, sign, flag)


def _angle_at(dx, dy, e_a, sign, flag):
    """sign * angle of (dx, dy), anchored at its centre direction on the branch of e_a."""
    n = dx.shape[0]
    ax = dx[n - 1, 0]
    ay = dy[n - 1, 0]
    nrm = math.hypot(ax, ay)
    if not nrm > 0.0:
        flag[0] = 1
        return d_const(0.0, n)
    ax /= nrm
    ay /= nrm
    th_a = e_a + K._wrap(math.atan2(ay, ax) - e_a)
    return angle_dual(dx, dy, ax, ay, th_a, sign, flag)


def _centre_branch(M):
    """Branch (+-1) of the W_m = 0 line's intersection that lies on the arc at the centre."""
    n = M.shape[1]
    c = n - 1
    f1x = M[S_W1][c, 0]
    f1y = M[S_W1 + 1][c, 0]
    w1m = M[S_W1 + 2][c, 0]
    f2x = M[S_W2][c, 0]
    f2y = M[S_W2 + 1][c, 0]
    w2m = M[S_W2 + 2][c, 0]
    gy = M[S_G + 1][c, 0]
    gm = M[S_G + 2][c, 0]
    ux = w2m * f1x - w1m * f2x
    uy = w2m * f1y - w1m * f2y
    nu = math.hypot(ux, uy)
    ex = ux / nu
    ey = uy / nu
    c12 = f1x * f2y - f1y * f2x
    delta = (ux * gy - gm * c12) / nu
    m2 = max(1.0 / M[S_IF][c, 0] - delta * delta, 0.0)
    best = -1e300
    out = 1
    for ib in range(2):
        br = 1.0 if ib == 0 else -1.0
        mu = br * math.sqrt(m2)
        wx = mu * ex - delta * ey
        wy = mu * ey + delta * ex
        px = wx
        py = wy - gy
        t1 = (px * f2y - py * f2x) / c12
        t2 = (f1x * py - f1y * px) / c12
        sc = min(t1, t2)
        if sc > best:
            best = sc
            out = 1 if ib == 0 else -1
    return out


def _topology(M, kind, omega, ik, kw, flag, WC, RC, LC, zlo, zhi, fmap, nl, pt):
    """Certify over the sub-box that every point's cone is one admissible piece (MECHANICS 5)
    and return (ok, g0_pos, g1_pos, g0_neg, g1_neg, br): end admissibility signs certified, and
    the branch of the W_m = 0 line that can meet the arc (0: none can). Fills the caches WC
    (W_x, W_y, W_m at psi = 0 and pi/2) and RC (-W_xy at the two root branches)."""
    cc = _gravity_c(M, ik, flag)
    if not cc[0, 1] < 0.0 or flag[0] != 0:
        return False, False, False, False, False, 0
    if kind == K.KIND_SLIDE1:
        dx, dy, g = psi_point(M, 1.0, 0.0, omega, ik, flag)
        cr = d_sub(d_mul(dx, M[S_T + 1]), d_mul(dy, M[S_T]))
        ok = flag[0] == 0 and g[0, 0] > 0.0 and (cr[0, 0] > 0.0 or cr[0, 1] < 0.0)
        return ok, True, False, False, False, 0
    if not (M[S_VT][0, 0] > 0.0 and M[S_VT + 1][0, 0] > 0.0):
        return False, False, False, False, False, 0
    wx, wy, wm = psi_W(M, 1.0, 0.0, ik, flag)
    WC[0] = wx
    WC[1] = wy
    WC[2] = wm
    wx, wy, wm = psi_W(M, 0.0, 1.0, ik, flag)
    WC[3] = wx
    WC[4] = wy
    WC[5] = wm
    if flag[0] != 0:
        return False, False, False, False, False, 0
    # the ends' admissibility signs from W_m's value enclosures, met with exact corner values
    # where they contain 0 (the candidates below reuse these enclosures)
    _wm_tight(WC[2], C_END0, 0.0, zlo, zhi, fmap, nl, pt)
    _wm_tight(WC[5], C_END1, 0.0, zlo, zhi, fmap, nl, pt)
    g0 = d_scale(WC[2], omega)
    g1 = d_scale(WC[5], omega)
    g0p = g0[0, 0] > 0.0
    g1p = g1[0, 0] > 0.0
    g0n = g0[0, 1] < 0.0
    g1n = g1[0, 1] < 0.0
    if not (g0p or g1p):
        return False, g0p, g1p, g0n, g1n, 0
    if (g0p and g1n) or (g0n and g1p):
        # Ends of certified opposite admissibility: W_m is linear in t and a line meets the
        # ellipse at most twice, so exactly one crossing lies on the arc, at every z of Z. It is
        # a simple crossing, so the line meets the limit surface twice and the branches stay
        # distinct; the on-arc one is continuous on Z, hence the same branch throughout. Take
        # it from the centre values.
        return True, g0p, g1p, g0n, g1n, _centre_branch(M)
    # at most one crossing of W_m = 0 on the arc: one branch of the line never meets t >= 0
    ex, ey, delta, c12 = _root_line(M, flag)
    if flag[0] != 0:
        return False, g0p, g1p, g0n, g1n, 0
    LC[0] = ex
    LC[1] = ey
    LC[2] = delta
    disc = d_sub(d_recip(M[S_IF], flag), d_sq(delta))
    if disc[0, 1] < 0.0:
        return True, g0p, g1p, g0n, g1n, 0  # the line misses the limit surface
    if not disc[0, 0] > 0.0:
        return False, g0p, g1p, g0n, g1n, 0
    off = np.zeros(2, dtype=np.bool_)
    for ib in range(2):
        br = 1.0 if ib == 0 else -1.0
        dx, dy, t1, t2 = root_from_line(M, ex, ey, delta, c12, br, flag)
        RC[2 * ib] = dx
        RC[2 * ib + 1] = dy
        off[ib] = t1[0, 1] < 0.0 or t2[0, 1] < 0.0
    if flag[0] != 0:
        return False, g0p, g1p, g0n, g1n, 0
    if off[0] and off[1]:
        return True, g0p, g1p, g0n, g1n, 0
    if off[0]:
        return True, g0p, g1p, g0n, g1n, -1
    if off[1]:
        return True, g0p, g1p, g0n, g1n, 1
    return False, g0p, g1p, g0n, g1n, 0


def line_search(side, ref, L, fv, nsamp, phi, gx, gy, omega, kind, ctype, cidx, eidx, along,
                slide, snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim):
    """A better lower bound of max f: sample the box edges through the worst vertex (the
    failures of the vertex rule are interior extremes along one parameter, MECHANICS 7), at
    ``nsamp - 1`` interior points each. Only improves pruning; soundness does not depend on it."""
    sign = 1.0 if side == 0 else -1.0
    order = np.argsort(-fv)
    pc = np.empty(8)
    z = np.empty(ndim)
    for r in range(min(1, fv.shape[0])):
        iv = order[r]
        for j in range(ndim):
            for k in range(ndim):
                z[k] = 1.0 if (iv >> (ndim - 1 - k)) & 1 else -1.0
            for m in range(1, nsamp):
                z[j] = -1.0 + 2.0 * m / nsamp
                point_cone(z, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide,
                           snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc, pc)
                if pc[6] == K.OK:
                    lu = ref + K._wrap(pc[0] - ref)
                    e = lu if side == 0 else lu + (pc[1] - pc[0])
                    if sign * e > L:
                        L = sign * e
    return L


def _free_dims(zlo, zhi, fmap, loc):
    """The free (nonzero-width) dimensions of [zlo, zhi]: fmap[:nl] their indices, loc[i] the
    local index of dimension i (-1: pinned). Returns nl."""
    nl = 0
    for i in range(zlo.shape[0]):
        if zhi[i] > zlo[i]:
            fmap[nl] = i
            loc[i] = nl
            nl += 1
        else:
            loc[i] = -1
    return nl


def _fold_pinned(base0, bdim, bhw, zlo, loc, base0m, bdimm):
    """A face's pinned dimensions (loc[j] < 0) folded into the base values base0m, the free
    ones renumbered to their local index loc[j] in bdimm (the face's compact duals)."""
    for k in range(base0.shape[0]):
        j = bdim[k]
        if j < 0:
            continue
        if loc[j] >= 0:
            base0m[k] = base0[k]
            bdimm[k] = loc[j]
        else:
            base0m[k] = base0[k] + bhw[k] * zlo[j]
            bdimm[k] = -1


def _bisect_into(blo, bhi, top, zlo, zhi, d):
    """The two halves of [zlo, zhi] along dimension d, as rows top and top + 1 of the stack."""
    mid = 0.5 * (zlo[d] + zhi[d])
    blo[top] = zlo
    bhi[top] = zhi
    bhi[top, d] = mid
    blo[top + 1] = zlo
    bhi[top + 1] = zhi
    blo[top + 1, d] = mid


def _edge_at(z, side, ref, L, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide,
             snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc, pc):
    """The incumbent L (f units: lo for side 0, -hi for side 1, unwrapped near ref, rad) raised
    by the exact edge at the box point z. A box vertex is skipped: its cone is one of the vertex
    cones, whose edges are already in L0 <= L. Returns (False when z's cone is not OK, its
    status then in pc[6]; L); pc (8,) holds z's cone."""
    at_vertex = True
    for i in range(z.shape[0]):
        if abs(z[i]) != 1.0:
            at_vertex = False
    if at_vertex:
        return True, L
    point_cone(z, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers,
               kappa, base0, bdim, bhw, nv, ns, nc, pc)
    if pc[6] != K.OK:
        return False, L
    lf = ref + K._wrap(pc[0] - ref)
    ef = lf if side == 0 else lf + (pc[1] - pc[0])
    sign = 1.0 if side == 0 else -1.0
    if sign * ef > L:
        L = sign * ef
    return True, L


def _face_rot(A, side, ref, L, tol, budget, pk, pp, pe, zlo, zhi, phi, gx, gy, omega, kind, ctype,
              cidx, eidx, along, slide, snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc,
              pt, stats, hlo, hhi):
    """Bound the candidate pk (arc psi pp, branch pe) over a face [zlo, zhi] with >= 2 free
    dimensions in coordinates turned to its gradient (docs/robust-cones.md section 2, rotated
    search of a face).

    A holds the candidate's rows over the face (all dimensions). The face's free dimensions are
    covered by the parallelepiped y = y0 + Q diag(rad) u, u in [-1, 1]^nl, Q the Householder
    reflection taking the first axis to the gradient direction (the midpoints of A's rows),
    rad_l = sum_i |Q_il| r_i; sub-boxes in u are bisected, those whose image's bounding box
    misses the face are dropped, and each is bounded like a face (the candidate's exact value at
    the anchor its rows select plus the mean value slack, and the convex bound over the face
    clipped to the image's bounding box). L (the f-units incumbent, side's sign applied, ref
    the unwrapping reference) rises only by exact edges at face points. A sub-box whose anchor
    lies outside the face with a value above L + tol (the face's worst case is on its boundary,
    and the parallelepiped reaches past it) is split along its longest extent down to ROT_EXT,
    then handed back as the axis box that bounds its image within the face: hlo, hhi rows
    0..nh-1. Returns (1 certified / 0 gave up, the largest bound of a pruned sub-box,
    sub-boxes, nh, L)."""
    ndim = zlo.shape[0]
    ik = 1.0 / (kappa * kappa)
    sign = 1.0 if side == 0 else -1.0
    fmap = np.zeros(ndim, dtype=np.int64)
    loc = np.full(ndim, -1, dtype=np.int64)
    nl = _free_dims(zlo, zhi, fmap, loc)
    n = nl + 2
    # the gradient direction in z units (row l is d/du = d/dz * r)
    r = np.empty(nl)
    y0 = np.empty(nl)
    v = np.empty(nl)
    gn = 0.0
    for li in range(nl):
        i = fmap[li]
        r[li] = 0.5 * (zhi[i] - zlo[i])
        y0[li] = 0.5 * (zlo[i] + zhi[i])
        v[li] = 0.5 * (A[i + 1, 0] + A[i + 1, 1]) / r[li]
        gn += v[li] * v[li]
    gn = math.sqrt(gn)
    if not gn > 0.0:
        return 0, 0.0, 0, 0, L
    for li in range(nl):
        v[li] /= gn
    # Householder: Q = I - 2 h h^T / h^T h, h = v + sgn(v_0) e_0 maps e_0 to -sgn(v_0) v
    Q = np.zeros((nl, nl))
    h = v.copy()
    h[0] += 1.0 if v[0] >= 0.0 else -1.0
    hh = 0.0
    for li in range(nl):
        hh += h[li] * h[li]
    for a_ in range(nl):
        for b_ in range(nl):
            Q[a_, b_] = (1.0 if a_ == b_ else 0.0) - 2.0 * h[a_] * h[b_] / hh
    rad = np.zeros(nl)
    for li in range(nl):
        for m in range(nl):
            rad[m] += abs(Q[li, m]) * r[li]
    base0m = base0.copy()
    bdimm = bdim.copy()
    _fold_pinned(base0, bdim, bhw, zlo, loc, base0m, bdimm)
    ulo = np.empty((budget + 2, nl))
    uhi = np.empty((budget + 2, nl))
    # the whole parallelepiped reaches past the face, which its first-order bound did not
    # settle: start from its two halves along the gradient
    for li in range(nl):
        ulo[0, li] = -1.0
        uhi[0, li] = 1.0
        ulo[1, li] = -1.0
        uhi[1, li] = 1.0
    uhi[0, 0] = 0.0
    ulo[1, 0] = 0.0
    top = 2
    rot = np.empty((nl, nl))
    yc = np.empty(nl)
    z = np.empty(ndim)
    dum = np.zeros(nl)
    flag = np.zeros(1, dtype=np.int64)
    pc = np.empty(8)
    WC = np.zeros((6, n, 2))
    RC = np.zeros((4, n, 2))
    LC = np.zeros((3, n, 2))
    U = -1e300
    boxes = 0
    nh = 0
    T = L + tol
    ext = np.empty(nl)
    ua = np.empty(nl)  # the anchor in a sub-box's u coordinates
    while top > 0:
        top -= 1
        boxes += 1
        if boxes > budget:
            return 0, 0.0, boxes, 0, L
        lo = ulo[top].copy()
        hi = uhi[top].copy()
        # image: y = y0 + Q diag(rad) (c + diag(w) u'), u' in [-1, 1]
        miss = False
        for a_ in range(nl):
            yc[a_] = y0[a_]
            ext[a_] = 0.0
            for m in range(nl):
                cm = 0.5 * (lo[m] + hi[m])
                wm_ = 0.5 * (hi[m] - lo[m])
                yc[a_] += Q[a_, m] * rad[m] * cm
                rot[a_, m] = Q[a_, m] * rad[m] * wm_
                ext[a_] += abs(rot[a_, m])
            i = fmap[a_]
            if yc[a_] - ext[a_] > zhi[i] or yc[a_] + ext[a_] < zlo[i]:
                miss = True
        if miss:
            continue
        flag[0] = 0
        M = model(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers,
                  base0m, bdimm, bhw, nv, ns, dum, dum, flag, pk == C_ROOT, rot, yc)
        stats[1] += 1
        if flag[0] != 0:
            return 0, 0.0, boxes, 0, L
        B, amode, _, _ = cand_angle(M, pk, pp, 1, 0, omega, ik, pe, sign, flag, WC, RC, LC, 0,
                                    zlo, zhi, fmap, -1, pt)
        stats[1] += 1
        # an enclosure that failed or holds only values (a straddling W_m) gives up, as does a
        # centre direction 90 deg or more from the face's branch anchor pe: at a face point the
        # sub-box's unwrapping (within 90 deg of its centre's) and the face's (within 180 deg of
        # pe) then agree
        if flag[0] != 0 or amode != 0:
            return 0, 0.0, boxes, 0, L
        th_c = sign * B[n - 1, 0]
        if not abs(th_c - pe) < 0.5 * math.pi:
            return 0, 0.0, boxes, 0, L
        slack = 0.0
        best = -1.0
        split = -1
        for m in range(nl):
            ua[m], g = _anchor(B[m + 1, 0], B[m + 1, 1], lo[m], hi[m])
            slack += g
            w = max(abs(B[m + 1, 0]), abs(B[m + 1, 1]))
            if w > best:
                best = w
                split = m
        inside = True
        for i in range(ndim):
            z[i] = zlo[i]
        for a_ in range(nl):
            ya = y0[a_]
            for m in range(nl):
                ya += Q[a_, m] * rad[m] * ua[m]
            i = fmap[a_]
            z[i] = ya
            if ya < zlo[i] or ya > zhi[i]:
                inside = False
        af = point_candidate(z, pk, pp, 0, phi, gx, gy, omega, kind, ctype, cidx, eidx,
                             along, slide, snormal, fingers, kappa, base0, bdim, bhw, nv, ns,
                             nc)
        if not math.isfinite(af):
            return 0, 0.0, boxes, 0, L
        vf = sign * (th_c + K._wrap(af - th_c))
        if vf > L:
            # f <= c: the exact edge at the face point nearest the anchor may raise L
            for a_ in range(nl):
                i = fmap[a_]
                z[i] = min(max(z[i], zlo[i]), zhi[i])
            ok, L = _edge_at(z, side, ref, L, phi, gx, gy, omega, kind, ctype, cidx, eidx,
                             along, slide, snormal, fingers, kappa, base0, bdim, bhw, nv, ns,
                             nc, pc)
            if not ok:
                return 0, 0.0, boxes, 0, L
            T = L + tol
        if inside and vf > T:
            return 0, 0.0, boxes, 0, L  # a better incumbent on the face: the axis search finds it
        ub = min(B[0, 1], vf + slack)
        if ub > T:
            # the bound over the part within the face: with d_m = (u_m(z) - ua_m) / w_m,
            # c(z) <= vf + sum_m max(B_m,lo d_m, B_m,hi d_m), a convex function of z, so its
            # largest value over the face clipped to the image's bounding box (a superset)
            # is at one of that box's corners
            ubc = -1e300
            for t in range(1 << nl):
                val = vf
                for m in range(nl):
                    um = 0.0
                    for a_ in range(nl):
                        i = fmap[a_]
                        if (t >> a_) & 1:
                            ya = min(zhi[i], yc[a_] + ext[a_])
                        else:
                            ya = max(zlo[i], yc[a_] - ext[a_])
                        um += Q[a_, m] * (ya - y0[a_])
                    dm = (um / rad[m] - ua[m]) / (0.5 * (hi[m] - lo[m]))
                    val += max(B[m + 1, 0] * dm, B[m + 1, 1] * dm)
                if val > ubc:
                    ubc = val
            if ubc < ub:
                ub = ubc
        emax = 0.0
        for a_ in range(nl):
            emax = max(emax, ext[a_])
        if not inside and vf > T and ub > T and emax > ROT_EXT:
            # split the u dimension of the largest extent: the part near the boundary
            # shrinks until it can be handed back
            wbest = -1.0
            for m in range(nl):
                if rad[m] * (hi[m] - lo[m]) > wbest:
                    wbest = rad[m] * (hi[m] - lo[m])
                    split = m
        elif not inside and vf > T and ub > T:
            if nh >= hlo.shape[0]:
                return 0, 0.0, boxes, 0, L
            for i in range(ndim):
                hlo[nh, i] = zlo[i]
                hhi[nh, i] = zhi[i]
            for a_ in range(nl):
                i = fmap[a_]
                hlo[nh, i] = max(zlo[i], yc[a_] - ext[a_])
                hhi[nh, i] = min(zhi[i], yc[a_] + ext[a_])
            nh += 1
            continue
        if ub <= T:
            if ub > U:
                U = ub
            continue
        if split < 0 or hi[split] - lo[split] < 1e-9 or top + 2 > budget:
            return 0, 0.0, boxes, 0, L
        _bisect_into(ulo, uhi, top, lo, hi, split)
        top += 2
    return 1, U, boxes, nh, L


def edge_bound(side, ref, L0, tol, budget, phi, gx, gy, omega, kind, ctype, cidx, eidx, along,
               slide, snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim, fv, stats,
               rootpc, rootM, rootC, rooti):
    """Certified upper bound of f = lo (side 0) or -hi (side 1) over the box, unwrapped near ref.

    Returns (result code, bound). stats (4,) int: boxes, interval evaluations, pruned, budget hit.
    The root box is the same for both edges: side 0 stores its centre cone, model and topology
    certificate in rootpc, rootM, rootC (the caches WC, RC, LC) and rooti (rooti[0] = 1: stored),
    side 1 takes them from there.
    """
    n = ndim + 2
    ik = 1.0 / (kappa * kappa)
    sign = 1.0 if side == 0 else -1.0
    blo = np.empty((budget + 2, ndim))
    bhi = np.empty((budget + 2, ndim))
    top = 0
    for i in range(ndim):
        blo[0, i] = -1.0
        bhi[0, i] = 1.0
    top = 1
    # a box reduced to the worst face of its monotone dimensions carries the candidate whose
    # monotonicity allowed it (kind, psi), -1: none (docs/robust-cones.md, monotone faces)
    pink = np.full(budget + 2, -1, dtype=np.int64)
    pinp = np.zeros(budget + 2)
    # per box the unwrapped edge at the centre of the non-face box it came from: a face's
    # candidate is continuous on that box and within 90 deg of its value there (its branch)
    pine = np.zeros(budget + 2)
    # per box 1 when a rotated search of its face gave up (its sub-faces do not retry)
    prot = np.zeros(budget + 2, dtype=np.int64)
    norot = np.zeros((0, 0))
    hlo = np.empty((ROT_HAND, ndim))
    hhi = np.empty((ROT_HAND, ndim))
    Ar = np.zeros((n, 2))
    L = L0
    U = -1e300
    pc = np.empty(8)
    flag = np.zeros(1, dtype=np.int64)
    boxes = 0
    zc = np.empty(ndim)
    zf = np.empty(ndim)
    zf2 = np.empty(ndim)
    gmax = np.empty(ndim)
    mono = np.zeros(ndim, dtype=np.bool_)
    # a face's pinned dimensions have zero derivative rows throughout: the duals leave them
    # out (rows of the free dimensions fmap[:nl] only, the pinned ones folded into base0m)
    base0m = base0.copy()
    bdimm = bdim.copy()
    fmap = np.zeros(max(ndim, 1), dtype=np.int64)
    loc = np.zeros(max(ndim, 1), dtype=np.int64)
    # point_wm's arguments after ps (exact W_m at corners, _wm_tight)
    pt = (phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal, fingers, kappa,
          base0, bdim, bhw, nv, ns, nc)
    # the caches of _topology and a candidate's rows put back to all dimensions, allocated once
    # (a box with nl free dimensions uses the first nl + 2 rows of the caches)
    WCf = np.zeros((6, n, 2))
    RCf = np.zeros((4, n, 2))
    LCf = np.zeros((3, n, 2))
    Af = np.zeros((n, 2))
    while top > 0:
        top -= 1
        zlo = blo[top].copy()
        zhi = bhi[top].copy()
        pk = pink[top]
        pp = pinp[top]
        pe = pine[top]
        pr = prot[top]
        can_rot = False
        reduce = False
        rk = -1
        rp = 0.0
        boxes += 1
        if boxes > budget:
            stats[0] += boxes
            stats[3] += 1
            return R_UNCERTIFIED, 0.0
        for i in range(ndim):
            zc[i] = 0.5 * (zlo[i] + zhi[i])
        shared = boxes == 1 and rooti[0] == 1  # side 1's root box: side 0's results
        # A face (pk >= 0) needs no exact cone at its centre: its cover is its box's candidate,
        # the branch comes from that box (pe), and measured on the benchmark's states its centre
        # value never raised L beyond the other evaluations (the same sub-boxes without it)
        if shared:
            pc[:] = rootpc
        elif pk < 0:
            point_cone(zc, phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                       fingers, kappa, base0, bdim, bhw, nv, ns, nc, pc)
            if boxes == 1:
                rootpc[:] = pc
        if pk < 0:
            if pc[6] == K.SPLIT:
                stats[0] += boxes
                return R_UNCERTIFIED, pc[6]
            if pc[6] != K.OK:
                stats[0] += boxes
                return R_EMPTY, pc[6]
        split_dim = -1
        ub = 1e300
        kd = -1
        ps = 0.0
        if pk >= 0:
            e_a = pe
        else:
            lo_u = ref + K._wrap(pc[0] - ref)
            hi_u = lo_u + (pc[1] - pc[0])
            e_a = lo_u if side == 0 else hi_u
            fa = sign * e_a
            if fa > L:
                L = fa
            kd = int(pc[2 + 2 * side])
            ps = pc[3 + 2 * side]
        if shared:
            M = rootM
            nl = ndim
            for i in range(ndim):
                fmap[i] = i  # the root box: every dimension free
            WC = WCf[:, :n]
            RC = RCf[:, :n]
            LC = LCf[:, :n]
            WC[:] = rootC[0:6]
            RC[:] = rootC[6:10]
            LC[:] = rootC[10:13]
            flag[0] = rooti[1]
            kw = rooti[2]
            topo_ok = rooti[3] == 1
            g0p = rooti[4] == 1
            g1p = rooti[5] == 1
            g0n = rooti[6] == 1
            g1n = rooti[7] == 1
            br = rooti[8]
            cmask = rooti[9]
        else:
            flag[0] = 0
            nl = _free_dims(zlo, zhi, fmap, loc)
            if nl < ndim:
                _fold_pinned(base0, bdim, bhw, zlo, loc, base0m, bdimm)
                M = model(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                          fingers, base0m, bdimm, bhw, nv, ns, zlo[fmap[:nl]], zhi[fmap[:nl]],
                          flag, pk < 0 or pk == C_ROOT, norot, zc)
            else:
                M = model(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                          fingers, base0, bdim, bhw, nv, ns, zlo, zhi, flag,
                          pk < 0 or pk == C_ROOT, norot, zc)
            stats[1] += 1
            WC = WCf[:, :nl + 2]
            RC = RCf[:, :nl + 2]
            LC = LCf[:, :nl + 2]
            # the ray whose moment reaches the W_m = 0 line (the larger at the centre)
            w1m = 0.5 * (M[S_W1 + 2][0, 0] + M[S_W1 + 2][0, 1])
            w2m = 0.5 * (M[S_W2 + 2][0, 0] + M[S_W2 + 2][0, 1])
            kw = 1 if abs(w1m) >= abs(w2m) else 2
            # A face carrying its box's candidate bounds that candidate, not f: the cover and
            # its topology certificate were settled on the box (docs/robust-cones.md, monotone
            # reduction), so only the W_m = 0 point, whose branch the certificate fixes, needs
            # it again (measured: 13 % (S1) and 21 % (S2) of the instructions, same sub-boxes)
            topo_ok = True
            g0p = False
            g1p = False
            g0n = False
            g1n = False
            br = 0
            # which caches _topology filled: 1 the arc ends, 2 the W_m = 0 line and points
            cmask = 0
            if pk < 0 or pk == C_ROOT:
                topo_ok, g0p, g1p, g0n, g1n, br = _topology(M, kind, omega, ik, kw, flag, WC,
                                                            RC, LC, zlo, zhi, fmap, nl, pt)
                if kind != K.KIND_SLIDE1:
                    cmask = 1 if ((g0p and g1n) or (g0n and g1p)) else 3
            if boxes == 1:
                rootM[:] = M
                rootC[0:6] = WC
                rootC[6:10] = RC
                rootC[10:13] = LC
                rooti[0] = 1
                rooti[1] = flag[0]
                rooti[2] = kw
                rooti[3] = 1 if topo_ok else 0
                rooti[4] = 1 if g0p else 0
                rooti[5] = 1 if g1p else 0
                rooti[6] = 1 if g0n else 0
                rooti[7] = 1 if g1n else 0
                rooti[8] = br
                rooti[9] = cmask
        if topo_ok and flag[0] == 0:
            # candidate set J covering every point of the sub-box
            nj = 0
            jk = np.empty(2, dtype=np.int64)
            jp = np.empty(2)
            good = True
            if pk >= 0:
                jk[0] = pk  # the candidate that bounds the box this face came from
                jp[0] = pp
                nj = 1
            elif kind == K.KIND_SLIDE1:
                jk[0] = kd
                jp[0] = 0.0
                nj = 1
            elif kd == C_END0 or kd == C_END1:
                gp = g0p if kd == C_END0 else g1p
                go = g1p if kd == C_END0 else g0p
                jk[0] = kd
                jp[0] = ps
                nj = 1
                if not gp:
                    if go and br != 0:
                        jk[1] = C_ROOT
                        jp[1] = 0.0
                        nj = 2
                    else:
                        good = False
            elif kd == C_ROOT:
                if br == 0:
                    good = False
                else:
                    jk[0] = C_ROOT
                    jp[0] = 0.0
                    nj = 1
                    if not ((g0p and g1n) or (g0n and g1p)):
                        # one end uncertain: where it is admissible it is a candidate
                        if g1p:
                            jk[1] = C_END0
                        else:
                            jk[1] = C_END1
                        jp[1] = 0.0 if g1p else 0.5 * math.pi
                        nj = 2
            else:  # tangent
                _, _, gt = psi_point(M, math.cos(ps), math.sin(ps), omega, ik, flag)
                if flag[0] != 0 or not gt[0, 0] > 0.0:
                    good = False
                jk[0] = C_TAN
                jp[0] = ps
                nj = 1
            if good:
                # an interval-certified bound per candidate (mean value form on the face
                # selected by the certified derivative signs)
                ub = -1e300
                best_w = -1.0
                for q in range(nj):
                    kq = jk[q]
                    A, amode, hint, wq = cand_angle(M, kq, jp[q], kw, br, omega, ik, e_a,
                                                     sign, flag, WC, RC, LC, cmask, zlo, zhi,
                                                     fmap, nl, pt)
                    if flag[0] != 0:
                        good = False
                        break
                    stats[1] += 1
                    if nl < ndim:  # the rows of the pinned dimensions back, as zeros
                        Af[:] = 0.0
                        Af[0] = A[0]
                        Af[n - 1] = A[nl + 1]
                        for li in range(nl):
                            Af[fmap[li] + 1] = A[li + 1]
                        A = Af
                        if hint >= 0:
                            hint = fmap[hint]
                    if amode == 2:
                        if pk >= 0:
                            good = False  # admissible on the face (it was on its box)
                            break
                        continue  # inadmissible on the whole sub-box: not needed
                    arc = kq == C_END0 or kq == C_END1 or kq == C_TAN
                    if amode == 1 and arc and A[0, 1] > L + tol:
                        shown, ut = _thr_test(A, M, wq, kq, jp[q], omega * ik, sign, L + tol,
                                              zlo, zhi, fmap, nl, pt)
                        if shown:
                            ub = max(ub, ut)  # settled: no need to shrink W_m's range
                            continue
                    if amode == 1:
                        ub = max(ub, A[0, 1])  # value enclosure over the admissible part
                        if hint >= 0 and zhi[hint] - zlo[hint] > 1e-6 and best_w < 1e6:
                            best_w = 1e6
                            split_dim = hint  # shrink the range of W_m first
                        continue
                    th_c = sign * A[n - 1, 0]  # the candidate's angle at the centre
                    if pk >= 0 and nl >= ROT_MIN_FREE and pr == 0 and kq != C_ROOT \
                            and kq != C_SLIDE:
                        can_rot = True  # an arc point's candidate on a face: rotatable
                        Ar[:] = A
                    # face point: certified monotone dims at their worst face
                    slack = 0.0
                    for i in range(ndim):
                        glo = A[i + 1, 0]
                        ghi = A[i + 1, 1]
                        mono[i] = (glo > 0.0 or ghi < 0.0) and zhi[i] > zlo[i]
                        zf[i], gmax[i] = _anchor(glo, ghi, zlo[i], zhi[i])
                        slack += gmax[i]
                    for i in range(ndim):
                        w = max(abs(A[i + 1, 0]), abs(A[i + 1, 1]))
                        if w > best_w and zhi[i] > zlo[i]:
                            best_w = w
                            split_dim = i
                    # the candidate at the anchor point, on the branch of the centre
                    # (within 90 deg of the centre's direction, certified above)
                    af = point_candidate(zf, kq, jp[q], br, phi, gx, gy, omega, kind, ctype,
                                         cidx, eidx, along, slide, snormal, fingers, kappa,
                                         base0, bdim, bhw, nv, ns, nc)
                    if not math.isfinite(af):
                        good = False
                        break
                    vf = sign * (th_c + K._wrap(af - th_c))
                    ubq = min(A[0, 1], vf + slack)
                    # one free dimension: bound it from both of its faces, with the exact
                    # values there and the derivative interval [-qn, pn] (two lines)
                    nfree = 0
                    ifree = -1
                    for i in range(ndim):
                        if not (A[i + 1, 0] > 0.0 or A[i + 1, 1] < 0.0) and zhi[i] > zlo[i]:
                            nfree += 1
                            ifree = i
                    if nj == 1 and mono.any():
                        reduce = True  # the one candidate bounds f and is monotone there
                        rk = kq
                        rp = jp[q]
                    if nfree == 1:
                        zf2[:] = zf
                        zf2[ifree] = zlo[ifree]
                        am = point_candidate(zf2, kq, jp[q], br, phi, gx, gy, omega, kind,
                                             ctype, cidx, eidx, along, slide, snormal,
                                             fingers, kappa, base0, bdim, bhw, nv, ns, nc)
                        zf2[ifree] = zhi[ifree]
                        ap = point_candidate(zf2, kq, jp[q], br, phi, gx, gy, omega, kind,
                                             ctype, cidx, eidx, along, slide, snormal,
                                             fingers, kappa, base0, bdim, bhw, nv, ns, nc)
                        if math.isfinite(am) and math.isfinite(ap):
                            va = sign * (th_c + K._wrap(am - th_c))
                            vb = sign * (th_c + K._wrap(ap - th_c))
                            pn = max(A[ifree + 1, 1], 0.0)   # f' <= pn (per unit u)
                            qn = max(-A[ifree + 1, 0], 0.0)  # f' >= -qn
                            if pn + qn > 0.0:
                                us = (vb - va + qn - pn) / (pn + qn)
                            else:
                                us = 0.0
                            if us >= 1.0:
                                two = va + 2.0 * pn
                            elif us <= -1.0:
                                two = vb + 2.0 * qn
                            else:
                                two = va + pn * (us + 1.0)
                            two = max(two, max(va, vb))
                            ubq = min(ubq, two)
                    if arc and ubq > L + tol:
                        shown, ut = _thr_test(A, M, wq, kq, jp[q], omega * ik, sign, L + tol,
                                              zlo, zhi, fmap, nl, pt)
                        if shown:
                            ubq = ut
                    if ubq > ub:
                        ub = ubq
                    # the exact edge at the face point improves the lower bound; with one
                    # candidate, f <= c on the box, so f(zf) <= vf: no better unless vf > L
                    if nj == 1 and not vf > L:
                        continue
                    ok, L = _edge_at(zf, side, ref, L, phi, gx, gy, omega, kind, ctype, cidx,
                                     eidx, along, slide, snormal, fingers, kappa, base0, bdim,
                                     bhw, nv, ns, nc, pc)
                    if not ok:
                        stats[0] += boxes
                        return (R_UNCERTIFIED if pc[6] == K.SPLIT else R_EMPTY), pc[6]
                if not good or ub < -1e299:
                    ub = 1e300
        if boxes == 1 and not reduce and ub > L + tol and fv.shape[0] > 0:
            # the first box neither prunes nor reduces: a better incumbent (measured against
            # 3 vertices x 7 points whenever the first box did not prune: the same sub-boxes on
            # S1, 85.0 against 83.6 per query on S2, for a fraction of the point evaluations;
            # docs/robust-cones.md section 6)
            L = line_search(side, ref, L, fv, 3, phi, gx, gy, omega, kind, ctype, cidx, eidx,
                            along, slide, snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc,
                            ndim)
        if ub <= L + tol:
            if ub > U:
                U = ub
            stats[2] += 1
            continue
        if can_rot and not reduce:
            # a face the first-order bound does not settle: bisect it in coordinates turned to
            # its gradient (docs/robust-cones.md section 2), else in its own axes
            rok, ru, rb, nh, lr = _face_rot(Ar, side, ref, L, tol, ROT_BUDGET, pk, pp, e_a, zlo,
                                            zhi, phi, gx, gy, omega, kind, ctype, cidx, eidx,
                                            along, slide, snormal, fingers, kappa, base0, bdim,
                                            bhw, nv, ns, nc, pt, stats, hlo, hhi)
            boxes += rb
            if lr > L:
                L = lr
            if rok == 1 and top + nh <= budget:
                if ru > U:
                    U = ru
                stats[2] += 1
                for ih in range(nh):  # the parts near the face's boundary, in its own axes
                    blo[top] = hlo[ih]
                    bhi[top] = hhi[ih]
                    pink[top] = pk
                    pinp[top] = pp
                    pine[top] = e_a
                    prot[top] = 1
                    top += 1
                continue
            pr = 1
        if reduce:
            # monotone reduction: f <= c (the one candidate) on the box and c is monotone in the
            # dimensions `mono`, so max f <= max c over the face where they sit at their worst
            # bound; go on with that face and c alone
            if top + 1 > budget:
                stats[0] += boxes
                stats[3] += 1
                return R_UNCERTIFIED, 0.0
            blo[top] = zlo
            bhi[top] = zhi
            for i in range(ndim):
                if mono[i]:
                    blo[top, i] = zf[i]
                    bhi[top, i] = zf[i]
            pink[top] = rk
            pinp[top] = rp
            pine[top] = e_a
            prot[top] = pr
            top += 1
            continue
        # subdivide
        if split_dim >= 0 and zhi[split_dim] - zlo[split_dim] < 1e-6:
            split_dim = -1
        if split_dim < 0:
            w = -1.0
            for i in range(ndim):
                if zhi[i] - zlo[i] > w:
                    w = zhi[i] - zlo[i]
                    split_dim = i
        if zhi[split_dim] - zlo[split_dim] < 1e-9 or top + 2 > budget:
            stats[0] += boxes
            stats[3] += 1
            return R_UNCERTIFIED, 0.0
        _bisect_into(blo, bhi, top, zlo, zhi, split_dim)
        pink[top] = pk
        pinp[top] = pp
        pink[top + 1] = pk
        pinp[top + 1] = pp
        pine[top] = e_a
        pine[top + 1] = e_a
        prot[top] = pr
        prot[top + 1] = pr
        top += 2
    stats[0] += boxes
    return R_OK, U


def sound_batch(phi, gx, gy, omega, kind, ctype, cidx, eidx, along, slide, snormal,
                grasp_off, com, mass, verts, surf_mu, corner_mu, tau, lo, hi, status,
                fingers, kappa, base0, bdim, bhw, nv, ns, nc, ndim, tol, budget, stats):
    """Vertex cones (paper eq. 13) and then each edge's certified worst case over the box.

    Returns (lo, hi, status, code): status a kernel code (OK, or why a vertex cone is empty),
    code one of R_OK, R_EMPTY (an interior point has an empty cone; status says why),
    R_UNCERTIFIED (out of budget or a two-piece cone in the box; returned as empty)."""
    vlo, vhi, st, split = K.robust_batch(phi, gx, gy, omega, kind, ctype, cidx, eidx, along,
                                         slide, snormal, grasp_off, com, mass, verts, surf_mu,
                                         corner_mu, tau, lo, hi, status)
    if st != K.OK:
        return math.nan, math.nan, st, R_OK
    if split:
        return math.nan, math.nan, K.SPLIT, R_UNCERTIFIED
    if ndim == 0:
        return vlo, vhi, K.OK, R_OK
    ref = 0.5 * (vlo + vhi)
    L0 = -1e300
    L1 = -1e300
    n = lo.shape[0]
    fv0 = np.empty(n)
    fv1 = np.empty(n)
    for i in range(n):
        lu = ref + K._wrap(lo[i] - ref)
        hu = lu + (hi[i] - lo[i])
        fv0[i] = lu
        fv1[i] = -hu
        L0 = max(L0, lu)
        L1 = max(L1, -hu)
    rootpc = np.zeros(8)
    rootM = np.zeros((NSLOT, ndim + 2, 2))
    rootC = np.zeros((13, ndim + 2, 2))
    rooti = np.zeros(10, dtype=np.int64)
    code, u0 = edge_bound(0, ref, L0, tol, budget, phi, gx, gy, omega, kind, ctype, cidx, eidx,
                          along, slide, snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc,
                          ndim, fv0, stats, rootpc, rootM, rootC, rooti)
    if code != R_OK:
        return math.nan, math.nan, int(u0) if code == R_EMPTY else K.OK, code
    code, u1 = edge_bound(1, ref, L1, tol, budget, phi, gx, gy, omega, kind, ctype, cidx, eidx,
                          along, slide, snormal, fingers, kappa, base0, bdim, bhw, nv, ns, nc,
                          ndim, fv1, stats, rootpc, rootM, rootC, rooti)
    if code != R_OK:
        return math.nan, math.nan, int(u1) if code == R_EMPTY else K.OK, code
    # never wider than the vertex intersection (which the bounds already imply, up to rounding)
    a = max(u0, ref + K._wrap(vlo - ref))
    b = min(-u1, ref + K._wrap(vlo - ref) + (vhi - vlo))
    return a, b, K.OK, R_OK


def _maybe_jit():
    from ._jit import install  # the C library, or numba (cached on disk), or plain Python
    from .native import SOUND_WRAPPERS

    install(globals(), (
        "_imul", "_tighten", "d_meet", "d_const", "d_add", "d_sub", "d_scale", "d_addc", "d_mul",
        "_isq", "d_sq", "d_recip", "d_div", "d_sqrt", "d_atan", "_bvar", "_contact", "_cross_m",
        "model", "_gravity_c", "_meet_row", "_den_sq", "_implicit_rows", "psi_W", "psi_point",
        "psi_vform", "_root_line", "_root_rows", "root_disc", "root_point", "root_angle",
        "root_from_line", "angle_dual", "_point_loads", "_point_arc", "point_candidate",
        "point_wm", "point_end_vec", "_anchor", "_thr_bound", "_sig_ab", "_qf_take", "_qf_range",
        "_quad_range", "_iscale", "_lin2", "_red_rows", "_thr_test", "_wm_tight", "point_cone", "_edge_at",
        "_cand_dir", "_free_dims", "_fold_pinned", "_bisect_into", "_face_rot", "_angle_rect",
        "_angle_any", "_angle_at", "_turn_rows", "cand_angle", "_centre_branch", "_topology",
        "line_search", "edge_bound", "sound_batch"), SOUND_WRAPPERS)


_maybe_jit()
