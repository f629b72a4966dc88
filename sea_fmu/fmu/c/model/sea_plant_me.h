/*
 * sea_plant_me.h - the cable-driven SEA as a model-exchange model (no FMI here).
 *
 * The host integrates the continuous states
 *
 *     x = (phi_A, omega_A, z, phi_L, omega_L)
 *
 * (winch angle and speed, servo PI integrator, handle angle and speed; the
 * handle states move in load_mode 2 only), from the derivatives of the equations
 * of sea_plant_model.c (sea_fmu/core/plant.py is the reference):
 *
 *     u = clip(omega_d, -omega_max, omega_max)
 *     dphi_A = omega_A,  dz = u - omega_A
 *     J_A domega_A = K_pv (u - omega_A) + K_iv z - b_f omega_A - tau_L
 *     dphi_L = omega_L,  J_L domega_L = tau_L + tau_h - b_L omega_L      (load_mode 2)
 *     tau_L = r (T(e1, m1) - T(e2, m2)),  e1,2 = e0 +- r (phi_A - phi_L)
 *     T(e, slack) = 0,  T(e, taut) = k e,  T(e, stop) = k e + k_stop (e - travel)
 *
 * Switching without chattering: each spring has a discrete mode m (slack, taut,
 * at its end stop) that changes only at events, so the right-hand side the
 * integrator sees is smooth (linear) between events. The event indicators are
 * e1, e1 - travel, e2, e2 - travel; at an event the modes are set from the signs
 * of the extensions (slack for e <= 0, stop for e > travel, the convention of
 * the co-simulation plant's tensions). T is continuous across both surfaces
 * (T = 0 at e = 0 in both adjacent modes, k_stop (e - travel) = 0 at e = travel),
 * so a mode switch changes no derivative by a jump and a crossing cannot trigger
 * a second event by itself: no hysteresis band is needed.
 *
 * The torque sensor is sampled: time events at t0 + k Ts_sensor (k = 0, 1, ...),
 * where tau_L_meas (the quantised spring extensions plus seeded Gaussian noise)
 * and, in load_mode 1, omega_L (the backward difference of phi_L_in over one
 * sample) are updated and then held. With Ts_sensor equal to a co-simulation
 * step h they are the co-simulation plant's values after each step.
 *
 * The parameters, their checks, the derived values (k, k_stop, travel) and the
 * initial state at rest come from the co-simulation model itself
 * (sea_plant_check, sea_plant_reset of sea_plant_model.c). The noise sequence is
 * this file's own (splitmix64 with Box-Muller), not the co-simulation plant's:
 * same variance, another sequence (sea_plant_model.c keeps its generator static).
 */
#ifndef SEA_PLANT_ME_H
#define SEA_PLANT_ME_H

#include <stddef.h>
#include <stdint.h>

#include "sea_plant_model.h"

#define SEA_ME_N_STATES 5
#define SEA_ME_N_INDICATORS 4

typedef enum { SPRING_SLACK = 0, SPRING_TAUT = 1, SPRING_STOP = 2 } SpringMode;

typedef struct {
    SeaPlant plant;           /* parameters and derived values; its own state is unused */
    double x[SEA_ME_N_STATES];
    int mode[2];              /* SpringMode of spring 1 and 2 */
    double t0;                /* start time [s] */
    double period;            /* sensor sample period [s] */
    long long samples;        /* samples taken; the next is at t0 + samples * period */
    double tau_L_meas;        /* sampled sensor reading [N.m] */
    double omega_L_meas;      /* sampled handle speed, load_mode 1 [rad/s] */
    double prev_phi_L_in;     /* phi_L_in at the previous sample [rad] */
    int has_prev;
    uint64_t noise;           /* splitmix64 state of the sensor noise */
} SeaPlantME;

/* Check the parameters (sea_plant_check) and the sample period, then put the plant at
 * rest at (phi_A0, phi_L0) at time t0. Returns 0 (msg written) on a problem. The first
 * sensor sample is taken by the first sea_me_update (at t0). */
int sea_me_reset(SeaPlantME *me, const SeaPlantParams *p, double phi_A0, double phi_L0,
                 double period, double t0, char *msg, size_t size);

/* A model restored from a saved state with the (checked) parameters p. Returns 0 (msg
 * written) if the state is not valid. */
int sea_me_restore(SeaPlantME *me, const SeaPlantParams *p, double period, char *msg,
                   size_t size);

/* Handle angle [rad]: phi_L0 (load_mode 0), phi_L_in (1) or the state (2). */
double sea_me_phi_L(const SeaPlantME *me, double phi_L_in);

/* Spring torque tau_L [N.m] of the current state in the current modes. */
double sea_me_torque(const SeaPlantME *me, double phi_L_in);

/* Velocity command after saturation [rad/s]. */
double sea_me_command(const SeaPlantME *me, double omega_d);

/* The derivatives dx of the current state x with the inputs. */
void sea_me_derivatives(const SeaPlantME *me, double omega_d, double phi_L_in, double tau_h,
                        double dx[SEA_ME_N_STATES]);

/* The event indicators e1, e1 - travel, e2, e2 - travel [m]. */
void sea_me_indicators(const SeaPlantME *me, double phi_L_in, double z[SEA_ME_N_INDICATORS]);

/* Event at time t [s]: set the modes from the state and take the sensor sample if one
 * is due. Returns the time of the next sample (the next time event) [s]. */
double sea_me_update(SeaPlantME *me, double t, double phi_L_in);

/* Slack (0, 1, 2) and end-stop (0, 1, 2) flags of the modes, as the co-simulation plant's. */
int sea_me_slack(const SeaPlantME *me);
int sea_me_at_stop(const SeaPlantME *me);

#endif /* SEA_PLANT_ME_H */
