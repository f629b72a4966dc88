/*
 * fmi2_me.c - FMI 2.0 model exchange for SeaPlantME, over the FMI 3.0 plumbing.
 *
 * The FMI 2.0 and FMI 3.0 model-exchange state machines are the same for what
 * this FMU does (instantiated -> initialization -> event <-> continuous-time ->
 * terminated), so each fmi2 function here converts its arguments and calls the
 * fmi3 function of fmi3_common.c / fmi3_me.c, compiled into the same binary with
 * FMI3_Export defined empty (hidden: the binary exports the FMI 2.0 API only).
 * Messages name the fmi3 function that refused a call.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3_common.h"
#include "sea_plant_me_hooks.h"

/* The FMI 3.0 logger of an FMI 2.0 instance: its environment is the instance. */
static void bridge_logger(fmi3InstanceEnvironment environment, fmi3Status status,
                          fmi3String category, fmi3String message)
{
    const Instance3 *inst = (const Instance3 *)environment;
    if (inst->base.callbacks.logger == NULL) {
        return;
    }
    /* the message is passed as the logger's format: '%' doubled for hosts that format it */
    {
        char escaped[2048];
        size_t i, j;
        for (i = 0, j = 0; message[i] != '\0' && j + 2 < sizeof escaped; i++) {
            if (message[i] == '%') {
                escaped[j++] = '%';
            }
            escaped[j++] = message[i];
        }
        escaped[j] = '\0';
        inst->base.callbacks.logger(inst->base.callbacks.componentEnvironment,
                                    inst->base.instance_name, (fmi2Status)status, category,
                                    escaped);
    }
}

