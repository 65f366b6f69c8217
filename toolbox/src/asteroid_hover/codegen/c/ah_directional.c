/* The native FMUs' directional and adjoint derivatives (see ah_directional.h): the Jacobian of
 * the requested unknowns by the requested knowns, assembled from the generated pieces
 * (ah_equations.c; codegen/jacobians.py, codegen/fmu_structure.py) by the chain rule, then
 * multiplied by the seed.  No equation here.
 *
 *   plant:      d z/d z = I (a state output is the state), d z/d u = 0;
 *               d derived/d z = ah_plant_outputs_jacobian, d derived/d u = 0;
 *               d der(z)/d z = ah_rhs_jacobian, d der(z)/d u = ah_rhs_input_jacobian;
 *               with the forces on (ah_model.c), d der(z)/d z = that of eq 9 at u + (T, F) plus
 *               ah_rhs_input_jacobian x ah_environment_jacobian (the wrench's d/dz);
 *               d (outputs)/d (the Sun's inputs) = 0; d der(z)/d (the Sun's inputs) = 0 unless a force is on
 *               with sun.source = 1: then ah_plant_sun_jacobian (ah_rhs_input_jacobian x
 *               ah_environment_sun_jacobian, through the normalisation of the held Sun).
 *   controller: d u/d z = (d sat/d u)(d law/d s + d law/d x d x0/d z), s = z the measurement;
 *               the d x0/d z term only for the robust law before its first step (its internal
 *               states x then start from the measurement, ah_robust_initial_state); 0 off the
 *               Casimir manifold (where T = F = 0); d energy_error/d z = ah_energy_error_gradient. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ah_directional.h"

enum { NZ = 18, NU = 6, NX = AH_N_ROBUST_STATES };

#ifdef AH_PLANT
/* the knowns: the states, then the inputs T, F, then the Sun's (ah_sun_input_names) */
enum { NSUN = 4, NCOL = NZ + NU + NSUN };
#else
enum { NCOL = NZ };        /* the knowns: the measured state */
#endif

static int position(const int *vrs, int n, unsigned vr)
{
    for (int i = 0; i < n; i++) if (vrs[i] >= 0 && (unsigned)vrs[i] == vr) return i;
    return -1;
}

static const char *name_of(unsigned vr)
{
    return vr < AH_NV ? ah_variables[vr].name : (vr == AH_NV ? "time" : "an unknown value reference");
}

/* The column of a known in the rows below, or -1. */
static int column(const AhInstance *in, unsigned vr)
{
    int i = position(in->vr_z, NZ, vr);
#ifdef AH_PLANT
    if (i < 0 && (i = position(in->vr_u, NU, vr)) >= 0) i += NZ;
    if (i < 0 && (i = position(in->vr_sun, NSUN, vr)) >= 0) i += NZ + NU;
#endif
    return i;
}

/* The partial derivatives of every unknown at the current values, by row. */
typedef struct {
#ifdef AH_PLANT
    double a[NZ * NZ], b[NZ * NU], d[10 * NZ], s[NZ * NSUN];   /* s: d der(z)/d (the Sun inputs) */
#else
    double du[NU * NZ], de[NZ];
    int off_manifold;
#endif
} Partials;

#ifndef AH_PLANT
/* c (r x m) = a (r x q) b (q x m), row-major (the controller's chain rule). */
static void matmul(const double *a, const double *b, int r, int q, int m, double *c)
{
    for (int i = 0; i < r; i++) {
        for (int j = 0; j < m; j++) {
            double acc = 0.0;
            for (int l = 0; l < q; l++) acc += a[i * q + l] * b[l * m + j];
            c[i * m + j] = acc;
        }
    }
}
#endif

