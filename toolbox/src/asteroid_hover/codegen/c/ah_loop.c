/* The compiled closed loop (hand-written glue): ah_loop.h.  The right-hand side (eq 9, the
 * control laws with their saturation, the robust law's internal states, the sensors' readings,
 * |T| and |F|) is the generated fused loop of ah_loop_rhs.c, its constants prepared once per
 * controller sample; the Jacobian and the recorded control are the generated functions of
 * ah_equations.c (composed by ah_closed_loop_jac.c); the noise generator is core.sensing's
 * counter-based splitmix64 and Box-Muller with its generated constants. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "ah_closed_loop_jac.h"
#include "ah_forces.h"
#include "ah_loop.h"
#include "ah_loop_rhs.h"

/* The right-hand side's data: the case, the noise of the current controller sample, the fused
 * loop of the case's law (with the environment: forced) and its constants for this sample. */
#define WORK_NC (AH_LOOP_NC > AH_FORCED_NC ? AH_LOOP_NC : AH_FORCED_NC)
#define WORK_MAX_POINTS (AH_LOOP_MAX_POINTS > AH_FORCED_MAX_POINTS ? AH_LOOP_MAX_POINTS : AH_FORCED_MAX_POINTS)
typedef struct {
    const AhLoopCase *c;
    int nx;
    double normals[AH_N_NOISE];
    const AhLoopKernel *kernel;
    const AhForcedKernel *forced;
    double k[WORK_NC];
} Work;

/* The fused loop's constants for the current sample (after a change of w->normals): the field at
 * the kernel's points fixed over a sample first (the robust law's commanded pose). */
static void prepare(Work *w)
{
    const AhLoopCase *c = w->c;
    double fdc[WORK_MAX_POINTS * AH_POINT_SIZE] = {0.0}, r[WORK_MAX_POINTS * 3];
    if (w->forced) {
        const AhForcedKernel *kn = w->forced;
        if (kn->n_const) {
            kn->const_where(c->k, c->ctl.ref.k, c->ctl.g, c->s, w->normals, c->sigma, r);
            ah_field_points(c->field, c->ctl.field, kn->n_const, kn->const_points, r, fdc);
        }
        kn->prepare(c->k, c->ctl.ref.k, c->ctl.g, c->s, w->normals, c->sigma, c->env, fdc, w->k);
    } else {
        const AhLoopKernel *kn = w->kernel;
        if (kn->n_const) {
            kn->const_where(c->k, c->ctl.ref.k, c->ctl.g, c->s, w->normals, c->sigma, r);
            ah_field_points(c->field, c->ctl.field, kn->n_const, kn->const_points, r, fdc);
        }
        kn->prepare(c->k, c->ctl.ref.k, c->ctl.g, c->s, w->normals, c->sigma, fdc, w->k);
    }
}

/* A Work for case c (kernel NULL: an unknown law): the fused loop of its law, its sensors and its
 * truth fields (ah_loop_rhs.h: the plant's, the controller's model's). */
static Work work_of(const AhLoopCase *c)
{
    Work w = {c, ah_closed_loop_size(c->ctl.law) - 20, {0.0}, NULL, NULL, {0.0}};
    if (w.nx >= 0) {
        const int fields = (c->field != NULL) + 2 * (c->ctl.field != NULL);
        w.kernel = &ah_loop_kernels[fields][c->ctl.law][c->sensor ? 1 : 0];
        if (c->env) w.forced = &ah_forced_kernels[fields][c->ctl.law][c->sensor ? 1 : 0];
        prepare(&w);
    }
    return w;
}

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
    uint64_t base = mix(key ^ ((uint64_t)k * (uint64_t)AH_COUNTER_STEP));
    double u[2 * AH_N_NOISE];
    for (int j = 0; j < 2 * AH_N_NOISE; j++) {
        uint64_t h = mix(base + (uint64_t)j * (uint64_t)AH_COMPONENT_STEP);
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
    double fd[WORK_MAX_POINTS * AH_POINT_SIZE], r[WORK_MAX_POINTS * 3];
    if (w->forced) {
        const AhForcedKernel *kn = w->forced;
        double sun[4];
        if (kn->n_points) {
            kn->where(w->k, t, y, r);
            ah_field_points(w->c->field, w->c->ctl.field, kn->n_points, kn->points, r, fd);
        }
        ah_sun_direction(w->c->env, t, sun);
        kn->rhs(w->k, t, y, sun, fd, dy);
    } else {
        const AhLoopKernel *kn = w->kernel;
        if (kn->n_points) {
            kn->where(w->k, t, y, r);
            ah_field_points(w->c->field, w->c->ctl.field, kn->n_points, kn->points, r, fd);
        }
        kn->rhs(w->k, t, y, fd, dy);
    }
}

