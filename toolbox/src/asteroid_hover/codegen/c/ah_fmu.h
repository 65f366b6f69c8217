/* The FMU logic shared by the FMI 2.0 and FMI 3.0 glue (hand-written): variables by value
 * reference, parameter checks, initialisation, stepping, outputs, ModelExchange access,
 * FMU state.  Compiled once per model: ah_variables.h (written by the FMU builder from the
 * model description) defines AH_PLANT or AH_CONTROLLER and the variable table. */
#ifndef AH_FMU_H
#define AH_FMU_H

#include <stddef.h>
#include "ah_model.h"
#include "ah_variables.h"

/* Status, as in FMI 2.0 and FMI 3.0 (same order). */
typedef enum { AH_OK = 0, AH_WARNING, AH_DISCARD, AH_ERROR, AH_FATAL } AhStatus;

enum { AH_INSTANTIATED = 0, AH_INITIALISATION, AH_STEPPING, AH_TERMINATED };

typedef void (*AhLogger)(void *host, AhStatus status, const char *category, const char *message);

/* Everything that decides the instance's future: copied by get/setFMUstate, serialised. */
typedef struct {
    unsigned magic;
    int phase;
    double v[AH_NV];            /* every variable by value reference (Integer, Boolean as 0/1) */
    double start_time, time;
    int built;                  /* the component below matches the parameters in v */
    int failed;                 /* the parameters are invalid: failure says why */
    char failure[AH_MSG];
    int outputs_valid;
    int warned;                 /* the controller's off-manifold warning was given */
    int input_error_logged;
#ifdef AH_PLANT
    AhPlant pl;
#else
    AhController ctl;
#endif
} AhState;

typedef struct {
    char name[256];
    /* value references resolved once by name (-1: absent): the states (plant outputs or
     * controller inputs), the plant's inputs, derived outputs and derivatives, the
     * controller's outputs */
    int vr_z[18], vr_u[6], vr_derived[10], vr_der[18], vr_out[7];
    AhLogger log;
    void *host;
    int logging_on;
    int model_exchange;         /* instantiated for ModelExchange (set by the glue) */
    AhState s;
} AhInstance;

AhInstance *ah_new(const char *name, AhLogger log, void *host, int logging_on);
void ah_free(AhInstance *in);
void ah_log(AhInstance *in, AhStatus status, const char *fmt, ...);

AhStatus ah_reset(AhInstance *in);
AhStatus ah_set(AhInstance *in, unsigned vr, int type, double value);
AhStatus ah_get(AhInstance *in, unsigned vr, int type, double *value);
AhStatus ah_enter_initialisation(AhInstance *in, double start_time);
AhStatus ah_setup_start(AhInstance *in, double start_time);
AhStatus ah_exit_initialisation(AhInstance *in);
AhStatus ah_do_step(AhInstance *in, double t, double h);
AhStatus ah_terminate(AhInstance *in);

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

/* FMU state as bytes (the AhState, after a header that identifies the build). */
size_t ah_state_size(void);
AhStatus ah_state_serialise(const AhState *s, unsigned char *out, size_t n);
AhStatus ah_state_deserialise(AhInstance *in, const unsigned char *bytes, size_t n, AhState *s);

#endif
