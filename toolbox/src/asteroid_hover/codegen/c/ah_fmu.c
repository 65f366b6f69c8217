/* The FMU logic shared by the FMI 2.0 and FMI 3.0 glue (see ah_fmu.h). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ah_fmu.h"

#define AH_MAGIC 0x41484655u   /* "AHFU" */

static const char *const CAUSALITY[] = {"parameter", "input", "output", "local"};

/* The value reference of a variable by name (-1 when the model description lacks it). */
static int vr_of(const char *name)
{
    for (int i = 0; i < AH_NV; i++) if (strcmp(ah_variables[i].name, name) == 0) return i;
    return -1;
}

static double value_of(const AhInstance *in, const char *name)
{
    int vr = vr_of(name);
    return vr < 0 ? NAN : in->s.v[vr];
}

void ah_log(AhInstance *in, AhStatus status, const char *fmt, ...)
{
    char msg[2 * AH_MSG];
    va_list ap;
    if (in->log == NULL || (!in->logging_on && status == AH_OK)) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    in->log(in->host, status, status >= AH_ERROR ? "logStatusError" : "logAll", msg);
}

static void reset_values(AhState *s)
{
    memset(s, 0, sizeof *s);
    s->magic = AH_MAGIC;
    for (int i = 0; i < AH_NV; i++) s->v[i] = ah_variables[i].start;
}

AhInstance *ah_new(const char *name, AhLogger log, void *host, int logging_on)
{
    AhInstance *in = calloc(1, sizeof *in);
    if (in == NULL) return NULL;
    for (int i = 0; i < 18; i++) {
        char der[40];
        snprintf(der, sizeof der, "der(%s)", ah_state_names[i]);
        in->vr_z[i] = vr_of(ah_state_names[i]);
        in->vr_der[i] = vr_of(der);
    }
    for (int i = 0; i < 6; i++) in->vr_u[i] = vr_of(ah_input_names[i]);
    for (int i = 0; i < 10; i++) in->vr_derived[i] = vr_of(ah_derived_names[i]);
    for (int i = 0; i < 7; i++) in->vr_out[i] = vr_of(ah_controller_output_names[i]);
    snprintf(in->name, sizeof in->name, "%s", name ? name : "");
    in->log = log;
    in->host = host;
    in->logging_on = logging_on;
    reset_values(&in->s);
    return in;
}

void ah_free(AhInstance *in) { free(in); }

AhStatus ah_reset(AhInstance *in)
{
    reset_values(&in->s);
    return AH_OK;
}

/* ------------------------------------------------------------------ building */
/* core.params.Rule.passes: within the bounds (a NaN never is). */
static int range_passes(const AhRange *r, double x)
{
    return (r->low_open ? x > r->low : x >= r->low) && (r->high_open ? x < r->high : x <= r->high);
}

/* The first violated rule of the table (core.fmu_parameters.check_parameters, with the
 * messages of core.fmu_parameters.check_value and core.params.Rule.check): 0 or -1. */
static int check_rules(const AhInstance *in, const AhRule *rules, int n, char *msg, size_t len)
{
    for (int i = 0; i < n; i++) {
        const AhRule *r = &rules[i];
        if (r->explicit_state && value_of(in, "use_offsets") != 0.0) continue;
        double x = value_of(in, r->parameter);
        if (!isfinite(x)) {
            snprintf(msg, len, "%s: must be finite, got %s", r->label, isnan(x) ? "nan" : x > 0 ? "inf" : "-inf");
            return -1;
        }
        const AhRange *range = &ah_ranges[r->range];
        if (!range_passes(range, x)) {
            snprintf(msg, len, "%s: must be %s, got %g", r->label, range->message, x);
            return -1;
        }
    }
    return 0;
}

/* The checks relating several values (core.params.Spacecraft) and the equilibrium. */
static int body_reference(const AhInstance *in, AhReference *ref, char *msg, size_t len)
{
    static const char *const AX[3] = {"Ixx", "Iyy", "Izz"};
    AhBody body;
    for (int i = 0; i < AH_NP; i++) body.p[i] = value_of(in, ah_model_parameter_names[i]);
    body.axis = (int)value_of(in, "axis");
    const double *I = &body.p[AH_P_Ixx];
    char got[64];
    for (int i = 0; i < 3; i++) {
        if (I[i] <= 0.0) {
            ah_repr(I[i], got, sizeof got);
            snprintf(msg, len, "spacecraft.inertia: %s must be > 0, got %s", AX[i], got);
            return -1;
        }
    }
    double sum = I[0] + I[1] + I[2], tol = 1e-12 * sum;
    for (int i = 0; i < 3; i++) {
        double others = sum - I[i];
        if (I[i] > others + tol) {
            snprintf(msg, len, "spacecraft.inertia: violates the triangle inequality (%s = %g > sum of the "
                     "other two = %g)", AX[i], I[i], others);
            return -1;
        }
    }
    return ah_reference(&body, ref, msg, len);
}

