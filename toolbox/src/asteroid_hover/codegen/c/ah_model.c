/* Numerics of the native FMUs (hand-written): root bracketing and Brent's method for the
 * radial balance, the least-squares multipliers, the plant's step (DOP853: ah_dop853.c),
 * the controller's law selection.  Every equation comes from ah_equations.c. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ah_model.h"

void ah_repr(double x, char *buf, size_t n)
{
    if (isnan(x)) { snprintf(buf, n, "nan"); return; }
    if (isinf(x)) { snprintf(buf, n, x > 0 ? "inf" : "-inf"); return; }
    for (int prec = 1; prec <= 17; prec++) {   /* shortest round-trip, as Python's repr */
        char tmp[64];
        snprintf(tmp, sizeof tmp, "%.*g", prec, x);
        if (strtod(tmp, NULL) == x) {
            char *e = strchr(tmp, 'e');
            int exp10 = e ? atoi(e + 1) : 0;
            if (e && exp10 >= -4 && exp10 < 16) {       /* Python writes these positionally */
                snprintf(tmp, sizeof tmp, "%.*f", prec - 1 - exp10 > 0 ? prec - 1 - exp10 : 0, x);
                e = NULL;
            }
            if (e) {   /* Python: 1e+300, 1.5e-05 (two exponent digits at least) */
                char mant[32];
                size_t len = (size_t)(e - tmp);
                memcpy(mant, tmp, len); mant[len] = 0;
                snprintf(buf, n, "%se%c%02d", mant, exp10 < 0 ? '-' : '+', abs(exp10));
            } else if (!strchr(tmp, '.')) {
                snprintf(buf, n, "%s.0", tmp);
            } else {
                snprintf(buf, n, "%s", tmp);
            }
            return;
        }
    }
}

/* ------------------------------------------------------------------ equilibrium */
/* scipy's brentq (scipy/optimize/Zeros/brentq.c), for f(r) = ah_radial_balance(k, n, r). */
static double brentq(const double *k, const double *nvec, double xa, double xb, double xtol, double rtol,
                     int iter)
{
    double xpre = xa, xcur = xb, xblk = 0.0, fpre, fcur, fblk = 0.0, spre = 0.0, scur = 0.0, sbis;
    double delta, stry, dpre, dblk;
    fpre = ah_radial_balance(k, nvec, xpre);
    fcur = ah_radial_balance(k, nvec, xcur);
    if (fpre == 0) return xpre;
    if (fcur == 0) return xcur;
    for (int i = 0; i < iter; i++) {
        if (fpre != 0 && fcur != 0 && (signbit(fpre) != signbit(fcur))) {
            xblk = xpre; fblk = fpre; spre = scur = xcur - xpre;
        }
        if (fabs(fblk) < fabs(fcur)) {
            xpre = xcur; xcur = xblk; xblk = xpre;
            fpre = fcur; fcur = fblk; fblk = fpre;
        }
        delta = (xtol + rtol * fabs(xcur)) / 2;
        sbis = (xblk - xcur) / 2;
        if (fcur == 0 || fabs(sbis) < delta) return xcur;
        if (fabs(spre) > delta && fabs(fcur) < fabs(fpre)) {
            if (xpre == xblk) {
                stry = -fcur * (xcur - xpre) / (fcur - fpre);   /* interpolate */
            } else {                                          /* extrapolate */
                dpre = (fpre - fcur) / (xpre - xcur);
                dblk = (fblk - fcur) / (xblk - xcur);
                stry = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre));
            }
            if (2 * fabs(stry) < fmin(fabs(spre), 3 * fabs(sbis) - delta)) {
                spre = scur; scur = stry;                     /* good short step */
            } else {
                spre = sbis; scur = sbis;                     /* bisect */
            }
        } else {
            spre = sbis; scur = sbis;
        }
        xpre = xcur; fpre = fcur;
        if (fabs(scur) > delta) xcur += scur;
        else xcur += (sbis > 0 ? delta : -delta);
        fcur = ah_radial_balance(k, nvec, xcur);
    }
    return xcur;
}

