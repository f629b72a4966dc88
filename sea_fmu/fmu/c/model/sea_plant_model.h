/*
 * sea_plant_model.h - the cable-driven SEA's physics in plain C (no FMI here).
 *
 * The same equations as sea_fmu/core/plant.py (SeaPlantModel), which is the
 * reference: velocity servo with command saturation, motor and gear at the
 * winch, two pull-only cable springs with end stops, the handle (fixed,
 * prescribed or free), the quantised torque sensor and classical RK4 substeps.
 * See sea_plant_model.c for the equations.
 *
 * The sensor noise comes from this file's own seeded generator (xoshiro256**
 * seeded by splitmix64, Gaussian by Box-Muller), not numpy's PCG64: with the
 * same seed the native and the Python plant draw different noise sequences of
 * the same variance. Trajectories are compared with the noise off.
 */
#ifndef SEA_PLANT_MODEL_H
#define SEA_PLANT_MODEL_H

#include <stddef.h>
#include <stdint.h>

typedef enum { LOAD_FIXED = 0, LOAD_PRESCRIBED = 1, LOAD_FREE = 2 } LoadMode;

/* Parameters (SI, everything as rotation about the winch, x = r phi). */
typedef struct {
    double J_A;        /* reflected inertia of motor and gear [kg.m2] */
    double b_f;        /* reflected viscous friction [N.m.s/rad] */
    double K_s;        /* equivalent stiffness of the two springs [N.m/rad] */
    double K_pv;       /* servo PI proportional gain [N.m.s/rad] */
    double K_iv;       /* servo PI integral gain [N.m/rad] */
    double omega_max;  /* saturation of the velocity command [rad/s] */
    double r_winch;    /* winch radius [m] */
    int load_mode;     /* LoadMode */
    double J_L;        /* handle and slider inertia [kg.m2] */
    double b_L;        /* slider viscous friction [N.m.s/rad] */
    double spring_free_length;    /* [m] */
    double spring_max_length;     /* [m] */
    double spring_pretension;     /* pre-extension of each spring [m] */
    double stop_stiffness_ratio;  /* end-stop stiffness per spring stiffness [1] */
    double encoder_resolution;    /* [m]; 0: no quantisation */
    double noise_variance;        /* of the noise on tau_L_meas [N2.m2]; 0: none */
    double seed;                  /* noise seed, a non-negative integer [1] */
    double max_substep;           /* largest RK4 substep [s] */
    double T_d;                   /* pure input delay of omega_cmd [s], 0 .. SEA_PLANT_T_D_MAX */
} SeaPlantParams;

/* params.T_D_MAX [s], and the capacity of the delay line (commands not yet acting): a
 * step of h holds at most T_d / h + 2 of them, so T_d = 0.05 s allows h >= 5e-5 s. */
#define SEA_PLANT_T_D_MAX 0.05
#define SEA_PLANT_MAX_PENDING 1024  /* = interface.NATIVE_DELAY_LINE (a test keeps them equal) */

/* Largest RK4 substeps per step (bounded work; MAX_SUBSTEPS of sea_fmu/core/plant.py). */
#define SEA_PLANT_MAX_SUBSTEPS 100000
/* RK4 is stable for every z = lambda dt with Re z <= 0 and |z| <= RK4_RADIUS (the smallest
 * radius of its stability boundary in the left half-plane, 2.61558..., rounded down); the
 * substep limit keeps a factor RK4_MARGIN on it (RK4_RADIUS, RK4_MARGIN of plant.py). */
#define SEA_PLANT_RK4_RADIUS 2.6155
#define SEA_PLANT_RK4_MARGIN 2.0

/* The largest RK4 substep that resolves the fastest mode (substep_limit of plant.py). */
typedef struct {
    double max_substep;      /* [s], margin included; 0 if a rate overflows */
    double re, im;           /* the fastest eigenvalue [1/s] */
    const char *springs;     /* the spring state of that mode */
    double stiffness;        /* tangent stiffness of the springs at the winch [N.m/rad] */
} SeaPlantSubstepLimit;

