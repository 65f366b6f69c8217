/* The automatic choice between the explicit DOP853 and the stiff RODAS4, stretch by stretch
 * (hand-written numerics).  A closed loop is integrated in stretches (its output or sample
 * intervals); after each the rule decides which method integrates the next one.
 *
 * Stiffness measure: sigma = h rho(J), the integrator's proposed step times the spectral radius
 * of the closed-loop Jacobian at the stretch's end (ah_spectral_radius).  DOP853's stability
 * domain reaches |h lambda| of about 6 on the negative real axis (6.1 in Hairer's own stiffness
 * test of dop853.f), so an explicit step with sigma near it is bounded by stability, not by
 * accuracy; a stiff step with sigma below 1 could be taken by the explicit method as well, and
 * DOP853 (order 8, no Jacobian, no LU) is then the cheaper one.
 *
 * The rule (sigma is computed at a stretch's end once the method has taken enough steps since its
 * last computation: a check, one Jacobian and the power iteration, costs about one RODAS4 step or
 * three DOP853 steps):
 *   - every case starts with the explicit method (AH_CHOICE_EXPLICIT);
 *   - explicit -> stiff at once when the explicit method stops on its step budget or a step-size
 *     collapse (AH_ODE_BUDGET, AH_ODE_COLLAPSE: the caller continues from the point it reached),
 *     or after AH_STIFF_HITS checks in a row with sigma >= AH_STIFF_SIGMA, a check every
 *     AH_STIFF_MIN_STEPS explicit steps (counted over stretches, so that the rule does not depend
 *     on how long the stretches are): 1600 steps in a row bounded by stability.  A shorter stiff
 *     episode is left to the explicit method (where it is short, the stiff method's Jacobians and
 *     LU factorisations gain little: the paper's nominal full-law run at rtol 1e-11 has episodes
 *     of up to 1349 such steps and is as fast either way); a Monte Carlo case of the paper's law at
 *     rtol 1e-6 spends 5000 steps there before the stiff method takes over at one step a stretch;
 *   - stiff -> explicit after AH_NONSTIFF_HITS checks in a row with sigma < AH_NONSTIFF_SIGMA, a
 *     check every AH_NONSTIFF_MIN_STEPS stiff steps (the explicit method then starts from the
 *     stiff method's step);
 *   - without a Jacobian (ode->jac NULL) only the explicit method's failures switch.
 * The gap between the two thresholds and the consecutive hits keep it from switching back and
 * forth.  The caller records which method integrated each stretch (AhStiffChoice.method before
 * the stretch) and the switches; its h is the step the method can take in the stretch (the
 * proposed step, at most the stretch: a step the stretch's end clips is not bounded by stability). */
#ifndef AH_STIFF_CHOICE_H
#define AH_STIFF_CHOICE_H

#include "ah_ode.h"

/* The methods (the values of ah_loop.h's AH_METHOD_DOP853 and AH_METHOD_ROSENBROCK). */
enum { AH_CHOICE_EXPLICIT = 0, AH_CHOICE_STIFF = 1 };

#define AH_STIFF_SIGMA 3.0
#define AH_NONSTIFF_SIGMA 1.0
#define AH_STIFF_MIN_STEPS 200.0
#define AH_NONSTIFF_MIN_STEPS 20.0
#define AH_STIFF_HITS 8
#define AH_NONSTIFF_HITS 2
/* Power iterations of ah_spectral_radius (the estimate is the mean growth over the second half). */
#define AH_POWER_ITERATIONS 40

typedef struct {
    int method;         /* AH_CHOICE_EXPLICIT or AH_CHOICE_STIFF: the method of the next stretch */
    int hits;           /* consecutive stretches that voted for the other method */
    double switches;    /* switches so far */
    double sigma;       /* the last stretch's h rho(J) (NAN: not computed) */
    double steps;       /* steps of the current method since its last check */
} AhStiffChoice;

/* The explicit method, no votes, no switches. */
void ah_stiff_choice_init(AhStiffChoice *c);

/* An estimate of the spectral radius of J (n x n row-major): the growth rate of the power
 * iteration on D^-1 J D with D = diag(scale) (the same eigenvalues), the geometric mean of the
 * growth over the last AH_POWER_ITERATIONS / 2 iterations (also for a dominant complex pair). */
double ah_spectral_radius(const double *J, int n, const double *scale);

/* After a stretch of c->method that ended at (t, y) with status (AH_ODE_*), the step h the method
 * can take there and the accepted steps it took: the method of the next stretch.  At a check
 * (the rule above) ode->jac gives J at (t, y) (one call, counted in count->njev; count may be
 * NULL); scale is the tolerance scale of each component (atol / rtol).  A non-finite state
 * (AH_ODE_NONFINITE) keeps the method. */
int ah_stiff_choice_update(AhStiffChoice *c, const AhOde *ode, double t, const double *y, const double *scale,
                           int status, double h, double steps, AhOdeCounters *count);

#endif
