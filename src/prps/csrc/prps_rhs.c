/* The hand-written part of the C backend: dx/dt = f(t, x; mode) for one state or a batch.

   Every force and mass model is generated (prps_generated/models.c, from codegen/models.py), as
   are the kinematics (kinematics.c, one kernel per chart combination) and Eq. 3's products
   (kane.c). What is here, the same as in the NumPy driver (prps/model.py): the table lookups
   (atmosphere grid or table, wind profile), the phase logic (the canopy's size after line
   stretch, prps/inflation.py), the L D L^T solve of Eq. 3, the vector lanes and the threads.

   prps/fastrhs.py compiles one translation unit: the generated params.h, kinematics.c, kane.c
   and models.c, then this file. The parameters arrive as the generated table's doubles P (enum
   PRPS_P_*) and flags F (PRPS_F_*), with the atmosphere's and the wind's tables.
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#define NQ 12
#define NX 24
#define NMS PRPS_MASS_FLIGHT_SIZE
#define NLOADS PRPS_LOADS_FLIGHT_SIZE

enum { ATM_CONSTANT = 0, ATM_GRID = 1, ATM_TABLE = 2 };
enum { ST_OK = 0, ST_SINGULAR_MASS = 1 };
enum { KIND_FLIGHT = 0, KIND_BAGGED = 1, KIND_SNATCH = 2 };
enum { REP_FLIGHT = 0, REP_DEPLOY = 1, REP_GIVEN = 2 };

const char *prps_rhs_table(void) { return PRPS_TABLE_SHA256; }
int prps_rhs_nparams(void) { return PRPS_N_PARAMS; }
int prps_rhs_nflags(void) { return PRPS_N_FLAGS; }

typedef struct {
    const double *P;
    const long *F;
    const double *atm;
    const double *wind;
} prps_ctx;

/* A mode (prps/mode.py) as the driver sees it: which kernels, and when the lines stretched. */
typedef struct {
    int kind, rep, chart;
    double t_stretch; /* inf before line stretch */
} prps_mode;

/* ---- atmosphere (atmosphere.py's scalar paths) --------------------------------------------- */
static void grid_cubic(const double *cells, long n, double u, double *F, double *dF)
{
    if (u >= 0.0) {
        if (u < (double)n) {
            long i = (long)u;
            double t = u - (double)i;
            const double *c = cells + 4 * i;
            *F = c[0] + t * (c[1] + t * (c[2] + t * c[3]));
            *dF = c[1] + t * (2.0 * c[2] + 3.0 * t * c[3]);
            return;
        }
        const double *c = cells + 4 * (n - 1);
        double s = c[1] + 2.0 * c[2] + 3.0 * c[3];
        *F = c[0] + c[1] + c[2] + c[3] + s * (u - (double)n);
        *dF = s;
        return;
    }
    if (u != u) {
        *F = *dF = u;
        return;
    }
    *F = cells[0] + cells[1] * u;
    *dF = cells[1];
}

static long table_index(const double *hl, long rows, double h) /* bisect_right - 1, clamped */
{
    long lo = 0, hi = rows;
    while (lo < hi) {
        long mid = (lo + hi) / 2;
        if (h < hl[mid]) hi = mid; else lo = mid + 1;
    }
    long i = lo - 1;
    if (i < 0) return 0;
    return i > rows - 2 ? rows - 2 : i;
}