/* Solve the least-squares problem min |K mu - g| (18 x 6) by the normal equations. */
static int lstsq6(const double K[18 * 6], const double g[18], double mu[6])
{
    double A[6][7];
    for (int i = 0; i < 6; i++) {
        for (int j = 0; j < 6; j++) {
            double s = 0.0;
            for (int r = 0; r < 18; r++) s += K[r * 6 + i] * K[r * 6 + j];
            A[i][j] = s;
        }
        double s = 0.0;
        for (int r = 0; r < 18; r++) s += K[r * 6 + i] * g[r];
        A[i][6] = s;
    }
    for (int c = 0; c < 6; c++) {              /* Gauss-Jordan with partial pivoting */
        int piv = c;
        for (int r = c + 1; r < 6; r++) if (fabs(A[r][c]) > fabs(A[piv][c])) piv = r;
        if (!(fabs(A[piv][c]) > 0.0)) return -1;
        if (piv != c) for (int j = 0; j < 7; j++) { double t = A[c][j]; A[c][j] = A[piv][j]; A[piv][j] = t; }
        for (int r = 0; r < 6; r++) {
            if (r == c) continue;
            double f = A[r][c] / A[c][c];
            for (int j = c; j < 7; j++) A[r][j] -= f * A[c][j];
        }
    }
    for (int i = 0; i < 6; i++) mu[i] = A[i][6] / A[i][i];
    return 0;
}

static const char *AXIS_NAMES[AH_N_AXES] = {"u", "-u", "v", "-v"};

int ah_reference(const AhBody *body, AhReference *ref, char *msg, size_t n)
{
    const double *dir = &ah_axis_directions[3 * body->axis];
    ah_model_constants(body->p, ref->k);
    /* The roots of the radial balance on a geometric grid (core.equilibrium.radial_roots):
     * the outer (largest) one. */
    double r_sync = ah_synchronous_radius(ref->k);
    double lo = log10(AH_ROOT_GRID_LOW * r_sync), hi = log10(AH_ROOT_GRID_HIGH * r_sync);
    double step = (hi - lo) / (AH_ROOT_GRID_SAMPLES - 1);
    double r_prev = AH_ROOT_GRID_LOW * r_sync, f_prev = ah_radial_balance(ref->k, dir, r_prev);
    double outer = NAN;
    for (int i = 1; i < AH_ROOT_GRID_SAMPLES; i++) {
        double r = i == AH_ROOT_GRID_SAMPLES - 1 ? AH_ROOT_GRID_HIGH * r_sync : pow(10.0, lo + i * step);
        double f = ah_radial_balance(ref->k, dir, r);
        double sp = f_prev > 0 ? 1.0 : (f_prev < 0 ? -1.0 : 0.0), sc = f > 0 ? 1.0 : (f < 0 ? -1.0 : 0.0);
        if (sp * sc <= 0 && !isnan(f_prev) && !isnan(f)) {
            double root = f_prev == 0.0 ? r_prev
                : brentq(ref->k, dir, r_prev, r, AH_ROOT_XTOL * r_prev, 4 * DBL_EPSILON, AH_ROOT_MAXITER);
            if (isnan(outer) || root > outer) outer = root;
        }
        r_prev = r;
        f_prev = f;
    }
    if (isnan(outer)) {
        snprintf(msg, n, "equilibrium.axis: no relative equilibrium on the %s axis (the radial balance, "
                 "eq 16, has no root)", AXIS_NAMES[body->axis]);
        return -1;
    }
    ref->R_e = outer;
    ah_equilibrium_state(ref->k, dir, outer, ref->z_e);
    double K[18 * 6], grad[18];
    ah_casimir_gradients(ref->z_e, K);
    ah_hamiltonian_gradient(ref->k, ref->z_e, grad);
    if (lstsq6(K, grad, ref->mu) != 0) {
        snprintf(msg, n, "equilibrium: the multipliers of eq 17 are undetermined at z_e");
        return -1;
    }
    return 0;
}

/* ------------------------------------------------------------------ plant */
/* The input of eq 9 at (t, z): the control u, plus the environment's wrench when forced
 * (ForcedModel._eq9_sun: eq 9 of the gravity at u + (T, F) of the tide and SRP); sun receives the
 * Sun used (unset when not forced). */
static void plant_input(const AhPlant *pl, double t, const double z[18], double sun[4], double u[6])
{
    double w[6];
    if (!pl->forced) {
        memcpy(u, pl->u, 6 * sizeof(double));
        return;
    }
    if (pl->sun_input) memcpy(sun, pl->sun, 4 * sizeof(double));
    else ah_sun_direction(pl->env, t, sun);
    ah_environment_wrench(pl->ref.k, pl->env, sun, z, w);
    for (int i = 0; i < 6; i++) u[i] = pl->u[i] + w[i];
}

void ah_plant_rhs(const AhPlant *pl, double t, const double z[18], double dz[18])
{
    double u[6], sun[4];
    plant_input(pl, t, z, sun, u);
    if (pl->field) ah_in_field_rhs(pl->field, pl->ref.k, z, u, dz);
    else ah_rhs(pl->ref.k, z, u, dz);
}

