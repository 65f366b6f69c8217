/* Radau IIA of order 5 on an AhOde (ah_radau.h; hand-written numerics, the constants from
 * core/radau_tableau.py through ah_equations.h).  core/radau.py is its twin: each sum here is summed
 * there in the same order. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ah_equations.h"
#include "ah_radau.h"

enum { NMAX = AH_ODE_MAX, MAX_NONFINITE = 10 };

int ah_radau_init(AhRadau *s, int n, double rtol, const double *atol, double max_step, double min_step, char *msg,
                  size_t nmsg)
{
    AhRosenbrock check;   /* the same settings and rules as RODAS4's */
    if (ah_rosenbrock_init(&check, n, rtol, atol, max_step, min_step, msg, nmsg) != 0) return -1;
    memset(s, 0, sizeof *s);
    memcpy(s->atol, check.atol, sizeof s->atol);
    s->rtol = rtol;
    s->max_step = max_step;
    s->min_step = min_step;
    s->newton_tol = fmax(10.0 * DBL_EPSILON / rtol, fmin(0.03, sqrt(rtol)));
    s->h = s->h_prev = s->err_prev = s->lu_h = s->t_q = NAN;
    s->jac = AH_RADAU_JAC_RENEW;
    return 0;
}

/* Complex in-place LU with partial pivoting (|re| + |im|) of the leading m x m block of (ar, ai) (row
 * stride n): 0, or -1 when singular. */
static int lu_factor_complex(double *ar, double *ai, int m, int n, int *piv)
{
    for (int c = 0; c < m; c++) {
        int p = c;
        double best = fabs(ar[c * n + c]) + fabs(ai[c * n + c]);
        for (int r = c + 1; r < m; r++) {
            double v = fabs(ar[r * n + c]) + fabs(ai[r * n + c]);
            if (v > best) { best = v; p = r; }
        }
        if (!(best > 0.0) || !isfinite(best)) return -1;
        piv[c] = p;
        if (p != c) {
            for (int j = 0; j < m; j++) {
                double tr = ar[c * n + j], ti = ai[c * n + j];
                ar[c * n + j] = ar[p * n + j];
                ai[c * n + j] = ai[p * n + j];
                ar[p * n + j] = tr;
                ai[p * n + j] = ti;
            }
        }
        double dr = ar[c * n + c], di = ai[c * n + c], d2 = dr * dr + di * di;
        double ir = dr / d2, ii = -di / d2;
        for (int r = c + 1; r < m; r++) {
            double xr = ar[r * n + c], xi = ai[r * n + c];
            double fr = xr * ir - xi * ii, fi = xr * ii + xi * ir;
            ar[r * n + c] = fr;
            ai[r * n + c] = fi;
            if (fr != 0.0 || fi != 0.0) {
                for (int j = c + 1; j < m; j++) {
                    double cr = ar[c * n + j], ci = ai[c * n + j];
                    ar[r * n + j] -= fr * cr - fi * ci;
                    ai[r * n + j] -= fr * ci + fi * cr;
                }
            }
        }
    }
    return 0;
}

/* (br + i bi) / (dr + i di). */
static void divide(double br, double bi, double dr, double di, double *xr, double *xi)
{
    double d2 = dr * dr + di * di;
    *xr = (br * dr + bi * di) / d2;
    *xi = (bi * dr - br * di) / d2;
}

/* Solve with the complex LU of lu_factor_complex (b in place). */
static void lu_solve_complex(const double *ar, const double *ai, int m, int n, const int *piv, double *br,
                             double *bi)
{
    for (int c = 0; c < m; c++) {
        if (piv[c] != c) {
            double tr = br[c], ti = bi[c];
            br[c] = br[piv[c]];
            bi[c] = bi[piv[c]];
            br[piv[c]] = tr;
            bi[piv[c]] = ti;
        }
    }
    for (int i = 1; i < m; i++) {
        double sr = br[i], si = bi[i];
        for (int j = 0; j < i; j++) {
            double lr = ar[i * n + j], li = ai[i * n + j];
            sr -= lr * br[j] - li * bi[j];
            si -= lr * bi[j] + li * br[j];
        }
        br[i] = sr;
        bi[i] = si;
    }
    for (int i = m - 1; i >= 0; i--) {
        double sr = br[i], si = bi[i];
        for (int j = m - 1; j > i; j--) {
            double ur = ar[i * n + j], ui = ai[i * n + j];
            sr -= ur * br[j] - ui * bi[j];
            si -= ur * bi[j] + ui * br[j];
        }
        divide(sr, si, ar[i * n + i], ai[i * n + i], &br[i], &bi[i]);
    }
}

