/*
 * sea_plant_me.c - the SEA plant for model exchange: derivatives, event
 * indicators, modes and the sampled sensor (see sea_plant_me.h).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sea_noise.h"
#include "sea_plant_me.h"

/* ------------------------------------------------------------------ springs */

static double tension_in_mode(const SeaPlant *s, double e, int mode)
{
    switch (mode) {
    case SPRING_SLACK: return 0.0;
    case SPRING_TAUT: return s->k * e;
    default: return s->k * e + s->k_stop * (e - s->travel);
    }
}

/* The mode the extension e is in (slack for e <= 0, as the co-simulation tensions). */
static int mode_of(const SeaPlant *s, double e)
{
    if (e <= 0.0) {
        return SPRING_SLACK;
    }
    return e > s->travel ? SPRING_STOP : SPRING_TAUT;
}

static void extensions(const SeaPlantME *me, double phi_L_in, double *e1, double *e2)
{
    double r = me->plant.p.r_winch, e0 = me->plant.p.spring_pretension;
    double delta = r * (me->x[0] - sea_me_phi_L(me, phi_L_in));
    *e1 = e0 + delta;
    *e2 = e0 - delta;
}

double sea_me_phi_L(const SeaPlantME *me, double phi_L_in)
{
    switch (me->plant.p.load_mode) {
    case LOAD_PRESCRIBED: return phi_L_in;
    case LOAD_FREE: return me->x[3];
    default: return me->plant.phi_L;  /* phi_L0, set by sea_plant_reset */
    }
}

double sea_me_torque(const SeaPlantME *me, double phi_L_in)
{
    double e1, e2;
    extensions(me, phi_L_in, &e1, &e2);
    return me->plant.p.r_winch * (tension_in_mode(&me->plant, e1, me->mode[0])
                                  - tension_in_mode(&me->plant, e2, me->mode[1]));
}

double sea_me_command(const SeaPlantME *me, double omega_d)
{
    double wmax = me->plant.p.omega_max;
    return omega_d > wmax ? wmax : (omega_d < -wmax ? -wmax : omega_d);
}

void sea_me_derivatives(const SeaPlantME *me, double omega_d, double phi_L_in, double tau_h,
                        double dx[SEA_ME_N_STATES])
{
    const SeaPlantParams *p = &me->plant.p;
    double u = sea_me_command(me, omega_d), w = me->x[1], z = me->x[2];
    double tau_L = sea_me_torque(me, phi_L_in);
    double tau_A = p->K_pv * (u - w) + p->K_iv * z;
    dx[0] = w;
    dx[1] = (tau_A - p->b_f * w - tau_L) / p->J_A;
    dx[2] = u - w;
    if (p->load_mode == LOAD_FREE) {
        dx[3] = me->x[4];
        dx[4] = (tau_L + tau_h - p->b_L * me->x[4]) / p->J_L;
    } else {
        dx[3] = 0.0;
        dx[4] = 0.0;
    }
}

void sea_me_indicators(const SeaPlantME *me, double phi_L_in, double z[SEA_ME_N_INDICATORS])
{
    double e1, e2;
    extensions(me, phi_L_in, &e1, &e2);
    z[0] = e1;
    z[1] = e1 - me->plant.travel;
    z[2] = e2;
    z[3] = e2 - me->plant.travel;
}

int sea_me_slack(const SeaPlantME *me)
{
    return me->mode[0] == SPRING_SLACK ? 1 : (me->mode[1] == SPRING_SLACK ? 2 : 0);
}

int sea_me_at_stop(const SeaPlantME *me)
{
    return me->mode[0] == SPRING_STOP ? 1 : (me->mode[1] == SPRING_STOP ? 2 : 0);
}

/* ------------------------------------------------------------------ sensor */

/* Tension by the extension alone (no mode), for the quantised sensor extensions. */
static double tension(const SeaPlant *s, double e)
{
    return tension_in_mode(s, e, mode_of(s, e));
}

static void sample(SeaPlantME *me, double phi_L_in)
{
    const SeaPlant *s = &me->plant;
    double r = s->p.r_winch, res = s->p.encoder_resolution, e1, e2, meas;
    extensions(me, phi_L_in, &e1, &e2);
    if (res > 0.0) {  /* round half to even, as the co-simulation sensor */
        e1 = e1 > 0.0 ? nearbyint(e1 / res) * res : 0.0;
        e2 = e2 > 0.0 ? nearbyint(e2 / res) * res : 0.0;
    }
    if (0.0 < e1 && e1 <= s->travel && 0.0 < e2 && e2 <= s->travel) {
        meas = r * s->k * (e1 - e2);
    } else {
        meas = r * (tension(s, e1) - tension(s, e2));
    }
    if (s->noise_sd > 0.0) {
        meas += s->noise_sd * sea_normal(&me->noise);
    }
    me->tau_L_meas = meas;
    if (s->p.load_mode == LOAD_PRESCRIBED) {
        me->omega_L_meas = me->has_prev ? (phi_L_in - me->prev_phi_L_in) / me->period : 0.0;
        me->prev_phi_L_in = phi_L_in;
        me->has_prev = 1;
    }
}