/* jac (18 x n) += d(eq 9)/du (18 x 6) dw (6 x n): the chain rule through the input u of eq 9, which u enters
 * alone, linearly (its Jacobian is the same in every field and at every u). */
static void add_through_input(const AhPlant *pl, const double z[18], const double *dw, int n, double *jac)
{
    double b[18 * 6];
    ah_rhs_input_jacobian(pl->ref.k, z, pl->u, b);
    for (int i = 0; i < 18; i++) {
        for (int j = 0; j < n; j++) {
            double acc = 0.0;
            for (int l = 0; l < 6; l++) acc += b[i * 6 + l] * dw[l * n + j];
            jac[i * n + j] += acc;
        }
    }
}

void ah_plant_rhs_jacobian(const AhPlant *pl, double t, const double z[18], double jac[18 * 18])
{
    double u[6], sun[4];
    plant_input(pl, t, z, sun, u);
    if (pl->field) ah_in_field_rhs_jacobian(pl->field, pl->ref.k, z, u, jac);
    else ah_rhs_jacobian(pl->ref.k, z, u, jac);
    if (!pl->forced) return;
    /* the chain rule through the wrench: + d(eq 9)/du d(T, F)/dz */
    double dw[6 * 18];
    ah_environment_jacobian(pl->ref.k, pl->env, sun, z, dw);
    add_through_input(pl, z, dw, 18, jac);
}

void ah_plant_sun_jacobian(const AhPlant *pl, const double z[18], const double sun_in[4], double jac[18 * 4])
{
    /* the chain rule through the wrench: d(eq 9)/du d(T, F)/d sun_in */
    double dw[6 * 4];
    ah_environment_sun_jacobian(pl->ref.k, pl->env, sun_in, z, dw);
    memset(jac, 0, 18 * 4 * sizeof(double));
    add_through_input(pl, z, dw, 4, jac);
}

double ah_plant_hamiltonian(const AhPlant *pl, const double z[18])
{
    return pl->field ? ah_in_field_hamiltonian(pl->field, pl->ref.k, z) : ah_hamiltonian(pl->ref.k, z);
}

void ah_plant_derived(const AhPlant *pl, const double z[18], double out[10])
{
    if (pl->field) ah_in_field_plant_outputs(pl->field, pl->ref.k, pl->ref.z_e, z, out);
    else ah_plant_outputs(pl->ref.k, pl->ref.z_e, z, out);
}

void ah_plant_derived_jacobian(const AhPlant *pl, const double z[18], double jac[10 * 18])
{
    if (pl->field) ah_in_field_plant_outputs_jacobian(pl->field, pl->ref.k, pl->ref.z_e, z, jac);
    else ah_plant_outputs_jacobian(pl->ref.k, pl->ref.z_e, z, jac);
}

static void plant_fun(void *ctx, double t, const double *y, double *dy)
{
    ah_plant_rhs((const AhPlant *)ctx, t, y, dy);   /* autonomous unless forced (the Sun moves) */
}

/* The most steps one communication step of h may take (core.components.step_budget):
 * 10,000 + 100 h, never more than AH_MAX_INTERNAL_STEPS. */
static double step_budget(double h)
{
    return floor(fmin(10000.0 + 100.0 * h, AH_MAX_INTERNAL_STEPS));
}

int ah_plant_step(AhPlant *pl, double t0, double hstep, char *msg, size_t n)
{
    AhOde ode = {18, plant_fun, NULL, pl};
    double t = t0, y[18];
    double max_steps = step_budget(hstep);
    memcpy(y, pl->z, sizeof y);
    int status = ah_dop853_integrate(&pl->ode, &ode, &t, y, t0 + hstep, max_steps, &pl->count, msg, n);
    if (status != AH_ODE_OK) return status;
    memcpy(pl->z, y, sizeof y);
    pl->t = t0 + hstep;
    return 0;
}

/* ------------------------------------------------------------------ controller */
/* Law 3: the internal states from the measurement z unless they have started; have_x only
 * once they are finite (an FMU state's invariant). */
static void start_states(AhController *c, const double z[18])
{
    if (c->law == AH_LAW_ROBUST && !c->have_x) {
        ah_robust_initial_state(c->ref.k, c->g, z, c->x);
        c->have_x = ah_all_finite(c->x, AH_N_ROBUST_STATES);
    }
}

