/* FMI 2.0 glue (CoSimulation, and ModelExchange for the plant) over ah_fmu.c (hand-written). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "ah_fmu.h"
#include "ah_directional.h"

typedef struct {
    AhInstance *in;
    fmi2CallbackFunctions cb;
    int me;                    /* instantiated for ModelExchange */
} Fmi2Instance;

static void logger(void *host, AhStatus status, const char *category, const char *message)
{
    Fmi2Instance *fi = host;
    char escaped[2 * AH_LOG_MAX];
    size_t j = 0;
    for (size_t i = 0; message[i] && j + 2 < sizeof escaped; i++) {   /* the host formats: escape % */
        if (message[i] == '%') escaped[j++] = '%';
        escaped[j++] = message[i];
    }
    escaped[j] = 0;
    if (fi->cb.logger) fi->cb.logger(fi->cb.componentEnvironment, fi->in->name, (fmi2Status)status, category, escaped);
}

#define INST(c) (((Fmi2Instance *)(c))->in)
#define CHECK(c) do { if ((c) == NULL) return fmi2Error; } while (0)

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    (void)visible;
    if (functions == NULL) return NULL;
    const char *name = instanceName ? instanceName : "";
    if (fmuGUID == NULL || strcmp(fmuGUID, AH_GUID) != 0) {
        if (functions->logger) functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError",
                                                 "fmi2Instantiate: wrong GUID (not this FMU's model description)");
        return NULL;
    }
    Fmi2Instance *fi = calloc(1, sizeof *fi);
    if (fi == NULL) return NULL;
    fi->cb = *functions;
    fi->me = fmuType == fmi2ModelExchange;
    fi->in = ah_new(name, logger, fi, loggingOn, 2);
    if (fi->in == NULL) { free(fi); return NULL; }
    fi->in->model_exchange = fi->me;
    if (ah_load_field(fi->in, fmuResourceLocation, 1) != 0) {   /* logged */
        ah_free(fi->in);
        free(fi);
        return NULL;
    }
    return fi;
}

