/*
 * sea_synthesis.h - the controller design of sea_fmu/core in C: the H2 2-DOF
 * synthesis (synthesis.py), the PI baseline, the compensators C_L (impedance.py),
 * the velocity filter, and their discretisation with the observer-form
 * anti-windup (discrete.py). Portable C99 + libm, no allocation, no globals:
 * every function is reentrant.
 *
 * The steps and the refusals are those of the Python core, with the same messages
 * (the DesignError texts), so a native SeaController refuses what the pythonfmu one
 * refuses and says why in the same words. Polynomials are highest power first.
 */
#ifndef SEA_SYNTHESIS_H
#define SEA_SYNTHESIS_H

#include <stddef.h>

#include "poly.h"

#define SS_MAX_ORDER 20   /* largest state dimension of a discrete block */
#define SS_MAX_INPUTS 3
/* synthesis.PADE_ORDER_MAX, params.T_D_MAX [s], synthesis.PADE_PHASE_TOL_DEG [deg] */
#define SS_PADE_ORDER_MAX 4
#define SS_T_D_MAX 0.05
#define SS_PADE_PHASE_TOL_DEG 1.0

/* Discrete block x+ = A x + B u, y = C x + D u (n states, n_in inputs). */
typedef struct {
    int n;
    int n_in;
    double A[SS_MAX_ORDER][SS_MAX_ORDER];
    double B[SS_MAX_ORDER][SS_MAX_INPUTS];
    double C[SS_MAX_ORDER];
    double D[SS_MAX_INPUTS];
} DiscreteSS;

/* Everything the design depends on (checked by the caller: finite, in range). */
typedef struct {
    double J_A, b_f, K_s, K_pv, K_iv, omega_max;  /* plant used for the design */
    double rho, lam, k;                           /* 2-DOF weights */
    double Kp, Ki;                                /* PI gains */
    double Ts, T_f, compensator_cutoff_hz, I_d;
    double T_d;            /* input delay of the plant [s], 0 .. SS_T_D_MAX */
    int pade_order;        /* order of its Pade approximant, 1 .. SS_PADE_ORDER_MAX */
    int structure;         /* 0 2-DOF, 1 PI */
    int compensator_kind;  /* 0 C_L = G2, 1 inverse compensator */
    int method;            /* 0 Tustin, 1 ZOH */
} SynthesisParams;

/* The design: continuous polynomials and the discrete blocks the controller runs. */
typedef struct {
    Poly a, b;              /* plant P = b/a, with the Pade approximant of the delay */
    Poly d_rho, d_lk;       /* spectral factors (2-DOF; [0] for the PI) */
    Poly p, n1, q, c;       /* C1 = n1/p, C2 = q/p, c = a p + b q */
    Poly G1_num, G1_den;    /* tau_d -> tau_L, loop closed */
    Poly G2_num, G2_den;    /* phi_L -> tau_L, loop closed */
    Poly CL_num, CL_den;    /* the compensator of the chosen kind */
    Poly f;                 /* anti-windup polynomial, leading coefficient p's */
    DiscreteSS torque;      /* inputs (r, y, sat u) of f u = n1 r - q y + (f - p) sat u */
    DiscreteSS compensator; /* input phi_L_meas */
    DiscreteSS velocity;    /* s / (T_f s + 1), input phi_L_meas */
} Synthesis;

/* The whole design for `in`. Returns 0 with the reason in msg (the Python core's
 * DesignError message) if it cannot be made. */
int sea_synthesise(const SynthesisParams *in, Synthesis *out, char *msg, size_t size);

/* Steps of the design, for tests and for other plants. Each returns 0 with the
 * reason in msg on a refusal. */
/* Stable spectral factor d, d(-s) d(s) = even(s), roots found in sigma = s^2. */
int sea_spectral_factor(const Poly *even, const char *name, Poly *d, char *msg, size_t size);
/* Steps 1-5 of the H2 2-DOF design for any strictly proper P = b/a: fills d_rho,
 * d_lk, p, q, n1 and c of out. */
int sea_h2_two_dof(const Poly *a, const Poly *b, double rho, double lam, double k,
                   Synthesis *out, char *msg, size_t size);
/* The [N/N] Pade approximant num/den of exp(-s T_d) (synthesis.pade; 1/1 for T_d = 0). */
void sea_pade(double T_d, int order, Poly *num, Poly *den);
/* The -3 dB bandwidth of num/den [rad/s] (synthesis.bandwidth, w_max 1e5 rad/s):
 * HUGE_VAL if |G| stays above the level. */
double sea_bandwidth(const Poly *num, const Poly *den);
/* Discrete (A, B, C, D) of the blocks nums[i]/den (i < k) at sample time Ts by
 * method 0 Tustin or 1 ZOH (scipy.signal.cont2discrete of the observable canonical
 * realisation, as discrete.discretise). */
int sea_discretise(const Poly *nums, int k, const Poly *den, double Ts, int method,
                   DiscreteSS *out, char *msg, size_t size);

#endif /* SEA_SYNTHESIS_H */