/* density and its first and second derivatives in altitude (d1, d2 may be NULL) */
static double density(const prps_ctx *c, double h, double *d1, double *d2)
{
    const double *P = c->P;
    long kind = c->F[PRPS_F_ATM_KIND], n = c->F[PRPS_F_ATM_N];
    if (kind == ATM_GRID) {
        double r = P[PRPS_P_ATM_RADIUS], inv = P[PRPS_P_ATM_INV_DH];
        double q = r / (r + h);
        double u = (P[PRPS_P_ATM_KR] * h / (r + h) - P[PRPS_P_ATM_H0]) * inv;
        double F, dF, d2F = 0.0;
        grid_cubic(c->atm, n, u, &F, &dF);
        double rh = exp(F);
        if (d1) {
            if (u >= 0.0 && u < (double)n) {
                long i = (long)u;
                const double *cc = c->atm + 4 * i;
                d2F = 2.0 * cc[2] + 6.0 * cc[3] * (u - (double)i);
            }
            double dHdh = P[PRPS_P_ATM_GRAVITY_RATIO] * q * q;
            double Fh = dF * inv * dHdh, g = inv * dHdh;
            double Fhh = d2F * (g * g) + dF * inv * (-2.0 * dHdh / (r + h));
            *d1 = rh * Fh;
            *d2 = rh * (Fh * Fh + Fhh);
        }
        return rh;
    }
    if (kind == ATM_TABLE) {
        const double *hl = c->atm, *lnrho = c->atm + n, *s = c->atm + 2 * n;
        long i = table_index(hl, n, h);
        double rh = exp(lnrho[i] + s[i] * (h - hl[i]));
        if (d1) {
            *d1 = rh * s[i];
            *d2 = rh * s[i] * s[i];
        }
        return rh;
    }
    if (d1) *d1 = *d2 = 0.0;
    return P[PRPS_P_RHO_CONSTANT];
}

/* ---- wind (wind.py: numpy.interp of east and north, then into N) ---------------------------- */
static double interp(double x, const double *xp, const double *fp, long n, long j)
{
    if (x != x) return x;
    if (x < xp[0]) return fp[0];
    if (x >= xp[n - 1]) return fp[n - 1];
    if (xp[j] == x) return fp[j];
    double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    double r = slope * (x - xp[j]) + fp[j];
    if (r != r) {
        r = slope * (x - xp[j + 1]) + fp[j + 1];
        if (r != r && fp[j] == fp[j + 1]) r = fp[j];
    }
    return r;
}

static void wind(const prps_ctx *c, double h, double *w)
{
    long n = c->F[PRPS_F_WIND_N];
    double e = 0.0, no = 0.0;
    if (n > 0) {
        const double *xp = c->wind;
        long lo = 0, hi = n - 1; /* xp[lo] <= h < xp[hi] */
        while (hi - lo > 1) {
            long mid = (lo + hi) / 2;
            if (h < xp[mid]) hi = mid; else lo = mid;
        }
        e = interp(h, xp, c->wind + n, n, lo);
        no = interp(h, xp, c->wind + 2 * n, n, lo);
    }
    double cs = c->P[PRPS_P_WIND_COS], sn = c->P[PRPS_P_WIND_SIN];
    w[0] = 0.0;
    w[1] = e * cs - no * sn;
    w[2] = no * cs + e * sn;
}

/* ---- L D L^T of Eq. 3's 12 x 12 matrix -------------------------------------------------------- */
/* Omega^T [I] Omega + V^T [m] V is symmetric positive definite (masses > 0, inertias positive
   definite, Omega and V of full rank), for which the factorization without pivoting is backward
   stable (Golub and Van Loan, Matrix Computations, 4th ed., Secs. 4.1-4.2). L (unit lower)
   overwrites A's strict lower triangle; invd[i] = 1 / D[i]. Returns 1 on a pivot D[i] <= 0 (a
   singular matrix); a NaN pivot goes on, so that NaN states give NaN. */
static int ldl12(double *A, double *invd)
{
    double W[NQ * NQ]; /* W[i][k] = L[i][k] D[k] */
#pragma GCC unroll 12
    for (int i = 0; i < NQ; ++i) {
        double *ri = A + i * NQ, *wi = W + i * NQ;
#pragma GCC unroll 12
        for (int j = 0; j < i; ++j) {
            const double *rj = A + j * NQ;
            double s = ri[j];
            for (int k = 0; k < j; ++k) s -= wi[k] * rj[k];
            wi[j] = s;
            ri[j] = s * invd[j];
        }
        double d = ri[i];
        for (int k = 0; k < i; ++k) d -= wi[k] * ri[k];
        if (d <= 0.0) return 1;
        invd[i] = 1.0 / d;
    }
    return 0;
}

