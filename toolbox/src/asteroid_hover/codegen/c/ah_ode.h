/* The integrators' view of an ODE (hand-written, no equations): y' = f(t, y) of dimension n,
 * with an optional Jacobian.  The explicit DOP853 and the stiff solver both take an AhOde, so
 * the plant step of the native FMUs and the compiled closed loop share one integrator each. */
#ifndef AH_ODE_H
#define AH_ODE_H

#include <float.h>
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

/* The largest state an integrator handles: the 18 states of eq 9, the two effort integrals
 * and the robust law's internal states, with room to spare. */
#define AH_ODE_MAX 32

/* dy = f(t, y); ctx is the caller's data (a plant, a closed loop). */
typedef void (*AhOdeFun)(void *ctx, double t, const double *y, double *dy);
/* jac[i * n + j] = d f_i / d y_j at (t, y) (row-major, n x n). */
typedef void (*AhOdeJac)(void *ctx, double t, const double *y, double *jac);

typedef struct {
    int n;          /* 1 .. AH_ODE_MAX */
    AhOdeFun fun;
    AhOdeJac jac;   /* NULL: none (explicit methods do not need one) */
    void *ctx;
} AhOde;

/* What an integrator call returns: done, or why it stopped (a step below the smallest allowed,
 * the step budget spent, a non-finite state or derivative). */
enum { AH_ODE_OK = 0, AH_ODE_COLLAPSE = 1, AH_ODE_BUDGET = 2, AH_ODE_NONFINITE = 3 };
/* A dense integrator with a stiffness choice stopped at its point for the other method (ah_stiff_choice.h). */
enum { AH_ODE_SWITCH = 16 };

/* 1 if the n values of x are all finite, else 0 (the integrators' and the master's check). */
static inline int ah_all_finite(const double *x, int n)
{
    for (int i = 0; i < n; i++) if (!isfinite(x[i])) return 0;
    return 1;
}

/* What an integration cost; the counters add up over calls. */
typedef struct {
    double nfev, njev, naccept, nreject, ndecomp;
} AhOdeCounters;

/* The stiff integrators' shared numerics (ah_rosenbrock.c, ah_radau.c). */

/* In-place LU with partial pivoting of the leading m x m block of a (row stride n): 0, or -1 when
 * singular. */
static inline int ah_lu_factor(double *a, int m, int n, int *piv)
{
    for (int c = 0; c < m; c++) {
        int p = c;
        double best = fabs(a[c * n + c]);
        for (int r = c + 1; r < m; r++) {
            if (fabs(a[r * n + c]) > best) { best = fabs(a[r * n + c]); p = r; }
        }
        if (!(best > 0.0) || !isfinite(best)) return -1;
        piv[c] = p;
        if (p != c) {
            for (int j = 0; j < m; j++) { double tmp = a[c * n + j]; a[c * n + j] = a[p * n + j]; a[p * n + j] = tmp; }
        }
        double inv = 1.0 / a[c * n + c];
        for (int r = c + 1; r < m; r++) {
            double f = a[r * n + c] * inv;
            a[r * n + c] = f;
            if (f != 0.0) for (int j = c + 1; j < m; j++) a[r * n + j] -= f * a[c * n + j];
        }
    }
    return 0;
}

static inline void ah_lu_solve(const double *a, int m, int n, const int *piv, double *b)
{
    for (int c = 0; c < m; c++) {
        if (piv[c] != c) { double tmp = b[c]; b[c] = b[piv[c]]; b[piv[c]] = tmp; }
    }
    /* Each row's sum in a register, its terms in the order that leaves the value just solved for
     * (b[i - 1], b[i + 1]) last: the other terms are summed while it is computed (the back
     * substitution in the opposite order waited on each division: about 30 % of the C time of a
     * Monte Carlo case with noise). */
    for (int i = 1; i < m; i++) {
        double acc = b[i];
        for (int j = 0; j < i; j++) acc -= a[i * n + j] * b[j];
        b[i] = acc;
    }
    for (int i = m - 1; i >= 0; i--) {
        double acc = b[i];
        for (int j = m - 1; j > i; j--) acc -= a[i * n + j] * b[j];
        b[i] = acc / a[i * n + i];
    }
}

