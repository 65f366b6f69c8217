/* The automatic choice between the explicit DOP853 and the stiff RODAS4, step by step (hand-written
 * numerics).  The dense integrators of the closed loop (AhDop853Dense, AhRosenbrockDense) report each
 * accepted step to the choice; where it decides for the other method they stop there
 * (AH_ODE_SWITCH) and the loop (ah_loop.c) goes on with the other method from that point.
 *
 * Explicit -> stiff, from what DOP853's steps compute anyway:
 *   - Hairer's stiffness test of dop853.f: h rho ~ h |f(t + h, y_new) - f(t + h, y_12)| / |y_new - y_12|
 *     (y_12 the last stage's point, also at t + h).  DOP853's stability domain reaches about 6.1 on
 *     the negative real axis: AH_STIFF_STEPS_FIRST steps with h rho above AH_STIFF_HLAMB (a non-stiff
 *     step resets the count only after AH_NONSTIFF_RESET of them, dop853.f's IASTI and NONSTI) mean that
 *     the steps are bounded by stability, not accuracy.  The count needed doubles after each stiff
 *     stretch that did not pay (RODAS4's time per attempt less than the explicit one's it replaced
 *     over AH_EXPLICIT_COST: a short stiff episode at a tight tolerance, where order-4 steps are no
 *     longer than DOP853's), up to AH_STIFF_STEPS_MAX, and is AH_STIFF_STEPS after one that paid;
 *     AH_STIFF_STEPS is 100, not dop853.f's 15: the paper's full law at rtol 1e-11 has ~40 stiff
 *     episodes of 60-100 such steps, where switching (15: 46 switches) was no faster and its order-4
 *     steps less accurate (the largest error at rtol 1e-11 5.5e-9 of the state scales against 3.6e-9).
 *     The first count is AH_STIFF_STEPS_FIRST = 30: a loop that settles into a stiff stretch for good
 *     (the damping law without noise: RODAS4 then takes 1.8e5 s in ~30 steps) switches 70 DOP853 steps
 *     sooner (issue 25: 1,290 evaluations a case instead of 3,190), and the full law's episodes after a
 *     stretch that did not pay wait 60, 120, ... steps.
 *     The count reached switches only when the Jacobian confirms it (one Jacobian, the power iteration
 *     below): sigma = h rho(J) >= AH_STIFF_SIGMA with h DOP853's proposed step and, once RODAS4 has
 *     handed back, its last proposed step times rho(J) >= AH_STIFF_PAYS (RODAS4 would be the cheaper
 *     method by a factor 2; hysteresis against the hand-back's threshold).  Where the Jacobian says no
 *     (the estimate saw a short episode or a kink of the law) the count needed doubles;
 *   - the Jacobian: every AH_STIFF_CHECK DOP853 steps sigma = h rho(J) at its point (h the proposed
 *     step, rho as below); AH_STIFF_HITS checks in a row with sigma >= AH_STIFF_SIGMA switch (the test
 *     of last resort, for what the other two miss before RODAS4 ever ran);
 *   - the explicit steps do not pay: after RODAS4 handed back, every AH_PAY_STEPS DOP853 attempts, their
 *     time per attempt is below AH_EXPLICIT_COST times RODAS4's before the hand-back (its steps since a
 *     check last found the loop stiff; a DOP853 attempt costs about
 *     AH_EXPLICIT_COST RODAS4 attempts).  This catches the stiff stretches the h rho estimate misses:
 *     a high-gain law whose actuator limits cap the explicit method's overshoots, where the estimate
 *     of each step sees another linearisation;
 *   - the explicit method's failure (its budget or a step-size collapse: ah_stiff_choice_force_stiff).
 * Stiff -> explicit, from RODAS4's own Jacobian of each step: every AH_NONSTIFF_CHECK steps
 * sigma = h rho(J), h the step RODAS4 proposes, rho from the power iteration warm-started from the last
 * eigenvector estimate (the Jacobian's information is kept between checks and switches);
 * AH_NONSTIFF_HITS checks in a row with sigma below AH_NONSTIFF_SIGMA hand back to DOP853, which starts
 * from min(h, AH_STIFF_HLAMB / rho): DOP853's stable step AH_STIFF_HLAMB / rho costs AH_EXPLICIT_COST
 * of a RODAS4 step, so DOP853 is the cheaper method below sigma = AH_STIFF_HLAMB / AH_EXPLICIT_COST;
 * the threshold is half that (DOP853 near its stability bound rejects steps; a hand-back restarts it).
 * (Where RODAS4 takes a short episode, rho from ~150 to below 1 1/s within ~20 s on the full law, it hands
 * back after its first few seconds.)
 *
 * After a jump of the inputs (a new noise sample: ah_stiff_choice_restart) RODAS4 takes over again if it
 * ran since the previous jump, and keeps the interval (no hand-back checks): the transient after each
 * jump is as stiff as the one before, and a hand-back within the interval costs more than the few
 * steps RODAS4 takes in its quiet part.
 *
 * Without a Jacobian only the explicit method's failures switch (the loop's fallback). */