static void ldl12_solve(const double *L, const double *invd, double *x)
{
    for (int i = 1; i < NQ; ++i) {
        double s = x[i];
        for (int k = 0; k < i; ++k) s -= L[i * NQ + k] * x[k];
        x[i] = s;
    }
    for (int i = 0; i < NQ; ++i) x[i] *= invd[i];
    for (int i = NQ - 1; i >= 0; --i) {
        double xi = x[i];
        for (int k = 0; k < i; ++k) x[k] -= L[i * NQ + k] * xi;
    }
}

/* ---- stage timing (benchmarks only: a build with -DPRPS_PROFILE, run on one thread) --------- */
#ifdef PRPS_PROFILE
#include <time.h>
enum { PROF_MASS, PROF_KIN, PROF_MATRIX, PROF_FACTOR, PROF_LOADS, PROF_SOLVE, PROF_N };
static double prof_acc[PROF_N];
static long prof_states;
static double prof_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}
#define PROF_START(n) double prof_t0 = prof_now(), prof_t1; prof_states += (n)
#define PROF_MARK(k) (prof_t1 = prof_now(), prof_acc[k] += prof_t1 - prof_t0, prof_t0 = prof_t1)
/* out[0..5]: seconds per state in each stage (the clock's own cost taken off), out[6]: states. */
void prps_rhs_profile(double *out)
{
    double t0 = prof_now(), t1 = t0;
    for (int i = 0; i < 100000; ++i) t1 = prof_now();
    double per_mark = (t1 - t0) / 100000.0;
    for (int k = 0; k < PROF_N; ++k) {
        double v = prof_states ? prof_acc[k] / (double)prof_states - per_mark : 0.0;
        out[k] = v > 0.0 ? v : 0.0;
        prof_acc[k] = 0.0;
    }
    out[PROF_N] = (double)prof_states;
    prof_states = 0;
}
#else
#define PROF_START(n)
#define PROF_MARK(k)
#endif

/* ---- one state ------------------------------------------------------------------------------- */
/* The state's masses (the generated mass kernel), kinematics parameters, and Eq. 3's inertias. */
typedef struct {
    double ms[NMS], kp[PRPS_KIN_NP], inertia[27], inertia_rate[27], mass[3], mass_rate[3];
} mstate;

static void mass_stage(const prps_ctx *c, const prps_mode *md, const double *size, const double *x,
                       mstate *s)
{
    const double *P = c->P;
    double rho[3];
    if (c->F[PRPS_F_RHO_VARIES]) {
        rho[0] = density(c, x[8] + P[PRPS_P_DENSITY_HEIGHT], rho + 1, rho + 2);
    } else {
        rho[0] = P[PRPS_P_RHO_FROZEN], rho[1] = rho[2] = 0.0;
    }
    if (md->rep == REP_DEPLOY) prps_mass_deploy(x, rho, size, P, s->ms);
    else if (md->rep == REP_GIVEN) prps_mass_given(x, rho, size, P, s->ms);
    else prps_mass_flight(x, rho, size, P, s->ms);
    const double *ms = s->ms;
    for (int i = 0; i < 3; ++i) s->kp[i] = P[PRPS_P_RJ1 + i];
    for (int i = 3; i < PRPS_KIN_NP; ++i) s->kp[i] = ms[PRPS_MASS_FLIGHT_L_CM + i - 3]; /* L_cm .. L2cm_L */
    memset(s->inertia, 0, sizeof s->inertia);
    memset(s->inertia_rate, 0, sizeof s->inertia_rate);
    for (int i = 0; i < 9; ++i) s->inertia[i] = P[PRPS_P_I1 + i];
    s->inertia[13] = s->inertia[17] = ms[PRPS_MASS_FLIGHT_I2]; /* Eq. 30 */
    s->inertia_rate[13] = s->inertia_rate[17] = ms[PRPS_MASS_FLIGHT_I2_RATE];
    s->inertia[18] = ms[PRPS_MASS_FLIGHT_IXX3], s->inertia[22] = ms[PRPS_MASS_FLIGHT_IYY3];
    s->inertia[26] = ms[PRPS_MASS_FLIGHT_IZZ3];
    s->inertia_rate[18] = ms[PRPS_MASS_FLIGHT_IXX3_RATE], s->inertia_rate[22] = ms[PRPS_MASS_FLIGHT_IYY3_RATE];
    s->inertia_rate[26] = ms[PRPS_MASS_FLIGHT_IZZ3_RATE];
    s->mass[0] = P[PRPS_P_M1], s->mass[1] = ms[PRPS_MASS_FLIGHT_M2], s->mass[2] = ms[PRPS_MASS_FLIGHT_M3];
    s->mass_rate[0] = s->mass_rate[1] = 0.0, s->mass_rate[2] = ms[PRPS_MASS_FLIGHT_M3_RATE];
}

