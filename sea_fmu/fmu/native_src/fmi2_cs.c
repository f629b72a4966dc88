/*
 * fmi2_cs.c - FMI 2.0 co-simulation plumbing shared by the sea-fmu native FMUs.
 *
 * No physics here: this file keeps the variable values, enforces the calling
 * sequence, checks communication points (the time is t_base + n h from an
 * integer step count, never t += h), rejects non-finite inputs naming them,
 * saves/restores/serialises the complete state and logs through the host's
 * logger. The model is reached only through the four hooks of fmi2_cs.h.
 *
 * There is no global mutable state: everything lives in the ModelInstance, so
 * any number of instances coexist in one process.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_cs.h"

/* Tolerances on the communication point and on a fixed step size, the same
 * as the pythonfmu FMUs' (fmu_src/seafmu_slave_base.py). */
#define TIME_STEP_FRACTION 1e-6
#define TIME_RTOL 1e-9
#define STEP_RTOL 1e-9

#define STATE_MAGIC "SEAFMUS1"

/* ------------------------------------------------------------------ helpers */

double instance_time(const ModelInstance *comp)
{
    return comp->s.t_base + (double)comp->s.n * comp->s.h;
}

/* Shortest "%.{15,16,17}g" that reads back as the same double. */
static void format_double(char *buf, size_t size, double x)
{
    int precision;
    for (precision = 15; precision <= 17; precision++) {
        snprintf(buf, size, "%.*g", precision, x);
        if (strtod(buf, NULL) == x) {
            return;
        }
    }
}

void log_message(const ModelInstance *comp, fmi2Status status, const char *fmt, ...)
{
    char raw[1024], message[2048];
    const char *category;
    size_t i, j;
    va_list args;
    if (comp == NULL || comp->callbacks.logger == NULL) {
        return;
    }
    if (status == fmi2OK && !comp->logging_on) {
        return;
    }
    va_start(args, fmt);
    vsnprintf(raw, sizeof raw, fmt, args);
    va_end(args);
    /* the message is passed as the logger's format: escape '%' for hosts that format it */
    for (i = 0, j = 0; raw[i] != '\0' && j + 2 < sizeof message; i++) {
        if (raw[i] == '%') {
            message[j++] = '%';
        }
        message[j++] = raw[i];
    }
    message[j] = '\0';
    switch (status) {
    case fmi2Warning: category = "logStatusWarning"; break;
    case fmi2Discard: category = "logStatusDiscard"; break;
    case fmi2Error: category = "logStatusError"; break;
    case fmi2Fatal: category = "logStatusFatal"; break;
    default: category = "logAll"; break;
    }
    comp->callbacks.logger(comp->callbacks.componentEnvironment, comp->instance_name,
                           status, category, message);
}

static const char *phase_name(Phase phase)
{
    switch (phase) {
    case PHASE_INSTANTIATED: return "instantiated";
    case PHASE_INITIALIZATION: return "initialization mode";
    case PHASE_STEP: return "step mode";
    case PHASE_TERMINATED: return "terminated";
    default: return "error";
    }
}

/* Log and return fmi2Error unless the instance is in one of the allowed phases. */
static fmi2Status check_phase(const ModelInstance *comp, const char *function, unsigned allowed)
{
    if (comp == NULL) {
        return fmi2Error;
    }
    if (allowed & (1u << comp->s.phase)) {
        return fmi2OK;
    }
    log_message(comp, fmi2Error, "%s must not be called in %s", function,
                phase_name(comp->s.phase));
    return fmi2Error;
}

#define IN(p) (1u << (p))
#define ANY_PHASE (IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION) | IN(PHASE_STEP) \
                   | IN(PHASE_TERMINATED) | IN(PHASE_ERROR))

static void set_start_values(ModelInstance *comp)
{
    int vr;
    for (vr = 0; vr < N_VARIABLES; vr++) {
        comp->s.value[vr] = MODEL_VARIABLES[vr].start;
    }
}