static void log_fmi2(const fmi2CallbackFunctions *functions, fmi2String name, const char *text)
{
    if (functions != NULL && functions->logger != NULL) {
        functions->logger(functions->componentEnvironment, name ? name : "(NULL)", fmi2Error,
                          "logStatusError", text);
    }
}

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
    return (fmi2Status)fmi3SetDebugLogging(c, loggingOn != 0, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Instance3 *inst;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL) {
        return NULL;
    }
    if (fmuType != fmi2ModelExchange) {
        log_fmi2(functions, instanceName, MODEL_IDENTIFIER_STRING " is model exchange only "
                 "(the co-simulation plant is SeaPlant)");
        return NULL;
    }
    /* a temporary instance for the messages of fmi3_new_instance */
    {
        Instance3 tmp;
        memset(&tmp, 0, sizeof tmp);
        tmp.base.callbacks = *functions;
        tmp.base.instance_name = (char *)(instanceName ? instanceName : "(NULL)");
        inst = fmi3_new_instance(instanceName, fmuGUID, loggingOn != 0, &tmp, bridge_logger, 1);
    }
    if (inst == NULL) {
        return NULL;
    }
    inst->base.callbacks = *functions;
    inst->environment = inst;
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    fmi3FreeInstance(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime)
{
    ModelInstance *comp = (ModelInstance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    if (fmi3_check_phase(c, "fmi2SetupExperiment", IN(PHASE_INSTANTIATED)) != fmi3OK) {
        return fmi2Error;
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        return (fmi2Status)fmi3_fail(comp, "fmi2SetupExperiment: stopTime %g s is before "
                                     "startTime %g s", stopTime, startTime);
    }
    comp->s.t0 = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi2EnterInitializationMode", IN(PHASE_INSTANTIATED)) != fmi3OK) {
        return fmi2Error;
    }
    return (fmi2Status)fmi3EnterInitializationMode(c, fmi3False, 0.0, comp->s.t0, fmi3False,
                                                   0.0);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    return (fmi2Status)fmi3ExitInitializationMode(c);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    return (fmi2Status)fmi3Terminate(c);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    return (fmi2Status)fmi3Reset(c);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    return (fmi2Status)fmi3GetFloat64(c, vr, nvr, value, nvr);
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    return (fmi2Status)fmi3GetInt32(c, vr, nvr, value, nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    fmi3Status status;
    fmi3Boolean *tmp;
    if (nvr == 0) {
        return (fmi2Status)fmi3GetBoolean(c, vr, 0, NULL, 0);
    }
    tmp = (fmi3Boolean *)calloc(nvr, sizeof *tmp);
    if (tmp == NULL) {
        return (fmi2Status)fmi3_fail(comp, "fmi2GetBoolean: out of memory");
    }
    status = fmi3GetBoolean(c, vr, nvr, tmp, nvr);
    for (i = 0; status == fmi3OK && value != NULL && i < nvr; i++) {
        value[i] = tmp[i] ? fmi2True : fmi2False;
    }
    free(tmp);
    return (fmi2Status)status;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    return (fmi2Status)fmi3GetString(c, vr, nvr, value, nvr);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    return (fmi2Status)fmi3SetFloat64(c, vr, nvr, value, nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    return (fmi2Status)fmi3SetInt32(c, vr, nvr, value, nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    fmi3Status status;
    fmi3Boolean *tmp;
    if (nvr == 0 || value == NULL) {
        return (fmi2Status)fmi3SetBoolean(c, vr, nvr, NULL, nvr);
    }
    tmp = (fmi3Boolean *)calloc(nvr, sizeof *tmp);
    if (tmp == NULL) {
        return (fmi2Status)fmi3_fail(comp, "fmi2SetBoolean: out of memory");
    }
    for (i = 0; i < nvr; i++) {
        tmp[i] = value[i] != fmi2False;
    }
    status = fmi3SetBoolean(c, vr, nvr, tmp, nvr);
    free(tmp);
    return (fmi2Status)status;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    return (fmi2Status)fmi3SetString(c, vr, nvr, value, nvr);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return (fmi2Status)fmi3GetFMUState(c, FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    return (fmi2Status)fmi3SetFMUState(c, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    return (fmi2Status)fmi3FreeFMUState(c, FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    return (fmi2Status)fmi3SerializedFMUStateSize(c, FMUstate, size);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    return (fmi2Status)fmi3SerializeFMUState(c, FMUstate, (fmi3Byte *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    return (fmi2Status)fmi3DeserializeFMUState(c, (const fmi3Byte *)serializedState, size,
                                               FMUstate);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    return (fmi2Status)fmi3GetDirectionalDerivative(c, vUnknown_ref, nUnknown, vKnown_ref,
                                                    nKnown, dvKnown, nKnown, dvUnknown,
                                                    nUnknown);
}

/* ------------------------------------------------------------------ model exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    return (fmi2Status)fmi3EnterEventMode(c);
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    fmi3Boolean need = fmi3False, terminate = fmi3False, nominals = fmi3False;
    fmi3Boolean values = fmi3False, defined = fmi3False;
    fmi3Float64 next = 0.0;
    fmi3Status status;
    if (eventInfo == NULL) {
        if (fmi3_check_phase(c, "fmi2NewDiscreteStates", IN(PHASE3_EVENT)) != fmi3OK) {
            return fmi2Error;
        }
        return (fmi2Status)fmi3_fail((ModelInstance *)c, "fmi2NewDiscreteStates: eventInfo "
                                     "is NULL");
    }
    status = fmi3UpdateDiscreteStates(c, &need, &terminate, &nominals, &values, &defined,
                                      &next);
    eventInfo->newDiscreteStatesNeeded = need ? fmi2True : fmi2False;
    eventInfo->terminateSimulation = terminate ? fmi2True : fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = nominals ? fmi2True : fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = values ? fmi2True : fmi2False;
    eventInfo->nextEventTimeDefined = defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = next;
    return (fmi2Status)status;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return (fmi2Status)fmi3EnterContinuousTimeMode(c);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c,
                                       fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation)
{
    fmi3Boolean event = fmi3False, terminate = fmi3False;
    fmi3Status status = fmi3CompletedIntegratorStep(c, noSetFMUStatePriorToCurrentPoint != 0,
                                                    &event, &terminate);
    if (enterEventMode != NULL) {
        *enterEventMode = event ? fmi2True : fmi2False;
    }
    if (terminateSimulation != NULL) {
        *terminateSimulation = terminate ? fmi2True : fmi2False;
    }
    return (fmi2Status)status;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    return (fmi2Status)fmi3SetTime(c, time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    return (fmi2Status)fmi3SetContinuousStates(c, x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    return (fmi2Status)fmi3GetContinuousStateDerivatives(c, derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    return (fmi2Status)fmi3GetEventIndicators(c, eventIndicators, ni);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    return (fmi2Status)fmi3GetContinuousStates(c, x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    return (fmi2Status)fmi3GetNominalsOfContinuousStates(c, x_nominal, nx);
}