/* Loads (the generated where and loads kernels, with the lookups between) and Eq. 3's bracketed
   terms: br[0..8] moments, br[9..17] forces; dg (or NULL): the loads kernel's PRPS_NDIAG
   diagnostics (tension .. aero_par). */
#define PRPS_NDIAG (PRPS_LOADS_FLIGHT_AERO_PAR - PRPS_LOADS_FLIGHT_TENSION + 1)
static void loads_stage(const prps_ctx *c, const prps_mode *md, const double *size, const double *x,
                        const double *o, const mstate *s, double *br, double *dg)
{
    const double *P = c->P;
    double h[3], look[11], lo[NLOADS];
    if (md->kind == KIND_BAGGED) prps_where_bagged(o, s->ms, P, h);
    else if (md->kind == KIND_SNATCH) prps_where_snatch(o, s->ms, P, h);
    else prps_where_flight(o, s->ms, P, h);
    look[0] = density(c, h[0], NULL, NULL);
    look[1] = density(c, h[1], NULL, NULL);
    for (int k = 0; k < 3; ++k) wind(c, h[k], look + 2 + 3 * k);
    if (md->kind == KIND_BAGGED) prps_loads_bagged(o, s->ms, x, size, look, P, lo);
    else if (md->kind == KIND_SNATCH) prps_loads_snatch(o, s->ms, x, size, look, P, lo);
    else prps_loads_flight(o, s->ms, x, size, look, P, lo);
    prps_bracket(s->inertia, s->inertia_rate, s->mass, s->mass_rate, o + PRPS_OFF_OMEGA, o + PRPS_OFF_ALPHA_R, o + PRPS_OFF_V,
                 o + PRPS_OFF_A_R, lo + PRPS_LOADS_FLIGHT_M, lo + PRPS_LOADS_FLIGHT_F, br);
    if (dg) memcpy(dg, lo + PRPS_LOADS_FLIGHT_TENSION, sizeof(double) * PRPS_NDIAG);
}

static int eval_one(const prps_ctx *c, const prps_mode *md, const double *size, const double *x,
                    double *dx, double *dg)
{
    double o[PRPS_KIN_NOUT], A[NQ * NQ], invd[NQ], br[18], b[NQ];
    mstate s;
    PROF_START(1);
    mass_stage(c, md, size, x, &s);
    PROF_MARK(PROF_MASS);
    prps_kinematics_by_chart[md->chart](1, x, x + NQ, s.kp, 0, 0, 0, o);
    PROF_MARK(PROF_KIN);
    prps_mass_matrix(o, s.inertia, s.mass, A);
    PROF_MARK(PROF_MATRIX);
    if (ldl12(A, invd)) return ST_SINGULAR_MASS;
    PROF_MARK(PROF_FACTOR);
    loads_stage(c, md, size, x, o, &s, br, dg);
    PROF_MARK(PROF_LOADS);
    prps_generalized_forces(o, br, br + 9, b);
    ldl12_solve(A, invd, b);
    PROF_MARK(PROF_SOLVE);
    for (int i = 0; i < NQ; ++i) {
        dx[i] = o[PRPS_OFF_QDOT + i];
        dx[NQ + i] = b[i];
    }
    return ST_OK;
}

#ifdef PRPS_VD
/* ---- PRPS_W states at once: kinematics, Eq. 3's products and L D L^T on vectors -------------- */
typedef long prps_vl __attribute__((vector_size(sizeof(PRPS_VD))));

