/*
 * fmi3_me.c - FMI 3.0 model exchange for SeaPlantME (with fmi3_common.c).
 *
 * State machine (FMI 3.0, 3.2): instantiated -> initialization mode ->
 * (fmi3ExitInitializationMode) event mode <-> continuous-time mode -> terminated.
 * In event mode fmi3UpdateDiscreteStates sets the spring modes from the states
 * and takes a due sensor sample; it always defines the next time event (the
 * next sensor sample). The host integrates in continuous-time mode with
 * fmi3SetTime, fmi3SetContinuousStates, fmi3GetContinuousStateDerivatives and
 * fmi3GetEventIndicators; a sign change of an indicator is a state event.
 */
#include <math.h>
#include <stdio.h>

#include "fmi3_common.h"
#include "sea_plant_me_hooks.h"

#define MODEL_PHASES (IN(PHASE3_EVENT) | IN(PHASE3_CONTINUOUS) | IN(PHASE_TERMINATED))

int fmi3_model_check_state(InstanceState *s, char *msg, size_t size)
{
    return model_check_state(s, msg, size);
}

fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage)
{
    (void)resourcePath; (void)visible;
    return fmi3_new_instance(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                             logMessage, 1);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)eventModeUsed; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   MODEL_IDENTIFIER_STRING " is model exchange only (the co-simulation plant "
                   "is SeaPlant)");
    }
    return NULL;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3ExitInitializationMode", IN(PHASE_INITIALIZATION)) != fmi3OK) {
        return fmi3Error;
    }
    if (model_initialize(comp) != fmi2OK) {
        return fmi3_enter_error(comp, "fmi3ExitInitializationMode");
    }
    comp->s.phase = PHASE3_EVENT;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3EnterEventMode", IN(PHASE3_CONTINUOUS) | IN(PHASE3_EVENT))
        != fmi3OK) {
        return fmi3Error;
    }
    comp->s.phase = PHASE3_EVENT;
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    ModelInstance *comp = (ModelInstance *)c;
    double next;
    if (fmi3_check_phase(c, "fmi3UpdateDiscreteStates", IN(PHASE3_EVENT)) != fmi3OK) {
        return fmi3Error;
    }
    if (discreteStatesNeedUpdate == NULL || terminateSimulation == NULL
        || nominalsOfContinuousStatesChanged == NULL || valuesOfContinuousStatesChanged == NULL
        || nextEventTimeDefined == NULL || nextEventTime == NULL) {
        return fmi3_fail(comp, "fmi3UpdateDiscreteStates: an output argument is NULL");
    }
    next = me_event_update(&comp->s);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3True;
    *nextEventTime = next;
    return fmi3OK;
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3EnterContinuousTimeMode", IN(PHASE3_EVENT)) != fmi3OK) {
        return fmi3Error;
    }
    comp->s.phase = PHASE3_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    ModelInstance *comp = (ModelInstance *)c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (fmi3_check_phase(c, "fmi3CompletedIntegratorStep", IN(PHASE3_CONTINUOUS)) != fmi3OK) {
        return fmi3Error;
    }
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        return fmi3_fail(comp, "fmi3CompletedIntegratorStep: an output argument is NULL");
    }
    *enterEventMode = fmi3False;  /* no step events: state and time events only */
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    ModelInstance *comp = (ModelInstance *)c;
    char a[40];
    if (fmi3_check_phase(c, "fmi3SetTime", IN(PHASE3_CONTINUOUS) | IN(PHASE3_EVENT))
        != fmi3OK) {
        return fmi3Error;
    }
    if (!isfinite(time)) {
        fmi3_format_double(a, sizeof a, time);
        return fmi3_fail(comp, "fmi3SetTime: the time must be finite, got %s", a);
    }
    comp->s.t_base = time;
    return fmi3OK;
}

static fmi3Status check_n(ModelInstance *comp, const char *function, const void *array,
                          size_t n, size_t expected)
{
    if (array == NULL) {
        return fmi3_fail(comp, "%s: the array is NULL", function);
    }
    if (n != expected) {
        return fmi3_fail(comp, "%s: %lu values, but %s has %lu", function, (unsigned long)n,
                         MODEL_IDENTIFIER_STRING, (unsigned long)expected);
    }
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (fmi3_check_phase(c, "fmi3SetContinuousStates", IN(PHASE3_CONTINUOUS) | IN(PHASE3_EVENT))
            != fmi3OK
        || check_n(comp, "fmi3SetContinuousStates", x, nx, ME_N_STATES) != fmi3OK) {
        return fmi3Error;
    }
    for (i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            return fmi3_fail(comp, "fmi3SetContinuousStates: state %lu is not finite at t = "
                             "%g s", (unsigned long)i, comp->s.t_base);
        }
    }
    me_set_states(&comp->s, x);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3GetContinuousStates", MODEL_PHASES) != fmi3OK
        || check_n(comp, "fmi3GetContinuousStates", x, nx, ME_N_STATES) != fmi3OK) {
        return fmi3Error;
    }
    me_get_states(&comp->s, x);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3GetContinuousStateDerivatives", MODEL_PHASES) != fmi3OK
        || check_n(comp, "fmi3GetContinuousStateDerivatives", dx, nx, ME_N_STATES) != fmi3OK) {
        return fmi3Error;
    }
    me_derivatives(&comp->s, dx);
    return fmi3OK;
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3GetEventIndicators", MODEL_PHASES) != fmi3OK
        || check_n(comp, "fmi3GetEventIndicators", z, nz, ME_N_INDICATORS) != fmi3OK) {
        return fmi3Error;
    }
    me_indicators(&comp->s, z);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3GetNominalsOfContinuousStates", ANY_PHASE3) != fmi3OK
        || check_n(comp, "fmi3GetNominalsOfContinuousStates", nominals, nx, ME_N_STATES)
               != fmi3OK) {
        return fmi3Error;
    }
    me_nominals(nominals);
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nz)
{
    if (fmi3_check_phase(c, "fmi3GetNumberOfEventIndicators", ANY_PHASE3) != fmi3OK
        || nz == NULL) {
        return fmi3Error;
    }
    *nz = ME_N_INDICATORS;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nx)
{
    if (fmi3_check_phase(c, "fmi3GetNumberOfContinuousStates", ANY_PHASE3) != fmi3OK
        || nx == NULL) {
        return fmi3Error;
    }
    *nx = ME_N_STATES;
    return fmi3OK;
}

/* ------------------------------------------------------------------ co-simulation: none */

static fmi3Status no_co_simulation(fmi3Instance c, const char *function)
{
    if (fmi3_check_phase(c, function, ANY_PHASE3) != fmi3OK) {
        return fmi3Error;
    }
    return fmi3_fail((ModelInstance *)c, "%s: %s is a model-exchange FMU (no co-simulation)",
                     function, MODEL_IDENTIFIER_STRING);
}

fmi3Status fmi3EnterStepMode(fmi3Instance c)
{
    return no_co_simulation(c, "fmi3EnterStepMode");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{
    return no_co_simulation(c, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return no_co_simulation(c, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    (void)currentCommunicationPoint; (void)communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint; (void)eventHandlingNeeded;
    (void)terminateSimulation; (void)earlyReturn; (void)lastSuccessfulTime;
    return no_co_simulation(c, "fmi3DoStep");
}
