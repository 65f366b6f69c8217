/* The compiled closed loop (hand-written glue, no equations): the true plant of eq 9, the
 * nominal controller, what its sensors read, the effort integrals, integrated over a whole
 * run in one call.  Loaded in-process by asteroid_hover.compiled (ctypes), one case at a time
 * or a batch of cases; every equation is a generated function of ah_equations.c.
 *
 * The state is y = [z (18), int |T| dt, int |F| dt, x] with x the controller's internal states
 * (the robust law, law 3: AH_N_ROBUST_STATES; none for the static laws), as
 * core.effort.closed_loop_with_effort.  A case with an environment (AhLoopCase.env) runs the fused loops
 * of ah_forces.h, whose plant has the Sun's tide and radiation pressure at time t. */
#ifndef AH_LOOP_H
#define AH_LOOP_H

#include <stddef.h>
#include "ah_dop853.h"
#include "ah_model.h"
#include "ah_radau.h"
#include "ah_rosenbrock.h"
#include "ah_stiff_choice.h"

/* The integration methods of the loop (AhLoopSpec.method): DOP853 throughout, a stiff method
 * throughout (with the closed loop's analytic Jacobian, ah_closed_loop_jac.h: RODAS4, or Radau IIA,
 * ah_radau.h), or the automatic choice of ah_stiff_choice.h (DOP853 first; the stiff method when
 * DOP853 stops on its budget or a collapse, or the loop stays stiff; back to DOP853 when it is not
 * any more), stretch by stretch (the landing intervals), with RODAS4 (AH_METHOD_AUTO) or Radau
 * (AH_METHOD_AUTO_RADAU) as its stiff method.  The first two values are AH_CHOICE_EXPLICIT and
 * AH_CHOICE_STIFF, the indices of AhLoopResult's method_time and method_steps (index 1: the stiff
 * method, whichever it is). */
enum { AH_METHOD_DOP853 = AH_CHOICE_EXPLICIT, AH_METHOD_ROSENBROCK = AH_CHOICE_STIFF, AH_METHOD_AUTO = 2,
       AH_METHOD_RADAU = 3, AH_METHOD_AUTO_RADAU = 4 };
/* A run's status: AH_ODE_OK, AH_ODE_COLLAPSE, AH_ODE_BUDGET, AH_ODE_NONFINITE, or: */
enum { AH_LOOP_INTERRUPTED = 4, AH_LOOP_INVALID = 5 };

/* One case: the true plant, the nominal controller and its sensors. */
typedef struct {
    double k[AH_NK];                /* the true plant's model constants */
    AhController ctl;               /* the nominal controller: ref.k its model, g its data (z_e, gains,
                                     * limits), law */
    int sensor;                     /* 0: the controller reads z; 1: ah_sensed_state */
    double s[AH_NS];                /* the sensor data (core.sensing.SENSOR_DATA) */
    double sigma[AH_N_NOISE];       /* 1-sigma of the noise (all zero: none) */
    unsigned long long key;         /* the noise key (core.sensing.counter_normals) */
    double z0[18];                  /* the initial state */
    const AhField *field;           /* the true plant's truth field (ah_field.h; the caller's data), NULL:
                                     * eq 7's; the controller's model's is ctl.field */
    const double *env;              /* the true plant's environment beyond gravity (the Sun's tide, SRP;
                                     * ah_forces.h's AH_NENV data, the caller's), NULL: none */
} AhLoopCase;

/* How the cases are run. */
typedef struct {
    int method;                     /* AH_METHOD_* */
    double rtol, atol[AH_ODE_MAX], min_step, max_step;
    double interval_steps;          /* step budget per landing interval (and integrator call) */
    double total_steps;             /* step budget over the run, of each method's own steps (auto: a
                                     * case DOP853 gave up on has the whole budget for RODAS4) */
    int n_land;                     /* the times every run lands on: t_land[0] (start) .. t_land[n_land - 1] */
    const double *t_land;
    const int *record;              /* for each landing time its output row, or -1 (not recorded) */
    int n_out;                      /* output rows per case */
} AhLoopSpec;

/* What a run gives back. */
typedef struct {
    int status;                     /* AH_ODE_OK, or why it stopped */
    int n_recorded;                 /* output rows written (0 .. n_out) */
    double t_reached, h;            /* the time reached, the step size proposed there */
    double y_final[AH_ODE_MAX];     /* the state reached */
    AhOdeCounters count;            /* both methods' work (njev: Jacobians, those of the choice too) */
    double method_time[2];          /* the time [s] integrated by each method (AH_METHOD_DOP853, _ROSENBROCK) */
    double method_steps[2];         /* the accepted steps of each method */
    double switches;                /* switches between the methods (auto) */
    double t_first_stiff;           /* where RODAS4 first took over (NAN: never; t_land[0]: method rosenbrock) */
    char message[AH_MSG];           /* why it stopped ("" when ok) */
} AhLoopResult;

/* Shared with the caller while a run goes on (another thread may set stop). */
typedef struct {
    volatile int stop;              /* set: end after the current landing interval, status INTERRUPTED */
    volatile long intervals;        /* landing intervals done */
    volatile long cases;            /* cases done (ah_loop_run_batch) */
} AhLoopControl;

/* Run one case from t_land[0]: the noise of controller sample j (landing interval j, held over
 * (t_land[j], t_land[j + 1]]) is drawn at its start.  Writes the recorded rows of y (n_out x ny,
 * ny = 20 + internal states) into Y and the control u applied just before each recorded time
 * (n_out x 6) into U; returns the status (res->status).  ctl may be NULL. */
int ah_loop_run(const AhLoopCase *c, const AhLoopSpec *spec, double *Y, double *U, AhLoopResult *res,
                AhLoopControl *ctl);
/* The loop's right-hand side dy (ny) and Jacobian jac (ny x ny, row-major; as the integrators see
 * them) of case c at (t, y), the noise of the current sample being normals; dy or jac may be NULL.
 * Returns ny, or -1 for an unknown law. */
int ah_loop_derivatives(const AhLoopCase *c, const double normals[AH_N_NOISE], double t, const double *y,
                        double *dy, double *jac);
/* The cases one after the other; case i writes Y + i n_out ny and U + i n_out 6. */
void ah_loop_run_batch(int n, const AhLoopCase *cases, const AhLoopSpec *spec, double *Y, double *U,
                       AhLoopResult *res, AhLoopControl *ctl);
/* sizeof of the shared structs (AhLoopCase, AhLoopSpec, AhLoopResult, AhLoopControl, AhPlant,
 * AhController, AhField), for the caller's check of its own declarations. */
void ah_loop_sizes(size_t out[7]);
/* The AH_N_NOISE standard normals of (key, sample k): core.sensing.counter_normals, bit for bit. */
void ah_counter_normals(unsigned long long key, long k, double out[AH_N_NOISE]);
/* Eq 9 evaluated n times at (z, u) (the benchmark of one right-hand side). */
void ah_rhs_repeat(const double k[AH_NK], const double z[18], const double u[6], long n, double out[18]);
/* A truth field's U and derivatives (ah_field_derivatives) evaluated n times at r (the benchmark of
 * the field kernels); 0 or -1. */
int ah_field_repeat(const AhField *f, const double r[3], int order, long n, double out[AH_FIELD_NC]);
/* The closed loop's right-hand side of case c (noise normals zero) evaluated n times at (t, y)
 * through the integrators' AhOde call (the benchmark of the fused loop); returns ny, or -1 for
 * an unknown law. */
int ah_loop_rhs_repeat(const AhLoopCase *c, double t, const double *y, long n, double *dy);

#endif
