/*
 * sea_controller_model.h - the sampled SEA controller in plain C (no FMI here).
 *
 * The same equations as sea_fmu/core/controller.py (SeaControllerModel), which is
 * the reference. The design (H2 2-DOF or PI, the compensator, the velocity filter)
 * and its discretisation are made here, in C, by sea_synthesis.c from the
 * parameters, when the controller is built (sea_controller_reset): the FMU does
 * it when it leaves initialisation mode, so every parameter can be set by the
 * host as in the pythonfmu controller.
 */
#ifndef SEA_CONTROLLER_MODEL_H
#define SEA_CONTROLLER_MODEL_H

#include <stddef.h>

#include "sea_synthesis.h"

#define SC_MAX_ORDER SS_MAX_ORDER
#define SC_MAX_INPUTS SS_MAX_INPUTS

typedef enum { MODE_TORQUE = 0, MODE_IMPEDANCE = 1 } ControllerMode;

/* Every parameter of the controller. */
typedef struct {
    int mode;              /* 0 torque, 1 impedance */
    int compensator;       /* subtract C_L phi_L_meas from the torque reference */
    double B_d;            /* virtual damping [N.m.s/rad] */
    SynthesisParams design;  /* what the design depends on (structure, I_d, omega_max, ...) */
} ControllerSettings;

/* Single-input block of the running controller (with I_d folded in). */
typedef struct {
    int n;
    double A[SC_MAX_ORDER][SC_MAX_ORDER];
    double B[SC_MAX_ORDER];
    double C[SC_MAX_ORDER];
    double D;
    double x[SC_MAX_ORDER];
} SisoBlock;

typedef struct {
    ControllerSettings c;
    DiscreteSS torque;
    double x_torque[SC_MAX_ORDER];
    SisoBlock compensator;
    SisoBlock velocity;
    double omega_d;  /* saturated command of the last sample [rad/s] */
    double tau_d;    /* desired torque of the last sample [N.m] */
} SeaController;

/* A sample whose command before saturation exceeds this multiple of omega_max is
 * refused (COMMAND_LIMIT_RATIO of sea_fmu/core/controller.py). */
#define SC_COMMAND_LIMIT_RATIO 1e6
/* Below this sum of the inputs' magnitudes only this sample's command is checked
 * (_FAST_INPUTS of controller.py); above it, also the next sample's with the inputs held. */
#define SC_FAST_INPUTS 1e3

/* Check the parameters (the checks and messages of the Python core's
 * ControllerConfig, in its order); on problems write every one to msg and return 0. */
int sea_controller_check(const ControllerSettings *c, char *msg, size_t size);

/* Design the controller for the (checked) settings and build it with zero state.
 * Returns 0 (the design's refusal in msg, the controller untouched) if the design
 * cannot be made. */
int sea_controller_reset(SeaController *ctl, const ControllerSettings *c, char *msg,
                         size_t size);

/* A controller restored from a saved state, with the (checked) settings c: design
 * again and rebuild the blocks keeping their states. Returns 0 (msg written) if the
 * design fails, a block's size differs from the state's, or the state is not
 * finite. */
int sea_controller_restore(SeaController *ctl, const ControllerSettings *c, char *msg,
                           size_t size);

/* One sample with the inputs at the sample instant (omega_d in ctl->omega_d). Returns
 * 0 (msg written) if the command it asks for is not finite or beyond
 * SC_COMMAND_LIMIT_RATIO omega_max (see controller.py): the controller is as it was,
 * except on the fast path (inputs summing to at most SC_FAST_INPUTS), where the
 * state was already out of range and the sample is not undone. */
int sea_controller_step(SeaController *ctl, double tau_ref, double phi_L_ref, double tau_meas,
                        double phi_L_meas, char *msg, size_t size);

#endif /* SEA_CONTROLLER_MODEL_H */
