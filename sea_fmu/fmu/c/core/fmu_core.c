/*
 * fmu_core.c - what every sea-fmu native FMU does whatever its FMI version and
 * interface: the instance, the state machine, the start values, get and set, the
 * FMU states and their serialisation, logging and error text.
 *
 * No physics and no FMI type here: the model is reached through the hooks of
 * fmu_core.h, the host through the adapter's FmuApi and logger.
 *
 * Robustness rules:
 * - A call not allowed in the current state, a NULL argument that must not be
 *   NULL, an unknown value reference, a fixed parameter set after initialisation:
 *   FMU_ERROR with a logged reason, and the instance enters the error state ("the
 *   simulation cannot be continued"), from which reset, setting a state saved
 *   earlier, the getters and freeInstance lead on.
 * - An FMU state is only used if it is on the instance's own list of live states
 *   (made by its getFMUState or deserializeFMUState and not freed): a state of
 *   another model or instance, a freed state or any other pointer is refused
 *   without being read. Its header (magic, format, size, GUID) is checked too,
 *   and its content is validated before it replaces the instance's state
 *   (model_check_state rebuilds everything that is a size or derives from the
 *   parameters).
 * - A serialised state carries magic, format, the GUID, the payload size and a
 *   checksum; anything else (truncated, garbage, another model's) is refused.
 *
 * There is no global mutable state: everything lives in the ModelInstance, so any
 * number of instances coexist in one process.
 */
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_core.h"

#define INSTANCE_MAGIC 0x53454146ul  /* "SEAF": fits the 32-bit unsigned long of win64 */
#define STATE_MAGIC "SEAFMUst"
#define STATE_FORMAT 2u
#define SERIAL_MAGIC "SEAFMUS2"

#if defined(__GNUC__)
#define COLD __attribute__((cold, noinline))
#else
#define COLD
#endif

static const char THIS_GUID[] = MODEL_GUID;

/* getters from initialization mode on, also in the error state; setters until stepping */
#define GET_PHASES (FMU_ANY_PHASE & ~FMU_IN(PHASE_INSTANTIATED))
#define SET_PHASES (FMU_IN(PHASE_INSTANTIATED) | FMU_IN(PHASE_INITIALIZATION) \
                    | FMU_IN(PHASE_STEP_COMPLETE) | FMU_IN(PHASE_EVENT) \
                    | FMU_IN(PHASE_CONTINUOUS))
#define RUNNING (FMU_IN(PHASE_STEP_COMPLETE) | FMU_IN(PHASE_EVENT) | FMU_IN(PHASE_CONTINUOUS))

/* ------------------------------------------------------------------ helpers */

double instance_time(const ModelInstance *comp)
{
    return comp->s.t_base + (double)comp->s.n * comp->s.h;
}

static const char *category_of(FmuStatus status)
{
    switch (status) {
    case FMU_WARNING: return "logStatusWarning";
    case FMU_DISCARD: return "logStatusDiscard";
    case FMU_ERROR: return "logStatusError";
    case FMU_FATAL: return "logStatusFatal";
    default: return "logAll";
    }
}

static void vlog(const ModelInstance *comp, FmuStatus status, const char *fmt, va_list args)
{
    char message[1024];
    if (comp == NULL || comp->logger == NULL || (status == FMU_OK && !comp->logging_on)) {
        return;
    }
    vsnprintf(message, sizeof message, fmt, args);
    comp->logger(comp, status, category_of(status), message);
}

void fmu_log(const ModelInstance *comp, FmuStatus status, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vlog(comp, status, fmt, args);
    va_end(args);
}

FmuStatus fmu_fail(ModelInstance *comp, const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vsnprintf(comp->last_error, sizeof comp->last_error, fmt, args);
    va_end(args);
    fmu_log(comp, FMU_ERROR, "%s", comp->last_error);
    comp->s.phase = PHASE_ERROR;
    return FMU_ERROR;
}

FmuStatus fmu_refuse(void *c, const char *fn, const char *fmt, ...)
{
    char text[448];
    va_list args;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    return fmu_fail((ModelInstance *)c, "%s: %s", fn, text);
}


/* The hooks report their own failures; the core only enters the error state. */
static FmuStatus enter_error(ModelInstance *comp, const char *what)
{
    snprintf(comp->last_error, sizeof comp->last_error, "%s failed (see the message before)",
             what);
    comp->s.phase = PHASE_ERROR;
    return FMU_ERROR;
}

