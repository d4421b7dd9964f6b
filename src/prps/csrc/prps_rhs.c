/* The whole right-hand side of the PRPS model, dx/dt = f(t, x), in C99 (hand-written).

   A line-by-line port of prps.Model.rhs (src/prps/model.py and the modules it calls): mass
   properties with their time rates on second-order jets (jet.py, massprops.py, inflation.py),
   the generated kinematics kernel (prps_generated/kinematics.c), loads (gravity.py, riser.py,
   aero.py, wake.py, wind.py, atmosphere.py, Model._loads, Model._joint_j2) and Eq. 3 (kane.py)
   solved by LDL^T (the matrix is symmetric positive definite). The order of
   the floating-point operations follows the Python code wherever it is defined there (jets,
   mass properties, aerodynamics), so that the two agree to rounding; sums over matrix products (generated, prps_generated/kane.c) and
   the LDL^T differ in order from NumPy and LAPACK (see tests/test_fastrhs.py for the tolerance).

   Compiled by prps/fastrhs.py: the bridge prepends the output offsets of the generated kernel
   (from prps_generated/layout.py) and the text of prps_generated/kinematics.c. Compiled on its
   own, the file includes kinematics.c (pass -I src/prps_generated) with the default offsets.

   The parameters arrive as flat arrays packed once by the bridge: P (doubles, layout enum P_*),
   F (longs, layout enum F_*), and tables: the atmosphere (grid cubic coefficients of ln rho, or
   the CSV table's altitude, ln rho and slope columns), the wind profile, the aerodynamic
   polynomials after the parity mask. Keep the enums in step with fastrhs.py (the bridge checks
   the counts).
*/
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <stdlib.h>
#include <pthread.h>

#ifndef PRPS_KIN_NOUT
#include "kinematics.c"
#include "kane.c"
#endif

/* Offsets of the generated kernel's packed output (prps_generated/layout.py OUTPUT_LAYOUT). */
#ifndef PRPS_OFF_C_NB
#define PRPS_OFF_C_NB 0
#define PRPS_OFF_POINTS 27
#define PRPS_OFF_OMEGA 42
#define PRPS_OFF_OMEGA_P 51
#define PRPS_OFF_ALPHA_R 159
#define PRPS_OFF_V 168
#define PRPS_OFF_V_P 177
#define PRPS_OFF_A_R 285
#define PRPS_OFF_QDOT 294
#endif

#define PRPS_RHS_ABI 1
#define NQ 12
#define NX 24
#define PI_ 3.14159265358979323846 /* math.pi */

/* ---- packed parameters ------------------------------------------------------------------- */
enum {
    P_G, P_M1, P_I1, /* 3x3 row-major */
    P_RJ1 = P_I1 + 9, /* 3 */
    P_M2 = P_RJ1 + 3, P_L0, P_K, P_ZETA,
    P_MC, P_ML, P_LS, P_L1, P_R0, P_RC, P_HC, P_ALPHA0, P_INC, P_APP,
    P_DENS_H, P_RHO_FROZEN,
    P_PM, /* constant parachute: 9 jets (v, d, dd) in ParachuteMass field order */
    P_PAY_CP = P_PM + 27, P_PAY_S, P_PAY_L,
    P_PAR_CP, P_PAR_S, P_PAR_L,
    P_WAKE_A, P_WAKE_K, P_WAKE_M, P_WAKE_N, P_DB,
    P_TW_K, P_TW_C,
    P_TS, P_TI, P_TRC, P_TD, P_REEF, P_PACK, P_EXPO, P_AL_W, P_AL_Z,
    P_WIND_C, P_WIND_S,
    P_RHO_CONST, P_ATM_H0, P_ATM_INVDH, P_ATM_R, P_ATM_GR, P_ATM_KR,
    P_COUNT
};

enum {
    F_TENSION_ONLY, F_VARIABLE, F_RHO_VARIES, F_SCHED, F_PAY_AERO, F_PAR_AERO, F_WAKE,
    F_ATM_KIND, /* 0 constant, 1 grid (isa, itra), 2 table */
    F_ATM_N,    /* grid: cells; table: rows */
    F_WIND_N,   /* levels (0: calm) */
    F_POLY,     /* 6 x (offset, length) into the aero array: payload CA, CN, CPM, parachute ... */
    F_COUNT = F_POLY + 12
};

enum { ATM_CONSTANT = 0, ATM_GRID = 1, ATM_TABLE = 2 };
enum { ST_OK = 0, ST_SINGULAR_MASS = 1, ST_SINGULAR_GAMMA3 = 2 };

int prps_rhs_abi(void) { return PRPS_RHS_ABI; }
int prps_rhs_nparams(void) { return P_COUNT; }
int prps_rhs_nflags(void) { return F_COUNT; }

typedef struct {
    const double *P;
    const long *F;
    const double *atm;
    const double *wind;
    const double *aero;
} prps_ctx;

/* ---- jets (jet.py): value, first and second time rate ------------------------------------ */
typedef struct { double v, d, dd; } jet;

static jet J(double v) { jet r = {v, 0.0, 0.0}; return r; }
static jet jadd(jet a, jet b) { jet r = {a.v + b.v, a.d + b.d, a.dd + b.dd}; return r; }
static jet jneg(jet a) { jet r = {-a.v, -a.d, -a.dd}; return r; }
static jet jsub(jet a, jet b) { return jadd(a, jneg(b)); }
static jet jmul(jet a, jet b) /* a.__mul__(b): (fg)'' = f''g + 2f'g' + fg'' */
{
    jet r = {a.v * b.v, a.d * b.v + a.v * b.d, a.dd * b.v + 2.0 * a.d * b.d + a.v * b.dd};
    return r;
}
static jet japply(jet a, double f0, double f1, double f2) /* g(a): g' = g1 a', g'' = g2 a'^2 + g1 a'' */
{
    jet r = {f0, f1 * a.d, f2 * a.d * a.d + f1 * a.dd};
    return r;
}
static jet jrecip(jet a)
{
    double inv = 1.0 / a.v;
    return japply(a, inv, -inv * inv, 2.0 * inv * inv * inv);
}
static jet jdiv(jet a, jet b) { return jmul(a, jrecip(b)); }
static jet jpow(jet a, double n)
{
    return japply(a, pow(a.v, n), n * pow(a.v, n - 1.0), n * (n - 1.0) * pow(a.v, n - 2.0));
}
static jet jsqrt(jet a)
{
    double s = sqrt(a.v);
    return japply(a, s, 0.5 / s, -0.25 / (s * s * s));
}
static jet jasin(jet a)
{
    double c = sqrt(1.0 - a.v * a.v);
    return japply(a, asin(a.v), 1.0 / c, a.v / (c * c * c));
}
static jet jcos(jet a) { return japply(a, cos(a.v), -sin(a.v), -cos(a.v)); }