/* The real and the complex LU for step h from s->J: 0, or -1 when singular. */
static int factor(AhRadau *s, int n, double h, AhOdeCounters *count)
{
    const double mr = AH_RAD_MU_REAL / h, cr = AH_RAD_ALPHA / h, ci = -AH_RAD_BETA / h;
    for (int i = 0; i < n * n; i++) {
        s->lu_re[i] = s->lu_cr[i] = -s->J[i];
        s->lu_ci[i] = 0.0;
    }
    for (int i = 0; i < n; i++) {
        s->lu_re[i * n + i] += mr;
        s->lu_cr[i * n + i] += cr;
        s->lu_ci[i * n + i] = ci;
    }
    count->ndecomp += 2;
    s->lu_h = NAN;
    if (ah_lu_factor(s->lu_re, s->m, n, s->piv_re) != 0) return -1;
    if (lu_factor_complex(s->lu_cr, s->lu_ci, s->m, n, s->piv_c) != 0) return -1;
    s->lu_h = h;
    return 0;
}

/* (mu/h I - J) x = b in place (the states past s->m from the others). */
static void solve_real(const AhRadau *s, int n, double *b)
{
    const double mr = AH_RAD_MU_REAL / s->lu_h;
    ah_lu_solve(s->lu_re, s->m, n, s->piv_re, b);
    for (int i = s->m; i < n; i++) {
        double acc = b[i];
        for (int j = 0; j < s->m; j++) acc -= s->lu_re[i * n + j] * b[j];
        b[i] = acc / mr;
    }
}

/* ((alpha - i beta)/h I - J) x = b in place. */
static void solve_complex(const AhRadau *s, int n, double *br, double *bi)
{
    lu_solve_complex(s->lu_cr, s->lu_ci, s->m, n, s->piv_c, br, bi);
    for (int i = s->m; i < n; i++) {
        double sr = br[i], si = bi[i];
        for (int j = 0; j < s->m; j++) { sr -= s->lu_cr[i * n + j] * br[j]; si -= s->lu_cr[i * n + j] * bi[j]; }
        divide(sr, si, AH_RAD_ALPHA / s->lu_h, -AH_RAD_BETA / s->lu_h, &br[i], &bi[i]);
    }
}

/* Newton's start for step h from (t, y): the last step's collocation polynomial at t + c_i h (when
 * it ends at t), else zero. */
static void predict(const AhRadau *s, int n, double t, const double *y, double h, double Z[3][NMAX])
{
    int have = s->have_q && t == s->t_q;
    for (int i = 0; i < 3; i++) {
        double x = (t + ah_rad_nodes[i] * h - s->t_old) / s->h_old, x2 = x * x, x3 = x2 * x;
        for (int c = 0; c < n; c++)
            Z[i][c] = have ? (s->y_old[c] + (s->q[0][c] * x + s->q[1][c] * x2 + s->q[2][c] * x3)) - y[c] : 0.0;
    }
}

/* The simplified Newton iteration on the collocation system from Z (in place): 1 converged, 0 not
 * (diverging, or too slow to reach the tolerance), -1 a non-finite stage or increment; the
 * iterations taken and the last contraction rate (NAN: none). */