static const char *phase_name(const ModelInstance *comp, int phase)
{
    switch (phase) {
    case PHASE_INSTANTIATED: return "the instantiated state";
    case PHASE_INITIALIZATION: return "initialization mode";
    case PHASE_STEP_COMPLETE: return comp->api->step_mode;
    case PHASE_TERMINATED: return "the terminated state";
    case PHASE_EVENT: return "event mode";
    case PHASE_CONTINUOUS: return "continuous-time mode";
    default: return "the error state";
    }
}

/* NULL, a component of another model's binary, a freed instance: 0. A component of
 * another sea-fmu model has the same layout up to `logger` and is told so. */
static int live(const void *c)
{
    const ModelInstance *comp = (const ModelInstance *)c;
    if (comp == NULL || comp->magic != INSTANCE_MAGIC) {
        return 0;
    }
    if (comp->guid != THIS_GUID) {
        fmu_log(comp, FMU_ERROR, "this component was made by another FMU (GUID %s), not by "
                "this %s binary (GUID %s)", comp->guid, MODEL_IDENTIFIER_STRING, THIS_GUID);
        return 0;
    }
    return 1;
}

static FmuStatus phase_error(void *c, const char *fn) COLD;

FmuStatus fmu_check_phase(void *c, const char *fn, unsigned allowed)
{
    const ModelInstance *comp = (const ModelInstance *)c;
    if (comp != NULL && comp->magic == INSTANCE_MAGIC && comp->guid == THIS_GUID
        && (allowed & FMU_IN(comp->s.phase))) {
        return FMU_OK;
    }
    return phase_error(c, fn);
}

static FmuStatus phase_error(void *c, const char *fn)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (!live(c)) {
        return FMU_ERROR;
    }
    if (comp->s.phase == PHASE_ERROR) {
        fmu_log(comp, FMU_ERROR, "%s must not be called in the error state, which the "
                "instance entered after: %s; call %s, %s or %s", fn, comp->last_error,
                comp->api->reset, comp->api->set_state, comp->api->free_instance);
        return FMU_ERROR;
    }
    return fmu_fail(comp, "%s must not be called in %s", fn, phase_name(comp, comp->s.phase));
}

static FmuStatus not_null(ModelInstance *comp, const char *fn, const void *p, const char *what)
{
    if (p != NULL) {
        return FMU_OK;
    }
    return fmu_fail(comp, "%s: %s is NULL", fn, what);
}

FmuStatus fmu_refuse_null(void *c, const char *fn, unsigned allowed, const char *what)
{
    if (fmu_check_phase(c, fn, allowed) != FMU_OK) {
        return FMU_ERROR;
    }
    return fmu_fail((ModelInstance *)c, "%s: %s is NULL", fn, what);
}

FmuStatus fmu_not_provided(void *c, const char *fn, const char *why)
{
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK) {
        return FMU_ERROR;
    }
    return fmu_fail((ModelInstance *)c, "%s is not provided: %s", fn, why);
}

FmuStatus fmu_no_variables_of_type(void *c, const char *fn, const unsigned int vr[],
                                   size_t nvr)
{
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK) {
        return FMU_ERROR;
    }
    if (nvr == 0) {
        return FMU_OK;
    }
    return fmu_fail((ModelInstance *)c, "%s: %s has no variable of this type (value reference "
                "%u)", fn, MODEL_IDENTIFIER_STRING, vr ? (unsigned)vr[0] : 0u);
}

static void set_start_values(ModelInstance *comp)
{
    int vr;
    for (vr = 0; vr < N_VARIABLES; vr++) {
        comp->s.value[vr] = MODEL_VARIABLES[vr].start;
    }
}

/* ------------------------------------------------------------------ instance */

static const char *kind_refusal(FmuKind kind)
{
    if (kind == KIND_COSIMULATION && !FMU_COSIMULATION) {
        return "supports model exchange only";
    }
    if (kind == KIND_MODEL_EXCHANGE && !FMU_MODEL_EXCHANGE) {
        return "supports co-simulation only";
    }
    return NULL;
}

