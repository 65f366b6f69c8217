/* FMI 3.0 glue (CoSimulation, and ModelExchange for the plant) over ah_fmu.c (hand-written).
 * The variables are those of the FMI 2.0 FMU (Float64, Int32, Boolean) plus "time" at
 * value reference AH_NV. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "ah_fmu.h"
#include "ah_directional.h"

typedef struct {
    AhInstance *in;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int me;
} Fmi3Instance;

static void logger(void *host, AhStatus status, const char *category, const char *message)
{
    Fmi3Instance *fi = host;
    if (fi->log) fi->log(fi->env, (fmi3Status)status, category, message);
}

#define INST(c) (((Fmi3Instance *)(c))->in)
#define CHECK(c) do { if ((c) == NULL) return fmi3Error; } while (0)

const char *fmi3GetVersion(void) { return fmi3Version; }

static fmi3Instance instantiate(fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment env, fmi3LogMessageCallback log, int me)
{
    name = name ? name : "";
    if (token == NULL || strcmp(token, AH_GUID) != 0) {
        if (log) log(env, fmi3Error, "logStatusError", "fmi3Instantiate: wrong instantiationToken");
        return NULL;
    }
    Fmi3Instance *fi = calloc(1, sizeof *fi);
    if (fi == NULL) return NULL;
    fi->env = env;
    fi->log = log;
    fi->me = me;
    fi->in = ah_new(name, logger, fi, loggingOn, 3);
    if (fi->in == NULL) { free(fi); return NULL; }
    fi->in->model_exchange = fi->me;
    if (ah_load_field(fi->in, resources, 0) != 0) {   /* logged */
        ah_free(fi->in);
        free(fi);
        return NULL;
    }
    return fi;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)visible;
    return instantiate(instanceName, instantiationToken, resourcePath, loggingOn, instanceEnvironment, logMessage, 1);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)visible; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    return instantiate(instanceName, instantiationToken, resourcePath, loggingOn, instanceEnvironment, logMessage, 0);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "no scheduled execution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance c)
{
    if (c == NULL) return;
    ah_free(INST(c));
    free(c);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t n, const fmi3String categories[])
{
    CHECK(c); (void)n; (void)categories;
    INST(c)->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    CHECK(c); (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi3Status)ah_enter_initialisation(INST(c), startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) { CHECK(c); return (fmi3Status)ah_exit_initialisation(INST(c)); }
fmi3Status fmi3EnterEventMode(fmi3Instance c) { CHECK(c); return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance c) { CHECK(c); return (fmi3Status)ah_terminate(INST(c)); }
fmi3Status fmi3Reset(fmi3Instance c) { CHECK(c); return (fmi3Status)ah_reset(INST(c)); }

/* ------------------------------------------------------------------ variables */
/* nvr references and as many values (a host passing NULL arrays or nValues != nvr is refused, logged) */
#define ARRAYS(c, what, nvr, nv, a, b) do { \
    if ((nv) != (nvr)) return (fmi3Status)ah_refuse(INST(c), what, "nValues differs from nValueReferences"); \
    if ((nvr) && ((a) == NULL || (b) == NULL)) \
        return (fmi3Status)ah_refuse(INST(c), what, "NULL value references or values"); } while (0)

static fmi3Status set(fmi3Instance c, const fmi3ValueReference vr[], size_t n, int type, const double *v)
{
    AhStatus worst = AH_OK;
    for (size_t i = 0; i < n; i++) {
        AhStatus st = ah_set(INST(c), vr[i], type, v[i]);
        if (st > worst) worst = st;
    }
    return (fmi3Status)worst;
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 values[], size_t nv)
{
    CHECK(c);
    ARRAYS(c, "getFloat64", nvr, nv, vr, values);
    return (fmi3Status)ah_get_values(INST(c), vr, nvr, AH_TYPE_REAL, values);
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 values[],
                          size_t nv)
{
    CHECK(c);
    ARRAYS(c, "setFloat64", nvr, nv, vr, values);
    return set(c, vr, nvr, AH_TYPE_REAL, values);
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Int32 values[], size_t nv)
{
    CHECK(c);
    ARRAYS(c, "getInt32", nvr, nv, vr, values);
    AhStatus worst = AH_OK;
    for (size_t i = 0; i < nvr; i++) {
        double x;
        AhStatus st = ah_get_values(INST(c), &vr[i], 1, AH_TYPE_INTEGER, &x);
        values[i] = ah_to_int(x);
        if (st > worst) worst = st;
    }
    return (fmi3Status)worst;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 values[], size_t nv)
{
    CHECK(c);
    ARRAYS(c, "setInt32", nvr, nv, vr, values);
    fmi3Status worst = fmi3OK;
    for (size_t i = 0; i < nvr; i++) {
        double x = values[i];
        fmi3Status st = set(c, &vr[i], 1, AH_TYPE_INTEGER, &x);
        if (st > worst) worst = st;
    }
    return worst;
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[], size_t nv)
{
    CHECK(c);
    ARRAYS(c, "getBoolean", nvr, nv, vr, values);
    AhStatus worst = AH_OK;
    for (size_t i = 0; i < nvr; i++) {
        double x;
        AhStatus st = ah_get_values(INST(c), &vr[i], 1, AH_TYPE_BOOLEAN, &x);
        values[i] = x != 0.0;
        if (st > worst) worst = st;
    }
    return (fmi3Status)worst;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Boolean values[],
                          size_t nv)
{
    CHECK(c);
    ARRAYS(c, "setBoolean", nvr, nv, vr, values);
    fmi3Status worst = fmi3OK;
    for (size_t i = 0; i < nvr; i++) {
        double x = values[i] ? 1.0 : 0.0;
        fmi3Status st = set(c, &vr[i], 1, AH_TYPE_BOOLEAN, &x);
        if (st > worst) worst = st;
    }
    return worst;
}

