/* The compiled closed loop (hand-written glue): ah_loop.h.  The equations (eq 9, the control
 * laws with their saturation, the robust law's internal states, the sensors' readings, |T| and
 * |F|) are the generated functions of ah_equations.c; the noise generator is core.sensing's
 * counter-based splitmix64 and Box-Muller with its generated constants. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "ah_loop.h"

/* The right-hand side's data: the case and the noise of the current controller sample. */
typedef struct {
    const AhLoopCase *c;
    int nx;
    double normals[AH_N_NOISE];
} Work;

static uint64_t mix(uint64_t x)
{
    x ^= x >> AH_MIX_SHIFT1;
    x *= AH_MIX_MULT1;
    x ^= x >> AH_MIX_SHIFT2;
    x *= AH_MIX_MULT2;
    return x ^ (x >> AH_MIX_SHIFT3);
}

void ah_counter_normals(unsigned long long key, long k, double out[AH_N_NOISE])
{
    uint64_t base = mix(key ^ ((uint64_t)k * AH_COUNTER_STEP));
    double u[2 * AH_N_NOISE];
    for (int j = 0; j < 2 * AH_N_NOISE; j++) {
        uint64_t h = mix(base + (uint64_t)j * AH_COMPONENT_STEP);
        u[j] = ((double)(h >> 11) + 0.5) * 0x1p-53;
    }
    for (int i = 0; i < AH_N_NOISE; i++) out[i] = sqrt(-2.0 * log(u[i])) * cos(AH_TWO_PI * u[AH_N_NOISE + i]);
}

static int noisy(const AhLoopCase *c)
{
    if (!c->sensor) return 0;
    for (int i = 0; i < AH_N_NOISE; i++) if (c->sigma[i] != 0.0) return 1;
    return 0;
}

/* What the controller reads of z: z itself, or its sensors' readings (into buf). */
static const double *seen_state(const Work *w, const double *z, double buf[18])
{
    if (!w->c->sensor) return z;
    ah_sensed_state(z, w->c->s, w->normals, w->c->sigma, buf);
    return buf;
}

static void loop_fun(void *ctx, double t, const double *y, double *dy)
{
    const Work *w = ctx;
    const AhLoopCase *c = w->c;
    double buf[18], u[6];
    const double *seen = seen_state(w, y, buf);
    ah_control_law(&c->ctl, t, seen, y + 20, u);
    ah_rhs(c->k, y, u, dy);
    ah_effort(u, dy + 18);
    if (w->nx) ah_robust_state_rates(c->ctl.ref.k, c->ctl.g, t, seen, y + 20, dy + 20);
}

static void record(const Work *w, double t, const double *y, int ny, double *Y, double *U)
{
    double buf[18];
    memcpy(Y, y, (size_t)ny * sizeof *y);
    ah_control_law(&w->c->ctl, t, seen_state(w, y, buf), y + 20, U);
}

/* The method switch: one integrator call from *t to t1 (the state kept between calls in o). */
static int integrate(const AhLoopSpec *sp, AhDop853 *o, const AhOde *ode, double *t, double *y, double t1,
                     double max_steps, AhOdeCounters *count, char *msg, size_t n)
{
    switch (sp->method) {
    case AH_METHOD_DOP853: return ah_dop853_integrate(o, ode, t, y, t1, max_steps, count, msg, n);
    default:
        snprintf(msg, n, "integration method %d is not available in this build", sp->method);
        return AH_LOOP_INVALID;
    }
}

/* The dimension ny of a case's state y. */
static int dimension(const AhLoopCase *c)
{
    return 20 + (c->ctl.law == AH_LAW_ROBUST ? AH_N_ROBUST_STATES : 0);
}

int ah_loop_run(const AhLoopCase *c, const AhLoopSpec *sp, double *Y, double *U, AhLoopResult *r,
                AhLoopControl *ctl)
{
    Work w = {c, dimension(c) - 20, {0.0}};
    int ny = 20 + w.nx, noise = noisy(c);
    AhOde ode = {ny, loop_fun, NULL, &w};
    AhDop853 o;
    double y[AH_ODE_MAX], t = sp->t_land[0];
    memset(r, 0, sizeof *r);
    o.rtol = sp->rtol;
    memcpy(o.atol, sp->atol, sizeof o.atol);
    o.max_step = sp->max_step;
    o.min_step = sp->min_step;
    o.h = NAN;
    if (noise) ah_counter_normals(c->key, 0, w.normals);
    memcpy(y, c->z0, 18 * sizeof *y);
    y[18] = y[19] = 0.0;
    if (w.nx) {   /* the internal states start from the first measurement */
        double buf[18];
        ah_robust_initial_state(c->ctl.ref.k, c->ctl.g, seen_state(&w, y, buf), y + 20);
    }
    if (sp->record[0] >= 0) {
        record(&w, t, y, ny, Y + (size_t)sp->record[0] * ny, U + (size_t)sp->record[0] * 6);
        r->n_recorded = sp->record[0] + 1;
    }
    for (int j = 0; j + 1 < sp->n_land; j++) {
        if (ctl && ctl->stop) {
            r->status = AH_LOOP_INTERRUPTED;
            snprintf(r->message, AH_MSG, "interrupted (Ctrl-C) at t = %g s", t);
            break;
        }
        if (noise && j > 0) ah_counter_normals(c->key, j, w.normals);
        double budget = fmin(sp->interval_steps, sp->total_steps - r->count.naccept);
        r->status = integrate(sp, &o, &ode, &t, y, sp->t_land[j + 1], budget, &r->count, r->message, AH_MSG);
        if (r->status != AH_ODE_OK) break;
        int row = sp->record[j + 1];
        if (row >= 0) {
            record(&w, t, y, ny, Y + (size_t)row * ny, U + (size_t)row * 6);
            r->n_recorded = row + 1;
        }
        if (ctl) ctl->intervals++;
    }
    r->t_reached = t;
    r->h = o.h;
    memcpy(r->y_final, y, (size_t)ny * sizeof *y);
    return r->status;
}

void ah_loop_run_batch(int n, const AhLoopCase *cases, const AhLoopSpec *sp, double *Y, double *U,
                       AhLoopResult *res, AhLoopControl *ctl)
{
    for (int i = 0; i < n; i++) {
        size_t ny = (size_t)dimension(&cases[i]);
        ah_loop_run(&cases[i], sp, Y + (size_t)i * sp->n_out * ny, U + (size_t)i * sp->n_out * 6, &res[i], ctl);
        if (ctl) ctl->cases++;
    }
}

void ah_loop_sizes(size_t out[6])
{
    out[0] = sizeof(AhLoopCase);
    out[1] = sizeof(AhLoopSpec);
    out[2] = sizeof(AhLoopResult);
    out[3] = sizeof(AhLoopControl);
    out[4] = sizeof(AhPlant);
    out[5] = sizeof(AhController);
}

void ah_rhs_repeat(const double k[AH_NK], const double z[18], const double u[6], long n, double out[18])
{
    for (long i = 0; i < n; i++) ah_rhs(k, z, u, out);
}