/* The environment's part of the Jacobian (n x n, row-major): eq 9 is linear in the wrench e(t, z)
 * the environment adds to u (neither d f/du nor e depends on the field), so d f/dz gains
 * (d f/du)(d e/dz). */
static void add_environment_jacobian(const AhLoopCase *c, double t, const double *y, int n, double *jac)
{
    double sun[4], de[6 * 18], b[18 * 6], u0[6] = {0.0};
    ah_sun_direction(c->env, t, sun);
    ah_environment_jacobian(c->k, c->env, sun, y, de);
    ah_rhs_input_jacobian(c->k, y, u0, b);
    for (int i = 0; i < 18; i++)
        for (int j = 0; j < 18; j++) {
            double sum = 0.0;
            for (int l = 0; l < 6; l++) sum += b[i * 6 + l] * de[l * 18 + j];
            jac[i * n + j] += sum;
        }
}

/* The Jacobian of loop_fun (ah_closed_loop_jacobian; the reading and its ds/dz when there are sensors). */
static void loop_jac(void *ctx, double t, const double *y, double *jac)
{
    const Work *w = ctx;
    const AhLoopCase *c = w->c;
    double buf[18], ds_dz[18 * 18];
    const double *seen = seen_state(w, y, buf);
    if (c->sensor) ah_sensed_state_jacobian(y, c->s, w->normals, c->sigma, ds_dz);
    ah_closed_loop_jacobian(c->k, c->ctl.ref.k, c->ctl.g, c->ctl.law, t, y, seen, c->sensor ? ds_dz : NULL,
                            c->field, c->ctl.field, jac);
    if (c->env) add_environment_jacobian(c, t, y, ah_closed_loop_size(c->ctl.law), jac);
}

static void record(const Work *w, double t, const double *y, int ny, double *Y, double *U)
{
    double buf[18];
    memcpy(Y, y, (size_t)ny * sizeof *y);
    ah_control_law(&w->c->ctl, t, seen_state(w, y, buf), y + 20, U);
}

/* After a jump of the inputs a method starts from at most this many times its first step after the
 * previous jump. */
#define AH_RESTART_GROWTH 2.0

/* The integrators of a run and the choice between them (kept between landing intervals), both
 * with dense output: their steps end only where the right-hand side jumps (the noise of a new
 * controller sample) and at the run's end; the landing times in between are interpolated. */
typedef struct {
    AhDop853Dense dop;
    AhRosenbrockDense ros;
    AhRadauDense rad;
    int radau;                      /* the stiff method: Radau (else RODAS4) */
    AhStiffChoice choice;
    double scale[AH_ODE_MAX];       /* atol / rtol: the choice's scaling of the Jacobian */
    double t_handover;              /* after a switch: the times up to here come from the other method's
                                     * last step (-inf: none) */
    int ny;
} Methods;

/* The automatic choice's tests of each step (AhDop853StepHook, AhStiffStepHook). */
static int explicit_step(void *c, const AhOde *ode, double t, const double *y, double hlamb, double h, double attempts,
                         double h_next, AhOdeCounters *count)
{
    return ah_stiff_choice_explicit_step(c, ode, t, y, hlamb, h, attempts, h_next, count);
}