/* Why the instance is refused, logged through `tmp`; 0 if it is not. */
static int refused(ModelInstance *tmp, const char *fn, const char *name, const char *token,
                   FmuKind kind, const char *refusal)
{
    if (name == NULL) {
        fmu_log(tmp, FMU_ERROR, "%s: instanceName is NULL", fn);
    } else if (kind_refusal(kind) != NULL) {
        fmu_log(tmp, FMU_ERROR, "%s %s", MODEL_IDENTIFIER_STRING, kind_refusal(kind));
    } else if (token == NULL || strcmp(token, THIS_GUID) != 0) {
        fmu_log(tmp, FMU_ERROR, "wrong %s %s; this %s binary has %s", tmp->api->token,
                token ? token : "(NULL)", MODEL_IDENTIFIER_STRING, THIS_GUID);
    } else if (refusal != NULL) {
        fmu_log(tmp, FMU_ERROR, "%s: %s", fn, refusal);
    } else {
        return 0;
    }
    return 1;
}

ModelInstance *fmu_instantiate(const FmuApi *api, FmuKind kind, const char *fn,
                               const char *name, const char *token, int logging_on,
                               void *host_env, FmuHostFunction host_logger, FmuLogger logger,
                               const char *refusal)
{
    ModelInstance tmp, *comp;
    memset(&tmp, 0, sizeof tmp);
    tmp.api = api;
    tmp.host_env = host_env;
    tmp.host_logger = host_logger;
    tmp.logger = logger;
    tmp.instance_name = (char *)(name ? name : "(NULL)");
    if (refused(&tmp, fn, name, token, kind, refusal)) {
        return NULL;
    }
    comp = (ModelInstance *)calloc(1, sizeof *comp);
    if (comp == NULL || (comp->instance_name = (char *)malloc(strlen(name) + 1)) == NULL) {
        free(comp);
        fmu_log(&tmp, FMU_FATAL, "out of memory");
        return NULL;
    }
    strcpy(comp->instance_name, name);
    comp->api = api;
    comp->kind = kind;
    comp->host_env = host_env;
    comp->host_logger = host_logger;
    comp->logger = logger;
    comp->magic = INSTANCE_MAGIC;
    comp->guid = THIS_GUID;
    comp->logging_on = logging_on ? 1 : 0;
    comp->s.phase = PHASE_INSTANTIATED;
    set_start_values(comp);
#if MODEL_RESOURCES
    if (!model_open(comp)) {
        fmu_log(&tmp, FMU_FATAL, "out of memory");
        comp->magic = 0;
        free(comp->instance_name);
        free(comp);
        return NULL;
    }
#endif
    return comp;
}

static void free_saved(SavedState *state)
{
    memset(state->magic, 0, sizeof state->magic);
    free(state);
}

void fmu_free_instance(void *c)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (!live(c)) {
        return;
    }
    while (comp->states != NULL) {  /* states the host did not free */
        SavedState *next = comp->states->next;
        free_saved(comp->states);
        comp->states = next;
    }
#if MODEL_RESOURCES
    model_close(comp);
#endif
    comp->magic = 0;
    free(comp->instance_name);
    free(comp);
}

static int known_category(const char *category)
{
    static const char *known[] = {"logStatusWarning", "logStatusDiscard", "logStatusError",
                                  "logStatusFatal", "logAll"};
    size_t k;
    for (k = 0; category != NULL && k < sizeof known / sizeof known[0]; k++) {
        if (strcmp(category, known[k]) == 0) {
            return 1;
        }
    }
    return 0;
}

FmuStatus fmu_set_debug_logging(void *c, const char *fn, int on, size_t n,
                                const char *const categories[])
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK
        || (n > 0 && not_null(comp, fn, categories, "categories") != FMU_OK)) {
        return FMU_ERROR;
    }
    for (i = 0; i < n; i++) {
        if (!known_category(categories[i])) {
            return fmu_fail(comp, "%s: unknown log category %s; the categories are "
                        "logStatusWarning, logStatusDiscard, logStatusError, logStatusFatal, "
                        "logAll", fn, categories[i] ? categories[i] : "(NULL)");
        }
    }
    comp->logging_on = on ? 1 : 0;
    return FMU_OK;
}

