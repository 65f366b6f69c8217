/* A fully implicit stiff integrator on any AhOde: Radau IIA of order 5 (Hairer & Wanner, Solving ODEs
 * II, IV.8; radau5.f; scipy's Radau), hand-written numerics, its constants generated from
 * core/radau_tableau.py (ah_equations.h); the Python twin is core/radau.py, operation for operation.
 *
 * Each attempt solves the collocation system for the stage increments Z by simplified Newton
 * iterations in the eigenbasis of A^-1: one real LU of mu/h I - J and one complex LU of
 * (alpha - i beta)/h I - J (kept while h and J are), at most AH_RAD_NEWTON_MAXITER iterations,
 * stopped by the contraction-rate test (a rate >= 1, or one that cannot reach the Newton tolerance
 * max(10 eps / rtol, min(0.03, sqrt(rtol))) within the iterations left, fails the attempt: the step
 * is halved after a fresh Jacobian).  The embedded order-3 error estimate is filtered by
 * (mu/h I - J)^-1 (and once more through f after a rejection).  Step control: err^(-1/4) with
 * Gustafsson's predictive correction, the safety factor lowered by the Newton iterations taken,
 * the factor within [AH_RAD_MIN_FACTOR, AH_RAD_MAX_FACTOR], no growth right after a rejection, h kept
 * for a factor in [1, AH_RAD_KEEP_FACTOR].  The Jacobian is kept between steps while Newton
 * converges fast (at most two iterations, or a rate below AH_RAD_JACOBIAN_RATE); a Newton failure
 * with an old Jacobian renews it first.  The collocation polynomial is the dense output and the
 * next step's Newton start.
 *
 * Conventions as RODAS4's (ah_rosenbrock.h): the error norm (RMS of err_i / (atol_i + rtol
 * max(|y_i|, |y_new_i|))), the last step clipped to land on t1 with the natural step kept, a step
 * below min_step a collapse, at most max_steps accepted steps per call, trailing states that feed no
 * other (zero columns of J) solved outside the LUs, the statuses and messages.  Counters: nfev
 * (right-hand sides, difference Jacobians included), njev, naccept, nreject, ndecomp (each real and
 * each complex LU counts one). */
#ifndef AH_RADAU_H
#define AH_RADAU_H

#include <stddef.h>
#include "ah_ode.h"
#include "ah_rosenbrock.h"

/* Everything that decides the next steps, kept between calls (plain data: copy it to save). */
typedef struct {
    double rtol, atol[AH_ODE_MAX], max_step, min_step, newton_tol;
    double h;                  /* the proposed step; NAN: none yet (Hairer's starting step) */
    double h_prev, err_prev;   /* the last accepted step and its error, at least 1e-2 (Gustafsson); NAN: none */
    double J[AH_ODE_MAX * AH_ODE_MAX];
    int jac;                   /* AH_RADAU_JAC_RENEW, _CURRENT (at the next step's start) or _OLD */
    int m;                     /* the leading states the LUs hold (the others feed none) */
    double lu_h;               /* the step the LUs are of (NAN: none) */
    double lu_re[AH_ODE_MAX * AH_ODE_MAX], lu_cr[AH_ODE_MAX * AH_ODE_MAX], lu_ci[AH_ODE_MAX * AH_ODE_MAX];
    int piv_re[AH_ODE_MAX], piv_c[AH_ODE_MAX];
    /* the last accepted step (t_old, h_old, y_old) and its collocation polynomial
     * y(t_old + x h_old) = y_old + q[0] x + q[1] x^2 + q[2] x^3, valid as the next start at t_q */
    double t_old, h_old, t_q, y_old[AH_ODE_MAX], q[3][AH_ODE_MAX];
    int have_q;
} AhRadau;

enum { AH_RADAU_JAC_RENEW = 0, AH_RADAU_JAC_CURRENT = 1, AH_RADAU_JAC_OLD = 2 };

/* A fresh integrator (no Jacobian, no polynomial, h = NAN) with rtol, atol[0..n-1], max_step (inf:
 * none) and min_step; 0, or -1 with msg set for a setting out of range (as ah_rosenbrock_init). */
int ah_radau_init(AhRadau *s, int n, double rtol, const double *atol, double max_step, double min_step, char *msg,
                  size_t nmsg);

/* Advance y(*t) to exactly t1 (>= *t): statuses, messages and counters as ah_rosenbrock_integrate
 * (AH_ODE_NONFINITE also for ten attempts in a row with a singular matrix or a non-finite stage). */
int ah_radau_integrate(AhRadau *s, const AhOde *ode, double *t, double *y, double t1, double max_steps,
                       AhOdeCounters *count, char *msg, size_t n);

/* Radau with dense output (the collocation polynomial), as AhRosenbrockDense: steps end only at
 * t_stop; f is only called within [the start, t_stop] (ah_ode.h's dense driver).  Plain data. */
typedef struct {
    AhRadau r;                      /* tolerances, step, Jacobian, LUs, the last step's polynomial */
    AhStiffDense d;                 /* the driver's: the last step's end, the step hook */
} AhRadauDense;

/* Start (or restart, after a jump of the right-hand side) at (t, y): d->r's tolerances, step and
 * Jacobian are kept (the Jacobian as an old one), its polynomial dropped. */
void ah_radau_dense_start(AhRadauDense *d, double t, const double *y, int n);
/* y(t_out) into y_out, t_out in [d->d.t_old, t_stop]: ah_stiff_dense_to (ah_ode.h) with Radau's steps. */
int ah_radau_dense_to(AhRadauDense *d, const AhOde *ode, double t_out, double t_stop, double *y_out, double max_steps,
                      AhOdeCounters *count, char *msg, size_t n);

#endif
