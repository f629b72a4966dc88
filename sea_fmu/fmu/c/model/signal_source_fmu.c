/*
 * signal_source_fmu.c - the native SignalSource: one signal of sea_fmu/core/sources.py
 * (the reference) as the output y, with the same parameters as the pythonfmu
 * SignalSource (fmu_src/seafmu_source.py): `kind` picks the law, the others are its
 * arguments, those a kind does not use are ignored.
 *
 *   0 constant  y = value
 *   1 step      y = offset + height for t >= start, offset before
 *   2 ramp      y = offset + height clip((t - start) / duration, 0, 1)
 *   3 sine      y = offset + amplitude sin(2 pi frequency (t - start) + phase), t >= start
 *   4 chirp     y = offset + amplitude sin(theta(tau) + phase), 0 <= tau <= duration,
 *               linear theta = 2 pi (f0 tau + (f1 - f0) tau^2 / (2 duration)),
 *               logarithmic theta = 2 pi f0 duration / k expm1(k tau / duration),
 *               k = log(f1 / f0) (2 pi f0 tau when |f1 / f0 - 1| < 1e-12)
 *   5 noise     y = offset + std N(0, 1), one draw per communication point
 *
 * y is the signal at the FMU's communication point t0 + n h: y(t0) after
 * initialisation, y(t + h) after doStep(t, h). The arithmetic is written in the
 * reference's order, so y differs from it only by the sin/expm1 of the C library
 * against numpy's (a few ulp of the phase's sine).
 *
 * Noise: the draws come from sea_noise.h (splitmix64 started at the seed, Gaussian by
 * Box-Muller; the ME plant's sensor noise is the same generator), not numpy's PCG64
 * with its ziggurat: with the same seed the native and the pythonfmu SignalSource draw
 * different sequences of the same mean and variance.
 * Draw n is made at step n, so a state saved and restored replays the same draws.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "fmu_core.h"
#include "sea_noise.h"
#include "signal_source_model.h"

#define V(name) (s->value[VR_##name])

enum { K_CONSTANT, K_STEP, K_RAMP, K_SINE, K_CHIRP, K_NOISE, N_KINDS };

static const double TWO_PI = 2.0 * 3.141592653589793;

/* ------------------------------------------------------------------ the laws */

static double chirp_phase(const InstanceState *s, double tau)
{
    double T = V(duration), f0 = V(f0), f1 = V(f1);
    double ratio, k;
    if ((int)V(method) == 0) {
        return TWO_PI * (f0 * tau + 0.5 * (f1 - f0) * tau * tau / T);
    }
    ratio = f1 / f0;
    if (fabs(ratio - 1.0) < 1e-12) {
        return TWO_PI * f0 * tau;
    }
    k = log(ratio);
    return TWO_PI * f0 * T / k * expm1(k * tau / T);
}

static double ramp_value(const InstanceState *s, double t)
{
    double frac = (t - V(start)) / V(duration);
    frac = frac < 0.0 ? 0.0 : (frac > 1.0 ? 1.0 : frac);
    return V(offset) + V(height) * frac;
}

/* The deterministic kinds' value at time t [s]. */
static double signal_at(const InstanceState *s, double t)
{
    double tau = t - V(start);
    switch ((int)V(kind)) {
    case K_CONSTANT:
        return V(value);
    case K_STEP:
        return t >= V(start) ? V(offset) + V(height) : V(offset);
    case K_RAMP:
        return ramp_value(s, t);
    case K_SINE:
        return tau >= 0.0 ? V(offset) + V(amplitude) * sin(TWO_PI * V(frequency) * tau
                                                           + V(phase)) : V(offset);
    default:  /* K_CHIRP */
        return tau >= 0.0 && tau <= V(duration)
            ? V(offset) + V(amplitude) * sin(chirp_phase(s, tau) + V(phase)) : V(offset);
    }
}

/* ------------------------------------------------------------------ parameters */

/* Append "name: reason, got v" to msg ("; " between problems). */
static void problem(char *msg, size_t size, const char *name, const char *reason, double v)
{
    size_t used = strlen(msg);
    if (used + 4 >= size) {
        return;
    }
    snprintf(msg + used, size - used, "%s%s: %s, got %g", used ? "; " : "", name, reason, v);
}

/* minimum: the least value; strict: it is excluded. */
static void check_real(char *msg, size_t size, const char *name, double v, double minimum,
                       int strict)
{
    if (!isfinite(v)) {
        problem(msg, size, name, "must be finite", v);
    } else if (strict ? !(v > minimum) : !(v >= minimum)) {
        problem(msg, size, name, strict ? "must be > 0" : "must be >= 0", v);
    }
}