#ifdef AH_PLANT
static int build(AhInstance *in, char *msg, size_t len)
{
    AhPlant *pl = &in->s.pl;
    memset(pl, 0, sizeof *pl);
    if (check_rules(in, ah_plant_rules, AH_N_PLANT_RULES, msg, len) != 0) return -1;
    if (body_reference(in, &pl->ref, msg, len) != 0) return -1;
    if (value_of(in, "use_offsets") != 0.0) {
        double rot[3], off[3];
        for (int i = 0; i < 3; i++) {
            char name[32];
            snprintf(name, sizeof name, "rotation_deg[%d]", i + 1);
            rot[i] = value_of(in, name);
            snprintf(name, sizeof name, "position_offset[%d]", i + 1);
            off[i] = value_of(in, name);
        }
        ah_initial_state(pl->ref.z_e, pl->ref.R_e, rot, off, value_of(in, "rate_scale"), pl->z);
    } else {   /* an explicit state (core.scenarios.initial_state): on the Casimir manifold */
        for (int i = 0; i < 18; i++) pl->z[i] = value_of(in, ah_initial_state_names[i]);
        double residual = ah_casimir_residual(pl->z);
        if (!(residual <= AH_CASIMIR_TOLERANCE)) {
            snprintf(msg, len, "initial.state: off the Casimir manifold (eq 5) by %.3g (> %g): alpha, beta, gamma "
                     "must be orthonormal unit vectors (max |C_i(z) - C_i(Sigma)|)", residual, AH_CASIMIR_TOLERANCE);
            return -1;
        }
    }
    for (int i = 0; i < 18; i++) {
        if (!isfinite(pl->z[i])) {
            snprintf(msg, len, "z0: must be 18 finite numbers [Pi, alpha, beta, gamma, R, P]");
            return -1;
        }
    }
    AhDop853 *o = &pl->ode;
    o->rtol = value_of(in, "rtol");
    for (int i = 0; i < 18; i++) o->atol[i] = o->rtol * ah_state_scale[i];
    double max_step = value_of(in, "max_step");
    o->max_step = max_step > 0.0 ? max_step : INFINITY;
    o->min_step = value_of(in, "min_step");
    o->h = NAN;
    pl->t = in->s.start_time;
    for (int i = 0; i < 6; i++) pl->u[i] = value_of(in, ah_input_names[i]);
    return 0;
}
#else
static int build(AhInstance *in, char *msg, size_t len)
{
    AhController *c = &in->s.ctl;
    memset(c, 0, sizeof *c);
    if (check_rules(in, ah_controller_rules, AH_N_CONTROLLER_RULES, msg, len) != 0) return -1;
    static const char *const vectors[4] = {"damping_w", "damping_v", "robust_damping_w", "robust_damping_v"};
    static const int vector_at[4] = {AH_G_damping_w, AH_G_damping_v, AH_G_robust_damping_w, AH_G_robust_damping_v};
    for (int b = 0; b < 4; b++) {   /* the damping entries (their range checked by the table) */
        for (int i = 0; i < 3; i++) {
            char name[32];
            snprintf(name, sizeof name, "%s[%d]", vectors[b], i + 1);
            c->g[vector_at[b] + i] = value_of(in, name);
        }
    }
    c->g[AH_G_observer_l1] = value_of(in, "observer_l1");
    c->g[AH_G_observer_l2] = value_of(in, "observer_l2");
    c->g[AH_G_dob_torque] = value_of(in, "dob_torque");
    c->g[AH_G_dob_force] = value_of(in, "dob_force");
    if (body_reference(in, &c->ref, msg, len) != 0) return -1;
    for (int i = 0; i < AH_N_GAINS; i++) {
        char name[16];
        snprintf(name, sizeof name, "eta%d", ah_gain_indices[i]);
        c->g[AH_G_eta + i] = value_of(in, name);
    }
    c->g[AH_G_eta13_base] = value_of(in, "eta13_base");
    c->g[AH_G_eta13_growth] = value_of(in, "eta13_growth");
    c->g[AH_G_eta13_time] = value_of(in, "eta13_time");
    c->g[AH_G_epsilon] = value_of(in, "epsilon");
    double lt = value_of(in, "max_torque"), lf = value_of(in, "max_force");
    c->g[AH_G_max_torque] = lt > 0.0 ? lt : INFINITY;   /* 0 = unlimited */
    c->g[AH_G_max_force] = lf > 0.0 ? lf : INFINITY;
    c->law = (int)value_of(in, "law");
    if (c->law == AH_LAW_ROBUST && in->model_exchange) {
        snprintf(msg, len, "law: 3 (robust) has internal states (its observers) that only the CoSimulation "
                 "interface integrates; ModelExchange runs laws 0-2");
        return -1;
    }
    ah_controller_finish(c);
    return 0;
}
#endif

