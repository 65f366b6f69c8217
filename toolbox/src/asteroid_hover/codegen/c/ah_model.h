/* The native plant and controller: everything but the FMI glue (hand-written; no equations:
 * those are in the generated ah_equations.c).  No global mutable state: all of an instance
 * is in its struct, which is plain data (an FMU state is a copy of it). */
#ifndef AH_MODEL_H
#define AH_MODEL_H

#include <stddef.h>
#include "ah_dop853.h"
#include "ah_equations.h"
#include "ah_field.h"
#include "ah_forces.h"

#define AH_MSG 512

/* The asteroid, spacecraft and equilibrium-axis parameters of both FMUs. */
typedef struct {
    double p[AH_NP];    /* mu, c20, c22, radius, omega, mass, Ixx, Iyy, Izz (AH_P_*) */
    int axis;           /* 0 = +u, 1 = -u, 2 = +v, 3 = -v */
} AhBody;

/* The body worked out: model constants and the relative equilibrium (eqs 12-17). */
typedef struct {
    double k[AH_NK];
    double R_e;
    double z_e[18];
    double mu[6];       /* multipliers (eq 17) */
} AhReference;

/* The plant: eq 9 with the inputs u held, integrated by DOP853 (ah_dop853.h; atol: 18 used), in
 * the field of eq 7 (field NULL) or in a truth field (ah_field.h; its data the caller's), with the
 * forces beyond gravity when forced (core.environment.plant.ForcedModel: the wrench
 * ah_environment_wrench of the Sun's tide and SRP added to u; the Sun the ephemeris's at t,
 * ah_sun_direction, or the held sun). */
typedef struct {
    AhReference ref;
    AhDop853 ode;
    AhOdeCounters count;
    double t, z[18], u[6];
    const AhField *field;
    int forced;                 /* 0: gravity alone (eq 9 as it was); 1: with the environment env */
    int sun_input;              /* forced: 0 the Sun of the ephemeris in env at t, 1 the held sun */
    double env[AH_NENV];        /* the environment data (ah_forces.h: ah_environment_setup) */
    double sun[4];              /* the held Sun (s_A unit vector in the asteroid frame, d [m]) */
} AhPlant;

typedef struct {
    AhReference ref;
    double g[AH_NG];
    int law;
    double x[AH_N_ROBUST_STATES];   /* the robust law's internal states (law 3) */
    int have_x;                     /* 0: x starts from the next measurement */
    const AhField *field;           /* its model's truth field (ah_field.h), NULL: eq 7's */
} AhController;

/* Python-like repr of a double ("1.0", "-0.5", "1e+300", "nan", "inf"). */
void ah_repr(double x, char *buf, size_t n);

/* The reference (constants, R_e, z_e, multipliers) of a body; 0, or -1 with msg set. */
int ah_reference(const AhBody *body, AhReference *ref, char *msg, size_t n);

/* Integrate the plant from t0 over h with the inputs held; AH_ODE_OK (0), or why it stopped
 * (AH_ODE_COLLAPSE, AH_ODE_BUDGET, AH_ODE_NONFINITE: ah_ode.h) with msg (state kept). */
int ah_plant_step(AhPlant *pl, double t0, double h, char *msg, size_t n);
/* Eq 9 at time t (the forced plant's Sun moves) in the plant's field, with its forces. */
void ah_plant_rhs(const AhPlant *pl, double t, const double z[18], double dz[18]);
/* In the plant's field (eq 7's or its truth field) with its forces: d(eq 9)/dz (18 x 18) at t; H(z)
 * (eq 6's: the tide's potential is not in it), the derived outputs (ah_plant_outputs) about ref.z_e
 * and their Jacobian d/dz (10 x 18). */
void ah_plant_rhs_jacobian(const AhPlant *pl, double t, const double z[18], double jac[18 * 18]);
/* d(eq 9)/d(the Sun inputs as they come: sun_direction[1..3], sun_distance) (18 x 4) of a forced plant with
 * sun.source = 1 at the raw inputs sun_in (ah_environment_sun_jacobian: s_A normalised as HeldSun.set). */
void ah_plant_sun_jacobian(const AhPlant *pl, const double z[18], const double sun_in[4], double jac[18 * 4]);
double ah_plant_hamiltonian(const AhPlant *pl, const double z[18]);
void ah_plant_derived(const AhPlant *pl, const double z[18], double out[10]);
void ah_plant_derived_jacobian(const AhPlant *pl, const double z[18], double jac[10 * 18]);

/* u = [T, F] of the controller's law at t for the state z and the internal states x (law 3;
 * the static laws ignore x): the generated ah_control_* of c->law. */
void ah_control_law(const AhController *c, double t, const double z[18], const double *x, double u[6]);
/* The controller outputs u = [T, F] at t for the state z; a law with internal states (law 3)
 * starts them from z if they have not started yet. */
void ah_controller_output(AhController *c, double t, const double z[18], double u[6]);
/* Integrate the internal states (law 3; the others have none) over [t, t + h] with z held:
 * RK4 as core.components.ControllerComponent.do_step; 0, or -1 with msg (states kept). */
int ah_controller_step(AhController *c, double t, double h, const double z[18], char *msg, size_t n);
double ah_controller_energy_error(const AhController *c, const double z[18]);
/* Fill c->g from the reference and the law parameters (g[AH_G_F_e] computed here). */
void ah_controller_finish(AhController *c);

#endif