static fmi3Status no_such_type(fmi3Instance c, size_t n, const char *type)
{
    CHECK(c);
    if (n == 0) return fmi3OK;
    ah_log(INST(c), AH_ERROR, "%s: the model has no %s variables", INST(c)->name, type);
    return fmi3Error;
}

#define NO_GET(T, CT) fmi3Status fmi3Get##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, CT values[], \
    size_t nv) { (void)vr; (void)values; (void)nv; return no_such_type(c, nvr, #T); }
#define NO_SET(T, CT) fmi3Status fmi3Set##T(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, \
    const CT values[], size_t nv) { (void)vr; (void)values; (void)nv; return no_such_type(c, nvr, #T); }
NO_GET(Float32, fmi3Float32) NO_SET(Float32, fmi3Float32)
NO_GET(Int8, fmi3Int8) NO_SET(Int8, fmi3Int8)
NO_GET(UInt8, fmi3UInt8) NO_SET(UInt8, fmi3UInt8)
NO_GET(Int16, fmi3Int16) NO_SET(Int16, fmi3Int16)
NO_GET(UInt16, fmi3UInt16) NO_SET(UInt16, fmi3UInt16)
NO_GET(UInt32, fmi3UInt32) NO_SET(UInt32, fmi3UInt32)
NO_GET(Int64, fmi3Int64) NO_SET(Int64, fmi3Int64)
NO_GET(UInt64, fmi3UInt64) NO_SET(UInt64, fmi3UInt64)
NO_GET(String, fmi3String) NO_SET(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, size_t sizes[],
                         fmi3Binary values[], size_t nv)
{ (void)vr; (void)sizes; (void)values; (void)nv; return no_such_type(c, nvr, "Binary"); }
fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const size_t sizes[],
                         const fmi3Binary values[], size_t nv)
{ (void)vr; (void)sizes; (void)values; (void)nv; return no_such_type(c, nvr, "Binary"); }
fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
{ (void)vr; (void)values; return no_such_type(c, nvr, "Clock"); }
fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
{ (void)vr; (void)values; return no_such_type(c, nvr, "Clock"); }

static fmi3Status unsupported(fmi3Instance c, const char *what)
{
    CHECK(c);
    ah_log(INST(c), AH_ERROR, "%s: %s is not supported", INST(c)->name, what);
    return fmi3Error;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr, size_t *n)
{ (void)vr; (void)n; return unsupported(c, "fmi3GetNumberOfVariableDependencies (see ModelStructure)"); }
fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent, size_t e1[],
                                       fmi3ValueReference independents[], size_t e2[], fmi3DependencyKind kinds[],
                                       size_t n)
{ (void)dependent; (void)e1; (void)independents; (void)e2; (void)kinds; (void)n;
  return unsupported(c, "fmi3GetVariableDependencies (see ModelStructure)"); }

/* ------------------------------------------------------------------ FMU state */
fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state)
{ CHECK(c); return (fmi3Status)ah_state_get(INST(c), state); }

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state)
{ CHECK(c); return (fmi3Status)ah_state_set(INST(c), state); }

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state)
{ CHECK(c); return (fmi3Status)ah_state_free(INST(c), state); }

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState state, size_t *size)
{ CHECK(c); return (fmi3Status)ah_state_size(INST(c), state, size); }

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState state, fmi3Byte bytes[], size_t size)
{ CHECK(c); return (fmi3Status)ah_state_serialise(INST(c), state, (unsigned char *)bytes, size); }

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte bytes[], size_t size, fmi3FMUState *state)
{ CHECK(c); return (fmi3Status)ah_state_deserialise(INST(c), (const unsigned char *)bytes, size, state); }