typedef struct {
    uint64_t s[4];
} NoiseGenerator;

/* The RK4 substeps over one chunk of the step, composed into one affine map
 * x -> M x + N v while the springs are linear (see sea_plant_model.c). */
typedef struct {
    int size;        /* substeps in the chunk */
    double c2;       /* 0.5 T^2, T the chunk's duration [s2] */
    double M[5][5];  /* state map; states (phi_A, omega_A, z[, phi_L, omega_L]) */
    double N[5][3];  /* input map; inputs as in sea_plant_model.c */
} ChunkMap;

typedef struct {
    SeaPlantParams p;
    /* derived from the parameters */
    double k;        /* stiffness of one spring [N/m] */
    double k_stop;   /* end-stop stiffness [N/m] */
    double travel;   /* extension range of one spring [m] */
    double d_lin;    /* |phi_A - phi_L| below this: both cables taut, inside the travel [rad] */
    double noise_sd; /* [N.m] */
    /* substeps and chunk maps for the step size map_h (0: none made yet) */
    double map_h;
    int n_sub;       /* RK4 substeps per step */
    double dt;       /* substep [s] */
    int n_full;      /* chunks of full.size substeps, then one of rest.size if rest.size > 0 */
    ChunkMap full, rest;
    /* state */
    double phi_A, omega_A, z;   /* winch angle, speed, servo integrator [rad, rad/s, rad] */
    double phi_L, omega_L;      /* handle angle and speed [rad, rad/s] */
    double prev_phi_L_in;       /* previous prescribed angle (load_mode 1) [rad] */
    int has_prev;
    NoiseGenerator rng;
    /* outputs after the last step (or reset) */
    double tau_L, tau_L_meas, omega_L_out, omega_cmd;
    int slack, at_stop;
    /* the delay line (T_d > 0): the command acting now, and the commands to act at
     * pending_t[] (a ring buffer: pending_head, n_pending) */
    double ud;
    int pending_head, n_pending;
    double pending_t[SEA_PLANT_MAX_PENDING], pending_u[SEA_PLANT_MAX_PENDING];
} SeaPlant;

/* The substep limit of the (otherwise valid) parameters p. */
SeaPlantSubstepLimit sea_plant_substep_limit(const SeaPlantParams *p);

/* Check the parameters, max_substep against the substep limit included; on
 * problems write "name: reason" for each to msg and return 0. */
int sea_plant_check(const SeaPlantParams *p, char *msg, size_t size);

/* Set the parameters (checked) and put the plant at rest in equilibrium at
 * (phi_A0, phi_L0), the noise generator re-seeded. Returns 0 (msg written) if the
 * initial state is not finite. */
int sea_plant_reset(SeaPlant *plant, const SeaPlantParams *p, double phi_A0, double phi_L0,
                    char *msg, size_t size);

/* Advance from t by h [s] with the inputs held: omega_d [rad/s], phi_L_in [rad]
 * (load_mode 1) and tau_h [N.m] (load_mode 2). With T_d > 0 the command acts from
 * t + T_d: the step is integrated in segments split at the instants a delayed
 * command starts to act (sea_fmu/core/plant.py, the same splitting). Returns 0 (msg written, the plant
 * as it was before the call) if the step needs more than SEA_PLANT_MAX_SUBSTEPS
 * substeps or would make a state or output non-finite. */
int sea_plant_step(SeaPlant *plant, double t, double h, double omega_d, double phi_L_in,
                   double tau_h, char *msg, size_t size);

/* A plant restored from a saved state, with the (checked) parameters p: rebuild what
 * derives from p, check the state. Returns 0 (msg written) if the state is not valid. */
int sea_plant_restore(SeaPlant *plant, const SeaPlantParams *p, char *msg, size_t size);

#endif /* SEA_PLANT_MODEL_H */