/* The number of leading states the others do not feed: n less the trailing columns of J that are
 * all zero (quadratures, such as the effort integrals). */
static inline int ah_fed(const double *J, int n)
{
    int m = n;
    while (m > 1) {
        for (int i = 0; i < n; i++) if (J[i * n + m - 1] != 0.0) return m;
        m--;
    }
    return m;
}

static inline double ah_rms_scaled(const double *x, const double *scale, int n)
{
    double acc = 0.0;
    for (int i = 0; i < n; i++) { double v = x[i] / scale[i]; acc += v * v; }
    return sqrt(acc / n);
}

/* Hairer's starting step (scipy's select_initial_step) for a method of order `order` with the tolerances
 * rtol, atol[0..n-1] and the largest step max_step; its probe of f stays within [t, t1]. */
static inline double ah_initial_step(double rtol, const double *atol, double max_step, int order, const AhOde *ode,
                                     double t, const double *y, const double *f0, double t1, AhOdeCounters *count)
{
    const int n = ode->n;
    double scale[AH_ODE_MAX], y1[AH_ODE_MAX], f1[AH_ODE_MAX], df[AH_ODE_MAX];
    for (int i = 0; i < n; i++) scale[i] = atol[i] + fabs(y[i]) * rtol;
    double d0 = ah_rms_scaled(y, scale, n), d1 = ah_rms_scaled(f0, scale, n);
    double h0 = fmin((d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1, t1 - t);
    for (int i = 0; i < n; i++) y1[i] = y[i] + h0 * f0[i];
    ode->fun(ode->ctx, t + h0, y1, f1);
    count->nfev += 1;
    for (int i = 0; i < n; i++) df[i] = f1[i] - f0[i];
    double dm = fmax(d1, ah_rms_scaled(df, scale, n) / h0);
    double h1 = dm <= 1e-15 ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / dm, 1.0 / (order + 1));
    return fmin(fmin(100.0 * h0, h1), max_step);
}

/* J = df/dy at (t, y): ode->jac, or forward differences with steps sqrt(eps) max(|y_j|, atol_j / rtol). */
static inline void ah_jacobian(double rtol, const double *atol, const AhOde *ode, double t, const double *y,
                               const double *f0, double *J, AhOdeCounters *count)
{
    const int n = ode->n;
    if (ode->jac) {
        ode->jac(ode->ctx, t, y, J);
        count->njev += 1;
        return;
    }
    double yp[AH_ODE_MAX], fp[AH_ODE_MAX];
    memcpy(yp, y, sizeof(double) * (size_t)n);
    for (int j = 0; j < n; j++) {
        yp[j] = y[j] + sqrt(DBL_EPSILON) * fmax(fabs(y[j]), atol[j] / rtol);
        double d = yp[j] - y[j];
        ode->fun(ode->ctx, t, yp, fp);
        for (int i = 0; i < n; i++) J[i * n + j] = (fp[i] - f0[i]) / d;
        yp[j] = y[j];
    }
    count->nfev += n;
}

/* f0 = f(t, y), checked (status AH_ODE_OK or NONFINITE with msg). */
static inline int ah_derivative(const AhOde *ode, double t, const double *y, double *f0, AhOdeCounters *count,
                                char *msg, size_t nmsg)
{
    ode->fun(ode->ctx, t, y, f0);
    count->nfev += 1;
    if (ah_all_finite(f0, ode->n)) return AH_ODE_OK;
    snprintf(msg, nmsg, "non-finite derivative at t = %.9g s", t);
    return AH_ODE_NONFINITE;
}