static const char *type_name(VariableType type)
{
    switch (type) {
    case TYPE_REAL: return "Real";
    case TYPE_INTEGER: return "Integer";
    case TYPE_BOOLEAN: return "Boolean";
    default: return "String";
    }
}

static fmi2Status check_vr(const ModelInstance *comp, const char *function, fmi2ValueReference vr,
                           VariableType type)
{
    if (vr >= N_VARIABLES || MODEL_VARIABLES[vr].type != type) {
        log_message(comp, fmi2Error, "%s: value reference %u is not a %s variable", function,
                    (unsigned)vr, type_name(type));
        return fmi2Error;
    }
    return fmi2OK;
}

/* May the variable vr be set now? */
static fmi2Status check_settable(const ModelInstance *comp, const char *function,
                                 fmi2ValueReference vr)
{
    const VariableInfo *v = &MODEL_VARIABLES[vr];
    Phase phase = comp->s.phase;
    if (v->causality == CAUSALITY_INPUT) {
        if (phase == PHASE_INSTANTIATED || phase == PHASE_INITIALIZATION || phase == PHASE_STEP) {
            return fmi2OK;
        }
    } else if (v->causality == CAUSALITY_PARAMETER && v->variability != VARIABILITY_CONSTANT) {
        if (phase == PHASE_INSTANTIATED || phase == PHASE_INITIALIZATION) {
            return fmi2OK;
        }
        log_message(comp, fmi2Error, "%s: %s is a fixed parameter: it cannot change after "
                    "initialisation", function, v->name);
        return fmi2Error;
    } else {
        log_message(comp, fmi2Error, "%s: %s is %s and cannot be set", function, v->name,
                    v->causality == CAUSALITY_OUTPUT ? "an output" : "a local or a constant");
        return fmi2Error;
    }
    log_message(comp, fmi2Error, "%s: %s cannot be set in %s", function, v->name,
                phase_name(phase));
    return fmi2Error;
}

/* Build-time parameters must keep the value the design was generated for (up to
 * the rounding of a start value written with 16 significant digits). */
static fmi2Status check_build_fixed(const ModelInstance *comp)
{
    fmi2Status status = fmi2OK;
    int vr;
    char built[40], given[40];
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const VariableInfo *v = &MODEL_VARIABLES[vr];
        if (!v->build_fixed || fabs(comp->s.value[vr] - v->start) <= 1e-14 * fabs(v->start)) {
            continue;
        }
        format_double(built, sizeof built, v->start);
        format_double(given, sizeof given, comp->s.value[vr]);
        log_message(comp, fmi2Error, "%s is fixed at build time (built with %s, set to %s); "
                    "rebuild with sea-fmu build --native --set %s=%s", v->name, built, given,
                    v->name, given);
        status = fmi2Error;
    }
    return status;
}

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
    ModelInstance *comp = (ModelInstance *)c;
    (void)nCategories;
    (void)categories;
    if (comp == NULL) {
        return fmi2Error;
    }
    comp->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    ModelInstance *comp;
    ModelInstance tmp;
    (void)fmuResourceLocation;
    (void)visible;
    memset(&tmp, 0, sizeof tmp);
    if (functions != NULL) {
        tmp.callbacks = *functions;
    }
    tmp.instance_name = (char *)(instanceName ? instanceName : "");
    if (fmuType != fmi2CoSimulation) {
        log_message(&tmp, fmi2Error, "%s supports co-simulation only", MODEL_IDENTIFIER_STRING);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, MODEL_GUID) != 0) {
        log_message(&tmp, fmi2Error, "wrong GUID %s; this %s binary has %s",
                    fmuGUID ? fmuGUID : "(null)", MODEL_IDENTIFIER_STRING, MODEL_GUID);
        return NULL;
    }
    comp = (ModelInstance *)calloc(1, sizeof *comp);
    if (comp == NULL) {
        log_message(&tmp, fmi2Fatal, "out of memory");
        return NULL;
    }
    comp->callbacks = tmp.callbacks;
    comp->instance_name = (char *)malloc(strlen(tmp.instance_name) + 1);
    if (comp->instance_name == NULL) {
        free(comp);
        log_message(&tmp, fmi2Fatal, "out of memory");
        return NULL;
    }
    strcpy(comp->instance_name, tmp.instance_name);
    comp->logging_on = loggingOn ? 1 : 0;
    comp->s.phase = PHASE_INSTANTIATED;
    set_start_values(comp);
    return comp;
}