/* ---- parachute mass properties (massprops.parachute) ------------------------------------- */
typedef struct {
    jet inertial, material, included, apparent, L_cm, material_cg, Ixx, Iyy, Izz;
} pmass;

/* The parts that depend on the canopy's size and the deployed fraction only (time), computed
   once per call; parachute() below adds the density's. Same operations, same order as Python. */
typedef struct {
    jet f, r, h, pack, lines_cg, sin2, cos2, span, fL, Ixx_lines, R0_5;
} pgeom;

static void parachute_geometry(const double *P, jet size, jet f, pgeom *g)
{
    const double mL = P[P_ML], Ls = P[P_LS], L1 = P[P_L1];
    g->f = f;
    g->r = jmul(size, J(P[P_RC]));
    g->h = jmul(size, J(P[P_HC]));
    jet beta = jasin(jdiv(g->r, J(Ls)));
    g->span = jmul(jmul(f, J(Ls)), jcos(beta));
    g->pack = jmul(f, J(L1));
    g->lines_cg = jadd(jmul(f, jmul(g->span, J(0.5))), jmul(jsub(J(1.0), f), g->pack));
    g->sin2 = jmul(jdiv(g->r, J(Ls)), jdiv(g->r, J(Ls)));
    g->cos2 = jsub(J(1.0), g->sin2);
    g->fL = jmul(f, J(Ls));
    g->Ixx_lines = jdiv(jmul(jmul(jmul(jmul(jmul(f, f), f), J(mL)), g->r), g->r), J(3.0));
    g->R0_5 = jpow(jmul(size, J(P[P_R0])), 5.0);
}

static void parachute(const double *P, const pgeom *g, jet rho, pmass *pm)
{
    const double mC = P[P_MC], mL = P[P_ML];
    const double alpha_0 = P[P_ALPHA0], inc = P[P_INC], app = P[P_APP];
    const jet f = g->f, r = g->r, h = g->h, pack = g->pack, lines_cg = g->lines_cg;
    jet m_I = jmul(jmul(jmul(jmul(rho, J((2.0 / 3.0) * PI_)), r), r), h);
    jet m_A = jmul(m_I, J(alpha_0 / (2.0 - alpha_0)));
    jet num = jadd(jadd(jmul(lines_cg, J(mL)), jmul(pack, J(mC))), jmul(jmul(m_I, J(inc)), pack));
    jet L_cm = jdiv(num, jadd(jmul(m_I, J(inc)), J(mL + mC)));
    jet d_deployed = jsub(jmul(g->span, J(0.5)), L_cm);
    jet d_packed = jsub(pack, L_cm);
    jet d2 = jmul(d_packed, d_packed);
    jet Ixx = g->Ixx_lines;
    jet Iyy = jadd(
        jmul(jmul(f, J(mL)),
             jadd(jmul(jmul(g->fL, g->fL), jadd(jdiv(g->cos2, J(12.0)), jdiv(g->sin2, J(6.0)))),
                  jmul(d_deployed, d_deployed))),
        jmul(jmul(jsub(J(1.0), f), J(mL)), d2));
    Ixx = jadd(Ixx, jmul(jmul(r, J((2.0 / 3.0) * mC)), r));
    Iyy = jadd(jadd(Iyy, jmul(jadd(jdiv(jmul(r, r), J(3.0)), jdiv(jmul(h, h), J(12.0))), J(mC))),
               jmul(d2, J(mC)));
    Ixx = jadd(Ixx, jmul(jmul(jmul(m_I, J(inc * (2.0 / 5.0))), r), r));
    Iyy = jadd(Iyy, jmul(jmul(m_I, J(inc)),
                         jadd(jadd(jdiv(jmul(r, r), J(5.0)), jmul(jmul(h, J(19.0 / 320.0)), h)), d2)));
    jet R0_5 = g->R0_5;
    Ixx = jadd(Ixx, jmul(jmul(rho, J(app * 0.063)), R0_5));
    Iyy = jadd(Iyy, jmul(jadd(jmul(jmul(rho, J(0.042)), R0_5), jmul(m_A, d2)), J(app)));
    pm->inertial = jadd(jadd(jmul(m_I, J(inc)), J(mC + mL)), jmul(m_A, J(app)));
    pm->material = J(mC + mL);
    pm->included = m_I;
    pm->apparent = m_A;
    pm->L_cm = L_cm;
    pm->material_cg = jdiv(jadd(jmul(lines_cg, J(mL)), jmul(pack, J(mC))), J(mL + mC));
    pm->Ixx = Ixx;
    pm->Iyy = Iyy;
    pm->Izz = Iyy;
}

static void constant_parachute(const double *P, pmass *pm)
{
    jet *dst[9] = {&pm->inertial, &pm->material, &pm->included, &pm->apparent, &pm->L_cm,
                   &pm->material_cg, &pm->Ixx, &pm->Iyy, &pm->Izz};
    for (int k = 0; k < 9; ++k) {
        const double *s = P + P_PM + 3 * k;
        dst[k]->v = s[0];
        dst[k]->d = s[1];
        dst[k]->dd = s[2];
    }
}

/* ---- deployment and inflation laws of time (inflation.Schedule) -------------------------- */
static double clip01(double x) /* np.clip(x, 0, 1): NaN stays NaN */
{
    return x < 0.0 ? 0.0 : (x > 1.0 ? 1.0 : x);
}