/* The mode after an event for a spring of extension e moving at de/dt = rate. The
 * solver locates a crossing to within its root tolerance, on either side of the
 * surface: on the far side the extension's sign gives the new mode; on the near side
 * (|e - surface| <= SURFACE_TOL) the spring is at the surface and the direction of
 * motion decides. No band in which two modes are valid, so no hysteresis. */
#define SURFACE_TOL 1e-9  /* relative to the spring travel */

static int mode_after_event(const SeaPlant *s, int mode, double e, double rate)
{
    double tol = SURFACE_TOL * s->travel;
    int next = mode_of(s, e);
    if (next != mode) {
        return next;
    }
    if (mode == SPRING_TAUT && fabs(e) <= tol && rate < 0.0) {
        return SPRING_SLACK;
    }
    if (mode == SPRING_SLACK && fabs(e) <= tol && rate > 0.0) {
        return SPRING_TAUT;
    }
    if (mode == SPRING_TAUT && fabs(e - s->travel) <= tol && rate > 0.0) {
        return SPRING_STOP;
    }
    if (mode == SPRING_STOP && fabs(e - s->travel) <= tol && rate < 0.0) {
        return SPRING_TAUT;
    }
    return mode;
}

double sea_me_update(SeaPlantME *me, double t, double phi_L_in)
{
    double e1, e2, next, rate;
    extensions(me, phi_L_in, &e1, &e2);
    /* d(e1)/dt = r (omega_A - omega_L) = -d(e2)/dt; the held phi_L_in does not move */
    rate = me->plant.p.r_winch
           * (me->x[1] - (me->plant.p.load_mode == LOAD_FREE ? me->x[4] : 0.0));
    me->mode[0] = mode_after_event(&me->plant, me->mode[0], e1, rate);
    me->mode[1] = mode_after_event(&me->plant, me->mode[1], e2, -rate);
    next = me->t0 + (double)me->samples * me->period;
    if (t >= next - 1e-9 * me->period) {
        sample(me, phi_L_in);
        me->samples += 1;
        next = me->t0 + (double)me->samples * me->period;
    }
    return next;
}

/* ------------------------------------------------------------------ reset */

static int check_period(double period, char *msg, size_t size)
{
    if (!(isfinite(period) && period > 0.0)) {
        snprintf(msg, size, "sensor_period: must be finite and > 0, got %g", period);
        return 0;
    }
    return 1;
}

int sea_me_reset(SeaPlantME *me, const SeaPlantParams *p, double phi_A0, double phi_L0,
                 double period, double t0, char *msg, size_t size)
{
    if (!check_period(period, msg, size) || !sea_plant_check(p, msg, size)) {
        return 0;
    }
    memset(me, 0, sizeof *me);
    if (!sea_plant_reset(&me->plant, p, phi_A0, phi_L0, msg, size)) {
        return 0;
    }
    me->x[0] = me->plant.phi_A;
    me->x[1] = me->plant.omega_A;
    me->x[2] = me->plant.z;
    me->x[3] = me->plant.phi_L;
    me->x[4] = me->plant.omega_L;
    me->t0 = t0;
    me->period = period;
    me->samples = 0;
    me->prev_phi_L_in = phi_L0;
    me->has_prev = 0;
    me->noise = (uint64_t)p->seed;
    me->tau_L_meas = me->plant.tau_L;
    return 1;
}

int sea_me_restore(SeaPlantME *me, const SeaPlantParams *p, double period, char *msg,
                   size_t size)
{
    int i;
    if (!check_period(period, msg, size) || me->period != period
        || !sea_plant_restore(&me->plant, p, msg, size)) {
        if (msg[0] == '\0') {
            snprintf(msg, size, "the state's sensor period differs from sensor_period");
        }
        return 0;
    }
    for (i = 0; i < SEA_ME_N_STATES; i++) {
        if (!isfinite(me->x[i])) {
            snprintf(msg, size, "continuous state %d is not finite (%g)", i, me->x[i]);
            return 0;
        }
    }
    if (me->mode[0] < SPRING_SLACK || me->mode[0] > SPRING_STOP || me->mode[1] < SPRING_SLACK
        || me->mode[1] > SPRING_STOP || me->samples < 0 || !isfinite(me->t0)
        || !isfinite(me->tau_L_meas) || !isfinite(me->omega_L_meas)) {
        snprintf(msg, size, "the state's modes, sample count or sampled values are not valid");
        return 0;
    }
    return 1;
}