static int stiff_step(void *c, const double *J, double h, double attempts, double h_next)
{
    return ah_stiff_choice_stiff_step(c, J, h, attempts, h_next);
}

/* The automatic choice (with either stiff method). */
static int is_auto(int method)
{
    return method == AH_METHOD_AUTO || method == AH_METHOD_AUTO_RADAU;
}

/* The stiff method's dense state (its step hook: NULL, none) and its proposed step. */
static AhStiffDense *stiff_dense(Methods *m)
{
    return m->radau ? &m->rad.d : &m->ros.d;
}

static void set_stiff_hook(Methods *m, AhStiffStepHook hook)
{
    stiff_dense(m)->on_step = hook;
}

static double *stiff_h(Methods *m)
{
    return m->radau ? &m->rad.r.h : &m->ros.r.h;
}

static int start_methods(Methods *m, const AhLoopSpec *sp, int ny, char *msg, size_t n)
{
    AhDop853 *o = &m->dop.o;
    o->rtol = sp->rtol;
    memcpy(o->atol, sp->atol, sizeof o->atol);
    o->max_step = sp->max_step;
    o->min_step = sp->min_step;
    o->h = NAN;
    o->err_old = AH_ERR_OLD_FLOOR;
    m->ny = ny;
    m->t_handover = -INFINITY;
    m->radau = sp->method == AH_METHOD_RADAU || sp->method == AH_METHOD_AUTO_RADAU;
    for (int i = 0; i < ny; i++) m->scale[i] = sp->atol[i] / sp->rtol;
    ah_stiff_choice_init(&m->choice, ny, m->scale, sp->method == AH_METHOD_ROSENBROCK || sp->method == AH_METHOD_RADAU);
    m->dop.on_step = is_auto(sp->method) ? explicit_step : NULL;
    m->ros.d.on_step = m->rad.d.on_step = NULL;   /* set per call: the stiff method hands back while DOP853 has budget */
    m->ros.d.h_first = m->rad.d.h_first = NAN;
    m->dop.on_step_ctx = m->ros.d.on_step_ctx = m->rad.d.on_step_ctx = &m->choice;
    if (sp->method < AH_METHOD_DOP853 || sp->method > AH_METHOD_AUTO_RADAU) {
        snprintf(msg, n, "integration method %d: must be %d (DOP853), %d (RODAS4), %d (auto), %d (Radau) or %d "
                 "(auto with Radau)", sp->method, AH_METHOD_DOP853, AH_METHOD_ROSENBROCK, AH_METHOD_AUTO,
                 AH_METHOD_RADAU, AH_METHOD_AUTO_RADAU);
        return -1;
    }
    return m->radau ? ah_radau_init(&m->rad.r, ny, sp->rtol, sp->atol, sp->max_step, sp->min_step, msg, n)
                    : ah_rosenbrock_init(&m->ros.r, ny, sp->rtol, sp->atol, sp->max_step, sp->min_step, msg, n);
}

/* Both methods (re)start at (t, y): the run's start, or a jump of the right-hand side (a new noise
 * sample; the automatic choice may hand the interval to RODAS4 again: ah_stiff_choice_restart).  After a
 * jump RODAS4 starts from its proposed step, at most AH_RESTART_GROWTH times the first step it took after
 * the previous jump (the inputs jump again as they did then: the step proposed at the end of a quiet
 * interval, up to the interval, would be rejected three times on the noisy paper-law cases), and without
 * the memory of Gustafsson's prediction: the error's trend over the last steps before the jump says
 * nothing about the steps after it (kept, it cut the second step after each jump fivefold: 3.5 % more
 * steps on the noisy paper-law cases).  DOP853 starts from its proposed step, as the Python ensemble does
 * (the cap measured no faster there). */
