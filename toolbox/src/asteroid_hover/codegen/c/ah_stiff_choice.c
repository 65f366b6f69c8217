/* The explicit/stiff choice of ah_stiff_choice.h (hand-written numerics). */
#include <math.h>
#include <string.h>

#include "ah_stiff_choice.h"

void ah_stiff_choice_init(AhStiffChoice *c, int n, const double *scale, int stiff)
{
    memset(c, 0, sizeof *c);
    c->method = stiff ? AH_CHOICE_STIFF : AH_CHOICE_EXPLICIT;
    c->used_stiff = stiff;
    c->needed = AH_STIFF_STEPS_FIRST;
    c->explicit_h = c->pay_h = c->stiff_h = c->sigma = c->rho = NAN;
    c->n = n;
    memcpy(c->scale, scale, (size_t)n * sizeof *scale);
}

double ah_spectral_radius(const double *J, int n, const double *scale, double *v0, int iterations)
{
    double v[AH_ODE_MAX], w[AH_ODE_MAX], log_growth = 0.0, start = 0.0;
    int counted = 0;
    if (v0) for (int i = 0; i < n; i++) start += v0[i] * v0[i];
    /* the last estimate plus the uniform vector: a new dominant mode still has a component to grow from */
    int warm = start > 0.0 && isfinite(start);
    for (int i = 0; i < n; i++) v[i] = (warm ? v0[i] / sqrt(start) : 0.0) + 1.0 / sqrt((double)n);
    for (int k = 0; k < iterations; k++) {
        double norm = 0.0;
        for (int i = 0; i < n; i++) {       /* w = D^-1 J D v */
            double acc = 0.0;
            for (int j = 0; j < n; j++) acc += J[i * n + j] * scale[j] * v[j];
            w[i] = acc / scale[i];
            norm += w[i] * w[i];
        }
        norm = sqrt(norm);
        if (!(norm > 0.0)) return norm == 0.0 ? 0.0 : NAN;   /* nilpotent on v (or non-finite) */
        if (!isfinite(norm)) return NAN;
        if (k >= iterations / 2) { log_growth += log(norm); counted++; }
        for (int i = 0; i < n; i++) v[i] = w[i] / norm;
    }
    if (v0) memcpy(v0, v, (size_t)n * sizeof *v);
    return exp(log_growth / counted);
}

/* rho of J, warm-started from the last estimate (the vector is kept); NAN: none. */
static double radius(AhStiffChoice *c, const double *J)
{
    c->rho = ah_spectral_radius(J, c->n, c->scale, c->v, c->have_v ? AH_POWER_WARM : AH_POWER_ITERATIONS);
    c->have_v = isfinite(c->rho) && c->rho > 0.0;
    return c->rho;
}

static int to_stiff(AhStiffChoice *c, double explicit_h)
{
    c->method = AH_CHOICE_STIFF;
    c->switches += 1.0;
    c->stiff = c->nonstiff = c->hits = 0;
    c->since_check = c->run_time = c->run_attempts = 0.0;
    c->explicit_h = explicit_h;
    c->used_stiff = 1;
    c->stiff_time = c->stiff_attempts = c->stiff_steps = c->window_time = c->window_attempts = 0.0;
    return 1;
}

/* RODAS4 would pay at (t, y) (one Jacobian, counted): h rho(J) >= AH_STIFF_SIGMA with h DOP853's proposed
 * step; once RODAS4 has handed back, also its last proposed step times rho(J) >= AH_STIFF_PAYS. */
static int confirmed(AhStiffChoice *c, const AhOde *ode, double t, const double *y, double h, AhOdeCounters *count)
{
    double J[AH_ODE_MAX * AH_ODE_MAX];
    ode->jac(ode->ctx, t, y, J);
    if (count) count->njev += 1;
    c->sigma = h * radius(c, J);
    return c->sigma >= AH_STIFF_SIGMA && (isnan(c->stiff_h) || c->stiff_h * c->rho >= AH_STIFF_PAYS);
}

