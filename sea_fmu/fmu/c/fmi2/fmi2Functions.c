/*
 * fmi2Functions.c - the FMI 2.0 API (co-simulation and model exchange) over the
 * version-neutral core (core/fmu_core.h): every function converts its arguments
 * and calls the core with its own name, so messages name the fmi2 function the
 * host called. The functions that are the same call in FMI 3.0 are written once
 * for both in core/fmu_forwarders.h; here is what FMI 2.0 does its own way. The
 * binary exports the functions of the interfaces the FMU has (FMU_COSIMULATION,
 * FMU_MODEL_EXCHANGE of model_config.h), as FMI 2.0 asks.
 */
#include <stddef.h>

#include "fmu_core.h"
#include "fmi2Functions.h"

#define FMI_VERSION 2
#include "fmu_forwarders.h"  /* fmi_status() and the functions shared with FMI 3.0 */

static const FmuApi API = {
    "GUID", "fmi2Reset", "fmi2SetFMUstate", "fmi2FreeInstance", "fmi2SerializedFMUstateSize",
    "fmi2ExitInitializationMode", "step mode (stepComplete)",
    {"Real", "Integer", "Boolean", "String"}, "the vr array", "the value array", 0};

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
                                            fmi_status(status), category, escaped);
}

/* ------------------------------------------------------------------ common functions */

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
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

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance;
    return fmi_status(fmu_setup_experiment(c, "fmi2SetupExperiment", startTime,
                                        stopTimeDefined != fmi2False, stopTime));
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    return fmi_status(fmu_enter_initialization(c, "fmi2EnterInitializationMode"));
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown;
    (void)dvKnown; (void)dvUnknown;
    return fmi_status(fmu_not_provided(c, "fmi2GetDirectionalDerivative",
                                    "providesDirectionalDerivative is false"));
}

#if FMU_COSIMULATION
/* ------------------------------------------------------------------ co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return fmi_status(fmu_not_provided(c, "fmi2SetRealInputDerivatives",
                                    "canInterpolateInputs is false"));
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return fmi_status(fmu_not_provided(c, "fmi2GetRealOutputDerivatives",
                                    "maxOutputDerivativeOrder is 0"));
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    double reached;
    (void)noSetFMUStatePriorToCurrentPoint;
    return fmi_status(fmu_do_step(c, "fmi2DoStep", currentCommunicationPoint,
                               communicationStepSize, &reached));
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return fmi_status(fmu_not_provided(c, "fmi2CancelStep", "fmi2DoStep is synchronous, there "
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
        return fmi_status(fmu_last_successful_time(c, "fmi2GetRealStatus", value));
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

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    FmuEventInfo info = {0, 0, 0, 0, 0, 0.0};
    FmuStatus status;
    if (eventInfo == NULL) {
        return fmi_status(fmu_refuse_null(c, "fmi2NewDiscreteStates", FMU_IN(PHASE_EVENT),
                                       "eventInfo"));
    }
    status = fmu_update_discrete_states(c, "fmi2NewDiscreteStates", &info);
    eventInfo->newDiscreteStatesNeeded = info.need_update ? fmi2True : fmi2False;
    eventInfo->terminateSimulation = info.terminate ? fmi2True : fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = info.nominals_changed ? fmi2True : fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = info.values_changed ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = info.next_time_defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = info.next_time;
    return fmi_status(status);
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
    return fmi_status(status);
}
#endif