/* Build the component for the current parameters if needed (lazily, also before initialisation). */
static int ensure_built(AhInstance *in)
{
    AhState *s = &in->s;
    if (s->built) return s->failed ? -1 : 0;
    char msg[AH_MSG];
    s->failed = build(in, msg, sizeof msg) != 0;
    if (s->failed) snprintf(s->failure, sizeof s->failure, "invalid parameter: %s", msg);
    else s->failure[0] = 0;
    s->built = 1;
    s->outputs_valid = 0;
    return s->failed ? -1 : 0;
}

/* ------------------------------------------------------------------ variables */
static AhStatus check_vr(AhInstance *in, unsigned vr, int type, const char *what)
{
    if (vr >= AH_NV) {
        ah_log(in, AH_ERROR, "%s: %s: unknown value reference %u", in->name, what, vr);
        return AH_ERROR;
    }
    if (ah_variables[vr].type != type) {
        ah_log(in, AH_ERROR, "%s: %s: variable %s (value reference %u) has another type", in->name, what,
               ah_variables[vr].name, vr);
        return AH_ERROR;
    }
    return AH_OK;
}

AhStatus ah_set(AhInstance *in, unsigned vr, int type, double value)
{
    AhStatus st = check_vr(in, vr, type, "set");
    if (st != AH_OK) return st;
    const AhVariable *var = &ah_variables[vr];
    AhState *s = &in->s;
    if (var->causality != AH_CAUSALITY_PARAMETER && var->causality != AH_CAUSALITY_INPUT) {
        ah_log(in, AH_ERROR, "%s: %s is an %s: it cannot be set", in->name, var->name, CAUSALITY[var->causality]);
        return AH_ERROR;
    }
    if (var->causality == AH_CAUSALITY_PARAMETER && s->phase >= AH_STEPPING) {
        char got[64];
        ah_repr(value, got, sizeof got);
        ah_log(in, AH_ERROR, "%s: parameter %s is fixed after initialisation; the new value %s is refused",
               in->name, var->name, got);
        return AH_ERROR;
    }
    if (s->phase == AH_TERMINATED) {
        ah_log(in, AH_ERROR, "%s: set %s after terminate", in->name, var->name);
        return AH_ERROR;
    }
    s->v[vr] = value;
    s->outputs_valid = 0;
    s->input_error_logged = 0;
    if (var->causality == AH_CAUSALITY_PARAMETER) s->built = 0;
#ifdef AH_PLANT
    for (int i = 0; i < 6; i++) if ((int)vr == in->vr_u[i]) s->pl.u[i] = value;
#endif
    return AH_OK;
}

/* The first of n variables (by value reference) that is not finite, or -1. */
static int first_nonfinite(const AhInstance *in, const int *vrs, int n)
{
    for (int i = 0; i < n; i++) if (!isfinite(in->s.v[vrs[i]])) return i;
    return -1;
}

