/*
 * fmi2_cs.c - FMI 2.0 co-simulation plumbing shared by the sea-fmu native FMUs.
 *
 * No physics here: this file keeps the variable values, enforces the calling
 * sequence of the FMI 2.0 state machine, checks communication points (the time
 * is t_base + n h from an integer step count, never t += h), rejects non-finite
 * inputs naming them, saves/checks/restores/serialises the complete state and
 * logs through the host's logger. The model is reached only through the hooks
 * of fmi2_cs.h.
 *
 * Robustness rules (issue 11 of sea-fmu):
 * - A call not allowed in the current state, a NULL argument that must not be
 *   NULL, an unknown value reference, a fixed parameter set after
 *   initialisation: fmi2Error with a logged reason, and the instance enters the
 *   error state (FMI 2.0: "the simulation cannot be continued"), from which
 *   fmi2Reset, fmi2SetFMUstate, the getters and fmi2FreeInstance lead on.
 * - An FMU state is only used if it is on the instance's own list of live
 *   states (made by its fmi2GetFMUstate or fmi2DeSerializeFMUstate and not
 *   freed): a state of another model or instance, a freed state or any other
 *   pointer is refused without being read. Its header (magic, format, size,
 *   GUID) is checked too, and its content is validated before it replaces the
 *   instance's state (model_check_state rebuilds everything that is a size or
 *   derives from the parameters).
 * - A serialised state carries magic, format, the GUID, the payload size and a
 *   checksum; anything else (truncated, garbage, another model's) is refused.
 *
 * There is no global mutable state: everything lives in the ModelInstance, so
 * any number of instances coexist in one process.
 */
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2_cs.h"

/* Tolerances on the communication point and on a whole number of samples, the
 * same as the pythonfmu FMUs' (fmu_src/seafmu_slave_base.py). */
#define TIME_STEP_FRACTION 1e-6
#define TIME_RTOL 1e-9
#define STEP_RTOL 1e-9
/* Most samples one doStep may run (bounded work; the plant's MAX_SUBSTEPS alike). */
#define MAX_SAMPLES 100000

#define INSTANCE_MAGIC 0x53454146ul  /* "SEAF": fits the 32-bit unsigned long of win64 */
#define STATE_MAGIC "SEAFMUst"
#define STATE_FORMAT 2u
#define SERIAL_MAGIC "SEAFMUS2"

static const char THIS_GUID[] = MODEL_GUID;

/* ------------------------------------------------------------------ helpers */

double instance_time(const ModelInstance *comp)
{
    return comp->s.t_base + (double)comp->s.n * comp->s.h;
}

/* Shortest "%.{15,16,17}g" that reads back as the same double ("nan", "inf" as such). */
static void format_double(char *buf, size_t size, double x)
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

static void vlog(const ModelInstance *comp, fmi2Status status, const char *fmt, va_list args)
{
    char raw[1024], message[2048];
    const char *category;
    size_t i, j;
    if (comp == NULL || comp->callbacks.logger == NULL) {
        return;
    }
    if (status == fmi2OK && !comp->logging_on) {
        return;
    }
    vsnprintf(raw, sizeof raw, fmt, args);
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

void log_message(const ModelInstance *comp, fmi2Status status, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vlog(comp, status, fmt, args);
    va_end(args);
}

/* Log an error, remember it, enter the error state and return fmi2Error. */
static fmi2Status fail(ModelInstance *comp, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3), cold, noinline))
#endif
    ;

static fmi2Status fail(ModelInstance *comp, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vsnprintf(comp->last_error, sizeof comp->last_error, fmt, args);
    va_end(args);
    log_message(comp, fmi2Error, "%s", comp->last_error);
    comp->s.phase = PHASE_ERROR;
    return fmi2Error;
}

/* The hooks report their own failures; the plumbing only enters the error state. */
static fmi2Status enter_error(ModelInstance *comp, const char *what)
{
    snprintf(comp->last_error, sizeof comp->last_error, "%s failed (see the message before)",
             what);
    comp->s.phase = PHASE_ERROR;
    return fmi2Error;
}

