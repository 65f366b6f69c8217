/* The error-controlled DOP853 of core/integrator.py on any AhOde (hand-written numerics; the
 * tableau and the step-size controller's constants are generated from the Python, in
 * ah_equations.h).  One copy of the step loop: the native plant's communication step
 * (ah_plant_step) and the compiled closed loop (ah_loop.c) both call it. */
#ifndef AH_DOP853_H
#define AH_DOP853_H

#include <stddef.h>
#include "ah_ode.h"

/* Everything that decides the next steps, kept between calls (an FMU state copies it). */
typedef struct {
    double rtol, atol[AH_ODE_MAX], max_step, min_step;
    double h;           /* the proposed step; NAN: none yet (Hairer's starting step) */
} AhDop853;

/* Advance y(t) to exactly t1 with error control, at most max_steps accepted steps.
 * On success *t = t1 and y holds y(t1); on failure *t and y hold the last accepted point, msg
 * says why (the messages of core.integrator.DOP853) and the status is AH_ODE_COLLAPSE (a step
 * below min_step; o->h is then that step), AH_ODE_BUDGET (more than max_steps steps) or
 * AH_ODE_NONFINITE.  The counters add up the work (nfev, naccept, nreject). */
int ah_dop853_integrate(AhDop853 *o, const AhOde *ode, double *t, double *y, double t1, double max_steps,
                        AhOdeCounters *count, char *msg, size_t n);

#endif
