/*
 * fmi3_common.c - FMI 3.0 functions shared by co-simulation and model exchange.
 *
 * The rules of the FMI 2.0 plumbing (native_src/fmi2_cs.c) hold here too: a call
 * not allowed in the current state, a NULL argument, an unknown value reference
 * or one of the wrong type, a fixed parameter set after initialisation, an FMU
 * state that is not one of the instance's own live states, or serialised bytes
 * that are not this binary's: fmi3Error with a logged reason, and the instance
 * enters the error state, from which fmi3Reset, fmi3SetFMUState (a state saved
 * earlier), the getters and fmi3FreeInstance lead on. No global mutable state.
 */
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3_common.h"

#define INSTANCE3_MAGIC 0x53454133ul  /* "SEA3": fits a 32-bit unsigned long */
#define STATE3_MAGIC "SEAFMU3s"
#define STATE3_FORMAT 1u
#define SERIAL3_MAGIC "SEAFMU3S"

static const char THIS_TOKEN[] = MODEL_GUID;

/* ------------------------------------------------------------------ logging */

double instance_time(const ModelInstance *comp)
{
    return comp->s.t_base + (double)comp->s.n * comp->s.h;
}

void fmi3_format_double(char *buf, size_t size, double x)
{
    int precision;
    if (isnan(x)) {
        snprintf(buf, size, "nan");
        return;
    }
    if (isinf(x)) {
        snprintf(buf, size, x > 0 ? "inf" : "-inf");
        return;
    }
    for (precision = 15; precision <= 17; precision++) {
        snprintf(buf, size, "%.*g", precision, x);
        if (strtod(buf, NULL) == x) {
            return;
        }
    }
}

/* Every ModelInstance of this binary is the base of an Instance3. */
void log_message(const ModelInstance *comp, fmi2Status status, const char *fmt, ...)
{
    const Instance3 *inst = (const Instance3 *)comp;
    char message[1024];
    const char *category;
    va_list args;
    if (inst == NULL || inst->logger == NULL || (status == fmi2OK && !comp->logging_on)) {
        return;
    }
    va_start(args, fmt);
    vsnprintf(message, sizeof message, fmt, args);
    va_end(args);
    switch (status) {
    case fmi2Warning: category = "logStatusWarning"; break;
    case fmi2Discard: category = "logStatusDiscard"; break;
    case fmi2Error: category = "logStatusError"; break;
    case fmi2Fatal: category = "logStatusFatal"; break;
    default: category = "logAll"; break;
    }
    /* fmi2Status and fmi3Status have the same values for OK ... Fatal */
    inst->logger(inst->environment, (fmi3Status)status, category, message);
}

fmi3Status fmi3_fail(ModelInstance *comp, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vsnprintf(comp->last_error, sizeof comp->last_error, fmt, args);
    va_end(args);
    log_message(comp, fmi2Error, "%s", comp->last_error);
    comp->s.phase = PHASE_ERROR;
    return fmi3Error;
}

fmi3Status fmi3_enter_error(ModelInstance *comp, const char *what)
{
    snprintf(comp->last_error, sizeof comp->last_error, "%s failed (see the message before)",
             what);
    comp->s.phase = PHASE_ERROR;
    return fmi3Error;
}

static const char *phase_name(int phase)
{
    switch (phase) {
    case PHASE_INSTANTIATED: return "the instantiated state";
    case PHASE_INITIALIZATION: return "initialization mode";
    case PHASE_STEP_COMPLETE: return "step mode";
    case PHASE_TERMINATED: return "the terminated state";
    case PHASE3_EVENT: return "event mode";
    case PHASE3_CONTINUOUS: return "continuous-time mode";
    default: return "the error state";
    }
}

static int live(fmi3Instance c)
{
    const ModelInstance *comp = (const ModelInstance *)c;
    return comp != NULL && comp->magic == INSTANCE3_MAGIC && comp->guid == THIS_TOKEN;
}

