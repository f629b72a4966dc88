/*
 * sea_controller_fmu.c - SeaController glue: FMI variables <-> sea_controller_model.c.
 *
 * No equations and no FMI calls. Every communication step must be a whole
 * number m >= 1 of samples Ts (checked by the plumbing through
 * model_sample_time, relative tolerance 1e-9 on h/Ts): doStep(t, m Ts) runs the
 * samples at t, t + Ts, ..., t + (m-1) Ts with the inputs held over the step (as
 * a sampled controller sees a host with a coarser step) and publishes the last
 * sample's outputs. With m = 1 the output omega_d is the command computed from
 * the inputs at t, to be held over [t, t + Ts] (a master steps the controller
 * before the plant). If any sample is refused (an input out of range, see
 * sea_controller_model.c) the whole step fails with the controller as it was.
 *
 * The parameters that determine the synthesis and the discretisation are
 * fixed at build time (MODEL_VARIABLES[].build_fixed; the plumbing rejects a
 * changed value); mode, structure, I_d, B_d, compensator, compensator_kind
 * and omega_max are read here at initialisation.
 */
#include <math.h>
#include <string.h>

#include "fmi2_cs.h"

#define V(name) (s->value[VR_##name])

static void publish(InstanceState *s)
{
    V(omega_d) = s->model.omega_d;
    V(tau_d) = s->model.tau_d;
}

static void read_settings(const InstanceState *s, ControllerSettings *c)
{
    c->mode = (int)V(mode);
    c->structure = (int)V(structure);
    c->compensator = V(compensator) != 0.0;
    c->compensator_kind = (int)V(compensator_kind);
    c->I_d = V(I_d);
    c->B_d = V(B_d);
    c->omega_max = V(omega_max);
}

fmi2Status model_initialize(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    ControllerSettings c;
    char msg[1024];
    read_settings(s, &c);
    if (!sea_controller_check(&c, &SEA_CONTROLLER_DESIGN, msg, sizeof msg)) {
        log_message(comp, fmi2Error, "bad parameter: %s", msg);
        return fmi2Error;
    }
    sea_controller_reset(&s->model, &c, &SEA_CONTROLLER_DESIGN);
    publish(s);
    return fmi2OK;
}

/* The sample time the design was built for (Ts is fixed at build time). */
double model_sample_time(void)
{
    return MODEL_VARIABLES[VR_Ts].start;
}

fmi2Status model_do_step(ModelInstance *comp, double t, double h)
{
    InstanceState *s = &comp->s;
    double ts = model_sample_time();
    long m = (long)nearbyint(h / ts), k;  /* a whole number, checked by the plumbing */
    SeaController before;
    char msg[1024];
    if (m > 1) {  /* a refused sample after the first leaves the controller as before the step */
        memcpy(&before, &s->model, sizeof before);
    }
    for (k = 0; k < m; k++) {
        if (!sea_controller_step(&s->model, V(tau_ref), V(phi_L_ref), V(tau_meas),
                                 V(phi_L_meas), msg, sizeof msg)) {
            if (k > 0) {
                memcpy(&s->model, &before, sizeof before);
            }
            log_message(comp, fmi2Error, "doStep at t = %g s failed at sample %ld of %ld "
                        "(t = %g s): %s", t, k + 1, m, t + (double)k * ts, msg);
            return fmi2Error;
        }
    }
    publish(s);
    return fmi2OK;
}

void model_refresh(ModelInstance *comp)
{
    (void)comp;  /* outputs change only at samples */
}

int model_check_state(InstanceState *s, char *msg, size_t size)
{
    ControllerSettings c;
    read_settings(s, &c);
    if (!sea_controller_check(&c, &SEA_CONTROLLER_DESIGN, msg, size)
        || !sea_controller_restore(&s->model, &c, &SEA_CONTROLLER_DESIGN, msg, size)) {
        return 0;
    }
    publish(s);
    return 1;
}
