/*
 * fmi3_cs.c - FMI 3.0 co-simulation around the unchanged FMI 2.0 glue hooks.
 *
 * fmi3DoStep does what fmi2DoStep of native_src/fmi2_cs.c does, with the same
 * rules and tolerances: the communication point must be the FMU's time
 * t_base + n h (an integer step count, never t += h), a sampled model (the
 * controller, model_sample_time > 0) accepts only h = m Ts for a whole m >= 1,
 * non-finite inputs are refused by name, and a refused step leaves the model as
 * it was. So the FMI 3.0 FMU gives the same trajectories as the FMI 2.0 FMU,
 * bit for bit, for the same calls.
 *
 * What FMI 3.0 offers and these FMUs use or not:
 * - no event mode (hasEventMode false; eventModeUsed = true is refused), no
 *   early return (earlyReturn is always false, mightReturnEarlyFromDoStep and
 *   canReturnEarlyAfterIntermediateUpdate false), no intermediate update, no
 *   clocks: the controller's sample period is fixedInternalStepSize (the
 *   default Ts) and every step must be a whole number of samples, the FMI 2.0
 *   semantics unchanged.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmi3_common.h"

#define TIME_STEP_FRACTION 1e-6
#define TIME_RTOL 1e-9
#define STEP_RTOL 1e-9
#define MAX_SAMPLES 100000

int fmi3_model_check_state(InstanceState *s, char *msg, size_t size)
{
    return model_check_state(s, msg, size);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance3 *inst;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)intermediateUpdate;
    inst = fmi3_new_instance(instanceName, instantiationToken, loggingOn, instanceEnvironment,
                             logMessage, 0);
    if (inst == NULL) {
        return NULL;
    }
    if (eventModeUsed || nRequiredIntermediateVariables > 0) {
        log_message(&inst->base, fmi2Error, "fmi3InstantiateCoSimulation: %s",
                    eventModeUsed ? "eventModeUsed = true, but hasEventMode is false"
                                  : "intermediate variables were required, but "
                                    "providesIntermediateUpdate is false");
        fmi3FreeInstance(inst);
        return NULL;
    }
    return inst;
}

fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   MODEL_IDENTIFIER_STRING " supports co-simulation only (the plant as model "
                   "exchange is SeaPlantME)");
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
    comp->s.t_base = comp->s.t0;
    comp->s.n = 0;
    comp->s.h = model_sample_time(&comp->s);
    comp->s.phase = PHASE_STEP_COMPLETE;  /* eventModeUsed is false: step mode */
    model_refresh(comp);
    return fmi3OK;
}

static fmi3Status no_event_mode(fmi3Instance c, const char *function)
{
    if (fmi3_check_phase(c, function, ANY_PHASE3) != fmi3OK) {
        return fmi3Error;
    }
    return fmi3_fail((ModelInstance *)c, "%s: hasEventMode is false: the co-simulation FMU "
                     "has no event mode", function);
}

fmi3Status fmi3EnterEventMode(fmi3Instance c)
{
    return no_event_mode(c, "fmi3EnterEventMode");
}