FmuStatus fmu_setup_experiment(void *c, const char *fn, double start, int stop_defined,
                               double stop)
{
    ModelInstance *comp = (ModelInstance *)c;
    char a[40], b[40];
    if (fmu_check_phase(c, fn, FMU_IN(PHASE_INSTANTIATED)) != FMU_OK) {
        return FMU_ERROR;
    }
    if (!isfinite(start)) {
        sea_format_double(a, sizeof a, start);
        return fmu_fail(comp, "%s: startTime must be finite, got %s", fn, a);
    }
    if (stop_defined && !(stop >= start)) {
        sea_format_double(a, sizeof a, start);
        sea_format_double(b, sizeof b, stop);
        return fmu_fail(comp, "%s: stopTime %s s is before startTime %s s", fn, b, a);
    }
    comp->s.t0 = start;
    comp->s.t_base = start;
    return FMU_OK;
}

FmuStatus fmu_enter_initialization(void *c, const char *fn)
{
    if (fmu_check_phase(c, fn, FMU_IN(PHASE_INSTANTIATED)) != FMU_OK) {
        return FMU_ERROR;
    }
    ((ModelInstance *)c)->s.phase = PHASE_INITIALIZATION;
    return FMU_OK;
}

FmuStatus fmu_enter_initialization_at(void *c, const char *fn, double start, int stop_defined,
                                      double stop)
{
    if (fmu_setup_experiment(c, fn, start, stop_defined, stop) != FMU_OK) {
        return FMU_ERROR;
    }
    return fmu_enter_initialization(c, fn);
}

FmuStatus fmu_exit_initialization(void *c, const char *fn)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmu_check_phase(c, fn, FMU_IN(PHASE_INITIALIZATION)) != FMU_OK) {
        return FMU_ERROR;
    }
    if (model_initialize(comp) != FMU_OK) {
        return enter_error(comp, fn);
    }
    if (comp->kind == KIND_MODEL_EXCHANGE) {
        comp->s.phase = PHASE_EVENT;  /* the model set its clock: t_base = t0, h = 0 */
        return FMU_OK;
    }
    comp->s.t_base = comp->s.t0;
    comp->s.n = 0;
    comp->s.h = model_sample_time(&comp->s);
    comp->s.phase = PHASE_STEP_COMPLETE;
    model_refresh(comp);
    return FMU_OK;
}

FmuStatus fmu_terminate(void *c, const char *fn)
{
    if (fmu_check_phase(c, fn, RUNNING) != FMU_OK) {
        return FMU_ERROR;
    }
#if MODEL_RESOURCES
    model_close((ModelInstance *)c);
#endif
    ((ModelInstance *)c)->s.phase = PHASE_TERMINATED;
    return FMU_OK;
}

FmuStatus fmu_reset(void *c, const char *fn)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK) {
        return FMU_ERROR;
    }
#if MODEL_RESOURCES
    model_close(comp);
#endif
    memset(&comp->s, 0, sizeof comp->s);
    comp->s.phase = PHASE_INSTANTIATED;
    comp->last_error[0] = '\0';
    set_start_values(comp);
#if MODEL_RESOURCES
    if (!model_open(comp)) {
        return fmu_fail(comp, "%s: out of memory", fn);
    }
#endif
    return FMU_OK;
}

/* ------------------------------------------------------------------ get / set */

static FmuStatus check_vr(ModelInstance *comp, const char *fn, unsigned int vr,
                          VariableType type)
{
    if (vr >= N_VARIABLES || MODEL_VARIABLES[vr].type != type) {
        return fmu_fail(comp, "%s: value reference %u is not a %s variable of %s", fn,
                    (unsigned)vr, comp->api->type_names[type], MODEL_IDENTIFIER_STRING);
    }
    return FMU_OK;
}

/* Phase, the arrays when nvr > 0, and nvalues == nvr (every variable is a scalar). */
static FmuStatus check_access(void *c, const char *fn, unsigned phases,
                              const unsigned int vr[], size_t nvr, const void *values,
                              size_t nvalues)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (fmu_check_phase(c, fn, phases) != FMU_OK) {
        return FMU_ERROR;
    }
    if (nvr > 0 && (not_null(comp, fn, vr, comp->api->vr_array) != FMU_OK
                    || not_null(comp, fn, values, comp->api->value_array) != FMU_OK)) {
        return FMU_ERROR;
    }
    if (nvalues != nvr) {
        return fmu_fail(comp, "%s: nValues = %lu but nValueReferences = %lu (every variable of "
                    "%s is a scalar)", fn, (unsigned long)nvalues, (unsigned long)nvr,
                    MODEL_IDENTIFIER_STRING);
    }
    return FMU_OK;
}

