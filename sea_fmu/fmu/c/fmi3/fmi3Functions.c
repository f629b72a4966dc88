/*
 * fmi3Functions.c - the FMI 3.0 API (co-simulation and model exchange) over the
 * version-neutral core (core/fmu_core.h): every function converts its arguments
 * and calls the core with its own name, so messages name the fmi3 function the
 * host called. Types: Real -> Float64, Integer -> Int32, Boolean -> Boolean,
 * String -> String; the independent variable "time" has the value reference
 * after the table's rows. No event mode in co-simulation, no early return, no
 * intermediate update, no clocks: the controller's sample period is
 * fixedInternalStepSize and every step a whole number of samples, as in FMI 2.0,
 * so the FMI 3.0 FMU gives the FMI 2.0 FMU's trajectories bit for bit. The
 * functions that are the same call in FMI 2.0 are written once for both in
 * core/fmu_forwarders.h; here is what FMI 3.0 does its own way. The binary exports
 * every function of the API, whatever interfaces the FMU has, as FMI 3.0 asks.
 */
#include <stddef.h>

#include "fmu_core.h"
#include "fmi3Functions.h"

#define FMI_VERSION 3
#include "fmu_forwarders.h"  /* fmi_status() and the functions shared with FMI 2.0 */

static const FmuApi API = {
    "instantiationToken", "fmi3Reset", "fmi3SetFMUState", "fmi3FreeInstance",
    "fmi3SerializedFMUStateSize", "fmi3ExitInitializationMode", "step mode",
    {"Float64", "Int32", "Boolean", "String"}, "valueReferences", "values", 1};

static void logger3(const ModelInstance *comp, FmuStatus status, const char *category,
                    const char *message)
{
    if (comp->host_logger != NULL) {
        ((fmi3LogMessageCallback)comp->host_logger)(comp->host_env, fmi_status(status), category,
                                                    message);
    }
}

/* ------------------------------------------------------------------ instantiation */

static fmi3Instance instantiate(const char *fn, FmuKind kind, fmi3String instanceName,
                                fmi3String token, fmi3Boolean loggingOn,
                                fmi3InstanceEnvironment environment,
                                fmi3LogMessageCallback logMessage, const char *refusal)
{
    return fmu_instantiate(&API, kind, fn, instanceName, token, loggingOn, environment,
                           (FmuHostFunction)logMessage, logger3, refusal);
}

fmi3Instance fmi3InstantiateModelExchange(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage)
{
    (void)resourcePath; (void)visible;
    return instantiate("fmi3InstantiateModelExchange", KIND_MODEL_EXCHANGE, instanceName,
                       instantiationToken, loggingOn, instanceEnvironment, logMessage, NULL);
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables; (void)intermediateUpdate;
    return instantiate("fmi3InstantiateCoSimulation", KIND_COSIMULATION, instanceName,
                       instantiationToken, loggingOn, instanceEnvironment, logMessage,
                       eventModeUsed ? "eventModeUsed = true, but hasEventMode is false"
                       : nRequiredIntermediateVariables > 0
                           ? "intermediate variables were required, but "
                             "providesIntermediateUpdate is false"
                           : NULL);
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)resourcePath; (void)visible; (void)clockUpdate; (void)lockPreemption;
    (void)unlockPreemption;
    return instantiate("fmi3InstantiateScheduledExecution", KIND_COSIMULATION, instanceName,
                       instantiationToken, loggingOn, instanceEnvironment, logMessage,
                       "scheduled execution is not supported");
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance;
    return fmi_status(fmu_enter_initialization_at(c, "fmi3EnterInitializationMode", startTime,
                                               stopTimeDefined, stopTime));
}

/* ------------------------------------------------------------------ get / set */