void fmi2FreeInstance(fmi2Component c)
{
    if (c == NULL) return;
    ah_free(INST(c));
    free(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[])
{
    CHECK(c); (void)n; (void)categories;
    INST(c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    CHECK(c); (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi2Status)ah_setup_start(INST(c), startTime);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    CHECK(c);
    return (fmi2Status)ah_enter_initialisation(INST(c), INST(c)->s.start_time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) { CHECK(c); return (fmi2Status)ah_exit_initialisation(INST(c)); }
fmi2Status fmi2Terminate(fmi2Component c) { CHECK(c); return (fmi2Status)ah_terminate(INST(c)); }
fmi2Status fmi2Reset(fmi2Component c) { CHECK(c); return (fmi2Status)ah_reset(INST(c)); }

/* n values and their references given (a host passing NULL arrays is refused, logged) */
#define ARRAYS(c, what, n, a, b) do { if ((n) && ((a) == NULL || (b) == NULL)) \
    return (fmi2Status)ah_refuse(INST(c), what, "NULL value references or values"); } while (0)

static fmi2Status set_values(fmi2Component c, const fmi2ValueReference vr[], size_t n, int type, const double *v)
{
    AhStatus worst = AH_OK;
    for (size_t i = 0; i < n; i++) {
        AhStatus st = ah_set(INST(c), vr[i], type, v[i]);
        if (st > worst) worst = st;
    }
    return (fmi2Status)worst;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real value[])
{
    CHECK(c);
    ARRAYS(c, "getReal", n, vr, value);
    return (fmi2Status)ah_get_values(INST(c), vr, n, AH_TYPE_REAL, value);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer value[])
{
    CHECK(c);
    ARRAYS(c, "getInteger", n, vr, value);
    AhStatus worst = AH_OK;
    for (size_t i = 0; i < n; i++) {
        double x;
        AhStatus st = ah_get_values(INST(c), &vr[i], 1, AH_TYPE_INTEGER, &x);
        value[i] = ah_to_int(x);
        if (st > worst) worst = st;
    }
    return (fmi2Status)worst;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[])
{
    CHECK(c);
    ARRAYS(c, "getBoolean", n, vr, value);
    AhStatus worst = AH_OK;
    for (size_t i = 0; i < n; i++) {
        double x;
        AhStatus st = ah_get_values(INST(c), &vr[i], 1, AH_TYPE_BOOLEAN, &x);
        value[i] = x != 0.0;
        if (st > worst) worst = st;
    }
    return (fmi2Status)worst;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[])
{
    CHECK(c);
    ARRAYS(c, "getString", n, vr, value);
    for (size_t i = 0; i < n; i++) value[i] = "";
    return (fmi2Status)ah_no_strings(INST(c), vr, n, 0);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real value[])
{
    CHECK(c);
    ARRAYS(c, "setReal", n, vr, value);
    return set_values(c, vr, n, AH_TYPE_REAL, value);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer value[])
{
    CHECK(c);
    ARRAYS(c, "setInteger", n, vr, value);
    fmi2Status worst = fmi2OK;
    for (size_t i = 0; i < n; i++) {
        double x = value[i];
        fmi2Status st = set_values(c, &vr[i], 1, AH_TYPE_INTEGER, &x);
        if (st > worst) worst = st;
    }
    return worst;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[])
{
    CHECK(c);
    ARRAYS(c, "setBoolean", n, vr, value);
    fmi2Status worst = fmi2OK;
    for (size_t i = 0; i < n; i++) {
        double x = value[i] ? 1.0 : 0.0;
        fmi2Status st = set_values(c, &vr[i], 1, AH_TYPE_BOOLEAN, &x);
        if (st > worst) worst = st;
    }
    return worst;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[])
{
    CHECK(c);
    ARRAYS(c, "setString", n, vr, value);
    return (fmi2Status)ah_no_strings(INST(c), vr, n, 1);
}

/* ------------------------------------------------------------------ FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state)
{ CHECK(c); return (fmi2Status)ah_state_get(INST(c), state); }

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state)
{ CHECK(c); return (fmi2Status)ah_state_set(INST(c), state); }

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state)
{ CHECK(c); return (fmi2Status)ah_state_free(INST(c), state); }

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size)
{ CHECK(c); return (fmi2Status)ah_state_size(INST(c), state, size); }

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size)
{ CHECK(c); return (fmi2Status)ah_state_serialise(INST(c), state, (unsigned char *)bytes, size); }

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state)
{ CHECK(c); return (fmi2Status)ah_state_deserialise(INST(c), (const unsigned char *)bytes, size, state); }

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    CHECK(c);
    return (fmi2Status)ah_directional_derivative(INST(c), vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown,
                                                 dvUnknown);
}

/* ------------------------------------------------------------------ CoSimulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    CHECK(c); (void)vr; (void)n; (void)order; (void)value;
    ah_log(INST(c), AH_ERROR, "%s: the inputs are held over a step (canInterpolateInputs = false)", INST(c)->name);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[])
{
    CHECK(c); (void)vr; (void)n; (void)order; (void)value;
    ah_log(INST(c), AH_ERROR, "%s: output derivatives are not provided", INST(c)->name);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    CHECK(c); (void)noSetFMUStatePriorToCurrentPoint;
    if (((Fmi2Instance *)c)->me) {
        ah_log(INST(c), AH_ERROR, "%s: fmi2DoStep on a ModelExchange instance", INST(c)->name);
        return fmi2Error;
    }
    return (fmi2Status)ah_do_step(INST(c), currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{ CHECK(c); return (fmi2Status)ah_refuse(INST(c), "cancelStep", "the FMU steps synchronously: no step to cancel"); }

static fmi2Status no_status(fmi2Component c)
{
    ah_log(INST(c), AH_ERROR, "%s: the FMU steps synchronously: no status to ask for", INST(c)->name);
    return fmi2Discard;
}
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{ CHECK(c); (void)s; (void)value; return no_status(c); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    CHECK(c);
    if (s == fmi2LastSuccessfulTime && value != NULL) { *value = INST(c)->s.time; return fmi2OK; }
    return no_status(c);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{ CHECK(c); (void)s; (void)value; return no_status(c); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{ CHECK(c); (void)s; (void)value; return no_status(c); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{ CHECK(c); (void)s; (void)value; return no_status(c); }

/* ------------------------------------------------------------------ ModelExchange */
#define ME_ONLY(c) do { CHECK(c); } while (0)
fmi2Status fmi2EnterEventMode(fmi2Component c) { ME_ONLY(c); return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    ME_ONLY(c);
    if (info == NULL) return (fmi2Status)ah_refuse(INST(c), "newDiscreteStates", "the event info is NULL");
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { ME_ONLY(c); return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    ME_ONLY(c); (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return (fmi2Status)ah_refuse(INST(c), "completedIntegratorStep", "NULL result pointers");
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) { ME_ONLY(c); return (fmi2Status)ah_me_set_time(INST(c), time); }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{ ME_ONLY(c); return (fmi2Status)ah_me_set_states(INST(c), x, nx); }
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{ ME_ONLY(c); return (fmi2Status)ah_me_get_derivatives(INST(c), derivatives, nx); }
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    ME_ONLY(c); (void)eventIndicators;
    return ni == 0 ? fmi2OK : (fmi2Status)ah_refuse(INST(c), "getEventIndicators", "the model has no event indicators");
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{ ME_ONLY(c); return (fmi2Status)ah_me_get_states(INST(c), x, nx); }
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{ ME_ONLY(c); return (fmi2Status)ah_me_get_nominals(INST(c), x_nominal, nx); }