static const char *phase_name(int phase)
{
    switch (phase) {
    case PHASE_INSTANTIATED: return "the instantiated state";
    case PHASE_INITIALIZATION: return "initialization mode";
    case PHASE_STEP_COMPLETE: return "step mode (stepComplete)";
    case PHASE_TERMINATED: return "the terminated state";
    default: return "the error state";
    }
}

/* NULL, a component of another model's binary, a freed instance: 0. A component
 * of another sea-fmu model has the same layout up to `guid` and is told so. */
static int live(fmi2Component c)
{
    const ModelInstance *comp = (const ModelInstance *)c;
    if (comp == NULL || comp->magic != INSTANCE_MAGIC) {
        return 0;
    }
    if (comp->guid != THIS_GUID) {
        log_message(comp, fmi2Error, "this component was made by another FMU (GUID %s), "
                    "not by this %s binary (GUID %s)", comp->guid, MODEL_IDENTIFIER_STRING,
                    THIS_GUID);
        return 0;
    }
    return 1;
}

#define IN(p) (1u << (p))
#define ANY_PHASE (IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION) \
                   | IN(PHASE_STEP_COMPLETE) | IN(PHASE_TERMINATED) | IN(PHASE_ERROR))
/* FMI 2.0.4 table 4.2.4: getters in initialization mode and later, also in error */
#define GET_PHASES (IN(PHASE_INITIALIZATION) | IN(PHASE_STEP_COMPLETE) | IN(PHASE_TERMINATED) \
                    | IN(PHASE_ERROR))
#define SET_PHASES (IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION) | IN(PHASE_STEP_COMPLETE))

#if defined(__GNUC__)
#define COLD __attribute__((cold, noinline))
#else
#define COLD
#endif

static fmi2Status phase_error(fmi2Component c, const char *function) COLD;

/* fmi2OK if comp is a live instance of this model in one of the allowed phases;
 * otherwise fmi2Error, logged, and (for a live instance) the error state. */
static inline fmi2Status check_phase(fmi2Component c, const char *function, unsigned allowed)
{
    const ModelInstance *comp = (const ModelInstance *)c;
    if (comp != NULL && comp->magic == INSTANCE_MAGIC && comp->guid == THIS_GUID
        && (allowed & IN(comp->s.phase))) {
        return fmi2OK;
    }
    return phase_error(c, function);
}

static fmi2Status phase_error(fmi2Component c, const char *function)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (!live(c)) {
        return fmi2Error;
    }
    if (comp->s.phase == PHASE_ERROR) {
        log_message(comp, fmi2Error, "%s must not be called in the error state, which the "
                    "instance entered after: %s; call fmi2Reset, fmi2SetFMUstate or "
                    "fmi2FreeInstance", function, comp->last_error);
        return fmi2Error;
    }
    return fail(comp, "%s must not be called in %s", function, phase_name(comp->s.phase));
}

static fmi2Status not_null(ModelInstance *comp, const char *function, const void *p,
                           const char *what)
{
    if (p != NULL) {
        return fmi2OK;
    }
    return fail(comp, "%s: %s is NULL", function, what);
}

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

static fmi2Status check_vr(ModelInstance *comp, const char *function, fmi2ValueReference vr,
                           VariableType type)
{
    if (vr >= N_VARIABLES || MODEL_VARIABLES[vr].type != type) {
        return fail(comp, "%s: value reference %u is not a %s variable of %s", function,
                    (unsigned)vr, type_name(type), MODEL_IDENTIFIER_STRING);
    }
    return fmi2OK;
}

