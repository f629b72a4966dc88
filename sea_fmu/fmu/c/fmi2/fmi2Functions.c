/*
 * fmi2Functions.c - the FMI 2.0 API (co-simulation and model exchange) over the
 * version-neutral core (core/fmu_core.h): every function converts its arguments
 * and calls the core with its own name, so messages name the fmi2 function the
 * host called. The binary exports the functions of the interfaces the FMU has
 * (FMU_COSIMULATION, FMU_MODEL_EXCHANGE of model_config.h), as FMI 2.0 asks.
 */
#include <stddef.h>

#include "fmu_core.h"
#include "fmi2Functions.h"

static const FmuApi API = {
    "GUID", "fmi2Reset", "fmi2SetFMUstate", "fmi2FreeInstance", "fmi2SerializedFMUstateSize",
    "fmi2ExitInitializationMode", "step mode (stepComplete)",
    {"Real", "Integer", "Boolean", "String"}, "the vr array", "the value array", 0};

static fmi2Status status2(FmuStatus status)
{
    static const fmi2Status map[] = {fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal};
    return map[status];
}

/* The message is passed as the logger's format: '%' doubled for hosts that format it. */
static void logger2(const ModelInstance *comp, FmuStatus status, const char *category,
                    const char *message)
{
    char escaped[2048];
    size_t i, j;
    if (comp->host_logger == NULL) {
        return;
    }
    for (i = 0, j = 0; message[i] != '\0' && j + 2 < sizeof escaped; i++) {
        if (message[i] == '%') {
            escaped[j++] = '%';
        }
        escaped[j++] = message[i];
    }
    escaped[j] = '\0';
    ((fmi2CallbackLogger)comp->host_logger)(comp->host_env, comp->instance_name,
                                            status2(status), category, escaped);
}

#define BOOLEANS(p) ((FmuBooleans){(void *)(p), sizeof(fmi2Boolean)})

/* ------------------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    return status2(fmu_set_debug_logging(c, "fmi2SetDebugLogging", loggingOn != fmi2False,
                                         nCategories, categories));
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    (void)fmuResourceLocation; (void)visible;
    if (functions == NULL) {
        return NULL;  /* nothing to log with */
    }
    return fmu_instantiate(&API, fmuType == fmi2ModelExchange ? KIND_MODEL_EXCHANGE
                                                              : KIND_COSIMULATION,
                           "fmi2Instantiate", instanceName, fmuGUID, loggingOn != fmi2False,
                           functions->componentEnvironment, (FmuHostFunction)functions->logger,
                           logger2, fmuType == fmi2ModelExchange || fmuType == fmi2CoSimulation
                                        ? NULL : "fmuType is not fmi2ModelExchange or "
                                                 "fmi2CoSimulation");
}