static jet growth(const double *P, double t, double t0, double dur, double a0, double a1)
{
    double n = P[P_EXPO];
    double tau = clip01((t - t0) / dur);
    double d = a1 - a0;
    double dd = n >= 2.0 ? d * n * (n - 1.0) * pow(tau, n - 2.0) / (dur * dur) : 0.0 * tau;
    jet r = {a0 + d * pow(tau, n), d * n * pow(tau, n - 1.0) / dur, dd};
    return r;
}

typedef struct {
    jet f, s;      /* deployed fraction, canopy size */
    int deploying; /* t < t_stretch */
    pgeom geom;    /* the parachute's time-only geometry */
    pmass pm;      /* the parachute's mass properties when they do not depend on the state */
} tstate;

static void schedule(const prps_ctx *c, double t, tstate *ts)
{
    const double *P = c->P;
    if (!c->F[F_SCHED]) {
        ts->f = J(1.0);
        ts->s = J(1.0);
        ts->deploying = 0;
        return;
    }
    double T = P[P_TS];
    double tau = clip01(t / T);
    ts->f.v = tau * tau * (3.0 - 2.0 * tau);
    ts->f.d = 6.0 * tau * (1.0 - tau) / T;
    ts->f.dd = ((t >= 0.0 && tau < 1.0) ? (6.0 - 12.0 * tau) / (T * T) : 0.0) + 0.0;
    ts->deploying = t < T;
    double cut = T + P[P_TRC];
    double bp[4] = {T, T + P[P_TI], cut, cut + P[P_TD]};
    int phase = 0;
    for (int k = 0; k < 4; ++k) phase += bp[k] <= t; /* searchsorted(side="right") */
    double a_pack = P[P_PACK] * P[P_PACK], reef = P[P_REEF];
    jet a;
    switch (phase) {
    case 0: a = J(a_pack); break;
    case 1: a = growth(P, t, T, P[P_TI], a_pack, reef); break;
    case 2: a = J(reef); break;
    case 3: a = growth(P, t, cut, P[P_TD], reef, 1.0); break;
    default: a = J(1.0); break;
    }
    ts->s = jsqrt(a);
}

/* ---- atmosphere (atmosphere.py, the scalar paths) ---------------------------------------- */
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

static double density(const prps_ctx *c, double h)
{
    const double *P = c->P;
    long kind = c->F[F_ATM_KIND], n = c->F[F_ATM_N];
    if (kind == ATM_GRID) {
        double r = P[P_ATM_R];
        double u = (P[P_ATM_KR] * h / (r + h) - P[P_ATM_H0]) * P[P_ATM_INVDH];
        double F, dF;
        grid_cubic(c->atm, n, u, &F, &dF);
        return exp(F);
    }
    if (kind == ATM_TABLE) {
        const double *hl = c->atm, *lnrho = c->atm + n, *s = c->atm + 2 * n;
        long i = table_index(hl, n, h);
        return exp(lnrho[i] + s[i] * (h - hl[i]));
    }
    return P[P_RHO_CONST];
}

static void density_derivatives(const prps_ctx *c, double h, double *rho, double *d1, double *d2)
{
    const double *P = c->P;
    long kind = c->F[F_ATM_KIND], n = c->F[F_ATM_N];
    if (kind == ATM_GRID) {
        double r = P[P_ATM_R], inv = P[P_ATM_INVDH];
        double q = r / (r + h);
        double u = (P[P_ATM_KR] * h / (r + h) - P[P_ATM_H0]) * inv;
        double dHdh = P[P_ATM_GR] * q * q;
        double F, dF, d2F = 0.0;
        grid_cubic(c->atm, n, u, &F, &dF);
        if (u >= 0.0 && u < (double)n) {
            long i = (long)u;
            const double *cc = c->atm + 4 * i;
            d2F = 2.0 * cc[2] + 6.0 * cc[3] * (u - (double)i);
        }
        double rh = exp(F);
        double Fh = dF * inv * dHdh;
        double H2 = -2.0 * dHdh / (r + h);
        double g = inv * dHdh;
        double Fhh = d2F * (g * g) + dF * inv * H2;
        *rho = rh;
        *d1 = rh * Fh;
        *d2 = rh * (Fh * Fh + Fhh);
        return;
    }
    if (kind == ATM_TABLE) {
        const double *hl = c->atm, *lnrho = c->atm + n, *s = c->atm + 2 * n;
        long i = table_index(hl, n, h);
        double rh = exp(lnrho[i] + s[i] * (h - hl[i]));
        double grad = rh * s[i];
        *rho = rh;
        *d1 = grad;
        *d2 = grad * grad / rh;
        return;
    }
    *rho = P[P_RHO_CONST];
    *d1 = 0.0;
    *d2 = 0.0;
}

/* ---- wind (wind.py: numpy.interp, then rotated into N) ----------------------------------- */
static double interp(double x, const double *xp, const double *fp, long n)
{
    if (x != x) return x;
    if (x < xp[0]) return fp[0];
    if (x > xp[n - 1]) return fp[n - 1];
    if (x == xp[n - 1]) return fp[n - 1];
    long lo = 0, hi = n - 1; /* xp[lo] <= x < xp[hi] */
    while (hi - lo > 1) {
        long mid = (lo + hi) / 2;
        if (x < xp[mid]) hi = mid; else lo = mid;
    }
    long j = lo;
    if (xp[j] == x) return fp[j];
    double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
    double r = slope * (x - xp[j]) + fp[j];
    if (r != r) {
        r = slope * (x - xp[j + 1]) + fp[j + 1];
        if (r != r && fp[j] == fp[j + 1]) r = fp[j];
    }
    return r;
}