/* Checks shared by the getters and setters: phase, and the arrays when nvr > 0. */
static inline fmi2Status check_access(fmi2Component c, const char *function, unsigned phases,
                                      const fmi2ValueReference vr[], size_t nvr,
                                      const void *value)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_phase(c, function, phases) != fmi2OK) {
        return fmi2Error;
    }
    if (nvr > 0 && (not_null(comp, function, vr, "the vr array") != fmi2OK
                    || not_null(comp, function, value, "the value array") != fmi2OK)) {
        return fmi2Error;
    }
    return fmi2OK;
}

/* May the variable vr be set now? */
static fmi2Status check_settable(ModelInstance *comp, const char *function,
                                 fmi2ValueReference vr)
{
    const VariableInfo *v = &MODEL_VARIABLES[vr];
    int phase = comp->s.phase;
    if (v->causality == CAUSALITY_INPUT) {
        return fmi2OK;  /* the phase was checked by check_access */
    }
    if (v->causality == CAUSALITY_PARAMETER && v->variability != VARIABILITY_CONSTANT) {
        if (phase == PHASE_INSTANTIATED || phase == PHASE_INITIALIZATION) {
            return fmi2OK;
        }
        if (v->variability == VARIABILITY_TUNABLE && phase == PHASE_STEP_COMPLETE) {
            return fmi2OK;  /* the model picks the new value up at the next doStep */
        }
        return fail(comp, "%s: %s is a fixed parameter: it cannot change after "
                    "initialisation", function, v->name);
    }
    return fail(comp, "%s: %s is %s and cannot be set", function, v->name,
                v->causality == CAUSALITY_OUTPUT ? "an output" : "a local or a constant");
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
    static const char *known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                  "logStatusFatal", "logAll"};
    ModelInstance *comp = (ModelInstance *)c;
    size_t i, k;
    if (check_phase(c, "fmi2SetDebugLogging", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    if (nCategories > 0 && not_null(comp, "fmi2SetDebugLogging", categories,
                                    "categories") != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nCategories; i++) {
        int found = 0;
        for (k = 0; categories[i] != NULL && k < sizeof known / sizeof known[0]; k++) {
            found |= strcmp(categories[i], known[k]) == 0;
        }
        if (!found) {
            return fail(comp, "fmi2SetDebugLogging: unknown log category %s; the categories "
                        "are logStatusWarning, logStatusDiscard, logStatusError, "
                        "logStatusFatal, logAll", categories[i] ? categories[i] : "(NULL)");
        }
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
    if (functions == NULL) {
        return NULL;  /* nothing to log with */
    }
    memset(&tmp, 0, sizeof tmp);
    tmp.callbacks = *functions;
    tmp.instance_name = (char *)(instanceName ? instanceName : "(NULL)");
    if (instanceName == NULL) {
        log_message(&tmp, fmi2Error, "fmi2Instantiate: instanceName is NULL");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        log_message(&tmp, fmi2Error, "%s supports co-simulation only", MODEL_IDENTIFIER_STRING);
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, THIS_GUID) != 0) {
        log_message(&tmp, fmi2Error, "wrong GUID %s; this %s binary has %s",
                    fmuGUID ? fmuGUID : "(NULL)", MODEL_IDENTIFIER_STRING, THIS_GUID);
        return NULL;
    }
    comp = (ModelInstance *)calloc(1, sizeof *comp);
    if (comp == NULL) {
        log_message(&tmp, fmi2Fatal, "out of memory");
        return NULL;
    }
    comp->callbacks = tmp.callbacks;
    comp->instance_name = (char *)malloc(strlen(instanceName) + 1);
    if (comp->instance_name == NULL) {
        free(comp);
        log_message(&tmp, fmi2Fatal, "out of memory");
        return NULL;
    }
    strcpy(comp->instance_name, instanceName);
    comp->magic = INSTANCE_MAGIC;
    comp->guid = THIS_GUID;
    comp->logging_on = loggingOn ? 1 : 0;
    comp->s.phase = PHASE_INSTANTIATED;
    set_start_values(comp);
    return comp;
}

static void free_state(SavedState *state)
{
    memset(state->magic, 0, sizeof state->magic);
    free(state);
}

void fmi2FreeInstance(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (!live(c)) {
        return;
    }
    while (comp->states != NULL) {  /* states the host did not free */
        SavedState *next = comp->states->next;
        free_state(comp->states);
        comp->states = next;
    }
    comp->magic = 0;
    free(comp->instance_name);
    free(comp);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime)
{
    ModelInstance *comp = (ModelInstance *)c;
    char a[40], b[40];
    (void)toleranceDefined;
    (void)tolerance;
    if (check_phase(c, "fmi2SetupExperiment", IN(PHASE_INSTANTIATED)) != fmi2OK) {
        return fmi2Error;
    }
    if (!isfinite(startTime)) {
        format_double(a, sizeof a, startTime);
        return fail(comp, "fmi2SetupExperiment: startTime must be finite, got %s", a);
    }
    if (stopTimeDefined && !(stopTime >= startTime)) {
        format_double(a, sizeof a, startTime);
        format_double(b, sizeof b, stopTime);
        return fail(comp, "fmi2SetupExperiment: stopTime %s s is before startTime %s s", b, a);
    }
    comp->s.t0 = startTime;
    comp->s.t_base = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_phase(c, "fmi2EnterInitializationMode", IN(PHASE_INSTANTIATED)) != fmi2OK) {
        return fmi2Error;
    }
    comp->s.phase = PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_phase(c, "fmi2ExitInitializationMode", IN(PHASE_INITIALIZATION)) != fmi2OK) {
        return fmi2Error;
    }
    if (model_initialize(comp) != fmi2OK) {
        return enter_error(comp, "fmi2ExitInitializationMode");
    }
    comp->s.t_base = comp->s.t0;
    comp->s.n = 0;
    comp->s.h = model_sample_time(&comp->s);
    comp->s.phase = PHASE_STEP_COMPLETE;
    model_refresh(comp);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_phase(c, "fmi2Terminate", IN(PHASE_STEP_COMPLETE)) != fmi2OK) {
        return fmi2Error;
    }
    comp->s.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_phase(c, "fmi2Reset", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    memset(&comp->s, 0, sizeof comp->s);
    comp->s.phase = PHASE_INSTANTIATED;
    comp->last_error[0] = '\0';
    set_start_values(comp);
    return fmi2OK;
}

