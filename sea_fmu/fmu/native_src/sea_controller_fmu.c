/*
 * sea_controller_fmu.c - SeaController glue: FMI variables <-> sea_controller_model.c.
 *
 * No equations and no FMI calls. Every communication step must be Ts (checked
 * by the plumbing through model_fixed_step). After doStep(t, Ts) the output
 * omega_d is the command computed from the inputs at t, to be held over
 * [t, t + Ts] (a master steps the controller before the plant).
 *
 * The parameters that determine the synthesis and the discretisation are
 * fixed at build time (MODEL_VARIABLES[].build_fixed; the plumbing rejects a
 * changed value); mode, structure, I_d, B_d, compensator, compensator_kind
 * and omega_max are read here at initialisation.
 */
#include "fmi2_cs.h"

#define V(name) (comp->s.value[VR_##name])

static void publish(ModelInstance *comp)
{
    V(omega_d) = comp->s.model.omega_d;
    V(tau_d) = comp->s.model.tau_d;
}

fmi2Status model_initialize(ModelInstance *comp)
{
    ControllerSettings c;
    char msg[1024];
    c.mode = (int)V(mode);
    c.structure = (int)V(structure);
    c.compensator = V(compensator) != 0.0;
    c.compensator_kind = (int)V(compensator_kind);
    c.I_d = V(I_d);
    c.B_d = V(B_d);
    c.omega_max = V(omega_max);
    if (!sea_controller_check(&c, &SEA_CONTROLLER_DESIGN, msg, sizeof msg)) {
        log_message(comp, fmi2Error, "bad parameter: %s", msg);
        return fmi2Error;
    }
    sea_controller_reset(&comp->s.model, &c, &SEA_CONTROLLER_DESIGN);
    publish(comp);
    return fmi2OK;
}

double model_fixed_step(const ModelInstance *comp)
{
    return V(Ts);
}

fmi2Status model_do_step(ModelInstance *comp, double t, double h)
{
    (void)t;
    (void)h;
    sea_controller_step(&comp->s.model, V(tau_ref), V(phi_L_ref), V(tau_meas), V(phi_L_meas));
    publish(comp);
    return fmi2OK;
}

void model_refresh(ModelInstance *comp)
{
    (void)comp;  /* outputs change only at samples */
}