static void ldl12_v(PRPS_VD *A, PRPS_VD *invd, prps_vl *bad)
{
    PRPS_VD W[NQ * NQ];
    prps_vl fail = {0};
#pragma GCC unroll 12
    for (int i = 0; i < NQ; ++i) {
        PRPS_VD *ri = A + i * NQ, *wi = W + i * NQ;
#pragma GCC unroll 12
        for (int j = 0; j < i; ++j) {
            const PRPS_VD *rj = A + j * NQ;
            PRPS_VD s = ri[j];
            for (int k = 0; k < j; ++k) s -= wi[k] * rj[k];
            wi[j] = s;
            ri[j] = s * invd[j];
        }
        PRPS_VD d = ri[i];
        for (int k = 0; k < i; ++k) d -= wi[k] * ri[k];
        fail |= (prps_vl)(d <= 0.0);
        invd[i] = 1.0 / d;
    }
    *bad = fail;
}

static void ldl12_solve_v(const PRPS_VD *L, const PRPS_VD *invd, PRPS_VD *x)
{
    for (int i = 1; i < NQ; ++i) {
        PRPS_VD s = x[i];
        for (int k = 0; k < i; ++k) s -= L[i * NQ + k] * x[k];
        x[i] = s;
    }
    for (int i = 0; i < NQ; ++i) x[i] *= invd[i];
    for (int i = NQ - 1; i >= 0; --i) {
        PRPS_VD xi = x[i];
        for (int k = 0; k < i; ++k) x[k] -= L[i * NQ + k] * xi;
    }
}

/* PRPS_W consecutive states: the same results as eval_one on each, bit for bit (the lanes run the
   scalar code's operations; tests/test_fastrhs.py compares them). Lane l has the context, mode
   and size c[l * st], md[l * st], size + 3 l st (st = 0: one for all), all in one chart. */
static void eval_block(const prps_ctx *const *c, const prps_mode *md, const double *size, long st,
                       const double *x, double *dx, double *dg, int *status)
{
    enum { W_ = PRPS_W };
    mstate s[W_];
    PRPS_VD qv[NQ], uv[NQ], pv[PRPS_KIN_NP], ov[PRPS_KIN_NOUT], Iv[27], mv[3], Av[NQ * NQ];
    PRPS_VD invdv[NQ], mom[9], frc[9], bv[NQ];
    prps_vl bad;
    double o[PRPS_KIN_NOUT], br[18];
    PROF_START(W_);
    for (int l = 0; l < W_; ++l) {
        const double *xl = x + l * NX;
        mass_stage(c[l * st], md + l * st, size + 3 * l * st, xl, &s[l]);
        for (int i = 0; i < NQ; ++i) qv[i][l] = xl[i], uv[i][l] = xl[NQ + i];
        for (int i = 0; i < PRPS_KIN_NP; ++i) pv[i][l] = s[l].kp[i];
        for (int i = 0; i < 27; ++i) Iv[i][l] = s[l].inertia[i];
        for (int i = 0; i < 3; ++i) mv[i][l] = s[l].mass[i];
    }
    PROF_MARK(PROF_MASS);
    prps_kinematics_v_by_chart[md[0].chart](qv, uv, pv, ov);
    PROF_MARK(PROF_KIN);
    prps_mass_matrix_v(ov, Iv, mv, Av);
    PROF_MARK(PROF_MATRIX);
    ldl12_v(Av, invdv, &bad);
    PROF_MARK(PROF_FACTOR);
    for (int l = 0; l < W_; ++l) {
        status[l] = bad[l] ? ST_SINGULAR_MASS : ST_OK;
        /* what the lane's loads read: all but Omega, V (the vector stages') and qdot */
        for (int i = 0; i < PRPS_OFF_OMEGA_P; ++i) o[i] = ov[i][l];
        for (int i = PRPS_OFF_ALPHA_R; i < PRPS_OFF_V_P; ++i) o[i] = ov[i][l];
        for (int i = PRPS_OFF_A_R; i < PRPS_OFF_QDOT; ++i) o[i] = ov[i][l];
        loads_stage(c[l * st], md + l * st, size + 3 * l * st, x + l * NX, o, &s[l], br,
                    dg ? dg + l * PRPS_NDIAG : NULL);
        for (int i = 0; i < 9; ++i) mom[i][l] = br[i], frc[i][l] = br[9 + i];
    }
    PROF_MARK(PROF_LOADS);
    prps_generalized_forces_v(ov, mom, frc, bv);
    ldl12_solve_v(Av, invdv, bv);
    for (int l = 0; l < W_; ++l) {
        double *d = dx + l * NX;
        for (int i = 0; i < NQ; ++i) d[i] = ov[PRPS_OFF_QDOT + i][l], d[NQ + i] = bv[i][l];
    }
    PROF_MARK(PROF_SOLVE);
}
#endif