fmi3Status fmi3_check_phase(fmi3Instance c, const char *function, unsigned allowed)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (!live(c)) {
        return fmi3Error;  /* nothing to log with */
    }
    if (allowed & IN(comp->s.phase)) {
        return fmi3OK;
    }
    if (comp->s.phase == PHASE_ERROR) {
        log_message(comp, fmi2Error, "%s must not be called in the error state, which the "
                    "instance entered after: %s; call fmi3Reset, fmi3SetFMUState or "
                    "fmi3FreeInstance", function, comp->last_error);
        return fmi3Error;
    }
    return fmi3_fail(comp, "%s must not be called in %s", function, phase_name(comp->s.phase));
}

static fmi3Status not_null(ModelInstance *comp, const char *function, const void *p,
                           const char *what)
{
    if (p != NULL) {
        return fmi3OK;
    }
    return fmi3_fail(comp, "%s: %s is NULL", function, what);
}

static void set_start_values(ModelInstance *comp)
{
    int vr;
    for (vr = 0; vr < N_VARIABLES; vr++) {
        comp->s.value[vr] = MODEL_VARIABLES[vr].start;
    }
}

/* ------------------------------------------------------------------ common functions */

const char *fmi3GetVersion(void)
{
    return fmi3Version;
}

fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    static const char *known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                  "logStatusFatal", "logAll"};
    ModelInstance *comp = (ModelInstance *)c;
    size_t i, k;
    if (fmi3_check_phase(c, "fmi3SetDebugLogging", ANY_PHASE3) != fmi3OK) {
        return fmi3Error;
    }
    if (nCategories > 0 && not_null(comp, "fmi3SetDebugLogging", categories,
                                    "categories") != fmi3OK) {
        return fmi3Error;
    }
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        for (k = 0; categories[i] != NULL && k < sizeof known / sizeof known[0]; k++) {
            found |= strcmp(categories[i], known[k]) == 0;
        }
        if (!found) {
            return fmi3_fail(comp, "fmi3SetDebugLogging: unknown log category %s; the "
                             "categories are logStatusWarning, logStatusDiscard, "
                             "logStatusError, logStatusFatal, logAll",
                             categories[i] ? categories[i] : "(NULL)");
        }
    }
    comp->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

Instance3 *fmi3_new_instance(fmi3String instanceName, fmi3String token, fmi3Boolean loggingOn,
                             fmi3InstanceEnvironment environment,
                             fmi3LogMessageCallback logger, int model_exchange)
{
    Instance3 tmp, *inst;
    memset(&tmp, 0, sizeof tmp);
    tmp.environment = environment;
    tmp.logger = logger;
    tmp.base.instance_name = (char *)(instanceName ? instanceName : "(NULL)");
    if (instanceName == NULL) {
        log_message(&tmp.base, fmi2Error, "fmi3Instantiate: instanceName is NULL");
        return NULL;
    }
    if (token == NULL || strcmp(token, THIS_TOKEN) != 0) {
        log_message(&tmp.base, fmi2Error, "wrong instantiationToken %s; this %s binary has %s",
                    token ? token : "(NULL)", MODEL_IDENTIFIER_STRING, THIS_TOKEN);
        return NULL;
    }
    inst = (Instance3 *)calloc(1, sizeof *inst);
    if (inst == NULL) {
        log_message(&tmp.base, fmi2Fatal, "out of memory");
        return NULL;
    }
    inst->environment = environment;
    inst->logger = logger;
    inst->model_exchange = model_exchange;
    inst->base.instance_name = (char *)malloc(strlen(instanceName) + 1);
    if (inst->base.instance_name == NULL) {
        free(inst);
        log_message(&tmp.base, fmi2Fatal, "out of memory");
        return NULL;
    }
    strcpy(inst->base.instance_name, instanceName);
    inst->base.magic = INSTANCE3_MAGIC;
    inst->base.guid = THIS_TOKEN;
    inst->base.logging_on = loggingOn ? 1 : 0;
    inst->base.s.phase = PHASE_INSTANTIATED;
    set_start_values(&inst->base);
    return inst;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage != NULL) {
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   MODEL_IDENTIFIER_STRING " does not support scheduled execution");
    }
    return NULL;
}