/* Every value reference of a getter is a variable of `type` (or, for Reals in FMI 3.0,
 * the independent variable "time"). */
static FmuStatus check_get(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                           const void *values, size_t nvalues, VariableType type)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, fn, GET_PHASES, vr, nvr, values, nvalues) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        int is_time = type == TYPE_REAL && comp->api->time_variable && vr[i] == N_VARIABLES;
        if (!is_time && check_vr(comp, fn, vr[i], type) != FMU_OK) {
            return FMU_ERROR;
        }
    }
    return FMU_OK;
}

/* May the variable vr be set now? */
static FmuStatus check_settable(ModelInstance *comp, const char *fn, unsigned int vr)
{
    const VariableInfo *v = &MODEL_VARIABLES[vr];
    int phase = comp->s.phase;
    if (v->causality == CAUSALITY_INPUT) {
        return FMU_OK;  /* the phase was checked by check_access */
    }
    if (v->causality == CAUSALITY_PARAMETER && v->variability != VARIABILITY_CONSTANT) {
        if (phase == PHASE_INSTANTIATED || phase == PHASE_INITIALIZATION) {
            return FMU_OK;
        }
        if (v->variability == VARIABILITY_TUNABLE && (FMU_IN(phase) & RUNNING)) {
            return FMU_OK;  /* the model picks the new value up at the next step */
        }
        return fmu_fail(comp, "%s: %s is a fixed parameter: it cannot change after "
                    "initialisation", fn, v->name);
    }
    return fmu_fail(comp, "%s: %s is %s and cannot be set", fn, v->name,
                v->causality == CAUSALITY_OUTPUT ? "an output" : "a local or a constant");
}

/* Check all first: a refused call changes nothing. */
static FmuStatus check_set(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                           const void *values, size_t nvalues, VariableType type)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_access(c, fn, SET_PHASES, vr, nvr, values, nvalues) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        if (check_vr(comp, fn, vr[i], type) != FMU_OK
            || check_settable(comp, fn, vr[i]) != FMU_OK) {
            return FMU_ERROR;
        }
    }
    return FMU_OK;
}

FmuStatus fmu_get_real(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                       double values[], size_t nvalues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_get(c, fn, vr, nvr, values, nvalues, TYPE_REAL) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        values[i] = vr[i] == N_VARIABLES ? instance_time(comp) : comp->s.value[vr[i]];
    }
    return FMU_OK;
}

FmuStatus fmu_get_integer(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                          int values[], size_t nvalues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_get(c, fn, vr, nvr, values, nvalues, TYPE_INTEGER) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        values[i] = (int)comp->s.value[vr[i]];  /* integral: set as an int or checked */
    }
    return FMU_OK;
}

static void put_boolean(FmuBooleans out, size_t i, int value)
{
    if (out.width == sizeof(int)) {
        ((int *)out.data)[i] = value;
    } else {
        ((unsigned char *)out.data)[i] = (unsigned char)value;
    }
}

static int boolean_at(FmuBooleans in, size_t i)
{
    if (in.width == sizeof(int)) {
        return ((const int *)in.data)[i] != 0;
    }
    return ((const unsigned char *)in.data)[i] != 0;
}

FmuStatus fmu_get_boolean(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                          FmuBooleans values, size_t nvalues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_get(c, fn, vr, nvr, values.data, nvalues, TYPE_BOOLEAN) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        put_boolean(values, i, comp->s.value[vr[i]] != 0.0);
    }
    return FMU_OK;
}

FmuStatus fmu_get_string(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                         const char *values[], size_t nvalues)
{
    size_t i;
    if (check_get(c, fn, vr, nvr, values, nvalues, TYPE_STRING) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nvr; i++) {
#if MODEL_RESOURCES
        values[i] = model_get_string((const ModelInstance *)c, vr[i]);
#else
        values[i] = MODEL_VARIABLES[vr[i]].string_start;
#endif
    }
    return FMU_OK;
}

FmuStatus fmu_set_real(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                       const double values[], size_t nvalues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_set(c, fn, vr, nvr, values, nvalues, TYPE_REAL) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        comp->s.value[vr[i]] = values[i];
    }
    if (FMU_IN(comp->s.phase) & RUNNING) {
        model_refresh(comp);
    }
    return FMU_OK;
}

