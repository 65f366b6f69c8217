/* The error-controlled DOP853 of core/integrator.py on any AhOde (hand-written numerics; the
 * tableau and the step-size controller's constants are generated from the Python, in
 * ah_equations.h).  One copy of the step loop: the native plant's communication step
 * (ah_plant_step) and the compiled closed loop (ah_loop.c) both call it. */
#ifndef AH_DOP853_H
#define AH_DOP853_H

#include <stddef.h>
#include "ah_equations.h"
#include "ah_ode.h"

/* After an accepted step of a dense run to (t, y) (hlamb: Hairer's h rho estimate of the step h; attempts:
 * 1 + its rejections; h_next: the step proposed next): nonzero stops the run there (AH_ODE_SWITCH). */
typedef int (*AhDop853StepHook)(void *ctx, const AhOde *ode, double t, const double *y, double hlamb, double h,
                                double attempts, double h_next, AhOdeCounters *count);

/* Everything that decides the next steps, kept between calls (an FMU state copies it). */
typedef struct {
    double rtol, atol[AH_ODE_MAX], max_step, min_step;
    double h;           /* the proposed step; NAN: none yet (Hairer's starting step) */
    double err_old;     /* the last accepted step's error norm, at least AH_ERR_OLD_FLOOR (the stabilised
                         * controller's memory; set with the starting step) */
} AhDop853;

/* Advance y(t) to exactly t1 with error control, at most max_steps accepted steps.
 * On success *t = t1 and y holds y(t1); on failure *t and y hold the last accepted point, msg
 * says why (the messages of core.integrator.DOP853) and the status is AH_ODE_COLLAPSE (a step
 * below min_step; o->h is then that step), AH_ODE_BUDGET (more than max_steps steps) or
 * AH_ODE_NONFINITE.  The counters add up the work (nfev, naccept, nreject). */
int ah_dop853_integrate(AhDop853 *o, const AhOde *ode, double *t, double *y, double t1, double max_steps,
                        AhOdeCounters *count, char *msg, size_t n);

/* DOP853 with dense output (core.integrator.DOP853.dense): the steps end only where the caller
 * says the right-hand side may jump (t_stop: an input's jump, the run's end), and y at the
 * times in between is the seventh-order interpolant of the step that holds it (Hairer's
 * CONTD8: three more stages, computed only for a step that holds a requested time), unless the last
 * step was near the stability bound (AH_DENSE_HLAMB): then the steps land on the requested times.
 * Plain data. */
typedef struct {
    AhDop853 o;                     /* tolerances and the proposed step */
    double t, y[AH_ODE_MAX], f[AH_ODE_MAX];   /* the end of the last step and f there */
    double t_old, h_old, y_old[AH_ODE_MAX];   /* the last step: from t_old over h_old */
    double K[AH_N_STAGES_EXTENDED][AH_ODE_MAX];   /* its stages (K[AH_N_STAGES] = f) and the three more */
    int started, extended;          /* f computed at t; the three more stages and F computed */
    double F[AH_INTERPOLATOR_POWER][AH_ODE_MAX];   /* the last step's interpolant (its coefficients) */
    double hlamb;                   /* the last step's h rho estimate (Hairer's, dop853.f) */
    AhDop853StepHook on_step;       /* NULL, or asked after each accepted step (the automatic choice) */
    void *on_step_ctx;              /* its first argument */
} AhDop853Dense;

/* Above this h rho estimate of its last step (Hairer's stiffness test), a dense DOP853 lands on the
 * requested times instead of interpolating: near the explicit stability bound the interpolant
 * amplifies the stiff components (core.integrator.DENSE_HLAMB). */
#define AH_DENSE_HLAMB AH_DENSE_STIFFNESS
/* Where the stop of the steps is at most this many proposed steps away, they are spread evenly over
 * what is left: the last one is not cut short, and the step proposed after it is not one too long
 * for the next stretch (measured: after a jump of the noisy sensors' readings the first step was
 * rejected in about half the noise intervals of the damping and robust laws). */
#define AH_DENSE_SPREAD 4.0

/* Start (or restart, after a jump of the right-hand side) at (t, y); d->o.h is kept (NAN: the
 * starting step). */
void ah_dop853_dense_start(AhDop853Dense *d, double t, const double *y, int n);
/* y(t_out) into y_out, t_out in [d->t_old, t_stop]: steps clipped to t_stop only until one ends at or
 * after t_out (at most max_steps of them), then y there or the interpolant.  Statuses and messages as
 * ah_dop853_integrate (d->t, d->y: the last accepted point); AH_ODE_SWITCH when d->on_step stops it after
 * a step (at d->t, before t_out). */
int ah_dop853_dense_to(AhDop853Dense *d, const AhOde *ode, double t_out, double t_stop, double *y_out,
                       double max_steps, AhOdeCounters *count, char *msg, size_t n);

#endif