void fmi2FreeInstance(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (comp == NULL) {
        return;
    }
    free(comp->instance_name);
    free(comp);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime)
{
    ModelInstance *comp = (ModelInstance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (check_phase(comp, "fmi2SetupExperiment", IN(PHASE_INSTANTIATED)) != fmi2OK) {
        return fmi2Error;
    }
    if (!isfinite(startTime)) {
        log_message(comp, fmi2Error, "startTime must be finite, got %g", startTime);
        return fmi2Error;
    }
    comp->s.t0 = startTime;
    comp->s.t_base = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_phase(comp, "fmi2EnterInitializationMode", IN(PHASE_INSTANTIATED)) != fmi2OK) {
        return fmi2Error;
    }
    comp->s.phase = PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    int fixed_ok;
    if (check_phase(comp, "fmi2ExitInitializationMode", IN(PHASE_INITIALIZATION)) != fmi2OK) {
        return fmi2Error;
    }
    fixed_ok = check_build_fixed(comp) == fmi2OK;   /* report every problem at once */
    if (model_initialize(comp) != fmi2OK || !fixed_ok) {
        comp->s.phase = PHASE_ERROR;
        return fmi2Error;
    }
    comp->s.t_base = comp->s.t0;
    comp->s.n = 0;
    comp->s.h = model_fixed_step(comp);
    comp->s.phase = PHASE_STEP;
    model_refresh(comp);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_phase(comp, "fmi2Terminate", IN(PHASE_STEP) | IN(PHASE_ERROR)) != fmi2OK) {
        return fmi2Error;
    }
    comp->s.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (comp == NULL) {
        return fmi2Error;
    }
    memset(&comp->s, 0, sizeof comp->s);
    comp->s.phase = PHASE_INSTANTIATED;
    set_start_values(comp);
    return fmi2OK;
}

