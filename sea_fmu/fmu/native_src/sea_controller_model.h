/*
 * sea_controller_model.h - the sampled SEA controller in plain C (no FMI here).
 *
 * The same equations as sea_fmu/core/controller.py (SeaControllerModel), which is
 * the reference. The synthesis (H2 2-DOF or PI, the compensators) and the
 * discretisation are done at build time in Python by sea_fmu.fmu.native, which
 * writes their discrete state-space matrices for both structures into the
 * generated sea_controller_design.c; this file only runs them.
 */
#ifndef SEA_CONTROLLER_MODEL_H
#define SEA_CONTROLLER_MODEL_H

#include <stddef.h>

#define SC_MAX_ORDER 8
#define SC_MAX_INPUTS 3

/* Discrete block x+ = A x + B u, y = C x + D u (n states, n_in inputs). */
typedef struct {
    int n;
    int n_in;
    double A[SC_MAX_ORDER][SC_MAX_ORDER];
    double B[SC_MAX_ORDER][SC_MAX_INPUTS];
    double C[SC_MAX_ORDER];
    double D[SC_MAX_INPUTS];
} DiscreteSS;

/* The discretised design of one torque-controller structure. */
typedef struct {
    const char *problem;          /* NULL, or why this structure could not be designed */
    DiscreteSS torque;            /* inputs (r, y, sat(u)) of f u = n1 r - q y + (f - p) sat(u) */
    DiscreteSS paper;             /* compensator kind 0, C_L = G2; input phi_L_meas */
    const char *inverse_problem;  /* NULL, or why kind 1 is not available */
    DiscreteSS inverse;           /* kind 1: C_L = A(s) + I_d B(s); inputs (phi_L, phi_L) */
} StructureDesign;

typedef struct {
    DiscreteSS velocity;          /* omega_L estimate s / (T_f s + 1); input phi_L_meas */
    StructureDesign structure[2]; /* 0 2-DOF, 1 PI */
} ControllerDesign;

/* Generated at build time (sea_controller_design.c): read-only data. */
extern const ControllerDesign SEA_CONTROLLER_DESIGN;

typedef enum { MODE_TORQUE = 0, MODE_IMPEDANCE = 1 } ControllerMode;

/* What stays changeable at run time. */
typedef struct {
    int mode;              /* 0 torque, 1 impedance */
    int structure;         /* 0 2-DOF, 1 PI */
    int compensator;       /* subtract C_L phi_L_meas from the torque reference */
    int compensator_kind;  /* 0 C_L = G2, 1 inverse compensator */
    double I_d;            /* virtual stiffness [N.m/rad] */
    double B_d;            /* virtual damping [N.m.s/rad] */
    double omega_max;      /* saturation of the command [rad/s] */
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

/* Check the settings against the design; on problems write them to msg and return 0. */
int sea_controller_check(const ControllerSettings *c, const ControllerDesign *d, char *msg,
                         size_t size);

/* Build the controller (checked settings) with zero state. */
void sea_controller_reset(SeaController *ctl, const ControllerSettings *c,
                          const ControllerDesign *d);

/* A controller restored from a saved state, with the (checked) settings c: rebuild
 * the blocks from the design keeping their states. Returns 0 (msg written) if the
 * state is not finite. */
int sea_controller_restore(SeaController *ctl, const ControllerSettings *c,
                           const ControllerDesign *d, char *msg, size_t size);

/* One sample with the inputs at the sample instant (omega_d in ctl->omega_d). Returns
 * 0 (msg written) if the command it asks for is not finite or beyond
 * SC_COMMAND_LIMIT_RATIO omega_max (see controller.py): the controller is as it was,
 * except on the fast path (inputs summing to at most SC_FAST_INPUTS), where the
 * state was already out of range and the sample is not undone. */
int sea_controller_step(SeaController *ctl, double tau_ref, double phi_L_ref, double tau_meas,
                        double phi_L_meas, char *msg, size_t size);

#endif /* SEA_CONTROLLER_MODEL_H */
