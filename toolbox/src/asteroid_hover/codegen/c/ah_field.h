/* The truth gravity fields in C (hand-written glue over data; see codegen/fields.py): a field's U and
 * its derivatives at a point, for the generated model functions that take them (ah_field_equations.h).
 *
 *   harmonics   the generated recursion (ah_solid_harmonics_<n>) and its contraction with the
 *               field's derivative rows (core.gravity.harmonics.Harmonics: data worked out in Python);
 *   ellipsoid   the generated closed form (ah_ellipsoid_field) with Carlson's integrals (ah_carlson.c);
 *   polyhedron  the loop over faces and edges (ah_polyhedron.c: the one hand-written equation kernel,
 *               the twin of core.gravity.polyhedron.Polyhedron._at);
 *
 * and the fourth derivatives, exact for the harmonics and the point mass, by the five-point
 * difference of the third ones for the others (core.gravity.field.GravityField.fourth). */
#ifndef AH_FIELD_H
#define AH_FIELD_H

#include "ah_equations.h"
#include "ah_field_equations.h"

/* A field: its kind (AH_GRAVITY_HARMONICS, _ELLIPSOID, _POLYHEDRON), its G M and its data.  The
 * arrays are the caller's (numpy arrays held by the Python engine, or what a native FMU read from
 * its resources/), never written here: one field may serve many cases on many threads. */
typedef struct {
    int kind;
    int point_mass_inertia;         /* the inertia term sees U_0 = mu / r only (the paper's truncation) */
    double mu;                      /* G M [m^3/s^2] */
    double semi_axes[3];            /* ellipsoid [m] */
    int degree;                     /* harmonics: N */
    double radius;                  /* harmonics: the reference radius [m] */
    const double *rows3;            /* harmonics: 20 x 2 (N + 4)(N + 5) / 2, U to grad^3 U on [V, W] to N + 3 */
    const double *rows4;            /* harmonics: 15 x 2 (N + 5)(N + 6) / 2, grad^4 U on [V, W] to N + 4 */
    int nv, nf, ne;                 /* polyhedron: vertices, faces, edges */
    double volume;                  /* polyhedron [m^3]: G rho = mu / volume */
    const double *vertices;         /* nv x 3 */
    const int *faces;               /* nf x 3 */
    const int *edge_ends;           /* ne x 2 */
    const double *edge_length;      /* ne */
    const double *edge_rows;        /* ne x 13 */
    const double *face_rows;        /* nf x 13 */
    const double *edge_dyads;       /* ne x 9 */
    const double *face_dyad_difference;   /* ne x 9 */
} AhField;

/* U and its derivatives at r (asteroid frame) to order 3 or 4: out[0 .. 19] or out[0 .. 34] (the
 * components of core.gravity.field.COMPONENTS); 0, or -1 (an unknown kind, no memory: out NaN). */
int ah_field_derivatives(const AhField *f, const double r[3], int order, double out[AH_FIELD_NC]);
/* The data of one field point: the field's derivatives, then its inertia field's (the field's own,
 * or the point mass mu / r); 0 or -1. */
int ah_field_point(const AhField *f, const double r[3], int order, double out[AH_POINT_SIZE]);
/* The data fd (n x AH_POINT_SIZE) of a generated function's n field points at their coordinates r
 * (n x 3): point p in the field of points[p].model (0: plant, 1: ctrl); 0 or -1. */
int ah_field_points(const AhField *plant, const AhField *ctrl, int n, const AhFieldPoint *points, const double *r,
                    double *fd);

/* The generated model functions of ah_field_equations.h with their field points evaluated in f (the
 * plant's field for eq 9, H and the outputs; the controller's model's for the laws): the same
 * arguments, then out.  0, or -1 (the field failed: the values are NaN). */
int ah_in_field_rhs(const AhField *f, const double k[AH_NK], const double z[18], const double u[6],
                    double out[18]);
int ah_in_field_rhs_jacobian(const AhField *f, const double k[AH_NK], const double z[18], const double u[6],
                             double out[18 * 18]);
int ah_in_field_plant_outputs(const AhField *f, const double k[AH_NK], const double z_e[18],
                              const double z[18], double out[10]);
int ah_in_field_plant_outputs_jacobian(const AhField *f, const double k[AH_NK], const double z_e[18],
                                       const double z[18], double out[10 * 18]);
double ah_in_field_hamiltonian(const AhField *f, const double k[AH_NK], const double z[18]);
int ah_in_field_control_paper(const AhField *f, const double k[AH_NK], const double g[AH_NG], double t,
                              const double z[18], double out[6]);
int ah_in_field_control_robust(const AhField *f, const double k[AH_NK], const double g[AH_NG],
                               double t, const double z[18], const double x[AH_N_ROBUST_STATES], double out[6]);
int ah_in_field_robust_state_rates(const AhField *f, const double k[AH_NK], const double g[AH_NG],
                                   double t, const double z[18], const double x[AH_N_ROBUST_STATES],
                                   double out[AH_N_ROBUST_STATES]);
double ah_in_field_energy_error(const AhField *f, const double k[AH_NK], const double g[AH_NG],
                                const double z[18]);
int ah_in_field_control_paper_jacobian(const AhField *f, const double k[AH_NK], const double g[AH_NG],
                                       double t, const double s[18], double out[6 + 6 * 18]);
int ah_in_field_control_robust_jacobian(const AhField *f, const double k[AH_NK], const double g[AH_NG],
                                        double t, const double s[18], const double x[AH_N_ROBUST_STATES],
                                        double out[6 + 6 * 18 + 6 * AH_N_ROBUST_STATES]);
int ah_in_field_robust_state_rates_jacobian(const AhField *f, const double k[AH_NK],
                                            const double g[AH_NG], const double s[18],
                                            const double x[AH_N_ROBUST_STATES], const double u[6],
                                            double out[AH_N_ROBUST_STATES * (1 + 18 + AH_N_ROBUST_STATES + 6)]);

/* The polyhedron's U, grad U, grad grad U and grad^3 U at r (20 components); 0, or -1 without memory. */
int ah_polyhedron_field(const AhField *f, const double r[3], double out[20]);

#endif