/* ---- batch driver ---------------------------------------------------------------------------- */
/* Threads take PRPS_GRAB states at a time from a shared counter until none are left, so a core
   that the host slows down does less of the work instead of holding the others up. Which thread
   evaluates a state does not change its result. */
#define PRPS_GRAB 32 /* a multiple of PRPS_W */
#define PRPS_MAX_THREADS 64
#define PRPS_MIN_CHUNK 128 /* states per thread below which a thread does not pay for itself */

typedef struct {
    const prps_ctx *c; /* one context, mode and size for the whole batch */
    const prps_mode *md;
    const double *size, *x;
    double *dx;
    int *status;
    long n;
    long next; /* the first state no thread has taken (atomic) */
} batch;

static void run_range(const batch *bt, long i0, long i1)
{
    long i = i0;
#ifdef PRPS_VD
    for (; i + PRPS_W <= i1; i += PRPS_W)
        eval_block(&bt->c, bt->md, bt->size, 0, bt->x + i * NX, bt->dx + i * NX, NULL,
                   bt->status + i);
#endif
    for (; i < i1; ++i)
        bt->status[i] = eval_one(bt->c, bt->md, bt->size, bt->x + i * NX, bt->dx + i * NX, NULL);
}

static void *run_batch(void *arg)
{
    batch *bt = (batch *)arg;
    for (;;) {
        long i0 = __atomic_fetch_add(&bt->next, PRPS_GRAB, __ATOMIC_RELAXED);
        if (i0 >= bt->n) break;
        run_range(bt, i0, i0 + PRPS_GRAB < bt->n ? i0 + PRPS_GRAB : bt->n);
    }
    return NULL;
}

prps_ctx *prps_rhs_new(const double *P, const long *F, const double *atm, const double *wind_)
{
    prps_ctx *c = (prps_ctx *)malloc(sizeof(prps_ctx));
    if (!c) return NULL;
    c->P = P, c->F = F, c->atm = atm, c->wind = wind_;
    return c;
}

void prps_rhs_free(prps_ctx *c) { free(c); }

/* fn(arg) on up to nthreads threads, at most one per PRPS_MIN_CHUNK of the work's evaluations;
   the caller's thread takes its share too (all of it, if no thread started). */
static void run_parallel(void *(*fn)(void *), void *arg, int nthreads, long evaluations)
{
    long nt = nthreads < 1 ? 1 : (nthreads > PRPS_MAX_THREADS ? PRPS_MAX_THREADS : nthreads);
    if (nt > evaluations / PRPS_MIN_CHUNK) nt = evaluations / PRPS_MIN_CHUNK;
    pthread_t th[PRPS_MAX_THREADS];
    int started[PRPS_MAX_THREADS];
    for (long k = 1; k < nt; ++k) started[k] = pthread_create(&th[k], NULL, fn, arg) == 0;
    fn(arg);
    for (long k = 1; k < nt; ++k)
        if (started[k]) pthread_join(th[k], NULL);
}

/* The batch's states on up to nthreads threads; the states that failed get NaN rows; their
   count. */
static long run_threads(batch *bt, int nthreads)
{
    long n = bt->n;
    run_parallel(run_batch, bt, nthreads, n);
    long bad = 0;
    for (long i = 0; i < n; ++i)
        if (bt->status[i]) {
            bad++;
            for (int j = 0; j < NX; ++j) bt->dx[i * NX + j] = NAN;
        }
    return bad;
}

/* dx (n x 24) = f(t, x (n x 24)) in the mode (kind, rep, chart, t_stretch); status[i] = 0 or a
   singular-matrix code. Returns the number of states that failed (their dx is NaN). Up to
   nthreads threads share a large batch. */
