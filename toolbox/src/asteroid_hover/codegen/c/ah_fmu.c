/* The FMU logic shared by the FMI 2.0 and FMI 3.0 glue (see ah_fmu.h). */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ah_fmu.h"

static const char *const PHASE[] = {"instantiated", "initialisation", "stepping", "terminated"};

/* The calls whose faults this file reports (the same names in FMI 2.0 and FMI 3.0). */
enum { C_SETUP, C_ENTER, C_EXIT, C_DO_STEP, C_N };
static const char *const CALL[C_N] = {"setupExperiment", "enterInitializationMode", "exitInitializationMode",
                                      "doStep"};
/* By variable type (AH_TYPE_*): the get and set calls, the type's name, what a bad read gives. */
static const char *const GET[2][4] = {{"getReal", "getInteger", "getBoolean", "getString"},
                                      {"getFloat64", "getInt32", "getBoolean", "getString"}};
static const char *const SET[2][4] = {{"setReal", "setInteger", "setBoolean", "setString"},
                                      {"setFloat64", "setInt32", "setBoolean", "setString"}};
static const char *const TYPE[2][4] = {{"a Real", "an Integer", "a Boolean", "a String"},
                                       {"a Float64", "an Int32", "a Boolean", "a String"}};
static const char *const FALLBACK[4] = {"0.0", "0", "False", "''"};

static int v3(const AhInstance *in) { return in->fmi_version == 3; }
static const char *call(const AhInstance *in, int c) { (void)in; return CALL[c]; }

int ah_to_int(double x)
{
    return x >= -2147483648.0 && x <= 2147483647.0 ? (int)x : 0;
}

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

/* A value as Python's repr of the variable's type prints it (3, True, 0.5, nan). */
static void repr_typed(double x, int type, char *buf, size_t n)
{
    if (type == AH_TYPE_INTEGER) snprintf(buf, n, "%d", ah_to_int(x));
    else if (type == AH_TYPE_BOOLEAN) snprintf(buf, n, "%s", x != 0.0 ? "True" : "False");
    else ah_repr(x, buf, n);
}

void ah_log(AhInstance *in, AhStatus status, const char *fmt, ...)
{
    char msg[AH_LOG_MAX];
    va_list ap;
    if (in->log == NULL || (!in->logging_on && status == AH_OK)) return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    in->log(in->host, status, status >= AH_ERROR ? "logStatusError" : "logAll", msg);
}

AhStatus ah_refuse(AhInstance *in, const char *what, const char *why)
{
    ah_log(in, AH_ERROR, "%s: %s: %s", in->name, what, why);
    return AH_ERROR;
}

/* "<call>: called in the <phase> phase; allowed <allowed> ...": Error, or Discard for doStep. */
static AhStatus out_of_order(AhInstance *in, int c, const char *allowed)
{
    ah_log(in, AH_ERROR, "%s: %s: called in the %s phase; allowed %s (FMI %d.0 state machine); ignored, the "
           "instance is unchanged", in->name, call(in, c), PHASE[in->s.phase], allowed, v3(in) ? 3 : 2);
    return c == C_DO_STEP ? AH_DISCARD : AH_ERROR;
}

static void reset_values(AhState *s)
{
    memset(s, 0, sizeof *s);
    for (int i = 0; i < AH_NV; i++) s->v[i] = ah_variables[i].start;
}

AhInstance *ah_new(const char *name, AhLogger log, void *host, int logging_on, int fmi_version)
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
    for (int i = 0; i < 4; i++) in->vr_sun[i] = vr_of(ah_sun_input_names[i]);
    for (int i = 0; i < 7; i++) in->vr_out[i] = vr_of(ah_controller_output_names[i]);
    snprintf(in->name, sizeof in->name, "%s", name ? name : "");
    in->log = log;
    in->host = host;
    in->logging_on = logging_on;
    in->fmi_version = fmi_version;
    reset_values(&in->s);
    return in;
}