/* ------------------------------------------------------------------ get / set */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi2GetReal", GET_PHASES, vr, nvr, value) != fmi2OK) {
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
    if (check_access(c, "fmi2GetInteger", GET_PHASES, vr, nvr, value) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2GetInteger", vr[i], TYPE_INTEGER) != fmi2OK) {
            return fmi2Error;
        }
        value[i] = (fmi2Integer)comp->s.value[vr[i]];  /* integral: set as an int or checked */
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi2GetBoolean", GET_PHASES, vr, nvr, value) != fmi2OK) {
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
    if (check_access(c, "fmi2GetString", GET_PHASES, vr, nvr, value) != fmi2OK) {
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
    if (check_access(c, "fmi2SetReal", SET_PHASES, vr, nvr, value) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {  /* check all first: a refused call changes nothing */
        if (check_vr(comp, "fmi2SetReal", vr[i], TYPE_REAL) != fmi2OK
            || check_settable(comp, "fmi2SetReal", vr[i]) != fmi2OK) {
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        comp->s.value[vr[i]] = value[i];
    }
    if (comp->s.phase == PHASE_STEP_COMPLETE) {
        model_refresh(comp);
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi2SetInteger", SET_PHASES, vr, nvr, value) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2SetInteger", vr[i], TYPE_INTEGER) != fmi2OK
            || check_settable(comp, "fmi2SetInteger", vr[i]) != fmi2OK) {
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        comp->s.value[vr[i]] = (double)value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, "fmi2SetBoolean", SET_PHASES, vr, nvr, value) != fmi2OK) {
        return fmi2Error;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, "fmi2SetBoolean", vr[i], TYPE_BOOLEAN) != fmi2OK
            || check_settable(comp, "fmi2SetBoolean", vr[i]) != fmi2OK) {
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) {
        comp->s.value[vr[i]] = value[i] ? 1.0 : 0.0;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[])
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_access(c, "fmi2SetString", SET_PHASES, vr, nvr, value) != fmi2OK) {
        return fmi2Error;
    }
    if (nvr > 0) {
        if (check_vr(comp, "fmi2SetString", vr[0], TYPE_STRING) != fmi2OK) {
            return fmi2Error;
        }
        return fail(comp, "fmi2SetString: %s is a constant and cannot be set",
                    MODEL_VARIABLES[vr[0]].name);
    }
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMU state */