/* The seed and the sensitivities of scalar variables: one value per known (unknown). */
static fmi3Status derivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu, const fmi3ValueReference k[],
                             size_t nk, const fmi3Float64 seed[], size_t ns, fmi3Float64 sens[], size_t nsens,
                             int adjoint)
{
    CHECK(c);
    if (ns != (adjoint ? nu : nk) || nsens != (adjoint ? nk : nu)) {
        ah_log(INST(c), AH_ERROR, "%s: %s derivative: %zu seeds and %zu sensitivities for %zu unknowns and %zu "
               "knowns (all variables are scalars)", INST(c)->name, adjoint ? "adjoint" : "directional", ns, nsens,
               nu, nk);
        return fmi3Error;
    }
    return (fmi3Status)(adjoint ? ah_adjoint_derivative : ah_directional_derivative)(INST(c), u, nu, k, nk, seed,
                                                                                     sens);
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                        const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[],
                                        size_t ns, fmi3Float64 sens[], size_t nsens)
{ return derivative(c, u, nu, k, nk, seed, ns, sens, nsens, 0); }
fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference u[], size_t nu,
                                    const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[],
                                    size_t ns, fmi3Float64 sens[], size_t nsens)
{ return derivative(c, u, nu, k, nk, seed, ns, sens, nsens, 1); }

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) { return unsupported(c, "configuration mode"); }
fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) { return unsupported(c, "configuration mode"); }
fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 iv[],
                                  fmi3IntervalQualifier q[])
{ (void)vr; (void)n; (void)iv; (void)q; return unsupported(c, "clocks"); }
fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cnt[],
                                   fmi3UInt64 res[], fmi3IntervalQualifier q[])
{ (void)vr; (void)n; (void)cnt; (void)res; (void)q; return unsupported(c, "clocks"); }
fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3Float64 s[])
{ (void)vr; (void)n; (void)s; return unsupported(c, "clocks"); }
fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, fmi3UInt64 cnt[],
                                fmi3UInt64 res[])
{ (void)vr; (void)n; (void)cnt; (void)res; return unsupported(c, "clocks"); }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 iv[])
{ (void)vr; (void)n; (void)iv; return unsupported(c, "clocks"); }
fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 cnt[],
                                   const fmi3UInt64 res[])
{ (void)vr; (void)n; (void)cnt; (void)res; return unsupported(c, "clocks"); }
fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Float64 s[])
{ (void)vr; (void)n; (void)s; return unsupported(c, "clocks"); }
fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3UInt64 cnt[],
                                const fmi3UInt64 res[])
{ (void)vr; (void)n; (void)cnt; (void)res; return unsupported(c, "clocks"); }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c) { CHECK(c); return fmi3OK; }
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsChanged,
                                    fmi3Boolean *valuesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    CHECK(c);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (nominalsChanged) *nominalsChanged = fmi3False;
    if (valuesChanged) *valuesChanged = fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = fmi3False;
    if (nextEventTime) *nextEventTime = 0.0;
    return fmi3OK;
}

/* ------------------------------------------------------------------ ModelExchange */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { CHECK(c); return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    CHECK(c); (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode == NULL || terminateSimulation == NULL)
        return (fmi3Status)ah_refuse(INST(c), "completedIntegratorStep", "NULL result pointers");
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n)
{
    CHECK(c);
    if (n == NULL) return (fmi3Status)ah_refuse(INST(c), "getNumberOfEventIndicators", "the place for the number is NULL");
    *n = 0;
    return fmi3OK;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 ind[], size_t n)
{
    CHECK(c); (void)ind;
    return n == 0 ? fmi3OK : (fmi3Status)ah_refuse(INST(c), "getEventIndicators", "the model has no event indicators");
}
fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time) { CHECK(c); return (fmi3Status)ah_me_set_time(INST(c), time); }
fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n)
{ CHECK(c); return (fmi3Status)ah_me_set_states(INST(c), x, n); }
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t n)
{ CHECK(c); return (fmi3Status)ah_me_get_derivatives(INST(c), dx, n); }
fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ CHECK(c); return (fmi3Status)ah_me_get_states(INST(c), x, n); }
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n)
{ CHECK(c); return (fmi3Status)ah_me_get_nominals(INST(c), x, n); }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n)
{
    CHECK(c);
    if (n == NULL) return (fmi3Status)ah_refuse(INST(c), "getNumberOfContinuousStates", "the place for the number is NULL");
    *n = AH_N_STATES;
    return fmi3OK;
}

/* ------------------------------------------------------------------ CoSimulation */
fmi3Status fmi3EnterStepMode(fmi3Instance c) { CHECK(c); return fmi3OK; }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t n, const fmi3Int32 o[],
                                    fmi3Float64 v[], size_t nv)
{ (void)vr; (void)n; (void)o; (void)v; (void)nv; return unsupported(c, "fmi3GetOutputDerivatives"); }

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    CHECK(c); (void)noSetFMUStatePriorToCurrentPoint;
    if (((Fmi3Instance *)c)->me) return unsupported(c, "fmi3DoStep on a ModelExchange instance");
    fmi3Status st = (fmi3Status)ah_do_step(INST(c), currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = INST(c)->s.time;
    return st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference, fmi3Float64 activationTime)
{ (void)clockReference; (void)activationTime; return unsupported(c, "scheduled execution"); }