static void free_state(SavedState *state)
{
    memset(state->magic, 0, sizeof state->magic);
    free(state);
}

void fmi3FreeInstance(fmi3Instance c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (!live(c)) {
        return;
    }
    while (comp->states != NULL) {
        SavedState *next = comp->states->next;
        free_state(comp->states);
        comp->states = next;
    }
    comp->magic = 0;
    free(comp->instance_name);
    free(comp);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    ModelInstance *comp = (ModelInstance *)c;
    char a[40], b[40];
    (void)toleranceDefined;
    (void)tolerance;
    if (fmi3_check_phase(c, "fmi3EnterInitializationMode", IN(PHASE_INSTANTIATED)) != fmi3OK) {
        return fmi3Error;
    }
    if (!isfinite(startTime)) {
        fmi3_format_double(a, sizeof a, startTime);
        return fmi3_fail(comp, "fmi3EnterInitializationMode: startTime must be finite, got %s",
                         a);
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        fmi3_format_double(a, sizeof a, startTime);
        fmi3_format_double(b, sizeof b, stopTime);
        return fmi3_fail(comp, "fmi3EnterInitializationMode: stopTime %s s is before "
                         "startTime %s s", b, a);
    }
    comp->s.t0 = startTime;
    comp->s.t_base = startTime;
    comp->s.phase = PHASE_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3Terminate", IN(PHASE_STEP_COMPLETE) | IN(PHASE3_EVENT)
                         | IN(PHASE3_CONTINUOUS)) != fmi3OK) {
        return fmi3Error;
    }
    comp->s.phase = PHASE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3Reset", ANY_PHASE3) != fmi3OK) {
        return fmi3Error;
    }
    memset(&comp->s, 0, sizeof comp->s);
    comp->s.phase = PHASE_INSTANTIATED;
    comp->last_error[0] = '\0';
    set_start_values(comp);
    return fmi3OK;
}

/* ------------------------------------------------------------------ get / set */

#define GET_PHASES3 (IN(PHASE_INITIALIZATION) | IN(PHASE_STEP_COMPLETE) | IN(PHASE_TERMINATED) \
                     | IN(PHASE_ERROR) | IN(PHASE3_EVENT) | IN(PHASE3_CONTINUOUS))
#define SET_PHASES3 (IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION) \
                     | IN(PHASE_STEP_COMPLETE) | IN(PHASE3_EVENT) | IN(PHASE3_CONTINUOUS))

static const char *type3_name(VariableType type)
{
    switch (type) {
    case TYPE_REAL: return "Float64";
    case TYPE_INTEGER: return "Int32";
    case TYPE_BOOLEAN: return "Boolean";
    default: return "String";
    }
}

/* Phase, arrays and (nValues == nValueReferences: scalars only) the counts. */
static fmi3Status check_access(fmi3Instance c, const char *function, unsigned phases,
                               const fmi3ValueReference vr[], size_t nvr, const void *values,
                               size_t nvalues)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, function, phases) != fmi3OK) {
        return fmi3Error;
    }
    if (nvr > 0 && (not_null(comp, function, vr, "valueReferences") != fmi3OK
                    || not_null(comp, function, values, "values") != fmi3OK)) {
        return fmi3Error;
    }
    if (nvalues != nvr) {
        return fmi3_fail(comp, "%s: nValues = %lu but nValueReferences = %lu (every variable "
                         "of %s is a scalar)", function, (unsigned long)nvalues,
                         (unsigned long)nvr, MODEL_IDENTIFIER_STRING);
    }
    return fmi3OK;
}

