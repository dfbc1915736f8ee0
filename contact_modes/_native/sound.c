/* Sound robust motion cones: the C port of contact_modes/sound.py (docs/robust-cones.md). Each
 * edge's worst case over the WHOLE uncertainty box, certified by branch and bound with interval
 * forward-mode derivatives of the closed forms.
 *
 * Every function mirrors the Python function of the same name, operation for operation and in
 * the same order, so that results are the same bits as the numba kernels (built with
 * -ffp-contract=off, no -ffast-math). See kernel.h for the contract (k_sound_batch). Nested
 * dual expressions of the Python source are written as a sequence of calls on temporaries; the
 * Python expression is quoted above each sequence.
 *
 * Notation (MECHANICS.md 3-5): box coordinates z in [-1, 1]^D; per point the cone is
 * [lo(z), hi(z)]. The lower edge's worst case is max_z lo(z), the upper edge's min_z hi(z); we
 * bound f(z) = lo(z) (side 0) and f(z) = -hi(z) (side 1) from above.
 *
 * Interval "duals" are arrays of shape (D + 2, 2): row 0 encloses the value over a sub-box, rows
 * 1..D enclose the partial derivatives with respect to the sub-box's local coordinates
 * u = (z - centre) / radius in [-1, 1], row D + 1 holds the exact value at the centre ([:, 0]
 * lower, [:, 1] upper bound). After each nonlinear operation the value enclosure is intersected
 * with the mean value form centre value + sum_i [-1, 1] max |d/du_i|. There is no directed
 * rounding (docs/robust-cones.md, assumption A1).
 *
 * Here a dual is a fixed-size struct (no allocation in the hot path) of NMAX rows of which the
 * first n = D + 2 are used; n is passed explicitly. The operations write their result through
 * the last argument: the elementwise ones (d_add, d_sub, d_scale, d_addc, d_meet) may write over
 * an operand, the others (restrict) may not.
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "kernel.h"

#if defined(__GNUC__)
#define SB_UNUSED __attribute__((unused))
#else
#define SB_UNUSED
#endif

/* GCC cannot see that n = D + 2 >= 3 and warns that rows of the duals "may be used
 * uninitialized"; they are all set. */
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#ifndef PYMIN
/* Python's min(a, b) / max(a, b) for two floats (numba's too): the first argument unless the
 * second is strictly smaller / larger, so ties and NaN behave as in the Python source */
#define PYMIN(a, b) ((b) < (a) ? (b) : (a))
#define PYMAX(a, b) ((b) > (a) ? (b) : (a))
#endif

/* caps of the scenario validator (rrt_inhand/formats/scenario.py) */
#define MAX_UNCERTAIN_DIMS 10   /* MAX_UNCERTAIN_DIMS */
#define MAX_VERTICES 64         /* MAX_VERTICES: polygon vertices */
#define MAX_SURFACES 32         /* MAX_SURFACES */
#define MAX_CORNERS 32          /* MAX_CORNERS */
#define NMAX (MAX_UNCERTAIN_DIMS + 2)                     /* rows of a dual */
#define NB_MAX (7 + 2 * MAX_VERTICES + MAX_SURFACES + MAX_CORNERS)  /* base parameters */
#define NBOX_MAX (1 << MAX_UNCERTAIN_DIMS)               /* box vertices */

/* candidate edge kinds (MECHANICS 5) */
#define C_END0 0     /* psi = 0 arc end (also W* of one sliding contact) */
#define C_END1 1     /* psi = pi/2 arc end */
#define C_ROOT 2     /* W_m = 0 point of the arc (direction -W_xy) */
#define C_TAN 3      /* interior extreme at a fixed psi (stationary along the arc) */
#define C_SLIDE 4    /* slide * t edge of one sliding contact */
#define C_NONE (-1)

/* results of the certified search */
#define R_OK 0
#define R_EMPTY 1        /* an evaluated box point has an empty (or split) cone: the robust cone is empty */
#define R_UNCERTIFIED 2  /* the search ran out of its box budget: returned empty, to stay sound */
/* a face's rotated search (sound.py) */
#define ROT_MIN_FREE 3   /* free dimensions of a face for it */
#define ROT_BUDGET 96    /* its sub-boxes before it gives up */
#define ROT_HAND 16      /* the axis boxes it may hand back */
#define ROT_EXT 0.25     /* the largest half-extent (z units) of a handed-back axis box */

/* slots of the model array */
#define S_G 0      /* 0..2 G */
#define S_W1 3     /* 3..5 w1 */
#define S_W2 6     /* 6..8 w2 */
#define S_E 9      /* 9..10 e_xy (e_om = omega) */
#define S_IF 11    /* 1 / F^2 (so 1/tau1 = S_IF, 1/tau3 = S_IF / kappa^2) */
#define S_VT 12    /* 12..13 slide-signed tangential EMS velocities (two sliding contacts) */
#define S_T 14     /* 14..15 slide * t (one sliding contact) */
#define NSLOT 16
/* Two derived slots, computed once per sub-box by model() where sound.py recomputes them in
 * every psi_W / _gravity_c call (the same operations on the same M, so the same values):
 * it3 = d_scale(M[S_IF], 1 / kappa^2) and c = _gravity_c(M). */
#define S_IT3 16
#define S_CC 17
#define S_KF 18    /* kf of psi_W: d_scale(d_recip(d_sqrt(M[S_IF])), sqrt(1 / ik)) */
#define NSLOT_ALL 19

#define SB_PI 3.141592653589793  /* math.pi */

typedef struct {
    double v[NMAX][2];
} dual;

/* ------------------------------------------------------------------------------------------
 * interval arithmetic (no directed rounding: see docs/robust-cones.md, "floating point")
 * ------------------------------------------------------------------------------------------ */

static inline void _imul(double alo, double ahi, double blo, double bhi, double *lo, double *hi)
{
    double p1 = alo * blo;
    double p2 = alo * bhi;
    double p3 = ahi * blo;
    double p4 = ahi * bhi;
    double m1 = PYMIN(p1, p2), m2 = PYMIN(p3, p4);
    double x1 = PYMAX(p1, p2), x2 = PYMAX(p3, p4);
    *lo = PYMIN(m1, m2);
    *hi = PYMAX(x1, x2);
}

/* Intersect the value enclosure with the mean value form c + sum_i g_i u_i, |u_i| <= 1. */
static inline void _tighten(dual *out, int n)
{
    double sm = 0.0;
    for (int i = 1; i < n - 1; i++) {
        double a0 = fabs(out->v[i][0]), a1 = fabs(out->v[i][1]);
        sm += PYMAX(a0, a1);
    }
    double c = out->v[n - 1][0];
    if (c - sm > out->v[0][0])
        out->v[0][0] = c - sm;
    if (c + sm < out->v[0][1])
        out->v[0][1] = c + sm;
}

static inline void d_const(double c, int n, dual *out)
{
    for (int i = 0; i < n; i++) {
        out->v[i][0] = 0.0;
        out->v[i][1] = 0.0;
    }
    out->v[0][0] = c;
    out->v[0][1] = c;
    out->v[n - 1][0] = c;
    out->v[n - 1][1] = c;
}

static inline void d_copy(const dual *a, int n, dual *out)
{
    memcpy(out->v, a->v, sizeof(double) * 2 * (size_t)n);
}

/* a + b */
static inline void d_add(const dual *a, const dual *b, int n, dual *out)
{
    for (int i = 0; i < n; i++) {
        out->v[i][0] = a->v[i][0] + b->v[i][0];
        out->v[i][1] = a->v[i][1] + b->v[i][1];
    }
}

static inline void d_sub(const dual *a, const dual *b, int n, dual *out)
{
    double c = a->v[n - 1][0] - b->v[n - 1][0];
    for (int i = 0; i < n - 1; i++) {
        double x0 = a->v[i][0] - b->v[i][1];
        double x1 = a->v[i][1] - b->v[i][0];
        out->v[i][0] = x0;
        out->v[i][1] = x1;
    }
    out->v[n - 1][0] = c;
    out->v[n - 1][1] = c;
}

static inline void d_scale(const dual *a, double k, int n, dual *out)
{
    double c = a->v[n - 1][0] * k;
    if (k >= 0.0) {
        for (int i = 0; i < n - 1; i++) {
            out->v[i][0] = a->v[i][0] * k;
            out->v[i][1] = a->v[i][1] * k;
        }
    } else {
        for (int i = 0; i < n - 1; i++) {
            double x0 = a->v[i][1] * k;
            double x1 = a->v[i][0] * k;
            out->v[i][0] = x0;
            out->v[i][1] = x1;
        }
    }
    out->v[n - 1][0] = c;
    out->v[n - 1][1] = c;
}

static inline void d_addc(const dual *a, double c, int n, dual *out)
{
    if (out != a)
        d_copy(a, n, out);
    out->v[0][0] += c;
    out->v[0][1] += c;
    out->v[n - 1][0] += c;
    out->v[n - 1][1] += c;
}

static void d_mul(const dual *restrict a, const dual *restrict b, int n, dual *restrict out)
{
    double lo, hi;
    _imul(a->v[0][0], a->v[0][1], b->v[0][0], b->v[0][1], &lo, &hi);
    out->v[0][0] = lo;
    out->v[0][1] = hi;
    for (int i = 1; i < n - 1; i++) {
        double l1, h1, l2, h2;
        _imul(a->v[0][0], a->v[0][1], b->v[i][0], b->v[i][1], &l1, &h1);
        _imul(a->v[i][0], a->v[i][1], b->v[0][0], b->v[0][1], &l2, &h2);
        out->v[i][0] = l1 + l2;
        out->v[i][1] = h1 + h2;
    }
    double c = a->v[n - 1][0] * b->v[n - 1][0];
    out->v[n - 1][0] = c;
    out->v[n - 1][1] = c;
    _tighten(out, n);
}

static inline void _isq(double lo, double hi, double *rlo, double *rhi)
{
    if (lo >= 0.0) {
        *rlo = lo * lo;
        *rhi = hi * hi;
        return;
    }
    if (hi <= 0.0) {
        *rlo = hi * hi;
        *rhi = lo * lo;
        return;
    }
    *rlo = 0.0;
    double l2 = lo * lo, h2 = hi * hi;
    *rhi = PYMAX(l2, h2);
}

static void d_sq(const dual *restrict a, int n, dual *restrict out)
{
    double lo, hi;
    _isq(a->v[0][0], a->v[0][1], &lo, &hi);
    out->v[0][0] = lo;
    out->v[0][1] = hi;
    for (int i = 1; i < n - 1; i++) {
        double l1, h1;
        _imul(a->v[0][0], a->v[0][1], a->v[i][0], a->v[i][1], &l1, &h1);
        out->v[i][0] = 2.0 * l1;
        out->v[i][1] = 2.0 * h1;
    }
    double c = a->v[n - 1][0] * a->v[n - 1][0];
    out->v[n - 1][0] = c;
    out->v[n - 1][1] = c;
    _tighten(out, n);
}

static void d_recip(const dual *restrict a, int n, int *flag, dual *restrict out)
{
    double lo = a->v[0][0];
    double hi = a->v[0][1];
    if (!(lo > 0.0 || hi < 0.0)) {
        *flag = 1;
        d_const(1.0, n, out);
        return;
    }
    out->v[0][0] = 1.0 / hi;
    out->v[0][1] = 1.0 / lo;
    double q2lo, q2hi;
    _isq(out->v[0][0], out->v[0][1], &q2lo, &q2hi);  /* 1 / v^2 */
    for (int i = 1; i < n - 1; i++) {
        double l1, h1;
        _imul(a->v[i][0], a->v[i][1], q2lo, q2hi, &l1, &h1);
        out->v[i][0] = -h1;
        out->v[i][1] = -l1;
    }
    double c = 1.0 / a->v[n - 1][0];
    out->v[n - 1][0] = c;
    out->v[n - 1][1] = c;
    _tighten(out, n);
}

static void d_div(const dual *restrict a, const dual *restrict b, int n, int *flag,
                  dual *restrict out)
{
    dual r;
    d_recip(b, n, flag, &r);
    d_mul(a, &r, n, out);
}

static void d_sqrt(const dual *restrict a, int n, int *flag, dual *restrict out)
{
    double lo = a->v[0][0];
    double hi = a->v[0][1];
    if (!(lo > 0.0)) {
        *flag = 1;
        d_const(1.0, n, out);
        return;
    }
    out->v[0][0] = sqrt(lo);
    out->v[0][1] = sqrt(hi);
    double klo = 0.5 / out->v[0][1];
    double khi = 0.5 / out->v[0][0];
    for (int i = 1; i < n - 1; i++) {
        double l1, h1;
        _imul(a->v[i][0], a->v[i][1], klo, khi, &l1, &h1);
        out->v[i][0] = l1;
        out->v[i][1] = h1;
    }
    double c = sqrt(a->v[n - 1][0]);
    out->v[n - 1][0] = c;
    out->v[n - 1][1] = c;
    _tighten(out, n);
}

static void d_atan(const dual *restrict a, int n, dual *restrict out)
{
    out->v[0][0] = atan(a->v[0][0]);
    out->v[0][1] = atan(a->v[0][1]);
    double s2lo, s2hi;
    _isq(a->v[0][0], a->v[0][1], &s2lo, &s2hi);
    double klo = 1.0 / (1.0 + s2hi);
    double khi = 1.0 / (1.0 + s2lo);
    for (int i = 1; i < n - 1; i++) {
        double l1, h1;
        _imul(a->v[i][0], a->v[i][1], klo, khi, &l1, &h1);
        out->v[i][0] = l1;
        out->v[i][1] = h1;
    }
    double c = atan(a->v[n - 1][0]);
    out->v[n - 1][0] = c;
    out->v[n - 1][1] = c;
    _tighten(out, n);
}

/* Intersection of two enclosures of the same function. */
static inline void d_meet(const dual *a, const dual *b, int n, dual *out)
{
    for (int i = 0; i < n; i++) {
        double x0 = PYMAX(a->v[i][0], b->v[i][0]);
        double x1 = PYMIN(a->v[i][1], b->v[i][1]);
        out->v[i][0] = x0;
        out->v[i][1] = x1;
    }
}

/* ------------------------------------------------------------------------------------------
 * the model (MECHANICS 3-4) in interval duals over a sub-box
 * ------------------------------------------------------------------------------------------ */

/* Base parameter k over the sub-box: nominal + half-width * z of its dimension. Derivatives are
 * with respect to the local coordinates u = (z - centre) / radius in [-1, 1]. With a rotation
 * (rot not NULL, row-major with stride MAX_UNCERTAIN_DIMS) the sub-box is the parallelepiped
 * z = rzc + rot u (sound.py _bvar). */
static void _bvar(int64_t k, const k_sound *sp, const double *zlo, const double *zhi, int n,
                  const double *rot, const double *rzc, dual *out)
{
    for (int i = 0; i < n; i++) {
        out->v[i][0] = 0.0;
        out->v[i][1] = 0.0;
    }
    const double *base0 = sp->base0, *bhw = sp->bhw;
    int64_t j = sp->bdim[k];
    if (j < 0) {
        out->v[0][0] = base0[k];
        out->v[0][1] = base0[k];
        out->v[n - 1][0] = base0[k];
        out->v[n - 1][1] = base0[k];
    } else if (rot != NULL) {
        double c = base0[k] + bhw[k] * rzc[j];
        double w = 0.0;
        for (int li = 0; li < n - 2; li++) {
            double g = bhw[k] * rot[j * MAX_UNCERTAIN_DIMS + li];
            out->v[li + 1][0] = g;
            out->v[li + 1][1] = g;
            w += fabs(g);
        }
        out->v[0][0] = c - w;
        out->v[0][1] = c + w;
        out->v[n - 1][0] = c;
        out->v[n - 1][1] = c;
    } else {
        out->v[0][0] = base0[k] + bhw[k] * zlo[j];
        out->v[0][1] = base0[k] + bhw[k] * zhi[j];
        double g = bhw[k] * 0.5 * (zhi[j] - zlo[j]);
        out->v[j + 1][0] = g;
        out->v[j + 1][1] = g;
        double c = base0[k] + bhw[k] * 0.5 * (zlo[j] + zhi[j]);
        out->v[n - 1][0] = c;
        out->v[n - 1][1] = c;
    }
}

/* Duals of the world lever arm r, inward normal n and mu of contact j (see
 * _kernel.contact_geometry). Base layout: 0 gx, 1 gy, 2 cx, 3 cy, 4 m, 5 mu_g, 6 N_g,
 * 7.. vertices (x, y), then surface mus, then corner mus. */
static void _contact(int64_t j, double c, double s, const dual *gxd, const dual *gyd,
                     const k_mode *md, const k_sound *sp, const double *zlo, const double *zhi,
                     int n, int *flag, const double *rot, const double *rzc, dual *rx, dual *ry,
                     dual *nx, dual *ny, dual *mu)
{
    int64_t nv = sp->nv, ns = sp->ns;
    dual px, py, t1, t2, t3;
    if (md->ctype[j] == 0) {
        int64_t k = md->cidx[j];
        _bvar(7 + 2 * k, sp, zlo, zhi, n, rot, rzc, &px);
        _bvar(8 + 2 * k, sp, zlo, zhi, n, rot, rzc, &py);
        d_const(md->snormal[2 * j], n, nx);
        d_const(md->snormal[2 * j + 1], n, ny);
        _bvar(7 + 2 * nv + md->eidx[j], sp, zlo, zhi, n, rot, rzc, mu);
    } else {
        int64_t k = md->cidx[j];
        int64_t k2 = (k + 1) % nv;
        dual ax, ay, bx, by, dx, dy, il, ux, uy;
        _bvar(7 + 2 * k, sp, zlo, zhi, n, rot, rzc, &ax);
        _bvar(8 + 2 * k, sp, zlo, zhi, n, rot, rzc, &ay);
        _bvar(7 + 2 * k2, sp, zlo, zhi, n, rot, rzc, &bx);
        _bvar(8 + 2 * k2, sp, zlo, zhi, n, rot, rzc, &by);
        d_sub(&bx, &ax, n, &dx);
        d_sub(&by, &ay, n, &dy);
        /* il = d_recip(d_sqrt(d_add(d_sq(dx), d_sq(dy)), flag), flag) */
        d_sq(&dx, n, &t1);
        d_sq(&dy, n, &t2);
        d_add(&t1, &t2, n, &t1);
        d_sqrt(&t1, n, flag, &t3);
        d_recip(&t3, n, flag, &il);
        d_mul(&dx, &il, n, &ux);
        d_mul(&dy, &il, n, &uy);
        /* px = d_add(ax, d_scale(ux, along[j])); py likewise */
        d_scale(&ux, md->along[j], n, &t1);
        d_add(&ax, &t1, n, &px);
        d_scale(&uy, md->along[j], n, &t1);
        d_add(&ay, &t1, n, &py);
        /* nx = d_sub(d_scale(uy, -c), d_scale(ux, s)) */
        d_scale(&uy, -c, n, &t1);
        d_scale(&ux, s, n, &t2);
        d_sub(&t1, &t2, n, nx);
        /* ny = d_sub(d_scale(ux, c), d_scale(uy, s)) */
        d_scale(&ux, c, n, &t1);
        d_scale(&uy, s, n, &t2);
        d_sub(&t1, &t2, n, ny);
        _bvar(7 + 2 * nv + ns + md->eidx[j], sp, zlo, zhi, n, rot, rzc, mu);
    }
    dual dxp, dyp;
    d_sub(&px, gxd, n, &dxp);
    d_sub(&py, gyd, n, &dyp);
    /* rx = d_sub(d_scale(dxp, c), d_scale(dyp, s)) */
    d_scale(&dxp, c, n, &t1);
    d_scale(&dyp, s, n, &t2);
    d_sub(&t1, &t2, n, rx);
    /* ry = d_add(d_scale(dxp, s), d_scale(dyp, c)) */
    d_scale(&dxp, s, n, &t1);
    d_scale(&dyp, c, n, &t2);
    d_add(&t1, &t2, n, ry);
}

