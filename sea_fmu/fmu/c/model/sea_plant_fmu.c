/*
 * sea_plant_fmu.c - SeaPlant glue: FMI variables <-> sea_plant_model.c.
 *
 * No physics and no FMI calls: the hooks of fmu_core.h read the parameters and
 * inputs from the value table and write the outputs back. After doStep(t, h)
 * the outputs are the plant's at t + h; the inputs are held over [t, t + h].
 * Any communication step size is accepted, up to SEA_PLANT_MAX_SUBSTEPS
 * substeps of max_substep; a step that would make a state or output
 * non-finite fails (FMU_ERROR, logged) with the plant as it was.
 */
#include <math.h>

#include "fmu_core.h"
#include "sea_plant_glue.h"

#define V(name) (s->value[VR_##name])

static void publish(InstanceState *s)
{
    const SeaPlant *plant = &s->model;
    V(tau_L) = plant->tau_L;
    V(tau_L_meas) = plant->tau_L_meas;
    V(phi_A) = plant->phi_A;
    V(omega_A) = plant->omega_A;
    V(phi_L) = plant->phi_L;
    V(omega_L) = plant->omega_L_out;
    V(omega_cmd) = plant->omega_cmd;
    V(slack) = (double)plant->slack;
    V(at_stop) = (double)plant->at_stop;
}

FmuStatus model_initialize(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    SeaPlantParams p;
    char msg[1024];
    sea_plant_read_params(s, &p);
    if (!sea_plant_check(&p, msg, sizeof msg)) {
        fmu_log(comp, FMU_ERROR, "bad parameter: %s", msg);
        return FMU_ERROR;
    }
    if (!isfinite(V(phi_A0)) || !isfinite(V(phi_L0))) {
        fmu_log(comp, FMU_ERROR, "bad parameter: %s: must be finite",
                    isfinite(V(phi_A0)) ? "phi_L0" : "phi_A0");
        return FMU_ERROR;
    }
    if (!sea_plant_reset(&s->model, &p, V(phi_A0), V(phi_L0), msg, sizeof msg)) {
        fmu_log(comp, FMU_ERROR, "bad parameter: %s", msg);
        return FMU_ERROR;
    }
    publish(s);
    return FMU_OK;
}

double model_sample_time(const InstanceState *s)
{
    (void)s;
    return 0.0;
}

FmuStatus model_do_step(ModelInstance *comp, double t, double h)
{
    InstanceState *s = &comp->s;
    char msg[1024];
    if (!sea_plant_step(&s->model, t, h, V(omega_d), V(phi_L_in), V(tau_h), msg, sizeof msg)) {
        fmu_log(comp, FMU_ERROR, "doStep failed: %s", msg);
        return FMU_ERROR;
    }
    publish(s);
    return FMU_OK;
}

void model_refresh(ModelInstance *comp)
{
    (void)comp;  /* no direct feedthrough */
}

int model_check_state(InstanceState *s, char *msg, size_t size)
{
    SeaPlantParams p;
    sea_plant_read_params(s, &p);
    if (!sea_plant_check(&p, msg, size) || !sea_plant_restore(&s->model, &p, msg, size)) {
        return 0;
    }
    publish(s);
    return 1;
}