static int newton(const AhRadau *s, const AhOde *ode, double t, const double *y, double h, const double *scale,
                  double Z[3][NMAX], int *iterations, double *rate, AhOdeCounters *count)
{
    const int n = ode->n;
    const double mr = AH_RAD_MU_REAL / h, ar = AH_RAD_ALPHA / h, br = AH_RAD_BETA / h;
    double W[3][NMAX], F[3][NMAX], ys[NMAX], d0[NMAX], d1[NMAX], d2[NMAX], norm_old = NAN;
    const double *ti = ah_rad_ti, *T = ah_rad_t;
    for (int i = 0; i < 3; i++)
        for (int c = 0; c < n; c++) W[i][c] = ti[i * 3] * Z[0][c] + ti[i * 3 + 1] * Z[1][c] + ti[i * 3 + 2] * Z[2][c];
    *rate = NAN;
    for (int k = 0; k < AH_RAD_NEWTON_MAXITER; k++) {
        *iterations = k + 1;
        for (int i = 0; i < 3; i++) {
            for (int c = 0; c < n; c++) ys[c] = y[c] + Z[i][c];
            ode->fun(ode->ctx, t + ah_rad_nodes[i] * h, ys, F[i]);
            count->nfev += 1;
            if (!ah_all_finite(F[i], n)) return -1;
        }
        for (int c = 0; c < n; c++) {
            /* (alpha - i beta)/h (W1 + i W2) = (ar W1 + br W2) + i (ar W2 - br W1) */
            d0[c] = ti[0] * F[0][c] + ti[1] * F[1][c] + ti[2] * F[2][c] - mr * W[0][c];
            d1[c] = ti[3] * F[0][c] + ti[4] * F[1][c] + ti[5] * F[2][c] - (ar * W[1][c] + br * W[2][c]);
            d2[c] = ti[6] * F[0][c] + ti[7] * F[1][c] + ti[8] * F[2][c] - (ar * W[2][c] - br * W[1][c]);
        }
        solve_real(s, n, d0);
        solve_complex(s, n, d1, d2);
        double acc = 0.0;
        for (int c = 0; c < n; c++) {
            double a = d0[c] / scale[c], b = d1[c] / scale[c], e = d2[c] / scale[c];
            acc += a * a + b * b + e * e;
        }
        double norm = sqrt(acc / (3 * n));
        if (!isfinite(norm)) return -1;
        if (k > 0) {
            *rate = norm / norm_old;
            if (*rate >= 1.0 || pow(*rate, AH_RAD_NEWTON_MAXITER - k) / (1.0 - *rate) * norm > s->newton_tol) return 0;
        }
        for (int c = 0; c < n; c++) {
            W[0][c] += d0[c];
            W[1][c] += d1[c];
            W[2][c] += d2[c];
        }
        for (int i = 0; i < 3; i++)
            for (int c = 0; c < n; c++) Z[i][c] = T[i * 3] * W[0][c] + T[i * 3 + 1] * W[1][c] + T[i * 3 + 2] * W[2][c];
        if (norm == 0.0 || (k > 0 && *rate / (1.0 - *rate) * norm < s->newton_tol)) return 1;
        norm_old = norm;
    }
    return 0;
}

/* The embedded error of the step h from (t, y) to y_new with increments Z: its norm (inf: non-finite);
 * refine: once more through f (after a rejection, for the stiff components; radau5.f). */
static double error_norm(const AhRadau *s, const AhOde *ode, int n, double t, const double *y, const double *f0,
                         const double *y_new, double h, double Z[3][NMAX], int refine, AhOdeCounters *count)
{
    double ze[NMAX], e[NMAX], scale[NMAX];
    for (int c = 0; c < n; c++) {
        ze[c] = (ah_rad_e[0] * Z[0][c] + ah_rad_e[1] * Z[1][c] + ah_rad_e[2] * Z[2][c]) / h;
        e[c] = f0[c] + ze[c];
        scale[c] = s->atol[c] + s->rtol * fmax(fabs(y[c]), fabs(y_new[c]));
    }
    solve_real(s, n, e);
    double norm = ah_rms_scaled(e, scale, n);
    if (refine && norm > 1.0 && isfinite(norm)) {
        double ys[NMAX], fe[NMAX];
        for (int c = 0; c < n; c++) ys[c] = y[c] + e[c];
        ode->fun(ode->ctx, t, ys, fe);
        count->nfev += 1;
        for (int c = 0; c < n; c++) e[c] = fe[c] + ze[c];
        solve_real(s, n, e);
        norm = ah_rms_scaled(e, scale, n);
    }
    return isfinite(norm) ? norm : INFINITY;
}

/* err^(-1/4) with Gustafsson's predictive correction from the last accepted step (scipy's
 * predict_factor). */
static double predicted_factor(const AhRadau *s, double h, double err)
{
    double multiplier = (isnan(s->h_prev) || err == 0.0) ? 1.0
        : h / s->h_prev * pow(s->err_prev / err, -AH_RAD_ERROR_EXPONENT);
    return fmin(1.0, multiplier) * pow(err, AH_RAD_ERROR_EXPONENT);
}