/* Types these FMUs have no variable of: any value reference is unknown. */
#define NO_VARIABLES_OF_TYPE(fname, ctype, qualifier)                                        \
    fmi3Status fname(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,              \
                     qualifier ctype values[], size_t nValues)                              \
    {                                                                                        \
        (void)values; (void)nValues;                                                         \
        return fmi_status(fmu_no_variables_of_type(c, #fname, vr, nvr));                        \
    }

NO_VARIABLES_OF_TYPE(fmi3GetFloat32, fmi3Float32, )
NO_VARIABLES_OF_TYPE(fmi3GetInt8, fmi3Int8, )
NO_VARIABLES_OF_TYPE(fmi3GetUInt8, fmi3UInt8, )
NO_VARIABLES_OF_TYPE(fmi3GetInt16, fmi3Int16, )
NO_VARIABLES_OF_TYPE(fmi3GetUInt16, fmi3UInt16, )
NO_VARIABLES_OF_TYPE(fmi3GetUInt32, fmi3UInt32, )
NO_VARIABLES_OF_TYPE(fmi3GetInt64, fmi3Int64, )
NO_VARIABLES_OF_TYPE(fmi3GetUInt64, fmi3UInt64, )
NO_VARIABLES_OF_TYPE(fmi3SetFloat32, fmi3Float32, const)
NO_VARIABLES_OF_TYPE(fmi3SetInt8, fmi3Int8, const)
NO_VARIABLES_OF_TYPE(fmi3SetUInt8, fmi3UInt8, const)
NO_VARIABLES_OF_TYPE(fmi3SetInt16, fmi3Int16, const)
NO_VARIABLES_OF_TYPE(fmi3SetUInt16, fmi3UInt16, const)
NO_VARIABLES_OF_TYPE(fmi3SetUInt32, fmi3UInt32, const)
NO_VARIABLES_OF_TYPE(fmi3SetInt64, fmi3Int64, const)
NO_VARIABLES_OF_TYPE(fmi3SetUInt64, fmi3UInt64, const)

fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return fmi_status(fmu_no_variables_of_type(c, "fmi3GetBinary", vr, nvr));
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes; (void)values; (void)nValues;
    return fmi_status(fmu_no_variables_of_type(c, "fmi3SetBinary", vr, nvr));
}

/* ------------------------------------------------------------------ not provided */

#define NOT_PROVIDED(fname, why, params, unused)                                             \
    fmi3Status fname params                                                                  \
    {                                                                                        \
        unused;                                                                              \
        return fmi_status(fmu_not_provided(c, #fname, why));                                    \
    }

#define NO_CLOCKS "the FMU has no clocks"

NOT_PROVIDED(fmi3GetClock, NO_CLOCKS, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]),
             ((void)vr, (void)nvr, (void)values))
NOT_PROVIDED(fmi3SetClock, NO_CLOCKS, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]),
             ((void)vr, (void)nvr, (void)values))
NOT_PROVIDED(fmi3GetIntervalDecimal, NO_CLOCKS,
             (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]),
             ((void)vr, (void)nvr, (void)intervals, (void)qualifiers))
NOT_PROVIDED(fmi3GetIntervalFraction, NO_CLOCKS,
             (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
             fmi3IntervalQualifier qualifiers[]),
             ((void)vr, (void)nvr, (void)counters, (void)resolutions, (void)qualifiers))
NOT_PROVIDED(fmi3GetShiftDecimal, NO_CLOCKS, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[]),
             ((void)vr, (void)nvr, (void)shifts))
NOT_PROVIDED(fmi3GetShiftFraction, NO_CLOCKS,
             (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[]),
             ((void)vr, (void)nvr, (void)counters, (void)resolutions))
NOT_PROVIDED(fmi3SetIntervalDecimal, NO_CLOCKS, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 intervals[]),
             ((void)vr, (void)nvr, (void)intervals))
NOT_PROVIDED(fmi3SetIntervalFraction, NO_CLOCKS,
             (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]),
             ((void)vr, (void)nvr, (void)counters, (void)resolutions))
NOT_PROVIDED(fmi3SetShiftDecimal, NO_CLOCKS, (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[]),
             ((void)vr, (void)nvr, (void)shifts))
NOT_PROVIDED(fmi3SetShiftFraction, NO_CLOCKS,
             (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]),
             ((void)vr, (void)nvr, (void)counters, (void)resolutions))
NOT_PROVIDED(fmi3ActivateModelPartition, "no scheduled execution",
             (fmi3Instance c, fmi3ValueReference clockReference, fmi3Float64 activationTime),
             ((void)clockReference, (void)activationTime))
NOT_PROVIDED(fmi3EnterConfigurationMode, "the FMU has no structural parameters",
             (fmi3Instance c), (void)0)
NOT_PROVIDED(fmi3ExitConfigurationMode, "the FMU has no structural parameters",
             (fmi3Instance c), (void)0)
NOT_PROVIDED(fmi3GetNumberOfVariableDependencies, "the dependencies are in "
             "modelDescription.xml",
             (fmi3Instance c, fmi3ValueReference vr, size_t *nDependencies),
             ((void)vr, (void)nDependencies))
