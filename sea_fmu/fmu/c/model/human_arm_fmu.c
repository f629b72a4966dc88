/*
 * human_arm_fmu.c - HumanArm glue: FMI variables <-> human_arm_model.c.
 *
 * tau_h is a direct feedthrough: it is tau_h(t, phi_L, omega_L) at the FMU's
 * current time t (t0 after initialisation, t + h after doStep(t, h)) and the
 * latest inputs; it keeps its last value while an input is not finite (the
 * next doStep rejects that input and names it).
 */
#include <math.h>
#include <stdio.h>

#include "fmu_core.h"

#define V(name) (s->value[VR_##name])

static void read_params(const InstanceState *s, HumanArm *arm)
{
    arm->K_h = V(K_h);
    arm->B_h = V(B_h);
    arm->amplitude = V(amplitude);
    arm->frequency = V(frequency);
    arm->offset = V(offset);
    arm->pulse_time = V(pulse_time);
    arm->pulse_amplitude = V(pulse_amplitude);
    arm->pulse_duration = V(pulse_duration);
}

FmuStatus model_initialize(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    char msg[1024];
    read_params(s, &s->model);
    if (!human_arm_check(&s->model, msg, sizeof msg)) {
        fmu_log(comp, FMU_ERROR, "bad parameter: %s", msg);
        return FMU_ERROR;
    }
    return FMU_OK;
}

double model_sample_time(const InstanceState *s)
{
    (void)s;
    return 0.0;
}

FmuStatus model_do_step(ModelInstance *comp, double t, double h)
{
    (void)comp;
    (void)t;
    (void)h;  /* stateless: the plumbing advances the clock, model_refresh the output */
    return FMU_OK;
}

void model_refresh(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    if (isfinite(V(phi_L)) && isfinite(V(omega_L))) {
        V(tau_h) = human_arm_torque(&s->model, instance_time(comp), V(phi_L), V(omega_L));
    }
}

int model_check_state(InstanceState *s, char *msg, size_t size)
{
    read_params(s, &s->model);
    if (!human_arm_check(&s->model, msg, size)) {
        return 0;
    }
    if (!isfinite(V(tau_h))) {
        snprintf(msg, size, "tau_h is not finite");
        return 0;
    }
    return 1;
}