/* One accepted step from (t, y), f0 = f(t, y), towards t1 (the last one clipped to land on it): y_new,
 * *t_new, *h_taken and the attempts (1 + its rejections); the status (AH_ODE_OK, COLLAPSE, NONFINITE). */
static int step(AhRadau *s, const AhOde *ode, double t, const double *y, const double *f0, double t1, double *y_new,
                double *t_new, double *h_taken, double *attempts, AhOdeCounters *count, char *msg, size_t nmsg)
{
    const int n = ode->n;
    double Z[3][NMAX], scale[NMAX], h, err = INFINITY, rate = NAN, safety = AH_RAD_SAFETY;
    int rejected = 0, nonfinite = 0, iterations = 0;
    if (s->jac == AH_RADAU_JAC_RENEW) {
        ah_jacobian(s->rtol, s->atol, ode, t, y, f0, s->J, count);
        s->jac = AH_RADAU_JAC_CURRENT;
        s->m = ah_fed(s->J, n);
        s->lu_h = NAN;
    }
    for (int c = 0; c < n; c++) scale[c] = s->atol[c] + fabs(y[c]) * s->rtol;
    double h_abs = fmin(s->h, s->max_step);
    *attempts = 0.0;
    for (;;) {
        h = fmin(h_abs, t1 - t);   /* the last step lands on t1; a clipped step is no collapse */
        if (h_abs < s->min_step && nonfinite) {
            snprintf(msg, nmsg, "non-finite state or derivative near t = %.9g s (the step shrank to %.3g s, "
                     "below min_step = %g s)", t, h_abs, s->min_step);
            return AH_ODE_NONFINITE;
        }
        if (h_abs < s->min_step) {
            snprintf(msg, nmsg, "step size collapsed to %.3g s at t = %.9g s (below min_step = %g s): the "
                     "right-hand side is not smooth enough here even for the stiff integrator, or the "
                     "tolerance is too tight for double precision", h_abs, t, s->min_step);
            return AH_ODE_COLLAPSE;
        }
        *attempts += 1.0;
        int converged;
        for (;;) {   /* Newton; on a failure with an old Jacobian, again with a fresh one */
            predict(s, n, t, y, h, Z);
            converged = (s->lu_h == h || factor(s, n, h, count) == 0)
                ? newton(s, ode, t, y, h, scale, Z, &iterations, &rate, count) : -1;
            if (converged == 1 || s->jac == AH_RADAU_JAC_CURRENT) break;
            ah_jacobian(s->rtol, s->atol, ode, t, y, f0, s->J, count);
            s->jac = AH_RADAU_JAC_CURRENT;
            s->m = ah_fed(s->J, n);
            s->lu_h = NAN;
        }
        if (converged == 1) {
            for (int c = 0; c < n; c++) y_new[c] = y[c] + Z[2][c];
            err = ah_all_finite(y_new, n) ? error_norm(s, ode, n, t, y, f0, y_new, h, Z, rejected, count) : INFINITY;
        }
        /* a singular matrix or a non-finite stage: a smaller step */
        if (converged == -1 || (converged == 1 && !isfinite(err))) {
            count->nreject += 1;
            if (++nonfinite >= MAX_NONFINITE) {
                snprintf(msg, nmsg, "non-finite state or derivative near t = %.9g s (%d attempts down to "
                         "h = %.3g s)", t, MAX_NONFINITE, h);
                return AH_ODE_NONFINITE;
            }
            h_abs = h * AH_RAD_MIN_FACTOR;
            rejected = 1;
            continue;
        }
        nonfinite = 0;
        if (converged == 0) {   /* Newton failed with a fresh Jacobian: half the step */
            count->nreject += 1;
            h_abs = 0.5 * h;
            rejected = 1;
            continue;
        }
        safety = AH_RAD_SAFETY * (2 * AH_RAD_NEWTON_MAXITER + 1) / (2 * AH_RAD_NEWTON_MAXITER + iterations);
        if (err <= 1.0) break;
        h_abs = h * fmax(AH_RAD_MIN_FACTOR, safety * predicted_factor(s, h, err));
        rejected = 1;
        count->nreject += 1;
    }
    count->naccept += 1;
    double fac = fmin(AH_RAD_MAX_FACTOR, safety * predicted_factor(s, h, err));
    int renew = iterations > 2 && rate > AH_RAD_JACOBIAN_RATE;
    if (rejected) fac = fmin(1.0, fac);
    if (!renew && fac >= 1.0 && fac <= AH_RAD_KEEP_FACTOR) fac = 1.0;   /* h and the LUs kept */
    s->h_prev = h;
    s->err_prev = fmax(1e-2, err);
    s->h = fmax(h < h_abs ? h_abs : 0.0, h * fac);   /* a landing keeps the natural step */
    s->jac = renew ? AH_RADAU_JAC_RENEW : AH_RADAU_JAC_OLD;
    *t_new = (h == t1 - t) ? t1 : t + h;
    /* the collocation polynomial of the step */
    for (int k = 0; k < 3; k++)
        for (int c = 0; c < n; c++)
            s->q[k][c] = Z[0][c] * ah_rad_p[k] + Z[1][c] * ah_rad_p[3 + k] + Z[2][c] * ah_rad_p[6 + k];
    memcpy(s->y_old, y, sizeof(double) * (size_t)n);
    s->t_old = t;
    s->h_old = h;
    s->t_q = *t_new;
    s->have_q = 1;
    *h_taken = h;
    return AH_ODE_OK;
}