fmi3Status fmi3EnterStepMode(fmi3Instance c)
{
    return no_event_mode(c, "fmi3EnterStepMode");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance c)
{
    return no_event_mode(c, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    (void)discreteStatesNeedUpdate; (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged; (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined; (void)nextEventTime;
    return no_event_mode(c, "fmi3UpdateDiscreteStates");
}

/* ------------------------------------------------------------------ model exchange: none */

static fmi3Status no_model_exchange(fmi3Instance c, const char *function)
{
    if (fmi3_check_phase(c, function, ANY_PHASE3) != fmi3OK) {
        return fmi3Error;
    }
    return fmi3_fail((ModelInstance *)c, "%s: %s is a co-simulation FMU (no model exchange)",
                     function, MODEL_IDENTIFIER_STRING);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c)
{
    return no_model_exchange(c, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return no_model_exchange(c, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 time)
{
    (void)time;
    return no_model_exchange(c, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t nx)
{
    (void)x; (void)nx;
    return no_model_exchange(c, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[], size_t nx)
{
    (void)dx; (void)nx;
    return no_model_exchange(c, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t nz)
{
    (void)z; (void)nz;
    return no_model_exchange(c, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t nx)
{
    (void)x; (void)nx;
    return no_model_exchange(c, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 nominals[], size_t nx)
{
    (void)nominals; (void)nx;
    return no_model_exchange(c, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nz)
{
    (void)nz;
    return no_model_exchange(c, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nx)
{
    (void)nx;
    return no_model_exchange(c, "fmi3GetNumberOfContinuousStates");
}

/* ------------------------------------------------------------------ co-simulation */

fmi3Status fmi3GetOutputDerivatives(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    if (fmi3_check_phase(c, "fmi3GetOutputDerivatives", ANY_PHASE3) != fmi3OK) {
        return fmi3Error;
    }
    return fmi3_fail((ModelInstance *)c, "maxOutputDerivativeOrder is 0: "
                     "fmi3GetOutputDerivatives is not provided");
}

/* Whole number of samples of `ts` in the step h (1e-9 relative), or 0 with msg. */
static long samples_in_step(double h, double ts, char *msg, size_t size)
{
    char a[40], b[40], q[40];
    double ratio = h / ts, m = nearbyint(ratio);
    if (m >= 1.0 && fabs(ratio - m) <= STEP_RTOL * m && m <= MAX_SAMPLES) {
        return (long)m;
    }
    fmi3_format_double(a, sizeof a, h);
    fmi3_format_double(b, sizeof b, ts);
    fmi3_format_double(q, sizeof q, ratio);
    if (m > MAX_SAMPLES) {
        snprintf(msg, size, "communication step size %s s is %s samples Ts = %s s; at most "
                 "%d samples are allowed per step", a, q, b, MAX_SAMPLES);
    } else {
        snprintf(msg, size, "communication step size %s s is not a whole number of samples "
                 "Ts = %s s (h/Ts = %s); the controller accepts h = m Ts for m = 1, 2, ...",
                 a, b, q);
    }
    return 0;
}

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    ModelInstance *comp = (ModelInstance *)c;
    double t = currentCommunicationPoint, h = communicationStepSize, expected, ts;
    char a[40], b[40], msg[512];
    int vr;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (fmi3_check_phase(c, "fmi3DoStep", IN(PHASE_STEP_COMPLETE)) != fmi3OK) {
        return fmi3Error;
    }
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL
        || lastSuccessfulTime == NULL) {
        return fmi3_fail(comp, "fmi3DoStep: an output argument (eventHandlingNeeded, "
                         "terminateSimulation, earlyReturn, lastSuccessfulTime) is NULL");
    }
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = instance_time(comp);
    if (!(isfinite(h) && h > 0.0)) {
        fmi3_format_double(a, sizeof a, h);
        return fmi3_fail(comp, "communication step size must be finite and > 0, got %s s", a);
    }
    ts = model_sample_time(&comp->s);
    if (ts > 0.0 && samples_in_step(h, ts, msg, sizeof msg) == 0) {
        return fmi3_fail(comp, "%s", msg);
    }
    expected = instance_time(comp);
    if (!(fabs(t - expected) <= TIME_STEP_FRACTION * h + TIME_RTOL * fabs(expected))) {
        fmi3_format_double(a, sizeof a, t);
        fmi3_format_double(b, sizeof b, expected);
        return fmi3_fail(comp, "doStep at currentCommunicationPoint = %s s, but the FMU is at "
                         "t = %s s", a, b);
    }
    for (vr = 0; vr < N_VARIABLES; vr++) {
        if (MODEL_VARIABLES[vr].causality == CAUSALITY_INPUT && !isfinite(comp->s.value[vr])) {
            fmi3_format_double(a, sizeof a, t);
            return fmi3_fail(comp, "doStep at t = %s s rejected: input %s must be finite, "
                             "got %s", a, MODEL_VARIABLES[vr].name,
                             isnan(comp->s.value[vr]) ? "nan" : "inf");
        }
    }
    if (model_do_step(comp, t, h) != fmi2OK) {
        return fmi3_enter_error(comp, "fmi3DoStep");
    }
    if (comp->s.h <= 0.0 || fabs(h - comp->s.h) > STEP_RTOL * comp->s.h) {
        comp->s.t_base = instance_time(comp);
        comp->s.n = 0;
        comp->s.h = h;
    }
    comp->s.n += 1;
    model_refresh(comp);
    *lastSuccessfulTime = instance_time(comp);
    return fmi3OK;
}
