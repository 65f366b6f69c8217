/* RODAS4 on an AhOde (hand-written numerics: LU, the stage loop, the step-size controller; the
 * tableau comes from core/rosenbrock_tableau.py through ah_equations.h). */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ah_equations.h"
#include "ah_rosenbrock.h"

enum { NS = AH_ROS_N_STAGES, NMAX = AH_ODE_MAX, MAX_NONFINITE = 10 };

int ah_rosenbrock_init(AhRosenbrock *s, int n, double rtol, const double *atol, double max_step, double min_step,
                       char *msg, size_t nmsg)
{
    if (n < 1 || n > AH_ODE_MAX) { snprintf(msg, nmsg, "n: must be 1 .. %d, got %d", AH_ODE_MAX, n); return -1; }
    if (!(rtol > 0.0 && rtol < 1.0)) { snprintf(msg, nmsg, "rtol: must be > 0 and < 1, got %g", rtol); return -1; }
    if (!(max_step > 0.0)) { snprintf(msg, nmsg, "max_step: must be > 0, got %g", max_step); return -1; }
    if (!(min_step >= 0.0 && isfinite(min_step))) {
        snprintf(msg, nmsg, "min_step: must be finite and >= 0, got %g", min_step);
        return -1;
    }
    memset(s, 0, sizeof *s);
    for (int i = 0; i < n; i++) {
        if (!(atol[i] > 0.0 && isfinite(atol[i]))) {
            snprintf(msg, nmsg, "atol[%d]: must be finite and > 0, got %g", i, atol[i]);
            return -1;
        }
        s->atol[i] = atol[i];
    }
    s->rtol = rtol;
    s->max_step = max_step;
    s->min_step = min_step;
    s->h = s->h_prev = s->err_prev = NAN;
    return 0;
}

/* df/dt at (t, y) by a difference over sqrt(eps max(1e-5, |t|)) (rodas.f), backwards when the
 * forward point would pass t1, over t1 - t when the call's interval [t0, t1] is shorter (so that
 * fun is only called on [t0, t1]: held inputs stay held). */
static void time_derivative(const AhOde *ode, double t, const double *y, const double *f0, double t0, double t1,
                            double *fx, AhOdeCounters *count)
{
    const int n = ode->n;
    double d = sqrt(DBL_EPSILON * fmax(1e-5, fabs(t))), fp[NMAX];
    double tp = t + d <= t1 ? t + d : (t - d >= t0 ? t - d : t1);
    d = tp - t;
    ode->fun(ode->ctx, tp, y, fp);
    count->nfev += 1;
    for (int i = 0; i < n; i++) fx[i] = (fp[i] - f0[i]) / d;
}

/* One attempt of step h from (t, y): y_new and the error norm (inf: singular or non-finite). */
static double attempt(const AhRosenbrock *s, const AhOde *ode, double t, const double *y, const double *f0,
                      const double *fx, const double *J, double h, double *y_new, double u[NS][NMAX],
                      AhOdeCounters *count)
{
    const int n = ode->n;
    double W[NMAX * NMAX], rhs[NMAX], ys[NMAX], err[NMAX], scale[NMAX];
    int piv[NMAX];
    if (n < 1 || n > NMAX) return INFINITY; /* the arrays' bound (ah_rosenbrock_init rejects any other n) */
    for (int i = 0; i < n * n; i++) W[i] = -J[i];
    for (int i = 0; i < n; i++) W[i * n + i] += 1.0 / (AH_ROS_GAMMA * h);
    const int m = ah_fed(J, n);    /* W = [[W11, 0], [W21, I / (gamma h)]]: LU of W11 only */
    count->ndecomp += 1;
    if (ah_lu_factor(W, m, n, piv) != 0) return INFINITY;
    for (int st = 0; st < NS; st++) {
        if (st == 0) {
            memcpy(rhs, f0, sizeof(double) * (size_t)n);
        } else {
            for (int c = 0; c < n; c++) {
                double acc = y[c];
                for (int j = 0; j < st; j++) acc += ah_ros_a[st * NS + j] * u[j][c];
                ys[c] = acc;
            }
            ode->fun(ode->ctx, t + ah_ros_nodes[st] * h, ys, rhs);
            count->nfev += 1;
        }
        for (int c = 0; c < n; c++) {
            double acc = 0.0;
            for (int j = 0; j < st; j++) acc += ah_ros_c[st * NS + j] * u[j][c];
            rhs[c] += acc / h + h * ah_ros_d[st] * fx[c];
        }
        ah_lu_solve(W, m, n, piv, rhs);
        for (int i = m; i < n; i++) {
            double acc = rhs[i];
            for (int j = 0; j < m; j++) acc -= W[i * n + j] * rhs[j];
            rhs[i] = acc * (AH_ROS_GAMMA * h);
        }
        memcpy(u[st], rhs, sizeof(double) * (size_t)n);
    }
    for (int c = 0; c < n; c++) {
        double acc = y[c], e = 0.0;
        for (int st = 0; st < NS; st++) { acc += ah_ros_m[st] * u[st][c]; e += ah_ros_e[st] * u[st][c]; }
        y_new[c] = acc;
        err[c] = e;
        scale[c] = s->atol[c] + s->rtol * fmax(fabs(y[c]), fabs(acc));
    }
    double norm = ah_rms_scaled(err, scale, n);
    return (isfinite(norm) && ah_all_finite(y_new, n)) ? norm : INFINITY;
}

