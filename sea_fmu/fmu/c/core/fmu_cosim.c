/*
 * fmu_cosim.c - co-simulation in the version-neutral core: doStep.
 *
 * The communication point must be the FMU's time t_base + n h (an integer step
 * count, never t += h); a sampled model (model_sample_time > 0, the controller)
 * accepts only h = m Ts for a whole m >= 1; non-finite inputs are refused by
 * name; a refused step leaves the model as it was. An FMU without co-simulation
 * (FMU_COSIMULATION 0) refuses every call here, naming the function.
 */
#include <math.h>
#include <stdio.h>

#include "fmu_core.h"

/* Tolerances on the communication point and on a whole number of samples, the same
 * as the pythonfmu FMUs' (fmu_src/seafmu_slave_base.py). */
#define TIME_STEP_FRACTION 1e-6
#define TIME_RTOL 1e-9
#define STEP_RTOL 1e-9
/* Most samples one doStep may run (bounded work; the plant's MAX_SUBSTEPS alike). */
#define MAX_SAMPLES 100000

#define STEPPING (FMU_IN(PHASE_STEP_COMPLETE) | FMU_IN(PHASE_TERMINATED))

#if FMU_COSIMULATION

/* Whole number of samples of `ts` in the step h (1e-9 relative), or 0 with msg. */
static long samples_in_step(double h, double ts, char *msg, size_t size)
{
    char a[40], b[40], q[40];
    double ratio = h / ts, m = nearbyint(ratio);
    if (m >= 1.0 && fabs(ratio - m) <= STEP_RTOL * m && m <= MAX_SAMPLES) {
        return (long)m;
    }
    sea_format_double(a, sizeof a, h);
    sea_format_double(b, sizeof b, ts);
    sea_format_double(q, sizeof q, ratio);
    if (m > MAX_SAMPLES && fabs(ratio - m) <= STEP_RTOL * m) {
        snprintf(msg, size, "communication step size %s s is %s samples Ts = %s s; at most "
                 "%d samples are allowed per step", a, q, b, MAX_SAMPLES);
    } else {
        snprintf(msg, size, "communication step size %s s is not a whole number of samples "
                 "Ts = %s s (h/Ts = %s); the controller accepts h = m Ts for m = 1, 2, ...",
                 a, b, q);
    }
    return 0;
}

/* The reason doStep(t, h) cannot be made, in msg; 0 if it can. */
static int step_refused(const ModelInstance *comp, double t, double h, char *msg, size_t size)
{
    char a[40], b[40];
    double ts, expected = instance_time(comp);
    int i;
    if (!(isfinite(h) && h > 0.0)) {
        sea_format_double(a, sizeof a, h);
        snprintf(msg, size, "communication step size must be finite and > 0, got %s s", a);
        return 1;
    }
    ts = model_sample_time(&comp->s);
    if (ts > 0.0 && samples_in_step(h, ts, msg, size) == 0) {
        return 1;
    }
    if (!(fabs(t - expected) <= TIME_STEP_FRACTION * h + TIME_RTOL * fabs(expected))) {
        sea_format_double(a, sizeof a, t);
        sea_format_double(b, sizeof b, expected);
        snprintf(msg, size, "doStep at currentCommunicationPoint = %s s, but the FMU is at "
                 "t = %s s", a, b);
        return 1;
    }
    for (i = 0; i < N_INPUTS; i++) {
        unsigned int vr = MODEL_INPUTS[i];
        if (!isfinite(comp->s.value[vr])) {
            sea_format_double(a, sizeof a, t);
            snprintf(msg, size, "doStep at t = %s s rejected: input %s must be finite, got %s",
                     a, MODEL_VARIABLES[vr].name, isnan(comp->s.value[vr]) ? "nan" : "inf");
            return 1;
        }
    }
    return 0;
}

FmuStatus fmu_do_step(void *c, const char *fn, double t, double h, double *last_time)
{
    ModelInstance *comp = (ModelInstance *)c;
    char msg[512];
    if (fmu_check_phase(c, fn, FMU_IN(PHASE_STEP_COMPLETE)) != FMU_OK) {
        return FMU_ERROR;
    }
    *last_time = instance_time(comp);
    if (step_refused(comp, t, h, msg, sizeof msg)) {
        return fmu_fail(comp, "%s", msg);
    }
    if (model_do_step(comp, t, h) != FMU_OK) {
        snprintf(comp->last_error, sizeof comp->last_error,
                 "%s failed (see the message before)", fn);
        comp->s.phase = PHASE_ERROR;
        return FMU_ERROR;
    }
    /* advance the clock: t_base + n h, restarted when the step size changes */
    if (comp->s.h <= 0.0 || fabs(h - comp->s.h) > STEP_RTOL * comp->s.h) {
        comp->s.t_base = instance_time(comp);
        comp->s.n = 0;
        comp->s.h = h;
    }
    comp->s.n += 1;
    model_refresh(comp);
    *last_time = instance_time(comp);
    return FMU_OK;
}

FmuStatus fmu_last_successful_time(void *c, const char *fn, double *time)
{
    if (fmu_check_phase(c, fn, STEPPING) != FMU_OK
        || (time == NULL && fmu_refuse_null(c, fn, STEPPING, "value") != FMU_OK)) {
        return FMU_ERROR;
    }
    *time = instance_time((ModelInstance *)c);
    return FMU_OK;
}

/* FMU_OK if a status query may be made now (step mode or terminated, value not NULL). */
FmuStatus fmu_check_status_query(void *c, const char *fn, const void *value)
{
    if (fmu_check_phase(c, fn, STEPPING) != FMU_OK
        || (value == NULL && fmu_refuse_null(c, fn, STEPPING, "value") != FMU_OK)) {
        return FMU_ERROR;
    }
    return FMU_OK;
}

#else /* no co-simulation */

static FmuStatus no_cosimulation(void *c, const char *fn)
{
    return fmu_not_provided(c, fn, MODEL_IDENTIFIER_STRING " is a model-exchange FMU (no "
                            "co-simulation)");
}

FmuStatus fmu_do_step(void *c, const char *fn, double t, double h, double *last_time)
{
    (void)t; (void)h; (void)last_time;
    return no_cosimulation(c, fn);
}

FmuStatus fmu_last_successful_time(void *c, const char *fn, double *time)
{
    (void)time;
    return no_cosimulation(c, fn);
}

FmuStatus fmu_check_status_query(void *c, const char *fn, const void *value)
{
    (void)value;
    return no_cosimulation(c, fn);
}

#endif