static void _cross_m(const dual *rx, const dual *ry, const dual *fx, const dual *fy, int n,
                     dual *restrict out)
{
    dual t1, t2;
    d_mul(rx, fy, n, &t1);
    d_mul(ry, fx, n, &t2);
    d_sub(&t1, &t2, n, out);
}

/* c = G^T D G - 1 (must be < 0, MECHANICS 3). */
static void _gravity_c(const dual *M, double ik, int n, dual *restrict out)
{
    dual it3, t1, t2, t3;
    const dual *it1 = &M[S_IF];
    d_scale(it1, ik, n, &it3);
    /* d_addc(d_add(d_mul(d_sq(M[S_G + 1]), it1), d_mul(d_sq(M[S_G + 2]), it3)), -1.0) */
    d_sq(&M[S_G + 1], n, &t1);
    d_mul(&t1, it1, n, &t2);
    d_sq(&M[S_G + 2], n, &t1);
    d_mul(&t1, &it3, n, &t3);
    d_add(&t2, &t3, n, out);
    d_addc(out, -1.0, n, out);
}

/* All model quantities over the sub-box [zlo, zhi]: M (NSLOT_ALL duals of n = D + 2 rows: the
 * NSLOT of sound.py and the derived S_IT3, S_CC, S_KF). */
static void model(double phi, double gx, double gy, const k_mode *md, const k_sound *sp,
                  const double *zlo, const double *zhi, int *flag, int vt, const double *rot,
                  const double *rzc, dual *M)
{
    int n = (int)sp->ndim + 2;
    double omega = md->omega;
    int64_t kind = md->kind;
    const double *slide = md->slide;
    double fingers = sp->fingers;
    double ik = 1.0 / (sp->kappa * sp->kappa);
    /* M = np.zeros((NSLOT, n, 2)): the slots that are not set below */
    d_const(0.0, n, &M[S_G]);
    d_const(0.0, n, &M[S_T]);
    d_const(0.0, n, &M[S_T + 1]);
    double c = cos(phi);
    double s = sin(phi);
    dual gxd, gyd, cx, cy, ms, mug, fng, F, rcx, wg, t1, t2;
    _bvar(0, sp, zlo, zhi, n, rot, rzc, &t1);
    d_addc(&t1, gx, n, &gxd);
    _bvar(1, sp, zlo, zhi, n, rot, rzc, &t1);
    d_addc(&t1, gy, n, &gyd);
    _bvar(2, sp, zlo, zhi, n, rot, rzc, &cx);
    _bvar(3, sp, zlo, zhi, n, rot, rzc, &cy);
    _bvar(4, sp, zlo, zhi, n, rot, rzc, &ms);
    _bvar(5, sp, zlo, zhi, n, rot, rzc, &mug);
    _bvar(6, sp, zlo, zhi, n, rot, rzc, &fng);
    /* F = d_scale(d_mul(mug, fng), fingers) */
    d_mul(&mug, &fng, n, &t1);
    d_scale(&t1, fingers, n, &F);
    /* M[S_IF] = d_recip(d_sq(F), flag) */
    d_sq(&F, n, &t1);
    d_recip(&t1, n, flag, &M[S_IF]);
    /* rcx = d_sub(d_scale(d_sub(cx, gxd), c), d_scale(d_sub(cy, gyd), s)) */
    d_sub(&cx, &gxd, n, &t1);
    d_scale(&t1, c, n, &t1);
    d_sub(&cy, &gyd, n, &t2);
    d_scale(&t2, s, n, &t2);
    d_sub(&t1, &t2, n, &rcx);
    d_scale(&ms, K_G_ACC, n, &wg);
    d_scale(&wg, -1.0, n, &M[S_G + 1]);
    /* M[S_G + 2] = d_scale(d_mul(wg, rcx), -1.0) */
    d_mul(&wg, &rcx, n, &t1);
    d_scale(&t1, -1.0, n, &M[S_G + 2]);
    if (kind == K_KIND_STICK || kind == K_KIND_SLIDE1) {
        dual rx, ry, nx, ny, mu, ty;
        _contact(0, c, s, &gxd, &gyd, md, sp, zlo, zhi, n, flag, rot, rzc, &rx, &ry, &nx, &ny,
                 &mu);
        const dual *tx = &ny;
        d_scale(&nx, -1.0, n, &ty);
        dual *f1x = &M[S_W1], *f1y = &M[S_W1 + 1], *f2x = &M[S_W2], *f2y = &M[S_W2 + 1];
        if (kind == K_KIND_STICK) {
            /* f1x = d_add(nx, d_mul(mu, tx)); f1y = d_add(ny, d_mul(mu, ty)) */
            d_mul(&mu, tx, n, &t1);
            d_add(&nx, &t1, n, f1x);
            d_mul(&mu, &ty, n, &t1);
            d_add(&ny, &t1, n, f1y);
            /* f2x = d_sub(nx, d_mul(mu, tx)); f2y = d_sub(ny, d_mul(mu, ty)) */
            d_mul(&mu, tx, n, &t1);
            d_sub(&nx, &t1, n, f2x);
            d_mul(&mu, &ty, n, &t1);
            d_sub(&ny, &t1, n, f2y);
        } else {
            /* f1x = d_sub(nx, d_scale(d_mul(mu, tx), slide[0])); f1y likewise */
            d_mul(&mu, tx, n, &t1);
            d_scale(&t1, slide[0], n, &t1);
            d_sub(&nx, &t1, n, f1x);
            d_mul(&mu, &ty, n, &t1);
            d_scale(&t1, slide[0], n, &t1);
            d_sub(&ny, &t1, n, f1y);
            d_const(0.0, n, f2x);
            d_const(0.0, n, f2y);
            d_scale(tx, slide[0], n, &M[S_T]);
            d_scale(&ty, slide[0], n, &M[S_T + 1]);
        }
        /* M[S_W1 .. S_W1 + 2] = f1x, f1y, _cross_m(rx, ry, f1x, f1y); M[S_W2 ..] likewise */
        _cross_m(&rx, &ry, f1x, f1y, n, &M[S_W1 + 2]);
        _cross_m(&rx, &ry, f2x, f2y, n, &M[S_W2 + 2]);
        d_scale(&ry, omega, n, &M[S_E]);
        d_scale(&rx, -omega, n, &M[S_E + 1]);
        d_const(1.0, n, &M[S_VT]);
        d_const(1.0, n, &M[S_VT + 1]);
    } else {
        dual r1x, r1y, n1x, n1y, mu1, r2x, r2y, n2x, n2y, mu2, t1y, t2y;
        _contact(0, c, s, &gxd, &gyd, md, sp, zlo, zhi, n, flag, rot, rzc, &r1x, &r1y, &n1x,
                 &n1y, &mu1);
        _contact(1, c, s, &gxd, &gyd, md, sp, zlo, zhi, n, flag, rot, rzc, &r2x, &r2y, &n2x,
                 &n2y, &mu2);
        const dual *t1x = &n1y;
        d_scale(&n1x, -1.0, n, &t1y);
        const dual *t2x = &n2y;
        d_scale(&n2x, -1.0, n, &t2y);
        dual *f1x = &M[S_W1], *f1y = &M[S_W1 + 1], *f2x = &M[S_W2], *f2y = &M[S_W2 + 1];
        /* f1x = d_sub(n1x, d_scale(d_mul(mu1, t1x), slide[0])) and the three others */
        d_mul(&mu1, t1x, n, &t1);
        d_scale(&t1, slide[0], n, &t1);
        d_sub(&n1x, &t1, n, f1x);
        d_mul(&mu1, &t1y, n, &t1);
        d_scale(&t1, slide[0], n, &t1);
        d_sub(&n1y, &t1, n, f1y);
        d_mul(&mu2, t2x, n, &t1);
        d_scale(&t1, slide[1], n, &t1);
        d_sub(&n2x, &t1, n, f2x);
        d_mul(&mu2, &t2y, n, &t1);
        d_scale(&t1, slide[1], n, &t1);
        d_sub(&n2y, &t1, n, f2y);
        _cross_m(&r1x, &r1y, f1x, f1y, n, &M[S_W1 + 2]);
        _cross_m(&r2x, &r2y, f2x, f2y, n, &M[S_W2 + 2]);
        dual det, idet, rhs1, rhs2, v1, v2, t3;
        /* det = d_sub(d_mul(n1x, n2y), d_mul(n1y, n2x)) */
        d_mul(&n1x, &n2y, n, &t1);
        d_mul(&n1y, &n2x, n, &t2);
        d_sub(&t1, &t2, n, &det);
        d_recip(&det, n, flag, &idet);
        /* rhs_k = -omega (n_k . perp(r_k)) = -omega (-n_x r_y + n_y r_x) */
        /* rhs1 = d_scale(d_sub(d_mul(n1y, r1x), d_mul(n1x, r1y)), -omega) */
        d_mul(&n1y, &r1x, n, &t1);
        d_mul(&n1x, &r1y, n, &t2);
        d_sub(&t1, &t2, n, &t1);
        d_scale(&t1, -omega, n, &rhs1);
        d_mul(&n2y, &r2x, n, &t1);
        d_mul(&n2x, &r2y, n, &t2);
        d_sub(&t1, &t2, n, &t1);
        d_scale(&t1, -omega, n, &rhs2);
        dual *vx = &M[S_E], *vy = &M[S_E + 1];
        /* vx = d_mul(d_sub(d_mul(rhs1, n2y), d_mul(n1y, rhs2)), idet) */
        d_mul(&rhs1, &n2y, n, &t1);
        d_mul(&n1y, &rhs2, n, &t2);
        d_sub(&t1, &t2, n, &t3);
        d_mul(&t3, &idet, n, vx);
        /* vy = d_mul(d_sub(d_mul(n1x, rhs2), d_mul(rhs1, n2x)), idet) */
        d_mul(&n1x, &rhs2, n, &t1);
        d_mul(&rhs1, &n2x, n, &t2);
        d_sub(&t1, &t2, n, &t3);
        d_mul(&t3, &idet, n, vy);
        /* tangential velocities of the contact points, times the declared slide sign: only
         * the topology certificate reads them (vt 0: a face with an end candidate; sound.py
         * returns M there, with these slots zero) */
        if (!vt) {
            d_const(0.0, n, &M[S_VT]);
            d_const(0.0, n, &M[S_VT + 1]);
        } else {
            /* v1 = d_add(d_mul(t1x, d_sub(vx, d_scale(r1y, omega))),
             *            d_mul(t1y, d_add(vy, d_scale(r1x, omega)))) */
            d_scale(&r1y, omega, n, &t1);
            d_sub(vx, &t1, n, &t1);
            d_mul(t1x, &t1, n, &t2);
            d_scale(&r1x, omega, n, &t1);
            d_add(vy, &t1, n, &t1);
            d_mul(&t1y, &t1, n, &t3);
            d_add(&t2, &t3, n, &v1);
            d_scale(&r2y, omega, n, &t1);
            d_sub(vx, &t1, n, &t1);
            d_mul(t2x, &t1, n, &t2);
            d_scale(&r2x, omega, n, &t1);
            d_add(vy, &t1, n, &t1);
            d_mul(&t2y, &t1, n, &t3);
            d_add(&t2, &t3, n, &v2);
            d_scale(&v1, slide[0], n, &M[S_VT]);
            d_scale(&v2, slide[1], n, &M[S_VT + 1]);
        }
    }
    /* the derived slots (see S_IT3) */
    d_scale(&M[S_IF], ik, n, &M[S_IT3]);
    _gravity_c(M, ik, n, &M[S_CC]);
    {
        /* psi_W sets its flag here exactly when !(M[S_IF] lower > 0) (d_sqrt; d_recip of a
         * positive square root never flags), and then discards the values */
        int fk = 0;
        dual t1, t2;
        d_sqrt(&M[S_IF], n, &fk, &t1);
        d_recip(&t1, n, &fk, &t2);
        d_scale(&t2, sqrt(1.0 / ik), n, &M[S_KF]);
    }
}

/* Intersect row i of dual d with [lo, hi] (sound.py _meet_row). */
static inline void _meet_row(dual *d, int i, double lo, double hi)
{
    if (lo > d->v[i][0])
        d->v[i][0] = lo;
    if (hi < d->v[i][1])
        d->v[i][1] = hi;
    if (d->v[i][0] > d->v[i][1]) { /* rounding only */
        double m = 0.5 * (d->v[i][0] + d->v[i][1]);
        d->v[i][0] = m;
        d->v[i][1] = m;
    }
}

/* _meet_row with [lo, hi] of the angle, for sign * angle (sign = +-1) */
static inline void _meet_row_signed(dual *d, int i, double lo, double hi, double sign)
{
    if (sign < 0.0)
        _meet_row(d, i, -hi, -lo);
    else
        _meet_row(d, i, lo, hi);
}

/* Enclosure [*lo, *hi] of (W^T D u / IF)^2 at the arc point (the exit root), from the
 * discriminant with its 1 / kappa^4 terms cancelled (sound.py _den_sq). */
static void _den_sq(const dual *M, const dual *ux, const dual *uy, const dual *um, double ik,
                    double *lo, double *hi)
{
    double flo = 1.0 / M[S_IF].v[0][1];  /* F^2 (IF > 0) */
    double fhi = 1.0 / M[S_IF].v[0][0];
    double x2lo, x2hi, y2lo, y2hi, m2lo, m2hi, plo, phi_;
    _isq(ux->v[0][0], ux->v[0][1], &x2lo, &x2hi);
    _isq(uy->v[0][0], uy->v[0][1], &y2lo, &y2hi);
    _isq(um->v[0][0], um->v[0][1], &m2lo, &m2hi);
    _imul((x2lo + y2lo) + ik * m2lo, (x2hi + y2hi) + ik * m2hi, flo, fhi, &plo, &phi_);
    const double *gy = M[S_G + 1].v[0];
    const double *gm = M[S_G + 2].v[0];
    double clo, chi, c2lo, c2hi, alo, ahi, a2lo, a2hi, blo, bhi, e2lo, e2hi;
    _imul(ux->v[0][0], ux->v[0][1], gy[0], gy[1], &clo, &chi);  /* cross(u_xy, G_xy) */
    _isq(clo, chi, &c2lo, &c2hi);
    _imul(gm[0], gm[1], ux->v[0][0], ux->v[0][1], &alo, &ahi);  /* -(u_m G_x - G_m u_x) */
    _isq(alo, ahi, &a2lo, &a2hi);
    _imul(um->v[0][0], um->v[0][1], gy[0], gy[1], &alo, &ahi);
    _imul(gm[0], gm[1], uy->v[0][0], uy->v[0][1], &blo, &bhi);
    _isq(alo - bhi, ahi - blo, &e2lo, &e2hi);  /* (u_m G_y - G_m u_y)^2 */
    double nlo = c2lo + ik * (a2lo + e2lo);
    double nhi = c2hi + ik * (a2hi + e2hi);
    *lo = plo - nhi;
    *hi = phi_ - nlo;
}

/* Derivative rows of the arc point from the implicit function theorem, met in place
 * (sound.py _implicit_rows). */
static void _implicit_rows(const dual *M, const dual *ux, const dual *uy, const dual *um,
                           const dual *sv, dual *wx, dual *wy, dual *wm, double ik, int n)
{
    if (!(M[S_IF].v[0][0] > 0.0))
        return;
    double alo, ahi, blo, bhi, clo, chi, slo, shi;
    _imul(wx->v[0][0], wx->v[0][1], ux->v[0][0], ux->v[0][1], &alo, &ahi);
    _imul(wy->v[0][0], wy->v[0][1], uy->v[0][0], uy->v[0][1], &blo, &bhi);
    double wulo = alo + blo;
    double wuhi = ahi + bhi;
    double kwlo = ik * wm->v[0][0];
    double kwhi = ik * wm->v[0][1];
    _imul(kwlo, kwhi, um->v[0][0], um->v[0][1], &clo, &chi);
    double dlo = wulo + clo;
    double dhi = wuhi + chi;
    /* at the exit root W^T D u = sqrt(b^2 - q c) > 0 (sound.py) */
    double qlo, qhi;
    _den_sq(M, ux, uy, um, ik, &qlo, &qhi);
    if (qlo > 0.0) {
        dlo = PYMAX(dlo, sqrt(qlo));
        dhi = PYMIN(dhi, sqrt(qhi));
        if (dlo > dhi) { /* rounding only */
            dlo = 0.5 * (dlo + dhi);
            dhi = dlo;
        }
    }
    if (!(dlo > 0.0 || dhi < 0.0))
        return;
    double idlo = PYMIN(1.0 / dlo, 1.0 / dhi);
    double idhi = PYMAX(1.0 / dlo, 1.0 / dhi);
    double f2lo, f2hi;
    _isq(M[S_IF].v[0][0], M[S_IF].v[0][1], &f2lo, &f2hi);
    double hlo = 0.5 / f2hi;
    double hhi = 0.5 / f2lo;
    /* the value rows (row 0) are read only, the rows i >= 1 met, so in place is the copy */
    for (int i = 1; i < n - 1; i++) {
        _imul(sv->v[0][0], sv->v[0][1], ux->v[i][0], ux->v[i][1], &alo, &ahi);
        double qxlo = M[S_G].v[i][0] + alo;
        double qxhi = M[S_G].v[i][1] + ahi;
        _imul(sv->v[0][0], sv->v[0][1], uy->v[i][0], uy->v[i][1], &alo, &ahi);
        double qylo = M[S_G + 1].v[i][0] + alo;
        double qyhi = M[S_G + 1].v[i][1] + ahi;
        _imul(sv->v[0][0], sv->v[0][1], um->v[i][0], um->v[i][1], &alo, &ahi);
        double qmlo = M[S_G + 2].v[i][0] + alo;
        double qmhi = M[S_G + 2].v[i][1] + ahi;
        _imul(wx->v[0][0], wx->v[0][1], qxlo, qxhi, &alo, &ahi);
        _imul(wy->v[0][0], wy->v[0][1], qylo, qyhi, &blo, &bhi);
        _imul(M[S_IF].v[i][0], M[S_IF].v[i][1], hlo, hhi, &clo, &chi);
        double plo = (alo + blo) + clo;
        double phi_ = (ahi + bhi) + chi;
        _imul(kwlo, kwhi, qmlo, qmhi, &alo, &ahi);
        _imul(plo + alo, phi_ + ahi, idlo, idhi, &slo, &shi);
        double tmp = slo;
        slo = -shi;
        shi = -tmp;
        _imul(slo, shi, ux->v[0][0], ux->v[0][1], &alo, &ahi);
        _meet_row(wx, i, qxlo + alo, qxhi + ahi);
        _imul(slo, shi, uy->v[0][0], uy->v[0][1], &alo, &ahi);
        _meet_row(wy, i, qylo + alo, qyhi + ahi);
        _imul(slo, shi, um->v[0][0], um->v[0][1], &alo, &ahi);
        _meet_row(wm, i, qmlo + alo, qmhi + ahi);
        _imul(qmlo, qmhi, wulo, wuhi, &alo, &ahi);
        _imul(um->v[0][0], um->v[0][1], plo, phi_, &blo, &bhi);
        _imul(alo - bhi, ahi - blo, idlo, idhi, &clo, &chi);
        _meet_row(wm, i, clo, chi);
    }
    _tighten(wx, n);
    _tighten(wy, n);
    _tighten(wm, n);
}