static void restart(Methods *m, double t, const double *y, AhLoopResult *r)
{
    if (m->dop.on_step && ah_stiff_choice_restart(&m->choice)) r->switches = m->choice.switches;
    ah_dop853_dense_start(&m->dop, t, y, m->ny);
    if (m->radau) {
        m->rad.r.h_prev = m->rad.r.err_prev = NAN;
        if (isfinite(m->rad.d.h_first)) m->rad.r.h = fmin(m->rad.r.h, AH_RESTART_GROWTH * m->rad.d.h_first);
        ah_radau_dense_start(&m->rad, t, y, m->ny);
    } else {
        m->ros.r.h_prev = m->ros.r.err_prev = NAN;
        if (isfinite(m->ros.d.h_first)) m->ros.r.h = fmin(m->ros.r.h, AH_RESTART_GROWTH * m->ros.d.h_first);
        ah_rosenbrock_dense_start(&m->ros, t, y, m->ny);
    }
    m->t_handover = -INFINITY;
}

/* Where method k has integrated to (its last accepted point), and the state there. */
static double point(const Methods *m, int k, const double **y)
{
    if (k == AH_METHOD_DOP853) {
        if (y) *y = m->dop.y;
        return m->dop.t;
    }
    const AhStiffDense *d = m->radau ? &m->rad.d : &m->ros.d;   /* stiff_dense, for a const Methods */
    if (y) *y = d->y;
    return d->t;
}

static int dense_to(Methods *m, int k, const AhOde *ode, double t_out, double t_stop, double *y, double budget,
                    AhLoopResult *r)
{
    if (k == AH_METHOD_DOP853)
        return ah_dop853_dense_to(&m->dop, ode, t_out, t_stop, y, budget, &r->count, r->message, AH_MSG);
    return m->radau ? ah_radau_dense_to(&m->rad, ode, t_out, t_stop, y, budget, &r->count, r->message, AH_MSG)
                    : ah_rosenbrock_dense_to(&m->ros, ode, t_out, t_stop, y, budget, &r->count, r->message, AH_MSG);
}

/* y(t_out) by the current method (steps up to t_stop at most), its time and steps added to the
 * result's; a time the other method's last step holds (after a switch) from that step. */
static int call(Methods *m, const AhLoopSpec *sp, const AhOde *ode, double t_out, double t_stop, double *y,
                AhLoopResult *r)
{
    int k = m->choice.method;
    if (t_out <= m->t_handover) return dense_to(m, 1 - k, ode, t_out, t_stop, y, 0.0, r);
    double t0 = point(m, k, NULL), steps0 = r->count.naccept;
    double budget = fmin(sp->interval_steps, sp->total_steps - r->method_steps[k]);
    int status = dense_to(m, k, ode, t_out, t_stop, y, budget, r);
    r->method_time[k] += point(m, k, NULL) - t0;
    r->method_steps[k] += r->count.naccept - steps0;
    return status;
}

/* The other method goes on from the point of method k (the choice switched): DOP853 from RODAS4's
 * step, at most the explicit stability bound; RODAS4 from DOP853's step.  reached: method k reached the
 * landing time, so the times up to its point come from its last step. */
static void hand_over(Methods *m, int k, int reached, AhLoopResult *r)
{
    const double *yk;
    double tk = point(m, k, &yk);
    r->switches = m->choice.switches;
    if (k == AH_METHOD_ROSENBROCK) {
        double h = *stiff_h(m), rho = m->choice.rho;
        m->dop.o.h = rho > 0.0 && isfinite(rho) ? fmin(h, AH_STIFF_HLAMB / rho) : h;
        m->dop.o.err_old = AH_ERR_OLD_FLOOR;   /* its controller starts afresh, as from a starting step */
        ah_dop853_dense_start(&m->dop, tk, yk, m->ny);
    } else {
        if (m->radau) {   /* with a fresh Jacobian: the last one is from before the explicit stretch */
            ah_radau_dense_start(&m->rad, tk, yk, m->ny);
            m->rad.r.h_prev = m->rad.r.err_prev = NAN;
            m->rad.r.jac = AH_RADAU_JAC_RENEW;
        } else {
            ah_rosenbrock_dense_start(&m->ros, tk, yk, m->ny);
            m->ros.r.h_prev = m->ros.r.err_prev = NAN;
        }
        *stiff_h(m) = m->dop.o.h;
        if (isnan(r->t_first_stiff)) r->t_first_stiff = tk;
    }
    m->t_handover = reached ? tk : -INFINITY;
}