int ah_load_field(AhInstance *in, const char *location, int uri)
{
#ifdef AH_PLANT
    int vr = vr_of("gravity_model");
    if (vr < 0 || ah_variables[vr].start == 0.0) return 0;   /* built for degree 2 */
    char path[4096], msg[AH_MSG];
    if (ah_resource_folder(location, uri, path, sizeof path - sizeof AH_FIELD_FILE) != 0) {
        ah_log(in, AH_ERROR, "%s: instantiate: the resource location %s is no local folder: this FMU's truth field "
               "(resources/" AH_FIELD_FILE ") cannot be read", in->name, location ? location : "(NULL)");
        return -1;
    }
    strcat(path, AH_FIELD_FILE);
    AhField *f = calloc(1, sizeof *f);
    if (f == NULL || ah_field_read(path, f, &in->field_data, msg, sizeof msg) != 0) {
        ah_log(in, AH_ERROR, "%s: instantiate: this FMU's truth field: %s", in->name, f ? msg : "out of memory");
        free(f);
        return -1;
    }
    in->field = f;
#else
    (void)in; (void)location; (void)uri;
#endif
    return 0;
}

void ah_free(AhInstance *in)
{
    if (in == NULL) return;
    free(in->field);
    free(in->field_data);
    for (size_t i = 0; i < in->n_states; i++) free(in->states[i]);   /* the states the host did not free */
    free(in->states);
    free(in);
}

AhStatus ah_reset(AhInstance *in)
{
    reset_values(&in->s);
    in->warned = 0;
    in->reason[0] = in->fault[0] = 0;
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
    body.axis = ah_to_int(value_of(in, "axis"));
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
/* gravity_model > 0: the FMU's truth field and the reference z_e of the parameters Pi_e ... P_e (the
 * build's continued equilibrium; core.fmu_parameters.field_setup; the multipliers are not used). */
static int truth_reference(AhInstance *in, AhPlant *pl, char *msg, size_t len)
{
    static const char *const NAMES[4] = {"degree2", "harmonics", "ellipsoid", "polyhedron"};
    int code = ah_to_int(value_of(in, "gravity_model"));
    if (code == AH_GRAVITY_DEGREE2) return 0;
    int own = (int)ah_variables[vr_of("gravity_model")].start;
    if (own == 0) {
        snprintf(msg, len, "gravity_model: this FMU carries no truth field (built for degree2); 0 = degree2, got %d "
                 "(%s)", code, NAMES[code]);
        return -1;
    }
    if (code != own) {
        snprintf(msg, len, "gravity_model: this FMU carries the %s field: 0 (degree2) or %d, got %d (%s)", NAMES[own],
                 own, code, NAMES[code]);
        return -1;
    }
    if (in->field == NULL || in->field->kind != own) {   /* instantiation read it, or failed */
        snprintf(msg, len, "gravity_model: this FMU's resources/" AH_FIELD_FILE " does not hold its %s field",
                 NAMES[own]);
        return -1;
    }
    double z_e[18];
    for (int i = 0; i < 18; i++) z_e[i] = value_of(in, ah_reference_state_names[i]);
    double residual = ah_casimir_residual(z_e);
    if (!(residual <= AH_CASIMIR_TOLERANCE)) {
        snprintf(msg, len, "alpha_e, beta_e, gamma_e: z_e off the Casimir manifold (eq 5) by %.3g (> %g): they must "
                 "be orthonormal unit vectors", residual, AH_CASIMIR_TOLERANCE);
        return -1;
    }
    memcpy(pl->ref.z_e, z_e, sizeof z_e);
    pl->ref.R_e = sqrt(z_e[12] * z_e[12] + z_e[13] * z_e[13] + z_e[14] * z_e[14]);
    memset(pl->ref.mu, 0, sizeof pl->ref.mu);
    pl->field = in->field;
    return 0;
}

/* The forces beyond gravity of the parameters (the config's [sun], [srp], [tide], [shadow] names, their
 * ranges checked by ah_plant_rules): env by ah_environment_setup (traced from the core's Ephemeris set-up
 * and ForcedModel.environment_data), forced when a switch of core.params.FORCE_SWITCHES is on (Config.forces:
 * SRP or the tide; the shadow acts on SRP only), the Sun from the inputs when sun.source = 1. */
static void environment(const AhInstance *in, AhPlant *pl)
{
    double ep[AH_NEP];
    for (int i = 0; i < AH_NEP; i++) ep[i] = value_of(in, ah_environment_parameter_names[i]);
    ah_environment_setup(ep, value_of(in, "omega"), pl->env);
    pl->forced = 0;
    for (int i = 0; i < AH_N_FORCE_SWITCHES; i++) pl->forced |= value_of(in, ah_force_switch_names[i]) == 1.0;
    pl->sun_input = value_of(in, "sun.source") == 1.0;
}

/* With sun.source = 1, the Sun inputs (vr_sun: core.fmu_parameters.SUN_INPUT_NAMES) into the plant's held
 * Sun, as core.environment.plant.HeldSun.set: its checks and messages, the direction normalised by the
 * generated ah_unit_direction.  0, or -1 with msg (ah_fmu.h). */
int ah_hold_sun(AhInstance *in, char *msg, size_t len)
{
    AhPlant *pl = &in->s.pl;
    if (!pl->sun_input) return 0;
    double x[4];
    for (int i = 0; i < 4; i++) x[i] = in->s.v[in->vr_sun[i]];
    double n = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);   /* HeldSun.set's check, not the normalisation */
    if (!(isfinite(n) && n > 0.0)) {
        char r[3][64];
        for (int i = 0; i < 3; i++) ah_repr(x[i], r[i], sizeof r[i]);
        snprintf(msg, len, "sun_direction: must be a finite non-zero vector, got [%s, %s, %s]", r[0], r[1], r[2]);
        return -1;
    }
    if (!(isfinite(x[3]) && x[3] > 0.0)) {
        char r[64];
        ah_repr(x[3], r, sizeof r);
        snprintf(msg, len, "sun_distance: must be finite and > 0, got %s", r);
        return -1;
    }
    ah_unit_direction(x, pl->sun);
    pl->sun[3] = x[3];
    return 0;
}