#ifndef AH_STIFF_CHOICE_H
#define AH_STIFF_CHOICE_H

#include "ah_ode.h"

/* The methods (the values of ah_loop.h's AH_METHOD_DOP853 and AH_METHOD_ROSENBROCK). */
enum { AH_CHOICE_EXPLICIT = 0, AH_CHOICE_STIFF = 1 };

#define AH_STIFF_HLAMB 6.1
#define AH_STIFF_STEPS 100
#define AH_STIFF_STEPS_FIRST 30
#define AH_STIFF_STEPS_MAX 15360
#define AH_NONSTIFF_RESET 6
#define AH_STIFF_CHECK 200
#define AH_STIFF_SIGMA 3.0
#define AH_STIFF_HITS 4
#define AH_PAY_STEPS 20
#define AH_EXPLICIT_COST 0.35
#define AH_NONSTIFF_SIGMA (0.5 * AH_STIFF_HLAMB / AH_EXPLICIT_COST)
#define AH_STIFF_PAYS (2.0 * AH_NONSTIFF_SIGMA)
#define AH_NONSTIFF_CHECK 5
#define AH_NONSTIFF_HITS 2
/* Power iterations of ah_spectral_radius from a cold start, and from the last estimate. */
#define AH_POWER_ITERATIONS 40
#define AH_POWER_WARM 12

typedef struct {
    int method;                 /* AH_CHOICE_EXPLICIT or AH_CHOICE_STIFF: the method in use */
    int stiff, nonstiff;        /* DOP853: stiff steps counted, non-stiff steps since the last stiff one */
    int needed;                 /* stiff steps that switch (AH_STIFF_STEPS_FIRST; doubled after a stretch that did not
                                 * pay, AH_STIFF_STEPS after one that paid) */
    int hits;                   /* checks of the Jacobian in a row that voted for the other method */
    double since_check;         /* steps of the current method since its last check of the Jacobian */
    double run_time, run_attempts;   /* DOP853's stiff steps counted so far */
    double explicit_h;          /* DOP853's time per attempt where the current stiff stretch began */
    double stiff_time, stiff_attempts, stiff_steps;    /* the current stiff stretch */
    double window_time, window_attempts;   /* its steps since a check last found the loop stiff */
    double pay_h;               /* RODAS4's time per attempt when it last handed back (NAN: none) */
    double stiff_h;             /* the step RODAS4 proposed when it last handed back (NAN: none) */
    double pay_time, pay_attempts;   /* DOP853 since then, in windows of AH_PAY_STEPS attempts */
    double switches;            /* switches so far */
    double sigma, rho;          /* the last check's h rho(J) and rho(J) (NAN: none) */
    double scale[AH_ODE_MAX];   /* the components' tolerance scales (atol / rtol) */
    double v[AH_ODE_MAX];       /* the dominant eigenvector's estimate (scaled) */
    int have_v, n;
    int used_stiff;             /* RODAS4 ran since the last restart */
    int held;                   /* RODAS4 began this interval: it keeps it */
} AhStiffChoice;

/* The explicit method first (stiff: the stiff method), no switches; scale (n values): the power
 * iteration's scaling. */
void ah_stiff_choice_init(AhStiffChoice *c, int n, const double *scale, int stiff);

/* An estimate of the spectral radius of J (n x n row-major): the growth rate of the power iteration
 * on D^-1 J D with D = diag(scale) (the same eigenvalues), the geometric mean of the growth over the
 * second half of the iterations (also for a dominant complex pair); v (n values, or NULL): the last
 * estimate of the dominant eigenvector, the start vector with the uniform one added (NULL or zero: the
 * uniform one), on return the last iterate. */
double ah_spectral_radius(const double *J, int n, const double *scale, double *v, int iterations);

/* After an accepted DOP853 step h to (t, y) (attempts: 1 + its rejections; h_next proposed) with
 * Hairer's estimate hlamb: 1 to hand over to RODAS4 (counted: c->method is then AH_CHOICE_STIFF).  At a
 * check ode->jac gives J at (t, y) (counted in count->njev). */
int ah_stiff_choice_explicit_step(AhStiffChoice *c, const AhOde *ode, double t, const double *y, double hlamb,
                                  double h, double attempts, double h_next, AhOdeCounters *count);
/* After an accepted RODAS4 step h (attempts as above; h_next proposed) with the step's Jacobian J:
 * 1 to hand back to DOP853 (counted: c->method is then AH_CHOICE_EXPLICIT, c->rho the last estimate). */
int ah_stiff_choice_stiff_step(AhStiffChoice *c, const double *J, double h, double attempts, double h_next);
/* The inputs jumped (a restart of both methods): 1 when RODAS4 takes over again because it ran since the
 * last jump (counted; the transient after a jump is as stiff as the one before). */
int ah_stiff_choice_restart(AhStiffChoice *c);
/* The explicit method failed (its budget or a step-size collapse) at step h: RODAS4 takes over (counted). */
void ah_stiff_choice_force_stiff(AhStiffChoice *c, double h);

#endif