static void check_chirp(const InstanceState *s, char *msg, size_t size)
{
    int method = (int)V(method);
    int log_law = method == 1;
    if (method != 0 && method != 1) {
        problem(msg, size, "method", "must be 0 (linear) or 1 (logarithmic)", V(method));
    }
    check_real(msg, size, "f0", V(f0), 0.0, log_law);
    check_real(msg, size, "f1", V(f1), 0.0, log_law);
    check_real(msg, size, "duration", V(duration), 0.0, 1);
}

/* Every problem of the parameters the kind uses, in msg; 1 if there is none. */
static int check_parameters(const InstanceState *s, char *msg, size_t size)
{
    static const double NO_MIN = -HUGE_VAL;
    int kind = (int)V(kind);
    msg[0] = '\0';
    if (kind < 0 || kind >= N_KINDS) {
        problem(msg, size, "kind", "must be 0 constant, 1 step, 2 ramp, 3 sine, 4 chirp or "
                "5 noise", V(kind));
        return 0;
    }
    check_real(msg, size, kind == K_CONSTANT ? "value" : "offset",
               kind == K_CONSTANT ? V(value) : V(offset), NO_MIN, 0);
    if (kind == K_STEP || kind == K_RAMP) {
        check_real(msg, size, "height", V(height), NO_MIN, 0);
    }
    if (kind == K_RAMP) {
        check_real(msg, size, "duration", V(duration), 0.0, 1);
    }
    if (kind == K_SINE || kind == K_CHIRP) {
        check_real(msg, size, "amplitude", V(amplitude), NO_MIN, 0);
        check_real(msg, size, "phase", V(phase), NO_MIN, 0);
    }
    if (kind == K_SINE) {
        check_real(msg, size, "frequency", V(frequency), 0.0, 0);
    }
    if (kind == K_CHIRP) {
        check_chirp(s, msg, size);
    }
    if (kind != K_CONSTANT && kind != K_NOISE) {
        check_real(msg, size, "start", V(start), NO_MIN, 0);
    }
    if (kind == K_NOISE) {
        check_real(msg, size, "std", V(std), 0.0, 0);
        check_real(msg, size, "seed", V(seed), 0.0, 0);
    }
    return msg[0] == '\0';
}

/* ------------------------------------------------------------------ hooks */

/* The value at the current communication point: a new draw for noise. */
static double next_value(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    if ((int)V(kind) == K_NOISE) {
        return V(offset) + V(std) * sea_normal(&s->model.rng);
    }
    return signal_at(s, instance_time(comp));
}

FmuStatus model_initialize(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    char msg[1024];
    if (!check_parameters(s, msg, sizeof msg)) {
        fmu_log(comp, FMU_ERROR, "bad parameter: %s", msg);
        return FMU_ERROR;
    }
    memset(&s->model, 0, sizeof s->model);
    s->model.rng = (uint64_t)V(seed);
    return FMU_OK;  /* y(t0): model_refresh, once the core has set the clock */
}

double model_sample_time(const InstanceState *s)
{
    (void)s;
    return 0.0;
}

FmuStatus model_do_step(ModelInstance *comp, double t, double h)
{
    (void)t;
    (void)h;  /* the output is set once the clock has advanced (model_refresh) */
    if (comp->s.model.failed) {
        fmu_log(comp, FMU_ERROR, "y was not finite at t = %g s", instance_time(comp));
        return FMU_ERROR;
    }
    return FMU_OK;
}

/* At a new communication point (after initialisation and doStep) y is computed once
 * (one draw for noise); any other call (no inputs: nothing to refresh) keeps it. */
void model_refresh(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    SignalSource *m = &s->model;
    double y;
    if (m->published && m->at_n == s->n && m->at_base == s->t_base) {
        return;
    }
    y = next_value(comp);
    m->published = 1;
    m->at_n = s->n;
    m->at_base = s->t_base;
    m->failed = !isfinite(y);
    if (m->failed) {
        fmu_log(comp, FMU_ERROR, "y is not finite at t = %g s", instance_time(comp));
        return;
    }
    V(y) = y;
}

int model_check_state(InstanceState *s, char *msg, size_t size)
{
    if (!check_parameters(s, msg, size)) {
        return 0;
    }
    if (!isfinite(V(y))) {
        snprintf(msg, size, "y is not finite");
        return 0;
    }
    return 1;
}