#ifdef AH_PLANT
static void compute_outputs(AhInstance *in)
{
    AhState *s = &in->s;
    double derived[10];
    ah_plant_outputs(s->pl.ref.k, s->pl.ref.z_e, s->pl.z, derived);
    for (int i = 0; i < 18; i++) s->v[in->vr_z[i]] = s->pl.z[i];
    for (int i = 0; i < 10; i++) s->v[in->vr_derived[i]] = derived[i];
    if (in->vr_der[0] >= 0) {   /* ModelExchange: the derivatives are variables too */
        double dz[18];
        ah_plant_rhs(&s->pl, s->pl.z, dz);
        for (int i = 0; i < 18; i++) s->v[in->vr_der[i]] = dz[i];
    }
}
#else
static void compute_outputs(AhInstance *in)
{
    AhState *s = &in->s;
    double z[18], u[6], e = NAN;
    for (int i = 0; i < 18; i++) z[i] = s->v[in->vr_z[i]];
    int bad = first_nonfinite(in, in->vr_z, 18);
    if (bad >= 0) {
        for (int i = 0; i < 6; i++) u[i] = NAN;
        if (!s->input_error_logged) {
            char got[64];
            ah_repr(z[bad], got, sizeof got);
            ah_log(in, AH_ERROR, "%s: non-finite input %s = %s at t = %.9g s; outputs are NaN", in->name,
                   ah_state_names[bad], got, s->time);
            s->input_error_logged = 1;
        }
    } else {
        double residual = ah_casimir_residual(z);
        if (residual > AH_OFF_MANIFOLD) {
            if (!s->warned) {
                ah_log(in, AH_WARNING, "%s: the input state is off the Casimir manifold by %.3g (> %g) at "
                       "t = %.9g s: not a measurement; T = F = 0 until a valid state arrives", in->name, residual,
                       AH_OFF_MANIFOLD, s->time);
                s->warned = 1;
            }
            for (int i = 0; i < 6; i++) u[i] = 0.0;
        } else {
            if (s->phase != AH_STEPPING) s->ctl.have_x = 0;   /* law 3: before the first step x follows z */
            ah_controller_output(&s->ctl, s->time, z, u);
            e = ah_controller_energy_error(&s->ctl, z);
        }
    }
    for (int i = 0; i < 6; i++) s->v[in->vr_out[i]] = u[i];
    s->v[in->vr_out[6]] = e;
}
#endif

AhStatus ah_get(AhInstance *in, unsigned vr, int type, double *value)
{
    AhStatus st = check_vr(in, vr, type, "get");
    if (st != AH_OK) return st;
    AhState *s = &in->s;
    const AhVariable *var = &ah_variables[vr];
    if (var->causality == AH_CAUSALITY_OUTPUT || var->causality == AH_CAUSALITY_LOCAL) {
        if (ensure_built(in) != 0) {
            *value = NAN;
            ah_log(in, AH_ERROR, "%s: %s is undefined: %s", in->name, var->name, s->failure);
            return AH_ERROR;
        }
        if (!s->outputs_valid) {
            compute_outputs(in);
            s->outputs_valid = 1;
        }
    }
    *value = s->v[vr];
    if (type == AH_TYPE_REAL && !isfinite(*value)) {
        /* A non-finite number never leaves with an OK status; a Warning lets a host read the
         * other outputs (e.g. energy_error off the Casimir manifold, where F_C is undefined). */
        ah_log(in, AH_WARNING, "%s: %s is not finite (%g)", in->name, var->name, *value);
        return AH_WARNING;
    }
    return AH_OK;
}

/* ------------------------------------------------------------------ life cycle */
AhStatus ah_setup_start(AhInstance *in, double start_time)
{
    if (in->s.phase != AH_INSTANTIATED) {
        ah_log(in, AH_ERROR, "%s: setupExperiment after enterInitializationMode", in->name);
        return AH_ERROR;
    }
    if (!isfinite(start_time)) {
        ah_log(in, AH_ERROR, "%s: the start time must be finite, got %g", in->name, start_time);
        return AH_ERROR;
    }
    in->s.start_time = in->s.time = start_time;
    return AH_OK;
}

AhStatus ah_enter_initialisation(AhInstance *in, double start_time)
{
    AhState *s = &in->s;
    if (s->phase != AH_INSTANTIATED) {
        ah_log(in, AH_ERROR, "%s: enterInitializationMode called twice or after initialisation", in->name);
        return AH_ERROR;
    }
    if (!isfinite(start_time)) {
        ah_log(in, AH_ERROR, "%s: the start time must be finite, got %g", in->name, start_time);
        return AH_ERROR;
    }
    s->start_time = s->time = start_time;
    s->built = 0;
    s->phase = AH_INITIALISATION;
    return AH_OK;
}