/* Arc point at fixed psi (t = s (cos psi, sin psi), MECHANICS 3): W_x, W_y, W_m. */
static void psi_W(const dual *M, double cp, double sp, double ik, int n, int *flag,
                  dual *restrict wx, dual *restrict wy, dual *restrict wm)
{
    const dual *it1 = &M[S_IF];
    const dual *it3 = &M[S_IT3];  /* d_scale(it1, ik) */
    dual uxb, uyb, umb, q, b, disc, sv, t1, t2, t3;
    const dual *pux, *puy, *pum;
    if (cp == 1.0 && sp == 0.0) {  /* the arc ends: u is a ray's wrench (sound.py) */
        pux = &M[S_W1];
        puy = &M[S_W1 + 1];
        pum = &M[S_W1 + 2];
    } else if (cp == 0.0 && sp == 1.0) {
        pux = &M[S_W2];
        puy = &M[S_W2 + 1];
        pum = &M[S_W2 + 2];
    } else {
        /* ux = d_add(d_scale(M[S_W1], cp), d_scale(M[S_W2], sp)); uy, um likewise */
        d_scale(&M[S_W1], cp, n, &t1);
        d_scale(&M[S_W2], sp, n, &t2);
        d_add(&t1, &t2, n, &uxb);
        d_scale(&M[S_W1 + 1], cp, n, &t1);
        d_scale(&M[S_W2 + 1], sp, n, &t2);
        d_add(&t1, &t2, n, &uyb);
        d_scale(&M[S_W1 + 2], cp, n, &t1);
        d_scale(&M[S_W2 + 2], sp, n, &t2);
        d_add(&t1, &t2, n, &umb);
        pux = &uxb;
        puy = &uyb;
        pum = &umb;
    }
    const dual *ux = pux, *uy = puy, *um = pum;
    /* q = d_add(d_mul(d_add(d_sq(ux), d_sq(uy)), it1), d_mul(d_sq(um), it3)) */
    d_sq(ux, n, &t1);
    d_sq(uy, n, &t2);
    d_add(&t1, &t2, n, &t1);
    d_mul(&t1, it1, n, &t3);
    d_sq(um, n, &t1);
    d_mul(&t1, it3, n, &t2);
    d_add(&t3, &t2, n, &q);
    /* b = d_add(d_mul(d_mul(uy, M[S_G + 1]), it1), d_mul(d_mul(um, M[S_G + 2]), it3)) */
    d_mul(uy, &M[S_G + 1], n, &t1);
    d_mul(&t1, it1, n, &t2);
    d_mul(um, &M[S_G + 2], n, &t1);
    d_mul(&t1, it3, n, &t3);
    d_add(&t2, &t3, n, &b);
    const dual *cc = &M[S_CC];  /* _gravity_c(M, ik, flag) */
    (void)ik;
    if (!(cc->v[0][1] < 0.0))
        *flag = 1;
    /* disc = d_sub(d_sq(b), d_mul(q, cc)) */
    d_sq(&b, n, &t1);
    d_mul(&q, cc, n, &t2);
    d_sub(&t1, &t2, n, &disc);
    /* sv = d_div(d_scale(cc, -1.0), d_add(b, d_sqrt(disc, flag)), flag) */
    d_scale(cc, -1.0, n, &t1);
    d_sqrt(&disc, n, flag, &t2);
    d_add(&b, &t2, n, &t2);
    d_div(&t1, &t2, n, flag, &sv);
    d_mul(&sv, ux, n, wx);
    /* wy = d_add(M[S_G + 1], d_mul(sv, uy)); wm = d_add(M[S_G + 2], d_mul(sv, um)) */
    d_mul(&sv, uy, n, &t1);
    d_add(&M[S_G + 1], &t1, n, wy);
    d_mul(&sv, um, n, &t1);
    d_add(&M[S_G + 2], &t1, n, wm);
    if (*flag != 0 || !(um->v[0][0] > 0.0 || um->v[0][1] < 0.0))
        return;
    /* Conditioning: the limit surface is flat in the moment (tau3 << tau1), so W_m is nearly
     * pinned, W_m = +-kappa F sqrt(1 - |W_xy|^2 / F^2), while G_m and s u_m cancel. One round of
     * the equivalent forms, each a valid enclosure of the same function, met (intersected). */
    dual ratio, r, s2;
    /* kf = d_scale(d_recip(d_sqrt(it1, flag), flag), math.sqrt(1.0 / ik)), once per model */
    if (!(it1->v[0][0] > 0.0))
        *flag = 1;
    const dual *kfp = &M[S_KF];
    int f2 = 0;
    /* ratio = d_addc(d_scale(d_mul(d_add(d_sq(wx), d_sq(wy)), it1), -1.0), 1.0) */
    d_sq(wx, n, &t1);
    d_sq(wy, n, &t2);
    d_add(&t1, &t2, n, &t1);
    d_mul(&t1, it1, n, &t2);
    d_scale(&t2, -1.0, n, &t2);
    d_addc(&t2, 1.0, n, &ratio);
    if (wm->v[0][0] > 0.0 || wm->v[0][1] < 0.0) {
        /* r = d_mul(kf, d_sqrt(ratio, f2)) */
        d_sqrt(&ratio, n, &f2, &t1);
        d_mul(kfp, &t1, n, &r);
        if (f2 == 0) {
            /* wm = d_meet(wm, r if wm[0, 0] > 0.0 else d_scale(r, -1.0)) */
            if (wm->v[0][0] > 0.0) {
                d_meet(wm, &r, n, wm);
            } else {
                d_scale(&r, -1.0, n, &t1);
                d_meet(wm, &t1, n, wm);
            }
        }
    }
    /* s2 = d_div(d_sub(wm, M[S_G + 2]), um, f2) */
    d_sub(wm, &M[S_G + 2], n, &t1);
    d_div(&t1, um, n, &f2, &s2);
    if (f2 == 0) {
        d_meet(&sv, &s2, n, &sv);
        /* wx = d_meet(wx, d_mul(sv, ux)) */
        d_mul(&sv, ux, n, &t1);
        d_meet(wx, &t1, n, wx);
        /* wy = d_meet(wy, d_add(M[S_G + 1], d_mul(sv, uy))) */
        d_mul(&sv, uy, n, &t1);
        d_add(&M[S_G + 1], &t1, n, &t1);
        d_meet(wy, &t1, n, wy);
        /* wm = d_meet(wm, d_add(M[S_G + 2], d_mul(sv, um))) */
        d_mul(&sv, um, n, &t1);
        d_add(&M[S_G + 2], &t1, n, &t1);
        d_meet(wm, &t1, n, wm);
    }
    _implicit_rows(M, ux, uy, um, &sv, wx, wy, wm, ik, n);
}

/* Arc point at fixed psi: d' = tau1 d (x, y) and the admissibility g = omega W_m
 * (MECHANICS 5). ik = 1 / kappa^2. */
static void psi_point(const dual *M, double cp, double sp, double omega, double ik, int n,
                      int *flag, dual *restrict dx, dual *restrict dy, dual *restrict g)
{
    dual wx, wy, wm, k, t1;
    psi_W(M, cp, sp, ik, n, flag, &wx, &wy, &wm);
    d_scale(&wm, omega * ik, n, &k);
    /* dx = d_sub(d_mul(k, M[S_E]), wx); dy = d_sub(d_mul(k, M[S_E + 1]), wy) */
    d_mul(&k, &M[S_E], n, &t1);
    d_sub(&t1, &wx, n, dx);
    d_mul(&k, &M[S_E + 1], n, &t1);
    d_sub(&t1, &wy, n, dy);
    d_scale(&wm, omega, n, g);
}

/* The same direction as d' for admissible points, as v = e - kappa^2 omega W_xy / W_m: no
 * cancellation between the large rotation part and the slide part. (Unused, as in sound.py.) */
SB_UNUSED
static void psi_vform(const dual *M, double cp, double sp, double omega, double ik, int n,
                      int *flag, dual *restrict vx, dual *restrict vy, dual *restrict g)
{
    dual wx, wy, wm, iw, t1;
    psi_W(M, cp, sp, ik, n, flag, &wx, &wy, &wm);
    /* iw = d_scale(d_recip(wm, flag), omega / ik) */
    d_recip(&wm, n, flag, &t1);
    d_scale(&t1, omega / ik, n, &iw);
    d_mul(&wx, &iw, n, &t1);
    d_sub(&M[S_E], &t1, n, vx);
    d_mul(&wy, &iw, n, &t1);
    d_sub(&M[S_E + 1], &t1, n, vy);
    d_scale(&wm, omega, n, g);
}

/* The line W_m = 0 of the load plane, in the xy plane: unit direction u (of w2m f1 - w1m f2),
 * signed distance delta = cross(u, P) of its points P from the origin, and cross(f1, f2).
 * Written without dividing by a moment (MECHANICS 5, edge kind b). */
static void _root_line(const dual *M, int n, int *flag, dual *restrict ex, dual *restrict ey,
                       dual *restrict delta, dual *restrict c12)
{
    const dual *w1m = &M[S_W1 + 2];
    const dual *w2m = &M[S_W2 + 2];
    const dual *f1x = &M[S_W1];
    const dual *f1y = &M[S_W1 + 1];
    const dual *f2x = &M[S_W2];
    const dual *f2y = &M[S_W2 + 1];
    dual ux, uy, iu, num, t1, t2;
    /* ux = d_sub(d_mul(w2m, f1x), d_mul(w1m, f2x)); uy likewise */
    d_mul(w2m, f1x, n, &t1);
    d_mul(w1m, f2x, n, &t2);
    d_sub(&t1, &t2, n, &ux);
    d_mul(w2m, f1y, n, &t1);
    d_mul(w1m, f2y, n, &t2);
    d_sub(&t1, &t2, n, &uy);
    /* iu = d_recip(d_sqrt(d_add(d_sq(ux), d_sq(uy)), flag), flag) */
    d_sq(&ux, n, &t1);
    d_sq(&uy, n, &t2);
    d_add(&t1, &t2, n, &t1);
    d_sqrt(&t1, n, flag, &t2);
    d_recip(&t2, n, flag, &iu);
    d_mul(&ux, &iu, n, ex);
    d_mul(&uy, &iu, n, ey);
    /* c12 = d_sub(d_mul(f1x, f2y), d_mul(f1y, f2x)) */
    d_mul(f1x, f2y, n, &t1);
    d_mul(f1y, f2x, n, &t2);
    d_sub(&t1, &t2, n, c12);
    /* cross(u, G_xy) - G_m cross(f1, f2), G_x = 0 */
    /* num = d_sub(d_mul(ux, M[S_G + 1]), d_mul(M[S_G + 2], c12)) */
    d_mul(&ux, &M[S_G + 1], n, &t1);
    d_mul(&M[S_G + 2], c12, n, &t2);
    d_sub(&t1, &t2, n, &num);
    d_mul(&num, &iu, n, delta);
}

/* Meet the rows of the root candidate's A (in place) with their analytic form (sound.py
 * _root_rows). */
static void _root_rows(const dual *M, const dual *delta, double br, double sign, int n, dual *A)
{
    if (!(M[S_IF].v[0][0] > 0.0))
        return;
    dual ux, uy, c12, num, t1, t2;
    d_mul(&M[S_W2 + 2], &M[S_W1], n, &t1);
    d_mul(&M[S_W1 + 2], &M[S_W2], n, &t2);
    d_sub(&t1, &t2, n, &ux);
    d_mul(&M[S_W2 + 2], &M[S_W1 + 1], n, &t1);
    d_mul(&M[S_W1 + 2], &M[S_W2 + 1], n, &t2);
    d_sub(&t1, &t2, n, &uy);
    d_mul(&M[S_W1], &M[S_W2 + 1], n, &t1);
    d_mul(&M[S_W1 + 1], &M[S_W2], n, &t2);
    d_sub(&t1, &t2, n, &c12);
    d_mul(&ux, &M[S_G + 1], n, &t1);
    d_mul(&M[S_G + 2], &c12, n, &t2);
    d_sub(&t1, &t2, n, &num);
    double x2lo, x2hi, y2lo, y2hi, d2lo, d2hi;
    _isq(ux.v[0][0], ux.v[0][1], &x2lo, &x2hi);
    _isq(uy.v[0][0], uy.v[0][1], &y2lo, &y2hi);
    double u2lo = x2lo + y2lo;
    double u2hi = x2hi + y2hi;
    if (!(u2lo > 0.0))
        return;
    double iulo = 1.0 / sqrt(u2hi);
    double iuhi = 1.0 / sqrt(u2lo);
    double flo = 1.0 / sqrt(M[S_IF].v[0][1]);
    double fhi = 1.0 / sqrt(M[S_IF].v[0][0]);
    _isq(delta->v[0][0], delta->v[0][1], &d2lo, &d2hi);
    double m2lo = flo * flo - d2hi;
    if (!(m2lo > 0.0))
        return;
    double imlo = 1.0 / (fhi * sqrt(fhi * fhi - d2lo));
    double imhi = 1.0 / (flo * sqrt(m2lo));
    double hlo = -0.5 / M[S_IF].v[0][0];
    double hhi = -0.5 / M[S_IF].v[0][1];
    for (int i = 1; i < n - 1; i++) {
        double alo, ahi, blo, bhi, t1lo, t1hi, qlo, qhi, dlo, dhi, glo, ghi;
        double p1lo, p1hi, p2lo, p2hi, rlo, rhi, lo, hi;
        _imul(ux.v[0][0], ux.v[0][1], uy.v[i][0], uy.v[i][1], &alo, &ahi);
        _imul(uy.v[0][0], uy.v[0][1], ux.v[i][0], ux.v[i][1], &blo, &bhi);
        _imul(alo - bhi, ahi - blo, 1.0 / u2hi, 1.0 / u2lo, &t1lo, &t1hi);
        _imul(ux.v[0][0], ux.v[0][1], ux.v[i][0], ux.v[i][1], &alo, &ahi);
        _imul(uy.v[0][0], uy.v[0][1], uy.v[i][0], uy.v[i][1], &blo, &bhi);
        _imul(delta->v[0][0], delta->v[0][1], alo + blo, ahi + bhi, &qlo, &qhi);
        _imul(qlo, qhi, iulo, iuhi, &qlo, &qhi);
        _imul(num.v[i][0] - qhi, num.v[i][1] - qlo, iulo, iuhi, &dlo, &dhi);
        _imul(M[S_IF].v[i][0], M[S_IF].v[i][1], hlo, hhi, &glo, &ghi);
        _imul(glo, ghi, flo, fhi, &glo, &ghi);
        _imul(dlo, dhi, flo, fhi, &p1lo, &p1hi);
        _imul(delta->v[0][0], delta->v[0][1], glo, ghi, &p2lo, &p2hi);
        _imul(p1lo - p2hi, p1hi - p2lo, imlo, imhi, &rlo, &rhi);
        if (br > 0.0) {
            lo = t1lo + rlo;
            hi = t1hi + rhi;
        } else {
            lo = t1lo - rhi;
            hi = t1hi - rlo;
        }
        _meet_row_signed(A, i, lo, hi, sign);
    }
    _tighten(A, n);
}

/* F^2 - delta^2: positive iff the line W_m = 0 meets the limit surface (twice). (Unused, as in
 * sound.py.) */
SB_UNUSED
static void root_disc(const dual *M, double ik, int n, int *flag, dual *restrict out)
{
    (void)ik;
    dual ex, ey, delta, c12, t1, t2;
    _root_line(M, n, flag, &ex, &ey, &delta, &c12);
    d_recip(&M[S_IF], n, flag, &t1);
    d_sq(&delta, n, &t2);
    d_sub(&t1, &t2, n, out);
}

/* root_from_line in two parts: what does not depend on the branch br (computed once when
 * _topology takes both branches; the same operations on the same operands as sound.py, which
 * repeats them per branch) and the branch itself. */
typedef struct {
    dual sq;   /* d_sqrt(d_sub(d_recip(M[S_IF], flag), d_sq(delta)), flag) */
    dual dey;  /* d_mul(delta, ey) */
    dual dex;  /* d_mul(delta, ex) */
    dual ic;   /* d_recip(c12, flag) */
} root_common;

static void _root_common(const dual *M, const dual *ex, const dual *ey, const dual *delta,
                         const dual *c12, int n, int *flag, root_common *restrict rc)
{
    dual t1, t2;
    d_recip(&M[S_IF], n, flag, &t1);
    d_sq(delta, n, &t2);
    d_sub(&t1, &t2, n, &t1);
    d_sqrt(&t1, n, flag, &rc->sq);
    d_mul(delta, ey, n, &rc->dey);
    d_mul(delta, ex, n, &rc->dex);
    d_recip(c12, n, flag, &rc->ic);
}

static void _root_branch(const dual *M, const dual *ex, const dual *ey, const root_common *rc,
                         double br, int n, dual *restrict dx, dual *restrict dy,
                         dual *restrict t1o, dual *restrict t2o)
{
    dual mu, wx, wy, py, t1, t2;
    /* mu = d_scale(d_sqrt(d_sub(d_recip(M[S_IF], flag), d_sq(delta)), flag), br) */
    d_scale(&rc->sq, br, n, &mu);
    /* n = (-u_y, u_x): cross(u, n) = 1 */
    /* wx = d_sub(d_mul(mu, ex), d_mul(delta, ey)); wy = d_add(d_mul(mu, ey), d_mul(delta, ex)) */
    d_mul(&mu, ex, n, &t1);
    d_sub(&t1, &rc->dey, n, &wx);
    d_mul(&mu, ey, n, &t1);
    d_add(&t1, &rc->dex, n, &wy);
    const dual *ic = &rc->ic;  /* d_recip(c12, flag) */
    const dual *px = &wx;
    d_sub(&wy, &M[S_G + 1], n, &py);
    /* t1 = d_mul(d_sub(d_mul(px, M[S_W2 + 1]), d_mul(py, M[S_W2])), ic) */
    d_mul(px, &M[S_W2 + 1], n, &t1);
    d_mul(&py, &M[S_W2], n, &t2);
    d_sub(&t1, &t2, n, &t1);
    d_mul(&t1, ic, n, t1o);
    /* t2 = d_mul(d_sub(d_mul(M[S_W1], py), d_mul(M[S_W1 + 1], px)), ic) */
    d_mul(&M[S_W1], &py, n, &t1);
    d_mul(&M[S_W1 + 1], px, n, &t2);
    d_sub(&t1, &t2, n, &t1);
    d_mul(&t1, ic, n, t2o);
    d_scale(&wx, -1.0, n, dx);
    d_scale(&wy, -1.0, n, dy);
}

static void root_from_line(const dual *M, const dual *ex, const dual *ey, const dual *delta,
                           const dual *c12, double br, int n, int *flag, dual *restrict dx,
                           dual *restrict dy, dual *restrict t1o, dual *restrict t2o)
{
    root_common rc;
    _root_common(M, ex, ey, delta, c12, n, flag, &rc);
    _root_branch(M, ex, ey, &rc, br, n, dx, dy, t1o, t2o);
}

/* Intersection (branch br = +-1 along the line's direction) of the line W_m = 0 with the limit
 * surface, |W_xy| = F: W_xy = delta n + mu u, mu = br sqrt(F^2 - delta^2). Returns the
 * direction -W_xy and the t coordinates of the point (W_xy = G_xy + t1 f1 + t2 f2). */
static void root_point(const dual *M, double br, double ik, int n, int *flag, dual *restrict dx,
                       dual *restrict dy, dual *restrict t1, dual *restrict t2)
{
    (void)ik;
    dual ex, ey, delta, c12;
    _root_line(M, n, flag, &ex, &ey, &delta, &c12);
    root_from_line(M, &ex, &ey, &delta, &c12, br, n, flag, dx, dy, t1, t2);
}

/* sign * (th_a + angle of (dx, dy) from the unit direction (ux, uy)); needs the direction within
 * 90 deg of (ux, uy) over the sub-box. */
