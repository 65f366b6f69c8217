/* The co-simulation master in C (hand-written glue): ah_coupled.h.  Each component call is the
 * one asteroid_hover.compiled.components makes for coupling.py (the plant's inputs and the
 * controller's inputs checked finite as core.components.checked_inputs / checked_measurement
 * check them), so that a failure ends the run at the same call with the same samples kept. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ah_coupled.h"

/* A run in progress: the components, the spec, the result, the Jacobi scheme's carried values. */
typedef struct {
    AhPlant *pl;
    AhController *c;
    double *zc;                     /* the controller's inputs */
    const AhCoupledSpec *sp;
    AhCoupledResult *r;
    double u_prev[6];               /* zoh-jacobi: the controller's output at the current point */
    const double *first_z;          /* zoh-jacobi: the controller's inputs over the first step, or NULL */
} Master;

/* End the run: `failure` at communication time t (bad: the non-finite inputs, or NULL). */
static int fail(Master *m, int failure, double t, const double *bad, int n)
{
    m->r->status = AH_COUPLED_FAILED;
    m->r->failure = failure;
    m->r->failed_at = t;
    if (bad) memcpy(m->r->bad, bad, (size_t)n * sizeof *bad);
    return -1;
}

/* ------------------------------------------------------------------ the component calls */
static int controller_set(Master *m, double t, const double z[18])
{
    if (!ah_all_finite(z, 18)) return fail(m, AH_FAIL_CONTROLLER_INPUTS, t, z, 18);
    memcpy(m->zc, z, 18 * sizeof *z);
    return 0;
}

static void controller_read(Master *m, double t, double u[6])
{
    ah_controller_output(m->c, t, m->zc, u);
}

static int controller_step(Master *m, double t)
{
    if (ah_controller_step(m->c, t, m->sp->h, m->zc, m->r->message, AH_MSG) != 0)
        return fail(m, AH_FAIL_CONTROLLER_STEP, t, NULL, 0);
    return 0;
}

/* The plant holds u over [t, t + h] and steps. */
static int plant_step(Master *m, double t, const double u[6])
{
    if (!ah_all_finite(u, 6)) return fail(m, AH_FAIL_PLANT_INPUTS, t, u, 6);
    memcpy(m->pl->u, u, sizeof m->pl->u);
    int status = ah_plant_step(m->pl, t, m->sp->h, m->r->message, AH_MSG);
    if (status != AH_ODE_OK) {
        m->r->cause = status;
        return fail(m, AH_FAIL_PLANT_STEP, t, NULL, 0);
    }
    return 0;
}

/* ------------------------------------------------------------------ the schemes */
/* The input u the plant holds over [t, t + h] from the point (t, z): coupling.py's scheme.input. */
static int scheme_input(Master *m, double t, const double z[18], double u[6])
{
    const double h = m->sp->h;
    if (m->sp->scheme == AH_SCHEME_JACOBI) {   /* the controller sees the previous point's outputs */
        if (controller_set(m, t, m->first_z ? m->first_z : z) != 0) return -1;
        m->first_z = NULL;
        memcpy(u, m->u_prev, sizeof m->u_prev);
        return 0;
    }
    if (controller_set(m, t, z) != 0) return -1;
    controller_read(m, t, u);
    if (m->sp->scheme != AH_SCHEME_PREDICTOR_CORRECTOR) return 0;
    AhPlant saved = *m->pl;
    double z_pred[18], u_pred[6];
    if (plant_step(m, t, u) != 0) return -1;
    memcpy(z_pred, m->pl->z, sizeof z_pred);
    if (!ah_all_finite(z_pred, 18)) return fail(m, AH_FAIL_PLANT_PREDICTION, t, NULL, 0);   /* coupling.py's check */
    if (controller_step(m, t) != 0) return -1;   /* the controller moves to t + h: its output there */
    if (controller_set(m, t + h, z_pred) != 0) return -1;
    controller_read(m, t + h, u_pred);
    AhOdeCounters count = m->pl->count;   /* the rollback: the work counters keep counting */
    *m->pl = saved;
    m->pl->count = count;
    m->r->plant_steps++;
    m->r->rollbacks++;
    for (int i = 0; i < 6; i++) u[i] = 0.5 * (u[i] + u_pred[i]);
    return 0;
}

