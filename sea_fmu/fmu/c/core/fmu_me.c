/*
 * fmu_me.c - model exchange in the version-neutral core.
 *
 * State machine (FMI 2.0 3.2.3, FMI 3.0 3.2): instantiated -> initialization mode
 * -> (exit initialization) event mode <-> continuous-time mode -> terminated. In
 * event mode the update of the discrete states asks the model (model_event_update)
 * for its modes, due samples and the next time event. The host integrates in
 * continuous-time mode with setTime, setContinuousStates, the derivatives and the
 * event indicators; a sign change of an indicator is a state event. An FMU without
 * model exchange (FMU_MODEL_EXCHANGE 0) refuses every call here, naming the
 * function.
 */
#include <math.h>
#include <stdio.h>

#include "fmu_core.h"

#define MODES (FMU_IN(PHASE_EVENT) | FMU_IN(PHASE_CONTINUOUS))
#define READABLE (MODES | FMU_IN(PHASE_TERMINATED))

#if FMU_MODEL_EXCHANGE

FmuStatus fmu_enter_event_mode(void *c, const char *fn)
{
    if (fmu_check_phase(c, fn, MODES) != FMU_OK) {
        return FMU_ERROR;
    }
    ((ModelInstance *)c)->s.phase = PHASE_EVENT;
    return FMU_OK;
}

FmuStatus fmu_update_discrete_states(void *c, const char *fn, FmuEventInfo *info)
{
    ModelInstance *comp = (ModelInstance *)c;
    double next = 0.0;
    if (fmu_check_phase(c, fn, FMU_IN(PHASE_EVENT)) != FMU_OK) {
        return FMU_ERROR;
    }
    info->next_time_defined = model_event_update(&comp->s, &next);
    info->next_time = next;
    info->need_update = 0;
    info->terminate = 0;
    info->nominals_changed = 0;
    /* Reported after every event: the mode or the held sample may have changed the
     * right-hand side, so the integrator must restart from here. fmusim's CVODE
     * restarts only on this flag; without it, it went on from a history integrated past
     * the event with the inputs before it, and failed ("error test failed repeatedly",
     * SeaPlantME at rtol 1e-9, t = 0.172 s). The states are the same: re-reading them
     * costs a host nothing but the restart it should make anyway. */
    info->values_changed = 1;
    return FMU_OK;
}

FmuStatus fmu_enter_continuous_time_mode(void *c, const char *fn)
{
    if (fmu_check_phase(c, fn, FMU_IN(PHASE_EVENT)) != FMU_OK) {
        return FMU_ERROR;
    }
    ((ModelInstance *)c)->s.phase = PHASE_CONTINUOUS;
    return FMU_OK;
}

FmuStatus fmu_completed_integrator_step(void *c, const char *fn, int *enter_event,
                                        int *terminate)
{
    if (fmu_check_phase(c, fn, FMU_IN(PHASE_CONTINUOUS)) != FMU_OK) {
        return FMU_ERROR;
    }
    *enter_event = 0;  /* no step events: state and time events only */
    *terminate = 0;
    return FMU_OK;
}

FmuStatus fmu_set_time(void *c, const char *fn, double time)
{
    char a[40];
    if (fmu_check_phase(c, fn, MODES) != FMU_OK) {
        return FMU_ERROR;
    }
    if (!isfinite(time)) {
        sea_format_double(a, sizeof a, time);
        return fmu_refuse(c, fn, "the time must be finite, got %s", a);
    }
    ((ModelInstance *)c)->s.t_base = time;
    return FMU_OK;
}

/* The array of a state or indicator call: not NULL (unless empty) and of the size. */
static FmuStatus check_n(void *c, const char *fn, const void *array, size_t n,
                         size_t expected)
{
    if (n == expected && (n == 0 || array != NULL)) {
        return FMU_OK;
    }
    if (array == NULL) {
        return fmu_refuse(c, fn, "the array is NULL");
    }
    return fmu_refuse(c, fn, "%lu values, but %s has %lu", (unsigned long)n,
                      MODEL_IDENTIFIER_STRING, (unsigned long)expected);
}