void ah_control_law(const AhController *c, double t, const double z[18], const double *x, double u[6])
{
    const AhField *f = c->field;   /* the laws 'none' and 'damping' do not see their model's potential */
    switch (c->law) {
    case AH_LAW_PAPER:
        if (f) ah_in_field_control_paper(f, c->ref.k, c->g, t, z, u);
        else ah_control_paper(c->ref.k, c->g, t, z, u);
        break;
    case AH_LAW_DAMPING: ah_control_damping(c->ref.k, c->g, t, z, u); break;
    case AH_LAW_ROBUST:
        if (f) ah_in_field_control_robust(f, c->ref.k, c->g, t, z, x, u);
        else ah_control_robust(c->ref.k, c->g, t, z, x, u);
        break;
    default: ah_control_none(c->ref.k, c->g, t, z, u); break;
    }
}

/* The robust law's internal-state rates in the controller's model's field. */
static void robust_rates(const AhController *c, double t, const double z[18], const double x[AH_N_ROBUST_STATES],
                         double out[AH_N_ROBUST_STATES])
{
    if (c->field) ah_in_field_robust_state_rates(c->field, c->ref.k, c->g, t, z, x, out);
    else ah_robust_state_rates(c->ref.k, c->g, t, z, x, out);
}

void ah_controller_output(AhController *c, double t, const double z[18], double u[6])
{
    start_states(c, z);
    ah_control_law(c, t, z, c->x, u);
}

int ah_controller_step(AhController *c, double t, double h, const double z[18], char *msg, size_t n)
{
    enum { N = AH_N_ROBUST_STATES };
    if (c->law != AH_LAW_ROBUST) return 0;
    start_states(c, z);
    const double *g = c->g;
    double rate = fmax(fmax(g[AH_G_observer_l1], sqrt(g[AH_G_observer_l2])),
                       fmax(g[AH_G_dob_torque], g[AH_G_dob_force]));
    /* RK4 sub-steps of at most AH_OBSERVER_STEP / rate, within the plant's step budget
     * (core.components.ControllerComponent.do_step) */
    double need = h * rate / AH_OBSERVER_STEP, budget = step_budget(h);
    if (!(need <= budget)) {
        snprintf(msg, n, "the observers need %.3g RK4 sub-steps over [%.9g, %.9g] s, more than the step budget of "
                 "%.0f (10,000 + 100 h, at most %d)", ceil(need), t, t + h, budget, AH_MAX_INTERNAL_STEPS);
        return -1;
    }
    double steps = fmax(1.0, ceil(need));
    long m = (long)steps;
    double dt = h / steps, x[N], k1[N], k2[N], k3[N], k4[N], y[N];
    memcpy(x, c->x, sizeof x);
    for (long j = 0; j < m; j++) {
        double s = t + (double)j * dt;
        robust_rates(c, s, z, x, k1);
        for (int i = 0; i < N; i++) y[i] = x[i] + 0.5 * dt * k1[i];
        robust_rates(c, s + 0.5 * dt, z, y, k2);
        for (int i = 0; i < N; i++) y[i] = x[i] + 0.5 * dt * k2[i];
        robust_rates(c, s + 0.5 * dt, z, y, k3);
        for (int i = 0; i < N; i++) y[i] = x[i] + dt * k3[i];
        robust_rates(c, s + dt, z, y, k4);
        for (int i = 0; i < N; i++) x[i] = x[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    for (int i = 0; i < N; i++) {
        if (!isfinite(x[i])) {
            snprintf(msg, n, "internal states became non-finite over [%.9g, %.9g] s", t, t + h);
            return -1;
        }
    }
    memcpy(c->x, x, sizeof x);
    return 0;
}

double ah_controller_energy_error(const AhController *c, const double z[18])
{
    return c->field ? ah_in_field_energy_error(c->field, c->ref.k, c->g, z) : ah_energy_error(c->ref.k, c->g, z);
}

void ah_controller_finish(AhController *c)
{
    memcpy(&c->g[AH_G_z_e], c->ref.z_e, sizeof c->ref.z_e);
    c->g[AH_G_R_e] = c->ref.R_e;
    memcpy(&c->g[AH_G_mu], c->ref.mu, sizeof c->ref.mu);
    c->g[AH_G_F_e] = 0.0;
    c->g[AH_G_F_e] = ah_energy_error(c->ref.k, c->g, c->ref.z_e);
    double zero[6] = {0.0}, rates[18];
    ah_rhs(c->ref.k, c->ref.z_e, zero, rates);   /* ~0: z_e is an equilibrium to round-off */
    memcpy(&c->g[AH_G_rest_rates], rates, 3 * sizeof(double));
    memcpy(&c->g[AH_G_rest_rates + 3], rates + 15, 3 * sizeof(double));
    c->have_x = 0;
}