/* interp of two tables on the same abscissae (one search): the same results as two calls. */
static void interp2(double x, const double *xp, const double *fa, const double *fb, long n,
                    double *ra, double *rb)
{
    if (x != x || x < xp[0] || x >= xp[n - 1]) {
        *ra = interp(x, xp, fa, n);
        *rb = interp(x, xp, fb, n);
        return;
    }
    long lo = 0, hi = n - 1; /* xp[lo] <= x < xp[hi] */
    while (hi - lo > 1) {
        long mid = (lo + hi) / 2;
        if (x < xp[mid]) hi = mid; else lo = mid;
    }
    const double *f[2] = {fa, fb};
    double *r[2] = {ra, rb};
    for (int k = 0; k < 2; ++k) {
        const double *fp = f[k];
        long j = lo;
        if (xp[j] == x) {
            *r[k] = fp[j];
            continue;
        }
        double slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j]);
        double v = slope * (x - xp[j]) + fp[j];
        if (v != v) {
            v = slope * (x - xp[j + 1]) + fp[j + 1];
            if (v != v && fp[j] == fp[j + 1]) v = fp[j];
        }
        *r[k] = v;
    }
}

static void wind(const prps_ctx *c, double h, double w[3])
{
    long n = c->F[F_WIND_N];
    double e = 0.0, no = 0.0;
    if (n > 0) interp2(h, c->wind, c->wind + n, c->wind + 2 * n, n, &e, &no);
    double cs = c->P[P_WIND_C], sn = c->P[P_WIND_S];
    w[0] = 0.0;
    w[1] = e * cs - no * sn;
    w[2] = no * cs + e * sn;
}

/* ---- small linear algebra ---------------------------------------------------------------- */
static void cross(const double a[3], const double b[3], double r[3])
{
    r[0] = a[1] * b[2] - a[2] * b[1];
    r[1] = a[2] * b[0] - a[0] * b[2];
    r[2] = a[0] * b[1] - a[1] * b[0];
}

static void matvec(const double *C, const double v[3], double r[3]) /* C v, C 3x3 row-major */
{
    for (int i = 0; i < 3; ++i) r[i] = C[3 * i] * v[0] + C[3 * i + 1] * v[1] + C[3 * i + 2] * v[2];
}

static void matTvec(const double *C, const double v[3], double r[3]) /* C^T v */
{
    for (int i = 0; i < 3; ++i) r[i] = C[i] * v[0] + C[3 + i] * v[1] + C[6 + i] * v[2];
}

/* LU with partial pivoting in place (n x n row-major); returns 0, or 1 on an exact zero pivot
   (as LAPACK getrf reports a singular matrix). */
static int lu_factor(double *A, int n, int *piv)
{
    for (int k = 0; k < n; ++k) {
        int p = k;
        double best = fabs(A[k * n + k]);
        for (int i = k + 1; i < n; ++i) {
            double a = fabs(A[i * n + k]);
            if (a > best) { best = a; p = i; }
        }
        piv[k] = p;
        if (p != k)
            for (int j = 0; j < n; ++j) {
                double tmp = A[k * n + j];
                A[k * n + j] = A[p * n + j];
                A[p * n + j] = tmp;
            }
        double d = A[k * n + k];
        if (d == 0.0) return 1;
        double inv = 1.0 / d;
        for (int i = k + 1; i < n; ++i) {
            double l = A[i * n + k] * inv;
            A[i * n + k] = l;
            if (l != 0.0)
                for (int j = k + 1; j < n; ++j) A[i * n + j] -= l * A[k * n + j];
        }
    }
    return 0;
}

static void lu_solve(const double *A, int n, const int *piv, double *b)
{
    for (int k = 0; k < n; ++k) {
        int p = piv[k];
        if (p != k) { double tmp = b[k]; b[k] = b[p]; b[p] = tmp; }
    }
    for (int i = 1; i < n; ++i) {
        double s = b[i];
        for (int j = 0; j < i; ++j) s -= A[i * n + j] * b[j];
        b[i] = s;
    }
    for (int i = n - 1; i >= 0; --i) {
        double s = b[i];
        for (int j = i + 1; j < n; ++j) s -= A[i * n + j] * b[j];
        b[i] = s / A[i * n + i];
    }
}

/* LDL^T factorization of Eq. 3's 12 x 12 matrix (row-major; its lower triangle is read), sizes
   known to the compiler. The matrix Omega^T [I] Omega + V^T [m] V is symmetric positive
   definite by construction (masses > 0, inertias positive definite, Omega and V of full rank),
   for which the factorization without pivoting is backward stable (Golub and Van Loan, Matrix
   Computations, 4th ed., Secs. 4.1-4.2): half the operations of the general LU, no pivot search.
   L (unit lower) overwrites A's strict lower triangle; invd[i] = 1 / D[i]. Returns 1 on a pivot
   D[i] <= 0: the matrix is singular (where LAPACK's getrf, which np.linalg.solve uses, meets an
   exact zero pivot; rounding can make it slightly negative). A NaN pivot goes on, so that NaN
   states give NaN results. */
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

/* Solve L D L^T x = b with the factors, for nrhs right-hand sides b[r * NQ + i] at once. */
static void ldl12_solve(const double *L, const double *invd, double *b, int nrhs)
{
    for (int r = 0; r < nrhs; ++r) {
        double *x = b + r * NQ;
        for (int i = 1; i < NQ; ++i) {
            double s = x[i];
            for (int k = 0; k < i; ++k) s -= L[i * NQ + k] * x[k];
            x[i] = s;
        }
        for (int i = 0; i < NQ; ++i) x[i] *= invd[i];
        for (int i = NQ - 1; i >= 0; --i) { /* x_k -= L[i][k] x_i: the rows of L, contiguous */
            double xi = x[i];
            for (int k = 0; k < i; ++k) x[k] -= L[i * NQ + k] * xi;
        }
    }
}

/* ---- aerodynamics (aero.aero_load) ------------------------------------------------------- */
static double horner(const double *p, long n, double a)
{
    double out = 0.0;
    for (long i = n - 1; i >= 0; --i) out = out * a + p[i];
    return out;
}