/* What the controller does once the plant has stepped over [t, t + h]: coupling.py's after_plant_step. */
static int scheme_after_plant_step(Master *m, double t)
{
    if (m->sp->scheme == AH_SCHEME_PREDICTOR_CORRECTOR) return 0;   /* it stepped in the prediction */
    if (controller_step(m, t) != 0) return -1;
    if (m->sp->scheme == AH_SCHEME_JACOBI) controller_read(m, t + m->sp->h, m->u_prev);
    return 0;
}

/* zoh-jacobi's values over the first step (the default u: the controller's output at 0). */
static int start_jacobi(Master *m, const double z0[18])
{
    const AhCoupledSpec *sp = m->sp;
    m->first_z = sp->have_initial_z ? sp->initial_z : NULL;
    if (sp->have_initial_u) {
        memcpy(m->u_prev, sp->initial_u, sizeof m->u_prev);
        return 0;
    }
    if (controller_set(m, 0.0, m->first_z ? m->first_z : z0) != 0) return -1;
    controller_read(m, 0.0, m->u_prev);
    return 0;
}

/* ------------------------------------------------------------------ the run */
static void record(AhCoupledResult *r, double t, const double z[18], const double u[6], double *T, double *Z,
                   double *U)
{
    long i = r->n_recorded++;
    T[i] = t;
    memcpy(Z + 18 * i, z, 18 * sizeof *z);
    memcpy(U + 6 * i, u, 6 * sizeof *u);
}

static int invalid(const AhCoupledSpec *sp, char *msg)
{
    if (sp->scheme < AH_SCHEME_GAUSS_SEIDEL || sp->scheme > AH_SCHEME_PREDICTOR_CORRECTOR)
        snprintf(msg, AH_MSG, "scheme %d: must be %d, %d or %d", sp->scheme, AH_SCHEME_GAUSS_SEIDEL,
                 AH_SCHEME_JACOBI, AH_SCHEME_PREDICTOR_CORRECTOR);
    else if (!(sp->h > 0.0 && isfinite(sp->h))) snprintf(msg, AH_MSG, "h: must be a finite number > 0");
    else if (sp->n_steps < 1 || sp->record_every < 1) snprintf(msg, AH_MSG, "n_steps, record_every: must be >= 1");
    else return 0;
    return 1;
}

int ah_coupled_run(AhPlant *pl, AhController *c, double zc[18], const AhCoupledSpec *sp, double *T, double *Z,
                   double *U, double *A, AhCoupledResult *r, AhLoopControl *ctl)
{
    Master m = {pl, c, zc, sp, r, {0.0}, NULL};
    double z[18], u[6] = {0.0}, t = 0.0;
    memset(r, 0, sizeof *r);
    if (invalid(sp, r->message)) return r->status = AH_COUPLED_INVALID;
    memcpy(z, pl->z, sizeof z);
    if (sp->scheme == AH_SCHEME_JACOBI && start_jacobi(&m, z) != 0) return r->status;
    for (long k = 0; k < sp->n_steps; k++) {
        t = (double)k * sp->h;
        if (ctl && ctl->stop) {
            r->status = AH_COUPLED_INTERRUPTED;
            break;
        }
        if (scheme_input(&m, t, z, u) != 0) break;
        if (k % sp->record_every == 0) record(r, t, z, u, T, Z, U);
        if (plant_step(&m, t, u) != 0 || scheme_after_plant_step(&m, t) != 0) break;
        if (!ah_all_finite(pl->z, 18)) {   /* the master's check: a step never returns a non-finite state */
            fail(&m, AH_FAIL_PLANT_STATE, t, NULL, 0);
            break;
        }
        memcpy(z, pl->z, sizeof z);
        memcpy(A + 6 * k, u, sizeof u);
        r->plant_steps++;
        r->steps++;
        if (ctl) ctl->intervals++;
    }
    if (r->status == AH_COUPLED_OK) record(r, (double)sp->n_steps * sp->h, z, u, T, Z, U);
    else if (r->status == AH_COUPLED_FAILED && r->n_recorded > 0 && T[r->n_recorded - 1] < t)
        record(r, t, z, U + 6 * (r->n_recorded - 1), T, Z, U);   /* keep the last good point */
    if (r->n_recorded == 0) {
        const double zero[6] = {0.0};
        record(r, 0.0, z, zero, T, Z, U);
    }
    return r->status;
}

void ah_coupled_sizes(size_t out[2])
{
    out[0] = sizeof(AhCoupledSpec);
    out[1] = sizeof(AhCoupledResult);
}
