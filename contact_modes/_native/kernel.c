/* Closed-form motion-cone kernel: the C port of contact_modes/_kernel.py (MECHANICS sections
 * 3-5). Every function mirrors the Python function of the same name, operation for operation, so
 * that results are the same bits (built with -ffp-contract=off). See kernel.h. */

#include <math.h>
#include <string.h>

#include "kernel.h"

double k_wrap(double a)
{
    a = a + K_PI;
    a = a - K_TWO_PI * floor(a / K_TWO_PI);
    if (a <= 0.0)
        a += K_TWO_PI;
    return a - K_PI;
}

double k_mod2pi(double a)
{
    a = a - K_TWO_PI * floor(a / K_TWO_PI);
    if (a >= K_TWO_PI)
        a -= K_TWO_PI;
    return a;
}

int k_trig_roots(double a, double b, double c, double *r1, double *r2)
{
    double r = hypot(b, c);
    *r1 = 0.0;
    *r2 = 0.0;
    if (r <= 1e-300 || fabs(a) > r)
        return 0;
    double base = atan2(c, b);
    double x = -a / r;
    double delta = acos(PYMAX(-1.0, PYMIN(1.0, x)));
    *r1 = base + delta;
    *r2 = base - delta;
    return 2;
}

void k_contact_geometry(int64_t j, double phi, double gx, double gy, const k_mode *md,
                        const double *verts, int64_t nv, const double *surf_mu,
                        const double *corner_mu, double *out)
{
    double c = cos(phi);
    double s = sin(phi);
    double px, py, nx, ny, mu;
    if (md->ctype[j] == 0) {
        px = verts[2 * md->cidx[j]];
        py = verts[2 * md->cidx[j] + 1];
        nx = md->snormal[2 * j];
        ny = md->snormal[2 * j + 1];
        mu = surf_mu[md->eidx[j]];
    } else {
        int64_t k = md->cidx[j];
        int64_t k2 = (k + 1) % nv;
        double ax = verts[2 * k];
        double ay = verts[2 * k + 1];
        double bx = verts[2 * k2];
        double by = verts[2 * k2 + 1];
        double ln = hypot(bx - ax, by - ay);
        double ux = (bx - ax) / ln;
        double uy = (by - ay) / ln;
        px = ax + md->along[j] * ux;
        py = ay + md->along[j] * uy;
        /* inward normal of a CCW polygon's face, rotated to the world */
        nx = c * (-uy) - s * ux;
        ny = s * (-uy) + c * ux;
        mu = corner_mu[md->eidx[j]];
    }
    double dx = px - gx;
    double dy = py - gy;
    out[0] = c * dx - s * dy;
    out[1] = s * dx + c * dy;
    out[2] = nx;
    out[3] = ny;
    out[4] = mu;
}