long prps_rhs_eval(const prps_ctx *c, int kind, int rep, int chart, double t_stretch, long n,
                   double t, const double *x, double *dx, int *status, int nthreads)
{
    prps_mode md = {kind, rep, chart, t_stretch};
    double size[3], tt[2] = {t, t_stretch};
    prps_size(tt, c->P, size); /* the generated inflation law (codegen/models.py) */
    batch bt = {c, &md, size, x, dx, status, n, 0};
    return run_threads(&bt, nthreads);
}

/* ---- a study's lanes (prps/integration/lanes.py) ---------------------------------------------- */
/* the canopy's size (the generated inflation law) of nl lanes at times t */
static void lane_sizes(const prps_ctx *const *c, const prps_mode *md, const double *t, long nl,
                       double *size)
{
    for (long l = 0; l < nl; ++l) {
        double tt[2] = {t[l], md[l].t_stretch};
        prps_size(tt, c[l]->P, size + 3 * l);
    }
}

/* nl <= PRPS_W lanes, lane l in context c[l] and mode md[l] with the size size + 3 l: dx, dg (or
   NULL), status */
static void lanes_block(const prps_ctx *const *c, const prps_mode *md, const double *size, long nl,
                        const double *x, double *dx, double *dg, int *status)
{
#ifdef PRPS_VD
    int one_chart = nl == PRPS_W;
    for (long l = 1; one_chart && l < nl; ++l) one_chart = md[l].chart == md[0].chart;
    if (one_chart) { /* PRPS_W lanes in one chart combination: on vectors */
        eval_block(c, md, size, 1, x, dx, dg, status);
        return;
    }
#endif
    for (long l = 0; l < nl; ++l)
        status[l] = eval_one(c[l], md + l, size + 3 * l, x + l * NX, dx + l * NX,
                             dg ? dg + l * PRPS_NDIAG : NULL);
}

typedef struct {
    const prps_ctx *const *c;
    const prps_mode *md;
    const double *t, *h, *t1, *x, *k; /* h NULL: evaluate only, f(t1, x1) into k1 */
    double *x1, *k1, *dg;
    int *pre, *post;
    const long *m; /* with h: the steps of each lane, step s from step s - 1's t1, x1, k1 */
    long n, next; /* next: the first lane no thread has taken (atomic) */
} lanes_job;

/* Step s of every lane: the job's arrays from row s of (steps, n, ...), its start step s - 1's. */
static lanes_job step_rows(const lanes_job *j, long s)
{
    lanes_job v = *j;
    long n = j->n;
    if (s > 0) v.t = j->t1 + (s - 1) * n, v.x = j->x1 + (s - 1) * n * NX, v.k = j->k1 + (s - 1) * n * NX;
    v.h += s * n, v.t1 += s * n, v.x1 += s * n * NX, v.k1 += s * n * NX;
    v.dg += s * n * PRPS_NDIAG, v.pre += s * n, v.post += s * n;
    return v;
}

/* One RK4 step of nl lanes from i: integrate.rk4_step's operations in its order, so each lane's
   x1 is the one-run engine's bit for bit; then k1 = f(t1, x1) with its diagnostics. pre: a stage
   (k2, k3, k4) was singular; post: k1 was. */