AhStatus ah_exit_initialisation(AhInstance *in)
{
    AhState *s = &in->s;
    if (s->phase != AH_INITIALISATION) {
        ah_log(in, AH_ERROR, "%s: exitInitializationMode without enterInitializationMode", in->name);
        return AH_ERROR;
    }
    s->built = 0;   /* the start time may have changed */
    if (ensure_built(in) != 0) {
        ah_log(in, AH_ERROR, "%s: %s", in->name, s->failure);
        return AH_ERROR;
    }
    s->phase = AH_STEPPING;
    s->time = s->start_time;
#ifdef AH_PLANT
    s->pl.t = s->start_time;
#else
    s->ctl.have_x = 0;   /* law 3: the observers start from the first measurement */
#endif
    s->outputs_valid = 0;
    return AH_OK;
}

AhStatus ah_do_step(AhInstance *in, double t, double h)
{
    AhState *s = &in->s;
    if (s->phase != AH_STEPPING) {
        ah_log(in, AH_ERROR, "%s: doStep outside step mode (call exitInitializationMode first%s)", in->name,
               s->failed ? "; the parameters are invalid" : "");
        return AH_ERROR;
    }
    if (!isfinite(t) || !isfinite(h) || !(h > 0.0)) {
        ah_log(in, AH_ERROR, "%s: doStep needs a finite current time and a step size > 0, got t = %g s, h = %g s",
               in->name, t, h);
        return AH_ERROR;
    }
#ifdef AH_PLANT
    int bad = first_nonfinite(in, in->vr_u, 6);
    if (bad >= 0) {
        char list[128] = "";
        for (int i = 0; i < 6; i++) {
            if (isfinite(s->v[in->vr_u[i]])) continue;
            if (list[0]) strcat(list, ", ");
            strcat(list, ah_input_names[i]);
        }
        ah_log(in, AH_ERROR, "%s: inputs: non-finite value in %s at t = %.9g s; step discarded", in->name, list, t);
        return AH_DISCARD;
    }
    char msg[AH_MSG];
    AhPlant saved = s->pl;   /* a discarded step leaves the component as it was (the integrator too) */
    if (ah_plant_step(&s->pl, t, h, msg, sizeof msg) != 0) {
        s->pl = saved;
        ah_log(in, AH_ERROR, "%s: integration failed on [%.9g, %.9g] s: %s; step discarded", in->name, t, t + h,
               msg);
        return AH_DISCARD;
    }
    if (!isfinite(ah_hamiltonian(s->pl.ref.k, s->pl.z))) {   /* the state overflowed its energy */
        s->pl = saved;
        ah_log(in, AH_ERROR, "%s: the state at t = %.9g s has a non-finite energy H; step discarded", in->name, t + h);
        return AH_DISCARD;
    }
#else
    int bad = first_nonfinite(in, in->vr_z, 18);
    if (bad >= 0) {
        char got[64];
        ah_repr(s->v[in->vr_z[bad]], got, sizeof got);
        ah_log(in, AH_ERROR, "%s: non-finite input %s = %s at t = %.9g s; step discarded", in->name,
               ah_state_names[bad], got, t);
        return AH_DISCARD;
    }
    double z[18];
    for (int i = 0; i < 18; i++) z[i] = s->v[in->vr_z[i]];
    char msg[AH_MSG];
    if (ah_casimir_residual(z) <= AH_OFF_MANIFOLD && ah_controller_step(&s->ctl, t, h, z, msg, sizeof msg) != 0) {
        ah_log(in, AH_ERROR, "%s: %s; step discarded", in->name, msg);
        return AH_DISCARD;
    }
#endif
    s->time = t + h;
    s->outputs_valid = 0;
    return AH_OK;
}

AhStatus ah_terminate(AhInstance *in)
{
    in->s.phase = AH_TERMINATED;
    return AH_OK;
}

/* ------------------------------------------------------------------ ModelExchange */
/* The plant's 18 continuous states are z; the controller has none (its outputs follow the
 * inputs and the time). */
static AhStatus me_ready(AhInstance *in, const char *what, size_t n)
{
    if (n != AH_N_STATES) {
        ah_log(in, AH_ERROR, "%s: %s: the model has %d continuous states, not %zu", in->name, what, AH_N_STATES, n);
        return AH_ERROR;
    }
    if (ensure_built(in) != 0) {
        ah_log(in, AH_ERROR, "%s: %s: %s", in->name, what, in->s.failure);
        return AH_ERROR;
    }
    return AH_OK;
}