/* The message and status of a spent step budget. */
static inline int ah_budget_spent(double t0, double t1, double t, double steps, double max_steps, char *msg,
                                  size_t nmsg)
{
    snprintf(msg, nmsg, "more than %.0f steps between t = %.9g s and %.9g s (mean step %.3g s, at t = %.9g s): "
             "the step budget is spent", max_steps, t0, t1, (t - t0) / steps, t);
    return AH_ODE_BUDGET;
}

/* One accepted step of a one-step method (its state s) from (t, y), f0 = f(t, y), towards t1 (the last one
 * clipped to land on it; f only called within [t0, t1]): y_new and *t_new; AH_ODE_OK, or why not (msg). */
typedef int (*AhOdeStep)(void *s, const AhOde *ode, double t0, double t, const double *y, const double *f0,
                         double t1, double *y_new, double *t_new, AhOdeCounters *count, char *msg, size_t nmsg);

/* The landing driver of ah_rosenbrock_integrate and ah_radau_integrate: y(*tp) to exactly t1 by the steps of
 * `step` (at most max_steps), *h the method's proposed step (NAN: Hairer's starting step for a method of
 * order `order`, with rtol, atol and max_step); the statuses of ah_rosenbrock.h. */
static inline int ah_ode_integrate(AhOdeStep step, void *s, double *h, double rtol, const double *atol,
                                   double max_step, int order, const AhOde *ode, double *tp, double *y, double t1,
                                   double max_steps, AhOdeCounters *count, char *msg, size_t nmsg)
{
    const int n = ode->n;
    const double t0 = *tp;
    double t = t0, f0[AH_ODE_MAX], y_new[AH_ODE_MAX];
    AhOdeCounters spare = {0};
    if (!count) count = &spare;
    if (!(t1 >= t)) {
        snprintf(msg, nmsg, "t1 = %.9g s is before t = %.9g s (or not a number)", t1, t);
        return -1;
    }
    if (t1 == t) return AH_ODE_OK;
    int status = ah_derivative(ode, t, y, f0, count, msg, nmsg);
    if (status != AH_ODE_OK) return status;
    if (isnan(*h)) *h = ah_initial_step(rtol, atol, max_step, order, ode, t, y, f0, t1, count);
    double steps = 0.0;
    while (t < t1) {
        status = step(s, ode, t0, t, y, f0, t1, y_new, &t, count, msg, nmsg);
        if (status != AH_ODE_OK) { *tp = t; return status; }
        memcpy(y, y_new, sizeof(double) * (size_t)n);
        steps += 1.0;
        if (t < t1) {
            if (steps >= max_steps) { *tp = t; return ah_budget_spent(t0, t1, t, steps, max_steps, msg, nmsg); }
            status = ah_derivative(ode, t, y, f0, count, msg, nmsg);
            if (status != AH_ODE_OK) { *tp = t; return status; }
        }
    }
    *tp = t1;
    return AH_ODE_OK;
}

/* After an accepted step of a stiff method with dense output (J: the Jacobian of the step h; attempts: 1 + its
 * rejections; h_next: the step proposed next): nonzero stops the run there (AH_ODE_SWITCH). */
typedef int (*AhStiffStepHook)(void *ctx, const double *J, double h, double attempts, double h_next);

/* What a stiff method with dense output shares with the other (RODAS4's AhRosenbrockDense, Radau's
 * AhRadauDense): the steps end only at t_stop (an input's jump, the run's end), f is only called within
 * [t_lo, t_stop], y between the step ends is the method's interpolant of the last step.  Plain data. */
typedef struct {
    double t, y[AH_ODE_MAX], f[AH_ODE_MAX];   /* the end of the last step (f there when have_f) */
    double t_lo;                    /* where the stretch started */
    double t_old;                   /* where the last step started */
    int have_f;
    double h_first;                 /* the first step since the last start (NAN: none yet) */
    AhStiffStepHook on_step;        /* NULL, or asked after each accepted step (the automatic choice) */
    void *on_step_ctx;              /* its first argument */
} AhStiffDense;