FmuStatus fmu_set_integer(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                          const int values[], size_t nvalues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_set(c, fn, vr, nvr, values, nvalues, TYPE_INTEGER) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        comp->s.value[vr[i]] = (double)values[i];
    }
    return FMU_OK;
}

FmuStatus fmu_set_boolean(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                          FmuBooleans values, size_t nvalues)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (check_set(c, fn, vr, nvr, values.data, nvalues, TYPE_BOOLEAN) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nvr; i++) {
        comp->s.value[vr[i]] = boolean_at(values, i) ? 1.0 : 0.0;
    }
    return FMU_OK;
}

FmuStatus fmu_set_string(void *c, const char *fn, const unsigned int vr[], size_t nvr,
                         const char *const values[], size_t nvalues)
{
    ModelInstance *comp = (ModelInstance *)c;
    if (check_access(c, fn, SET_PHASES, vr, nvr, values, nvalues) != FMU_OK) {
        return FMU_ERROR;
    }
#if MODEL_RESOURCES
    if (check_set(c, fn, vr, nvr, values, nvalues, TYPE_STRING) != FMU_OK) {
        return FMU_ERROR;
    }
    {
        size_t i;
        for (i = 0; i < nvr; i++) {
            if (model_set_string(comp, fn, vr[i], values[i]) != FMU_OK) {
                return FMU_ERROR;
            }
        }
    }
#else
    if (nvr > 0) {
        if (check_vr(comp, fn, vr[0], TYPE_STRING) != FMU_OK) {
            return FMU_ERROR;
        }
        return fmu_fail(comp, "%s: %s is a constant and cannot be set", fn,
                    MODEL_VARIABLES[vr[0]].name);
    }
#endif
    return FMU_OK;
}

/* ------------------------------------------------------------------ FMU state */

/* A model without FMU states (MODEL_NO_FMU_STATE "<why>") refuses every state call. */
#ifdef MODEL_NO_FMU_STATE
#define REFUSE_WITHOUT_STATE(c, fn) \
    return fmu_not_provided(c, fn, "canGetAndSetFMUstate is false: " MODEL_NO_FMU_STATE)
#else
#define REFUSE_WITHOUT_STATE(c, fn) (void)0
#endif

/* The live state `state` of this instance, or NULL (then logged, and the error state). */
static SavedState *own_state(ModelInstance *comp, const char *fn, const void *state)
{
    SavedState *p;
    for (p = comp->states; p != NULL; p = p->next) {
        if ((const void *)p == state) {
            break;
        }
    }
    if (p == NULL) {
        fmu_fail(comp, "%s: %p is not an FMU state of this %s instance (a state of another "
             "model or instance, a freed state, or not a state): refused without reading it",
             fn, state, MODEL_IDENTIFIER_STRING);
        return NULL;
    }
    if (memcmp(p->magic, STATE_MAGIC, sizeof p->magic) != 0 || p->format != STATE_FORMAT
        || p->size != sizeof *p || strcmp(p->guid, THIS_GUID) != 0) {
        fmu_fail(comp, "%s: the FMU state at %p has a corrupted header", fn, state);
        return NULL;
    }
    return p;
}