/* One landing interval, to t_out, with the switches of the automatic choice (the dense integrators
 * stop where it switches: the other method goes on from there).  When DOP853 stops on its budget or a
 * collapse, RODAS4 goes on from the point reached (its own budget).  A failure of RODAS4 ends the run,
 * and once DOP853 has spent its budget of the run RODAS4 keeps the rest. */
static int integrate(Methods *m, const AhLoopSpec *sp, const AhOde *ode, double t_out, double t_stop, double *y,
                     AhLoopResult *r)
{
    for (;;) {
        int k = m->choice.method;
        if (t_out <= m->t_handover) return call(m, sp, ode, t_out, t_stop, y, r);
        if (is_auto(sp->method))
            set_stiff_hook(m, sp->total_steps - r->method_steps[AH_METHOD_DOP853] > 0.0 ? stiff_step : NULL);
        int status = call(m, sp, ode, t_out, t_stop, y, r);
        if (!is_auto(sp->method)) return status;
        if (k == AH_METHOD_DOP853 && (status == AH_ODE_BUDGET || status == AH_ODE_COLLAPSE)) {
            /* after a collapse DOP853's step is the one it failed at, below min_step: the stiff method starts
             * from DOP853's last accepted step instead (Hairer's starting step when there is none since the
             * last restart) */
            if (status == AH_ODE_COLLAPSE) m->dop.o.h = m->dop.h_old >= sp->min_step ? m->dop.h_old : NAN;
            ah_stiff_choice_force_stiff(&m->choice, m->dop.o.h);
            r->message[0] = '\0';   /* DOP853 gave up within the interval: RODAS4 finishes it */
            status = AH_ODE_SWITCH;
        }
        if (status != AH_ODE_OK && status != AH_ODE_SWITCH) return status;
        if (m->choice.method != k) hand_over(m, k, status == AH_ODE_OK, r);
        if (status == AH_ODE_OK) return status;
    }
}

/* A failed run's message begins with the name of the method that stopped it (under the automatic choice:
 * the stiff method, or DOP853 on a non-finite value). */
static void name_method(const Methods *m, AhLoopResult *r)
{
    char why[AH_MSG];
    const char *name = m->choice.method == AH_METHOD_DOP853 ? "DOP853" : m->radau ? "Radau IIA" : "RODAS4";
    memcpy(why, r->message, sizeof why);
    snprintf(r->message, AH_MSG, "%s: %s", name, why);
}

/* The dimension ny of a case's state y (-1: an unknown law). */
static int dimension(const AhLoopCase *c)
{
    return ah_closed_loop_size(c->ctl.law);
}

