/*
 * sea_plant_glue.h - SeaPlant's parameters from the value table, for the two glues
 * that read them: sea_plant_fmu.c (co-simulation) and sea_plant_me_fmu.c (model
 * exchange). Their tables share SeaPlant's rows, so the VR_ names are the same.
 */
#ifndef SEA_PLANT_GLUE_H
#define SEA_PLANT_GLUE_H

#include <string.h>

#include "fmu_core.h"

/* Every field of SeaPlantParams from the parameters in s->value[]. */
static void sea_plant_read_params(const InstanceState *s, SeaPlantParams *p)
{
    const double *v = s->value;
    memset(p, 0, sizeof *p);
    p->J_A = v[VR_J_A];
    p->b_f = v[VR_b_f];
    p->K_s = v[VR_K_s];
    p->K_pv = v[VR_K_pv];
    p->K_iv = v[VR_K_iv];
    p->omega_max = v[VR_omega_max];
    p->r_winch = v[VR_r_winch];
    p->load_mode = (int)v[VR_load_mode];
    p->J_L = v[VR_J_L];
    p->b_L = v[VR_b_L];
    p->spring_free_length = v[VR_spring_free_length];
    p->spring_max_length = v[VR_spring_max_length];
    p->spring_pretension = v[VR_spring_pretension];
    p->stop_stiffness_ratio = v[VR_stop_stiffness_ratio];
    p->encoder_resolution = v[VR_encoder_resolution];
    p->noise_variance = v[VR_noise_variance];
    p->seed = v[VR_seed];
    p->max_substep = v[VR_max_substep];
    p->T_d = v[VR_T_d];
}

#endif /* SEA_PLANT_GLUE_H */