static void angle_dual(const dual *dx, const dual *dy, double ux, double uy, double th_a,
                       double sign, int n, int *flag, dual *restrict out)
{
    dual cr, dt, t1, t2;
    /* cr = d_sub(d_scale(dy, ux), d_scale(dx, uy)); dt = d_add(d_scale(dx, ux), d_scale(dy, uy)) */
    d_scale(dy, ux, n, &t1);
    d_scale(dx, uy, n, &t2);
    d_sub(&t1, &t2, n, &cr);
    d_scale(dx, ux, n, &t1);
    d_scale(dy, uy, n, &t2);
    d_add(&t1, &t2, n, &dt);
    if (!(dt.v[0][0] > 0.0)) {
        *flag = 1;
        d_const(0.0, n, out);
        return;
    }
    /* a = d_addc(d_atan(d_div(cr, dt, flag)), th_a); return d_scale(a, sign) */
    d_div(&cr, &dt, n, flag, &t1);
    d_atan(&t1, n, &t2);
    d_addc(&t2, th_a, n, &t2);
    d_scale(&t2, sign, n, out);
}

/* sign * angle of the root direction -W_xy as angle(u) + [pi if br > 0] + br atan(delta /
 * sqrt(F^2 - delta^2)): the same function as the angle of root_from_line's direction, written as
 * a sum so that its two parts keep their own (well conditioned) derivatives. */
static void root_angle(const dual *M, const dual *ex, const dual *ey, const dual *delta,
                       double br, double e_a, double sign, int n, int *flag, dual *restrict out)
{
    dual mu, at, au, t1, t2;
    /* mu = d_sqrt(d_sub(d_recip(M[S_IF], flag), d_sq(delta)), flag) */
    d_recip(&M[S_IF], n, flag, &t1);
    d_sq(delta, n, &t2);
    d_sub(&t1, &t2, n, &t1);
    d_sqrt(&t1, n, flag, &mu);
    if (*flag != 0) {
        d_const(0.0, n, out);
        return;
    }
    /* at = d_atan(d_mul(delta, d_recip(mu, flag))) */
    d_recip(&mu, n, flag, &t1);
    d_mul(delta, &t1, n, &t2);
    d_atan(&t2, n, &at);
    double cx = ex->v[n - 1][0];
    double cy = ey->v[n - 1][0];
    angle_dual(ex, ey, cx, cy, 0.0, 1.0, n, flag, &au);  /* angle of u from its centre direction */
    if (*flag != 0) {
        d_const(0.0, n, out);
        return;
    }
    double th_u = atan2(cy, cx);
    double c_dir = th_u + (br > 0 ? SB_PI : 0.0) + br * at.v[n - 1][0];
    double th_c = e_a + k_wrap(c_dir - e_a);
    /* out = d_add(au, d_scale(d_addc(at, -at[n - 1, 0]), br)) */
    d_addc(&at, -at.v[n - 1][0], n, &t1);
    d_scale(&t1, br, n, &t1);
    d_add(&au, &t1, n, &t2);
    /* return d_scale(d_addc(out, th_c), sign) */
    d_addc(&t2, th_c, n, &t2);
    d_scale(&t2, sign, n, out);
}

/* ------------------------------------------------------------------------------------------
 * exact cone at one point, with the kind and arc position of each edge
 * ------------------------------------------------------------------------------------------ */

/* numba's float comparison for sorting (NaN last) */
static inline int lt_floats(double a, double b)
{
    return a < b || (isnan(b) && !isnan(a));
}

/* The model parameters at the box point z (as point_candidate and point_cone build them):
 * p (nb), com (2), verts (nv, 2), smu (max(ns, 1)), cmu (max(nc, 1)). */
typedef struct {
    double p[NB_MAX];
    double com[2];
    double verts[2 * MAX_VERTICES];
    double smu[MAX_SURFACES > 0 ? MAX_SURFACES : 1];
    double cmu[MAX_CORNERS > 0 ? MAX_CORNERS : 1];
} point_params;

static void _point_params(const double *z, const k_sound *sp, point_params *pp)
{
    int64_t nb = sp->nb, nv = sp->nv, ns = sp->ns, nc = sp->nc;
    const double *base0 = sp->base0, *bhw = sp->bhw;
    const int64_t *bdim = sp->bdim;
    double *p = pp->p;
    for (int64_t k = 0; k < nb; k++)
        p[k] = base0[k] + (bdim[k] >= 0 ? bhw[k] * z[bdim[k]] : 0.0);
    pp->com[0] = p[2];
    pp->com[1] = p[3];
    for (int64_t k = 0; k < nv; k++) {
        pp->verts[2 * k] = p[7 + 2 * k];
        pp->verts[2 * k + 1] = p[8 + 2 * k];
    }
    pp->smu[0] = 0.0;  /* np.zeros(max(ns, 1)) */
    for (int64_t k = 0; k < ns; k++)
        pp->smu[k] = p[7 + 2 * nv + k];
    pp->cmu[0] = 0.0;
    for (int64_t k = 0; k < nc; k++)
        pp->cmu[k] = p[7 + 2 * nv + ns + k];
}

/* Direction angle (atan2, rad) of candidate kd at the point z, in floats: the same formulas as
 * the interval model (psi_W's ray quadratic, root_from_line, slide t). NaN if undefined there. */
/* The model at the box point z, in floats: the parameters (pp), the loads L (4 x 3), 1/F^2 and
 * 1/F^2/kappa^2, the grasp point; returns the kernel status (sound.py _point_loads). */
static int _point_loads(const double *z, double phi, double gx, double gy, const k_mode *md,
                        const k_sound *sp, point_params *pp, double *L, double *it1, double *it3,
                        double *px, double *py)
{
    _point_params(z, sp, pp);
    const double *p = pp->p;
    double kappa = sp->kappa;
    double f = sp->fingers * p[5] * p[6];
    *it1 = 1.0 / (f * f);
    *it3 = *it1 / (kappa * kappa);
    *px = gx + p[0];
    *py = gy + p[1];
    return k_loads(phi, *px, *py, md, pp->com, p[4], pp->verts, sp->nv, pp->smu, pp->cmu, L);
}

/* The arc point at psi (an arc end, or a fixed psi for kd = C_TAN) from the loads, in floats
 * (psi_W's ray quadratic): 1 and W_x, W_y, W_m, or 0 where undefined (sound.py _point_arc). */
static int _point_arc(const double *L, double it1, double it3, int64_t kd, double ps, double *wx,
                      double *wy, double *wm)
{
    double cp = kd == C_END0 ? 1.0 : (kd == C_END1 ? 0.0 : cos(ps));
    double sn = kd == C_END0 ? 0.0 : (kd == C_END1 ? 1.0 : sin(ps));
    double ux = cp * L[1 * 3 + 0] + sn * L[2 * 3 + 0];
    double uy = cp * L[1 * 3 + 1] + sn * L[2 * 3 + 1];
    double um = cp * L[1 * 3 + 2] + sn * L[2 * 3 + 2];
    double q = (ux * ux + uy * uy) * it1 + um * um * it3;
    double b = uy * L[0 * 3 + 1] * it1 + um * L[0 * 3 + 2] * it3;
    double cc = L[0 * 3 + 1] * L[0 * 3 + 1] * it1 + L[0 * 3 + 2] * L[0 * 3 + 2] * it3 - 1.0;
    if (!(cc < 0.0))
        return 0;
    double sv = -cc / (b + sqrt(b * b - q * cc));
    *wx = sv * ux;
    *wy = L[0 * 3 + 1] + sv * uy;
    *wm = L[0 * 3 + 2] + sv * um;
    return 1;
}

static double point_candidate(const double *z, int64_t kd, double ps, double br, double phi,
                              double gx, double gy, const k_mode *md, const k_sound *sp)
{
    point_params pp;
    double omega = md->omega;
    const double *slide = md->slide;
    double kappa = sp->kappa;
    double it1, it3, px, py;
    double L[12];
    int st = _point_loads(z, phi, gx, gy, md, sp, &pp, L, &it1, &it3, &px, &py);
    if (st != K_OK)
        return NAN;
    if (kd == C_SLIDE) {
        double g[5];
        k_contact_geometry(0, phi, px, py, md, pp.verts, sp->nv, pp.smu, pp.cmu, g);
        double nx = g[2], ny = g[3];
        return atan2(-slide[0] * nx, slide[0] * ny);
    }
    if (kd == C_ROOT) {
        double w1m = L[1 * 3 + 2];
        double w2m = L[2 * 3 + 2];
        double ux = w2m * L[1 * 3 + 0] - w1m * L[2 * 3 + 0];
        double uy = w2m * L[1 * 3 + 1] - w1m * L[2 * 3 + 1];
        double nu = hypot(ux, uy);
        double ex = ux / nu;
        double ey = uy / nu;
        double c12 = L[1 * 3 + 0] * L[2 * 3 + 1] - L[1 * 3 + 1] * L[2 * 3 + 0];
        double delta = (ux * L[0 * 3 + 1] - L[0 * 3 + 2] * c12) / nu;
        double m2 = 1.0 / it1 - delta * delta;
        if (!(m2 > 0.0))
            return NAN;
        double mu = br * sqrt(m2);
        double wx = mu * ex - delta * ey;
        double wy = mu * ey + delta * ex;
        return atan2(-wy, -wx);
    }
    double wx, wy, wm;
    if (!_point_arc(L, it1, it3, kd, ps, &wx, &wy, &wm))
        return NAN;
    double k = wm * omega / (kappa * kappa);
    return atan2(k * L[3 * 3 + 1] - wy, k * L[3 * 3 + 0] - wx);
}

/* W_m of the arc point at psi (an arc end, or a fixed psi for kd = C_TAN) at the box point z,
 * in floats: the formulas of point_candidate. NaN if undefined there (sound.py point_wm). */
static double point_wm(const double *z, int64_t kd, double ps, double phi, double gx, double gy,
                       const k_mode *md, const k_sound *sp)
{
    point_params pp;
    double it1, it3, px, py, wx, wy, wm;
    double L[12];
    if (_point_loads(z, phi, gx, gy, md, sp, &pp, L, &it1, &it3, &px, &py) != K_OK)
        return NAN;
    if (!_point_arc(L, it1, it3, kd, ps, &wx, &wy, &wm))
        return NAN;
    return wm;
}

/* The direction vector k e - W_xy of an arc point (an end, or a fixed psi for kd = C_TAN) at
 * the box point z, in floats, with k = omega W_m / kappa^2 of either sign: the formulas of
 * point_candidate before its atan2. 0 if undefined there (sound.py point_end_vec). */
static int point_end_vec(const double *z, int64_t kd, double ps, double phi, double gx,
                         double gy, const k_mode *md, const k_sound *sp, double *dx, double *dy)
{
    point_params pp;
    double it1, it3, px, py, wx, wy, wm;
    double L[12];
    if (_point_loads(z, phi, gx, gy, md, sp, &pp, L, &it1, &it3, &px, &py) != K_OK)
        return 0;
    if (!_point_arc(L, it1, it3, kd, ps, &wx, &wy, &wm))
        return 0;
    double k = wm * md->omega / (sp->kappa * sp->kappa);
    *dx = k * L[3 * 3 + 0] - wx;
    *dy = k * L[3 * 3 + 1] - wy;
    return 1;
}

/* What _wm_tight needs besides W_m: the sub-box, its free dimensions (W_m's rows are over
 * fmap[:nl]) and the point model (sound.py: the tuple pt). */
typedef struct {
    const double *zlo, *zhi;
    const int64_t *fmap;
    int nl;
    int64_t ndim;
    double phi, gx, gy;
    const k_mode *md;
    const k_sound *sp;
} point_ctx;

/* Where along one dimension [lo, hi] of a sub-box to evaluate a function to bound it from above,
 * given its derivative interval [glo, ghi] per unit of the local coordinate; *slack the mean
 * value slack that adds: the face a sign-definite derivative points to (no slack), or else the
 * centre or a face, whichever slack is least (sound.py _anchor). */
static inline double _anchor(double glo, double ghi, double lo, double hi, double *slack)
{
    *slack = 0.0;
    if (glo > 0.0)
        return hi;
    if (ghi < 0.0)
        return lo;
    double s_c = PYMAX(-glo, ghi);
    double s_h = -2.0 * glo;
    double s_l = 2.0 * ghi;
    if (s_c <= s_h && s_c <= s_l) {
        *slack = s_c;
        return 0.5 * (lo + hi);
    }
    if (s_h <= s_l) {
        *slack = s_h;
        return hi;
    }
    *slack = s_l;
    return lo;
}

/* Meet W_m's value enclosure, when it contains 0, with a bound from each side: the exact value
 * at the corner the derivative rows point to plus the mean value slack (sound.py _wm_tight). */
static void _wm_tight(dual *wm, int64_t kd, double ps, const point_ctx *px)
{
    if (px->nl < 0 || !(wm->v[0][0] <= 0.0 && wm->v[0][1] >= 0.0))
        return;  /* nl < 0: a rotated sub-box, whose corners are not those of [zlo, zhi] */
    int64_t ndim = px->ndim;
    const double *zlo = px->zlo, *zhi = px->zhi;
    double z[MAX_UNCERTAIN_DIMS];
    for (int side = 0; side < 2; side++) {
        for (int64_t i = 0; i < ndim; i++)
            z[i] = 0.5 * (zlo[i] + zhi[i]);
        double slk = 0.0;
        for (int li = 0; li < px->nl; li++) {
            int64_t i = px->fmap[li];
            /* the rows of W_m for the upper bound, of -W_m for the lower one */
            double glo = side == 0 ? wm->v[li + 1][0] : -wm->v[li + 1][1];
            double ghi = side == 0 ? wm->v[li + 1][1] : -wm->v[li + 1][0];
            double sl;
            z[i] = _anchor(glo, ghi, zlo[i], zhi[i], &sl);
            slk += sl;
        }
        double w = point_wm(z, kd, ps, px->phi, px->gx, px->gy, px->md, px->sp);
        if (!isfinite(w))
            continue;
        if (side == 0) {
            if (w + slk < wm->v[0][1])
                wm->v[0][1] = w + slk;
        } else if (w - slk > wm->v[0][0]) {
            wm->v[0][0] = w - slk;
        }
    }
}

/* Exact cone at box point z. out (8) = lo, hi (unwrapped raw), kind_lo, psi_lo, kind_hi, psi_hi,
 * status, unused. Two-piece cones report status SPLIT (not certifiable here). */
static void point_cone(const double *z, double phi, double gx, double gy, const k_mode *md,
                       const k_sound *sp, double *out)
{
    point_params pp;
    _point_params(z, sp, &pp);
    const double *p = pp.p;
    const double *slide = md->slide;
    double kappa = sp->kappa;
    double f = sp->fingers * p[5] * p[6];
    double tau[3];
    tau[0] = f * f;
    tau[1] = f * f;
    tau[2] = (kappa * f) * (kappa * f);  /* numba's x ** 2: one multiplication */
    double px = gx + p[0];
    double py = gy + p[1];
    double L[12];
    int st = k_loads(phi, px, py, md, pp.com, p[4], pp.verts, sp->nv, pp.smu, pp.cmu, L);
    out[6] = st;
    if (st != K_OK)
        return;
    double res[4];
    if (md->kind == K_KIND_SLIDE1) {
        double g[5];
        k_contact_geometry(0, phi, px, py, md, pp.verts, sp->nv, pp.smu, pp.cmu, g);
        double nx = g[2], ny = g[3];
        st = k_cone_slide1(L, tau, ny, -nx, slide[0], res);
        out[6] = st;
        if (st != K_OK)
            return;
        double a2 = atan2(slide[0] * -nx, slide[0] * ny);
        int d_is_lo = fabs(k_wrap(res[0] - a2)) > 1e-12;
        out[0] = res[0];
        out[1] = res[1];
        out[2] = d_is_lo ? C_END0 : C_SLIDE;
        out[4] = d_is_lo ? C_SLIDE : C_END0;
        out[3] = 0.0;
        out[5] = 0.0;
        return;
    }
    double arc[10], dell[12];
    st = k_arc_setup(L, L + 3, L + 6, tau, arc);
    out[6] = st;
    if (st != K_OK)
        return;
    k_direction_ellipse(L, L + 3, L + 6, L + 9, tau, arc, dell);
    double pieces[4];
    int npc = k_admissible_pieces(arc, dell, pieces);
    if (npc == 0) {
        out[6] = K_EMPTY;
        return;
    }
    if (npc == 2) {
        out[6] = K_SPLIT;
        return;
    }
    k_seg_range(dell, pieces[0], pieces[1], res);
    out[0] = res[0];
    out[1] = res[1];
    double th0 = arc[6];
    double th1 = arc[6] + arc[7];
    double a = pieces[0];
    double b = pieces[1];
    for (int side = 0; side < 2; side++) {
        double th = res[2 + side];
        int kd;
        double ps;
        if (fabs(th - th0) < 1e-14 && fabs(a - th0) < 1e-14) {
            kd = C_END0;
            ps = 0.0;
        } else if (fabs(th - th1) < 1e-12 && fabs(b - th1) < 1e-12) {
            kd = C_END1;
            ps = 0.5 * SB_PI;
        } else if (fabs(th - a) < 1e-14 || fabs(th - b) < 1e-14) {
            kd = C_ROOT;
            ps = 0.0;
        } else {
            kd = C_TAN;
            double t1 = arc[0] + arc[2] * cos(th) + arc[3] * sin(th);
            double t2 = arc[1] + arc[4] * cos(th) + arc[5] * sin(th);
            ps = atan2(t2, t1);
        }
        out[2 + 2 * side] = kd;
        out[3 + 2 * side] = ps;
    }
}

/* ------------------------------------------------------------------------------------------
 * branch and bound per edge
 * ------------------------------------------------------------------------------------------ */

/* Direction (d_x, d_y) duals of candidate kind kd; admissibility not checked here. */
static void _cand_dir(const dual *M, int64_t kd, double ps, int kw, double br, double omega,
                      double ik, int n, int *flag, dual *restrict dx, dual *restrict dy)
{
    (void)kw;
    if (kd == C_ROOT) {
        dual t1, t2;
        root_point(M, br, ik, n, flag, dx, dy, &t1, &t2);
        return;
    }
    if (kd == C_SLIDE) {
        d_copy(&M[S_T], n, dx);
        d_copy(&M[S_T + 1], n, dy);
        return;
    }
    double cp = kd == C_END0 ? 1.0 : (kd == C_END1 ? 0.0 : cos(ps));
    double sn = kd == C_END0 ? 0.0 : (kd == C_END1 ? 1.0 : sin(ps));
    dual g;
    psi_point(M, cp, sn, omega, ik, n, flag, dx, dy, &g);
}

/* Value-only enclosure of sign * angle of (dx, dy): the corners of the rectangle of the two
 * enclosures (the extremes of a convex set's angles are at its corners), unwrapped at the centre
 * direction on the branch of e_a. Fails if the rectangle reaches the origin. */
static void _angle_rect(const dual *dx, const dual *dy, double e_a, double sign, int n,
                        int *flag, dual *restrict out)
{
    double x0 = dx->v[0][0];
    double x1 = dx->v[0][1];
    double y0 = dy->v[0][0];
    double y1 = dy->v[0][1];
    d_const(0.0, n, out);
    if (x0 <= 0.0 && 0.0 <= x1 && y0 <= 0.0 && 0.0 <= y1) {
        *flag = 1;
        return;
    }
    double a = atan2(dy->v[n - 1][0], dx->v[n - 1][0]);
    double th_a = e_a + k_wrap(a - e_a);
    double lo = 1e300;
    double hi = -1e300;
    for (int i = 0; i < 4; i++) {
        double cx = i % 2 == 0 ? x0 : x1;
        double cy = i < 2 ? y0 : y1;
        double t = th_a + k_wrap(atan2(cy, cx) - a);
        lo = PYMIN(lo, t);
        hi = PYMAX(hi, t);
    }
    if (sign > 0.0) {
        out->v[0][0] = lo;
        out->v[0][1] = hi;
    } else {
        out->v[0][0] = -hi;
        out->v[0][1] = -lo;
    }
}

/* angle_dual, or the corner (value-only) enclosure when the direction leaves 90 deg. */
static void _angle_any(const dual *dx, const dual *dy, double ax, double ay, double th_a,
                       double e_a, double sign, int n, int *flag, dual *restrict out)
{
    int f1 = 0;
    angle_dual(dx, dy, ax, ay, th_a, sign, n, &f1, out);
    if (f1 == 0)
        return;
    _angle_rect(dx, dy, e_a, sign, n, flag, out);
}