#ifdef AH_PLANT
static AhStatus partials(AhInstance *in, Partials *p)
{
    const AhPlant *pl = &in->s.pl;
    for (int i = 0; i < NU; i++) {
        if (!isfinite(pl->u[i])) {
            ah_log(in, AH_ERROR, "%s: directional derivative: non-finite input %s", in->name, ah_input_names[i]);
            return AH_ERROR;
        }
    }
    char msg[AH_MSG];
    if (ah_hold_sun(in, msg, sizeof msg) != 0) {
        ah_log(in, AH_ERROR, "%s: directional derivative: %s", in->name, msg);
        return AH_ERROR;
    }
    memset(p->s, 0, sizeof p->s);
    if (pl->forced && pl->sun_input) {   /* der(z) reads the Sun inputs (held: valid, ah_hold_sun) */
        double sun_in[NSUN];
        for (int k = 0; k < NSUN; k++) sun_in[k] = in->s.v[in->vr_sun[k]];
        ah_plant_sun_jacobian(pl, pl->z, sun_in, p->s);
    }
    ah_plant_rhs_jacobian(pl, in->s.time, pl->z, p->a);
    ah_rhs_input_jacobian(pl->ref.k, pl->z, pl->u, p->b);   /* u enters eq 9 alone: the same in every field */
    ah_plant_derived_jacobian(pl, pl->z, p->d);
    return AH_OK;
}

/* row[NCOL] = d unknown/d (z, u, the Sun inputs); -1 if vr is not an unknown. */
static int row_of(const AhInstance *in, const Partials *p, unsigned vr, double *row)
{
    int i;
    memset(row, 0, NCOL * sizeof(double));
    if ((i = position(in->vr_z, NZ, vr)) >= 0) {
        row[i] = 1.0;
    } else if ((i = position(in->vr_derived, 10, vr)) >= 0) {
        memcpy(row, p->d + i * NZ, NZ * sizeof(double));
    } else if ((i = position(in->vr_der, NZ, vr)) >= 0) {
        memcpy(row, p->a + i * NZ, NZ * sizeof(double));
        memcpy(row + NZ, p->b + i * NU, NU * sizeof(double));
        memcpy(row + NZ + NU, p->s + i * NSUN, NSUN * sizeof(double));
    } else {
        return -1;
    }
    return 0;
}
#else
static AhStatus partials(AhInstance *in, Partials *p)
{
    const AhController *c = &in->s.ctl;
    double z[NZ];
    for (int i = 0; i < NZ; i++) {
        z[i] = in->s.v[in->vr_z[i]];
        if (!isfinite(z[i])) {
            ah_log(in, AH_ERROR, "%s: directional derivative: non-finite input %s", in->name, ah_state_names[i]);
            return AH_ERROR;
        }
    }
    p->off_manifold = ah_casimir_residual(z) > AH_OFF_MANIFOLD;
    if (p->off_manifold) {   /* T = F = 0 there (ah_fmu.c), energy_error undefined */
        memset(p->du, 0, sizeof p->du);
        return AH_OK;
    }
    double law[NU + NU * NZ + NU * NX], sat[NU + NU * NU], ds[NU * NZ], x[NX];
    /* law 3's internal states: x0(z) before the first step and before the first output after
     * it (ah_fmu.c starts them so), then held */
    int follows = in->s.phase != AH_STEPPING;
    if (c->law == AH_LAW_ROBUST && (follows || !c->have_x)) ah_robust_initial_state(c->ref.k, c->g, z, x);
    else memcpy(x, c->x, sizeof x);
    switch (c->law) {
    case AH_LAW_PAPER: ah_control_paper_jacobian(c->ref.k, c->g, in->s.time, z, law); break;
    case AH_LAW_DAMPING: ah_control_damping_jacobian(c->ref.k, c->g, in->s.time, z, law); break;
    case AH_LAW_ROBUST: ah_control_robust_jacobian(c->ref.k, c->g, in->s.time, z, x, law); break;
    default: ah_control_none_jacobian(c->ref.k, c->g, in->s.time, z, law); break;
    }
    memcpy(ds, law + NU, sizeof ds);
    if (c->law == AH_LAW_ROBUST && follows) {   /* x = x0(z) moves with z until the first step */
        double x0[NX * NZ], dx[NU * NZ];
        ah_robust_initial_state_jacobian(c->ref.k, c->g, z, x0);
        matmul(law + NU + NU * NZ, x0, NU, NX, NZ, dx);
        for (int i = 0; i < NU * NZ; i++) ds[i] += dx[i];
    }
    ah_saturation_jacobian(c->g, law, sat);
    matmul(sat + NU, ds, NU, NU, NZ, p->du);
    ah_energy_error_gradient(c->ref.k, c->g, z, p->de);
    return AH_OK;
}

