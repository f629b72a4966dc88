/*
 * sea_plant_me_hooks.h - what the model-exchange plumbing (fmi2_me.c, fmi3_me.c)
 * asks of the ME plant's glue (sea_plant_me_fmu.c), beside the hooks of fmi2_cs.h
 * (model_initialize, model_refresh, model_check_state).
 *
 * The ME instance's time is s->t_base (s->n = 0, s->h = 0): fmi2SetTime and
 * fmi3SetTime write it.
 */
#ifndef SEA_PLANT_ME_HOOKS_H
#define SEA_PLANT_ME_HOOKS_H

#include "fmi2_cs.h"

#define ME_N_STATES SEA_ME_N_STATES
#define ME_N_INDICATORS SEA_ME_N_INDICATORS

/* The continuous states, and setting them (the outputs refreshed). */
FMU_INTERNAL void me_get_states(const InstanceState *s, double x[ME_N_STATES]);
FMU_INTERNAL void me_set_states(InstanceState *s, const double x[ME_N_STATES]);

/* Nominal values of the states. */
FMU_INTERNAL void me_nominals(double nominal[ME_N_STATES]);

/* Derivatives and event indicators at the current time, states and inputs. */
FMU_INTERNAL void me_derivatives(InstanceState *s, double dx[ME_N_STATES]);
FMU_INTERNAL void me_indicators(InstanceState *s, double z[ME_N_INDICATORS]);

/* An event at the current time: modes from the states, a due sensor sample, outputs
 * refreshed. Returns the time of the next time event [s]. */
FMU_INTERNAL double me_event_update(InstanceState *s);

#endif /* SEA_PLANT_ME_HOOKS_H */
