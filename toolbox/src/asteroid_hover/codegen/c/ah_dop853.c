/* DOP853 on an AhOde (hand-written numerics): core.integrator.DOP853 step for step, with the
 * generated tableau (ah_dop853_*) and stabilised step-size controller (AH_SAFETY, AH_BETA, ...). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ah_dop853.h"
#include "ah_equations.h"

static double rms_scaled(const double *x, const double *scale, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; i++) { double v = x[i] / scale[i]; s += v * v; }
    return sqrt(s / (double)n);
}

/* Hairer's starting step (core.integrator.DOP853._initial_step). */
static double initial_step(const AhDop853 *o, const AhOde *ode, double t, const double *y, const double *f0,
                           AhOdeCounters *count)
{
    int n = ode->n;
    double scale[AH_ODE_MAX], y1[AH_ODE_MAX], f1[AH_ODE_MAX], df[AH_ODE_MAX];
    for (int i = 0; i < n; i++) scale[i] = o->atol[i] + fabs(y[i]) * o->rtol;
    double d0 = rms_scaled(y, scale, n), d1 = rms_scaled(f0, scale, n);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    for (int i = 0; i < n; i++) y1[i] = y[i] + h0 * f0[i];
    ode->fun(ode->ctx, t + h0, y1, f1);
    count->nfev += 1;
    for (int i = 0; i < n; i++) df[i] = f1[i] - f0[i];
    double d2 = rms_scaled(df, scale, n) / h0;
    double dm = fmax(d1, d2);
    double h1 = dm <= 1e-15 ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / dm, 1.0 / 8.0);
    return fmin(fmin(100.0 * h0, h1), o->max_step);
}

/* out[i] = base[i] + sum over the stages j < m of (w coef[j]) K[j][i] (base NULL: no base term), for
 * i < n.  For each component the terms are added in stage order starting from 0.0 and the zero weights
 * are skipped, as a component-by-component loop would (the same bits).  The components go four at a
 * time with the stage loop inside, so that the four sums stay in registers (the compiler pairs them
 * into vector operations); summing into an array in memory instead, stage by stage, stalls on
 * storing and reloading it (measured: 360 against 256 ns for a step's sums of 20 components). */
static void combine(double *out, const double *base, double w, const double *coef, int m,
                    const double K[][AH_ODE_MAX], int n)
{
    const double *row[AH_N_STAGES_EXTENDED];
    double c[AH_N_STAGES_EXTENDED];
    int k = 0;
    for (int j = 0; j < m; j++) {
        double v = w * coef[j];
        if (v != 0.0) { row[k] = K[j]; c[k++] = v; }
    }
    int i = 0;
    for (; i + 4 <= n; i += 4) {
        double a0 = 0.0, a1 = 0.0, a2 = 0.0, a3 = 0.0;
        for (int q = 0; q < k; q++) {
            const double *r = row[q] + i;
            a0 += c[q] * r[0]; a1 += c[q] * r[1]; a2 += c[q] * r[2]; a3 += c[q] * r[3];
        }
        if (base) { a0 = base[i] + a0; a1 = base[i + 1] + a1; a2 = base[i + 2] + a2; a3 = base[i + 3] + a3; }
        out[i] = a0; out[i + 1] = a1; out[i + 2] = a2; out[i + 3] = a3;
    }
    for (; i < n; i++) {
        double acc = 0.0;
        for (int q = 0; q < k; q++) acc += c[q] * row[q][i];
        out[i] = base ? base[i] + acc : acc;
    }
}

/* The error norm of a step (core.integrator.DOP853._error_norm). */
static double error_norm(const double K[AH_N_STAGES + 1][AH_ODE_MAX], double h, const double *scale, int n)
{
    double s5[AH_ODE_MAX], s3[AH_ODE_MAX], e5 = 0.0, e3 = 0.0;
    /* E3, E5 give f(t + h, y_new) no weight (dop853_tableau) */
    combine(s5, NULL, 1.0, ah_dop853_e5, AH_N_STAGES, K, n);
    combine(s3, NULL, 1.0, ah_dop853_e3, AH_N_STAGES, K, n);
    for (int i = 0; i < n; i++) {
        double v5 = s5[i] / scale[i], v3 = s3[i] / scale[i];
        e5 += v5 * v5; e3 += v3 * v3;
    }
    double denom = e5 + 0.01 * e3;
    /* A zero error is a perfect step; a NaN one (a non-finite state or derivative) stays NaN so
     * that the step fails, never counts as perfect (core.integrator.DOP853._error_norm). */
    if (isnan(denom)) return NAN;
    return denom > 0.0 ? h * e5 / sqrt(denom * (double)n) : 0.0;
}

