/* The co-simulation master in C (hand-written glue, no equations): the sampled mode's whole run
 * in one call.  It couples the plant (AhPlant, stepped by ah_plant_step with its inputs held)
 * and the controller (AhController: ah_controller_output, ah_controller_step) at a
 * communication step h with the schemes of asteroid_hover/coupling.py, whose semantics it
 * mirrors call for call (the same calls on the same data in the same order: the runs are the
 * Python master's driving asteroid_hover.compiled.components bit for bit):
 *
 *   zoh-gauss-seidel     u_k = K(t_k, z_k) held over [t_k, t_k + h], then the controller steps;
 *   zoh-jacobi           the plant holds u_k = K(t_k, z_{k-1}) (the controller's output read after
 *                        its own step), the controller steps from z_k; over the first step the
 *                        controller sees initial_z (default z_0) and the plant holds initial_u
 *                        (default K(0, initial_z));
 *   predictor-corrector  save the plant, step it with u_k, the controller steps and reads
 *                        u_p = K(t_k + h, z_pred), restore the plant (its work counters keep
 *                        counting), step again holding (u_k + u_p) / 2.
 */
#ifndef AH_COUPLED_H
#define AH_COUPLED_H

#include "ah_loop.h"
#include "ah_model.h"

/* The coupling schemes (the order of core.scenarios.COUPLINGS). */
enum { AH_SCHEME_GAUSS_SEIDEL = 0, AH_SCHEME_JACOBI = 1, AH_SCHEME_PREDICTOR_CORRECTOR = 2 };
/* How a run ended. */
enum { AH_COUPLED_OK = 0, AH_COUPLED_FAILED = 1, AH_COUPLED_INTERRUPTED = 2, AH_COUPLED_INVALID = 3 };
/* What failed (AH_COUPLED_FAILED): the component and the call, as coupling.ComponentError's
 * component and reason. */
enum {
    AH_FAIL_NONE = 0,
    AH_FAIL_PLANT_STEP = 1,         /* ah_plant_step failed (message: why) */
    AH_FAIL_PLANT_INPUTS = 2,       /* the plant's inputs u are not finite (bad: u) */
    AH_FAIL_PLANT_STATE = 3,        /* the plant returned a non-finite state */
    AH_FAIL_CONTROLLER_STEP = 4,    /* ah_controller_step failed (message: why) */
    AH_FAIL_CONTROLLER_INPUTS = 5,  /* the controller's inputs z are not finite (bad: z) */
    AH_FAIL_PLANT_PREDICTION = 6    /* predictor-corrector: the predicted state z_pred is not finite */
};

typedef struct {
    int scheme;                     /* AH_SCHEME_* */
    double h;                       /* the communication step [s] */
    long n_steps;                   /* communication steps, from t = 0 */
    long record_every;              /* record every record_every-th point (and the last one) */
    int have_initial_z, have_initial_u;   /* zoh-jacobi: the values over the first step given */
    double initial_z[18], initial_u[6];
} AhCoupledSpec;

typedef struct {
    int status;                     /* AH_COUPLED_* */
    int failure;                    /* AH_FAIL_* */
    int cause;                      /* AH_FAIL_PLANT_STEP: the integrator's AH_ODE_* code (ah_ode.h), else 0 */
    double failed_at;               /* the failing call's communication time [s] */
    double bad[18];                 /* the non-finite inputs (AH_FAIL_*_INPUTS) */
    long n_recorded;                /* rows written to T, Z, U */
    long steps;                     /* communication steps done (rows written to A) */
    long plant_steps, rollbacks;    /* plant steps (predictions included) and rollbacks */
    char message[AH_MSG];           /* the failing call's own message (AH_FAIL_*_STEP), or why invalid */
} AhCoupledResult;

/* Run sp->n_steps communication steps from t = 0 of the plant pl (its state z at t = 0) and the
 * controller c, whose inputs are zc (in/out: the last inputs set).  Writes the recorded
 * communication points (every record_every-th, then the last good one; at least one row) to
 * T (rows), Z (rows x 18) and U (rows x 6, the input held from that point), and every input
 * applied to A (n_steps x 6): rows = (n_steps - 1) / record_every + 2 at most.  ctl (may be NULL)
 * is polled before each step (stop: status INTERRUPTED, the points so far kept) and counts the
 * steps done in ctl->intervals.  Returns res->status. */
int ah_coupled_run(AhPlant *pl, AhController *c, double zc[18], const AhCoupledSpec *sp, double *T, double *Z,
                   double *U, double *A, AhCoupledResult *res, AhLoopControl *ctl);
/* sizeof of AhCoupledSpec and AhCoupledResult, for the caller's check of its declarations. */
void ah_coupled_sizes(size_t out[2]);

#endif
