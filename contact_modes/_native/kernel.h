/* Closed-form motion-cone kernel in C: a line-by-line port of contact_modes/_kernel.py
 * (MECHANICS sections 3-5), compiled at install time and called through ctypes
 * (contact_modes/native.py). Same operations in the same order as the Python source, no
 * fused multiply-add (-ffp-contract=off), so results match the Python/numba kernels bit for bit.
 *
 * Arrays are C-contiguous, row-major float64 (double) or int64 (int64_t), as numpy gives them.
 */
#ifndef RRT_INHAND_KERNEL_H
#define RRT_INHAND_KERNEL_H

#include <stdint.h>

/* status codes (_kernel.py) */
#define K_OK 0
#define K_EMPTY 1
#define K_CANNOT_HOLD 2
#define K_CONTRADICTION 3
#define K_DEGENERATE 4
#define K_SPLIT 5
#define K_NO_COMMON 6

#define K_KIND_NONE 0
#define K_KIND_STICK 1
#define K_KIND_SLIDE2 2
#define K_KIND_SLIDE1 3

/* Python's min(a, b) / max(a, b) for two floats: the first argument unless the second is
 * strictly smaller / larger (so ties and NaN behave as in the Python source) */
#define PYMIN(a, b) ((b) < (a) ? (b) : (a))
#define PYMAX(a, b) ((b) > (a) ? (b) : (a))

#define K_PI 3.141592653589793         /* math.pi (-std=c99 has no M_PI) */
#define K_TWO_PI 6.283185307179586      /* contact_modes.constants.TWO_PI = 2 * math.pi */
#define K_G_ACC 9.81                    /* contact_modes.constants.GRAVITY (check the value) */

/* An encoded contact mode (cones.EncodedMode): arrays of length >= 2 (one row per contact). */
typedef struct {
    int64_t kind;
    double omega;               /* +1 or -1 */
    const int64_t *ctype;       /* 0 vertex on a surface, 1 corner on a face */
    const int64_t *cidx;        /* vertex index, or face index (edge k -> k+1) */
    const int64_t *eidx;        /* surface index, or corner index */
    const double *along;        /* corner contact: distance along the face from vertex k */
    const double *slide;        /* -1, 0, +1 per contact */
    const double *snormal;      /* (n, 2) surface inward normals */
} k_mode;

/* Model parameters at m points of the box (cones.ParamBatch), row-major:
 * grasp_off (m,2), com (m,2), mass (m), verts (m,nv,2), surf_mu (m,ns_stride),
 * corner_mu (m,nc_stride), tau (m,3). ns_stride = surf_mu.shape[1] (>= 1), likewise nc. */
typedef struct {
    int64_t m, nv, ns_stride, nc_stride;
    const double *grasp_off, *com, *mass, *verts, *surf_mu, *corner_mu, *tau;
} k_batch;

double k_wrap(double a);                     /* _wrap: into (-pi, pi] */
double k_mod2pi(double a);                   /* _mod2pi: into [0, 2 pi) */
/* _trig_roots: roots of a + b cos th + c sin th = 0; returns n (0 or 2), roots in r1, r2 */
int k_trig_roots(double a, double b, double c, double *r1, double *r2);

/* contact_geometry: out[5] = rx, ry, nx, ny, mu of contact j. verts (nv, 2). */
void k_contact_geometry(int64_t j, double phi, double gx, double gy, const k_mode *md,
                        const double *verts, int64_t nv, const double *surf_mu,
                        const double *corner_mu, double *out);

/* loads: L (4,3) rows G, w1, w2, e; returns a status code */
int k_loads(double phi, double gx, double gy, const k_mode *md, const double *com, double mass,
            const double *verts, int64_t nv, const double *surf_mu, const double *corner_mu,
            double *L);

int k_arc_setup(const double *G, const double *w1, const double *w2, const double *tau,
                double *arc /* (10) */);
void k_direction_ellipse(const double *G, const double *w1, const double *w2, const double *e,
                         const double *tau, const double *arc, double *dell /* (12) */);
/* seg_range: res (4) = lo, hi (unwrapped) and the th of the min and of the max */
void k_seg_range(const double *dell, double a, double b, double *res /* (4) */);
int k_admissible_pieces(const double *arc, const double *dell, double *pieces /* (2,2) */);
/* cone_from_loads (work scratch is internal) */
int k_cone_from_loads(const double *L, const double *tau, double *res /* (2) */);
int k_cone_slide1(const double *L, const double *tau, double tx, double ty, double sl,
                  double *res /* (2) */);

/* cones_batch: fills lo, hi (m), status (m) */
void k_cones_batch(double phi, double gx, double gy, const k_mode *md, const k_batch *b,
                   double *lo, double *hi, int64_t *status);
/* intersect_batch: returns the status; *a, *b the arc (NaN when not OK), *split 0/1 */
int k_intersect_batch(int64_t n, const double *lo, const double *hi, const int64_t *status,
                      double *a, double *b, int64_t *split);
/* robust_batch = cones_batch then intersect_batch */
int k_robust_batch(double phi, double gx, double gy, const k_mode *md, const k_batch *b,
                   double *lo, double *hi, int64_t *status, double *a, double *bb,
                   int64_t *split);

/* ---- the sound robust cone (contact_modes/sound.py, sound.c) ---- */

/* Extra arguments of sound.sound_batch: fingers, kappa, base layout (base0, bdim, bhw of
 * length nb = 7 + 2 nv + ns + nc), counts, box dimensions, tolerance (rad), budget. */
typedef struct {
    double fingers, kappa;
    const double *base0;
    const int64_t *bdim;
    const double *bhw;
    int64_t nb, nv, ns, nc, ndim;
    double tol;
    int64_t budget;
} k_sound;

/* sound_batch over the vertex batch b (2^ndim rows; lo, hi, status its scratch of length m).
 * Returns the result code (R_OK 0, R_EMPTY 1, R_UNCERTIFIED 2); out[0], out[1] = lo, hi and
 * *st the kernel status, exactly as sound.sound_batch returns (lo, hi, status, code).
 * stats (4) accumulates boxes, interval evaluations, pruned, budget hit. */
int k_sound_batch(double phi, double gx, double gy, const k_mode *md, const k_batch *b,
                  double *lo, double *hi, int64_t *status, const k_sound *sp, int64_t *stats,
                  double *out, int64_t *st);

#endif
