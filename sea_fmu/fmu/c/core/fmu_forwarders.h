/*
 * fmu_forwarders.h - the FMI functions that are the same call of the core in FMI 2.0
 * and FMI 3.0, written once for both: the life cycle, get and set of the four types,
 * the FMU states and the model-exchange functions. Each line below is one function
 * with its FMI 2.0 name and its FMI 3.0 name, its parameters after the instance, the
 * core function it calls and the arguments after the instance and the name. An
 * adapter includes this file once, after the standard's header:
 *
 *     #include "fmi2Functions.h"
 *     #define FMI_VERSION 2                 (fmi3Functions.c: 3)
 *     #include "fmu_forwarders.h"
 *
 * FMI(a, b) is a in FMI 2.0 and b in FMI 3.0; fmi_status() converts the core's
 * status to the version's, for these functions and the adapter's own. Every function
 * converts its arguments and calls the core with its own name, so a message names the
 * function of the version the host called (fmi2GetFMUstate, fmi3GetFMUState). The
 * functions are declared (and exported) by the standard's header.
 */
#ifndef FMU_FORWARDERS_H
#define FMU_FORWARDERS_H

#include <stddef.h>

#include "fmu_core.h"

#if FMI_VERSION == 2
#define FMI(fmi2, fmi3) fmi2
#define FMI_NVALUES nvr  /* FMI 2.0: a value array has one element per value reference */
#define FMI_NVALUES_PARAM
#define FMI_EXPORTS_ME FMU_MODEL_EXCHANGE  /* the functions of the FMU's interfaces */
#elif FMI_VERSION == 3
#define FMI(fmi2, fmi3) fmi3
#define FMI_NVALUES nValues  /* FMI 3.0 passes the length of a value array */
#define FMI_NVALUES_PARAM , size_t nValues
#define FMI_EXPORTS_ME 1  /* FMI 3.0: every function of the API */
#else
#error "fmu_forwarders.h: define FMI_VERSION as 2 or 3 before including it"
#endif

#define FMI_INSTANCE FMI(fmi2Component, fmi3Instance)
#define FMI_REAL FMI(fmi2Real, fmi3Float64)
#define FMI_INTEGER FMI(fmi2Integer, fmi3Int32)
#define FMI_VR const FMI(fmi2ValueReference, fmi3ValueReference)
#define FMI_FMU_STATE FMI(fmi2FMUstate, fmi3FMUState)

#define FMU_UNPAREN(...) __VA_ARGS__
/* A Boolean array of the host as the core takes it (elements of its own width). */
#define FMU_BOOLEANS(p) ((FmuBooleans){(void *)(p), sizeof *(p)})

/* FmuStatus -> the version's status (the same values, OK ... Fatal). */
static FMI(fmi2Status, fmi3Status) fmi_status(FmuStatus status)
{
    static const FMI(fmi2Status, fmi3Status) map[] = {
        FMI(fmi2OK, fmi3OK), FMI(fmi2Warning, fmi3Warning), FMI(fmi2Discard, fmi3Discard),
        FMI(fmi2Error, fmi3Error), FMI(fmi2Fatal, fmi3Fatal)};
    return map[status];
}