/* sign * angle of (dx, dy), anchored at its centre direction on the branch of e_a. */
static void _angle_at(const dual *dx, const dual *dy, double e_a, double sign, int n, int *flag,
                      dual *restrict out)
{
    double ax = dx->v[n - 1][0];
    double ay = dy->v[n - 1][0];
    double nrm = hypot(ax, ay);
    if (!(nrm > 0.0)) {
        *flag = 1;
        d_const(0.0, n, out);
        return;
    }
    ax /= nrm;
    ay /= nrm;
    double th_a = e_a + k_wrap(atan2(ay, ax) - e_a);
    angle_dual(dx, dy, ax, ay, th_a, sign, n, flag, out);
}

/* sign * (unwrapped angle) of candidate kd over the sub-box, on the branch of e_a at the
 * centre, and a mode: 0 value and derivative enclosures valid; 1 only the value enclosure is
 * valid, and only over the part of the sub-box where the arc point is admissible (it straddles
 * W_m = 0 there); 2 the arc point is inadmissible on the whole sub-box (no constraint).
 * The enclosure goes to out; *mode and *hint are the Python tuple's second and third items. */
/* Meet the derivative rows of A = sign * angle of d = k e - W_xy with cross(d, d_i) / |d|^2,
 * expanded so that the k k_i cross(e, e) term cancels exactly (sound.py _turn_rows). */
static void _turn_rows(const dual *A, const dual *k, const dual *M, const dual *wx,
                       const dual *wy, const dual *dx, const dual *dy, double sign, int n,
                       dual *out)
{
    double x2lo, x2hi, y2lo, y2hi;
    _isq(dx->v[0][0], dx->v[0][1], &x2lo, &x2hi);
    _isq(dy->v[0][0], dy->v[0][1], &y2lo, &y2hi);
    double d2lo = x2lo + y2lo;
    d_copy(A, n, out);
    if (!(d2lo > 0.0))
        return;
    double d2hi = x2hi + y2hi;
    double ilo = 1.0 / d2hi;
    double ihi = 1.0 / d2lo;
    const dual *ex = &M[S_E];
    const dual *ey = &M[S_E + 1];
    double k2lo, k2hi, plo, phi_, qlo, qhi, rlo, rhi, slo, shi;
    _isq(k->v[0][0], k->v[0][1], &k2lo, &k2hi);
    _imul(wx->v[0][0], wx->v[0][1], ey->v[0][0], ey->v[0][1], &plo, &phi_);
    _imul(wy->v[0][0], wy->v[0][1], ex->v[0][0], ex->v[0][1], &qlo, &qhi);
    double cwlo = plo - qhi; /* cross(W, e) */
    double cwhi = phi_ - qlo;
    for (int i = 1; i < n - 1; i++) {
        double t1lo, t1hi, t2lo, t2hi, t3lo, t3hi, glo, ghi;
        _imul(ex->v[0][0], ex->v[0][1], ey->v[i][0], ey->v[i][1], &plo, &phi_);
        _imul(ey->v[0][0], ey->v[0][1], ex->v[i][0], ex->v[i][1], &qlo, &qhi);
        _imul(k2lo, k2hi, plo - qhi, phi_ - qlo, &t1lo, &t1hi);
        _imul(ex->v[0][0], ex->v[0][1], wy->v[i][0], wy->v[i][1], &plo, &phi_);
        _imul(ey->v[0][0], ey->v[0][1], wx->v[i][0], wx->v[i][1], &qlo, &qhi);
        _imul(wx->v[0][0], wx->v[0][1], ey->v[i][0], ey->v[i][1], &rlo, &rhi);
        _imul(wy->v[0][0], wy->v[0][1], ex->v[i][0], ex->v[i][1], &slo, &shi);
        _imul(k->v[0][0], k->v[0][1], (plo - qhi) + (rlo - shi), (phi_ - qlo) + (rhi - slo),
              &t2lo, &t2hi);
        _imul(k->v[i][0], k->v[i][1], cwlo, cwhi, &t3lo, &t3hi);
        _imul(wx->v[0][0], wx->v[0][1], wy->v[i][0], wy->v[i][1], &plo, &phi_);
        _imul(wy->v[0][0], wy->v[0][1], wx->v[i][0], wx->v[i][1], &qlo, &qhi);
        double nlo = ((t1lo - t2hi) - t3hi) + (plo - qhi);
        double nhi = ((t1hi - t2lo) - t3lo) + (phi_ - qlo);
        _imul(nlo, nhi, ilo, ihi, &glo, &ghi);
        _meet_row_signed(out, i, glo, ghi, sign);
    }
    _tighten(out, n);
}

/* The threshold test of an arc point's candidate (an end or a fixed psi) over a sub-box
 * (docs/robust-cones.md, threshold test): with u_T the direction at sign * T and
 * s(z) = sign * cross(u_T, k e - W_xy), k = omega W_m / kappa^2 of either sign (an analytic
 * function on the whole sub-box), s <= 0 on the sub-box and the candidate's angle enclosure A
 * within (T - pi, T + pi) give sign * angle <= T at every admissible point. s <= 0 is shown by
 * its value enclosure, or by its exact value at the face point its derivative rows select plus
 * the mean value slack of the others, at most sg < 0; with |d| <= dmax on the sub-box, the
 * candidate is then at most T + asin(sg / dmax), which goes to *ubp. A: the candidate's
 * enclosure; e: M[S_E]; wq: the arc point's wrench duals (n rows, over the free dimensions of
 * px). Returns 1 when shown. */
/* T + asin(sg / dmax) for sg <= 0 (T when dmax is not a positive finite number) */
static double _thr_bound(double T, double sg, double dmax)
{
    if (!(dmax > 0.0 && dmax < 1e300))
        return T;
    double q = sg / dmax;
    if (q < -1.0)
        q = -1.0;
    return T + asin(q);
}

/* The arc parameter of the exit point for G_m = a, u_m = b, the rest fixed; -1 where G is not
 * inside the surface (sound.py _sig_ab). */
static double _sig_ab(double a, double b, double gy, double uu, double uy, double IF, double ik)
{
    double q = (uu + ik * b * b) * IF;
    double h = (uy * gy + ik * a * b) * IF;
    double c = (gy * gy + ik * a * a) * IF - 1.0;
    double disc = h * h - q * c;
    if (!(c < 0.0 && disc > 0.0))
        return -1.0;
    return -c / (h + sqrt(disc));
}

static inline void _qf_take(double v, double *lo, double *hi)
{
    *lo = PYMIN(*lo, v);
    *hi = PYMAX(*hi, v);
}

/* Range of qa a^2 + 2 qb a b + qc b^2 over [alo, ahi] x [blo, bhi] (sound.py _qf_range). */
static void _qf_range(double qa, double qb, double qc, double alo, double ahi, double blo,
                      double bhi, double *lo, double *hi)
{
    *lo = INFINITY;
    *hi = -INFINITY;
    for (int ia = 0; ia < 2; ia++) {
        double a = ia == 0 ? alo : ahi;
        for (int ib = 0; ib < 2; ib++) {
            double b = ib == 0 ? blo : bhi;
            _qf_take(qa * a * a + 2.0 * qb * a * b + qc * b * b, lo, hi);
        }
        if (qc != 0.0) {
            double b = -qb * a / qc;
            if (blo < b && b < bhi)
                _qf_take(qa * a * a + 2.0 * qb * a * b + qc * b * b, lo, hi);
        }
    }
    for (int ib = 0; ib < 2; ib++) {
        double b = ib == 0 ? blo : bhi;
        if (qa != 0.0) {
            double a = -qb * b / qa;
            if (alo < a && a < ahi)
                _qf_take(qa * a * a + 2.0 * qb * a * b + qc * b * b, lo, hi);
        }
    }
    if (alo <= 0.0 && 0.0 <= ahi && blo <= 0.0 && 0.0 <= bhi)
        _qf_take(0.0, lo, hi);
}

/* Range of c0 + c1 x + c2 x^2 over [xlo, xhi] (sound.py _quad_range). */
static void _quad_range(double c0, double c1, double c2, double xlo, double xhi, double *lo,
                        double *hi)
{
    *lo = c0 + c1 * xlo + c2 * xlo * xlo;
    *hi = *lo;
    _qf_take(c0 + c1 * xhi + c2 * xhi * xhi, lo, hi);
    if (c2 != 0.0) {
        double x = -c1 / (2.0 * c2);
        if (xlo < x && x < xhi)
            _qf_take(c0 + c1 * x + c2 * x * x, lo, hi);
    }
}

/* k [lo, hi] (as d_scale; sound.py _iscale) */
static inline void _iscale(double lo, double hi, double k, double *rlo, double *rhi)
{
    if (k >= 0.0) {
        *rlo = lo * k;
        *rhi = hi * k;
    } else {
        *rlo = hi * k;
        *rhi = lo * k;
    }
}

/* cp [alo, ahi] + sp [blo, bhi] (d_scale then d_add; sound.py _lin2) */
static inline void _lin2(double alo, double ahi, double blo, double bhi, double cp, double sp,
                         double *lo, double *hi)
{
    double l1, h1, l2, h2;
    _iscale(alo, ahi, cp, &l1, &h1);
    _iscale(blo, bhi, sp, &l2, &h2);
    *lo = l1 + l2;
    *hi = h1 + h2;
}

static inline int _pt_val(const dual *d)
{
    return d->v[0][0] == d->v[0][1];
}

/* Meet the rows of the threshold function s (sv, in place) with those of its two-dimensional
 * reduction where u_xy, G_xy and IF are fixed on the sub-box (sound.py _red_rows). */
static void _red_rows(const dual *M, int64_t kd, double ps, double sign, double ux_t,
                      double uy_t, const dual *wq, const dual *ah, dual *sv, double kscale,
                      int n)
{
    double cp = kd == C_END0 ? 1.0 : (kd == C_END1 ? 0.0 : cos(ps));
    double sp = kd == C_END0 ? 0.0 : (kd == C_END1 ? 1.0 : sin(ps));
    if (!(_pt_val(&M[S_G]) && _pt_val(&M[S_G + 1]) && _pt_val(&M[S_IF])))
        return;
    for (int j = S_W1; j <= S_W1 + 1; j++) {
        if (cp != 0.0 && !_pt_val(&M[j]))
            return;
        if (sp != 0.0 && !_pt_val(&M[j + 3]))
            return;
    }
    double IF = M[S_IF].v[0][0];
    if (!(M[S_G].v[0][0] == 0.0 && IF > 0.0))
        return;
    double ux = M[S_W1].v[0][0] * cp + M[S_W2].v[0][0] * sp;
    double uy = M[S_W1 + 1].v[0][0] * cp + M[S_W2 + 1].v[0][0] * sp;
    double gy = M[S_G + 1].v[0][0];
    double alo = M[S_G + 2].v[0][0];
    double ahi = M[S_G + 2].v[0][1];
    double blo, bhi;
    _lin2(M[S_W1 + 2].v[0][0], M[S_W1 + 2].v[0][1], M[S_W2 + 2].v[0][0], M[S_W2 + 2].v[0][1],
          cp, sp, &blo, &bhi);
    double ik = fabs(kscale);  /* kscale = omega / kappa^2, omega = +-1 */
    double omega = kscale > 0.0 ? 1.0 : -1.0;
    double uu = ux * ux + uy * uy;
    double smin = INFINITY, s_ll = 0.0, s_hh = 0.0;
    for (int ia = 0; ia < 2; ia++) {
        double a = ia == 0 ? alo : ahi;
        for (int ib = 0; ib < 2; ib++) {
            double b = ib == 0 ? blo : bhi;
            double sg = _sig_ab(a, b, gy, uu, uy, IF, ik);
            if (!(sg > 0.0))
                return;
            smin = PYMIN(smin, sg);
            if (ia == 0 && ib == 0)
                s_ll = sg;
            if (ia == 1 && ib == 1)
                s_hh = sg;
        }
    }
    double q0 = uu * IF;
    double h0 = uy * gy * IF;
    double c0 = gy * gy * IF - 1.0;
    double d0 = h0 * h0 - q0 * c0;
    if (!(c0 < 0.0 && d0 > 0.0))
        return;
    double smax = -c0 / (h0 + sqrt(d0));
    double gu = uy * gy;
    if (!(gu + smin * uu > 0.0))
        return;
    double wmlo = PYMAX(alo + s_ll * blo, wq[2].v[0][0]);
    double wmhi = PYMIN(ahi + s_hh * bhi, wq[2].v[0][1]);
    if (ux != 0.0) {
        double t1 = wq[0].v[0][0] / ux;
        double t2 = wq[0].v[0][1] / ux;
        smin = PYMAX(smin, PYMIN(t1, t2));
        smax = PYMIN(smax, PYMAX(t1, t2));
    }
    if (!(smin <= smax && wmlo <= wmhi))
        return;
    double wulo = gu + smin * uu;
    double wuhi = gu + smax * uu;
    double qlo, qhi;
    _qf_range(-uu, uy * gy, 1.0 / IF - gy * gy, alo, ahi, blo, bhi, &qlo, &qhi);
    double dd0 = uu / IF - ux * ux * gy * gy;
    double dlo = dd0 + ik * qlo;
    if (!(dlo > 0.0))
        return;
    double dnlo = sqrt(dlo);
    double dnhi = sqrt(dd0 + ik * qhi);
    double cs = sign * (ux_t * uy - uy_t * ux);
    double p1, p2, p3, p4, glo, ghi;
    _imul(wulo, wuhi, omega * ah->v[0][0], omega * ah->v[0][1], &p1, &p2);
    _imul(wmlo, wmhi, cs, cs, &p3, &p4);
    _imul(p1 + p3, p2 + p4, 1.0 / dnhi, 1.0 / dnlo, &glo, &ghi);
    double idlo = 1.0 / dnhi;
    double idhi = 1.0 / dnlo;
    for (int i = 1; i < n - 1; i++) {
        double mlo, mhi, t1lo, t1hi, t2lo, t2hi, plo, phi_, a1lo, a1hi, a2lo, a2hi, rlo, rhi;
        _lin2(M[S_W1 + 2].v[i][0], M[S_W1 + 2].v[i][1], M[S_W2 + 2].v[i][0],
              M[S_W2 + 2].v[i][1], cp, sp, &mlo, &mhi);  /* u_m's row */
        double gmlo = M[S_G + 2].v[i][0];
        double gmhi = M[S_G + 2].v[i][1];
        _imul(smin, smax, mlo, mhi, &qlo, &qhi);
        qlo += gmlo;  /* q_i = G_m,i + s u_m,i */
        qhi += gmhi;
        _imul(glo, ghi, qlo, qhi, &t1lo, &t1hi);
        _imul(wmlo, wmhi, omega * ah->v[i][0], omega * ah->v[i][1], &t2lo, &t2hi);
        _meet_row(sv, i, ik * (t1lo + t2lo), ik * (t1hi + t2hi));
        /* the same grouped by W_m (sound.py) */
        if (gmlo == gmhi && mlo == mhi)
            _quad_range(gu * gmlo, gu * mlo + uu * gmlo, uu * mlo, smin, smax, &plo, &phi_);
        else
            _imul(wulo, wuhi, qlo, qhi, &plo, &phi_);
        _imul(plo, phi_, omega * ah->v[0][0], omega * ah->v[0][1], &a1lo, &a1hi);
        _imul(a1lo, a1hi, idlo, idhi, &a1lo, &a1hi);
        _imul(qlo, qhi, idlo, idhi, &rlo, &rhi);
        _imul(rlo, rhi, cs, cs, &rlo, &rhi);
        if (omega > 0.0) {
            rlo += ah->v[i][0];
            rhi += ah->v[i][1];
        } else {
            rlo -= ah->v[i][1];
            rhi -= ah->v[i][0];
        }
        _imul(wmlo, wmhi, rlo, rhi, &a2lo, &a2hi);
        _meet_row(sv, i, ik * (a1lo + a2lo), ik * (a1hi + a2hi));
    }
}

static int _thr_test(const dual *A, const dual *M, const dual *wq, int64_t kd, double ps,
                     double kscale, double sign, double T, int n, const point_ctx *px,
                     double *ubp)
{
    const dual *e = &M[S_E];
    if (!(A->v[0][0] > T - SB_PI && A->v[0][1] < T + SB_PI))
        return 0;
    double th = sign * T;
    double ux = cos(th);
    double uy = sin(th);
    dual k, t1, t2, a, b, sv;
    d_scale(&wq[2], kscale, n, &k);
    /* a = sign cross(u_T, e), b = sign cross(u_T, W_xy), s = k a - b */
    d_scale(&e[1], sign * ux, n, &t1);
    d_scale(&e[0], sign * uy, n, &t2);
    d_sub(&t1, &t2, n, &a);
    d_scale(&wq[1], sign * ux, n, &t1);
    d_scale(&wq[0], sign * uy, n, &t2);
    d_sub(&t1, &t2, n, &b);
    d_mul(&k, &a, n, &t1);
    d_sub(&t1, &b, n, &sv);
    /* |d| <= dmax on the sub-box; then s <= sg < 0 gives sign * angle <= T + asin(sg / dmax) */
    double p1, p2, p3, p4;
    _imul(k.v[0][0], k.v[0][1], e[0].v[0][0], e[0].v[0][1], &p1, &p2);
    _imul(k.v[0][0], k.v[0][1], e[1].v[0][0], e[1].v[0][1], &p3, &p4);
    double xlo = p1 - wq[0].v[0][1], xhi = p2 - wq[0].v[0][0];
    double ylo = p3 - wq[1].v[0][1], yhi = p4 - wq[1].v[0][0];
    double dmax = hypot(PYMAX(fabs(xlo), fabs(xhi)), PYMAX(fabs(ylo), fabs(yhi)));
    if (sv.v[0][1] <= 0.0) {
        *ubp = _thr_bound(T, sv.v[0][1], dmax);
        return 1;
    }
    if (!(sv.v[n - 1][0] < 0.0) || px->nl < 0)  /* nl < 0: no axis sub-box to anchor in */
        return 0;
    _red_rows(M, kd, ps, sign, ux, uy, wq, &a, &sv, kscale, n);
    double zf[MAX_UNCERTAIN_DIMS];
    double slack = 0.0;
    for (int64_t i = 0; i < px->ndim; i++)
        zf[i] = px->zlo[i];
    for (int li = 0; li < px->nl; li++) {
        int64_t i = px->fmap[li];
        double g;
        zf[i] = _anchor(sv.v[li + 1][0], sv.v[li + 1][1], px->zlo[i], px->zhi[i], &g);
        slack += g;
    }
    double dx, dy;
    if (!point_end_vec(zf, kd, ps, px->phi, px->gx, px->gy, px->md, px->sp, &dx, &dy))
        return 0;
    double sf = sign * (ux * dy - uy * dx);
    if (!(sf + slack <= 0.0))
        return 0;
    *ubp = _thr_bound(T, sf + slack, dmax);
    return 1;
}