static void step_block(const lanes_job *j, long i, long nl)
{
    const prps_ctx *const *c = j->c + i;
    const prps_mode *md = j->md + i;
    const double *x = j->x + i * NX, *k = j->k + i * NX, *h = j->h + i, *t = j->t + i;
    double ts[PRPS_W], xs[PRPS_W * NX], k2[PRPS_W * NX], k3[PRPS_W * NX], k4[PRPS_W * NX];
    double sh[3 * PRPS_W], s1[3 * PRPS_W]; /* the sizes at t + h/2 (k2, k3) and t + h (k4) */
    int st[PRPS_W], pre[PRPS_W], same = 1;
    for (long l = 0; l < nl; ++l) {
        double hh = h[l] / 2;
        ts[l] = t[l] + hh;
        for (int m = 0; m < NX; ++m) xs[l * NX + m] = x[l * NX + m] + hh * k[l * NX + m];
    }
    lane_sizes(c, md, ts, nl, sh);
    lanes_block(c, md, sh, nl, xs, k2, NULL, pre);
    for (long l = 0; l < nl; ++l) {
        double hh = h[l] / 2;
        for (int m = 0; m < NX; ++m) xs[l * NX + m] = x[l * NX + m] + hh * k2[l * NX + m];
    }
    lanes_block(c, md, sh, nl, xs, k3, NULL, st);
    for (long l = 0; l < nl; ++l) {
        pre[l] |= st[l];
        ts[l] = t[l] + h[l];
        same &= ts[l] == j->t1[i + l];
        for (int m = 0; m < NX; ++m) xs[l * NX + m] = x[l * NX + m] + h[l] * k3[l * NX + m];
    }
    lane_sizes(c, md, ts, nl, s1);
    lanes_block(c, md, s1, nl, xs, k4, NULL, st);
    double *x1 = j->x1 + i * NX;
    for (long l = 0; l < nl; ++l) {
        j->pre[i + l] = pre[l] | st[l];
        double h6 = h[l] / 6;
        for (int m = 0; m < NX; ++m) {
            long q = l * NX + m;
            x1[q] = x[q] + h6 * (k[q] + 2 * k2[q] + 2 * k3[q] + k4[q]);
        }
    }
    if (!same) lane_sizes(c, md, j->t1 + i, nl, s1); /* t1 is a breakpoint a rounding away */
    lanes_block(c, md, s1, nl, x1, j->k1 + i * NX, j->dg + i * PRPS_NDIAG, j->post + i);
}

static void *run_lanes(void *arg)
{
    lanes_job *j = (lanes_job *)arg;
    for (;;) {
        long i0 = __atomic_fetch_add(&j->next, PRPS_GRAB, __ATOMIC_RELAXED);
        if (i0 >= j->n) break;
        long i1 = i0 + PRPS_GRAB < j->n ? i0 + PRPS_GRAB : j->n;
        for (long i = i0; i < i1; i += PRPS_W) {
            long nl = i1 - i < PRPS_W ? i1 - i : PRPS_W;
            if (j->h) { /* lane l's m[l] steps in turn; the lanes still stepping together */
                long steps = 0;
                for (long l = 0; l < nl; ++l) steps = j->m[i + l] > steps ? j->m[i + l] : steps;
                for (long s = 0; s < steps; ++s) {
                    lanes_job v = step_rows(j, s);
                    long on = 0;
                    for (long l = 0; l < nl; ++l) on += s < j->m[i + l];
                    if (on == nl) step_block(&v, i, nl);
                    else
                        for (long l = 0; l < nl; ++l)
                            if (s < j->m[i + l]) step_block(&v, i + l, 1);
                }
                continue;
            }
            double size[3 * PRPS_W];
            lane_sizes(j->c + i, j->md + i, j->t1 + i, nl, size);
            lanes_block(j->c + i, j->md + i, size, nl, j->x1 + i * NX, j->k1 + i * NX,
                        j->dg ? j->dg + i * PRPS_NDIAG : NULL, j->post + i);
        }
    }
    return NULL;
}

/* A study's lanes, lane i in context c[i] and mode md[i]. With h: m[i] RK4 steps of lane i, step
   s from (t1, x1, k1)[s - 1] (step 0 from t[i], x[i], k[i] = f(t, x)) by h[s][i] to t1[s][i],
   into x1[s][i] and k1[s][i] = f(t1, x1), with dg, pre, post as step_block (rows of n lanes,
   steps = max m rows). Without (h, t, x, k, pre, m NULL): k1 = f(t1, x1), dg (or NULL), post.
   Up to nthreads threads. */
void prps_rhs_lanes(const prps_ctx *const *c, const prps_mode *md, long n, long steps,
                    const long *m, const double *t, const double *h, const double *t1,
                    const double *x, const double *k, double *x1, double *k1, double *dg,
                    int *pre, int *post, int nthreads)
{
    lanes_job j = {c, md, t, h, t1, x, k, x1, k1, dg, pre, post, m, n, 0};
    run_parallel(run_lanes, &j, nthreads, n * (h ? 4 * steps : 1)); /* a step: 4 evaluations */
}