/* The step-size factor after an accepted step of error err (Hairer's controller with
 * Gustafsson's prediction from the previous accepted step), and the memory update. */
static double accepted_factor(AhRosenbrock *s, double h, double err)
{
    double fac = err == 0.0 ? AH_ROS_MAX_FACTOR : AH_ROS_SAFETY * pow(err, AH_ROS_ERROR_EXPONENT);
    fac = fmin(AH_ROS_MAX_FACTOR, fmax(AH_ROS_MIN_FACTOR, fac));
    if (!isnan(s->h_prev) && err > 0.0) {
        double gus = AH_ROS_SAFETY * (h / s->h_prev) * pow(err * err / s->err_prev, AH_ROS_ERROR_EXPONENT);
        fac = fmin(fac, fmin(AH_ROS_MAX_FACTOR, fmax(AH_ROS_MIN_FACTOR, gus)));
    }
    s->h_prev = h;
    s->err_prev = fmax(1e-2, err);
    return fac;
}

/* One accepted step from (t, y), f0 = f(t, y), towards t1 (the last one clipped to land on it), f only
 * called within [t_lo, t1]: y_new, the stages u, *t_new, *h_taken, the Jacobian J at (t, y) and the
 * attempts it took (1 + its rejections); the status (AH_ODE_OK, COLLAPSE, NONFINITE, with msg). */
static int step(AhRosenbrock *s, const AhOde *ode, double t, const double *y, const double *f0, double t_lo,
                double t1, double *y_new, double u[NS][NMAX], double *t_new, double *h_taken, double *J,
                double *attempts, AhOdeCounters *count, char *msg, size_t nmsg)
{
    double fx[NMAX];
    ah_jacobian(s->rtol, s->atol, ode, t, y, f0, J, count);
    time_derivative(ode, t, y, f0, t_lo, t1, fx, count);
    double h_abs = fmin(s->h, s->max_step), h;
    int rejected = 0, nonfinite = 0;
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
        double err = attempt(s, ode, t, y, f0, fx, J, h, y_new, u, count);
        *attempts += 1.0;
        if (!isfinite(err)) {             /* singular W or a non-finite stage: a smaller step */
            count->nreject += 1;
            if (++nonfinite >= MAX_NONFINITE) {
                snprintf(msg, nmsg, "non-finite state or derivative near t = %.9g s (%d attempts down to "
                         "h = %.3g s)", t, MAX_NONFINITE, h);
                return AH_ODE_NONFINITE;
            }
            h_abs = h * AH_ROS_MIN_FACTOR;
            rejected = 1;
            continue;
        }
        nonfinite = 0;
        if (err <= 1.0) {
            double fac = accepted_factor(s, h, err);
            if (rejected) fac = fmin(1.0, fac);
            s->h = fmax(h < h_abs ? h_abs : 0.0, h * fac);   /* a landing keeps the natural step */
            count->naccept += 1;
            break;
        }
        h_abs = h * fmax(AH_ROS_MIN_FACTOR, AH_ROS_SAFETY * pow(err, AH_ROS_ERROR_EXPONENT));
        rejected = 1;
        count->nreject += 1;
    }
    *t_new = (h == t1 - t) ? t1 : t + h;
    *h_taken = h;
    return AH_ODE_OK;
}