static int build(AhInstance *in, char *msg, size_t len)
{
    AhPlant *pl = &in->s.pl;
    memset(pl, 0, sizeof *pl);
    if (check_rules(in, ah_plant_rules, AH_N_PLANT_RULES, msg, len) != 0) return -1;
    if (body_reference(in, &pl->ref, msg, len) != 0) return -1;
    if (truth_reference(in, pl, msg, len) != 0) return -1;
    environment(in, pl);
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
    for (int j = 0; j < AH_N_LOOP_GAINS; j++) c->g[AH_G_eta + j] = value_of(in, ah_gain_names[j]);   /* in order */
    c->g[AH_G_eta13_base] = value_of(in, "eta13_base");
    c->g[AH_G_eta13_growth] = value_of(in, "eta13_growth");
    c->g[AH_G_eta13_time] = value_of(in, "eta13_time");
    c->g[AH_G_epsilon] = value_of(in, "epsilon");
    double lt = value_of(in, "max_torque"), lf = value_of(in, "max_force");
    c->g[AH_G_max_torque] = lt > 0.0 ? lt : INFINITY;   /* 0 = unlimited */
    c->g[AH_G_max_force] = lf > 0.0 ? lf : INFINITY;
    c->law = ah_to_int(value_of(in, "law"));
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
int ah_ensure_built(AhInstance *in)
{
    AhState *s = &in->s;
    if (s->built) return s->failed ? -1 : 0;
    char msg[AH_MSG - 32];
    s->failed = build(in, msg, sizeof msg) != 0;
    if (s->failed) snprintf(s->failure, sizeof s->failure, "invalid parameter: %s", msg);
    else s->failure[0] = 0;
    s->built = 1;
    s->outputs_valid = 0;
    return s->failed ? -1 : 0;
}

/* ------------------------------------------------------------------ variables */
/* The variable of reference vr if it exists and has the type, else -1 (logged as the pythonfmu
 * FMUs log it: the read gives the type's zero, a write is ignored). */
static int check_vr(AhInstance *in, unsigned vr, int type, int set)
{
    const char *what = (set ? SET : GET)[v3(in)][type];
    if (vr >= AH_NV) {
        ah_log(in, AH_ERROR, "%s: %s: no variable with value reference %u; reads as %s, writes are ignored",
               in->name, what, vr, FALLBACK[type]);
        return -1;
    }
    if (ah_variables[vr].type != type) {
        ah_log(in, AH_ERROR, "%s: %s: variable %s (value reference %u) is %s, not %s; reads as %s, writes are "
               "ignored", in->name, what, ah_variables[vr].name, vr, TYPE[v3(in)][ah_variables[vr].type],
               TYPE[v3(in)][type], FALLBACK[type]);
        return -1;
    }
    return (int)vr;
}

AhStatus ah_no_strings(AhInstance *in, const unsigned *vr, size_t n, int set)
{
    for (size_t i = 0; i < n; i++) check_vr(in, vr[i], AH_TYPE_STRING, set);
    return n ? AH_ERROR : AH_OK;
}

AhStatus ah_set(AhInstance *in, unsigned vr, int type, double value)
{
    if (check_vr(in, vr, type, 1) < 0) return AH_ERROR;
    const AhVariable *var = &ah_variables[vr];
    AhState *s = &in->s;
    const char *what = SET[v3(in)][type];
    if (var->causality != AH_CAUSALITY_PARAMETER && var->causality != AH_CAUSALITY_INPUT) {
        ah_log(in, AH_ERROR, "%s: %s: variable %s cannot be set; ignored", in->name, what, var->name);
        return AH_ERROR;
    }
    if (var->causality == AH_CAUSALITY_PARAMETER && s->phase >= AH_STEPPING) {
        char got[64];
        repr_typed(value, type, got, sizeof got);
        ah_log(in, AH_ERROR, "%s: %s: parameter %s is fixed after initialisation; the new value %s is ignored",
               in->name, what, var->name, got);
        return AH_ERROR;
    }
    s->v[vr] = value;
    s->outputs_valid = 0;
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
    ah_plant_derived(&s->pl, s->pl.z, derived);
    for (int i = 0; i < 18; i++) s->v[in->vr_z[i]] = s->pl.z[i];
    for (int i = 0; i < 10; i++) s->v[in->vr_derived[i]] = derived[i];
    if (in->vr_der[0] >= 0) {   /* ModelExchange: the derivatives are variables too */
        double dz[18];
        char msg[AH_MSG];
        if (ah_hold_sun(in, msg, sizeof msg) == 0) ah_plant_rhs(&s->pl, s->time, s->pl.z, dz);
        else for (int i = 0; i < 18; i++) dz[i] = NAN;   /* no value without a valid Sun */
        for (int i = 0; i < 18; i++) s->v[in->vr_der[i]] = dz[i];
    }
}
#else
/* T, F and energy_error for the inputs at the current time; in->reason says why they have no
 * value (non-finite inputs, a control law without a finite value: then none of them has one).
 * An input off the Casimir manifold is no measurement: T = F = 0, energy_error 0. */
static void compute_outputs(AhInstance *in)
{
    AhState *s = &in->s;
    double z[18], u[6], e = 0.0;
    for (int i = 0; i < 18; i++) z[i] = s->v[in->vr_z[i]];
    int bad = first_nonfinite(in, in->vr_z, 18);
    in->reason[0] = 0;
    if (bad >= 0) {
        char got[64];
        ah_repr(z[bad], got, sizeof got);
        snprintf(in->reason, sizeof in->reason, "non-finite input %s = %s", ah_state_names[bad], got);
    } else {
        double residual = ah_casimir_residual(z);
        if (residual > AH_OFF_MANIFOLD) {
            if (!in->warned) {
                ah_log(in, AH_WARNING, "%s: the input state is off the Casimir manifold by %.3g (> %g) at "
                       "t = %.9g s: not a measurement; T = F = 0 until a valid state arrives", in->name, residual,
                       AH_OFF_MANIFOLD, s->time);
                in->warned = 1;
            }
            for (int i = 0; i < 6; i++) u[i] = 0.0;
        } else {
            if (s->phase != AH_STEPPING) s->ctl.have_x = 0;   /* law 3: before the first step x follows z */
            ah_controller_output(&s->ctl, s->time, z, u);
            if (ah_all_finite(u, 6)) e = ah_controller_energy_error(&s->ctl, z);
            else snprintf(in->reason, sizeof in->reason, "the control law has no finite value");
        }
    }
    if (in->reason[0]) for (int i = 0; i < 6; i++) u[i] = NAN;
    for (int i = 0; i < 6; i++) s->v[in->vr_out[i]] = u[i];
    s->v[in->vr_out[6]] = in->reason[0] ? NAN : e;
}
#endif

/* One variable's value (0 if it has none: invalid parameters); 0 or -1 (logged). */
static int get_one(AhInstance *in, unsigned vr, int type, double *value)
{
    AhState *s = &in->s;
    *value = 0.0;
    if (v3(in) && type == AH_TYPE_REAL && vr == AH_NV) { *value = s->time; return 0; }   /* FMI 3.0: time */
    if (check_vr(in, vr, type, 0) < 0) return -1;
    const AhVariable *var = &ah_variables[vr];
    if (var->causality == AH_CAUSALITY_OUTPUT || var->causality == AH_CAUSALITY_LOCAL) {
        if (ah_ensure_built(in) != 0) { *value = NAN; return 0; }
        if (!s->outputs_valid) {
            compute_outputs(in);
            s->outputs_valid = 1;
        }
    }
    *value = s->v[vr];
    return 0;
}

AhStatus ah_get_values(AhInstance *in, const unsigned *vr, size_t n, int type, double *value)
{
    AhStatus st = AH_OK;
    size_t n_bad = 0;
    for (size_t i = 0; i < n; i++) {
        if (get_one(in, vr[i], type, &value[i]) != 0) st = AH_ERROR;
        if (!isfinite(value[i])) n_bad++;
    }
    if (n_bad == 0) return st;
    /* A non-finite number never leaves the FMU: it reads as 0 with an Error line naming the
     * variables, and the next doStep is discarded (the pythonfmu FMUs' rule). */
    char names[AH_LOG_MAX] = "";
    size_t len = 0;
    for (size_t i = 0; i < n; i++) {
        if (isfinite(value[i])) continue;
        value[i] = 0.0;
        int k = snprintf(names + len, sizeof names - len, "%s%s", len ? ", " : "", ah_variables[vr[i]].name);
        if (k > 0) len = len + (size_t)k < sizeof names ? len + (size_t)k : sizeof names - 1;
    }
    const char *verb = n_bad == 1 ? "has" : "have";
    const char *why = in->s.failed ? in->s.failure : in->reason;
    ah_log(in, AH_ERROR, "%s: %s: %s %s no finite value%s%s%s; read as 0, the next doStep is discarded", in->name,
           GET[v3(in)][type], names, verb, why[0] ? " (" : "", why, why[0] ? ")" : "");
    snprintf(in->fault, sizeof in->fault, "%s %s no finite value at the last %s", names, verb, GET[v3(in)][type]);
    return AH_ERROR;
}

/* ------------------------------------------------------------------ life cycle */
static AhStatus bad_start(AhInstance *in, int c, double start_time)
{
    char got[64];
    ah_repr(start_time, got, sizeof got);
    ah_log(in, AH_ERROR, "%s: %s: startTime must be finite, got %s; ignored", in->name, call(in, c), got);
    return AH_ERROR;
}

AhStatus ah_setup_start(AhInstance *in, double start_time)
{
    if (in->s.phase != AH_INSTANTIATED)
        return out_of_order(in, C_SETUP, "only after instantiation, before enterInitializationMode");
    if (!isfinite(start_time)) return bad_start(in, C_SETUP, start_time);
    in->s.start_time = in->s.time = start_time;
    in->s.outputs_valid = 0;
    return AH_OK;
}

AhStatus ah_enter_initialisation(AhInstance *in, double start_time)
{
    AhState *s = &in->s;
    if (s->phase != AH_INSTANTIATED) return out_of_order(in, C_ENTER, "once, after instantiation");
    if (!isfinite(start_time)) return bad_start(in, C_ENTER, start_time);
    s->start_time = s->time = start_time;
    s->built = 0;
    s->phase = AH_INITIALISATION;
    return AH_OK;
}

/* Invalid parameters: logged, status Error, and the instance steps no further (every doStep is
 * discarded with the reason), as the pythonfmu FMUs do. */
AhStatus ah_exit_initialisation(AhInstance *in)
{
    AhState *s = &in->s;
    if (s->phase != AH_INITIALISATION) return out_of_order(in, C_EXIT, "once, after enterInitializationMode");
    s->built = 0;   /* the start time may have changed */
    int failed = ah_ensure_built(in) != 0;
    s->phase = AH_STEPPING;
    s->time = s->start_time;
    s->outputs_valid = 0;
    if (failed) {
        ah_log(in, AH_ERROR, "%s: %s: %s", in->name, call(in, C_EXIT), s->failure);
        return AH_ERROR;
    }
#ifdef AH_PLANT
    s->pl.t = s->start_time;
#else
    s->ctl.have_x = 0;   /* law 3: the observers start from the first measurement */
#endif
    return AH_OK;
}

static AhStatus discard(AhInstance *in, const char *fmt, ...)
{
    char msg[AH_LOG_MAX];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    ah_log(in, AH_ERROR, "%s: doStep: %s; step discarded", in->name, msg);
    return AH_DISCARD;
}

AhStatus ah_do_step(AhInstance *in, double t, double h)
{
    AhState *s = &in->s;
    if (s->phase != AH_STEPPING) return out_of_order(in, C_DO_STEP, "between exitInitializationMode and terminate");
    char rt[64], rh[64];
    ah_repr(t, rt, sizeof rt);
    ah_repr(h, rh, sizeof rh);
    if (!isfinite(t) || !isfinite(h))
        return discard(in, "currentCommunicationPoint and communicationStepSize must be finite, got (%s, %s)", rt, rh);
    if (!(h > 0.0 && t + h > t))
        return discard(in, "the step [%s, %s + %s] does not advance time (the step size must be > 0 and resolvable "
                       "at this time)", rt, rt, rh);
    if (s->failed) return discard(in, "cannot step, %s", s->failure);
    if (in->fault[0]) {
        char fault[AH_LOG_MAX];
        memcpy(fault, in->fault, sizeof fault);
        in->fault[0] = 0;
        return discard(in, "%s", fault);
    }
    char msg[AH_MSG];
#ifdef AH_PLANT
    if (first_nonfinite(in, in->vr_u, 6) >= 0) {
        char list[128] = "";
        for (int i = 0; i < 6; i++) {
            if (isfinite(s->v[in->vr_u[i]])) continue;
            if (list[0]) strcat(list, ", ");
            strcat(list, ah_input_names[i]);
        }
        return discard(in, "inputs: non-finite value in %s at t = %.9g s", list, t);
    }
    if (ah_hold_sun(in, msg, sizeof msg) != 0) return discard(in, "%s at t = %.9g s", msg, t);
    AhPlant saved = s->pl;   /* a discarded step leaves the component as it was (the integrator too) */
    if (ah_plant_step(&s->pl, t, h, msg, sizeof msg) != 0) {
        s->pl = saved;
        return discard(in, "integration failed on [%.9g, %.9g] s: %s", t, t + h, msg);
    }
    if (!isfinite(ah_plant_hamiltonian(&s->pl, s->pl.z))) {   /* the state overflowed its energy */
        s->pl = saved;
        return discard(in, "the state at t = %.9g s has a non-finite energy H", t + h);
    }
#else
    /* the outputs at this communication point must have had a value */
    if (!s->outputs_valid) {
        compute_outputs(in);
        s->outputs_valid = 1;
    }
    if (in->reason[0]) return discard(in, "%s at t = %.9g s", in->reason, t);
    double z[18];
    for (int i = 0; i < 18; i++) z[i] = s->v[in->vr_z[i]];
    if (ah_casimir_residual(z) <= AH_OFF_MANIFOLD) {   /* a measurement */
        if (s->ctl.law == AH_LAW_PAPER) {   /* never into a time where the scheduled law has no value */
            double u[6];
            ah_control_law(&s->ctl, t + h, z, s->ctl.x, u);
            if (!ah_all_finite(u, 6)) return discard(in, "the control law has no finite value at t = %.9g s", t + h);
        }
        if (ah_controller_step(&s->ctl, t, h, z, msg, sizeof msg) != 0) return discard(in, "%s", msg);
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
static AhStatus me_ready(AhInstance *in, const char *what, size_t n, const void *x)
{
    if (n && x == NULL) return ah_refuse(in, what, "the array is NULL");
    if (n != AH_N_STATES) {
        ah_log(in, AH_ERROR, "%s: %s: the model has %d continuous states, not %zu", in->name, what, AH_N_STATES, n);
        return AH_ERROR;
    }
    if (ah_ensure_built(in) != 0) {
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
    AhStatus st = me_ready(in, "setContinuousStates", n, x);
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
    AhStatus st = me_ready(in, "getContinuousStates", n, x);
#ifdef AH_PLANT
    if (st == AH_OK) memcpy(x, in->s.pl.z, 18 * sizeof(double));
#else
    (void)x;
#endif
    return st;
}

AhStatus ah_me_get_derivatives(AhInstance *in, double *dx, size_t n)
{
    AhStatus st = me_ready(in, "getDerivatives", n, dx);
    if (st != AH_OK) return st;
#ifdef AH_PLANT
    int bad = first_nonfinite(in, in->vr_u, 6);
    if (bad >= 0) {
        ah_log(in, AH_ERROR, "%s: getDerivatives: non-finite input %s", in->name, ah_input_names[bad]);
        return AH_ERROR;
    }
    char msg[AH_MSG];
    if (ah_hold_sun(in, msg, sizeof msg) != 0) {
        ah_log(in, AH_ERROR, "%s: getDerivatives: %s", in->name, msg);
        return AH_ERROR;
    }
    ah_plant_rhs(&in->s.pl, in->s.time, in->s.pl.z, dx);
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
    if (n != AH_N_STATES || (n && x == NULL)) return me_ready(in, "getNominalsOfContinuousStates", n, x);
    memcpy(x, ah_state_scale, n * sizeof(double));
    return AH_OK;
}