/* force and moment about the CG in body axes; poly = 3 (offset, length) pairs in F */
static void aero_load(const prps_ctx *c, const long *poly, double area, double length,
                      const double v[3], double rho, double cp_from_cg, double scale,
                      double q_factor, double force[3], double moment[3])
{
    double speed2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    double speed = sqrt(speed2);
    double cr = sqrt(v[1] * v[1] + v[2] * v[2]);
    double alpha = speed > 0.0 ? atan2(cr, -v[0] + 0.0 * speed) : 0.0;
    double q = 0.5 * rho * speed2 * q_factor;
    double qs = q * area * (scale * scale);
    double ca = horner(c->aero + poly[0], poly[1], alpha);
    double cn = horner(c->aero + poly[2], poly[3], alpha);
    double cm = horner(c->aero + poly[4], poly[5], alpha);
    double safe = cr < 1e-12 ? 1e-12 : cr; /* np.maximum(cross, 1e-12); NaN stays NaN */
    if (cr != cr) safe = cr;
    double ty = v[1] / safe, tz = v[2] / safe;
    force[0] = qs * ca;
    force[1] = -qs * cn * ty;
    force[2] = -qs * cn * tz;
    double m_pitch = qs * length * scale * cm;
    double x = cp_from_cg;
    moment[0] = 0.0;
    moment[1] = -m_pitch * tz + -x * force[2];
    moment[2] = m_pitch * ty + x * force[1];
}

/* (position in N, air-relative velocity in body axes) of r_b from the CG of body k */
static void air_velocity(const prps_ctx *c, const double *o, int k, const double r_b[3],
                         double slide, double pos[3], double v_b[3])
{
    const double *C = o + PRPS_OFF_C_NB + 9 * k;
    const double *cg = o + PRPS_OFF_POINTS + 3 * (2 * k);
    double Cr[3], w_air[3], v[3], wxr[3];
    matvec(C, r_b, Cr);
    for (int i = 0; i < 3; ++i) pos[i] = cg[i] + Cr[i];
    wind(c, pos[0], w_air);
    const double *vk = o + PRPS_OFF_V + 3 * k;
    for (int i = 0; i < 3; ++i) v[i] = vk[i] - w_air[i];
    matTvec(C, v, v_b);
    cross(o + PRPS_OFF_OMEGA + 3 * k, r_b, wxr);
    for (int i = 0; i < 3; ++i) v_b[i] += wxr[i];
    v_b[0] += slide;
}

/* ---- Eq. 26 (wake.pressure_ratio) -------------------------------------------------------- */
static double pressure_ratio(double r_over_d, double z, double a, double k, double m, double n)
{
    if (!(z > 0.0)) return 1.0;
    if (z < 1.0) z = 1.0; /* wake.Z_MIN: the far-wake law is not used closer than one diameter */
    double d1 = a / pow(z, m);
    double d2 = -1.0 / (0.435 * k * k * pow(z, 2.0 * n));
    double r2 = r_over_d * r_over_d;
    double y = d2 * r2;
    if (fabs(y) < 1e-300) return (1.0 - d1) * (1.0 - d1);
    return 1.0 + 2.0 * d1 * (-expm1(y) + 0.25 * d1 * expm1(2.0 * y)) / y;
}

/* ---- one state --------------------------------------------------------------------------- */
/* ---- stage timing (benchmarks only: a build with -DPRPS_PROFILE, run on one thread) ------- */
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
/* out[0..5]: seconds per state in each stage (the clock's own cost taken off), out[6]: states.
   Resets the accumulators. */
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

/* The state's mass properties (Model.mass_state): everything Eq. 3 needs of the bodies' masses,
   inertias and their rates, and the kinematics kernel's parameters kp. */
typedef struct {
    double mass[3], mass_rate[3], inertia[3][9], inertia_rate[3][9], material[3];
    double offset, kp[7], L_cm, L_x0, L_t;
} mstate;

static void mass_stage(const prps_ctx *c, const tstate *ts, const double *x, mstate *ms)
{
    const double *P = c->P;
    const long *F = c->F;
    pmass pmv;
    const pmass *pm;
    double L = x[11], dL = x[NQ + 11];
    double L_x0 = 0.0;
    if (!F[F_VARIABLE] || !F[F_RHO_VARIES]) {
        pm = &ts->pm;
    } else {
        double h = x[8] + P[P_DENS_H], xd = x[NQ + 8];
        double rho, d1, d2;
        density_derivatives(c, h, &rho, &d1, &d2);
        jet rj = {rho, d1 * xd, d2 * xd * xd};
        parachute(P, &ts->geom, rj, &pmv);
        pm = &pmv;
        double dLdrho = 0.0;
        if (P[P_INC] != 0.0) {
            double m_I = pmv.included.v;
            dLdrho = (ts->f.v * P[P_L1] - pmv.L_cm.v) / (P[P_ML] + P[P_MC] + m_I) * m_I / rho;
        }
        L_x0 = d1 * dLdrho;
    }
    double L_t = pm->L_cm.d - L_x0 * x[NQ + 8];
    double m2 = P[P_M2];
    double It = m2 * L * L / 12.0, It_dot = m2 * L * dL / 6.0;
    ms->mass[0] = P[P_M1];
    ms->mass[1] = m2;
    ms->mass[2] = pm->inertial.v;
    ms->mass_rate[0] = ms->mass_rate[1] = 0.0;
    ms->mass_rate[2] = pm->inertial.d;
    for (int i = 0; i < 9; ++i) {
        ms->inertia[0][i] = P[P_I1 + i];
        ms->inertia[1][i] = ms->inertia[2][i] = 0.0;
        ms->inertia_rate[0][i] = ms->inertia_rate[1][i] = ms->inertia_rate[2][i] = 0.0;
    }
    ms->inertia[1][4] = ms->inertia[1][8] = It; /* Eq. 30 */
    ms->inertia[2][0] = pm->Ixx.v;              /* Eqs. 31-32 */
    ms->inertia[2][4] = pm->Iyy.v;
    ms->inertia[2][8] = pm->Izz.v;
    ms->inertia_rate[1][4] = ms->inertia_rate[1][8] = It_dot;
    ms->inertia_rate[2][0] = pm->Ixx.d;
    ms->inertia_rate[2][4] = pm->Iyy.d;
    ms->inertia_rate[2][8] = pm->Izz.d;
    ms->material[0] = P[P_M1];
    ms->material[1] = m2;
    ms->material[2] = pm->material.v;
    ms->offset = pm->material_cg.v - pm->L_cm.v;
    const double kp[7] = {P[P_RJ1], P[P_RJ1 + 1], P[P_RJ1 + 2], pm->L_cm.v, L_x0, L_t,
                          pm->L_cm.dd}; /* the kernel's parameters, layout.P_NAMES */
    for (int i = 0; i < 7; ++i) ms->kp[i] = kp[i];
    ms->L_cm = pm->L_cm.v;
    ms->L_x0 = L_x0;
    ms->L_t = L_t;
}

