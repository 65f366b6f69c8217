/* The closed loop's Jacobian by the chain rule (hand-written numerics: every derivative it
 * multiplies is generated in ah_equations.c from the core's Python, codegen/jacobians.py).
 *
 * The closed loop of the compiled core:
 *     y  = [z (18, eq 9), int |T| dt, int |F| dt, x (AH_N_ROBUST_STATES, law 3 only)]
 *     y' = [ah_rhs(k_plant, z, u), |T|, |F|, X(k_ctrl, g, s, x, u)]
 *     u  = sat(law(k_ctrl, g, t, s, x))   the applied control: ah_control_<law>, limited to
 *                                          |T| <= g[AH_G_max_torque], |F| <= g[AH_G_max_force]
 *     s  = sensed(z)                       what the controller reads; ds/dz is the caller's.
 * X is the robust law's ah_robust_state_rates (its observers take the applied u).  k_plant are
 * the TRUE plant's constants (ah_model_constants), k_ctrl the controller's nominal ones. */
#ifndef AH_CLOSED_LOOP_JAC_H
#define AH_CLOSED_LOOP_JAC_H

#include "ah_equations.h"
#include "ah_field.h"

/* The closed loop's dimension n for a law: 20, plus AH_N_ROBUST_STATES for AH_LAW_ROBUST;
 * -1 for an unknown law. */
int ah_closed_loop_size(int law);

/* jac = d y'/d y at (t, y), row-major n x n with n = ah_closed_loop_size(law) (the AhOdeJac
 * layout: jac[i * n + j] = d y'_i / d y_j).
 *
 *   k_plant, k_ctrl  the model constants of the plant and of the controller (AH_NK each)
 *   g                the controller data (AH_NG, filled as ah_controller_finish does)
 *   law              AH_LAW_NONE, AH_LAW_PAPER, AH_LAW_DAMPING or AH_LAW_ROBUST
 *   t                the time (the paper's law schedules eta13(t))
 *   y                the closed-loop state (n values)
 *   s                the reading sensed(z) at this (t, z) (18 values); NULL: s = z
 *   ds_dz            d s/d z, row-major 18 x 18 (an affine sensor's matrix: e.g. diagonal inertia
 *                    and mass ratios on Pi and P, I + hat(r) on each attitude vector); NULL: identity
 *   pf, cf           the truth fields of the plant and of the controller's model (ah_field.h; NULL:
 *                    eq 7's): their generated functions (ah_field_equations.h) in place of eq 7's
 *
 * The effort rows take d|T|/du = 0 at |T| = 0 (likewise |F|); the integrals' own columns are 0.
 * Returns n, or -1 for an unknown law (jac untouched).  Thread-safe; no allocation but the
 * polyhedron's (ah_polyhedron_field: its failure leaves NaN in jac). */
int ah_closed_loop_jacobian(const double k_plant[AH_NK], const double k_ctrl[AH_NK], const double g[AH_NG], int law,
                            double t, const double *y, const double s[18], const double ds_dz[18 * 18],
                            const AhField *pf, const AhField *cf, double *jac);

#endif
