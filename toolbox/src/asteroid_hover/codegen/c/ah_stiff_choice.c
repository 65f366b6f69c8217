/* The explicit/stiff choice of ah_stiff_choice.h (hand-written numerics). */
#include <math.h>

#include "ah_stiff_choice.h"

void ah_stiff_choice_init(AhStiffChoice *c)
{
    c->method = AH_CHOICE_EXPLICIT;
    c->hits = 0;
    c->switches = 0.0;
    c->sigma = NAN;
    c->steps = 0.0;
}

double ah_spectral_radius(const double *J, int n, const double *scale)
{
    double v[AH_ODE_MAX], w[AH_ODE_MAX], log_growth = 0.0;
    int counted = 0;
    for (int i = 0; i < n; i++) v[i] = 1.0 / sqrt((double)n);
    for (int k = 0; k < AH_POWER_ITERATIONS; k++) {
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
        if (k >= AH_POWER_ITERATIONS / 2) { log_growth += log(norm); counted++; }
        for (int i = 0; i < n; i++) v[i] = w[i] / norm;
    }
    return exp(log_growth / counted);
}

static int vote(AhStiffChoice *c, int for_other)
{
    c->hits = for_other ? c->hits + 1 : 0;
    if (c->hits >= (c->method == AH_CHOICE_EXPLICIT ? AH_STIFF_HITS : AH_NONSTIFF_HITS)) {
        c->method = c->method == AH_CHOICE_EXPLICIT ? AH_CHOICE_STIFF : AH_CHOICE_EXPLICIT;
        c->hits = 0;
        c->switches += 1.0;
        c->steps = 0.0;
    }
    return c->method;
}

int ah_stiff_choice_update(AhStiffChoice *c, const AhOde *ode, double t, const double *y, const double *scale,
                           int status, double h, double steps, AhOdeCounters *count)
{
    c->sigma = NAN;
    if (status == AH_ODE_NONFINITE) return c->method;
    if (c->method == AH_CHOICE_EXPLICIT && (status == AH_ODE_BUDGET || status == AH_ODE_COLLAPSE)) {
        c->method = AH_CHOICE_STIFF;
        c->hits = 0;
        c->switches += 1.0;
        c->steps = 0.0;
        return c->method;
    }
    if (!ode->jac) return vote(c, 0);
    c->steps += steps;
    if (c->steps < (c->method == AH_CHOICE_EXPLICIT ? AH_STIFF_MIN_STEPS : AH_NONSTIFF_MIN_STEPS)) return c->method;
    c->steps = 0.0;
    double J[AH_ODE_MAX * AH_ODE_MAX];
    ode->jac(ode->ctx, t, y, J);
    if (count) count->njev += 1;
    c->sigma = h * ah_spectral_radius(J, ode->n, scale);
    if (isnan(c->sigma)) return vote(c, 0);
    return vote(c, c->method == AH_CHOICE_EXPLICIT ? c->sigma >= AH_STIFF_SIGMA : c->sigma < AH_NONSTIFF_SIGMA);
}