/* Loads (Model._loads, Model._joint_j2) and the bracketed terms of Eq. 3's right side, per
   body: moment = M - [I] alpha_r - [I_dot] omega - omega x [I] omega, force = F - [m_dot] v
   - [m] a_r. A, invd: Eq. 3's LDL^T factors (the alignment spring's effective masses). */
static int loads_stage(const prps_ctx *c, const tstate *ts, const double *x, const double *o,
                       const mstate *ms, const double *A, const double *invd, double *moment,
                       double *force)
{
    const double *P = c->P;
    const long *F = c->F;
    const double *C1 = o + PRPS_OFF_C_NB, *C2 = C1 + 9, *C3 = C1 + 18;
    const double *pts = o + PRPS_OFF_POINTS;
    const double *Om = o + PRPS_OFF_OMEGA_P;
    const double L = x[11], dL = x[NQ + 11], L_cm = ms->L_cm, offset = ms->offset;
    const double *material = ms->material, *mass = ms->mass, *mass_rate = ms->mass_rate;

    /* gravity (Eq. 22), riser (Eq. 23) */
    double Fb[3][3] = {{0}}, Mb[3][3] = {{0}};
    double Fg[3][3];
    for (int k = 0; k < 3; ++k) {
        Fg[k][0] = -P[P_G] * material[k];
        Fg[k][1] = Fg[k][2] = 0.0;
    }
    double T = P[P_K] * (L - P[P_L0]) + P[P_ZETA] * dL;
    if (F[F_TENSION_ONLY]) T = L > P[P_L0] ? (T < 0.0 ? 0.0 : T) : 0.0;
    {
        double x2[3] = {C2[0], C2[3], C2[6]};
        double f1[3], f1_b1[3], f3_b3[3], g3[3];
        for (int i = 0; i < 3; ++i) f1[i] = T * x2[i];
        matTvec(C1, f1, f1_b1);
        cross(P + P_RJ1, f1_b1, Mb[0]);
        matTvec(C3, f1, f3_b3);
        for (int i = 0; i < 3; ++i) f3_b3[i] = -f3_b3[i];
        Mb[2][1] = L_cm * f3_b3[2];
        Mb[2][2] = -L_cm * f3_b3[1];
        matTvec(C3, Fg[2], g3); /* the parachute's weight at its material CG */
        Mb[2][1] -= offset * g3[2];
        Mb[2][2] += offset * g3[1];
        for (int i = 0; i < 3; ++i) {
            Fb[0][i] = Fg[0][i] + f1[i];
            Fb[1][i] = Fg[1][i] + 0.0;
            Fb[2][i] = Fg[2][i] + -f1[i];
        }
    }
    /* aerodynamics (Eq. 25) */
    if (F[F_PAY_AERO]) {
        double cp = P[P_PAY_CP];
        double r_b[3] = {cp, cp * 0.0, cp * 0.0}, pos[3], v_b[3], fa[3], ma[3], fn[3];
        air_velocity(c, o, 0, r_b, 0.0, pos, v_b);
        aero_load(c, F + F_POLY, P[P_PAY_S], P[P_PAY_L], v_b, density(c, pos[0]), P[P_PAY_CP],
                  1.0, 1.0, fa, ma);
        matvec(C1, fa, fn);
        for (int i = 0; i < 3; ++i) {
            Fb[0][i] += fn[i];
            Mb[0][i] += ma[i];
        }
    }
    if (F[F_PAR_AERO]) {
        const jet f = ts->f, s = ts->s;
        double cp_x = f.v * P[P_PAR_CP] - L_cm;
        double r_b[3] = {cp_x, cp_x * 0.0, cp_x * 0.0}, pos[3], v_b[3], fa[3], ma[3], fn[3];
        double L_cm_rate = ms->L_x0 * x[NQ + 8] + ms->L_t;
        air_velocity(c, o, 2, r_b, f.d * P[P_PAR_CP] - L_cm_rate, pos, v_b);
        double wake = 1.0;
        if (F[F_WAKE]) { /* Eqs. 26-27 */
            double canopy[3], v_n[3], z = 0.0;
            double fl = f.v * P[P_L1];
            for (int i = 0; i < 3; ++i) canopy[i] = pts[9 + i] + fl * C3[3 * i];
            matvec(C3, v_b, v_n);
            double nrm = sqrt(v_n[0] * v_n[0] + v_n[1] * v_n[1] + v_n[2] * v_n[2]);
            double den = nrm < 1e-12 ? 1e-12 : nrm;
            if (nrm != nrm) den = nrm;
            for (int i = 0; i < 3; ++i) z += (canopy[i] - pts[i]) * (-v_n[i] / den);
            double D = P[P_DB];
            wake = pressure_ratio(P[P_RC] * s.v / D, z / D, P[P_WAKE_A], P[P_WAKE_K], P[P_WAKE_M],
                                  P[P_WAKE_N]);
        }
        aero_load(c, F + F_POLY + 6, P[P_PAR_S], P[P_PAR_L], v_b, density(c, pos[0]), cp_x, s.v,
                  wake, fa, ma);
        matvec(C3, fa, fn);
        for (int i = 0; i < 3; ++i) {
            Fb[2][i] += fn[i];
            Mb[2][i] += ma[i];
        }
    }
    /* joint J2: line twist, and the alignment spring while deploying (Model._joint_j2) */
    {
        double k_tw = P[P_TW_K], c_tw = P[P_TW_C];
        double Q[3] = {0.0, -k_tw * x[6] - c_tw * x[NQ + 6], 0.0};
        int active = 1;
        if (ts->deploying) {
            double w = P[P_AL_W], zeta = P[P_AL_Z];
            double e[3 * NQ] = {0};
            for (int j = 0; j < 3; ++j) e[j * NQ + 5 + j] = 1.0;
            ldl12_solve(A, invd, e, 3); /* columns 5, 6, 7 of M^-1 */
            for (int j = 0; j < 3; ++j) {
                double m_eff = 1.0 / e[j * NQ + 5 + j];
                double kj = m_eff * w * w;
                double cj = 2.0 * zeta * m_eff * w;
                Q[j] = Q[j] - kj * x[5 + j] - cj * x[NQ + 5 + j];
            }
        } else if (k_tw == 0.0 && c_tw == 0.0) {
            active = 0;
        }
        if (active) {
            double G[9], tau[3] = {Q[0], Q[1], Q[2]}, C23[9], t2[3];
            int gp[3];
            for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j) G[3 * i + j] = Om[(6 + j) * NQ + 5 + i]; /* Gamma_3^T */
            if (lu_factor(G, 3, gp)) return ST_SINGULAR_GAMMA3;
            lu_solve(G, 3, gp, tau);
            for (int i = 0; i < 3; ++i)
                for (int j = 0; j < 3; ++j)
                    C23[3 * i + j] = C2[i] * C3[j] + C2[3 + i] * C3[3 + j] + C2[6 + i] * C3[6 + j];
            matvec(C23, tau, t2);
            for (int i = 0; i < 3; ++i) {
                Mb[2][i] += tau[i];
                Mb[1][i] -= t2[i];
            }
        }
    }
    /* Eq. 24: generalized thrust, the captured air's momentum, at O3 */
    {
        double wv[3];
        wind(c, pts[12], wv);
        for (int i = 0; i < 3; ++i) Fb[2][i] += mass_rate[2] * wv[i];
    }

    /* Eq. 3's right side, the bracketed terms */
    for (int k = 0; k < 3; ++k) {
        const double *w = o + PRPS_OFF_OMEGA + 3 * k;
        double Iw[3], Ia[3], Idw[3], wIw[3];
        matvec(ms->inertia[k], w, Iw);
        matvec(ms->inertia[k], o + PRPS_OFF_ALPHA_R + 3 * k, Ia);
        matvec(ms->inertia_rate[k], w, Idw);
        cross(w, Iw, wIw);
        const double *vk = o + PRPS_OFF_V + 3 * k, *ak = o + PRPS_OFF_A_R + 3 * k;
        for (int i = 0; i < 3; ++i) {
            moment[3 * k + i] = Mb[k][i] - Ia[i] - Idw[i] - wIw[i];
            force[3 * k + i] = Fb[k][i] - mass_rate[k] * vk[i] - mass[k] * ak[i];
        }
    }
    return ST_OK;
}