static void cand_angle(const dual *M, int64_t kd, double ps, int kw, double br, double omega,
                       double ik, double e_a, double sign, int n, int *flag, const dual *WC,
                       const dual *RC, const dual *LC, int cached, const point_ctx *px,
                       dual *restrict out, int *mode, int *hint, dual *wq)
{
    *mode = 0;
    *hint = -1;
    dual t1, t2;
    if (kd == C_ROOT || kd == C_SLIDE) {
        dual dxb, dyb;
        const dual *dx, *dy;
        if ((cached & 2) != 0 && kd == C_ROOT) {
            int ib = br > 0 ? 0 : 1;
            dx = &RC[2 * ib];
            dy = &RC[2 * ib + 1];
        } else {
            _cand_dir(M, kd, ps, kw, br, omega, ik, n, flag, &dxb, &dyb);
            dx = &dxb;
            dy = &dyb;
        }
        if (*flag != 0) {
            d_const(0.0, n, out);
            return;
        }
        int f1 = 0;
        dual A;
        _angle_at(dx, dy, e_a, sign, n, &f1, &A);
        if (kd == C_ROOT) {
            int f3 = 0;
            dual B, ex, ey, delta, c12;
            const dual *dl;
            if ((cached & 2) != 0) {
                root_angle(M, &LC[0], &LC[1], &LC[2], br, e_a, sign, n, &f3, &B);
                dl = &LC[2];
            } else {
                _root_line(M, n, &f3, &ex, &ey, &delta, &c12);
                root_angle(M, &ex, &ey, &delta, br, e_a, sign, n, &f3, &B);
                dl = &delta;
            }
            if (f3 == 0) {
                /* the rows also in their analytic form (sound.py) */
                if (f1 == 0)
                    d_meet(&A, &B, n, out);
                else
                    d_copy(&B, n, out);
                _root_rows(M, dl, br, sign, n, out);
                return;
            }
        }
        if (f1 == 0) {
            d_copy(&A, n, out);
            return;
        }
        *mode = 1;
        _angle_rect(dx, dy, e_a, sign, n, flag, out);
        return;
    }
    double cp = kd == C_END0 ? 1.0 : (kd == C_END1 ? 0.0 : cos(ps));
    double sn = kd == C_END0 ? 0.0 : (kd == C_END1 ? 1.0 : sin(ps));
    dual wxb, wyb, wmb;
    const dual *wx, *wy, *wm;
    if ((cached & 1) != 0 && kd == C_END0) {
        wx = &WC[0];
        wy = &WC[1];
        wm = &WC[2];
    } else if ((cached & 1) != 0 && kd == C_END1) {
        wx = &WC[3];
        wy = &WC[4];
        wm = &WC[5];
    } else {
        psi_W(M, cp, sn, ik, n, flag, &wxb, &wyb, &wmb);
        if (*flag == 0)
            _wm_tight(&wmb, kd, ps, px);
        wx = &wxb;
        wy = &wyb;
        wm = &wmb;
    }
    if (*flag != 0) {
        d_const(0.0, n, out);
        return;
    }
    /* the arc point's wrench, for the threshold test (_thr_test) */
    d_copy(wx, n, &wq[0]);
    d_copy(wy, n, &wq[1]);
    d_copy(wm, n, &wq[2]);
    dual k;
    d_scale(wm, omega * ik, n, &k);
    if (!(k.v[0][1] > 0.0)) {
        *mode = 2;
        d_const(-1e300, n, out);
        return;
    }
    if (!(k.v[0][0] > 0.0)) {
        /* Straddles the admissibility switch W_m = 0: bound only the admissible part, k >= 0.
         * For fixed e and W the direction of k e - W turns monotonically with k (a point moving
         * on a line), so its extremes over k in [0, k_hi] are at the two ends. */
        int hnt = 0;
        double best = -1.0;
        for (int i = 1; i < n - 1; i++) {
            double a0 = fabs(k.v[i][0]), a1 = fabs(k.v[i][1]);
            double w = PYMAX(a0, a1);
            if (w > best) {
                best = w;
                hnt = i - 1;
            }
        }
        dual ka, kb, B;
        d_const(0.0, n, &ka);
        d_const(k.v[0][1], n, &kb);
        /* anchor: the centre's W direction (k = 0 end) */
        double ax = -wx->v[n - 1][0];
        double ay = -wy->v[n - 1][0];
        double nrm = hypot(ax, ay);
        if (!(nrm > 0.0)) {
            *flag = 1;
            *mode = 0;
            *hint = hnt;
            d_const(0.0, n, out);
            return;
        }
        ax /= nrm;
        ay /= nrm;
        double th_a = e_a + k_wrap(atan2(ay, ax) - e_a);
        dual ddx, ddy;
        /* A = _angle_any(d_sub(d_mul(ka, M[S_E]), wx), d_sub(d_mul(ka, M[S_E + 1]), wy), ...) */
        d_mul(&ka, &M[S_E], n, &t1);
        d_sub(&t1, wx, n, &ddx);
        d_mul(&ka, &M[S_E + 1], n, &t1);
        d_sub(&t1, wy, n, &ddy);
        _angle_any(&ddx, &ddy, ax, ay, th_a, e_a, sign, n, flag, out);
        /* B likewise with kb */
        d_mul(&kb, &M[S_E], n, &t1);
        d_sub(&t1, wx, n, &ddx);
        d_mul(&kb, &M[S_E + 1], n, &t1);
        d_sub(&t1, wy, n, &ddy);
        _angle_any(&ddx, &ddy, ax, ay, th_a, e_a, sign, n, flag, &B);
        out->v[0][0] = PYMIN(out->v[0][0], B.v[0][0]);
        out->v[0][1] = PYMAX(out->v[0][1], B.v[0][1]);
        *mode = 1;
        *hint = hnt;
        return;
    }
    dual dx, dy;
    /* dx = d_sub(d_mul(k, M[S_E]), wx); dy = d_sub(d_mul(k, M[S_E + 1]), wy) */
    d_mul(&k, &M[S_E], n, &t1);
    d_sub(&t1, wx, n, &dx);
    d_mul(&k, &M[S_E + 1], n, &t1);
    d_sub(&t1, wy, n, &dy);
    double ax = dx.v[n - 1][0];
    double ay = dy.v[n - 1][0];
    double nrm = hypot(ax, ay);
    if (!(nrm > 0.0)) {
        *flag = 1;
        d_const(0.0, n, out);
        return;
    }
    ax /= nrm;
    ay /= nrm;
    double th_a = e_a + k_wrap(atan2(ay, ax) - e_a);
    int f1 = 0;
    dual A, B, iw, vx, vy;
    angle_dual(&dx, &dy, ax, ay, th_a, sign, n, &f1, &A);
    /* the same direction without cancellation: v = e - kappa^2 omega W_xy / W_m */
    int f2 = 0;
    /* iw = d_scale(d_recip(wm, f2), omega / ik) */
    d_recip(wm, n, &f2, &t1);
    d_scale(&t1, omega / ik, n, &iw);
    /* vx = d_sub(M[S_E], d_mul(wx, iw)); vy = d_sub(M[S_E + 1], d_mul(wy, iw)) */
    d_mul(wx, &iw, n, &t1);
    d_sub(&M[S_E], &t1, n, &vx);
    d_mul(wy, &iw, n, &t1);
    d_sub(&M[S_E + 1], &t1, n, &vy);
    angle_dual(&vx, &vy, ax, ay, th_a, sign, n, &f2, &B);
    if (f1 != 0 && f2 != 0) {
        *mode = 1;
        _angle_rect(&dx, &dy, e_a, sign, n, flag, out);
        return;
    }
    if (f1 != 0) {
        _turn_rows(&B, &k, M, wx, wy, &dx, &dy, sign, n, out);
        return;
    }
    if (f2 != 0) {
        _turn_rows(&A, &k, M, wx, wy, &dx, &dy, sign, n, out);
        return;
    }
    d_meet(&A, &B, n, &t2);
    _turn_rows(&t2, &k, M, wx, wy, &dx, &dy, sign, n, out);
}

/* Branch (+-1) of the W_m = 0 line's intersection that lies on the arc at the centre. */
static int _centre_branch(const dual *M, int n)
{
    int c = n - 1;
    double f1x = M[S_W1].v[c][0];
    double f1y = M[S_W1 + 1].v[c][0];
    double w1m = M[S_W1 + 2].v[c][0];
    double f2x = M[S_W2].v[c][0];
    double f2y = M[S_W2 + 1].v[c][0];
    double w2m = M[S_W2 + 2].v[c][0];
    double gy = M[S_G + 1].v[c][0];
    double gm = M[S_G + 2].v[c][0];
    double ux = w2m * f1x - w1m * f2x;
    double uy = w2m * f1y - w1m * f2y;
    double nu = hypot(ux, uy);
    double ex = ux / nu;
    double ey = uy / nu;
    double c12 = f1x * f2y - f1y * f2x;
    double delta = (ux * gy - gm * c12) / nu;
    double m2 = PYMAX(1.0 / M[S_IF].v[c][0] - delta * delta, 0.0);
    double best = -1e300;
    int out = 1;
    for (int ib = 0; ib < 2; ib++) {
        double br = ib == 0 ? 1.0 : -1.0;
        double mu = br * sqrt(m2);
        double wx = mu * ex - delta * ey;
        double wy = mu * ey + delta * ex;
        double px = wx;
        double py = wy - gy;
        double t1 = (px * f2y - py * f2x) / c12;
        double t2 = (f1x * py - f1y * px) / c12;
        double sc = PYMIN(t1, t2);
        if (sc > best) {
            best = sc;
            out = ib == 0 ? 1 : -1;
        }
    }
    return out;
}

/* Certify over the sub-box that every point's cone is one admissible piece (MECHANICS 5) and
 * return ok, with g0_pos, g1_pos, g0_neg, g1_neg, br: end admissibility signs certified, and the
 * branch of the W_m = 0 line that can meet the arc (0: none can). Fills the caches WC (W_x, W_y,
 * W_m at psi = 0 and pi/2) and RC (-W_xy at the two root branches), and LC (ex, ey, delta). */
static int _topology(const dual *M, int64_t kind, double omega, double ik, int kw, int n,
                     int *flag, dual *WC, dual *RC, dual *LC, const point_ctx *px, int *g0p_,
                     int *g1p_, int *g0n_, int *g1n_, int *br_)
{
    (void)kw;
    *g0p_ = 0;
    *g1p_ = 0;
    *g0n_ = 0;
    *g1n_ = 0;
    *br_ = 0;
    const dual *cc = &M[S_CC];  /* _gravity_c(M, ik, flag) */
    if (!(cc->v[0][1] < 0.0) || *flag != 0)
        return 0;
    dual t1, t2;
    if (kind == K_KIND_SLIDE1) {
        dual dx, dy, g, cr;
        psi_point(M, 1.0, 0.0, omega, ik, n, flag, &dx, &dy, &g);
        /* cr = d_sub(d_mul(dx, M[S_T + 1]), d_mul(dy, M[S_T])) */
        d_mul(&dx, &M[S_T + 1], n, &t1);
        d_mul(&dy, &M[S_T], n, &t2);
        d_sub(&t1, &t2, n, &cr);
        int ok = *flag == 0 && g.v[0][0] > 0.0 && (cr.v[0][0] > 0.0 || cr.v[0][1] < 0.0);
        *g0p_ = 1;
        return ok;
    }
    if (!(M[S_VT].v[0][0] > 0.0 && M[S_VT + 1].v[0][0] > 0.0))
        return 0;
    psi_W(M, 1.0, 0.0, ik, n, flag, &WC[0], &WC[1], &WC[2]);
    psi_W(M, 0.0, 1.0, ik, n, flag, &WC[3], &WC[4], &WC[5]);
    if (*flag != 0)
        return 0;
    /* the ends' admissibility signs from W_m's value enclosures, met with exact corner values
     * where they contain 0 (the candidates reuse these enclosures) */
    _wm_tight(&WC[2], C_END0, 0.0, px);
    _wm_tight(&WC[5], C_END1, 0.0, px);
    dual g0, g1;
    d_scale(&WC[2], omega, n, &g0);
    d_scale(&WC[5], omega, n, &g1);
    int g0p = g0.v[0][0] > 0.0;
    int g1p = g1.v[0][0] > 0.0;
    int g0n = g0.v[0][1] < 0.0;
    int g1n = g1.v[0][1] < 0.0;
    *g0p_ = g0p;
    *g1p_ = g1p;
    *g0n_ = g0n;
    *g1n_ = g1n;
    if (!(g0p || g1p))
        return 0;
    if ((g0p && g1n) || (g0n && g1p)) {
        /* Ends of certified opposite admissibility: W_m is linear in t and a line meets the
         * ellipse at most twice, so exactly one crossing lies on the arc, at every z of Z. It is
         * a simple crossing, so the line meets the limit surface twice and the branches stay
         * distinct; the on-arc one is continuous on Z, hence the same branch throughout. Take it
         * from the centre values. */
        *br_ = _centre_branch(M, n);
        return 1;
    }
    /* at most one crossing of W_m = 0 on the arc: one branch of the line never meets t >= 0 */
    dual c12, disc;
    _root_line(M, n, flag, &LC[0], &LC[1], &LC[2], &c12);
    if (*flag != 0)
        return 0;
    const dual *ex = &LC[0], *ey = &LC[1], *delta = &LC[2];
    /* disc = d_sub(d_recip(M[S_IF], flag), d_sq(delta)) */
    d_recip(&M[S_IF], n, flag, &t1);
    d_sq(delta, n, &t2);
    d_sub(&t1, &t2, n, &disc);
    if (disc.v[0][1] < 0.0)
        return 1;  /* the line misses the limit surface */
    if (!(disc.v[0][0] > 0.0))
        return 0;
    int off[2];
    root_common rc;  /* the part of root_from_line common to both branches, once */
    _root_common(M, ex, ey, delta, &c12, n, flag, &rc);
    for (int ib = 0; ib < 2; ib++) {
        double br = ib == 0 ? 1.0 : -1.0;
        dual rt1, rt2;
        /* root_from_line(M, ex, ey, delta, c12, br, flag) */
        _root_branch(M, ex, ey, &rc, br, n, &RC[2 * ib], &RC[2 * ib + 1], &rt1, &rt2);
        off[ib] = rt1.v[0][1] < 0.0 || rt2.v[0][1] < 0.0;
    }
    if (*flag != 0)
        return 0;
    if (off[0] && off[1])
        return 1;
    if (off[0]) {
        *br_ = -1;
        return 1;
    }
    if (off[1]) {
        *br_ = 1;
        return 1;
    }
    return 0;
}


/* np.argsort(a) as numba compiles it (quicksort, numba/misc/quicksort.py: median-of-three
 * partitions, insertion sort below 16 items, floats compared with NaN last), so that ties of
 * the vertex values order exactly as in the numba kernel. R (n) receives the indices. */
#define QS_SMALL 15
#define QS_MAX_STACK 100

static void _qs_insertion(const double *A, int64_t *R, int64_t low, int64_t high)
{
    if (high <= low)
        return;
    for (int64_t i = low + 1; i < high + 1; i++) {
        int64_t k = R[i];
        double v = A[k];
        int64_t j = i;
        while (j > low && lt_floats(v, A[R[j - 1]])) {
            R[j] = R[j - 1];
            j -= 1;
        }
        R[j] = k;
    }
}

static int64_t _qs_partition(const double *A, int64_t *R, int64_t low, int64_t high)
{
    int64_t t;
    int64_t mid = (low + high) >> 1;
    /* median of three {low, middle, high} */
    if (lt_floats(A[R[mid]], A[R[low]])) {
        t = R[low]; R[low] = R[mid]; R[mid] = t;
    }
    if (lt_floats(A[R[high]], A[R[mid]])) {
        t = R[high]; R[high] = R[mid]; R[mid] = t;
    }
    if (lt_floats(A[R[mid]], A[R[low]])) {
        t = R[low]; R[low] = R[mid]; R[mid] = t;
    }
    double pivot = A[R[mid]];
    /* temporarily stash the pivot at the end */
    t = R[high]; R[high] = R[mid]; R[mid] = t;
    int64_t i = low;
    int64_t j = high - 1;
    for (;;) {
        while (i < high && lt_floats(A[R[i]], pivot))
            i += 1;
        while (j >= low && lt_floats(pivot, A[R[j]]))
            j -= 1;
        if (i >= j)
            break;
        t = R[i]; R[i] = R[j]; R[j] = t;
        i += 1;
        j -= 1;
    }
    /* put the pivot back in its final place */
    t = R[i]; R[i] = R[high]; R[high] = t;
    return i;
}

static void _argsort(const double *A, int64_t n, int64_t *R)
{
    for (int64_t i = 0; i < n; i++)
        R[i] = i;
    if (n < 2)
        return;
    int64_t slo[QS_MAX_STACK], shi[QS_MAX_STACK];
    slo[0] = 0;
    shi[0] = n - 1;
    int ns = 1;
    while (ns > 0) {
        ns -= 1;
        int64_t low = slo[ns], high = shi[ns];
        /* partition until it becomes more efficient to do an insertion sort */
        while (high - low >= QS_SMALL) {
            if (ns >= QS_MAX_STACK)
                abort();  /* numba asserts n < MAX_STACK; unreachable for 2^10 items */
            int64_t i = _qs_partition(A, R, low, high);
            /* push the largest partition on the stack */
            if (high - i > i - low) {
                if (high > i) {
                    slo[ns] = i + 1;
                    shi[ns] = high;
                    ns += 1;
                }
                high = i - 1;
            } else {
                if (i > low) {
                    slo[ns] = low;
                    shi[ns] = i - 1;
                    ns += 1;
                }
                low = i + 1;
            }
        }
        _qs_insertion(A, R, low, high);
    }
}

/* A better lower bound of max f: sample the box edges through the worst vertex (the failures
 * of the vertex rule are interior extremes along one parameter, MECHANICS 7), at nsamp - 1
 * interior points each. Only improves pruning; soundness does not depend on it. fv (nfv) the
 * vertex values. */
static double line_search(int side, double ref, double L, const double *fv, int64_t nfv,
                          int nsamp, double phi, double gx, double gy, const k_mode *md,
                          const k_sound *sp)
{
    int64_t ndim = sp->ndim;
    double sign = side == 0 ? 1.0 : -1.0;
    double negfv[NBOX_MAX];
    int64_t order[NBOX_MAX];
    for (int64_t i = 0; i < nfv; i++)
        negfv[i] = -fv[i];
    _argsort(negfv, nfv, order);
    double pc[8] = {0.0};
    double z[MAX_UNCERTAIN_DIMS];
    int64_t nr = nfv < 1 ? nfv : 1;
    for (int64_t r = 0; r < nr; r++) {
        int64_t iv = order[r];
        for (int64_t j = 0; j < ndim; j++) {
            for (int64_t k = 0; k < ndim; k++)
                z[k] = ((iv >> (ndim - 1 - k)) & 1) ? 1.0 : -1.0;
            for (int m = 1; m < nsamp; m++) {
                z[j] = -1.0 + 2.0 * (double)m / (double)nsamp;
                point_cone(z, phi, gx, gy, md, sp, pc);
                if (pc[6] == K_OK) {
                    double lu = ref + k_wrap(pc[0] - ref);
                    double e = side == 0 ? lu : lu + (pc[1] - pc[0]);
                    if (sign * e > L)
                        L = sign * e;
                }
            }
        }
    }
    return L;
}

/* Certified upper bound of f = lo (side 0) or -hi (side 1) over the box, unwrapped near ref.
 * Returns the result code, *bound the bound (or the status as a float, as sound.py). stats (4):
 * boxes, interval evaluations, pruned, budget hit. blo, bhi: the box stack, (budget + 2, ndim). */
/* The root box is the same for both edges: side 0 stores its centre cone, model and topology
 * certificate here (valid = 1), side 1 takes them (sound.py: rootpc, rootM, rootC, rooti). */
typedef struct {
    int valid, flag, kw, topo_ok, g0p, g1p, g0n, g1n, br, cmask;
    double pc[8];
    dual M[NSLOT_ALL];
    dual WC[6], RC[4], LC[3];
} root_cache;

/* An evaluated point's cone is split (not certifiable: R_UNCERTIFIED) or empty (R_EMPTY, its
 * status in *bound); the search ends with its box count. */
static int _cone_failed(const double *pc, int64_t boxes, int64_t *stats, double *bound)
{
    stats[0] += boxes;
    *bound = pc[6];
    return pc[6] == K_SPLIT ? R_UNCERTIFIED : R_EMPTY;
}

