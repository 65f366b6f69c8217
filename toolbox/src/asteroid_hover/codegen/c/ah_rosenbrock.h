/* A stiff integrator on any AhOde: the L-stable Rosenbrock method RODAS4 (Hairer & Wanner, Solving
 * ODEs II, VI.4) with its embedded order-3 error estimate and Hairer's step-size control
 * (rodas.f, with Gustafsson's predictive controller).  Hand-written numerics; the tableau and
 * the controller's constants are generated from core/rosenbrock_tableau.py (ah_equations.h).
 *
 * Conventions as the DOP853 (ah_dop853.h, core/integrator.py): the error of a step is the RMS
 * over the components of err_i / (atol_i + rtol max(|y_i|, |y_new_i|)), a step is accepted
 * when it is <= 1; the last step is clipped to land exactly on t1 and the natural step is kept
 * for the next call; a step below min_step is a collapse; at most max_steps accepted steps
 * per call.  One Jacobian (ode->jac, or forward differences when it is NULL) and one
 * finite-difference df/dt per step, one LU factorisation of I/(gamma h) - J per attempt. */
#ifndef AH_ROSENBROCK_H
#define AH_ROSENBROCK_H

#include <stddef.h>
#include "ah_ode.h"

/* Everything that decides the next steps, kept between calls (plain data: copy it to save). */
typedef struct {
    double rtol, atol[AH_ODE_MAX], max_step, min_step;
    double h;            /* the proposed step; NAN: none yet (Hairer's starting step) */
    double h_prev, err_prev;   /* the last accepted step and its error (Gustafsson); NAN: none */
} AhRosenbrock;

/* A fresh integrator (h, h_prev, err_prev = NAN) with rtol, atol[0..n-1], max_step (inf: none) and
 * min_step; 0, or -1 with msg set when a setting is out of range (rtol in (0, 1), atol > 0,
 * max_step > 0, min_step >= 0, all finite but max_step). */
int ah_rosenbrock_init(AhRosenbrock *s, int n, double rtol, const double *atol, double max_step, double min_step,
                       char *msg, size_t nmsg);

/* Advance y(*t) to exactly t1 (>= *t) with error control, at most max_steps accepted steps.
 * On success (AH_ODE_OK) *t = t1 and y holds y(t1); otherwise *t and y hold the last accepted
 * point, msg says why, and the status is AH_ODE_COLLAPSE (a step below min_step), AH_ODE_BUDGET
 * (more than max_steps steps) or AH_ODE_NONFINITE (a non-finite derivative at an accepted
 * point, ten attempts in a row with a non-finite stage or a singular matrix, or the step shrunk
 * below min_step by such attempts); -1 when t1 is before *t or not a number (nothing done).  The counters add up: nfev
 * (right-hand sides, df/dt and difference Jacobians included), njev (ode->jac calls),
 * naccept, nreject, ndecomp (LU factorisations). */
int ah_rosenbrock_integrate(AhRosenbrock *s, const AhOde *ode, double *t, double *y, double t1, double max_steps,
                            AhOdeCounters *count, char *msg, size_t n);

/* RODAS4 with dense output (rodas.f's CONTRO, order 3), as AhDop853Dense: the steps end only at
 * t_stop (an input's jump, the run's end); y at the times in between is interpolated; f is only
 * called within [the start, t_stop] (ah_ode.h's dense driver).  Plain data. */
typedef struct {
    AhRosenbrock r;                 /* tolerances, the proposed step, Gustafsson's memory */
    AhStiffDense d;                 /* the driver's: the last step's end, the step hook */
    double h_old, y_old[AH_ODE_MAX];   /* the last step: from d.t_old over h_old, from y_old */
    double cont[2][AH_ODE_MAX];     /* its interpolant's two coefficient rows */
    double J[AH_ODE_MAX * AH_ODE_MAX];   /* its Jacobian (at its start) */
} AhRosenbrockDense;

/* Start (or restart, after a jump of the right-hand side) at (t, y); d->r and d->d's step hook are kept. */
void ah_rosenbrock_dense_start(AhRosenbrockDense *d, double t, const double *y, int n);
/* y(t_out) into y_out, t_out in [d->d.t_old, t_stop]: ah_stiff_dense_to (ah_ode.h) with RODAS4's steps. */
int ah_rosenbrock_dense_to(AhRosenbrockDense *d, const AhOde *ode, double t_out, double t_stop, double *y_out,
                           double max_steps, AhOdeCounters *count, char *msg, size_t n);

#endif
