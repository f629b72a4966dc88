/*
 * human_arm_model.h - the operator's arm at the handle in plain C (no FMI here).
 *
 * The same equations as sea_fmu/core/human.py (HumanArmModel), the reference:
 *
 *     phi_int(t)   = offset + amplitude sin(2 pi f t)
 *     omega_int(t) = 2 pi f amplitude cos(2 pi f t)
 *     tau_h        = K_h (phi_int - phi_L) + B_h (omega_int - omega_L)
 *                    + pulse_amplitude   if pulse_time <= t < pulse_time + pulse_duration
 *
 * The arm is stateless.
 */
#ifndef HUMAN_ARM_MODEL_H
#define HUMAN_ARM_MODEL_H

#include <stddef.h>

typedef struct {
    double K_h;              /* arm stiffness at the winch [N.m/rad] */
    double B_h;              /* arm damping at the winch [N.m.s/rad] */
    double amplitude;        /* intended motion [rad] */
    double frequency;        /* [Hz] */
    double offset;           /* [rad] */
    double pulse_time;       /* [s] */
    double pulse_amplitude;  /* [N.m] */
    double pulse_duration;   /* [s] */
} HumanArm;

/* Check the parameters; on problems write them to msg and return 0. */
int human_arm_check(const HumanArm *arm, char *msg, size_t size);

/* Torque of the arm on the handle at time t [s] for the handle angle and speed. */
double human_arm_torque(const HumanArm *arm, double t, double phi_L, double omega_L);

#endif /* HUMAN_ARM_MODEL_H */