static fmi3Status check_vr(ModelInstance *comp, const char *function, fmi3ValueReference vr,
                           VariableType type)
{
    if (vr >= N_VARIABLES || MODEL_VARIABLES[vr].type != type) {
        return fmi3_fail(comp, "%s: value reference %u is not a %s variable of %s", function,
                         (unsigned)vr, type3_name(type), MODEL_IDENTIFIER_STRING);
    }
    return fmi3OK;
}

static fmi3Status check_settable(ModelInstance *comp, const char *function,
                                 fmi3ValueReference vr)
{
    const VariableInfo *v = &MODEL_VARIABLES[vr];
    int phase = comp->s.phase;
    if (v->causality == CAUSALITY_INPUT) {
        return fmi3OK;
    }
    if (v->causality == CAUSALITY_PARAMETER && v->variability != VARIABILITY_CONSTANT) {
        if (phase == PHASE_INSTANTIATED || phase == PHASE_INITIALIZATION) {
            return fmi3OK;
        }
        return fmi3_fail(comp, "%s: %s is a fixed parameter: it cannot change after "
                         "initialisation", function, v->name);
    }
    return fmi3_fail(comp, "%s: %s is %s and cannot be set", function, v->name,
                     v->causality == CAUSALITY_OUTPUT ? "an output" : "a local or a constant");
}

fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi3GetFloat64", GET_PHASES3, vr, nvr, values, nValues) != fmi3OK) {
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        if (vr[i] == VR_TIME3) {
            values[i] = instance_time(comp);
            continue;
        }
        if (check_vr(comp, "fmi3GetFloat64", vr[i], TYPE_REAL) != fmi3OK) {
            return fmi3Error;
        }
        values[i] = comp->s.value[vr[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi3GetInt32", GET_PHASES3, vr, nvr, values, nValues) != fmi3OK) {
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi3GetInt32", vr[i], TYPE_INTEGER) != fmi3OK) {
            return fmi3Error;
        }
        values[i] = (fmi3Int32)comp->s.value[vr[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi3GetBoolean", GET_PHASES3, vr, nvr, values, nValues) != fmi3OK) {
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi3GetBoolean", vr[i], TYPE_BOOLEAN) != fmi3OK) {
            return fmi3Error;
        }
        values[i] = comp->s.value[vr[i]] != 0.0;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         fmi3String values[], size_t nValues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi3GetString", GET_PHASES3, vr, nvr, values, nValues) != fmi3OK) {
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi3GetString", vr[i], TYPE_STRING) != fmi3OK) {
            return fmi3Error;
        }
        values[i] = MODEL_VARIABLES[vr[i]].string_start;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi3SetFloat64", SET_PHASES3, vr, nvr, values, nValues) != fmi3OK) {
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {  /* check all first: a refused call changes nothing */
        if (check_vr(comp, "fmi3SetFloat64", vr[i], TYPE_REAL) != fmi3OK
            || check_settable(comp, "fmi3SetFloat64", vr[i]) != fmi3OK) {
            return fmi3Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        comp->s.value[vr[i]] = values[i];
    }
    if (comp->s.phase == PHASE_STEP_COMPLETE || comp->s.phase == PHASE3_EVENT
        || comp->s.phase == PHASE3_CONTINUOUS) {
        model_refresh(comp);
    }
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi3SetInt32", SET_PHASES3, vr, nvr, values, nValues) != fmi3OK) {
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi3SetInt32", vr[i], TYPE_INTEGER) != fmi3OK
            || check_settable(comp, "fmi3SetInt32", vr[i]) != fmi3OK) {
            return fmi3Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        comp->s.value[vr[i]] = (double)values[i];
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi3SetBoolean", SET_PHASES3, vr, nvr, values, nValues) != fmi3OK) {
        return fmi3Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi3SetBoolean", vr[i], TYPE_BOOLEAN) != fmi3OK
            || check_settable(comp, "fmi3SetBoolean", vr[i]) != fmi3OK) {
            return fmi3Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        comp->s.value[vr[i]] = values[i] ? 1.0 : 0.0;
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_access(c, "fmi3SetString", SET_PHASES3, vr, nvr, values, nValues) != fmi3OK) {
        return fmi3Error;
    }
    if (nvr > 0) {
        if (check_vr(comp, "fmi3SetString", vr[0], TYPE_STRING) != fmi3OK) {
            return fmi3Error;
        }
        return fmi3_fail(comp, "fmi3SetString: %s is a constant and cannot be set",
                         MODEL_VARIABLES[vr[0]].name);
    }
    return fmi3OK;
}