AhStatus ah_me_set_time(AhInstance *in, double t)
{
    if (!isfinite(t)) {
        ah_log(in, AH_ERROR, "%s: setTime: the time must be finite, got %g", in->name, t);
        return AH_ERROR;
    }
    in->s.time = t;
#ifdef AH_PLANT
    in->s.pl.t = t;
#endif
    in->s.outputs_valid = 0;
    return AH_OK;
}

AhStatus ah_me_set_states(AhInstance *in, const double *x, size_t n)
{
    AhStatus st = me_ready(in, "setContinuousStates", n);
    if (st != AH_OK) return st;
    for (size_t i = 0; i < n; i++) {
        if (!isfinite(x[i])) {
            ah_log(in, AH_ERROR, "%s: setContinuousStates: non-finite state %s = %g", in->name, ah_state_names[i],
                   x[i]);
            return AH_ERROR;
        }
    }
#ifdef AH_PLANT
    memcpy(in->s.pl.z, x, 18 * sizeof(double));
#endif
    in->s.outputs_valid = 0;
    return AH_OK;
}

AhStatus ah_me_get_states(AhInstance *in, double *x, size_t n)
{
    AhStatus st = me_ready(in, "getContinuousStates", n);
#ifdef AH_PLANT
    if (st == AH_OK) memcpy(x, in->s.pl.z, 18 * sizeof(double));
#else
    (void)x;
#endif
    return st;
}

AhStatus ah_me_get_derivatives(AhInstance *in, double *dx, size_t n)
{
    AhStatus st = me_ready(in, "getDerivatives", n);
    if (st != AH_OK) return st;
#ifdef AH_PLANT
    int bad = first_nonfinite(in, in->vr_u, 6);
    if (bad >= 0) {
        ah_log(in, AH_ERROR, "%s: getDerivatives: non-finite input %s", in->name, ah_input_names[bad]);
        return AH_ERROR;
    }
    ah_plant_rhs(&in->s.pl, in->s.pl.z, dx);
    for (int i = 0; i < 18; i++) {
        if (!isfinite(dx[i])) {
            ah_log(in, AH_ERROR, "%s: getDerivatives: non-finite derivative of %s", in->name, ah_state_names[i]);
            return AH_ERROR;
        }
    }
#else
    (void)dx;
#endif
    return AH_OK;
}

AhStatus ah_me_get_nominals(AhInstance *in, double *x, size_t n)
{
    if (n != AH_N_STATES) return me_ready(in, "getNominalsOfContinuousStates", n);
    memcpy(x, ah_state_scale, n * sizeof(double));
    return AH_OK;
}

/* ------------------------------------------------------------------ FMU state */
typedef struct { char guid[64]; unsigned long size; } AhStateHeader;

size_t ah_state_size(void) { return sizeof(AhStateHeader) + sizeof(AhState); }

AhStatus ah_state_serialise(const AhState *s, unsigned char *out, size_t n)
{
    AhStateHeader h;
    if (n < ah_state_size()) return AH_ERROR;
    memset(&h, 0, sizeof h);
    snprintf(h.guid, sizeof h.guid, "%s", AH_GUID);
    h.size = (unsigned long)sizeof(AhState);
    memcpy(out, &h, sizeof h);
    memcpy(out + sizeof h, s, sizeof *s);
    return AH_OK;
}

AhStatus ah_state_deserialise(AhInstance *in, const unsigned char *bytes, size_t n, AhState *s)
{
    AhStateHeader h;
    if (bytes == NULL || n != ah_state_size()) {
        ah_log(in, AH_ERROR, "%s: deserializeFMUstate: %zu bytes, expected %zu", in->name, n, ah_state_size());
        return AH_ERROR;
    }
    memcpy(&h, bytes, sizeof h);
    if (strncmp(h.guid, AH_GUID, sizeof h.guid) != 0 || h.size != sizeof(AhState)) {
        ah_log(in, AH_ERROR, "%s: deserializeFMUstate: the state is from another FMU or build", in->name);
        return AH_ERROR;
    }
    memcpy(s, bytes + sizeof h, sizeof *s);
    if (s->magic != AH_MAGIC) {
        ah_log(in, AH_ERROR, "%s: deserializeFMUstate: corrupt state", in->name);
        return AH_ERROR;
    }
    return AH_OK;
}