/* The live state `state` of this instance, or NULL (then logged, and the error state). */
static SavedState *own_state(ModelInstance *comp, const char *function, const void *state)
{
    SavedState *p;
    for (p = comp->states; p != NULL; p = p->next) {
        if ((const void *)p == state) {
            break;
        }
    }
    if (p == NULL) {
        fail(comp, "%s: %p is not an FMU state of this %s instance (a state of another "
             "model or instance, a freed state, or not a state): refused without reading it",
             function, state, MODEL_IDENTIFIER_STRING);
        return NULL;
    }
    if (memcmp(p->magic, STATE_MAGIC, sizeof p->magic) != 0 || p->format != STATE_FORMAT
        || p->size != sizeof *p || strcmp(p->guid, THIS_GUID) != 0) {
        fail(comp, "%s: the FMU state at %p has a corrupted header", function, state);
        return NULL;
    }
    return p;
}

static SavedState *new_state(ModelInstance *comp, const char *function)
{
    SavedState *p = (SavedState *)calloc(1, sizeof *p);
    if (p == NULL) {
        fail(comp, "%s: out of memory", function);
        return NULL;
    }
    memcpy(p->magic, STATE_MAGIC, sizeof p->magic);
    p->format = STATE_FORMAT;
    p->size = (unsigned int)sizeof *p;
    strncpy(p->guid, THIS_GUID, sizeof p->guid - 1);
    p->next = comp->states;
    comp->states = p;
    return p;
}

static int integral(double x, double lo, double hi)
{
    return isfinite(x) && x == floor(x) && x >= lo && x <= hi;
}

/* Is `s` a state this instance may continue from? Normalises what derives from the
 * parameters (model_check_state). On a problem write it to msg and return 0. */
