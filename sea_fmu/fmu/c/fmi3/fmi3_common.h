/*
 * fmi3_common.h - FMI 3.0 plumbing shared by the sea-fmu native FMI 3.0 FMUs.
 *
 * The FMI 3.0 FMUs reuse the model code and the glue of the FMI 2.0 FMUs
 * unchanged (sea_fmu/fmu/native_src: <model>_model.c, <model>_fmu.c): the glue's
 * hooks are declared in fmi2_cs.h and work on the same InstanceState (value[] by
 * value reference, the model's own struct). What differs is only the FMI API
 * around them, in three files:
 *
 *   fmi3_common.c  what co-simulation and model exchange share: logging,
 *                  instantiation checks, fmi3Get/Set<type>, the FMU state and
 *                  its serialisation, and every function these FMUs do not
 *                  provide (refused with a logged reason);
 *   fmi3_cs.c      co-simulation (fmi3InstantiateCoSimulation, fmi3DoStep);
 *   fmi3_me.c      model exchange (SeaPlantME only: states, derivatives, events).
 *
 * Types: FMI 2.0 Real -> Float64, Integer -> Int32, Boolean -> Boolean,
 * String -> String; the value references are those of the FMI 2.0 FMUs.
 */
#ifndef FMI3_COMMON_H
#define FMI3_COMMON_H

#include "fmi2_cs.h"
#include "fmi3Functions.h"

/* The independent variable "time" that FMI 3.0 requires: the value reference after
 * the table's rows (the table is the FMI 2.0 FMU's, value reference = row). */
#define VR_TIME3 ((fmi3ValueReference)N_VARIABLES)

/* Phases beyond fmi2_cs.h's (model exchange only). */
enum { PHASE3_EVENT = N_PHASES, PHASE3_CONTINUOUS, N_PHASES3 };

/* One FMI 3.0 instance: the glue sees `base` (a ModelInstance, as in FMI 2.0). */
typedef struct {
    ModelInstance base;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback logger;
    int model_exchange;  /* instantiated by fmi3InstantiateModelExchange */
} Instance3;

#define IN(p) (1u << (p))
#define ANY_PHASE3 (IN(PHASE_INSTANTIATED) | IN(PHASE_INITIALIZATION) \
                    | IN(PHASE_STEP_COMPLETE) | IN(PHASE_TERMINATED) | IN(PHASE_ERROR) \
                    | IN(PHASE3_EVENT) | IN(PHASE3_CONTINUOUS))

/* A new instance (NULL, logged, if the token is wrong or memory runs out). */
FMU_INTERNAL Instance3 *fmi3_new_instance(fmi3String instanceName, fmi3String token,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment environment,
                                          fmi3LogMessageCallback logger, int model_exchange);

/* fmi3OK if c is a live instance of this binary in one of the allowed phases; else
 * fmi3Error, logged, and (for a live instance) the error state. */
FMU_INTERNAL fmi3Status fmi3_check_phase(fmi3Instance c, const char *function,
                                         unsigned allowed);

/* Log an error, remember it, enter the error state and return fmi3Error. */
FMU_INTERNAL fmi3Status fmi3_fail(ModelInstance *comp, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* The hooks reported their failure: enter the error state, return fmi3Error. */
FMU_INTERNAL fmi3Status fmi3_enter_error(ModelInstance *comp, const char *what);

/* Shortest "%.{15,16,17}g" that reads back as the same double. */
FMU_INTERNAL void fmi3_format_double(char *buf, size_t size, double x);

/* Model-specific check of a state about to be restored (phase already valid):
 * co-simulation checks the model after initialisation, model exchange too. */
FMU_INTERNAL int fmi3_model_check_state(InstanceState *s, char *msg, size_t size);

#endif /* FMI3_COMMON_H */