/* One step attempt of size h from (t, y) with f = f(t, y): y_new, the stages K[0 .. AH_N_STAGES - 1]
 * and the error norm (f(t + h, y_new) is evaluated for an accepted step only, as in dop853.f). */
static double attempt(const AhDop853 *o, const AhOde *ode, double t, const double *y, const double *f, double h,
                      double K[AH_N_STAGES + 1][AH_ODE_MAX], double *y_new, double *y_last)
{
    int n = ode->n;
    double ys[AH_ODE_MAX], scale[AH_ODE_MAX];
    memcpy(K[0], f, (size_t)n * sizeof *f);
    for (int s = 1; s < AH_N_STAGES; s++) {
        combine(ys, y, h, &ah_dop853_a[s * AH_N_STAGES], s, (const double (*)[AH_ODE_MAX])K, n);
        ode->fun(ode->ctx, t + ah_dop853_c[s] * h, ys, K[s]);
    }
    memcpy(y_last, ys, (size_t)n * sizeof *ys);   /* the last stage's point (at t + h) */
    combine(y_new, y, h, ah_dop853_b, AH_N_STAGES, (const double (*)[AH_ODE_MAX])K, n);
    for (int i = 0; i < n; i++) scale[i] = o->atol[i] + ah_max(fabs(y[i]), fabs(y_new[i])) * o->rtol;
    return error_norm((const double (*)[AH_ODE_MAX])K, h, scale, n);
}

/* One accepted step from (t, y), f = f(t, y), towards t1 (the last one clipped to land on it): *t_new,
 * y_new, K[AH_N_STAGES] = f(t_new, y_new), *h_taken, Hairer's h rho estimate *hlamb and the attempts it
 * took (1 + its rejections); the status (AH_ODE_OK, COLLAPSE, NONFINITE). */
static int step(AhDop853 *o, const AhOde *ode, double t, const double *y, const double *f, double t1,
                double K[][AH_ODE_MAX], double *y_new, double *t_new, double *h_taken, double *hlamb,
                double *attempts, AhOdeCounters *count, char *msg, size_t n)
{
    int dim = ode->n;
    double y_last[AH_ODE_MAX];
    double h_abs = fmin(o->h, o->max_step), h;
    int rejected = 0;
    *attempts = 0.0;
    for (;;) {
        h = fmin(h_abs, t1 - t);
        /* The last step may be clipped to land on t1; a clipped step is no collapse. */
        if (h_abs < o->min_step) {
            o->h = h_abs;   /* where the step size went: the caller reports it */
            snprintf(msg, n, "step size collapsed to %.3g s at t = %.9g s (below min_step = %g s): the "
                     "right-hand side is not smooth here (e.g. a discontinuous control law) or the tolerance "
                     "is too tight for double precision", h_abs, t, o->min_step);
            return AH_ODE_COLLAPSE;
        }
        double err = attempt(o, ode, t, y, f, h, K, y_new, y_last);
        count->nfev += AH_N_STAGES - 1;
        *attempts += 1.0;
        if (!isfinite(err) || !ah_all_finite(y_new, dim)) {
            snprintf(msg, n, "non-finite state or derivative near t = %.9g s", t);
            return AH_ODE_NONFINITE;
        }
        /* Hairer's stabilised controller (dop853.f; core.integrator.accepted_step and step_factor) */
        double raw = AH_SAFETY * pow(err, AH_STEP_EXPONENT);
        if (err < 1.0) {
            double factor = err == 0.0 ? AH_MAX_FACTOR
                                       : fmin(AH_MAX_FACTOR, fmax(AH_MIN_FACTOR, raw * pow(o->err_old, AH_BETA)));
            o->err_old = fmax(err, AH_ERR_OLD_FLOOR);
            if (rejected) factor = fmin(1.0, factor);
            o->h = fmax(h < h_abs ? h_abs : 0.0, h * factor);
            count->naccept += 1;
            ode->fun(ode->ctx, t + h, y_new, K[AH_N_STAGES]);
            count->nfev += 1;
            break;
        }
        h_abs = h * fmax(AH_MIN_FACTOR, raw);
        rejected = 1;
        count->nreject += 1;
    }
    *t_new = (h == t1 - t) ? t1 : t + h;
    *h_taken = h;
    /* Hairer's stiffness estimate (dop853.f): h |f(y_new) - f(y_last)| / |y_new - y_last| at t + h */
    double num = 0.0, den = 0.0;
    for (int i = 0; i < dim; i++) {
        double a = K[AH_N_STAGES][i] - K[AH_N_STAGES - 1][i], b = y_new[i] - y_last[i];
        num += a * a;
        den += b * b;
    }
    *hlamb = den > 0.0 ? h * sqrt(num / den) : 0.0;
    return AH_ODE_OK;
}

