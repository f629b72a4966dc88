/*
 * sea_plant_me_fmu.c - SeaPlantME glue: FMI variables <-> sea_plant_me.c.
 *
 * No physics and no FMI calls. The hooks of fmu_core.h (model_initialize,
 * model_refresh, model_check_state and the model-exchange ones) read the
 * parameters, inputs and time from the value table and write the outputs, the
 * states, their derivatives and the event indicators back.
 */
#include <math.h>
#include <string.h>

#include "fmu_core.h"
#include "sea_plant_glue.h"

/* The table's states and indicators (model_config.h) are the model's. */
typedef char states_match[(MODEL_N_STATES == SEA_ME_N_STATES
                           && MODEL_N_INDICATORS == SEA_ME_N_INDICATORS) ? 1 : -1];

#define V(name) (s->value[VR_##name])

/* SeaPlant's parameters; the model-exchange plant has no input delay (model_initialize
 * refuses T_d != 0), so T_d is 0 in what it builds. */
static void read_params(const InstanceState *s, SeaPlantParams *p)
{
    sea_plant_read_params(s, p);
    p->T_d = 0.0;
}

static void publish(InstanceState *s)
{
    const SeaPlantME *me = &s->model;
    double dx[SEA_ME_N_STATES], z[SEA_ME_N_INDICATORS];
    sea_me_derivatives(me, V(omega_d), V(phi_L_in), V(tau_h), dx);
    sea_me_indicators(me, V(phi_L_in), z);
    V(tau_L) = sea_me_torque(me, V(phi_L_in));
    V(tau_L_meas) = me->tau_L_meas;
    V(phi_A) = me->x[0];
    V(omega_A) = me->x[1];
    V(phi_L) = sea_me_phi_L(me, V(phi_L_in));
    V(omega_L) = me->plant.p.load_mode == LOAD_FREE
                     ? me->x[4] : (me->plant.p.load_mode == LOAD_PRESCRIBED
                                   ? me->omega_L_meas : 0.0);
    V(omega_cmd) = sea_me_command(me, V(omega_d));
    V(slack) = (double)sea_me_slack(me);
    V(at_stop) = (double)sea_me_at_stop(me);
    V(x_phi_A) = me->x[0];
    V(x_omega_A) = me->x[1];
    V(x_z) = me->x[2];
    V(x_phi_L) = me->x[3];
    V(x_omega_L) = me->x[4];
    V(der_x_phi_A) = dx[0];
    V(der_x_omega_A) = dx[1];
    V(der_x_z) = dx[2];
    V(der_x_phi_L) = dx[3];
    V(der_x_omega_L) = dx[4];
    V(spring1_extension) = z[0];
    V(spring1_over_travel) = z[1];
    V(spring2_extension) = z[2];
    V(spring2_over_travel) = z[3];
}

FmuStatus model_initialize(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    SeaPlantParams p;
    char msg[1024];
    read_params(s, &p);
    if (!isfinite(V(phi_A0)) || !isfinite(V(phi_L0))) {
        fmu_log(comp, FMU_ERROR, "bad parameter: %s: must be finite",
                    isfinite(V(phi_A0)) ? "phi_L0" : "phi_A0");
        return FMU_ERROR;
    }
    if (V(T_d) != 0.0) {
        fmu_log(comp, FMU_ERROR, "bad parameter: T_d: the model-exchange plant has no "
                    "input delay (T_d must be 0, got %g s); use the co-simulation SeaPlant",
                    V(T_d));
        return FMU_ERROR;
    }
    msg[0] = '\0';
    if (!sea_me_reset(&s->model, &p, V(phi_A0), V(phi_L0), V(sensor_period), s->t0, msg,
                      sizeof msg)) {
        fmu_log(comp, FMU_ERROR, "bad parameter: %s", msg);
        return FMU_ERROR;
    }
    s->t_base = s->t0;
    s->n = 0;
    s->h = 0.0;
    publish(s);
    return FMU_OK;
}

double model_sample_time(const InstanceState *s)
{
    (void)s;
    return 0.0;
}

void model_refresh(ModelInstance *comp)
{
    publish(&comp->s);  /* inputs changed: outputs, derivatives and indicators follow */
}

int model_check_state(InstanceState *s, char *msg, size_t size)
{
    SeaPlantParams p;
    read_params(s, &p);
    msg[0] = '\0';
    if (!sea_plant_check(&p, msg, size)
        || !sea_me_restore(&s->model, &p, V(sensor_period), msg, size)) {
        return 0;
    }
    publish(s);
    return 1;
}

void model_get_states(const InstanceState *s, double x[])
{
    int i;
    for (i = 0; i < SEA_ME_N_STATES; i++) {
        x[i] = s->model.x[i];
    }
}

void model_set_states(InstanceState *s, const double x[])
{
    int i;
    for (i = 0; i < SEA_ME_N_STATES; i++) {
        s->model.x[i] = x[i];
    }
    publish(s);
}

void model_nominals(double nominal[])
{
    int i;
    for (i = 0; i < SEA_ME_N_STATES; i++) {
        nominal[i] = 1.0;
    }
}

void model_derivatives(InstanceState *s, double dx[])
{
    sea_me_derivatives(&s->model, V(omega_d), V(phi_L_in), V(tau_h), dx);
}

void model_indicators(InstanceState *s, double z[])
{
    sea_me_indicators(&s->model, V(phi_L_in), z);
}

int model_event_update(InstanceState *s, double *next)
{
    *next = sea_me_update(&s->model, s->t_base, V(phi_L_in));
    publish(s);
    return 1;  /* the next sensor sample */
}