int ah_stiff_choice_explicit_step(AhStiffChoice *c, const AhOde *ode, double t, const double *y, double hlamb,
                                  double h, double attempts, double h_next, AhOdeCounters *count)
{
    if (hlamb > AH_STIFF_HLAMB) {   /* Hairer's test */
        c->nonstiff = 0;
        c->run_time += h;
        c->run_attempts += attempts;
        if (++c->stiff >= c->needed) {
            if (!ode->jac || confirmed(c, ode, t, y, h_next, count)) return to_stiff(c, c->run_time / c->run_attempts);
            /* the Jacobian says no: the estimate saw a kink of the law (a limit, a regularised norm) */
            c->stiff = 0;
            c->run_time = c->run_attempts = 0.0;
            c->needed = 2 * c->needed > AH_STIFF_STEPS_MAX ? AH_STIFF_STEPS_MAX : 2 * c->needed;
        }
    } else if (++c->nonstiff == AH_NONSTIFF_RESET) {
        c->stiff = 0;
        c->run_time = c->run_attempts = 0.0;
    }
    if (!isnan(c->pay_h)) {   /* after RODAS4 handed back: do the explicit steps pay? */
        c->pay_time += h;
        c->pay_attempts += attempts;
        if (c->pay_attempts >= AH_PAY_STEPS) {
            double pace = c->pay_time / c->pay_attempts;
            c->pay_time = c->pay_attempts = 0.0;
            if (pace < AH_EXPLICIT_COST * c->pay_h) return to_stiff(c, pace);
        }
    }
    if (!ode->jac || (c->since_check += 1.0) < AH_STIFF_CHECK) return 0;
    c->since_check = 0.0;
    c->hits = confirmed(c, ode, t, y, h_next, count) ? c->hits + 1 : 0;
    return c->hits >= AH_STIFF_HITS ? to_stiff(c, h / attempts) : 0;
}

int ah_stiff_choice_restart(AhStiffChoice *c)
{
    int again = c->used_stiff && c->method == AH_CHOICE_EXPLICIT;
    if (again) to_stiff(c, NAN);
    c->used_stiff = c->method == AH_CHOICE_STIFF;
    c->held = c->used_stiff;
    return again;
}

void ah_stiff_choice_force_stiff(AhStiffChoice *c, double h)
{
    to_stiff(c, h);
}

int ah_stiff_choice_stiff_step(AhStiffChoice *c, const double *J, double h, double attempts, double h_next)
{
    c->stiff_time += h;
    c->stiff_attempts += attempts;
    c->stiff_steps += 1.0;
    c->window_time += h;
    c->window_attempts += attempts;
    if (c->held || (c->since_check += 1.0) < AH_NONSTIFF_CHECK) return 0;
    c->since_check = 0.0;
    c->sigma = h_next * radius(c, J);
    c->hits = c->sigma < AH_NONSTIFF_SIGMA ? c->hits + 1 : 0;
    if (c->hits == 0) c->window_time = c->window_attempts = 0.0;
    if (c->hits < AH_NONSTIFF_HITS) return 0;
    /* back to DOP853; a stiff stretch that did not pay makes the next one wait twice as long */
    double pace = c->stiff_time / c->stiff_attempts;
    int paid = isnan(c->explicit_h) || pace * AH_EXPLICIT_COST >= c->explicit_h;
    c->needed = paid ? AH_STIFF_STEPS : (2 * c->needed > AH_STIFF_STEPS_MAX ? AH_STIFF_STEPS_MAX : 2 * c->needed);
    c->method = AH_CHOICE_EXPLICIT;
    c->switches += 1.0;
    c->hits = c->stiff = c->nonstiff = 0;
    c->since_check = c->run_time = c->run_attempts = 0.0;
    c->pay_h = c->window_time / c->window_attempts;   /* RODAS4's pace since the loop looked stiff last */
    c->stiff_h = h_next;
    c->pay_time = c->pay_attempts = c->window_time = c->window_attempts = 0.0;
    return 1;
}