int k_loads(double phi, double gx, double gy, const k_mode *md, const double *com, double mass,
            const double *verts, int64_t nv, const double *surf_mu, const double *corner_mu,
            double *L)
{
    double c = cos(phi);
    double s = sin(phi);
    double dx = com[0] - gx;
    double dy = com[1] - gy;
    double rcx = c * dx - s * dy;
    double wg = mass * K_G_ACC;
    double omega = md->omega;
    const double *slide = md->slide;
    int64_t kind = md->kind;
    L[0] = 0.0;
    L[1] = -wg;
    L[2] = -wg * rcx;
    if (kind == K_KIND_STICK || kind == K_KIND_SLIDE1) {
        double g[5];
        k_contact_geometry(0, phi, gx, gy, md, verts, nv, surf_mu, corner_mu, g);
        double rx = g[0], ry = g[1], nx = g[2], ny = g[3], mu = g[4];
        double tx = ny;
        double ty = -nx;
        double f1x, f1y, f2x, f2y;
        if (kind == K_KIND_STICK) {
            f1x = nx + mu * tx;
            f1y = ny + mu * ty;
            f2x = nx - mu * tx;
            f2y = ny - mu * ty;
        } else {
            f1x = nx - mu * slide[0] * tx;
            f1y = ny - mu * slide[0] * ty;
            f2x = 0.0;
            f2y = 0.0;
        }
        L[3] = f1x;
        L[4] = f1y;
        L[5] = rx * f1y - ry * f1x;
        L[6] = f2x;
        L[7] = f2y;
        L[8] = rx * f2y - ry * f2x;
        L[9] = omega * ry;
        L[10] = -omega * rx;
        L[11] = omega;
        return K_OK;
    }
    if (kind == K_KIND_SLIDE2) {
        double g1[5], g2[5];
        k_contact_geometry(0, phi, gx, gy, md, verts, nv, surf_mu, corner_mu, g1);
        k_contact_geometry(1, phi, gx, gy, md, verts, nv, surf_mu, corner_mu, g2);
        double r1x = g1[0], r1y = g1[1], n1x = g1[2], n1y = g1[3], mu1 = g1[4];
        double r2x = g2[0], r2y = g2[1], n2x = g2[2], n2y = g2[3], mu2 = g2[4];
        double t1x = n1y, t1y = -n1x, t2x = n2y, t2y = -n2x;
        double f1x = n1x - mu1 * slide[0] * t1x;
        double f1y = n1y - mu1 * slide[0] * t1y;
        double f2x = n2x - mu2 * slide[1] * t2x;
        double f2y = n2y - mu2 * slide[1] * t2y;
        L[3] = f1x;
        L[4] = f1y;
        L[5] = r1x * f1y - r1y * f1x;
        L[6] = f2x;
        L[7] = f2y;
        L[8] = r2x * f2y - r2y * f2x;
        /* EMS: normal velocity zero at both contacts, omega fixed (MECHANICS section 4) */
        double det = n1x * n2y - n1y * n2x;
        if (fabs(det) < 1e-12)
            return K_DEGENERATE;
        double rhs1 = -omega * (n1x * (-r1y) + n1y * r1x);
        double rhs2 = -omega * (n2x * (-r2y) + n2y * r2x);
        double vx = (rhs1 * n2y - n1y * rhs2) / det;
        double vy = (n1x * rhs2 - rhs1 * n2x) / det;
        double vt1 = t1x * (vx - omega * r1y) + t1y * (vy + omega * r1x);
        double vt2 = t2x * (vx - omega * r2y) + t2y * (vy + omega * r2x);
        if (vt1 * slide[0] <= 1e-12 || vt2 * slide[1] <= 1e-12)
            return K_CONTRADICTION;
        L[9] = vx;
        L[10] = vy;
        L[11] = omega;
        return K_OK;
    }
    return K_DEGENERATE;
}

int k_arc_setup(const double *G, const double *w1, const double *w2, const double *tau,
                double *arc)
{
    double d1 = 1.0 / tau[0];
    double d2 = 1.0 / tau[1];
    double d3 = 1.0 / tau[2];
    double q11 = d1 * w1[0] * w1[0] + d2 * w1[1] * w1[1] + d3 * w1[2] * w1[2];
    double q12 = d1 * w1[0] * w2[0] + d2 * w1[1] * w2[1] + d3 * w1[2] * w2[2];
    double q22 = d1 * w2[0] * w2[0] + d2 * w2[1] * w2[1] + d3 * w2[2] * w2[2];
    double b1 = d1 * w1[0] * G[0] + d2 * w1[1] * G[1] + d3 * w1[2] * G[2];
    double b2 = d1 * w2[0] * G[0] + d2 * w2[1] * G[1] + d3 * w2[2] * G[2];
    double cc = d1 * G[0] * G[0] + d2 * G[1] * G[1] + d3 * G[2] * G[2] - 1.0;
    if (cc >= 0.0)
        return K_CANNOT_HOLD;
    double detq = q11 * q22 - q12 * q12;
    if (detq <= 1e-12 * q11 * q22)
        return K_DEGENERATE;
    double tc1 = -(q22 * b1 - q12 * b2) / detq;
    double tc2 = -(q11 * b2 - q12 * b1) / detq;
    double k = (q22 * b1 * b1 - 2.0 * q12 * b1 * b2 + q11 * b2 * b2) / detq - cc;
    double sk = sqrt(k);
    double l11 = sqrt(q11);
    double l21 = q12 / l11;
    double m = q22 - l21 * l21;
    double l22 = sqrt(PYMAX(m, 1e-300));
    arc[0] = tc1;
    arc[1] = tc2;
    arc[2] = sk / l11;
    arc[3] = -sk * l21 / (l11 * l22);
    arc[4] = 0.0;
    arc[5] = sk / l22;
    double s0 = (-b1 + sqrt(b1 * b1 - q11 * cc)) / q11;
    double s1 = (-b2 + sqrt(b2 * b2 - q22 * cc)) / q22;
    /* theta of a t-space point: u = L^T (t - t_c) / sqrt(k) */
    double th0 = atan2(l22 * (0.0 - tc2), l11 * (s0 - tc1) + l21 * (0.0 - tc2));
    double th1 = atan2(l22 * (s1 - tc2), l11 * (0.0 - tc1) + l21 * (s1 - tc2));
    arc[6] = th0;
    arc[7] = k_mod2pi(th1 - th0);
    arc[8] = s0;
    arc[9] = s1;
    return K_OK;
}