/* The caches of _topology (np.zeros in sound.py). */
static void _zero_caches(dual *WC, dual *RC, dual *LC, int n)
{
    for (int q = 0; q < 6; q++)
        d_const(0.0, n, &WC[q]);
    for (int q = 0; q < 4; q++)
        d_const(0.0, n, &RC[q]);
    for (int q = 0; q < 3; q++)
        d_const(0.0, n, &LC[q]);
}

/* sound.py pt with the sub-box [zlo, zhi] and its free dimensions fmap[:nl] (nl < 0: a rotated
 * sub-box, whose corners are not those of [zlo, zhi]). */
static void _point_ctx_init(point_ctx *px, const double *zlo, const double *zhi,
                            const int64_t *fmap, int nl, double phi, double gx, double gy,
                            const k_mode *md, const k_sound *sp)
{
    px->zlo = zlo;
    px->zhi = zhi;
    px->fmap = fmap;
    px->nl = nl;
    px->ndim = sp->ndim;
    px->phi = phi;
    px->gx = gx;
    px->gy = gy;
    px->md = md;
    px->sp = sp;
}

/* A face's pinned dimensions (loc[j] < 0) folded into the base values base0m, the free ones
 * renumbered to their local index loc[j] in bdimm (sound.py _fold_pinned). */
static void _fold_pinned(const k_sound *sp, const double *zlo, const int64_t *loc,
                         double *base0m, int64_t *bdimm)
{
    for (int64_t k = 0; k < sp->nb; k++) {
        int64_t j = sp->bdim[k];
        if (j < 0)
            continue;
        if (loc[j] >= 0) {
            base0m[k] = sp->base0[k];
            bdimm[k] = loc[j];
        } else {
            base0m[k] = sp->base0[k] + sp->bhw[k] * zlo[j];
            bdimm[k] = -1;
        }
    }
}

/* The incumbent *L (f units, sound.py _edge_at) raised by the exact edge at the box point z,
 * skipped at a box vertex (its cone is a vertex cone, its edge already in L0 <= L). Returns 0
 * when z's cone is not OK (its status in pc[6]), else 1; pc (8) holds z's cone. */
static inline int _edge_at(const double *z, int64_t ndim, int side, double ref, double *L,
                           double phi, double gx, double gy, const k_mode *md,
                           const k_sound *sp, double *pc)
{
    int at_vertex = 1;
    for (int64_t i = 0; i < ndim; i++) {
        if (fabs(z[i]) != 1.0)
            at_vertex = 0;
    }
    if (at_vertex)
        return 1;
    point_cone(z, phi, gx, gy, md, sp, pc);
    if (pc[6] != K_OK)
        return 0;
    double lf = ref + k_wrap(pc[0] - ref);
    double ef = side == 0 ? lf : lf + (pc[1] - pc[0]);
    double sign = side == 0 ? 1.0 : -1.0;
    if (sign * ef > *L)
        *L = sign * ef;
    return 1;
}

/* Bound the candidate pk (arc psi pp, branch pe) over a face [zlo, zhi] in coordinates turned to
 * its gradient (sound.py _face_rot): returns 1 certified (*u the largest bound of a pruned
 * sub-box, hlo/hhi rows 0..*nh-1 the axis boxes handed back) or 0 gave up; *boxes its sub-boxes,
 * *Lp raised by the exact edges it evaluated on the face. */
static int _face_rot(const dual *A, int side, double ref, double *Lp, double tol, int64_t budget,
                     int64_t pk, double pp, double pe, const double *zlo, const double *zhi,
                     double phi, double gx, double gy, const k_mode *md, const k_sound *sp,
                     int64_t *stats, double *hlo, double *hhi, double *u, int64_t *boxes_out,
                     int64_t *nh_out)
{
    double L = *Lp;
    int64_t ndim = sp->ndim;
    double ik = 1.0 / (sp->kappa * sp->kappa);
    double omega = md->omega;
    double sign = side == 0 ? 1.0 : -1.0;
    int64_t fmap[MAX_UNCERTAIN_DIMS], loc[MAX_UNCERTAIN_DIMS];
    int nl = 0;
    *u = 0.0;
    *boxes_out = 0;
    *nh_out = 0;
    for (int64_t i = 0; i < ndim; i++) {
        loc[i] = -1;
        if (zhi[i] > zlo[i]) {
            fmap[nl] = i;
            loc[i] = nl;
            nl += 1;
        }
    }
    int n = nl + 2;
    /* the gradient direction in z units (row l is d/du = d/dz * r) */
    double r[MAX_UNCERTAIN_DIMS], y0[MAX_UNCERTAIN_DIMS], v[MAX_UNCERTAIN_DIMS];
    double gn = 0.0;
    for (int li = 0; li < nl; li++) {
        int64_t i = fmap[li];
        r[li] = 0.5 * (zhi[i] - zlo[i]);
        y0[li] = 0.5 * (zlo[i] + zhi[i]);
        v[li] = 0.5 * (A->v[i + 1][0] + A->v[i + 1][1]) / r[li];
        gn += v[li] * v[li];
    }
    gn = sqrt(gn);
    if (!(gn > 0.0))
        return 0;
    for (int li = 0; li < nl; li++)
        v[li] /= gn;
    /* Householder: Q = I - 2 h h^T / h^T h, h = v + sgn(v_0) e_0 */
    double Q[MAX_UNCERTAIN_DIMS][MAX_UNCERTAIN_DIMS], h[MAX_UNCERTAIN_DIMS];
    for (int li = 0; li < nl; li++)
        h[li] = v[li];
    h[0] += v[0] >= 0.0 ? 1.0 : -1.0;
    double hh = 0.0;
    for (int li = 0; li < nl; li++)
        hh += h[li] * h[li];
    for (int a = 0; a < nl; a++) {
        for (int b = 0; b < nl; b++)
            Q[a][b] = (a == b ? 1.0 : 0.0) - 2.0 * h[a] * h[b] / hh;
    }
    double rad[MAX_UNCERTAIN_DIMS];
    for (int m = 0; m < nl; m++)
        rad[m] = 0.0;
    for (int li = 0; li < nl; li++) {
        for (int m = 0; m < nl; m++)
            rad[m] += fabs(Q[li][m]) * r[li];
    }
    int64_t nb = sp->nb;
    double base0m[NB_MAX];
    int64_t bdimm[NB_MAX];
    memcpy(base0m, sp->base0, sizeof(double) * (size_t)nb);
    memcpy(bdimm, sp->bdim, sizeof(int64_t) * (size_t)nb);
    _fold_pinned(sp, zlo, loc, base0m, bdimm);
    k_sound spm = *sp;
    spm.base0 = base0m;
    spm.bdim = bdimm;
    spm.ndim = nl;
    point_ctx pctx;  /* nl = -1: no corner bounds of W_m in a rotated sub-box */
    _point_ctx_init(&pctx, zlo, zhi, fmap, -1, phi, gx, gy, md, sp);
    double ulo[ROT_BUDGET + 2][MAX_UNCERTAIN_DIMS], uhi[ROT_BUDGET + 2][MAX_UNCERTAIN_DIMS];
    /* start from the two halves of the parallelepiped along the gradient */
    for (int li = 0; li < nl; li++) {
        ulo[0][li] = -1.0;
        uhi[0][li] = 1.0;
        ulo[1][li] = -1.0;
        uhi[1][li] = 1.0;
    }
    uhi[0][0] = 0.0;
    ulo[1][0] = 0.0;
    int64_t top = 2;
    double rot[MAX_UNCERTAIN_DIMS * MAX_UNCERTAIN_DIMS];
    double yc[MAX_UNCERTAIN_DIMS], ext[MAX_UNCERTAIN_DIMS], z[MAX_UNCERTAIN_DIMS];
    double dum[MAX_UNCERTAIN_DIMS] = {0.0};
    double lo[MAX_UNCERTAIN_DIMS], hi[MAX_UNCERTAIN_DIMS], ua[MAX_UNCERTAIN_DIMS];
    dual M[NSLOT_ALL], WC[6], RC[4], LC[3], B, Wq[3];
    _zero_caches(WC, RC, LC, n);
    double U = -1e300;
    int64_t boxes = 0;
    int64_t nh = 0;
    double T = L + tol;
    if (budget > ROT_BUDGET)
        budget = ROT_BUDGET;
    while (top > 0) {
        top -= 1;
        boxes += 1;
        *boxes_out = boxes;
        if (boxes > budget)
            return 0;
        memcpy(lo, ulo[top], sizeof(double) * (size_t)nl);
        memcpy(hi, uhi[top], sizeof(double) * (size_t)nl);
        /* image: y = y0 + Q diag(rad) (c + diag(w) u'), u' in [-1, 1] */
        int miss = 0;
        for (int a = 0; a < nl; a++) {
            yc[a] = y0[a];
            ext[a] = 0.0;
            for (int m = 0; m < nl; m++) {
                double cm = 0.5 * (lo[m] + hi[m]);
                double wm = 0.5 * (hi[m] - lo[m]);
                yc[a] += Q[a][m] * rad[m] * cm;
                rot[a * MAX_UNCERTAIN_DIMS + m] = Q[a][m] * rad[m] * wm;
                ext[a] += fabs(rot[a * MAX_UNCERTAIN_DIMS + m]);
            }
            int64_t i = fmap[a];
            if (yc[a] - ext[a] > zhi[i] || yc[a] + ext[a] < zlo[i])
                miss = 1;
        }
        if (miss)
            continue;
        int flag = 0;
        model(phi, gx, gy, md, &spm, dum, dum, &flag, pk == C_ROOT, rot, yc, M);
        stats[1] += 1;
        if (flag != 0)
            return 0;
        int amode, hint;
        cand_angle(M, pk, pp, 1, 0.0, omega, ik, pe, sign, n, &flag, WC, RC, LC, 0, &pctx, &B,
                   &amode, &hint, Wq);
        stats[1] += 1;
        /* an enclosure that failed or holds only values (a straddling W_m) gives up, as does a
         * centre direction 90 deg or more from the face's branch anchor: the branch argument
         * needs both (sound.py) */
        if (flag != 0 || amode != 0)
            return 0;
        double th_c = sign * B.v[n - 1][0];
        if (!(fabs(th_c - pe) < 0.5 * SB_PI))
            return 0;
        double ub;
        int split;
        double slack = 0.0;
        double best = -1.0;
        split = -1;
        for (int m = 0; m < nl; m++) {
            double g;
            ua[m] = _anchor(B.v[m + 1][0], B.v[m + 1][1], lo[m], hi[m], &g);
            slack += g;
            double a0 = fabs(B.v[m + 1][0]), a1 = fabs(B.v[m + 1][1]);
            double w = PYMAX(a0, a1);
            if (w > best) {
                best = w;
                split = m;
            }
        }
        int inside = 1;
        for (int64_t i = 0; i < ndim; i++)
            z[i] = zlo[i];
        for (int a = 0; a < nl; a++) {
            double ya = y0[a];
            for (int m = 0; m < nl; m++)
                ya += Q[a][m] * rad[m] * ua[m];
            int64_t i = fmap[a];
            z[i] = ya;
            if (ya < zlo[i] || ya > zhi[i])
                inside = 0;
        }
        double af = point_candidate(z, pk, pp, 0.0, phi, gx, gy, md, sp);
        if (!isfinite(af))
            return 0;
        double vf = sign * (th_c + k_wrap(af - th_c));
        if (vf > L) {
            /* f <= c: the exact edge at the face point nearest the anchor may raise L */
            for (int a = 0; a < nl; a++) {
                int64_t i = fmap[a];
                z[i] = PYMIN(PYMAX(z[i], zlo[i]), zhi[i]);
            }
            double pc[8] = {0.0};
            if (!_edge_at(z, ndim, side, ref, &L, phi, gx, gy, md, sp, pc))
                return 0;
            *Lp = L;
            T = L + tol;
        }
        if (inside && vf > T)
            return 0;  /* a better incumbent on the face: the axis search finds it */
        ub = PYMIN(B.v[0][1], vf + slack);
        if (ub > T) {
            /* the bound over the part within the face: with d_m = (u_m(z) - ua_m) / w_m,
             * c(z) <= vf + sum_m max(B_m,lo d_m, B_m,hi d_m), a convex function of z, so
             * its largest value over the face clipped to the image's bounding box (a
             * superset) is at one of that box's corners */
            double ubc = -1e300;
            for (int t = 0; t < (1 << nl); t++) {
                double val = vf;
                for (int m = 0; m < nl; m++) {
                    double um = 0.0;
                    for (int a = 0; a < nl; a++) {
                        int64_t i = fmap[a];
                        double ya = ((t >> a) & 1) ? PYMIN(zhi[i], yc[a] + ext[a])
                                                   : PYMAX(zlo[i], yc[a] - ext[a]);
                        um += Q[a][m] * (ya - y0[a]);
                    }
                    double dm = (um / rad[m] - ua[m]) / (0.5 * (hi[m] - lo[m]));
                    double p0 = B.v[m + 1][0] * dm, p1 = B.v[m + 1][1] * dm;
                    val += PYMAX(p0, p1);
                }
                if (val > ubc)
                    ubc = val;
            }
            if (ubc < ub)
                ub = ubc;
        }
        double emax = 0.0;
        for (int a = 0; a < nl; a++)
            emax = PYMAX(emax, ext[a]);
        if (!inside && vf > T && ub > T && emax > ROT_EXT) {
            /* split the u dimension of the largest extent: the part near the boundary
             * shrinks until it can be handed back */
            double wbest = -1.0;
            for (int m = 0; m < nl; m++) {
                if (rad[m] * (hi[m] - lo[m]) > wbest) {
                    wbest = rad[m] * (hi[m] - lo[m]);
                    split = m;
                }
            }
        } else if (!inside && vf > T && ub > T) {
            if (nh >= ROT_HAND)
                return 0;
            for (int64_t i = 0; i < ndim; i++) {
                hlo[nh * ndim + i] = zlo[i];
                hhi[nh * ndim + i] = zhi[i];
            }
            for (int a = 0; a < nl; a++) {
                int64_t i = fmap[a];
                hlo[nh * ndim + i] = PYMAX(zlo[i], yc[a] - ext[a]);
                hhi[nh * ndim + i] = PYMIN(zhi[i], yc[a] + ext[a]);
            }
            nh += 1;
            continue;
        }
        if (ub <= T) {
            if (ub > U)
                U = ub;
            continue;
        }
        if (split < 0 || hi[split] - lo[split] < 1e-9 || top + 2 > budget)
            return 0;
        double mid = 0.5 * (lo[split] + hi[split]);
        memcpy(ulo[top], lo, sizeof(double) * (size_t)nl);
        memcpy(uhi[top], hi, sizeof(double) * (size_t)nl);
        uhi[top][split] = mid;
        memcpy(ulo[top + 1], lo, sizeof(double) * (size_t)nl);
        memcpy(uhi[top + 1], hi, sizeof(double) * (size_t)nl);
        ulo[top + 1][split] = mid;
        top += 2;
    }
    *u = U;
    *nh_out = nh;
    return 1;
}