/* f(t, y), checked, and the starting step if none is proposed yet. */
static int start(AhDop853 *o, const AhOde *ode, double t, const double *y, double *f, AhOdeCounters *count,
                 char *msg, size_t n)
{
    ode->fun(ode->ctx, t, y, f);
    count->nfev += 1;
    if (!ah_all_finite(f, ode->n)) { snprintf(msg, n, "non-finite derivative at t = %.9g", t); return AH_ODE_NONFINITE; }
    if (isnan(o->h)) {
        o->h = initial_step(o, ode, t, y, f, count);
        o->err_old = AH_ERR_OLD_FLOOR;
    }
    return AH_ODE_OK;
}

static int budget_spent(double t0, double t1, double t, long steps, double max_steps, char *msg, size_t n)
{
    snprintf(msg, n, "step size collapsed: more than %.0f steps between t = %.9g s and %.9g s (mean step "
             "%.3g s, stuck near t = %.9g s): the right-hand side is not smooth here (e.g. a discontinuous "
             "control law)", max_steps, t0, t1, (t - t0) / (double)steps, t);
    return AH_ODE_BUDGET;
}

int ah_dop853_integrate(AhDop853 *o, const AhOde *ode, double *tp, double *y, double t1, double max_steps,
                        AhOdeCounters *count, char *msg, size_t n)
{
    int dim = ode->n;
    double t0 = *tp, t = t0, h, hlamb, attempts;
    double f[AH_ODE_MAX], K[AH_N_STAGES + 1][AH_ODE_MAX], y_new[AH_ODE_MAX];
    if (t1 == t) return AH_ODE_OK;
    int status = start(o, ode, t, y, f, count, msg, n);
    if (status != AH_ODE_OK) return status;
    long steps = 0;
    while (t < t1) {
        status = step(o, ode, t, y, f, t1, K, y_new, &t, &h, &hlamb, &attempts, count, msg, n);
        if (status != AH_ODE_OK) return status;
        memcpy(y, y_new, (size_t)dim * sizeof *y);
        memcpy(f, K[AH_N_STAGES], (size_t)dim * sizeof *f);
        *tp = t;
        steps++;
        if ((double)steps > max_steps) return budget_spent(t0, t1, t, steps, max_steps, msg, n);
    }
    *tp = t1;
    return AH_ODE_OK;
}

void ah_dop853_dense_start(AhDop853Dense *d, double t, const double *y, int n)
{
    d->t = d->t_old = t;
    d->h_old = 0.0;
    memcpy(d->y, y, (size_t)n * sizeof *y);
    memcpy(d->y_old, y, (size_t)n * sizeof *y);
    d->started = 0;
    d->extended = 0;
    d->hlamb = 0.0;
}

/* The seventh-order interpolant of the last step at t (core.integrator._interpolate's arithmetic).  Its
 * coefficients F, with the three more stages they need, are computed once a step, at its first output
 * time (most steps of a run with many outputs hold one or two of them). */