int ah_loop_run(const AhLoopCase *c, const AhLoopSpec *sp, double *Y, double *U, AhLoopResult *r,
                AhLoopControl *ctl)
{
    int ny = dimension(c);
    Work w = work_of(c);
    int noise = noisy(c);
    AhOde ode = {ny, loop_fun, loop_jac, &w};
    Methods m;
    double y[AH_ODE_MAX], t = sp->t_land[0];
    memset(r, 0, sizeof *r);
    r->t_first_stiff = sp->method == AH_METHOD_ROSENBROCK || sp->method == AH_METHOD_RADAU ? t : NAN;
    r->t_reached = t;
    if (ny < 0) {
        snprintf(r->message, AH_MSG, "law %d: unknown", c->ctl.law);
        return r->status = AH_LOOP_INVALID;
    }
    if (start_methods(&m, sp, ny, r->message, AH_MSG) != 0) return r->status = AH_LOOP_INVALID;
    if (noise) {
        ah_counter_normals(c->key, 0, w.normals);
        prepare(&w);
    }
    memcpy(y, c->z0, 18 * sizeof *y);
    y[18] = y[19] = 0.0;
    if (w.nx) {   /* the internal states start from the first measurement */
        double buf[18];
        ah_robust_initial_state(c->ctl.ref.k, c->ctl.g, seen_state(&w, y, buf), y + 20);
    }
    restart(&m, t, y, r);
    /* the right-hand side jumps at each landing time with noise (a new sample), else only at the end */
    const double t_end = sp->t_land[sp->n_land - 1];
    if (sp->record[0] >= 0) {
        record(&w, t, y, ny, Y + (size_t)sp->record[0] * (size_t)ny, U + (size_t)sp->record[0] * 6);
        r->n_recorded = sp->record[0] + 1;
    }
    for (int j = 0; j + 1 < sp->n_land; j++) {
        if (ctl && ctl->stop) {
            r->status = AH_LOOP_INTERRUPTED;
            snprintf(r->message, AH_MSG, "interrupted (Ctrl-C) at t = %g s", t);
            break;
        }
        if (noise && j > 0) {
            ah_counter_normals(c->key, j, w.normals);
            prepare(&w);
            restart(&m, t, y, r);
        }
        r->status = integrate(&m, sp, &ode, sp->t_land[j + 1], noise ? sp->t_land[j + 1] : t_end, y, r);
        if (r->status != AH_ODE_OK) {
            name_method(&m, r);
            break;
        }
        t = sp->t_land[j + 1];
        int row = sp->record[j + 1];
        if (row >= 0) {
            record(&w, t, y, ny, Y + (size_t)row * (size_t)ny, U + (size_t)row * 6);
            r->n_recorded = row + 1;
        }
        if (ctl) ctl->intervals++;
    }
    if (r->status == AH_ODE_OK || r->status == AH_LOOP_INTERRUPTED) {
        r->t_reached = t;
        memcpy(r->y_final, y, (size_t)ny * sizeof *y);
    } else {   /* the last accepted point */
        const double *yk;
        r->t_reached = point(&m, m.choice.method, &yk);
        memcpy(r->y_final, yk, (size_t)ny * sizeof *y);
    }
    r->h = m.choice.method == AH_METHOD_DOP853 ? m.dop.o.h : *stiff_h(&m);
    return r->status;
}

void ah_loop_run_batch(int n, const AhLoopCase *cases, const AhLoopSpec *sp, double *Y, double *U,
                       AhLoopResult *res, AhLoopControl *ctl)
{
    for (int i = 0; i < n; i++) {
        size_t ny = (size_t)(dimension(&cases[i]) < 0 ? 0 : dimension(&cases[i]));
        ah_loop_run(&cases[i], sp, Y + (size_t)i * (size_t)sp->n_out * ny, U + (size_t)i * (size_t)sp->n_out * 6,
                    &res[i], ctl);
        if (ctl) ctl->cases++;
    }
}

int ah_loop_derivatives(const AhLoopCase *c, const double normals[AH_N_NOISE], double t, const double *y,
                        double *dy, double *jac)
{
    Work w = work_of(c);
    if (w.nx < 0) return -1;
    if (noisy(c)) {
        memcpy(w.normals, normals, sizeof w.normals);
        prepare(&w);
    }
    if (dy) loop_fun(&w, t, y, dy);
    if (jac) loop_jac(&w, t, y, jac);
    return w.nx + 20;
}

void ah_loop_sizes(size_t out[7])
{
    out[6] = sizeof(AhField);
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

int ah_field_repeat(const AhField *f, const double r[3], int order, long n, double out[AH_FIELD_NC])
{
    int status = 0;
    for (long i = 0; i < n; i++) status |= ah_field_derivatives(f, r, order, out);
    return status;
}

int ah_loop_rhs_repeat(const AhLoopCase *c, double t, const double *y, long n, double *dy)
{
    Work w = work_of(c);
    if (w.nx < 0) return -1;
    AhOde ode = {w.nx + 20, loop_fun, NULL, &w};
    for (long i = 0; i < n; i++) ode.fun(ode.ctx, t, y, dy);
    return ode.n;
}