/* One state: dx = f(t, x). */
static int eval_one(const prps_ctx *c, const tstate *ts, const double *x, double *dx)
{
    double o[PRPS_KIN_NOUT], A[NQ * NQ], invd[NQ], moment[9], force[9], b[NQ];
    mstate ms;
    PROF_START(1);
    mass_stage(c, ts, x, &ms);
    PROF_MARK(PROF_MASS);
    prps_kinematics(1, x, x + NQ, ms.kp, 0, 0, 0, o); /* generated (kinematics.c) */
    PROF_MARK(PROF_KIN);
    prps_mass_matrix(o, &ms.inertia[0][0], ms.mass, A); /* Eq. 3's left side (kane.c) */
    PROF_MARK(PROF_MATRIX);
    if (ldl12(A, invd)) return ST_SINGULAR_MASS;
    PROF_MARK(PROF_FACTOR);
    int st = loads_stage(c, ts, x, o, &ms, A, invd, moment, force);
    if (st) return st;
    PROF_MARK(PROF_LOADS);
    prps_generalized_forces(o, moment, force, b); /* Eq. 3's right side (kane.c) */
    ldl12_solve(A, invd, b, 1);
    PROF_MARK(PROF_SOLVE);
    for (int i = 0; i < NQ; ++i) {
        dx[i] = o[PRPS_OFF_QDOT + i];
        dx[NQ + i] = b[i];
    }
    return ST_OK;
}

#ifdef PRPS_VD
/* ---- PRPS_W states at once: the generated parts on vectors (one lane per state) ------------- */
typedef long prps_vl __attribute__((vector_size(sizeof(PRPS_VD))));

/* ldl12 on vectors: the same operations lane by lane; bad[l] != 0 where lane l's pivot <= 0. */
static void ldl12_v(PRPS_VD *A, PRPS_VD *invd, prps_vl *bad)
{
    PRPS_VD W[NQ * NQ];
    prps_vl b = {0};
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
        b |= (prps_vl)(d <= 0.0);
        invd[i] = 1.0 / d;
    }
    *bad = b;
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

/* PRPS_W consecutive states x[l * NX ...]: the same results as eval_one on each, bit for bit
   (tests/test_fastrhs.py compares the batch with single states). */