/* ------------------------------------------------------------------ get / set */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_phase(comp, "fmi2GetReal", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2GetReal", vr[i], TYPE_REAL) != fmi2OK) {
            return fmi2Error;
        }
        value[i] = comp->s.value[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_phase(comp, "fmi2GetInteger", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2GetInteger", vr[i], TYPE_INTEGER) != fmi2OK) {
            return fmi2Error;
        }
        value[i] = (fmi2Integer)comp->s.value[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_phase(comp, "fmi2GetBoolean", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2GetBoolean", vr[i], TYPE_BOOLEAN) != fmi2OK) {
            return fmi2Error;
        }
        value[i] = comp->s.value[vr[i]] != 0.0 ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_phase(comp, "fmi2GetString", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2GetString", vr[i], TYPE_STRING) != fmi2OK) {
            return fmi2Error;
        }
        value[i] = MODEL_VARIABLES[vr[i]].string_start;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_phase(comp, "fmi2SetReal", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2SetReal", vr[i], TYPE_REAL) != fmi2OK
            || check_settable(comp, "fmi2SetReal", vr[i]) != fmi2OK) {
            return fmi2Error;
        }
        comp->s.value[vr[i]] = value[i];
    }
    if (comp->s.phase == PHASE_STEP) {
        model_refresh(comp);
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_phase(comp, "fmi2SetInteger", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2SetInteger", vr[i], TYPE_INTEGER) != fmi2OK
            || check_settable(comp, "fmi2SetInteger", vr[i]) != fmi2OK) {
            return fmi2Error;
        }
        comp->s.value[vr[i]] = (double)value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_phase(comp, "fmi2SetBoolean", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2SetBoolean", vr[i], TYPE_BOOLEAN) != fmi2OK
            || check_settable(comp, "fmi2SetBoolean", vr[i]) != fmi2OK) {
            return fmi2Error;
        }
        comp->s.value[vr[i]] = value[i] ? 1.0 : 0.0;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    if (check_phase(comp, "fmi2SetString", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    if (nvr > 0) {
        if (check_vr(comp, "fmi2SetString", vr[0], TYPE_STRING) == fmi2OK) {
            log_message(comp, fmi2Error, "fmi2SetString: %s is a constant and cannot be set",
                        MODEL_VARIABLES[vr[0]].name);
        }
        return fmi2Error;
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ModelInstance *comp = (ModelInstance *)c;
    InstanceState *copy;
    if (check_phase(comp, "fmi2GetFMUstate", ANY_PHASE) != fmi2OK || FMUstate == NULL) {
        return fmi2Error;
    }
    copy = (InstanceState *)(*FMUstate != NULL ? *FMUstate : malloc(sizeof *copy));
    if (copy == NULL) {
        log_message(comp, fmi2Error, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    memcpy(copy, &comp->s, sizeof *copy);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_phase(comp, "fmi2SetFMUstate", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    if (FMUstate == NULL) {
        log_message(comp, fmi2Error, "fmi2SetFMUstate: the state is NULL");
        return fmi2Error;
    }
    memcpy(&comp->s, FMUstate, sizeof comp->s);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)c;
    if (FMUstate != NULL) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

/* Serialised state: magic, the GUID (NUL-padded), the size of the state, the state. */
#define GUID_FIELD 64
#define HEADER_SIZE (8 + GUID_FIELD + 8)

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)c;
    (void)FMUstate;
    *size = HEADER_SIZE + sizeof(InstanceState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    ModelInstance *comp = (ModelInstance *)c;
    unsigned long long n = sizeof(InstanceState);
    if (check_phase(comp, "fmi2SerializeFMUstate", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    if (FMUstate == NULL || size < HEADER_SIZE + sizeof(InstanceState)) {
        log_message(comp, fmi2Error, "fmi2SerializeFMUstate: no state or buffer of %lu bytes "
                    "too small (%lu needed)", (unsigned long)size,
                    (unsigned long)(HEADER_SIZE + sizeof(InstanceState)));
        return fmi2Error;
    }
    memset(serializedState, 0, HEADER_SIZE);
    memcpy(serializedState, STATE_MAGIC, 8);
    strncpy((char *)serializedState + 8, MODEL_GUID, GUID_FIELD - 1);
    memcpy(serializedState + 8 + GUID_FIELD, &n, 8);
    memcpy(serializedState + HEADER_SIZE, FMUstate, sizeof(InstanceState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    ModelInstance *comp = (ModelInstance *)c;
    unsigned long long n = 0;
    char guid[GUID_FIELD];
    InstanceState *state;
    if (check_phase(comp, "fmi2DeSerializeFMUstate", ANY_PHASE) != fmi2OK || FMUstate == NULL) {
        return fmi2Error;
    }
    if (size >= HEADER_SIZE) {
        memcpy(&n, serializedState + 8 + GUID_FIELD, 8);
        memcpy(guid, serializedState + 8, GUID_FIELD);
        guid[GUID_FIELD - 1] = '\0';
    }
    if (size != HEADER_SIZE + sizeof(InstanceState) || memcmp(serializedState, STATE_MAGIC, 8)
        || strcmp(guid, MODEL_GUID) != 0 || n != sizeof(InstanceState)) {
        log_message(comp, fmi2Error, "fmi2DeSerializeFMUstate: not a serialised state of this "
                    "%s binary (GUID %s)", MODEL_IDENTIFIER_STRING, MODEL_GUID);
        return fmi2Error;
    }
    state = (InstanceState *)(*FMUstate != NULL ? *FMUstate : malloc(sizeof *state));
    if (state == NULL) {
        log_message(comp, fmi2Error, "fmi2DeSerializeFMUstate: out of memory");
        return fmi2Error;
    }
    memcpy(state, serializedState + HEADER_SIZE, sizeof *state);
    *FMUstate = state;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown;
    (void)dvKnown; (void)dvUnknown;
    log_message((ModelInstance *)c, fmi2Error, "fmi2GetDirectionalDerivative is not provided");
    return fmi2Error;
}

/* ------------------------------------------------------------------ co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    log_message((ModelInstance *)c, fmi2Error, "canInterpolateInputs is false: "
                "fmi2SetRealInputDerivatives is not provided");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    log_message((ModelInstance *)c, fmi2Error, "maxOutputDerivativeOrder is 0: "
                "fmi2GetRealOutputDerivatives is not provided");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    ModelInstance *comp = (ModelInstance *)c;
    double t = currentCommunicationPoint, h = communicationStepSize, expected, fixed;
    char a[40], b[40];
    int vr;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (comp != NULL && comp->s.phase == PHASE_ERROR) {
        log_message(comp, fmi2Error, "fmi2DoStep: the instance failed to initialise; "
                    "see the earlier message");
        return fmi2Error;
    }
    if (check_phase(comp, "fmi2DoStep", IN(PHASE_STEP)) != fmi2OK) {
        return fmi2Error;
    }
    if (!(isfinite(h) && h > 0.0)) {
        format_double(a, sizeof a, h);
        log_message(comp, fmi2Error, "communication step size must be finite and > 0, got %s s",
                    a);
        return fmi2Error;
    }
    fixed = model_fixed_step(comp);
    if (fixed > 0.0 && !(fabs(h - fixed) <= STEP_RTOL * fixed)) {
        format_double(a, sizeof a, h);
        format_double(b, sizeof b, fixed);
        log_message(comp, fmi2Error, "communication step size %s s is not the sample time "
                    "Ts = %s s", a, b);
        return fmi2Error;
    }
    expected = instance_time(comp);
    if (!(fabs(t - expected) <= TIME_STEP_FRACTION * h + TIME_RTOL * fabs(expected))) {
        format_double(a, sizeof a, t);
        format_double(b, sizeof b, expected);
        log_message(comp, fmi2Error, "doStep at currentCommunicationPoint = %s s, but the FMU "
                    "is at t = %s s", a, b);
        return fmi2Error;
    }
    for (vr = 0; vr < N_VARIABLES; vr++) {
        if (MODEL_VARIABLES[vr].causality == CAUSALITY_INPUT && !isfinite(comp->s.value[vr])) {
            format_double(a, sizeof a, t);
            log_message(comp, fmi2Error, "doStep at t = %s s rejected: input %s must be finite, "
                        "got %s", a, MODEL_VARIABLES[vr].name,
                        isnan(comp->s.value[vr]) ? "nan" : "inf");
            return fmi2Error;
        }
    }
    if (model_do_step(comp, t, h) != fmi2OK) {
        return fmi2Error;
    }
    /* advance the clock: t_base + n h, restarted when the step size changes */
    if (comp->s.h <= 0.0 || fabs(h - comp->s.h) > STEP_RTOL * comp->s.h) {
        comp->s.t_base = instance_time(comp);
        comp->s.n = 0;
        comp->s.h = h;
    }
    comp->s.n += 1;
    model_refresh(comp);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    log_message((ModelInstance *)c, fmi2Error, "fmi2DoStep is synchronous: nothing to cancel");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (comp != NULL && s == fmi2LastSuccessfulTime) {
        *value = instance_time(comp);
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}