static int check_instance_state(const ModelInstance *comp, InstanceState *s, char *msg,
                                size_t size)
{
    int vr;
    (void)comp;  /* the model's own checks are all in model_check_state */
    if (s->phase < 0 || s->phase >= N_PHASES) {
        snprintf(msg, size, "its phase code %d is not one of 0..%d", s->phase, N_PHASES - 1);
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
                     type_name(v->type));
            return 0;
        }
    }
    if (s->phase == PHASE_STEP_COMPLETE || s->phase == PHASE_TERMINATED) {
        return model_check_state(s, msg, size);
    }
    memset(&s->model, 0, sizeof s->model);  /* rebuilt by fmi2ExitInitializationMode */
    return 1;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState *copy;
    if (check_phase(c, "fmi2GetFMUstate", ANY_PHASE) != fmi2OK
        || not_null(comp, "fmi2GetFMUstate", FMUstate, "FMUstate") != fmi2OK) {
        return fmi2Error;
    }
    copy = *FMUstate != NULL ? own_state(comp, "fmi2GetFMUstate", *FMUstate)
                             : new_state(comp, "fmi2GetFMUstate");
    if (copy == NULL) {
        return fmi2Error;
    }
    memcpy(&copy->s, &comp->s, sizeof copy->s);
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState *state;
    InstanceState candidate;
    char msg[512];
    if (check_phase(c, "fmi2SetFMUstate", ANY_PHASE) != fmi2OK
        || not_null(comp, "fmi2SetFMUstate", FMUstate, "the state") != fmi2OK) {
        return fmi2Error;
    }
    state = own_state(comp, "fmi2SetFMUstate", FMUstate);
    if (state == NULL) {
        return fmi2Error;
    }
    memcpy(&candidate, &state->s, sizeof candidate);
    if (!check_instance_state(comp, &candidate, msg, sizeof msg)) {
        return fail(comp, "fmi2SetFMUstate: the state is not valid: %s", msg);
    }
    memcpy(&comp->s, &candidate, sizeof comp->s);
    if (comp->s.phase == PHASE_ERROR) {
        snprintf(comp->last_error, sizeof comp->last_error,
                 "fmi2SetFMUstate restored a state saved in the error state");
    }
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState **link;
    if (check_phase(c, "fmi2FreeFMUstate", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    if (FMUstate == NULL || *FMUstate == NULL) {
        return fmi2OK;  /* FMI 2.0: a NULL state is ignored */
    }
    for (link = &comp->states; *link != NULL; link = &(*link)->next) {
        if ((void *)*link == *FMUstate) {
            SavedState *dead = *link;
            *link = dead->next;
            free_state(dead);
            *FMUstate = NULL;
            return fmi2OK;
        }
    }
    return fail(comp, "fmi2FreeFMUstate: %p is not a live FMU state of this %s instance "
                "(freed twice, or not made here)", *FMUstate, MODEL_IDENTIFIER_STRING);
}

/* Serialised state: SERIAL_MAGIC, format (u32), header size (u32), GUID (NUL-padded),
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

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_phase(c, "fmi2SerializedFMUstateSize", ANY_PHASE) != fmi2OK
        || not_null(comp, "fmi2SerializedFMUstateSize", size, "size") != fmi2OK
        || not_null(comp, "fmi2SerializedFMUstateSize", FMUstate, "the state") != fmi2OK
        || own_state(comp, "fmi2SerializedFMUstateSize", FMUstate) == NULL) {
        return fmi2Error;
    }
    *size = SERIAL_SIZE;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState *state;
    unsigned char *out = (unsigned char *)serializedState;
    uint32_t format = STATE_FORMAT, header = HEADER_SIZE;
    uint64_t n = sizeof(InstanceState), sum;
    if (check_phase(c, "fmi2SerializeFMUstate", ANY_PHASE) != fmi2OK
        || not_null(comp, "fmi2SerializeFMUstate", FMUstate, "the state") != fmi2OK
        || not_null(comp, "fmi2SerializeFMUstate", serializedState, "the buffer") != fmi2OK) {
        return fmi2Error;
    }
    state = own_state(comp, "fmi2SerializeFMUstate", FMUstate);
    if (state == NULL) {
        return fmi2Error;
    }
    if (size < SERIAL_SIZE) {
        return fail(comp, "fmi2SerializeFMUstate: a buffer of %lu bytes is too small (%lu "
                    "needed, see fmi2SerializedFMUstateSize)", (unsigned long)size,
                    (unsigned long)SERIAL_SIZE);
    }
    sum = fnv1a((const unsigned char *)&state->s, sizeof state->s);
    memset(out, 0, HEADER_SIZE);
    memcpy(out, SERIAL_MAGIC, 8);
    memcpy(out + 8, &format, 4);
    memcpy(out + 12, &header, 4);
    strncpy((char *)out + 16, THIS_GUID, STATE_GUID_FIELD - 1);
    memcpy(out + 16 + STATE_GUID_FIELD, &n, 8);
    memcpy(out + 24 + STATE_GUID_FIELD, &sum, 8);
    memcpy(out + HEADER_SIZE, &state->s, sizeof state->s);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    ModelInstance *comp = (ModelInstance *)c;
    const unsigned char *in = (const unsigned char *)serializedState;
    uint32_t format = 0, header = 0;
    uint64_t n = 0, sum = 0;
    char guid[STATE_GUID_FIELD], msg[512];
    InstanceState candidate;
    SavedState *state;
    const char *why = NULL;
    if (check_phase(c, "fmi2DeSerializeFMUstate", ANY_PHASE) != fmi2OK
        || not_null(comp, "fmi2DeSerializeFMUstate", FMUstate, "FMUstate") != fmi2OK
        || not_null(comp, "fmi2DeSerializeFMUstate", serializedState, "the data") != fmi2OK) {
        return fmi2Error;
    }
    if (*FMUstate != NULL && own_state(comp, "fmi2DeSerializeFMUstate", *FMUstate) == NULL) {
        return fmi2Error;
    }
    if (size < HEADER_SIZE) {
        why = "shorter than the header";
    } else {
        memcpy(&format, in + 8, 4);
        memcpy(&header, in + 12, 4);
        memcpy(guid, in + 16, STATE_GUID_FIELD);
        guid[STATE_GUID_FIELD - 1] = '\0';
        memcpy(&n, in + 16 + STATE_GUID_FIELD, 8);
        memcpy(&sum, in + 24 + STATE_GUID_FIELD, 8);
        if (memcmp(in, SERIAL_MAGIC, 8) != 0) {
            why = "no sea-fmu state magic (not a serialised state, or an older format)";
        } else if (format != STATE_FORMAT || header != HEADER_SIZE) {
            why = "another format version";
        } else if (strcmp(guid, THIS_GUID) != 0) {
            why = "made by another model or build (its GUID differs)";
        } else if (n != sizeof(InstanceState) || size != SERIAL_SIZE) {
            why = "truncated or padded (its size does not match)";
        } else if (fnv1a(in + HEADER_SIZE, sizeof(InstanceState)) != sum) {
            why = "corrupted (checksum mismatch)";
        }
    }
    if (why != NULL) {
        return fail(comp, "fmi2DeSerializeFMUstate: %lu bytes are not a serialised state of "
                    "this %s binary (GUID %s): %s", (unsigned long)size,
                    MODEL_IDENTIFIER_STRING, THIS_GUID, why);
    }
    memcpy(&candidate, in + HEADER_SIZE, sizeof candidate);
    if (!check_instance_state(comp, &candidate, msg, sizeof msg)) {
        return fail(comp, "fmi2DeSerializeFMUstate: the state is not valid: %s", msg);
    }
    state = *FMUstate != NULL ? (SavedState *)*FMUstate
                              : new_state(comp, "fmi2DeSerializeFMUstate");
    if (state == NULL) {
        return fmi2Error;
    }
    memcpy(&state->s, &candidate, sizeof state->s);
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
    if (check_phase(c, "fmi2GetDirectionalDerivative", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    return fail((ModelInstance *)c, "providesDirectionalDerivative is false: "
                "fmi2GetDirectionalDerivative is not provided");
}

/* ------------------------------------------------------------------ co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (check_phase(c, "fmi2SetRealInputDerivatives", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    return fail((ModelInstance *)c, "canInterpolateInputs is false: "
                "fmi2SetRealInputDerivatives is not provided");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    if (check_phase(c, "fmi2GetRealOutputDerivatives", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    return fail((ModelInstance *)c, "maxOutputDerivativeOrder is 0: "
                "fmi2GetRealOutputDerivatives is not provided");
}

/* Whole number of samples of `ts` in the step h (1e-9 relative), or 0 with msg. */
static long samples_in_step(double h, double ts, char *msg, size_t size)
{
    char a[40], b[40], q[40];
    double ratio = h / ts, m = nearbyint(ratio);
    if (m >= 1.0 && fabs(ratio - m) <= STEP_RTOL * m && m <= MAX_SAMPLES) {
        return (long)m;
    }
    format_double(a, sizeof a, h);
    format_double(b, sizeof b, ts);
    format_double(q, sizeof q, ratio);
    if (!(m >= 1.0 && fabs(ratio - m) <= STEP_RTOL * m)) {
        snprintf(msg, size, "communication step size %s s is not a whole number of samples "
                 "Ts = %s s (h/Ts = %s); the controller accepts h = m Ts for m = 1, 2, ...",
                 a, b, q);
        return 0;
    }
    if (m > MAX_SAMPLES) {
        snprintf(msg, size, "communication step size %s s is %s samples Ts = %s s; at most "
                 "%d samples are allowed per step", a, q, b, MAX_SAMPLES);
        return 0;
    }
    return (long)m;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    ModelInstance *comp = (ModelInstance *)c;
    double t = currentCommunicationPoint, h = communicationStepSize, expected, ts;
    char a[40], b[40], msg[512];
    int vr;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (check_phase(c, "fmi2DoStep", IN(PHASE_STEP_COMPLETE)) != fmi2OK) {
        return fmi2Error;
    }
    if (!(isfinite(h) && h > 0.0)) {
        format_double(a, sizeof a, h);
        return fail(comp, "communication step size must be finite and > 0, got %s s", a);
    }
    ts = model_sample_time(&comp->s);
    if (ts > 0.0 && samples_in_step(h, ts, msg, sizeof msg) == 0) {
        return fail(comp, "%s", msg);
    }
    expected = instance_time(comp);
    if (!(fabs(t - expected) <= TIME_STEP_FRACTION * h + TIME_RTOL * fabs(expected))) {
        format_double(a, sizeof a, t);
        format_double(b, sizeof b, expected);
        return fail(comp, "doStep at currentCommunicationPoint = %s s, but the FMU is at "
                    "t = %s s", a, b);
    }
    for (vr = 0; vr < N_VARIABLES; vr++) {
        if (MODEL_VARIABLES[vr].causality == CAUSALITY_INPUT && !isfinite(comp->s.value[vr])) {
            format_double(a, sizeof a, t);
            return fail(comp, "doStep at t = %s s rejected: input %s must be finite, got %s",
                        a, MODEL_VARIABLES[vr].name,
                        isnan(comp->s.value[vr]) ? "nan" : "inf");
        }
    }
    if (model_do_step(comp, t, h) != fmi2OK) {
        return enter_error(comp, "fmi2DoStep");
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
    if (check_phase(c, "fmi2CancelStep", ANY_PHASE) != fmi2OK) {
        return fmi2Error;
    }
    return fail((ModelInstance *)c, "fmi2CancelStep: fmi2DoStep is synchronous, there is no "
                "step in progress to cancel");
}

/* fmi2Get*Status: in step mode or terminated; only fmi2LastSuccessfulTime is known. */
static fmi2Status check_status_call(fmi2Component c, const char *function, const void *value)
{
    if (check_phase(c, function, IN(PHASE_STEP_COMPLETE) | IN(PHASE_TERMINATED)) != fmi2OK
        || not_null((ModelInstance *)c, function, value, "value") != fmi2OK) {
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    if (check_status_call(c, "fmi2GetStatus", value) != fmi2OK) {
        return fmi2Error;
    }
    return fmi2Discard;  /* no asynchronous step: no status to report */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    if (check_status_call(c, "fmi2GetRealStatus", value) != fmi2OK) {
        return fmi2Error;
    }
    if (s == fmi2LastSuccessfulTime) {
        *value = instance_time((ModelInstance *)c);
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    if (check_status_call(c, "fmi2GetIntegerStatus", value) != fmi2OK) {
        return fmi2Error;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    if (check_status_call(c, "fmi2GetBooleanStatus", value) != fmi2OK) {
        return fmi2Error;
    }
    if (s == fmi2Terminated) {
        *value = fmi2False;  /* the FMU never asks to stop */
        return fmi2OK;
    }
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    if (check_status_call(c, "fmi2GetStringStatus", value) != fmi2OK) {
        return fmi2Error;
    }
    return fmi2Discard;
}