/* Status name(instance) { return convert(core(instance, "name")); } */
#define FMU_CALL(fmi2_name, fmi3_name, core)                                                 \
    FMI(fmi2Status, fmi3Status) FMI(fmi2_name, fmi3_name)(FMI_INSTANCE c)                    \
    {                                                                                        \
        return fmi_status(core(c, FMI(#fmi2_name, #fmi3_name)));                             \
    }

/* Status name(instance, params) { return convert(core(instance, "name", args)); } */
#define FMU_FORWARD(fmi2_name, fmi3_name, params, core, args)                                \
    FMI(fmi2Status, fmi3Status) FMI(fmi2_name, fmi3_name)(FMI_INSTANCE c, FMU_UNPAREN params) \
    {                                                                                        \
        return fmi_status(core(c, FMI(#fmi2_name, #fmi3_name), FMU_UNPAREN args));           \
    }

/* ------------------------------------------------------------------ common functions */

const char *FMI(fmi2GetVersion, fmi3GetVersion)(void)
{
    return FMI(fmi2Version, fmi3Version);
}

void FMI(fmi2FreeInstance, fmi3FreeInstance)(FMI_INSTANCE c)
{
    fmu_free_instance(c);
}

FMU_FORWARD(fmi2SetDebugLogging, fmi3SetDebugLogging,
            (FMI(fmi2Boolean, fmi3Boolean) loggingOn, size_t nCategories,
             const FMI(fmi2String, fmi3String) categories[]),
            fmu_set_debug_logging, (loggingOn != 0, nCategories, categories))
FMU_CALL(fmi2ExitInitializationMode, fmi3ExitInitializationMode, fmu_exit_initialization)
FMU_CALL(fmi2Terminate, fmi3Terminate, fmu_terminate)
FMU_CALL(fmi2Reset, fmi3Reset, fmu_reset)

/* ------------------------------------------------------------------ get / set */

FMU_FORWARD(fmi2GetReal, fmi3GetFloat64,
            (FMI_VR vr[], size_t nvr, FMI_REAL values[] FMI_NVALUES_PARAM),
            fmu_get_real, (vr, nvr, values, FMI_NVALUES))
FMU_FORWARD(fmi2GetInteger, fmi3GetInt32,
            (FMI_VR vr[], size_t nvr, FMI_INTEGER values[] FMI_NVALUES_PARAM),
            fmu_get_integer, (vr, nvr, values, FMI_NVALUES))
FMU_FORWARD(fmi2GetBoolean, fmi3GetBoolean,
            (FMI_VR vr[], size_t nvr, FMI(fmi2Boolean, fmi3Boolean) values[] FMI_NVALUES_PARAM),
            fmu_get_boolean, (vr, nvr, FMU_BOOLEANS(values), FMI_NVALUES))
FMU_FORWARD(fmi2GetString, fmi3GetString,
            (FMI_VR vr[], size_t nvr, FMI(fmi2String, fmi3String) values[] FMI_NVALUES_PARAM),
            fmu_get_string, (vr, nvr, values, FMI_NVALUES))
FMU_FORWARD(fmi2SetReal, fmi3SetFloat64,
            (FMI_VR vr[], size_t nvr, const FMI_REAL values[] FMI_NVALUES_PARAM),
            fmu_set_real, (vr, nvr, values, FMI_NVALUES))
FMU_FORWARD(fmi2SetInteger, fmi3SetInt32,
            (FMI_VR vr[], size_t nvr, const FMI_INTEGER values[] FMI_NVALUES_PARAM),
            fmu_set_integer, (vr, nvr, values, FMI_NVALUES))
FMU_FORWARD(fmi2SetBoolean, fmi3SetBoolean,
            (FMI_VR vr[], size_t nvr, const FMI(fmi2Boolean, fmi3Boolean) values[]
             FMI_NVALUES_PARAM),
            fmu_set_boolean, (vr, nvr, FMU_BOOLEANS(values), FMI_NVALUES))
FMU_FORWARD(fmi2SetString, fmi3SetString,
            (FMI_VR vr[], size_t nvr, const FMI(fmi2String, fmi3String) values[]
             FMI_NVALUES_PARAM),
            fmu_set_string, (vr, nvr, values, FMI_NVALUES))

/* ------------------------------------------------------------------ FMU state */

FMU_FORWARD(fmi2GetFMUstate, fmi3GetFMUState, (FMI_FMU_STATE *state), fmu_get_state, (state))
FMU_FORWARD(fmi2SetFMUstate, fmi3SetFMUState, (FMI_FMU_STATE state), fmu_set_state, (state))
FMU_FORWARD(fmi2FreeFMUstate, fmi3FreeFMUState, (FMI_FMU_STATE *state), fmu_free_state,
            (state))
FMU_FORWARD(fmi2SerializedFMUstateSize, fmi3SerializedFMUStateSize,
            (FMI_FMU_STATE state, size_t *size), fmu_serialized_size, (state, size))
FMU_FORWARD(fmi2SerializeFMUstate, fmi3SerializeFMUState,
            (FMI_FMU_STATE state, FMI(fmi2Byte, fmi3Byte) serializedState[], size_t size),
            fmu_serialize, (state, serializedState, size))
FMU_FORWARD(fmi2DeSerializeFMUstate, fmi3DeserializeFMUState,
            (const FMI(fmi2Byte, fmi3Byte) serializedState[], size_t size,
             FMI_FMU_STATE *state),
            fmu_deserialize, (serializedState, size, state))

#if FMI_EXPORTS_ME
/* ------------------------------------------------------------------ model exchange */

FMU_CALL(fmi2EnterEventMode, fmi3EnterEventMode, fmu_enter_event_mode)
FMU_CALL(fmi2EnterContinuousTimeMode, fmi3EnterContinuousTimeMode,
         fmu_enter_continuous_time_mode)
FMU_FORWARD(fmi2SetTime, fmi3SetTime, (FMI_REAL time), fmu_set_time, (time))
FMU_FORWARD(fmi2SetContinuousStates, fmi3SetContinuousStates, (const FMI_REAL x[], size_t nx),
            fmu_set_states, (x, nx))
FMU_FORWARD(fmi2GetDerivatives, fmi3GetContinuousStateDerivatives,
            (FMI_REAL dx[], size_t nx), fmu_get_derivatives, (dx, nx))
FMU_FORWARD(fmi2GetEventIndicators, fmi3GetEventIndicators, (FMI_REAL z[], size_t nz),
            fmu_get_indicators, (z, nz))
FMU_FORWARD(fmi2GetContinuousStates, fmi3GetContinuousStates, (FMI_REAL x[], size_t nx),
            fmu_get_states, (x, nx))
FMU_FORWARD(fmi2GetNominalsOfContinuousStates, fmi3GetNominalsOfContinuousStates,
            (FMI_REAL nominals[], size_t nx), fmu_get_nominals, (nominals, nx))
#endif

#endif /* FMU_FORWARDERS_H */