static void eval_block(const prps_ctx *c, const tstate *ts, const double *x, double *dx,
                       int *status)
{
    enum { W_ = PRPS_W };
    mstate ms[W_];
    PRPS_VD qv[NQ], uv[NQ], pv[7], ov[PRPS_KIN_NOUT], Iv[27], mv[3], Av[NQ * NQ], invdv[NQ];
    PRPS_VD momv[9], forv[9], bv[NQ];
    prps_vl bad;
    double o[PRPS_KIN_NOUT], A[NQ * NQ], invd[NQ], moment[9], force[9];
    PROF_START(W_);
    for (int l = 0; l < W_; ++l) mass_stage(c, ts, x + l * NX, &ms[l]);
    for (int l = 0; l < W_; ++l) {
        const double *xl = x + l * NX;
        for (int i = 0; i < NQ; ++i) {
            qv[i][l] = xl[i];
            uv[i][l] = xl[NQ + i];
        }
        for (int i = 0; i < 7; ++i) pv[i][l] = ms[l].kp[i];
        for (int i = 0; i < 27; ++i) Iv[i][l] = (&ms[l].inertia[0][0])[i];
        for (int i = 0; i < 3; ++i) mv[i][l] = ms[l].mass[i];
    }
    PROF_MARK(PROF_MASS);
    prps_kinematics_v(qv, uv, pv, ov);
    PROF_MARK(PROF_KIN);
    prps_mass_matrix_v(ov, Iv, mv, Av);
    PROF_MARK(PROF_MATRIX);
    ldl12_v(Av, invdv, &bad);
    PROF_MARK(PROF_FACTOR);
    for (int l = 0; l < W_; ++l) {
        int st = bad[l] ? ST_SINGULAR_MASS : ST_OK;
        if (!st) {
            /* the parts of the kernel's output that loads_stage reads (keep in step with it; the
               tests compare every lane with its one-state evaluation, bit for bit) */
            static const int part[][2] = {{PRPS_OFF_C_NB, 27}, {PRPS_OFF_POINTS, 15},
                                          {PRPS_OFF_OMEGA, 9}, {PRPS_OFF_ALPHA_R, 9},
                                          {PRPS_OFF_V, 9}, {PRPS_OFF_A_R, 9}};
            for (int k = 0; k < 6; ++k)
                for (int i = part[k][0]; i < part[k][0] + part[k][1]; ++i) o[i] = ov[i][l];
            for (int j = 0; j < 3; ++j) /* Gamma_3 in Omega */
                for (int i = 0; i < 3; ++i) {
                    int k = PRPS_OFF_OMEGA_P + (6 + j) * NQ + 5 + i;
                    o[k] = ov[k][l];
                }
            if (ts->deploying) { /* the alignment spring solves with the lane's factors */
                for (int i = 0; i < NQ * NQ; ++i) A[i] = Av[i][l];
                for (int i = 0; i < NQ; ++i) invd[i] = invdv[i][l];
            }
            st = loads_stage(c, ts, x + l * NX, o, &ms[l], A, invd, moment, force);
        }
        if (st) { /* the lane's right side is computed anyway, then discarded */
            for (int i = 0; i < 9; ++i) moment[i] = force[i] = 0.0;
        }
        status[l] = st;
        for (int i = 0; i < 9; ++i) {
            momv[i][l] = moment[i];
            forv[i][l] = force[i];
        }
    }
    PROF_MARK(PROF_LOADS);
    prps_generalized_forces_v(ov, momv, forv, bv);
    ldl12_solve_v(Av, invdv, bv);
    for (int l = 0; l < W_; ++l) {
        double *d = dx + l * NX;
        for (int i = 0; i < NQ; ++i) {
            d[i] = ov[PRPS_OFF_QDOT + i][l];
            d[NQ + i] = bv[i][l];
        }
    }
    PROF_MARK(PROF_SOLVE);
}
#endif

/* ---- batch driver ------------------------------------------------------------------------ */
/* The threads share the batch dynamically: each takes the next PRPS_GRAB states from a shared
   counter until none are left, so a core that the host slows down (these machines are shared)
   does less of the work instead of holding the others up. Which thread evaluates a state does
   not change its result (the lanes of a vector are independent and equal the one-state code). */
#define PRPS_GRAB 32 /* a multiple of PRPS_W */

typedef struct {
    const prps_ctx *c;
    const tstate *ts;
    const double *x;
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
        eval_block(bt->c, bt->ts, bt->x + i * NX, bt->dx + i * NX, bt->status + i);
#endif
    for (; i < i1; ++i) bt->status[i] = eval_one(bt->c, bt->ts, bt->x + i * NX, bt->dx + i * NX);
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

#define PRPS_MAX_THREADS 64
#define PRPS_MIN_CHUNK 128 /* states per thread below which a thread does not pay for itself */

prps_ctx *prps_rhs_new(const double *P, const long *F, const double *atm, const double *wind_,
                       const double *aero)
{
    prps_ctx *c = (prps_ctx *)malloc(sizeof(prps_ctx));
    if (!c) return NULL;
    c->P = P;
    c->F = F;
    c->atm = atm;
    c->wind = wind_;
    c->aero = aero;
    return c;
}

void prps_rhs_free(prps_ctx *c) { free(c); }

/* dx (n x 24) = f(t, x (n x 24)); status[i] = 0 or a singular-matrix code. Returns the number
   of states that failed (their dx is NaN). Up to nthreads threads share a large batch. */
long prps_rhs_eval(const prps_ctx *c, long n, double t, const double *x, double *dx, int *status,
                   int nthreads)
{
    tstate ts;
    schedule(c, t, &ts);
    parachute_geometry(c->P, ts.s, ts.f, &ts.geom);
    if (!c->F[F_VARIABLE]) constant_parachute(c->P, &ts.pm);
    else if (!c->F[F_RHO_VARIES]) parachute(c->P, &ts.geom, J(c->P[P_RHO_FROZEN]), &ts.pm);

    long nt = nthreads < 1 ? 1 : (nthreads > PRPS_MAX_THREADS ? PRPS_MAX_THREADS : nthreads);
    if (nt > n / PRPS_MIN_CHUNK) nt = n / PRPS_MIN_CHUNK;
    if (nt < 1) nt = 1;
    batch bt = {c, &ts, x, dx, status, n, 0};
    pthread_t th[PRPS_MAX_THREADS];
    int started[PRPS_MAX_THREADS];
    for (long k = 1; k < nt; ++k) started[k] = pthread_create(&th[k], NULL, run_batch, &bt) == 0;
    run_batch(&bt); /* the caller's thread takes its share too (all of it, if none started) */
    for (long k = 1; k < nt; ++k)
        if (started[k]) pthread_join(th[k], NULL);
    long bad = 0;
    for (long i = 0; i < n; ++i)
        if (status[i]) {
            double *d = dx + i * NX;
            bad++;
            for (int j = 0; j < NX; ++j) d[j] = NAN;
        }
    return bad;
}