void k_direction_ellipse(const double *G, const double *w1, const double *w2, const double *e,
                         const double *tau, const double *arc, double *dell)
{
    double tc1 = arc[0], tc2 = arc[1], p11 = arc[2], p12 = arc[3], p21 = arc[4], p22 = arc[5];
    double om = e[2];
    double kx = e[0] / (tau[2] * om);
    double ky = e[1] / (tau[2] * om);
    double it1 = 1.0 / tau[0];
    for (int i = 0; i < 3; i++) {
        double a1, a2, a0;
        if (i == 0) {
            a1 = tc1; a2 = tc2; a0 = 1.0;
        } else if (i == 1) {
            a1 = p11; a2 = p21; a0 = 0.0;
        } else {
            a1 = p12; a2 = p22; a0 = 0.0;
        }
        double wx = a0 * G[0] + a1 * w1[0] + a2 * w2[0];
        double wy = a0 * G[1] + a1 * w1[1] + a2 * w2[1];
        double wm = a0 * G[2] + a1 * w1[2] + a2 * w2[2];
        dell[2 * i] = -wx * it1 + wm * kx;
        dell[2 * i + 1] = -wy * it1 + wm * ky;
        dell[6 + i] = om * wm;
    }
}

/* pts.sort() of 4 values as numba does it: insertion sort (its quicksort below 16 values),
 * NaN last */
static void sort4(double *p)
{
    for (int i = 1; i < 4; i++) {
        double v = p[i];
        int j = i;
        while (j > 0 && (v < p[j - 1] || (isnan(p[j - 1]) && !isnan(v)))) {
            p[j] = p[j - 1];
            j--;
        }
        p[j] = v;
    }
}

void k_seg_range(const double *dell, double a, double b, double *res)
{
    double dcx = dell[0], dcy = dell[1], ux = dell[2], uy = dell[3], vx = dell[4], vy = dell[5];
    /* interior extremes: (d_c x V) cos - (d_c x U) sin + U x V = 0 */
    double cA = dcx * vy - dcy * vx;
    double cB = -(dcx * uy - dcy * ux);
    double cC = ux * vy - uy * vx;
    double r1, r2;
    int nr = k_trig_roots(cC, cA, cB, &r1, &r2);
    double pts[4] = {a, b, b, b};
    if (nr == 2) {
        for (int idx = 0; idx < 2; idx++) {
            double r = idx == 0 ? r1 : r2;
            double x = a + k_mod2pi(r - a);
            if (x < b)
                pts[2 + idx] = x;
        }
    }
    sort4(pts);
    double ca = cos(pts[0]);
    double sa = sin(pts[0]);
    double px = dcx + ux * ca + vx * sa;
    double py = dcy + uy * ca + vy * sa;
    double a0 = atan2(py, px);
    double cum = 0.0, lo = 0.0, hi = 0.0, tlo = pts[0], thi = pts[0];
    for (int i = 1; i < 4; i++) {
        if (pts[i] <= pts[i - 1])
            continue;
        double ci = cos(pts[i]);
        double si = sin(pts[i]);
        double qx = dcx + ux * ci + vx * si;
        double qy = dcy + uy * ci + vy * si;
        double dl = atan2(px * qy - py * qx, px * qx + py * qy);
        double m = 0.5 * (pts[i] + pts[i - 1]);
        double cm = cos(m);
        double sm = sin(m);
        double mx = dcx + ux * cm + vx * sm;
        double my = dcy + uy * cm + vy * sm;
        double tx = -ux * sm + vx * cm;
        double ty = -uy * sm + vy * cm;
        double sg = mx * ty - my * tx;
        if (sg > 0.0 && dl < 0.0)
            dl += K_TWO_PI;
        else if (sg < 0.0 && dl > 0.0)
            dl -= K_TWO_PI;
        cum += dl;
        if (cum < lo) {
            lo = cum;
            tlo = pts[i];
        }
        if (cum > hi) {
            hi = cum;
            thi = pts[i];
        }
        px = qx;
        py = qy;
    }
    res[0] = a0 + lo;
    res[1] = a0 + hi;
    res[2] = tlo;
    res[3] = thi;
}