static int edge_bound(int side, double ref, double L0, double phi, double gx, double gy,
                      const k_mode *md, const k_sound *sp, const double *fv, int64_t nfv,
                      int64_t *stats, double *blo, double *bhi, int64_t *pin_k, double *pin_p,
                      double *pin_e, int64_t *prot, root_cache *root, double *bound)
{
    int64_t ndim = sp->ndim;
    int64_t budget = sp->budget;
    double tol = sp->tol;
    double kappa = sp->kappa;
    double omega = md->omega;
    int64_t kind = md->kind;
    int n = (int)ndim + 2;
    double ik = 1.0 / (kappa * kappa);
    double sign = side == 0 ? 1.0 : -1.0;
    int64_t top = 0;
    for (int64_t i = 0; i < ndim; i++) {
        blo[i] = -1.0;
        bhi[i] = 1.0;
    }
    top = 1;
    /* a box reduced to the worst face of its monotone dimensions carries the candidate whose
     * monotonicity allowed it (kind, psi), -1: none (docs/robust-cones.md, monotone faces) */
    int64_t *pink = pin_k;
    double *pinp = pin_p;
    double *pine = pin_e;  /* the unwrapped edge at the centre of the non-face box it came from */
    pink[0] = -1;
    pinp[0] = 0.0;
    pine[0] = 0.0;
    /* per box 1 when a rotated search of its face gave up (its sub-faces do not retry) */
    prot[0] = 0;
    double hlo[ROT_HAND * MAX_UNCERTAIN_DIMS], hhi[ROT_HAND * MAX_UNCERTAIN_DIMS];
    dual Ar;
    double L = L0;
    double U = -1e300;
    double pc[8] = {0.0};
    int flag = 0;
    int64_t boxes = 0;
    double zlo[MAX_UNCERTAIN_DIMS], zhi[MAX_UNCERTAIN_DIMS];
    double zc[MAX_UNCERTAIN_DIMS], zf[MAX_UNCERTAIN_DIMS], zf2[MAX_UNCERTAIN_DIMS];
    double gmax[MAX_UNCERTAIN_DIMS];
    int mono[MAX_UNCERTAIN_DIMS];
    dual WC[6], RC[4], LC[3];
    _zero_caches(WC, RC, LC, n);
    dual M[NSLOT_ALL];
    dual A, Aout, Wq[3];
    /* a face's pinned dimensions have zero derivative rows throughout: the duals leave them
     * out (rows of the free dimensions fmap[:nl] only, the pinned ones folded into base0m) */
    int64_t nb = sp->nb;
    double base0m[NB_MAX];
    int64_t bdimm[NB_MAX];
    memcpy(base0m, sp->base0, sizeof(double) * (size_t)nb);
    memcpy(bdimm, sp->bdim, sizeof(int64_t) * (size_t)nb);
    k_sound spm = *sp;
    spm.base0 = base0m;
    spm.bdim = bdimm;
    int64_t fmap[MAX_UNCERTAIN_DIMS], loc[MAX_UNCERTAIN_DIMS];
    double zlom[MAX_UNCERTAIN_DIMS], zhim[MAX_UNCERTAIN_DIMS];
    point_ctx pctx;  /* sound.py: pt, with the sub-box and its free dimensions */
    _point_ctx_init(&pctx, zlo, zhi, fmap, (int)ndim, phi, gx, gy, md, sp);
    while (top > 0) {
        top -= 1;
        memcpy(zlo, blo + top * ndim, sizeof(double) * ndim);
        memcpy(zhi, bhi + top * ndim, sizeof(double) * ndim);
        int64_t pk = pink[top];
        double pp = pinp[top];
        double pe = pine[top];
        int64_t pr = prot[top];
        int can_rot = 0;
        int reduce = 0;
        int64_t rk = -1;
        double rp = 0.0;
        boxes += 1;
        if (boxes > budget) {
            stats[0] += boxes;
            stats[3] += 1;
            *bound = 0.0;
            return R_UNCERTIFIED;
        }
        for (int64_t i = 0; i < ndim; i++)
            zc[i] = 0.5 * (zlo[i] + zhi[i]);
        int shared = boxes == 1 && root->valid == 1;  /* side 1's root box: side 0's results */
        /* a face (pk >= 0) needs no exact cone at its centre: its cover is its box's candidate
         * and its branch comes from that box (pe) (sound.py) */
        if (shared) {
            memcpy(pc, root->pc, sizeof(pc));
        } else if (pk < 0) {
            point_cone(zc, phi, gx, gy, md, sp, pc);
            if (boxes == 1)
                memcpy(root->pc, pc, sizeof(pc));
        }
        if (pk < 0 && pc[6] != K_OK)
            return _cone_failed(pc, boxes, stats, bound);
        int64_t split_dim = -1;
        double ub = 1e300;
        int64_t kd = -1;
        double ps = 0.0;
        double e_a;
        if (pk >= 0) {
            e_a = pe;
        } else {
            double lo_u = ref + k_wrap(pc[0] - ref);
            double hi_u = lo_u + (pc[1] - pc[0]);
            e_a = side == 0 ? lo_u : hi_u;
            double fa = sign * e_a;
            if (fa > L)
                L = fa;
            kd = (int64_t)pc[2 + 2 * side];
            ps = pc[3 + 2 * side];
        }
        int nl, kw, g0p, g1p, g0n, g1n, br, topo_ok, cmask;
        if (shared) {
            memcpy(M, root->M, sizeof(M));
            nl = (int)ndim;
            for (int64_t i = 0; i < ndim; i++)
                fmap[i] = i;  /* the root box: every dimension free */
            pctx.nl = nl;
            memcpy(WC, root->WC, sizeof(WC));
            memcpy(RC, root->RC, sizeof(RC));
            memcpy(LC, root->LC, sizeof(LC));
            flag = root->flag;
            kw = root->kw;
            topo_ok = root->topo_ok;
            g0p = root->g0p;
            g1p = root->g1p;
            g0n = root->g0n;
            g1n = root->g1n;
            br = root->br;
            cmask = root->cmask;
        } else {
            flag = 0;
            nl = 0;
            for (int64_t i = 0; i < ndim; i++) {
                if (zhi[i] > zlo[i]) {
                    fmap[nl] = i;
                    loc[i] = nl;
                    nl += 1;
                } else {
                    loc[i] = -1;
                }
            }
            pctx.nl = nl;
            if (nl < ndim) {
                _fold_pinned(sp, zlo, loc, base0m, bdimm);
                for (int li = 0; li < nl; li++) {
                    zlom[li] = zlo[fmap[li]];
                    zhim[li] = zhi[fmap[li]];
                }
                spm.ndim = nl;
                model(phi, gx, gy, md, &spm, zlom, zhim, &flag, pk < 0 || pk == C_ROOT, NULL,
                      NULL, M);
            } else {
                model(phi, gx, gy, md, sp, zlo, zhi, &flag, pk < 0 || pk == C_ROOT, NULL, NULL,
                      M);
            }
            stats[1] += 1;
            /* the ray whose moment reaches the W_m = 0 line (the larger at the centre) */
            double w1m = 0.5 * (M[S_W1 + 2].v[0][0] + M[S_W1 + 2].v[0][1]);
            double w2m = 0.5 * (M[S_W2 + 2].v[0][0] + M[S_W2 + 2].v[0][1]);
            kw = fabs(w1m) >= fabs(w2m) ? 1 : 2;
            /* a face carrying its box's candidate bounds that candidate, not f: only the
             * W_m = 0 point, whose branch the certificate fixes, needs it again (sound.py) */
            g0p = 0, g1p = 0, g0n = 0, g1n = 0, br = 0;
            topo_ok = 1;
            /* which caches _topology filled: 1 the arc ends, 2 the W_m = 0 line and points */
            cmask = 0;
            if (pk < 0 || pk == C_ROOT) {
                topo_ok = _topology(M, kind, omega, ik, kw, nl + 2, &flag, WC, RC, LC, &pctx,
                                    &g0p, &g1p, &g0n, &g1n, &br);
                if (kind != K_KIND_SLIDE1)
                    cmask = ((g0p && g1n) || (g0n && g1p)) ? 1 : 3;
            }
            if (boxes == 1) {
                memcpy(root->M, M, sizeof(M));
                memcpy(root->WC, WC, sizeof(WC));
                memcpy(root->RC, RC, sizeof(RC));
                memcpy(root->LC, LC, sizeof(LC));
                root->valid = 1;
                root->flag = flag;
                root->kw = kw;
                root->topo_ok = topo_ok;
                root->g0p = g0p;
                root->g1p = g1p;
                root->g0n = g0n;
                root->g1n = g1n;
                root->br = br;
                root->cmask = cmask;
            }
        }
        int nm = nl + 2;  /* rows of the model's duals */
        if (topo_ok && flag == 0) {
            /* candidate set J covering every point of the sub-box */
            int nj = 0;
            int64_t jk[2] = {0, 0};
            double jp[2] = {0.0, 0.0};
            int good = 1;
            if (pk >= 0) {
                jk[0] = pk;  /* the candidate that bounds the box this face came from */
                jp[0] = pp;
                nj = 1;
            } else if (kind == K_KIND_SLIDE1) {
                jk[0] = kd;
                jp[0] = 0.0;
                nj = 1;
            } else if (kd == C_END0 || kd == C_END1) {
                int gp = kd == C_END0 ? g0p : g1p;
                int go = kd == C_END0 ? g1p : g0p;
                jk[0] = kd;
                jp[0] = ps;
                nj = 1;
                if (!gp) {
                    if (go && br != 0) {
                        jk[1] = C_ROOT;
                        jp[1] = 0.0;
                        nj = 2;
                    } else {
                        good = 0;
                    }
                }
            } else if (kd == C_ROOT) {
                if (br == 0) {
                    good = 0;
                } else {
                    jk[0] = C_ROOT;
                    jp[0] = 0.0;
                    nj = 1;
                    if (!((g0p && g1n) || (g0n && g1p))) {
                        /* one end uncertain: where it is admissible it is a candidate */
                        if (g1p)
                            jk[1] = C_END0;
                        else
                            jk[1] = C_END1;
                        jp[1] = g1p ? 0.0 : 0.5 * SB_PI;
                        nj = 2;
                    }
                }
            } else {  /* tangent */
                dual tdx, tdy, gt;
                psi_point(M, cos(ps), sin(ps), omega, ik, nm, &flag, &tdx, &tdy, &gt);
                if (flag != 0 || !(gt.v[0][0] > 0.0))
                    good = 0;
                jk[0] = C_TAN;
                jp[0] = ps;
                nj = 1;
            }
            if (good) {
                /* an interval-certified bound per candidate (mean value form on the face
                 * selected by the certified derivative signs) */
                ub = -1e300;
                double best_w = -1.0;
                for (int q = 0; q < nj; q++) {
                    int64_t kq = jk[q];
                    int amode, hint;
                    cand_angle(M, kq, jp[q], kw, br, omega, ik, e_a, sign, nm, &flag, WC, RC,
                               LC, cmask, &pctx, nl < ndim ? &Aout : &A, &amode, &hint, Wq);
                    if (flag != 0) {
                        good = 0;
                        break;
                    }
                    stats[1] += 1;
                    if (nl < ndim) {  /* the rows of the pinned dimensions back, as zeros */
                        for (int i = 0; i < n; i++) {
                            A.v[i][0] = 0.0;
                            A.v[i][1] = 0.0;
                        }
                        A.v[0][0] = Aout.v[0][0];
                        A.v[0][1] = Aout.v[0][1];
                        A.v[n - 1][0] = Aout.v[nl + 1][0];
                        A.v[n - 1][1] = Aout.v[nl + 1][1];
                        for (int li = 0; li < nl; li++) {
                            A.v[fmap[li] + 1][0] = Aout.v[li + 1][0];
                            A.v[fmap[li] + 1][1] = Aout.v[li + 1][1];
                        }
                        if (hint >= 0)
                            hint = (int)fmap[hint];
                    }
                    if (amode == 2) {
                        if (pk >= 0) {
                            good = 0;  /* admissible on the face (it was on its box) */
                            break;
                        }
                        continue;  /* inadmissible on the whole sub-box: not needed */
                    }
                    int arc = kq == C_END0 || kq == C_END1 || kq == C_TAN;
                    double ut;
                    if (amode == 1 && arc && A.v[0][1] > L + tol &&
                        _thr_test(&A, M, Wq, kq, jp[q], omega * ik, sign, L + tol, nm,
                                  &pctx, &ut)) {
                        ub = PYMAX(ub, ut);  /* settled: no need to shrink W_m's range */
                        continue;
                    }
                    if (amode == 1) {
                        ub = PYMAX(ub, A.v[0][1]);  /* value enclosure over the admissible part */
                        if (hint >= 0 && zhi[hint] - zlo[hint] > 1e-6 && best_w < 1e6) {
                            best_w = 1e6;
                            split_dim = hint;  /* shrink the range of W_m first */
                        }
                        continue;
                    }
                    double th_c = sign * A.v[n - 1][0];  /* the candidate's angle at the centre */
                    if (pk >= 0 && nl >= ROT_MIN_FREE && pr == 0 && kq != C_ROOT &&
                        kq != C_SLIDE) {
                        can_rot = 1;  /* an arc point's candidate on a face: rotatable */
                        Ar = A;
                    }
                    /* face point: certified monotone dims at their worst face */
                    double slack = 0.0;
                    for (int64_t i = 0; i < ndim; i++) {
                        double glo = A.v[i + 1][0];
                        double ghi = A.v[i + 1][1];
                        mono[i] = (glo > 0.0 || ghi < 0.0) && zhi[i] > zlo[i];
                        zf[i] = _anchor(glo, ghi, zlo[i], zhi[i], &gmax[i]);
                        slack += gmax[i];
                    }
                    for (int64_t i = 0; i < ndim; i++) {
                        double a0 = fabs(A.v[i + 1][0]), a1 = fabs(A.v[i + 1][1]);
                        double w = PYMAX(a0, a1);
                        if (w > best_w && zhi[i] > zlo[i]) {
                            best_w = w;
                            split_dim = i;
                        }
                    }
                    /* the candidate at the anchor point, on the branch of the centre (within
                     * 90 deg of the centre's direction, certified above) */
                    double af = point_candidate(zf, kq, jp[q], br, phi, gx, gy, md, sp);
                    if (!isfinite(af)) {
                        good = 0;
                        break;
                    }
                    double vf = sign * (th_c + k_wrap(af - th_c));
                    double ubq = PYMIN(A.v[0][1], vf + slack);
                    /* one free dimension: bound it from both of its faces, with the exact
                     * values there and the derivative interval [-qn, pn] (two lines) */
                    int nfree = 0;
                    int64_t ifree = -1;
                    int any_mono = 0;
                    for (int64_t i = 0; i < ndim; i++) {
                        if (!(A.v[i + 1][0] > 0.0 || A.v[i + 1][1] < 0.0) && zhi[i] > zlo[i]) {
                            nfree += 1;
                            ifree = i;
                        }
                        any_mono |= mono[i];
                    }
                    if (nj == 1 && any_mono) {
                        reduce = 1;  /* the one candidate bounds f and is monotone there */
                        rk = kq;
                        rp = jp[q];
                    }
                    if (nfree == 1) {
                        memcpy(zf2, zf, sizeof(double) * ndim);
                        zf2[ifree] = zlo[ifree];
                        double am = point_candidate(zf2, kq, jp[q], br, phi, gx, gy, md, sp);
                        zf2[ifree] = zhi[ifree];
                        double ap = point_candidate(zf2, kq, jp[q], br, phi, gx, gy, md, sp);
                        if (isfinite(am) && isfinite(ap)) {
                            double va = sign * (th_c + k_wrap(am - th_c));
                            double vb = sign * (th_c + k_wrap(ap - th_c));
                            double pn = PYMAX(A.v[ifree + 1][1], 0.0);   /* f' <= pn (per unit u) */
                            double qn = PYMAX(-A.v[ifree + 1][0], 0.0);  /* f' >= -qn */
                            double us;
                            if (pn + qn > 0.0)
                                us = (vb - va + qn - pn) / (pn + qn);
                            else
                                us = 0.0;
                            double two;
                            if (us >= 1.0)
                                two = va + 2.0 * pn;
                            else if (us <= -1.0)
                                two = vb + 2.0 * qn;
                            else
                                two = va + pn * (us + 1.0);
                            double mab = PYMAX(va, vb);
                            two = PYMAX(two, mab);
                            ubq = PYMIN(ubq, two);
                        }
                    }
                    if (arc && ubq > L + tol &&
                        _thr_test(&A, M, Wq, kq, jp[q], omega * ik, sign, L + tol, nm,
                                  &pctx, &ut))
                        ubq = ut;
                    if (ubq > ub)
                        ub = ubq;
                    /* the exact edge at the face point improves the lower bound; with one
                     * candidate, f <= c on the box, so f(zf) <= vf: no better unless vf > L */
                    if (nj == 1 && !(vf > L))
                        continue;
                    if (!_edge_at(zf, ndim, side, ref, &L, phi, gx, gy, md, sp, pc))
                        return _cone_failed(pc, boxes, stats, bound);
                }
                if (!good || ub < -1e299)
                    ub = 1e300;
            }
        }
        /* the first box neither prunes nor reduces: a better incumbent (sound.py) */
        if (boxes == 1 && !reduce && ub > L + tol && nfv > 0)
            L = line_search(side, ref, L, fv, nfv, 3, phi, gx, gy, md, sp);
        if (ub <= L + tol) {
            if (ub > U)
                U = ub;
            stats[2] += 1;
            continue;
        }
        if (can_rot && !reduce) {
            /* a face the first-order bound does not settle: bisect it in coordinates turned to
             * its gradient (sound.py), else in its own axes */
            double ru;
            int64_t rb, nh;
            int rok = _face_rot(&Ar, side, ref, &L, tol, ROT_BUDGET, pk, pp, e_a, zlo, zhi, phi,
                                gx, gy, md, sp, stats, hlo, hhi, &ru, &rb, &nh);
            boxes += rb;
            if (rok == 1 && top + nh <= budget) {
                if (ru > U)
                    U = ru;
                stats[2] += 1;
                for (int64_t ih = 0; ih < nh; ih++) {  /* the parts near the face's boundary */
                    memcpy(blo + top * ndim, hlo + ih * ndim, sizeof(double) * ndim);
                    memcpy(bhi + top * ndim, hhi + ih * ndim, sizeof(double) * ndim);
                    pink[top] = pk;
                    pinp[top] = pp;
                    pine[top] = e_a;
                    prot[top] = 1;
                    top += 1;
                }
                continue;
            }
            pr = 1;
        }
        if (reduce) {
            /* monotone reduction: f <= c (the one candidate) on the box and c is monotone in
             * the dimensions `mono`, so max f <= max c over the face where they sit at their
             * worst bound; go on with that face and c alone */
            if (top + 1 > budget) {
                stats[0] += boxes;
                stats[3] += 1;
                *bound = 0.0;
                return R_UNCERTIFIED;
            }
            memcpy(blo + top * ndim, zlo, sizeof(double) * ndim);
            memcpy(bhi + top * ndim, zhi, sizeof(double) * ndim);
            for (int64_t i = 0; i < ndim; i++) {
                if (mono[i]) {
                    blo[top * ndim + i] = zf[i];
                    bhi[top * ndim + i] = zf[i];
                }
            }
            pink[top] = rk;
            pinp[top] = rp;
            pine[top] = e_a;
            prot[top] = pr;
            top += 1;
            continue;
        }
        /* subdivide */
        if (split_dim >= 0 && zhi[split_dim] - zlo[split_dim] < 1e-6)
            split_dim = -1;
        if (split_dim < 0) {
            double w = -1.0;
            for (int64_t i = 0; i < ndim; i++) {
                if (zhi[i] - zlo[i] > w) {
                    w = zhi[i] - zlo[i];
                    split_dim = i;
                }
            }
        }
        if (zhi[split_dim] - zlo[split_dim] < 1e-9 || top + 2 > budget) {
            stats[0] += boxes;
            stats[3] += 1;
            *bound = 0.0;
            return R_UNCERTIFIED;
        }
        double mid = 0.5 * (zlo[split_dim] + zhi[split_dim]);
        memcpy(blo + top * ndim, zlo, sizeof(double) * ndim);
        memcpy(bhi + top * ndim, zhi, sizeof(double) * ndim);
        bhi[top * ndim + split_dim] = mid;
        memcpy(blo + (top + 1) * ndim, zlo, sizeof(double) * ndim);
        memcpy(bhi + (top + 1) * ndim, zhi, sizeof(double) * ndim);
        blo[(top + 1) * ndim + split_dim] = mid;
        pink[top] = pk;
        pinp[top] = pp;
        pink[top + 1] = pk;
        pinp[top + 1] = pp;
        pine[top] = e_a;
        pine[top + 1] = e_a;
        prot[top] = pr;
        prot[top + 1] = pr;
        top += 2;
    }
    stats[0] += boxes;
    *bound = U;
    return R_OK;
}

/* Vertex cones (paper eq. 13) and then each edge's certified worst case over the box.
 *
 * Returns the code (R_OK, R_EMPTY: an interior point has an empty cone, *st says why;
 * R_UNCERTIFIED: out of budget or a two-piece cone in the box, returned as empty); out[0],
 * out[1] = lo, hi and *st a kernel status (OK, or why a vertex cone is empty). */
int k_sound_batch(double phi, double gx, double gy, const k_mode *md, const k_batch *b,
                  double *lo, double *hi, int64_t *status, const k_sound *sp, int64_t *stats,
                  double *out, int64_t *st)
{
    double vlo, vhi;
    int64_t split;
    int vst = k_robust_batch(phi, gx, gy, md, b, lo, hi, status, &vlo, &vhi, &split);
    if (vst != K_OK) {
        out[0] = NAN;
        out[1] = NAN;
        *st = vst;
        return R_OK;
    }
    if (split) {
        out[0] = NAN;
        out[1] = NAN;
        *st = K_SPLIT;
        return R_UNCERTIFIED;
    }
    int64_t ndim = sp->ndim;
    if (ndim == 0) {
        out[0] = vlo;
        out[1] = vhi;
        *st = K_OK;
        return R_OK;
    }
    double ref = 0.5 * (vlo + vhi);
    double L0 = -1e300;
    double L1 = -1e300;
    int64_t n = b->m;
    double fv0[NBOX_MAX], fv1[NBOX_MAX];
    for (int64_t i = 0; i < n; i++) {
        double lu = ref + k_wrap(lo[i] - ref);
        double hu = lu + (hi[i] - lo[i]);
        fv0[i] = lu;
        fv1[i] = -hu;
        L0 = PYMAX(L0, lu);
        L1 = PYMAX(L1, -hu);
    }
    /* the box stack of edge_bound: (budget + 2, ndim) lower and upper corners, and per box the
     * candidate a monotone reduction pinned */
    int64_t rows = sp->budget + 2;
    /* one allocation: the corners (rows, ndim) x 2, the pinned candidates' psi, branch anchor
     * and kind, and the rotated-search flag (rows) */
    double *blo = malloc(sizeof(double) * (size_t)(rows * ndim * 2 + 2 * rows)
                         + sizeof(int64_t) * (size_t)(2 * rows));
    if (blo == NULL) {
        out[0] = NAN;
        out[1] = NAN;
        *st = K_OK;
        stats[3] += 1;
        return R_UNCERTIFIED;  /* no memory for the search: not certified (empty, to stay sound) */
    }
    double *bhi = blo + rows * ndim;
    double *pin_p = bhi + rows * ndim;
    double *pin_e = pin_p + rows;
    int64_t *pin_k = (int64_t *)(pin_e + rows);
    int64_t *prot = pin_k + rows;
    double u0, u1;
    root_cache root;
    root.valid = 0;
    int code = edge_bound(0, ref, L0, phi, gx, gy, md, sp, fv0, n, stats, blo, bhi, pin_k, pin_p,
                          pin_e, prot, &root, &u0);
    if (code != R_OK) {
        free(blo);
        out[0] = NAN;
        out[1] = NAN;
        *st = code == R_EMPTY ? (int64_t)u0 : K_OK;
        return code;
    }
    code = edge_bound(1, ref, L1, phi, gx, gy, md, sp, fv1, n, stats, blo, bhi, pin_k, pin_p,
                      pin_e, prot, &root, &u1);
    free(blo);
    if (code != R_OK) {
        out[0] = NAN;
        out[1] = NAN;
        *st = code == R_EMPTY ? (int64_t)u1 : K_OK;
        return code;
    }
    /* never wider than the vertex intersection (which the bounds already imply, up to rounding) */
    double w = ref + k_wrap(vlo - ref);
    out[0] = PYMAX(u0, w);
    double w2 = ref + k_wrap(vlo - ref) + (vhi - vlo);
    out[1] = PYMIN(-u1, w2);
    *st = K_OK;
    return R_OK;
}