void fmi2FreeInstance(fmi2Component c)
{
    fmu_free_instance(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance;
    return status2(fmu_setup_experiment(c, "fmi2SetupExperiment", startTime,
                                        stopTimeDefined != fmi2False, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return status2(fmu_enter_initialization(c, "fmi2EnterInitializationMode"));
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return status2(fmu_exit_initialization(c, "fmi2ExitInitializationMode"));
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    return status2(fmu_terminate(c, "fmi2Terminate"));
}

fmi2Status fmi2Reset(fmi2Component c)
{
    return status2(fmu_reset(c, "fmi2Reset"));
}

/* ------------------------------------------------------------------ get / set */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    return status2(fmu_get_real(c, "fmi2GetReal", vr, nvr, value, nvr));
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    return status2(fmu_get_integer(c, "fmi2GetInteger", vr, nvr, value, nvr));
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    return status2(fmu_get_boolean(c, "fmi2GetBoolean", vr, nvr, BOOLEANS(value), nvr));
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    return status2(fmu_get_string(c, "fmi2GetString", vr, nvr, value, nvr));
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    return status2(fmu_set_real(c, "fmi2SetReal", vr, nvr, value, nvr));
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    return status2(fmu_set_integer(c, "fmi2SetInteger", vr, nvr, value, nvr));
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    return status2(fmu_set_boolean(c, "fmi2SetBoolean", vr, nvr, BOOLEANS(value), nvr));
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    return status2(fmu_set_string(c, "fmi2SetString", vr, nvr, value, nvr));
}

/* ------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return status2(fmu_get_state(c, "fmi2GetFMUstate", FMUstate));
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    return status2(fmu_set_state(c, "fmi2SetFMUstate", FMUstate));
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return status2(fmu_free_state(c, "fmi2FreeFMUstate", FMUstate));
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    return status2(fmu_serialized_size(c, "fmi2SerializedFMUstateSize", FMUstate, size));
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    return status2(fmu_serialize(c, "fmi2SerializeFMUstate", FMUstate, serializedState,
                                 size));
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    return status2(fmu_deserialize(c, "fmi2DeSerializeFMUstate", serializedState, size,
                                   FMUstate));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown;
    (void)dvKnown; (void)dvUnknown;
    return status2(fmu_not_provided(c, "fmi2GetDirectionalDerivative",
                                    "providesDirectionalDerivative is false"));
}

#if FMU_COSIMULATION
/* ------------------------------------------------------------------ co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return status2(fmu_not_provided(c, "fmi2SetRealInputDerivatives",
                                    "canInterpolateInputs is false"));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return status2(fmu_not_provided(c, "fmi2GetRealOutputDerivatives",
                                    "maxOutputDerivativeOrder is 0"));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    double reached;
    (void)noSetFMUStatePriorToCurrentPoint;
    return status2(fmu_do_step(c, "fmi2DoStep", currentCommunicationPoint,
                               communicationStepSize, &reached));
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return status2(fmu_not_provided(c, "fmi2CancelStep", "fmi2DoStep is synchronous, there "
                                    "is no step in progress to cancel"));
}

/* No asynchronous step: only fmi2LastSuccessfulTime and fmi2Terminated are known. */
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    return fmu_check_status_query(c, "fmi2GetStatus", value) == FMU_OK ? fmi2Discard
                                                                        : fmi2Error;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (s == fmi2LastSuccessfulTime) {
        return status2(fmu_last_successful_time(c, "fmi2GetRealStatus", value));
    }
    return fmu_check_status_query(c, "fmi2GetRealStatus", value) == FMU_OK ? fmi2Discard
                                                                            : fmi2Error;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    return fmu_check_status_query(c, "fmi2GetIntegerStatus", value) == FMU_OK ? fmi2Discard
                                                                               : fmi2Error;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (fmu_check_status_query(c, "fmi2GetBooleanStatus", value) != FMU_OK) {
        return fmi2Error;
    }
    if (s != fmi2Terminated) {
        return fmi2Discard;
    }
    *value = fmi2False;  /* the FMU never asks to stop */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    return fmu_check_status_query(c, "fmi2GetStringStatus", value) == FMU_OK ? fmi2Discard
                                                                              : fmi2Error;
}

#endif

#if FMU_MODEL_EXCHANGE
/* ------------------------------------------------------------------ model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    return status2(fmu_enter_event_mode(c, "fmi2EnterEventMode"));
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    FmuEventInfo info = {0, 0, 0, 0, 0, 0.0};
    FmuStatus status;
    if (eventInfo == NULL) {
        return status2(fmu_refuse_null(c, "fmi2NewDiscreteStates", FMU_IN(PHASE_EVENT),
                                       "eventInfo"));
    }
    status = fmu_update_discrete_states(c, "fmi2NewDiscreteStates", &info);
    eventInfo->newDiscreteStatesNeeded = info.need_update ? fmi2True : fmi2False;
    eventInfo->terminateSimulation = info.terminate ? fmi2True : fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = info.nominals_changed ? fmi2True : fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = info.values_changed ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = info.next_time_defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = info.next_time;
    return status2(status);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return status2(fmu_enter_continuous_time_mode(c, "fmi2EnterContinuousTimeMode"));
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    int event = 0, terminate = 0;
    FmuStatus status = fmu_completed_integrator_step(c, "fmi2CompletedIntegratorStep", &event,
                                                     &terminate);
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode != NULL) {
        *enterEventMode = event ? fmi2True : fmi2False;
    }
    if (terminateSimulation != NULL) {
        *terminateSimulation = terminate ? fmi2True : fmi2False;
    }
    return status2(status);
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    return status2(fmu_set_time(c, "fmi2SetTime", time));
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    return status2(fmu_set_states(c, "fmi2SetContinuousStates", x, nx));
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    return status2(fmu_get_derivatives(c, "fmi2GetDerivatives", derivatives, nx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    return status2(fmu_get_indicators(c, "fmi2GetEventIndicators", eventIndicators, ni));
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    return status2(fmu_get_states(c, "fmi2GetContinuousStates", x, nx));
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    return status2(fmu_get_nominals(c, "fmi2GetNominalsOfContinuousStates", x_nominal, nx));
}
#endif