/* A stiff method as the dense driver calls it: its state s, one accepted step from (t, y), f0 = f(t, y),
 * towards t1 (the last one clipped to land on it; f only called within [t_lo, t1]) giving y_new, *t_new,
 * *h_taken and the attempts, and keeping the step's interpolant and its Jacobian J; the interpolant at t; the
 * proposed step *h (NAN: Hairer's starting step for a method of order `order`, with rtol, atol, max_step). */
typedef struct {
    void *s;
    int (*step)(void *s, const AhOde *ode, double t, const double *y, const double *f0, double t_lo, double t1,
                double *y_new, double *t_new, double *h_taken, double *attempts, AhOdeCounters *count, char *msg,
                size_t nmsg);
    void (*interpolate)(const void *s, int n, double t, double *y_out);
    const double *J;
    double *h, rtol, max_step;
    const double *atol;
    int order;
} AhStiffMethod;

/* (Re)start a dense run at (t, y). */
static inline void ah_stiff_dense_start(AhStiffDense *d, double t, const double *y, int n)
{
    d->t = d->t_lo = d->t_old = t;
    memcpy(d->y, y, sizeof(double) * (size_t)n);
    d->have_f = 0;
    d->h_first = NAN;
}

/* The dense driver of ah_rosenbrock_dense_to and ah_radau_dense_to: y(t_out) into y_out, t_out in
 * [d->t_old, t_stop], by m's steps clipped to t_stop only until one ends at or after t_out (at most max_steps
 * of them), then y there or m's interpolant; statuses and messages as ah_rosenbrock_integrate (d->t, d->y: the
 * last accepted point); -1 when t_out is out of range; AH_ODE_SWITCH when d->on_step stops it after a step
 * (at d->t, before t_out). */
static inline int ah_stiff_dense_to(AhStiffDense *d, const AhStiffMethod *m, const AhOde *ode, double t_out,
                                    double t_stop, double *y_out, double max_steps, AhOdeCounters *count, char *msg,
                                    size_t nmsg)
{
    const int n = ode->n;
    const double t0 = d->t;
    if (!(t_out >= d->t_old && t_out <= t_stop)) {
        snprintf(msg, nmsg, "t = %.9g s is outside [%.9g, %.9g] s", t_out, d->t_old, t_stop);
        return -1;
    }
    double steps = 0.0;
    while (d->t < t_out) {
        if (steps > 0.0 && steps >= max_steps) return ah_budget_spent(t0, t_out, d->t, steps, max_steps, msg, nmsg);
        if (!d->have_f) {
            int status = ah_derivative(ode, d->t, d->y, d->f, count, msg, nmsg);
            if (status != AH_ODE_OK) return status;
            d->have_f = 1;
        }
        if (isnan(*m->h))
            *m->h = ah_initial_step(m->rtol, m->atol, m->max_step, m->order, ode, d->t, d->y, d->f, t_stop, count);
        double y_new[AH_ODE_MAX], t_new, h, attempts;
        int status = m->step(m->s, ode, d->t, d->y, d->f, d->t_lo, t_stop, y_new, &t_new, &h, &attempts, count, msg,
                             nmsg);
        if (status != AH_ODE_OK) return status;
        memcpy(d->y, y_new, sizeof(double) * (size_t)n);
        d->t_old = d->t;
        d->t = t_new;
        if (isnan(d->h_first)) d->h_first = h;
        d->have_f = 0;
        steps += 1.0;
        if (d->on_step && d->on_step(d->on_step_ctx, m->J, h, attempts, fmin(*m->h, m->max_step)) && d->t < t_out)
            return AH_ODE_SWITCH;
    }
    if (t_out == d->t) memcpy(y_out, d->y, sizeof(double) * (size_t)n);
    else m->interpolate(m->s, n, t_out, y_out);
    return AH_ODE_OK;
}

#endif
