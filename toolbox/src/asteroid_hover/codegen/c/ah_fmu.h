/* The FMU logic shared by the FMI 2.0 and FMI 3.0 glue (hand-written): variables by value
 * reference, parameter checks, initialisation, stepping, outputs, ModelExchange access,
 * FMU states.  Compiled once per model: ah_variables.h (written by the FMU builder from the
 * model description) defines AH_PLANT or AH_CONTROLLER and the variable table.
 *
 * Faults are reported as the pythonfmu FMUs report them (fmu_src/slave_base.py): the same
 * log text ("<instance>: <call>: <what>; <consequence>"), a status of Error where the
 * pythonfmu FMU logs an Error (it can return only OK, and Discard from doStep), Discard
 * from doStep; a variable without a finite value reads as 0 with status Error, and the next
 * doStep is discarded. */
#ifndef AH_FMU_H
#define AH_FMU_H

#include <stddef.h>
#include "ah_field_file.h"
#include "ah_model.h"
#include "ah_variables.h"

/* Status, as in FMI 2.0 and FMI 3.0 (same order). */
typedef enum { AH_OK = 0, AH_WARNING, AH_DISCARD, AH_ERROR, AH_FATAL } AhStatus;

enum { AH_INSTANTIATED = 0, AH_INITIALISATION, AH_STEPPING, AH_TERMINATED };

/* The String type (no variable has it; the glue's String calls name it). */
#define AH_TYPE_STRING 3
/* The longest log line (a getReal naming every output, after a parameter message). */
#define AH_LOG_MAX 4096

typedef void (*AhLogger)(void *host, AhStatus status, const char *category, const char *message);

/* Everything that decides the instance's future: copied by get/setFMUstate, serialised. */
typedef struct {
    int phase;
    double v[AH_NV];            /* every variable by value reference (Integer, Boolean as 0/1) */
    double start_time, time;
    int built;                  /* the component below matches the parameters in v */
    int failed;                 /* the parameters are invalid: failure says why */
    char failure[AH_MSG];
    int outputs_valid;
#ifdef AH_PLANT
    AhPlant pl;
#else
    AhController ctl;
#endif
} AhState;

typedef struct {
    char name[256];
    /* value references resolved once by name (-1: absent): the states (plant outputs or
     * controller inputs), the plant's inputs, derived outputs and derivatives, its Sun inputs
     * (ah_sun_input_names), the controller's outputs */
    int vr_z[18], vr_u[6], vr_derived[10], vr_der[18], vr_sun[4], vr_out[7];
    AhLogger log;
    void *host;
    int logging_on;
    int model_exchange;         /* instantiated for ModelExchange (set by the glue) */
    int fmi_version;            /* 2 or 3 (set by the glue): the calls' names, the FMU states' magic */
    int warned;                 /* the controller's off-manifold warning was given (once an instance) */
    char reason[AH_MSG];        /* the controller: why its outputs have no value ("" if they have) */
    char fault[AH_LOG_MAX];     /* a read without a finite value: the next doStep is discarded with it */
    AhField *field;             /* the plant's truth field from resources/ (NULL: it carries none) */
    void *field_data;           /* its arrays (one block) */
    void **states;              /* the FMU states handed out and not freed (n_states of cap_states) */
    size_t n_states, cap_states;
    AhState s;
} AhInstance;

AhInstance *ah_new(const char *name, AhLogger log, void *host, int logging_on, int fmi_version);
void ah_free(AhInstance *in);
/* The plant built with a truth field (its gravity_model defaults to one) reads it from the resource
 * location (uri: FMI 2.0's file URI, else FMI 3.0's path): 0, or -1 with the reason logged (Error).
 * The controller and a degree-2 plant read nothing. */
int ah_load_field(AhInstance *in, const char *location, int uri);
void ah_log(AhInstance *in, AhStatus status, const char *fmt, ...);

/* x as an int: 0 unless it is a number in the int range (never a cast of NaN or 1e300). */
int ah_to_int(double x);

#ifdef AH_PLANT
/* The plant's held Sun from its inputs when sun.source = 1 (core.environment.plant.HeldSun.set): 0, or -1
 * with msg naming the input. */
int ah_hold_sun(AhInstance *in, char *msg, size_t len);
#endif

AhStatus ah_reset(AhInstance *in);
/* Build the component for the current parameters if needed (lazily, also before
 * initialisation); 0, or -1 with s.failure saying why. */
int ah_ensure_built(AhInstance *in);
AhStatus ah_set(AhInstance *in, unsigned vr, int type, double value);
/* Values of n variables of one type; a Real without a finite value reads as 0, with one log
 * line naming them all, status Error, and the next doStep discarded. */
AhStatus ah_get_values(AhInstance *in, const unsigned *vr, size_t n, int type, double *value);
/* The String calls: no variable is a String (each reference logged, as the pythonfmu FMUs do). */
AhStatus ah_no_strings(AhInstance *in, const unsigned *vr, size_t n, int set);
AhStatus ah_enter_initialisation(AhInstance *in, double start_time);
AhStatus ah_setup_start(AhInstance *in, double start_time);
AhStatus ah_exit_initialisation(AhInstance *in);
AhStatus ah_do_step(AhInstance *in, double t, double h);
AhStatus ah_terminate(AhInstance *in);
/* Log "<call>: <why>" with status Error (a call refused by the glue, e.g. NULL arrays). */
AhStatus ah_refuse(AhInstance *in, const char *call, const char *why);

/* ModelExchange: the plant's 18 states z and their derivatives (eq 9 with the held inputs);
 * the controller has no states. */
#ifdef AH_PLANT
#define AH_N_STATES 18
#else
#define AH_N_STATES 0
#endif
AhStatus ah_me_set_time(AhInstance *in, double t);
AhStatus ah_me_set_states(AhInstance *in, const double *x, size_t n);
AhStatus ah_me_get_states(AhInstance *in, double *x, size_t n);
AhStatus ah_me_get_derivatives(AhInstance *in, double *dx, size_t n);
AhStatus ah_me_get_nominals(AhInstance *in, double *x, size_t n);

/* FMU states (ah_fmu_state.c).  A state is a block this instance allocated and keeps in its list until it is
 * freed: set, get (reusing *state), free, size and serialise accept only those (a foreign,
 * freed or made-up pointer is never read), and check the block's magic (distinct per model
 * and FMI version), GUID and size.  The serialised form is the block; deserialising checks
 * its header and every field (the derived ones rebuilt from the parameters and compared). */
AhStatus ah_state_get(AhInstance *in, void **state);
AhStatus ah_state_set(AhInstance *in, void *state);
AhStatus ah_state_free(AhInstance *in, void **state);
AhStatus ah_state_size(AhInstance *in, void *state, size_t *size);
AhStatus ah_state_serialise(AhInstance *in, void *state, unsigned char *out, size_t n);
AhStatus ah_state_deserialise(AhInstance *in, const unsigned char *bytes, size_t n, void **state);

#endif