/* step() as an AhOdeStep (the stages and the Jacobian not kept). */
static int landing_step(void *s, const AhOde *ode, double t0, double t, const double *y, const double *f0, double t1,
                        double *y_new, double *t_new, AhOdeCounters *count, char *msg, size_t nmsg)
{
    double u[NS][NMAX], J[NMAX * NMAX], h, attempts;
    return step(s, ode, t, y, f0, t0, t1, y_new, u, t_new, &h, J, &attempts, count, msg, nmsg);
}

int ah_rosenbrock_integrate(AhRosenbrock *s, const AhOde *ode, double *tp, double *y, double t1, double max_steps,
                            AhOdeCounters *count, char *msg, size_t nmsg)
{
    return ah_ode_integrate(landing_step, s, &s->h, s->rtol, s->atol, s->max_step, AH_ROS_ORDER, ode, tp, y, t1,
                            max_steps, count, msg, nmsg);
}

void ah_rosenbrock_dense_start(AhRosenbrockDense *d, double t, const double *y, int n)
{
    ah_stiff_dense_start(&d->d, t, y, n);
    d->h_old = 0.0;
    memcpy(d->y_old, y, sizeof(double) * (size_t)n);
}

/* step() as an AhStiffMethod's (d: an AhRosenbrockDense): the step's interpolant (rodas.f's CONTRO) and
 * Jacobian kept in d. */
static int dense_step(void *s, const AhOde *ode, double t, const double *y, const double *f0, double t_lo, double t1,
                      double *y_new, double *t_new, double *h_taken, double *attempts, AhOdeCounters *count, char *msg,
                      size_t nmsg)
{
    AhRosenbrockDense *d = s;
    const int n = ode->n;
    double u[NS][NMAX] = {{0.0}};   /* (clang's analyzer does not see that an accepted step wrote them) */
    int status = step(&d->r, ode, t, y, f0, t_lo, t1, y_new, u, t_new, h_taken, d->J, attempts, count, msg, nmsg);
    if (status != AH_ODE_OK) return status;
    for (int c = 0; c < n; c++) {
        double c1 = 0.0, c2 = 0.0;
        for (int st = 0; st < NS; st++) { c1 += ah_ros_h[st] * u[st][c]; c2 += ah_ros_h[NS + st] * u[st][c]; }
        d->cont[0][c] = c1;
        d->cont[1][c] = c2;
    }
    memcpy(d->y_old, y, sizeof(double) * (size_t)n);
    d->h_old = *h_taken;
    return AH_ODE_OK;
}

/* rodas.f's CONTRO: y at t on the last step. */
static void interpolate(const void *s, int n, double t, double *y_out)
{
    const AhRosenbrockDense *d = s;
    double x = (t - d->d.t_old) / d->h_old;
    for (int c = 0; c < n; c++)
        y_out[c] = d->y_old[c] * (1.0 - x) + x * (d->d.y[c] + (1.0 - x) * (d->cont[0][c] + x * d->cont[1][c]));
}

int ah_rosenbrock_dense_to(AhRosenbrockDense *d, const AhOde *ode, double t_out, double t_stop, double *y_out,
                           double max_steps, AhOdeCounters *count, char *msg, size_t nmsg)
{
    AhStiffMethod m = {d, dense_step, interpolate, d->J, &d->r.h, d->r.rtol, d->r.max_step, d->r.atol, AH_ROS_ORDER};
    return ah_stiff_dense_to(&d->d, &m, ode, t_out, t_stop, y_out, max_steps, count, msg, nmsg);
}