/* Types these FMUs have no variable of: any value reference is unknown. */
#define NO_VARIABLES_OF_TYPE(fname, ctype, qualifier)                                        \
    fmi3Status fname(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,              \
                     qualifier ctype values[], size_t nValues)                              \
    {                                                                                        \
        (void)vr; (void)values; (void)nValues;                                               \
        if (fmi3_check_phase(c, #fname, ANY_PHASE3) != fmi3OK) {                             \
            return fmi3Error;                                                                \
        }                                                                                    \
        if (nvr == 0) {                                                                      \
            return fmi3OK;                                                                   \
        }                                                                                    \
        return fmi3_fail((ModelInstance *)c, "%s: %s has no variable of this type "          \
                         "(value reference %u)", #fname, MODEL_IDENTIFIER_STRING,            \
                         vr ? (unsigned)vr[0] : 0u);                                         \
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
    (void)valueSizes;
    return fmi3GetUInt8(c, vr, nvr, (fmi3UInt8 *)(void *)values, nValues);
}

fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueSizes;
    return fmi3SetUInt8(c, vr, nvr, (const fmi3UInt8 *)(const void *)values, nValues);
}

/* A function these FMUs do not provide: refused with the capability that says so. */
static fmi3Status not_provided(fmi3Instance c, const char *function, const char *why)
{
    if (fmi3_check_phase(c, function, ANY_PHASE3) != fmi3OK) {
        return fmi3Error;
    }
    return fmi3_fail((ModelInstance *)c, "%s is not provided: %s", function, why);
}