FmuStatus fmu_set_states(void *c, const char *fn, const double x[], size_t nx)
{
    ModelInstance *comp = (ModelInstance *)c;
    size_t i;
    if (fmu_check_phase(c, fn, MODES) != FMU_OK
        || check_n(c, fn, x, nx, MODEL_N_STATES) != FMU_OK) {
        return FMU_ERROR;
    }
    for (i = 0; i < nx; i++) {
        if (!isfinite(x[i])) {
            return fmu_refuse(c, fn, "state %lu is not finite at t = %g s", (unsigned long)i,
                              comp->s.t_base);
        }
    }
    model_set_states(&comp->s, x);
    return FMU_OK;
}

FmuStatus fmu_get_states(void *c, const char *fn, double x[], size_t nx)
{
    if (fmu_check_phase(c, fn, READABLE) != FMU_OK
        || check_n(c, fn, x, nx, MODEL_N_STATES) != FMU_OK) {
        return FMU_ERROR;
    }
    model_get_states(&((ModelInstance *)c)->s, x);
    return FMU_OK;
}

FmuStatus fmu_get_derivatives(void *c, const char *fn, double dx[], size_t nx)
{
    if (fmu_check_phase(c, fn, READABLE) != FMU_OK
        || check_n(c, fn, dx, nx, MODEL_N_STATES) != FMU_OK) {
        return FMU_ERROR;
    }
    model_derivatives(&((ModelInstance *)c)->s, dx);
    return FMU_OK;
}

FmuStatus fmu_get_indicators(void *c, const char *fn, double z[], size_t nz)
{
    if (fmu_check_phase(c, fn, READABLE) != FMU_OK
        || check_n(c, fn, z, nz, MODEL_N_INDICATORS) != FMU_OK) {
        return FMU_ERROR;
    }
    if (nz > 0) {
        model_indicators(&((ModelInstance *)c)->s, z);
    }
    return FMU_OK;
}

FmuStatus fmu_get_nominals(void *c, const char *fn, double x[], size_t nx)
{
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK
        || check_n(c, fn, x, nx, MODEL_N_STATES) != FMU_OK) {
        return FMU_ERROR;
    }
    model_nominals(x);
    return FMU_OK;
}

#else /* no model exchange */

static FmuStatus no_model_exchange(void *c, const char *fn)
{
    return fmu_not_provided(c, fn, MODEL_IDENTIFIER_STRING " is a co-simulation FMU (no model "
                            "exchange)");
}

FmuStatus fmu_enter_event_mode(void *c, const char *fn)
{
    return no_model_exchange(c, fn);
}

FmuStatus fmu_update_discrete_states(void *c, const char *fn, FmuEventInfo *info)
{
    (void)info;
    return no_model_exchange(c, fn);
}

FmuStatus fmu_enter_continuous_time_mode(void *c, const char *fn)
{
    return no_model_exchange(c, fn);
}

FmuStatus fmu_completed_integrator_step(void *c, const char *fn, int *enter_event,
                                        int *terminate)
{
    (void)enter_event; (void)terminate;
    return no_model_exchange(c, fn);
}

FmuStatus fmu_set_time(void *c, const char *fn, double time)
{
    (void)time;
    return no_model_exchange(c, fn);
}

FmuStatus fmu_set_states(void *c, const char *fn, const double x[], size_t nx)
{
    (void)x; (void)nx;
    return no_model_exchange(c, fn);
}

FmuStatus fmu_get_states(void *c, const char *fn, double x[], size_t nx)
{
    (void)x; (void)nx;
    return no_model_exchange(c, fn);
}

FmuStatus fmu_get_derivatives(void *c, const char *fn, double dx[], size_t nx)
{
    (void)dx; (void)nx;
    return no_model_exchange(c, fn);
}

FmuStatus fmu_get_indicators(void *c, const char *fn, double z[], size_t nz)
{
    (void)z; (void)nz;
    return no_model_exchange(c, fn);
}

FmuStatus fmu_get_nominals(void *c, const char *fn, double x[], size_t nx)
{
    (void)x; (void)nx;
    return no_model_exchange(c, fn);
}

#endif

/* The number of states or indicators (FMI 3.0 asks for them). */
FmuStatus fmu_count(void *c, const char *fn, size_t *n, size_t value)
{
    if (fmu_check_phase(c, fn, FMU_ANY_PHASE) != FMU_OK) {
        return FMU_ERROR;
    }
    if (n == NULL) {
        return fmu_refuse(c, fn, "the count is NULL");
    }
    *n = value;
    return FMU_OK;
}