static SavedState *new_state(ModelInstance *comp, const char *fn)
{
    SavedState *p = (SavedState *)calloc(1, sizeof *p);
    if (p == NULL) {
        fmu_fail(comp, "%s: out of memory", fn);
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

static int values_valid(const InstanceState *s, const ModelInstance *comp, char *msg,
                        size_t size)
{
    int vr;
    for (vr = 0; vr < N_VARIABLES; vr++) {
        const VariableInfo *v = &MODEL_VARIABLES[vr];
        double x = s->value[vr];
        if ((v->type == TYPE_INTEGER && !integral(x, (double)INT_MIN, (double)INT_MAX))
            || (v->type == TYPE_BOOLEAN && x != 0.0 && x != 1.0)) {
            snprintf(msg, size, "%s has the value %g, not a valid %s value", v->name, x,
                     comp->api->type_names[v->type]);
            return 0;
        }
    }
    return 1;
}

/* Is `s` a state this instance may continue from? Normalises what derives from the
 * parameters (model_check_state). On a problem write it to msg and return 0. */
static int check_instance_state(const ModelInstance *comp, InstanceState *s, char *msg,
                                size_t size)
{
    int phases = comp->kind == KIND_MODEL_EXCHANGE ? N_PHASES : PHASE_EVENT;
    if (s->phase < 0 || s->phase >= phases) {
        snprintf(msg, size, "its phase code %d is not one of 0..%d", s->phase, phases - 1);
        return 0;
    }
    if (!(isfinite(s->t0) && isfinite(s->t_base) && isfinite(s->h) && s->h >= 0.0 && s->n >= 0
          && isfinite(s->t_base + (double)s->n * s->h))) {
        snprintf(msg, size, "its clock (t0, t_base, h, n) is not valid");
        return 0;
    }
    if (!values_valid(s, comp, msg, size)) {
        return 0;
    }
    if (s->phase == PHASE_TERMINATED || (FMU_IN(s->phase) & RUNNING)) {
        return model_check_state(s, msg, size);
    }
    memset(&s->model, 0, sizeof s->model);  /* rebuilt when initialisation mode is left */
    return 1;
}

FmuStatus fmu_get_state(void *c, const char *fn, void **state)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState *copy;
    REFUSE_WITHOUT_STATE(c, fn);
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK
        || not_null(comp, fn, state, "FMUstate") != FMU_OK) {
        return FMU_ERROR;
    }
    copy = *state != NULL ? own_state(comp, fn, *state) : new_state(comp, fn);
    if (copy == NULL) {
        return FMU_ERROR;
    }
    memcpy(&copy->s, &comp->s, sizeof copy->s);
    *state = copy;
    return FMU_OK;
}

FmuStatus fmu_set_state(void *c, const char *fn, void *state)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState *saved;
    InstanceState candidate;
    char msg[512];
    REFUSE_WITHOUT_STATE(c, fn);
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK
        || not_null(comp, fn, state, "the state") != FMU_OK) {
        return FMU_ERROR;
    }
    saved = own_state(comp, fn, state);
    if (saved == NULL) {
        return FMU_ERROR;
    }
    memcpy(&candidate, &saved->s, sizeof candidate);
    if (!check_instance_state(comp, &candidate, msg, sizeof msg)) {
        return fmu_fail(comp, "%s: the state is not valid: %s", fn, msg);
    }
    memcpy(&comp->s, &candidate, sizeof comp->s);
    if (comp->s.phase == PHASE_ERROR) {
        snprintf(comp->last_error, sizeof comp->last_error,
                 "%s restored a state saved in the error state", fn);
    }
    return FMU_OK;
}

FmuStatus fmu_free_state(void *c, const char *fn, void **state)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState **link;
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK) {
        return FMU_ERROR;
    }
    if (state == NULL || *state == NULL) {
        return FMU_OK;  /* a NULL state is ignored */
    }
    for (link = &comp->states; *link != NULL; link = &(*link)->next) {
        if ((void *)*link == *state) {
            SavedState *dead = *link;
            *link = dead->next;
            free_saved(dead);
            *state = NULL;
            return FMU_OK;
        }
    }
    return fmu_fail(comp, "%s: %p is not a live FMU state of this %s instance (freed twice, or "
                "not made here)", fn, *state, MODEL_IDENTIFIER_STRING);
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

FmuStatus fmu_serialized_size(void *c, const char *fn, void *state, size_t *size)
{
    ModelInstance *comp = (ModelInstance *)c;
    REFUSE_WITHOUT_STATE(c, fn);
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK
        || not_null(comp, fn, size, "size") != FMU_OK
        || not_null(comp, fn, state, "the state") != FMU_OK
        || own_state(comp, fn, state) == NULL) {
        return FMU_ERROR;
    }
    *size = SERIAL_SIZE;
    return FMU_OK;
}