static void interpolate(AhDop853Dense *d, const AhOde *ode, double t, double *y_out, AhOdeCounters *count)
{
    const int n = ode->n;
    const double h = d->h_old;
    double (*F)[AH_ODE_MAX] = d->F;
    if (!d->extended) {   /* the three more stages of this step (component loops innermost, zeros skipped) */
        double (*K)[AH_ODE_MAX] = d->K;
        double ys[AH_ODE_MAX];
        for (int s = AH_N_STAGES + 1; s < AH_N_STAGES_EXTENDED; s++) {
            combine(ys, d->y_old, h, &ah_dop853_a_extra[(s - AH_N_STAGES - 1) * AH_N_STAGES_EXTENDED], s,
                    (const double (*)[AH_ODE_MAX])K, n);
            ode->fun(ode->ctx, d->t_old + ah_dop853_c_extra[s - AH_N_STAGES - 1] * h, ys, K[s]);
            count->nfev += 1;
        }
        for (int i = 0; i < n; i++) {
            double dy = d->y[i] - d->y_old[i];
            F[0][i] = dy;
            F[1][i] = h * K[0][i] - dy;
            F[2][i] = 2.0 * dy - h * (K[AH_N_STAGES][i] + K[0][i]);
        }
        for (int r = 0; r < AH_INTERPOLATOR_POWER - 3; r++) {
            double acc[AH_ODE_MAX];
            combine(acc, NULL, 1.0, &ah_dop853_d[r * AH_N_STAGES_EXTENDED], AH_N_STAGES_EXTENDED,
                    (const double (*)[AH_ODE_MAX])K, n);
            for (int i = 0; i < n; i++) F[3 + r][i] = h * acc[i];
        }
        d->extended = 1;
    }
    double x = (t - d->t_old) / h;
    for (int i = 0; i < n; i++) {
        double acc = 0.0;
        for (int r = AH_INTERPOLATOR_POWER - 1, k = 0; r >= 0; r--, k++) {
            acc += F[r][i];
            acc *= k % 2 == 0 ? x : 1.0 - x;
        }
        y_out[i] = acc + d->y_old[i];
    }
}

int ah_dop853_dense_to(AhDop853Dense *d, const AhOde *ode, double t_out, double t_stop, double *y_out,
                       double max_steps, AhOdeCounters *count, char *msg, size_t n)
{
    const int dim = ode->n;
    const double t0 = d->t;
    AhDop853 *o = &d->o;
    if (!d->started) {
        int status = start(o, ode, d->t, d->y, d->K[0], count, msg, n);
        if (status != AH_ODE_OK) return status;
        memcpy(d->f, d->K[0], (size_t)dim * sizeof(double));
        d->started = 1;
    }
    long steps = 0;
    while (d->t < t_out) {
        double y_new[AH_ODE_MAX], t_new, h, attempts;
        /* at the explicit stability bound the interpolant amplifies the stiff components: land */
        double t_end = d->hlamb > AH_DENSE_HLAMB ? t_out : t_stop;
        /* the last few steps to t_stop evenly spread (AH_DENSE_SPREAD; not those landing on t_out near the
         * stability bound, whose steps the stiffness test counts) */
        const double h_nat = fmin(o->h, o->max_step), rest = t_stop - d->t;
        if (t_end == t_stop && rest > h_nat && rest <= AH_DENSE_SPREAD * h_nat) o->h = rest / ceil(rest / h_nat);
        int status = step(o, ode, d->t, d->y, d->f, t_end, d->K, y_new, &t_new, &h, &d->hlamb, &attempts, count,
                          msg, n);
        if (status != AH_ODE_OK) return status;
        memcpy(d->y_old, d->y, (size_t)dim * sizeof(double));
        memcpy(d->y, y_new, (size_t)dim * sizeof(double));
        memcpy(d->f, d->K[AH_N_STAGES], (size_t)dim * sizeof(double));
        d->t_old = d->t;
        d->t = t_new;
        d->h_old = h;
        d->extended = 0;
        steps++;
        if ((double)steps > max_steps) return budget_spent(t0, t_out, d->t, steps, max_steps, msg, n);
        if (d->on_step && d->on_step(d->on_step_ctx, ode, d->t, d->y, d->hlamb, h, attempts,
                                                       fmin(o->h, o->max_step), count) && d->t < t_out)
            return AH_ODE_SWITCH;
    }
    if (t_out == d->t) memcpy(y_out, d->y, (size_t)dim * sizeof(double));
    else interpolate(d, ode, t_out, y_out, count);
    return AH_ODE_OK;
}