int k_admissible_pieces(const double *arc, const double *dell, double *pieces)
{
    double th0 = arc[6];
    double ln = arc[7];
    double bps[4] = {0.0, ln, ln, ln};
    double r1, r2;
    int nr = k_trig_roots(dell[6], dell[7], dell[8], &r1, &r2);
    if (nr == 2) {
        for (int idx = 0; idx < 2; idx++) {
            double r = idx == 0 ? r1 : r2;
            double x = k_mod2pi(r - th0);
            if (0.0 < x && x < ln)
                bps[1 + idx] = x;
        }
    }
    sort4(bps);
    int n = 0;
    for (int i = 0; i < 3; i++) {
        double a = bps[i];
        double b = bps[i + 1];
        if (b - a <= 1e-12)
            continue;
        double m = th0 + 0.5 * (a + b);
        double g = dell[6] + dell[7] * cos(m) + dell[8] * sin(m);
        if (g > 0.0) {
            if (n > 0 && fabs(pieces[2 * (n - 1) + 1] - (th0 + a)) < 1e-12) {
                pieces[2 * (n - 1) + 1] = th0 + b; /* tangency root: merge */
            } else {
                pieces[2 * n] = th0 + a;
                pieces[2 * n + 1] = th0 + b;
                n += 1;
            }
        }
    }
    return n;
}

int k_cone_from_loads(const double *L, const double *tau, double *res)
{
    double arc[10], dell[12], pieces[4], r[4];
    int st = k_arc_setup(L, L + 3, L + 6, tau, arc);
    if (st != K_OK)
        return st;
    k_direction_ellipse(L, L + 3, L + 6, L + 9, tau, arc, dell);
    int n = k_admissible_pieces(arc, dell, pieces);
    if (n == 0)
        return K_EMPTY;
    k_seg_range(dell, pieces[0], pieces[1], r);
    double lo = r[0];
    double hi = r[1];
    int status = K_OK;
    if (n == 2) {
        k_seg_range(dell, pieces[2], pieces[3], r);
        double lo2 = r[0];
        double hi2 = r[1];
        /* try to join the two direction arcs on the circle */
        double shift = lo + k_mod2pi(lo2 - lo);
        double hi2s = hi2 + (shift - lo2);
        if (shift <= hi) {
            hi = PYMAX(hi, hi2s);
        } else if (hi2s - K_TWO_PI >= lo) {
            lo = PYMIN(lo, shift - K_TWO_PI);
            hi = PYMAX(hi, hi2s - K_TWO_PI);
        } else {
            status = K_SPLIT;
            if (hi2 - lo2 > hi - lo) {
                lo = lo2;
                hi = hi2;
            }
        }
    }
    res[0] = lo;
    res[1] = hi;
    return status;
}