/* step() as an AhOdeStep. */
static int landing_step(void *s, const AhOde *ode, double t0, double t, const double *y, const double *f0, double t1,
                        double *y_new, double *t_new, AhOdeCounters *count, char *msg, size_t nmsg)
{
    double h, attempts;
    (void)t0;   /* Radau calls f at t + c_i h only: within [t, t1] */
    return step(s, ode, t, y, f0, t1, y_new, t_new, &h, &attempts, count, msg, nmsg);
}

int ah_radau_integrate(AhRadau *s, const AhOde *ode, double *tp, double *y, double t1, double max_steps,
                       AhOdeCounters *count, char *msg, size_t nmsg)
{
    return ah_ode_integrate(landing_step, s, &s->h, s->rtol, s->atol, s->max_step, AH_RAD_ERROR_ORDER, ode, tp, y,
                            t1, max_steps, count, msg, nmsg);
}

void ah_radau_dense_start(AhRadauDense *d, double t, const double *y, int n)
{
    ah_stiff_dense_start(&d->d, t, y, n);
    d->r.t_old = t;
    d->r.h_old = 0.0;
    d->r.have_q = 0;
    if (d->r.jac == AH_RADAU_JAC_CURRENT) d->r.jac = AH_RADAU_JAC_OLD;
    memcpy(d->r.y_old, y, sizeof(double) * (size_t)n);
}

/* step() as an AhStiffMethod's (s: an AhRadauDense; Radau calls f at t + c_i h only: within [t, t1]). */
static int dense_step(void *s, const AhOde *ode, double t, const double *y, const double *f0, double t_lo, double t1,
                      double *y_new, double *t_new, double *h_taken, double *attempts, AhOdeCounters *count, char *msg,
                      size_t nmsg)
{
    (void)t_lo;
    return step(&((AhRadauDense *)s)->r, ode, t, y, f0, t1, y_new, t_new, h_taken, attempts, count, msg, nmsg);
}

/* The collocation polynomial of the last step at t. */
static void interpolate(const void *s, int n, double t, double *y_out)
{
    const AhRadau *r = &((const AhRadauDense *)s)->r;
    double x = (t - r->t_old) / r->h_old, x2 = x * x, x3 = x2 * x;
    for (int c = 0; c < n; c++) y_out[c] = r->y_old[c] + (r->q[0][c] * x + r->q[1][c] * x2 + r->q[2][c] * x3);
}

int ah_radau_dense_to(AhRadauDense *d, const AhOde *ode, double t_out, double t_stop, double *y_out, double max_steps,
                      AhOdeCounters *count, char *msg, size_t nmsg)
{
    AhStiffMethod m = {d, dense_step, interpolate, d->r.J, &d->r.h, d->r.rtol, d->r.max_step, d->r.atol,
                       AH_RAD_ERROR_ORDER};
    return ah_stiff_dense_to(&d->d, &m, ode, t_out, t_stop, y_out, max_steps, count, msg, nmsg);
}