static int row_of(const AhInstance *in, const Partials *p, unsigned vr, double *row)
{
    int i = position(in->vr_out, 7, vr);
    if (i < 0) return -1;
    if (i < NU) memcpy(row, p->du + i * NZ, NZ * sizeof(double));
    else if (p->off_manifold) for (int j = 0; j < NZ; j++) row[j] = NAN;
    else memcpy(row, p->de, NZ * sizeof(double));
    return 0;
}
#endif

/* jac (nu x nk, row-major) = d unknowns/d knowns; AH_ERROR with a logged message otherwise. */
static AhStatus jacobian(AhInstance *in, const unsigned *unknowns, size_t nu, const unsigned *knowns, size_t nk,
                         double *jac)
{
    int *cols = malloc((nk ? nk : 1) * sizeof(int));
    if (cols == NULL) return AH_ERROR;
    AhStatus st = AH_OK;
    for (size_t j = 0; j < nk && st == AH_OK; j++) {
        if ((cols[j] = column(in, knowns[j])) < 0) {
            ah_log(in, AH_ERROR, "%s: directional derivative: %s is not a known (the derivatives are with respect "
                   "to the inputs%s only)", in->name, name_of(knowns[j]), AH_N_STATES ? " and the continuous states" : "");
            st = AH_ERROR;
        }
    }
    if (st == AH_OK && nu > 0 && ah_ensure_built(in) != 0) {
        ah_log(in, AH_ERROR, "%s: directional derivative: %s", in->name, in->s.failure);
        st = AH_ERROR;
    }
    Partials p;
    if (st == AH_OK && nu > 0) st = partials(in, &p);
    for (size_t i = 0; i < nu && st == AH_OK; i++) {
        double row[NCOL];
        if (row_of(in, &p, unknowns[i], row) != 0) {
            ah_log(in, AH_ERROR, "%s: directional derivative: %s is not an unknown (an output%s)", in->name,
                   name_of(unknowns[i]), AH_N_STATES ? " or a state derivative" : "");
            st = AH_ERROR;
            break;
        }
        for (size_t j = 0; j < nk; j++) {
            jac[i * nk + j] = row[cols[j]];
            if (!isfinite(jac[i * nk + j])) {
                ah_log(in, AH_ERROR, "%s: the derivative of %s with respect to %s is not finite here", in->name,
                       name_of(unknowns[i]), name_of(knowns[j]));
                st = AH_ERROR;
                break;
            }
        }
    }
    free(cols);
    return st;
}

static AhStatus contract(AhInstance *in, const unsigned *unknowns, size_t nu, const unsigned *knowns, size_t nk,
                         const double *seed, double *sens, int adjoint)
{
    if ((nu && unknowns == NULL) || (nk && knowns == NULL) || (seed == NULL && (adjoint ? nu : nk))
        || (sens == NULL && (adjoint ? nk : nu))) {
        ah_log(in, AH_ERROR, "%s: directional derivative: NULL array", in->name);
        return AH_ERROR;
    }
    double *jac = malloc((nu * nk != 0 ? nu * nk : 1) * sizeof(double));
    if (jac == NULL) return AH_ERROR;
    AhStatus st = jacobian(in, unknowns, nu, knowns, nk, jac);
    if (st == AH_OK) {
        size_t n_out = adjoint ? nk : nu;
        for (size_t o = 0; o < n_out; o++) {
            double acc = 0.0;
            if (adjoint) for (size_t i = 0; i < nu; i++) acc += seed[i] * jac[i * nk + o];
            else for (size_t j = 0; j < nk; j++) acc += jac[o * nk + j] * seed[j];
            sens[o] = acc;
            if (!isfinite(acc)) {   /* a non-finite seed, or an overflow */
                ah_log(in, AH_ERROR, "%s: directional derivative: non-finite result (seed or overflow)", in->name);
                st = AH_ERROR;
            }
        }
    }
    free(jac);
    return st;
}

AhStatus ah_directional_derivative(AhInstance *in, const unsigned *unknowns, size_t nu, const unsigned *knowns,
                                   size_t nk, const double *seed, double *sens)
{
    return contract(in, unknowns, nu, knowns, nk, seed, sens, 0);
}

AhStatus ah_adjoint_derivative(AhInstance *in, const unsigned *unknowns, size_t nu, const unsigned *knowns,
                               size_t nk, const double *seed, double *sens)
{
    return contract(in, unknowns, nu, knowns, nk, seed, sens, 1);
}