FmuStatus fmu_serialize(void *c, const char *fn, void *state, void *bytes, size_t size)
{
    ModelInstance *comp = (ModelInstance *)c;
    SavedState *saved;
    unsigned char *out = (unsigned char *)bytes;
    uint32_t format = STATE_FORMAT, header = HEADER_SIZE;
    uint64_t n = sizeof(InstanceState), sum;
    REFUSE_WITHOUT_STATE(c, fn);
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK
        || not_null(comp, fn, state, "the state") != FMU_OK
        || not_null(comp, fn, bytes, "the buffer") != FMU_OK) {
        return FMU_ERROR;
    }
    saved = own_state(comp, fn, state);
    if (saved == NULL) {
        return FMU_ERROR;
    }
    if (size < SERIAL_SIZE) {
        return fmu_fail(comp, "%s: a buffer of %lu bytes is too small (%lu needed, see %s)", fn,
                    (unsigned long)size, (unsigned long)SERIAL_SIZE,
                    comp->api->serialized_size);
    }
    sum = fnv1a((const unsigned char *)&saved->s, sizeof saved->s);
    memset(out, 0, HEADER_SIZE);
    memcpy(out, SERIAL_MAGIC, 8);
    memcpy(out + 8, &format, 4);
    memcpy(out + 12, &header, 4);
    strncpy((char *)out + 16, THIS_GUID, STATE_GUID_FIELD - 1);
    memcpy(out + 16 + STATE_GUID_FIELD, &n, 8);
    memcpy(out + 24 + STATE_GUID_FIELD, &sum, 8);
    memcpy(out + HEADER_SIZE, &saved->s, sizeof saved->s);
    return FMU_OK;
}

/* Why `in` is not a serialised state of this binary, or NULL. */
static const char *serial_problem(const ModelInstance *comp, const unsigned char *in,
                                  size_t size)
{
    uint32_t format = 0, header = 0;
    uint64_t n = 0, sum = 0;
    char guid[STATE_GUID_FIELD];
    if (size < HEADER_SIZE) {
        return "shorter than the header";
    }
    memcpy(&format, in + 8, 4);
    memcpy(&header, in + 12, 4);
    memcpy(guid, in + 16, STATE_GUID_FIELD);
    guid[STATE_GUID_FIELD - 1] = '\0';
    memcpy(&n, in + 16 + STATE_GUID_FIELD, 8);
    memcpy(&sum, in + 24 + STATE_GUID_FIELD, 8);
    if (memcmp(in, SERIAL_MAGIC, 8) != 0) {
        return "no sea-fmu state magic (not a serialised state, or an older format)";
    }
    if (format != STATE_FORMAT || header != HEADER_SIZE) {
        return "another format version";
    }
    if (strcmp(guid, THIS_GUID) != 0) {
        return comp->api->time_variable
                   ? "made by another model or build (its instantiation token differs)"
                   : "made by another model or build (its GUID differs)";
    }
    if (n != sizeof(InstanceState) || size != SERIAL_SIZE) {
        return "truncated or padded (its size does not match)";
    }
    if (fnv1a(in + HEADER_SIZE, sizeof(InstanceState)) != sum) {
        return "corrupted (checksum mismatch)";
    }
    return NULL;
}

FmuStatus fmu_deserialize(void *c, const char *fn, const void *bytes, size_t size,
                          void **state)
{
    ModelInstance *comp = (ModelInstance *)c;
    const unsigned char *in = (const unsigned char *)bytes;
    char msg[512];
    InstanceState candidate;
    SavedState *saved;
    const char *why;
    REFUSE_WITHOUT_STATE(c, fn);
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK
        || not_null(comp, fn, state, "FMUstate") != FMU_OK
        || not_null(comp, fn, bytes, "the data") != FMU_OK) {
        return FMU_ERROR;
    }
    if (*state != NULL && own_state(comp, fn, *state) == NULL) {
        return FMU_ERROR;
    }
    why = serial_problem(comp, in, size);
    if (why != NULL) {
        return fmu_fail(comp, "%s: %lu bytes are not a serialised state of this %s binary (%s "
                    "%s): %s", fn, (unsigned long)size, MODEL_IDENTIFIER_STRING,
                    comp->api->token, THIS_GUID, why);
    }
    memcpy(&candidate, in + HEADER_SIZE, sizeof candidate);
    if (!check_instance_state(comp, &candidate, msg, sizeof msg)) {
        return fmu_fail(comp, "%s: the state is not valid: %s", fn, msg);
    }
    saved = *state != NULL ? (SavedState *)*state : new_state(comp, fn);
    if (saved == NULL) {
        return FMU_ERROR;
    }
    memcpy(&saved->s, &candidate, sizeof saved->s);
    *state = saved;
    return FMU_OK;
}