fmi3Status fmi3GetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return not_provided(c, "fmi3GetClock", "the FMU has no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return not_provided(c, "fmi3SetClock", "the FMU has no clocks");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance c, fmi3ValueReference vr,
                                               size_t *nDependencies)
{
    (void)vr; (void)nDependencies;
    return not_provided(c, "fmi3GetNumberOfVariableDependencies",
                        "the dependencies are in modelDescription.xml");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance c, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    return not_provided(c, "fmi3GetVariableDependencies",
                        "the dependencies are in modelDescription.xml");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[],
                                        size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return not_provided(c, "fmi3GetDirectionalDerivative",
                        "providesDirectionalDerivatives is false");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance c, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed;
    (void)sensitivity; (void)nSensitivity;
    return not_provided(c, "fmi3GetAdjointDerivative", "providesAdjointDerivatives is false");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance c)
{
    return not_provided(c, "fmi3EnterConfigurationMode", "the FMU has no structural "
                        "parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance c)
{
    return not_provided(c, "fmi3ExitConfigurationMode", "the FMU has no structural "
                        "parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return not_provided(c, "fmi3GetIntervalDecimal", "the FMU has no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return not_provided(c, "fmi3GetIntervalFraction", "the FMU has no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return not_provided(c, "fmi3GetShiftDecimal", "the FMU has no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return not_provided(c, "fmi3GetShiftFraction", "the FMU has no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[])
{
    (void)vr; (void)nvr; (void)intervals;
    return not_provided(c, "fmi3SetIntervalDecimal", "the FMU has no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return not_provided(c, "fmi3SetIntervalFraction", "the FMU has no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return not_provided(c, "fmi3SetShiftDecimal", "the FMU has no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return not_provided(c, "fmi3SetShiftFraction", "the FMU has no clocks");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance c, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return not_provided(c, "fmi3ActivateModelPartition", "no scheduled execution");
}

/* ------------------------------------------------------------------ FMU state */

static SavedState *own_state(ModelInstance *comp, const char *function, const void *state)
{
    SavedState *p;
    for (p = comp->states; p != NULL; p = p->next) {
        if ((const void *)p == state) {
            break;
        }
    }
    if (p == NULL) {
        fmi3_fail(comp, "%s: %p is not an FMU state of this %s instance (a state of another "
                  "model or instance, a freed state, or not a state): refused without "
                  "reading it", function, state, MODEL_IDENTIFIER_STRING);
        return NULL;
    }
    if (memcmp(p->magic, STATE3_MAGIC, sizeof p->magic) != 0 || p->format != STATE3_FORMAT
        || p->size != sizeof *p || strcmp(p->guid, THIS_TOKEN) != 0) {
        fmi3_fail(comp, "%s: the FMU state at %p has a corrupted header", function, state);
        return NULL;
    }
    return p;
}

static SavedState *new_state(ModelInstance *comp, const char *function)
{
    SavedState *p = (SavedState *)calloc(1, sizeof *p);
    if (p == NULL) {
        fmi3_fail(comp, "%s: out of memory", function);
        return NULL;
    }
    memcpy(p->magic, STATE3_MAGIC, sizeof p->magic);
    p->format = STATE3_FORMAT;
    p->size = (unsigned int)sizeof *p;
    strncpy(p->guid, THIS_TOKEN, sizeof p->guid - 1);
    p->next = comp->states;
    comp->states = p;
    return p;
}

static int integral(double x, double lo, double hi)
{
    return isfinite(x) && x == floor(x) && x >= lo && x <= hi;
}

/* Is `s` a state this instance may continue from? (model_check_state rebuilds what
 * derives from the parameters.) On a problem write it to msg and return 0. */
static int check_instance_state(InstanceState *s, char *msg, size_t size)
{
    int vr;
    if (s->phase < 0 || s->phase >= N_PHASES3) {
        snprintf(msg, size, "its phase code %d is not one of 0..%d", s->phase, N_PHASES3 - 1);
        return 0;
    }
    if (!(isfinite(s->t0) && isfinite(s->t_base) && isfinite(s->h) && s->h >= 0.0 && s->n >= 0
          && isfinite(s->t_base + (double)s->n * s->h))) {
        snprintf(msg, size, "its clock (t0, t_base, h, n) is not valid");
        return 0;
    }
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const VariableInfo *v = &MODEL_VARIABLES[vr];
        double x = s->value[vr];
        if ((v->type == TYPE_INTEGER && !integral(x, (double)INT_MIN, (double)INT_MAX))
            || (v->type == TYPE_BOOLEAN && x != 0.0 && x != 1.0)) {
            snprintf(msg, size, "%s has the value %g, not a valid %s value", v->name, x,
                     type3_name(v->type));
            return 0;
        }
    }
    if (s->phase == PHASE_STEP_COMPLETE || s->phase == PHASE_TERMINATED
        || s->phase == PHASE3_EVENT || s->phase == PHASE3_CONTINUOUS) {
        return fmi3_model_check_state(s, msg, size);
    }
    memset(&s->model, 0, sizeof s->model);  /* rebuilt by fmi3ExitInitializationMode */
    return 1;
}

fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState *copy;
    if (fmi3_check_phase(c, "fmi3GetFMUState", ANY_PHASE3) != fmi3OK
        || not_null(comp, "fmi3GetFMUState", FMUState, "FMUState") != fmi3OK) {
        return fmi3Error;
    }
    copy = *FMUState != NULL ? own_state(comp, "fmi3GetFMUState", *FMUState)
                             : new_state(comp, "fmi3GetFMUState");
    if (copy == NULL) {
        return fmi3Error;
    }
    memcpy(&copy->s, &comp->s, sizeof copy->s);
    *FMUState = copy;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState FMUState)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState *state;
    InstanceState candidate;
    char msg[512];
    if (fmi3_check_phase(c, "fmi3SetFMUState", ANY_PHASE3) != fmi3OK
        || not_null(comp, "fmi3SetFMUState", FMUState, "the state") != fmi3OK) {
        return fmi3Error;
    }
    state = own_state(comp, "fmi3SetFMUState", FMUState);
    if (state == NULL) {
        return fmi3Error;
    }
    memcpy(&candidate, &state->s, sizeof candidate);
    if (!check_instance_state(&candidate, msg, sizeof msg)) {
        return fmi3_fail(comp, "fmi3SetFMUState: the state is not valid: %s", msg);
    }
    memcpy(&comp->s, &candidate, sizeof comp->s);
    if (comp->s.phase == PHASE_ERROR) {
        snprintf(comp->last_error, sizeof comp->last_error,
                 "fmi3SetFMUState restored a state saved in the error state");
    }
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *FMUState)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState **link;
    if (fmi3_check_phase(c, "fmi3FreeFMUState", ANY_PHASE3) != fmi3OK) {
        return fmi3Error;
    }
    if (FMUState == NULL || *FMUState == NULL) {
        return fmi3OK;
    }
    for (link = &comp->states; *link != NULL; link = &(*link)->next) {
        if ((void *)*link == *FMUState) {
            SavedState *dead = *link;
            *link = dead->next;
            free_state(dead);
            *FMUState = NULL;
            return fmi3OK;
        }
    }
    return fmi3_fail(comp, "fmi3FreeFMUState: %p is not a live FMU state of this %s instance "
                     "(freed twice, or not made here)", *FMUState, MODEL_IDENTIFIER_STRING);
}

/* Serialised state: SERIAL3_MAGIC, format (u32), header size (u32), token (NUL-padded),
 * payload size (u64), FNV-1a 64 checksum of the payload (u64), the InstanceState. */
#define HEADER_SIZE (8 + 4 + 4 + STATE_GUID_FIELD + 8 + 8)
#define SERIAL_SIZE (HEADER_SIZE + sizeof(InstanceState))

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 14695981039346656037ULL;
    size_t i;
    for (i = 0; i < n; i++) {
        h = (h ^ p[i]) * 1099511628211ULL;
    }
    return h;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance c, fmi3FMUState FMUState, size_t *size)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmi3_check_phase(c, "fmi3SerializedFMUStateSize", ANY_PHASE3) != fmi3OK
        || not_null(comp, "fmi3SerializedFMUStateSize", size, "size") != fmi3OK
        || not_null(comp, "fmi3SerializedFMUStateSize", FMUState, "the state") != fmi3OK
        || own_state(comp, "fmi3SerializedFMUStateSize", FMUState) == NULL) {
        return fmi3Error;
    }
    *size = SERIAL_SIZE;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance c, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState *state;
    unsigned char *out = (unsigned char *)serializedState;
    uint32_t format = STATE3_FORMAT, header = HEADER_SIZE;
    uint64_t n = sizeof(InstanceState), sum;
    if (fmi3_check_phase(c, "fmi3SerializeFMUState", ANY_PHASE3) != fmi3OK
        || not_null(comp, "fmi3SerializeFMUState", FMUState, "the state") != fmi3OK
        || not_null(comp, "fmi3SerializeFMUState", serializedState, "the buffer") != fmi3OK) {
        return fmi3Error;
    }
    state = own_state(comp, "fmi3SerializeFMUState", FMUState);
    if (state == NULL) {
        return fmi3Error;
    }
    if (size < SERIAL_SIZE) {
        return fmi3_fail(comp, "fmi3SerializeFMUState: a buffer of %lu bytes is too small "
                         "(%lu needed, see fmi3SerializedFMUStateSize)", (unsigned long)size,
                         (unsigned long)SERIAL_SIZE);
    }
    sum = fnv1a((const unsigned char *)&state->s, sizeof state->s);
    memset(out, 0, HEADER_SIZE);
    memcpy(out, SERIAL3_MAGIC, 8);
    memcpy(out + 8, &format, 4);
    memcpy(out + 12, &header, 4);
    strncpy((char *)out + 16, THIS_TOKEN, STATE_GUID_FIELD - 1);
    memcpy(out + 16 + STATE_GUID_FIELD, &n, 8);
    memcpy(out + 24 + STATE_GUID_FIELD, &sum, 8);
    memcpy(out + HEADER_SIZE, &state->s, sizeof state->s);
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance c, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState)
{
    ModelInstance *comp = (ModelInstance *)c;
    const unsigned char *in = (const unsigned char *)serializedState;
    uint32_t format = 0, header = 0;
    uint64_t n = 0, sum = 0;
    char token[STATE_GUID_FIELD], msg[512];
    InstanceState candidate;
    SavedState *state;
    const char *why = NULL;
    if (fmi3_check_phase(c, "fmi3DeserializeFMUState", ANY_PHASE3) != fmi3OK
        || not_null(comp, "fmi3DeserializeFMUState", FMUState, "FMUState") != fmi3OK
        || not_null(comp, "fmi3DeserializeFMUState", serializedState, "the data") != fmi3OK) {
        return fmi3Error;
    }
    if (*FMUState != NULL && own_state(comp, "fmi3DeserializeFMUState", *FMUState) == NULL) {
        return fmi3Error;
    }
    if (size < HEADER_SIZE) {
        why = "shorter than the header";
    } else {
        memcpy(&format, in + 8, 4);
        memcpy(&header, in + 12, 4);
        memcpy(token, in + 16, STATE_GUID_FIELD);
        token[STATE_GUID_FIELD - 1] = '\0';
        memcpy(&n, in + 16 + STATE_GUID_FIELD, 8);
        memcpy(&sum, in + 24 + STATE_GUID_FIELD, 8);
        if (memcmp(in, SERIAL3_MAGIC, 8) != 0) {
            why = "no sea-fmu FMI 3.0 state magic (not a serialised state)";
        } else if (format != STATE3_FORMAT || header != HEADER_SIZE) {
            why = "another format version";
        } else if (strcmp(token, THIS_TOKEN) != 0) {
            why = "made by another model or build (its instantiation token differs)";
        } else if (n != sizeof(InstanceState) || size != SERIAL_SIZE) {
            why = "truncated or padded (its size does not match)";
        } else if (fnv1a(in + HEADER_SIZE, sizeof(InstanceState)) != sum) {
            why = "corrupted (checksum mismatch)";
        }
    }
    if (why != NULL) {
        return fmi3_fail(comp, "fmi3DeserializeFMUState: %lu bytes are not a serialised state "
                         "of this %s binary (token %s): %s", (unsigned long)size,
                         MODEL_IDENTIFIER_STRING, THIS_TOKEN, why);
    }
    memcpy(&candidate, in + HEADER_SIZE, sizeof candidate);
    if (!check_instance_state(&candidate, msg, sizeof msg)) {
        return fmi3_fail(comp, "fmi3DeserializeFMUState: the state is not valid: %s", msg);
    }
    state = *FMUState != NULL ? (SavedState *)*FMUState
                              : new_state(comp, "fmi3DeserializeFMUState");
    if (state == NULL) {
        return fmi3Error;
    }
    memcpy(&state->s, &candidate, sizeof state->s);
    *FMUState = state;
    return fmi3OK;
}