int k_cone_slide1(const double *L, const double *tau, double tx, double ty, double sl, double *res)
{
    const double *G = L;
    const double *w1 = L + 3;
    const double *e = L + 9;
    double d1 = 1.0 / tau[0];
    double d2 = 1.0 / tau[1];
    double d3 = 1.0 / tau[2];
    double q11 = d1 * w1[0] * w1[0] + d2 * w1[1] * w1[1] + d3 * w1[2] * w1[2];
    double b1 = d1 * w1[0] * G[0] + d2 * w1[1] * G[1] + d3 * w1[2] * G[2];
    double cc = d1 * G[0] * G[0] + d2 * G[1] * G[1] + d3 * G[2] * G[2] - 1.0;
    if (cc >= 0.0)
        return K_CANNOT_HOLD;
    double s = (-b1 + sqrt(b1 * b1 - q11 * cc)) / q11;
    double wx = G[0] + s * w1[0];
    double wy = G[1] + s * w1[1];
    double wm = G[2] + s * w1[2];
    double om = e[2];
    if (om * wm <= 0.0)
        return K_EMPTY;
    double dx = -wx / tau[0] + wm * e[0] / (tau[2] * om);
    double dy = -wy / tau[0] + wm * e[1] / (tau[2] * om);
    double a1 = atan2(dy, dx);
    double a2 = atan2(sl * ty, sl * tx);
    double dl = k_wrap(a2 - a1);
    if (fabs(dl) >= K_PI - 1e-9 || fabs(dl) < 1e-12)
        return K_DEGENERATE;
    if (dl > 0.0) {
        res[0] = a1;
        res[1] = a1 + dl;
    } else {
        res[0] = a2;
        res[1] = a2 - dl;
    }
    return K_OK;
}

void k_cones_batch(double phi, double gx, double gy, const k_mode *md, const k_batch *b,
                   double *lo, double *hi, int64_t *status)
{
    double L[12], res[2] = {0.0, 0.0};
    int64_t nv = b->nv;
    for (int64_t i = 0; i < b->m; i++) {
        double px = gx + b->grasp_off[2 * i];
        double py = gy + b->grasp_off[2 * i + 1];
        const double *verts = b->verts + 2 * nv * i;
        const double *smu = b->surf_mu + b->ns_stride * i;
        const double *cmu = b->corner_mu + b->nc_stride * i;
        const double *tau = b->tau + 3 * i;
        int st = k_loads(phi, px, py, md, b->com + 2 * i, b->mass[i], verts, nv, smu, cmu, L);
        if (st == K_OK) {
            if (md->kind == K_KIND_SLIDE1) {
                double g[5];
                k_contact_geometry(0, phi, px, py, md, verts, nv, smu, cmu, g);
                st = k_cone_slide1(L, tau, g[3], -g[2], md->slide[0], res);
            } else {
                st = k_cone_from_loads(L, tau, res);
            }
        }
        status[i] = st;
        if (st == K_OK || st == K_SPLIT) {
            lo[i] = k_wrap(res[0]);
            hi[i] = lo[i] + (res[1] - res[0]);
        } else {
            lo[i] = NAN;
            hi[i] = NAN;
        }
    }
}

int k_intersect_batch(int64_t n, const double *lo, const double *hi, const int64_t *status,
                      double *a, double *b, int64_t *split)
{
    *split = 0;
    *a = NAN;
    *b = NAN;
    for (int64_t i = 0; i < n; i++) {
        if (status[i] != K_OK && status[i] != K_SPLIT) {
            *split = 0;
            return (int)status[i];
        }
        if (status[i] == K_SPLIT)
            *split = 1;
    }
    if (n == 1) {
        *a = lo[0];
        *b = hi[0];
        return K_OK;
    }
    double best = -1.0;
    int64_t best_j = -1;
    for (int64_t j = 0; j < n; j++) {
        double reach = 1e300;
        int ok = 1;
        for (int64_t i = 0; i < n; i++) {
            double off = k_mod2pi(lo[j] - lo[i]);
            double w = hi[i] - lo[i];
            if (off > w + 1e-15) {
                ok = 0;
                break;
            }
            reach = PYMIN(reach, w - off);
        }
        if (ok && reach > best) {
            best = reach;
            best_j = j;
        }
    }
    if (best_j < 0)
        return K_NO_COMMON;
    double start = k_wrap(lo[best_j]);
    *a = start;
    *b = start + PYMAX(best, 0.0);
    return K_OK;
}

int k_robust_batch(double phi, double gx, double gy, const k_mode *md, const k_batch *b,
                   double *lo, double *hi, int64_t *status, double *a, double *bb,
                   int64_t *split)
{
    k_cones_batch(phi, gx, gy, md, b, lo, hi, status);
    return k_intersect_batch(b->m, lo, hi, status, a, bb, split);
}