NOT_PROVIDED(fmi3GetVariableDependencies, "the dependencies are in modelDescription.xml",
             (fmi3Instance c, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
              fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
              fmi3DependencyKind dependencyKinds[], size_t nDependencies),
             ((void)dependent, (void)elementIndicesOfDependent, (void)independents,
              (void)elementIndicesOfIndependents, (void)dependencyKinds, (void)nDependencies))
/* The parameters of fmi3GetDirectionalDerivative and fmi3GetAdjointDerivative. */
#define PARTIAL_DERIVATIVES                                                                  \
    (fmi3Instance c, const fmi3ValueReference unknowns[], size_t nUnknowns,                  \
     const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],            \
     size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
#define PARTIAL_DERIVATIVES_UNUSED                                                           \
    ((void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed,              \
     (void)nSeed, (void)sensitivity, (void)nSensitivity)
NOT_PROVIDED(fmi3GetDirectionalDerivative, "providesDirectionalDerivatives is false",
             PARTIAL_DERIVATIVES, PARTIAL_DERIVATIVES_UNUSED)
NOT_PROVIDED(fmi3GetAdjointDerivative, "providesAdjointDerivatives is false",
             PARTIAL_DERIVATIVES, PARTIAL_DERIVATIVES_UNUSED)
NOT_PROVIDED(fmi3GetOutputDerivatives, "maxOutputDerivativeOrder is 0",
             (fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
              const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues),
             ((void)vr, (void)nvr, (void)orders, (void)values, (void)nValues))
NOT_PROVIDED(fmi3EnterStepMode, "hasEventMode is false: a co-simulation instance is in step "
             "mode from initialisation on", (fmi3Instance c), (void)0)
NOT_PROVIDED(fmi3EvaluateDiscreteStates, "providesEvaluateDiscreteStates is false",
             (fmi3Instance c), (void)0)

/* ------------------------------------------------------------------ co-simulation */

fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    if (eventHandlingNeeded == NULL || terminateSimulation == NULL || earlyReturn == NULL
        || lastSuccessfulTime == NULL) {
        return fmi_status(fmu_refuse_null(c, "fmi3DoStep", FMU_IN(PHASE_STEP_COMPLETE),
                                       "an output argument (eventHandlingNeeded, "
                                       "terminateSimulation, earlyReturn, lastSuccessfulTime)"));
    }
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    return fmi_status(fmu_do_step(c, "fmi3DoStep", currentCommunicationPoint,
                               communicationStepSize, lastSuccessfulTime));
}

/* ------------------------------------------------------------------ model exchange */

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime)
{
    FmuEventInfo info = {0, 0, 0, 0, 0, 0.0};
    FmuStatus status;
    if (discreteStatesNeedUpdate == NULL || terminateSimulation == NULL
        || nominalsOfContinuousStatesChanged == NULL || valuesOfContinuousStatesChanged == NULL
        || nextEventTimeDefined == NULL || nextEventTime == NULL) {
        return fmi_status(fmu_refuse_null(c, "fmi3UpdateDiscreteStates", FMU_IN(PHASE_EVENT),
                                       "an output argument"));
    }
    status = fmu_update_discrete_states(c, "fmi3UpdateDiscreteStates", &info);
    *discreteStatesNeedUpdate = info.need_update != 0;
    *terminateSimulation = info.terminate != 0;
    *nominalsOfContinuousStatesChanged = info.nominals_changed != 0;
    *valuesOfContinuousStatesChanged = info.values_changed != 0;
    *nextEventTimeDefined = info.next_time_defined != 0;
    *nextEventTime = info.next_time;
    return fmi_status(status);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation)
{
    int event = 0, terminate = 0;
    FmuStatus status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (enterEventMode == NULL || terminateSimulation == NULL) {
        return fmi_status(fmu_refuse_null(c, "fmi3CompletedIntegratorStep",
                                       FMU_IN(PHASE_CONTINUOUS), "an output argument"));
    }
    status = fmu_completed_integrator_step(c, "fmi3CompletedIntegratorStep", &event,
                                           &terminate);
    *enterEventMode = event != 0;
    *terminateSimulation = terminate != 0;
    return fmi_status(status);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *nz)
{
    return fmi_status(fmu_count(c, "fmi3GetNumberOfEventIndicators", nz, MODEL_N_INDICATORS));
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *nx)
{
    return fmi_status(fmu_count(c, "fmi3GetNumberOfContinuousStates", nx, MODEL_N_STATES));
}
