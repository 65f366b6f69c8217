/* A test harness of the compiled closed loop for tests/test_stiff.py and benchmarks/bench_stiff.py
 * (glue only): the right-hand side of
 *     y = [z (18), int |T| dt, int |F| dt, x (law 3)],
 *     y' = [ah_rhs(k_plant, z, u), |T|, |F|, ah_robust_state_rates(k_ctrl, g, t, s, x)],
 *     u = ah_control_<law>(k_ctrl, g, t, s[, x]),   s = ah_sensed_state(z, ...) (or z),
 * with its Jacobian by ah_closed_loop_jacobian (ds/dz: ah_sensed_state_jacobian), as an AhOde.
 * Every equation is generated.  The noise normals of the current controller sample are the
 * caller's (set before each sample interval). */
#include <string.h>

#include "ah_closed_loop_jac.h"
#include "ah_equations.h"
#include "ah_ode.h"

typedef struct {
    double k_plant[AH_NK], k_ctrl[AH_NK], g[AH_NG];
    int law;
    int sensor;                                 /* 0: s = z */
    double s[AH_NS], normals[AH_N_NOISE], sigma[AH_N_NOISE];
} HarnessLoop;

static const double *seen(const HarnessLoop *L, const double *z, double buf[18])
{
    if (!L->sensor) return z;
    ah_sensed_state(z, L->s, L->normals, L->sigma, buf);
    return buf;
}

void harness_fun(void *ctx, double t, const double *y, double *dy)
{
    const HarnessLoop *L = ctx;
    double buf[18], u[6];
    const double *s = seen(L, y, buf);
    switch (L->law) {
    case AH_LAW_PAPER: ah_control_paper(L->k_ctrl, L->g, t, s, u); break;
    case AH_LAW_DAMPING: ah_control_damping(L->k_ctrl, L->g, t, s, u); break;
    case AH_LAW_ROBUST: ah_control_robust(L->k_ctrl, L->g, t, s, y + 20, u); break;
    default: ah_control_none(L->k_ctrl, L->g, t, s, u); break;
    }
    ah_rhs(L->k_plant, y, u, dy);
    ah_effort(u, dy + 18);
    if (L->law == AH_LAW_ROBUST) ah_robust_state_rates(L->k_ctrl, L->g, t, s, y + 20, dy + 20);
}

void harness_jac(void *ctx, double t, const double *y, double *jac)
{
    const HarnessLoop *L = ctx;
    double buf[18], ds_dz[18 * 18];
    const double *s = seen(L, y, buf);
    if (L->sensor) ah_sensed_state_jacobian(y, L->s, L->normals, L->sigma, ds_dz);
    ah_closed_loop_jacobian(L->k_plant, L->k_ctrl, L->g, L->law, t, y, s, L->sensor ? ds_dz : NULL, jac);
}

/* The loop as an AhOde (with or without its analytic Jacobian); returns n. */
int harness_ode(HarnessLoop *L, AhOde *ode, int with_jac)
{
    ode->n = ah_closed_loop_size(L->law);
    ode->fun = harness_fun;
    ode->jac = with_jac ? harness_jac : NULL;
    ode->ctx = L;
    return ode->n;
}
