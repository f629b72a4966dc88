/*
 * human_arm_model.c - impedance of the human arm around an intended motion
 * (sea_fmu/core/human.py in C; equations in human_arm_model.h).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "human_arm_model.h"

static int check(char *msg, size_t size, const char *name, double v, int nonnegative)
{
    size_t used = strlen(msg);
    const char *reason = NULL;
    if (!isfinite(v)) {
        reason = "must be finite";
    } else if (nonnegative && v < 0.0) {
        reason = "must be >= 0";
    }
    if (reason == NULL) {
        return 1;
    }
    if (used + 4 < size) {
        snprintf(msg + used, size - used, "%s%s: %s, got %g", used ? "; " : "", name, reason, v);
    }
    return 0;
}

int human_arm_check(const HumanArm *a, char *msg, size_t size)
{
    int ok = 1;
    msg[0] = '\0';
    ok &= check(msg, size, "K_h", a->K_h, 1);
    ok &= check(msg, size, "B_h", a->B_h, 1);
    ok &= check(msg, size, "amplitude", a->amplitude, 0);
    ok &= check(msg, size, "frequency", a->frequency, 1);
    ok &= check(msg, size, "offset", a->offset, 0);
    ok &= check(msg, size, "pulse_time", a->pulse_time, 0);
    ok &= check(msg, size, "pulse_amplitude", a->pulse_amplitude, 0);
    ok &= check(msg, size, "pulse_duration", a->pulse_duration, 1);
    return ok;
}

double human_arm_torque(const HumanArm *a, double t, double phi_L, double omega_L)
{
    const double pi = 3.141592653589793;
    double w = 2.0 * pi * a->frequency;
    double phi_int = a->offset + a->amplitude * sin(w * t);
    double omega_int = w * a->amplitude * cos(w * t);
    double pulse = 0.0;
    if (a->pulse_time <= t && t < a->pulse_time + a->pulse_duration) {
        pulse = a->pulse_amplitude;
    }
    return a->K_h * (phi_int - phi_L) + a->B_h * (omega_int - omega_L) + pulse;
}
