/*
 * sea_plant_model.c - physics of the cable-driven SEA (sea_fmu/core/plant.py in C).
 *
 * Velocity servo (ESCON PI loop) with command saturation:
 *
 *     u         = clip(omega_d, -omega_max, +omega_max)       (omega_cmd)
 *     dz/dt     = u - omega_A                                  (servo integrator)
 *     tau_A     = K_pv (u - omega_A) + K_iv z
 *
 * Motor and gear at the winch (paper eq. 1):
 *
 *     dphi_A/dt = omega_A
 *     J_A domega_A/dt = tau_A - b_f omega_A - tau_L
 *
 * Two cable-spring branches of stiffness k = K_s / (2 r^2), pre-extended by e0:
 *
 *     delta = r (phi_A - phi_L),  e1 = e0 + delta,  e2 = e0 - delta
 *     T_i   = k max(e_i, 0) + k_stop max(e_i - travel, 0)     (a cable only pulls)
 *     tau_L = r (T1 - T2)          (= K_s (phi_A - phi_L) while both are taut, eq. 2)
 *
 * Load: fixed (phi_L = phi_L0), prescribed (phi_L = phi_L_in held over the step,
 * omega_L the backward difference) or free:
 *
 *     J_L domega_L/dt = tau_L + tau_h - b_L omega_L,  dphi_L/dt = omega_L
 *
 * Sensor: each spring's extension quantised to the encoder resolution res
 * (round half to even, like Python's round), plus Gaussian noise:
 *
 *     e_meas_i   = round(max(e_i, 0) / res) res
 *     tau_L_meas = r (T1(e_meas_1) - T2(e_meas_2)) + v,   v ~ N(0, noise_variance)
 *
 * Integration: n = ceil(h / max_substep) classical RK4 substeps of dt = h / n
 * with the inputs held.
 *
 * Linear-region fast path (the same as the Python model's): while both cables
 * are taut and inside their travel the plant is linear, x' = A x + B v, and one
 * RK4 substep is exactly the affine map x -> Md x + Nd v with
 *
 *     Md = I + X + X^2/2 + X^3/6 + X^4/24,  Nd = dt (I + X/2 + X^2/6 + X^3/24) B,
 *     X = dt A.
 *
 * K substeps compose to x -> Md^K x + (sum_j Md^j) Nd v, applied over chunks of at
 * most 1 ms. A chunk is accepted only if the deflection d = phi_A - phi_L stays
 * inside the linear region with the margin 0.5 T^2 (|d''(t0)| + |d''(t1)|), four
 * times the bound on its deviation from linear interpolation; otherwise the
 * chunk is redone substep by substep with the nonlinear springs. Both paths are
 * the same RK4 up to rounding.
 *
 *     load fixed or prescribed: x = (phi_A, omega_A, z),
 *                               v = ((K_pv u + K_s phi_L) / J_A, u)
 *     free handle:              x = (phi_A, omega_A, z, phi_L, omega_L),
 *                               v = (K_pv u / J_A, u, tau_h / J_L)
 *
 * Limits, as in plant.py (refused, never a wrong result):
 * - max_substep above the substep limit is refused by sea_plant_check: RK4 must
 *   resolve the fastest mode of the linearised plant in every spring state,
 *   |lambda dt| <= RK4_RADIUS / RK4_MARGIN; lambda are the roots of the
 *   characteristic polynomials of mode_polynomials() in plant.py (found here by
 *   Durand-Kerner iteration on the scaled polynomial).
 * - A step of more than SEA_PLANT_MAX_SUBSTEPS substeps is refused.
 * - After every step the states and outputs are checked before they are
 *   published; a non-finite one fails the step and the plant keeps its state.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sea_digits.h"
#include "sea_plant_model.h"

/* ------------------------------------------------------------------ noise */

static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static void noise_seed(NoiseGenerator *g, uint64_t seed)
{
    int i;
    for (i = 0; i < 4; i++) {
        g->s[i] = splitmix64(&seed);
    }
}

static uint64_t rotl(uint64_t x, int k)
{
    return (x << k) | (x >> (64 - k));
}

/* xoshiro256** (Blackman & Vigna) */
static uint64_t noise_next(NoiseGenerator *g)
{
    uint64_t *s = g->s;
    uint64_t result = rotl(s[1] * 5, 7) * 9;
    uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

/* Standard normal by Box-Muller (one value per call). */
static double noise_normal(NoiseGenerator *g)
{
    const double two_pi = 6.283185307179586;
    double u1 = ((double)(noise_next(g) >> 11) + 1.0) * 0x1.0p-53;  /* (0, 1] */
    double u2 = (double)(noise_next(g) >> 11) * 0x1.0p-53;          /* [0, 1) */
    return sqrt(-2.0 * log(u1)) * cos(two_pi * u2);
}

/* ------------------------------------------------------------------ parameters */

/* Append "name: reason" to msg ("; " between problems). */
static void problem(char *msg, size_t size, const char *name, const char *reason, double v)
{
    size_t used = strlen(msg);
    if (used + 4 >= size) {
        return;
    }
    snprintf(msg + used, size - used, "%s%s: %s, got %g", used ? "; " : "", name, reason, v);
}

static int check_positive(char *msg, size_t size, const char *name, double v, int strict)
{
    if (!isfinite(v)) {
        problem(msg, size, name, "must be finite", v);
        return 0;
    }
    if (strict ? !(v > 0.0) : !(v >= 0.0)) {
        problem(msg, size, name, strict ? "must be > 0" : "must be >= 0", v);
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------ substep limit */

typedef struct {
    double re, im;
} Complex;

static Complex c_sub(Complex a, Complex b)
{
    Complex r;
    r.re = a.re - b.re;
    r.im = a.im - b.im;
    return r;
}

static Complex c_mul(Complex a, Complex b)
{
    Complex r;
    r.re = a.re * b.re - a.im * b.im;
    r.im = a.re * b.im + a.im * b.re;
    return r;
}

static Complex c_div(Complex a, Complex b)
{
    Complex r;
    double d = b.re * b.re + b.im * b.im;
    r.re = (a.re * b.re + a.im * b.im) / d;
    r.im = (a.im * b.re - a.re * b.im) / d;
    return r;
}

/* One Durand-Kerner sweep over the n root estimates z of the monic polynomial with
 * coefficients b; the largest correction. */
static double durand_kerner_sweep(const double *b, int n, Complex *z)
{
    double change = 0.0;
    int i, j, k;
    for (k = 0; k < n; k++) {
        Complex p = {1.0, 0.0}, q = {1.0, 0.0}, step;
        for (i = 0; i < n; i++) {            /* Horner: p(z_k) */
            p = c_mul(p, z[k]);
            p.re += b[i];
        }
        for (j = 0; j < n; j++) {
            if (j != k) {
                q = c_mul(q, c_sub(z[k], z[j]));
            }
        }
        if (q.re == 0.0 && q.im == 0.0) {
            q.re = 1e-300;
        }
        step = c_div(p, q);
        z[k] = c_sub(z[k], step);
        change = fmax(change, hypot(step.re, step.im));
    }
    return change;
}

/* The n roots z of the monic polynomial with coefficients b (roots of modulus <= 2):
 * Durand-Kerner from the powers of 0.4 + 0.9i, until no root moves more than 1e-15. */
static void durand_kerner(const double *b, int n, Complex *z)
{
    Complex guess = {0.4, 0.9};
    int k, iter;
    z[0].re = 1.0;
    z[0].im = 0.0;
    for (k = 1; k < n; k++) {
        z[k] = c_mul(z[k - 1], guess);
    }
    for (iter = 0; iter < 500; iter++) {
        if (durand_kerner_sweep(b, n, z) <= 1e-15) {
            break;
        }
    }
}

/* The root of largest modulus of x^n + a[0] x^(n-1) + ... + a[n-1] (1 <= n <= 4):
 * Durand-Kerner iteration on the polynomial scaled to roots of modulus <= 2.
 * Returns 0 if a coefficient is not finite. */
static int largest_root(const double *a, int n, Complex *root)
{
    double scale = 0.0, b[4], best = -1.0;
    Complex z[4];
    int i, j, k;
    root->re = root->im = 0.0;
    for (i = 0; i < n; i++) {
        if (!isfinite(a[i])) {
            return 0;
        }
        scale = fmax(scale, pow(fabs(a[i]), 1.0 / (i + 1)));
    }
    if (!(scale > 0.0)) {
        return isfinite(scale);
    }
    for (i = 0; i < n; i++) {   /* b_i = a_i / scale^(i+1), without overflow */
        b[i] = a[i];
        for (j = 0; j <= i; j++) {
            b[i] /= scale;
        }
    }
    durand_kerner(b, n, z);
    for (k = 0; k < n; k++) {
        double m = hypot(z[k].re, z[k].im);
        if (m > best) {
            best = m;
            root->re = scale * z[k].re;
            root->im = scale * z[k].im;
        }
    }
    return isfinite(root->re) && isfinite(root->im);
}

/* Spring states of the pair (the order of _SPRING_STATES in plant.py): name, number of
 * taut springs, number at their end stop. */
static const struct {
    const char *name;
    int taut, stop;
} SPRING_STATES[] = {
    {"both springs taut", 2, 0},
    {"one cable slack", 1, 0},
    {"one spring at its end stop, the other cable slack", 1, 1},
    {"one spring at its end stop, the other taut", 2, 1},
    {"both cables slack", 0, 0},
};

SeaPlantSubstepLimit sea_plant_substep_limit(const SeaPlantParams *p)
{
    SeaPlantSubstepLimit lim;
    double cw = (p->K_pv + p->b_f) / p->J_A, cz = p->K_iv / p->J_A, top = 0.0;
    int i;
    lim.max_substep = INFINITY;
    lim.re = lim.im = 0.0;
    lim.springs = "";
    lim.stiffness = 0.0;
    for (i = 0; i < (int)(sizeof SPRING_STATES / sizeof SPRING_STATES[0]); i++) {
        double K = 0.5 * p->K_s * (SPRING_STATES[i].taut
                                   + SPRING_STATES[i].stop * p->stop_stiffness_ratio);
        double cs = K / p->J_A, a[4], mag;
        int n;
        Complex root;
        if (p->load_mode == LOAD_FREE) {
            double sl = K / p->J_L, bl = p->b_L / p->J_L;
            a[0] = cw + bl;
            a[1] = cz + bl * cw + cs + sl;
            a[2] = bl * cz + bl * cs + sl * cw;
            a[3] = sl * cz;
            n = 4;
        } else {
            a[0] = cw;
            a[1] = cs + cz;
            n = 2;
        }
        if (!largest_root(a, n, &root)) {
            lim.max_substep = 0.0;
            lim.re = INFINITY;
            lim.im = 0.0;
            lim.springs = SPRING_STATES[i].name;
            lim.stiffness = K;
            return lim;
        }
        mag = hypot(root.re, root.im);
        if (mag > top * (1.0 + 1e-9)) {
            top = mag;
            lim.max_substep = SEA_PLANT_RK4_RADIUS / (SEA_PLANT_RK4_MARGIN * mag);
            lim.re = root.re;
            lim.im = fabs(root.im) <= 1e-12 * mag ? 0.0 : root.im;
            lim.springs = SPRING_STATES[i].name;
            lim.stiffness = K;
        }
    }
    return lim;
}

/* The text of SubstepLimit.describe() in plant.py. */
static void describe_limit(const SeaPlantSubstepLimit *lim, char *out, size_t size)
{
    char mode[80];
    if (lim->im != 0.0) {
        snprintf(mode, sizeof mode, "%.4g +/- %.4gj", lim->re, fabs(lim->im));
    } else {
        snprintf(mode, sizeof mode, "%.4g", lim->re);
    }
    snprintf(out, size, "the RK4 substep limit is %.4g s: the fastest mode, lambda = %s 1/s "
             "with %s (tangent stiffness %.4g N.m/rad), needs |lambda dt| <= %g / %g (RK4 "
             "stability, margin %g)", lim->max_substep, mode, lim->springs, lim->stiffness,
             SEA_PLANT_RK4_RADIUS, SEA_PLANT_RK4_MARGIN, SEA_PLANT_RK4_MARGIN);
}

int sea_plant_check(const SeaPlantParams *p, char *msg, size_t size)
{
    int ok = 1;
    msg[0] = '\0';
    ok &= check_positive(msg, size, "J_A", p->J_A, 1);
    ok &= check_positive(msg, size, "b_f", p->b_f, 0);
    ok &= check_positive(msg, size, "K_s", p->K_s, 1);
    ok &= check_positive(msg, size, "K_pv", p->K_pv, 1);
    ok &= check_positive(msg, size, "K_iv", p->K_iv, 1);
    ok &= check_positive(msg, size, "omega_max", p->omega_max, 1);
    ok &= check_positive(msg, size, "r_winch", p->r_winch, 1);
    if (check_positive(msg, size, "T_d", p->T_d, 0) && p->T_d > SEA_PLANT_T_D_MAX) {
        char reason[64];
        snprintf(reason, sizeof reason, "must be <= %g", SEA_PLANT_T_D_MAX);
        problem(msg, size, "T_d", reason, p->T_d);
        ok = 0;
    } else if (!(isfinite(p->T_d) && p->T_d >= 0.0)) {
        ok = 0;
    }
    ok &= check_positive(msg, size, "spring_free_length", p->spring_free_length, 1);
    ok &= check_positive(msg, size, "spring_max_length", p->spring_max_length, 1);
    ok &= check_positive(msg, size, "spring_pretension", p->spring_pretension, 0);
    ok &= check_positive(msg, size, "stop_stiffness_ratio", p->stop_stiffness_ratio, 1);
    ok &= check_positive(msg, size, "J_L", p->J_L, 1);
    ok &= check_positive(msg, size, "b_L", p->b_L, 0);
    ok &= check_positive(msg, size, "encoder_resolution", p->encoder_resolution, 0);
    if (ok) {
        double travel = p->spring_max_length - p->spring_free_length;
        if (!(travel > 0.0)) {
            problem(msg, size, "spring_max_length", "must exceed spring_free_length",
                    p->spring_max_length);
            ok = 0;
        } else if (p->spring_pretension > travel) {
            problem(msg, size, "spring_pretension", "must not exceed the spring travel "
                    "spring_max_length - spring_free_length", p->spring_pretension);
            ok = 0;
        }
    }
    if (p->load_mode < LOAD_FIXED || p->load_mode > LOAD_FREE) {
        problem(msg, size, "load_mode", "must be 0 (fixed), 1 (prescribed) or 2 (free)",
                (double)p->load_mode);
        ok = 0;
    }
    ok &= check_positive(msg, size, "noise_variance", p->noise_variance, 0);
    ok &= check_positive(msg, size, "seed", p->seed, 0);
    ok &= check_positive(msg, size, "max_substep", p->max_substep, 1);
    if (ok) {
        SeaPlantSubstepLimit lim = sea_plant_substep_limit(p);
        if (!(p->max_substep <= lim.max_substep)) {
            char text[600];
            size_t used = strlen(msg);
            describe_limit(&lim, text, sizeof text);
            snprintf(msg + used, size - used, "%smax_substep: %g s is too large for these "
                     "parameters: %s; lower max_substep or check J_A, K_s, J_L, "
                     "stop_stiffness_ratio", used ? "; " : "", p->max_substep, text);
            ok = 0;
        }
    }
    return ok;
}

/* ------------------------------------------------------------------ springs */

/* Cable tension [N] for a spring extension e [m] (slack below 0, stop past the travel). */
static double tension(const SeaPlant *s, double e)
{
    double t;
    if (e <= 0.0) {
        return 0.0;
    }
    t = s->k * e;
    if (e > s->travel) {
        t += s->k_stop * (e - s->travel);
    }
    return t;
}

/* r (T1 - T2) [N.m] for d = phi_A - phi_L [rad], from the two tensions. */
static double cable_torque(const SeaPlant *s, double d)
{
    double r = s->p.r_winch;
    double delta = r * d;
    return r * (tension(s, s->p.spring_pretension + delta)
                - tension(s, s->p.spring_pretension - delta));
}

/* Spring torque tau_L [N.m] for d = phi_A - phi_L [rad]. */
static double spring_torque(const SeaPlant *s, double d)
{
    if (-s->d_lin < d && d < s->d_lin) {
        return s->p.K_s * d;   /* both cables taut, inside the travel: linear */
    }
    return cable_torque(s, d);
}

/* The first non-finite state or output (the order of _non_finite in plant.py), or NULL. */
static const char *non_finite(const SeaPlant *s, double tau_L, double meas, double omega_L,
                              double *value)
{
    const char *names[7] = {"phi_A", "omega_A", "z", "phi_L", "omega_L", "tau_L", "tau_L_meas"};
    double values[7];
    int i;
    values[0] = s->phi_A;
    values[1] = s->omega_A;
    values[2] = s->z;
    values[3] = s->phi_L;
    values[4] = s->p.load_mode == LOAD_FREE ? s->omega_L : omega_L;
    values[5] = tau_L;
    values[6] = meas;
    for (i = 0; i < 7; i++) {
        if (!isfinite(values[i])) {
            *value = values[i];
            return names[i];
        }
    }
    return NULL;
}

/* The sensor reading (before noise) from the spring extensions e1, e2: quantised by the
 * encoder resolution, linear while both springs are within their travel. */
static double measured_torque(const SeaPlant *s, double e1, double e2)
{
    double r = s->p.r_winch, res = s->p.encoder_resolution;
    if (res > 0.0) {
        e1 = e1 > 0.0 ? nearbyint(e1 / res) * res : 0.0;
        e2 = e2 > 0.0 ? nearbyint(e2 / res) * res : 0.0;
    }
    if (0.0 < e1 && e1 <= s->travel && 0.0 < e2 && e2 <= s->travel) {
        return r * s->k * (e1 - e2);
    }
    return r * (tension(s, e1) - tension(s, e2));
}

/* Check the state, then set spring torque, flags and the sensor reading. Returns
 * NULL, or the name of a non-finite state or output (its value in *bad), in which
 * case nothing is set and no noise is drawn. */
static const char *update_outputs(SeaPlant *s, double omega_L, double *bad)
{
    double r = s->p.r_winch, e0 = s->p.spring_pretension;
    double d = s->phi_A - s->phi_L;
    double e1 = e0 + r * d, e2 = e0 - r * d, meas, tau_L, check;
    int slack, at_stop;
    const char *name;
    if (-s->d_lin < d && d < s->d_lin) {
        tau_L = s->p.K_s * d;   /* finite, and so are phi_A and phi_L */
        slack = 0;
        at_stop = 0;
    } else {
        tau_L = r * (tension(s, e1) - tension(s, e2));
        if (!isfinite(tau_L)) {  /* NaN or inf (from phi_A or phi_L): before the quantiser */
            return non_finite(s, tau_L, 0.0, omega_L, bad);
        }
        slack = e1 < 0.0 ? 1 : (e2 < 0.0 ? 2 : 0);
        at_stop = e1 > s->travel ? 1 : (e2 > s->travel ? 2 : 0);
    }
    meas = measured_torque(s, e1, e2);
    check = s->omega_A + s->z + s->omega_L + meas + omega_L;  /* tau_L etc.: checked above */
    if (!isfinite(check) && (name = non_finite(s, tau_L, meas, omega_L, bad)) != NULL) {
        return name;
    }
    if (s->noise_sd > 0.0) {
        meas += s->noise_sd * noise_normal(&s->rng);
    }
    s->tau_L = tau_L;
    s->slack = slack;
    s->at_stop = at_stop;
    s->tau_L_meas = meas;
    s->omega_L_out = omega_L;
    return NULL;
}

/* ------------------------------------------------------------------ reset */

/* What derives from the parameters alone. */
static void derive(SeaPlant *s, const SeaPlantParams *p)
{
    double r = p->r_winch, e0 = p->spring_pretension;
    s->p = *p;
    s->k = p->K_s / (2.0 * r * r);
    s->travel = p->spring_max_length - p->spring_free_length;
    s->k_stop = p->stop_stiffness_ratio * s->k;
    s->d_lin = fmin(e0, s->travel - e0) / r;
    s->noise_sd = sqrt(p->noise_variance);
    s->map_h = 0.0;   /* substeps and chunk maps: made by the next step */
}

int sea_plant_reset(SeaPlant *s, const SeaPlantParams *p, double phi_A0, double phi_L0,
                    char *msg, size_t size)
{
    double bad;
    const char *name;
    memset(s, 0, sizeof *s);
    derive(s, p);
    s->phi_A = phi_A0;
    s->phi_L = phi_L0;
    /* servo integrator balancing the initial spring torque: at rest with omega_d = 0 */
    s->z = cable_torque(s, phi_A0 - phi_L0) / p->K_iv;
    if (!isfinite(s->z)) {
        snprintf(msg, size, "phi_A0: phi_A0 - phi_L0 = %g rad gives a non-finite spring "
                 "torque", phi_A0 - phi_L0);
        return 0;
    }
    s->prev_phi_L_in = phi_L0;
    noise_seed(&s->rng, (uint64_t)p->seed);
    name = update_outputs(s, 0.0, &bad);
    if (name != NULL) {
        snprintf(msg, size, "phi_A0: the initial state gives a non-finite %s", name);
        return 0;
    }
    return 1;
}

/* A restored plant's states and outputs are finite; 0 (msg written) if not. */
static int check_restored_values(const SeaPlant *s, char *msg, size_t size)
{
    const double x[] = {s->phi_A, s->omega_A, s->z, s->phi_L, s->omega_L, s->prev_phi_L_in,
                        s->tau_L, s->tau_L_meas, s->omega_L_out, s->omega_cmd};
    int i;
    for (i = 0; i < (int)(sizeof x / sizeof x[0]); i++) {
        if (!isfinite(x[i])) {
            snprintf(msg, size, "a plant state or output is not finite (%g)", x[i]);
            return 0;
        }
    }
    return 1;
}

/* A restored plant's delay line fits the buffer, matches T_d and holds finite commands;
 * 0 (msg written) if not. */
static int check_restored_delay_line(const SeaPlant *s, const SeaPlantParams *p, char *msg,
                                     size_t size)
{
    int i;
    if (s->n_pending < 0 || s->n_pending > SEA_PLANT_MAX_PENDING || s->pending_head < 0
        || s->pending_head >= SEA_PLANT_MAX_PENDING || !isfinite(s->ud)) {
        snprintf(msg, size, "the plant's delay line is not valid");
        return 0;
    }
    if (p->T_d == 0.0 && s->n_pending > 0) {
        snprintf(msg, size, "has pending delayed commands; this plant has T_d = 0");
        return 0;
    }
    for (i = 0; i < s->n_pending; i++) {
        int k = (s->pending_head + i) % SEA_PLANT_MAX_PENDING;
        if (!isfinite(s->pending_t[k]) || !isfinite(s->pending_u[k])) {
            snprintf(msg, size, "a delayed command of the plant is not finite");
            return 0;
        }
    }
    return 1;
}

int sea_plant_restore(SeaPlant *s, const SeaPlantParams *p, char *msg, size_t size)
{
    derive(s, p);
    if (!check_restored_values(s, msg, size) || !check_restored_delay_line(s, p, msg, size)) {
        return 0;
    }
    if ((s->has_prev != 0 && s->has_prev != 1) || s->slack < 0 || s->slack > 2
        || s->at_stop < 0 || s->at_stop > 2) {
        snprintf(msg, size, "the plant's flags (has_prev %d, slack %d, at_stop %d) are not "
                 "valid", s->has_prev, s->slack, s->at_stop);
        return 0;
    }
    return 1;
}

/* ------------------------------------------------------------------ integration */

/* RK4 on (phi_A, omega_A, z) with phi_L constant over the step. */
static void integrate_clamped(SeaPlant *s, int n, double dt, double u)
{
    const SeaPlantParams *p = &s->p;
    double inv_j = 1.0 / p->J_A;
    double cu = p->K_pv * u * inv_j;           /* servo feed-forward of the command */
    double cw = (p->K_pv + p->b_f) * inv_j;
    double cz = p->K_iv * inv_j;
    double pl = s->phi_L, pa = s->phi_A, w = s->omega_A, z = s->z;
    double hdt = 0.5 * dt, dt6 = dt / 6.0, dtu = dt * u;
    double a1, a2, a3, a4, w2, w3, w4, pa2, pa3, pa4, z2, z3, z4, sw;
    int i;
    for (i = 0; i < n; i++) {
        a1 = cu - cw * w + cz * z - spring_torque(s, pa - pl) * inv_j;
        w2 = w + hdt * a1;
        pa2 = pa + hdt * w;
        z2 = z + hdt * (u - w);
        a2 = cu - cw * w2 + cz * z2 - spring_torque(s, pa2 - pl) * inv_j;
        w3 = w + hdt * a2;
        pa3 = pa + hdt * w2;
        z3 = z + hdt * (u - w2);
        a3 = cu - cw * w3 + cz * z3 - spring_torque(s, pa3 - pl) * inv_j;
        w4 = w + dt * a3;
        pa4 = pa + dt * w3;
        z4 = z + dt * (u - w3);
        a4 = cu - cw * w4 + cz * z4 - spring_torque(s, pa4 - pl) * inv_j;
        sw = w + 2.0 * (w2 + w3) + w4;
        pa += dt6 * sw;
        z += dtu - dt6 * sw;
        w += dt6 * (a1 + 2.0 * (a2 + a3) + a4);
    }
    s->phi_A = pa;
    s->omega_A = w;
    s->z = z;
}

/* RK4 on (phi_A, omega_A, z, phi_L, omega_L) with a free handle. */
static void integrate_free(SeaPlant *s, int n, double dt, double u, double tau_h)
{
    const SeaPlantParams *p = &s->p;
    double inv_j = 1.0 / p->J_A;
    double cu = p->K_pv * u * inv_j;
    double cw = (p->K_pv + p->b_f) * inv_j;
    double cz = p->K_iv * inv_j;
    double inv_jl = 1.0 / p->J_L;
    double cth = tau_h * inv_jl;
    double cbl = p->b_L * inv_jl;
    double pa = s->phi_A, w = s->omega_A, z = s->z, pl = s->phi_L, wl = s->omega_L;
    double hdt = 0.5 * dt, dt6 = dt / 6.0, dtu = dt * u;
    double tl, a1, a2, a3, a4, b1, b2, b3, b4, w2, w3, w4, wl2, wl3, wl4;
    double pa2, pa3, pa4, pl2, pl3, pl4, z2, z3, z4, sw;
    int i;
    for (i = 0; i < n; i++) {
        tl = spring_torque(s, pa - pl);
        a1 = cu - cw * w + cz * z - tl * inv_j;
        b1 = tl * inv_jl + cth - cbl * wl;
        w2 = w + hdt * a1;
        wl2 = wl + hdt * b1;
        pa2 = pa + hdt * w;
        pl2 = pl + hdt * wl;
        z2 = z + hdt * (u - w);
        tl = spring_torque(s, pa2 - pl2);
        a2 = cu - cw * w2 + cz * z2 - tl * inv_j;
        b2 = tl * inv_jl + cth - cbl * wl2;
        w3 = w + hdt * a2;
        wl3 = wl + hdt * b2;
        pa3 = pa + hdt * w2;
        pl3 = pl + hdt * wl2;
        z3 = z + hdt * (u - w2);
        tl = spring_torque(s, pa3 - pl3);
        a3 = cu - cw * w3 + cz * z3 - tl * inv_j;
        b3 = tl * inv_jl + cth - cbl * wl3;
        w4 = w + dt * a3;
        wl4 = wl + dt * b3;
        pa4 = pa + dt * w3;
        pl4 = pl + dt * wl3;
        z4 = z + dt * (u - w3);
        tl = spring_torque(s, pa4 - pl4);
        a4 = cu - cw * w4 + cz * z4 - tl * inv_j;
        b4 = tl * inv_jl + cth - cbl * wl4;
        sw = w + 2.0 * (w2 + w3) + w4;
        pa += dt6 * sw;
        z += dtu - dt6 * sw;
        w += dt6 * (a1 + 2.0 * (a2 + a3) + a4);
        pl += dt6 * (wl + 2.0 * (wl2 + wl3) + wl4);
        wl += dt6 * (b1 + 2.0 * (b2 + b3) + b4);
    }
    s->phi_A = pa;
    s->omega_A = w;
    s->z = z;
    s->phi_L = pl;
    s->omega_L = wl;
}

/* ------------------------------------------------------------------ linear fast path */

#define CHUNK 1e-3  /* longest chunk of substeps composed into one map [s] */

static void mat_mul(int m, double out[5][5], double a[5][5], double b[5][5])
{
    double r[5][5];
    int i, j, k;
    for (i = 0; i < m; i++) {
        for (j = 0; j < m; j++) {
            double acc = 0.0;
            for (k = 0; k < m; k++) {
                acc += a[i][k] * b[k][j];
            }
            r[i][j] = acc;
        }
    }
    memcpy(out, r, sizeof r);
}

/* The map of `size` substeps given one substep's Md (m x m) and Nd (m x k). */
static void compose(ChunkMap *c, int size, double dt, int m, int k, double Md[5][5],
                    double Nd[5][3])
{
    double M[5][5], N[5][3], next[5][3];
    int step, i, j, l;
    memset(M, 0, sizeof M);
    memset(N, 0, sizeof N);
    for (i = 0; i < m; i++) {
        M[i][i] = 1.0;
    }
    for (step = 0; step < size; step++) {
        for (i = 0; i < m; i++) {        /* N <- Md N + Nd */
            for (j = 0; j < k; j++) {
                double acc = 0.0;
                for (l = 0; l < m; l++) {
                    acc += Md[i][l] * N[l][j];
                }
                next[i][j] = acc + Nd[i][j];
            }
        }
        memcpy(N, next, sizeof N);
        mat_mul(m, M, Md, M);            /* M <- Md M */
    }
    c->size = size;
    c->c2 = 0.5 * (size * dt) * (size * dt);
    memcpy(c->M, M, sizeof M);
    memcpy(c->N, N, sizeof N);
}

/* The linear dynamics x' = A x + B (u, z-input, load force) of the clamped state
 * (phi_A, omega_A, z) and, with a free load, (phi_L, omega_L). */
static void linear_dynamics(const SeaPlantParams *p, int free_load, double A[5][5],
                            double B[5][3])
{
    double cs = p->K_s / p->J_A, cw = (p->K_pv + p->b_f) / p->J_A, cz = p->K_iv / p->J_A;
    memset(A, 0, sizeof(double[5][5]));
    memset(B, 0, sizeof(double[5][3]));
    A[0][1] = 1.0;
    A[1][0] = -cs;
    A[1][1] = -cw;
    A[1][2] = cz;
    A[2][1] = -1.0;
    B[1][0] = 1.0;
    B[2][1] = 1.0;
    if (free_load) {
        double sl = p->K_s / p->J_L, bl = p->b_L / p->J_L;
        A[1][3] = cs;
        A[3][4] = 1.0;
        A[4][0] = sl;
        A[4][3] = -sl;
        A[4][4] = -bl;
        B[4][2] = 1.0;
    }
}

/* One RK4 substep of dt on the linear dynamics as an affine map x <- Md x + Nd u
 * (m states, k inputs). */
static void rk4_substep_map(double A[5][5], double B[5][3], double dt, int m, int k,
                            double Md[5][5], double Nd[5][3])
{
    double X[5][5], X2[5][5], X3[5][5], X4[5][5], S[5][5];
    int i, j, l;
    for (i = 0; i < 5; i++) {
        for (j = 0; j < 5; j++) {
            X[i][j] = dt * A[i][j];
        }
    }
    mat_mul(m, X2, X, X);
    mat_mul(m, X3, X2, X);
    mat_mul(m, X4, X3, X);
    for (i = 0; i < m; i++) {
        for (j = 0; j < m; j++) {
            double eye = i == j ? 1.0 : 0.0;
            Md[i][j] = eye + X[i][j] + X2[i][j] / 2.0 + X3[i][j] / 6.0 + X4[i][j] / 24.0;
            S[i][j] = dt * (eye + X[i][j] / 2.0 + X2[i][j] / 6.0 + X3[i][j] / 24.0);
        }
    }
    for (i = 0; i < m; i++) {
        for (j = 0; j < k; j++) {
            double acc = 0.0;
            for (l = 0; l < m; l++) {
                acc += S[i][l] * B[l][j];
            }
            Nd[i][j] = acc;
        }
    }
}

/* The n substeps of dt in chunks of at most CHUNK seconds: n_full full chunk maps, then
 * the rest. */
static void set_chunks(SeaPlant *s, int n, double dt, int m, int k, double Md[5][5],
                       double Nd[5][3])
{
    int k_max = (int)(CHUNK / dt + 1e-9);
    if (k_max > n) {
        k_max = n;
    }
    if (k_max < 1) {
        k_max = 1;
    }
    s->n_sub = n;
    s->dt = dt;
    s->n_full = n / k_max;
    compose(&s->full, k_max, dt, m, k, Md, Nd);
    if (n % k_max) {
        compose(&s->rest, n % k_max, dt, m, k, Md, Nd);
    } else {
        s->rest.size = 0;
    }
}

/* Substeps and chunk maps for the communication step size h; 0 (msg written) if the
 * step needs more than SEA_PLANT_MAX_SUBSTEPS substeps (substep_count of plant.py). */
static int set_step_size(SeaPlant *s, double h, char *msg, size_t size)
{
    const SeaPlantParams *p = &s->p;
    double A[5][5], B[5][3], Md[5][5], Nd[5][3];
    int free_load = p->load_mode == LOAD_FREE, m = free_load ? 5 : 3, k = free_load ? 3 : 2;
    double q = h / p->max_substep, dt;
    int n;
    if (!(q - 1e-9 <= SEA_PLANT_MAX_SUBSTEPS)) {
        snprintf(msg, size, "h: a step of %g s needs %.4g RK4 substeps of at most max_substep "
                 "= %g s; at most %d are allowed per step (h <= %g s)", h, q, p->max_substep,
                 SEA_PLANT_MAX_SUBSTEPS, SEA_PLANT_MAX_SUBSTEPS * p->max_substep);
        return 0;
    }
    n = (int)ceil(q - 1e-9);
    if (n < 1) {
        n = 1;
    }
    dt = h / n;
    linear_dynamics(p, free_load, A, B);
    rk4_substep_map(A, B, dt, m, k, Md, Nd);
    set_chunks(s, n, dt, m, k, Md, Nd);
    s->map_h = h;
    return 1;
}

/* Chunk i of the step (n_full full chunks, then the rest), or NULL past the end. */
static const ChunkMap *chunk(const SeaPlant *s, int i)
{
    if (i < s->n_full) {
        return &s->full;
    }
    return (i == s->n_full && s->rest.size > 0) ? &s->rest : NULL;
}

/* Advance (phi_A, omega_A, z) over the step, phi_L constant. */
static void advance_clamped(SeaPlant *s, double u)
{
    const SeaPlantParams *p = &s->p;
    double cs = p->K_s / p->J_A, cw = (p->K_pv + p->b_f) / p->J_A, cz = p->K_iv / p->J_A;
    double cp = p->K_pv / p->J_A, d_lin = s->d_lin, pl = s->phi_L, v0 = cp * u + cs * pl;
    double pa = s->phi_A, w = s->omega_A, z = s->z;
    const ChunkMap *c;
    int i;
    if (!(-d_lin < pa - pl && pa - pl < d_lin)) {
        integrate_clamped(s, s->n_sub, s->dt, u);
        return;
    }
    for (i = 0; (c = chunk(s, i)) != NULL; i++) {
        double d0 = pa - pl;
        if (-d_lin < d0 && d0 < d_lin) {
            const double *M0 = c->M[0], *M1 = c->M[1], *M2 = c->M[2];
            const double *N0 = c->N[0], *N1 = c->N[1], *N2 = c->N[2];
            double pa1 = M0[0] * pa + M0[1] * w + M0[2] * z + N0[0] * v0 + N0[1] * u;
            double w1 = M1[0] * pa + M1[1] * w + M1[2] * z + N1[0] * v0 + N1[1] * u;
            double z1 = M2[0] * pa + M2[1] * w + M2[2] * z + N2[0] * v0 + N2[1] * u;
            double d1 = pa1 - pl;
            double a0 = v0 - cs * pa - cw * w + cz * z;
            double a1 = v0 - cs * pa1 - cw * w1 + cz * z1;
            double margin = c->c2 * (fabs(a0) + fabs(a1));
            if (fabs(d0) + margin < d_lin && fabs(d1) + margin < d_lin) {
                pa = pa1;
                w = w1;
                z = z1;
                continue;
            }
        }
        s->phi_A = pa;
        s->omega_A = w;
        s->z = z;
        integrate_clamped(s, c->size, s->dt, u);
        pa = s->phi_A;
        w = s->omega_A;
        z = s->z;
    }
    s->phi_A = pa;
    s->omega_A = w;
    s->z = z;
}

/* Advance (phi_A, omega_A, z, phi_L, omega_L) over the step. */
static void advance_free(SeaPlant *s, double u, double tau_h)
{
    const SeaPlantParams *p = &s->p;
    double cs = p->K_s / p->J_A, cw = (p->K_pv + p->b_f) / p->J_A, cz = p->K_iv / p->J_A;
    double cp = p->K_pv / p->J_A, sl = p->K_s / p->J_L, bl = p->b_L / p->J_L;
    double d_lin = s->d_lin, v[3];
    double x[5] = {s->phi_A, s->omega_A, s->z, s->phi_L, s->omega_L}, x1[5];
    const ChunkMap *c;
    int i, r;
    v[0] = cp * u;
    v[1] = u;
    v[2] = tau_h * (1.0 / p->J_L);
    if (!(-d_lin < x[0] - x[3] && x[0] - x[3] < d_lin)) {
        integrate_free(s, s->n_sub, s->dt, u, tau_h);
        return;
    }
    for (i = 0; (c = chunk(s, i)) != NULL; i++) {
        double d0 = x[0] - x[3];
        if (-d_lin < d0 && d0 < d_lin) {
            double d1, dd0, dd1, margin;
            for (r = 0; r < 5; r++) {
                const double *M = c->M[r], *N = c->N[r];
                x1[r] = M[0] * x[0] + M[1] * x[1] + M[2] * x[2] + M[3] * x[3] + M[4] * x[4]
                        + N[0] * v[0] + N[1] * v[1] + N[2] * v[2];
            }
            d1 = x1[0] - x1[3];
            /* d'' = domega_A/dt - domega_L/dt */
            dd0 = v[0] - cs * d0 - cw * x[1] + cz * x[2] - (sl * d0 - bl * x[4] + v[2]);
            dd1 = v[0] - cs * d1 - cw * x1[1] + cz * x1[2] - (sl * d1 - bl * x1[4] + v[2]);
            margin = c->c2 * (fabs(dd0) + fabs(dd1));
            if (fabs(d0) + margin < d_lin && fabs(d1) + margin < d_lin) {
                memcpy(x, x1, sizeof x);
                continue;
            }
        }
        s->phi_A = x[0];
        s->omega_A = x[1];
        s->z = x[2];
        s->phi_L = x[3];
        s->omega_L = x[4];
        integrate_free(s, c->size, s->dt, u, tau_h);
        x[0] = s->phi_A;
        x[1] = s->omega_A;
        x[2] = s->z;
        x[3] = s->phi_L;
        x[4] = s->omega_L;
    }
    s->phi_A = x[0];
    s->omega_A = x[1];
    s->z = x[2];
    s->phi_L = x[3];
    s->omega_L = x[4];
}

/* ------------------------------------------------------------------ step */

/* One segment of a delayed step: length rounded to 12 digits (as plant.py keys its maps),
 * the delayed command held. */
static int advance_segment(SeaPlant *s, double length, double tau_h, char *msg, size_t size)
{
    char text[40];
    snprintf(text, sizeof text, "%.12g", length);
    length = strtod(text, NULL);
    if (length != s->map_h && !set_step_size(s, length, msg, size)) {
        return 0;
    }
    if (s->p.load_mode == LOAD_FREE) {
        advance_free(s, s->ud, tau_h);
    } else {
        advance_clamped(s, s->ud);
    }
    return 1;
}

/* Advance over [t, t + h] with the command u acting from t + T_d (plant.py
 * _advance_delayed): the step is cut at every instant in it at which a delayed
 * command starts to act. */
static int advance_delayed(SeaPlant *s, double t, double h, double u, double tau_h, char *msg,
                           size_t size)
{
    const int cap = SEA_PLANT_MAX_PENDING;
    double end = t + h, snap = 1e-9 * h, now = t;
    /* the rule validate checks (scenario.checks.delay_line_problem: T_d / h <= cap - 2),
     * before any step; the ring's fill check stays as a guard */
    if (s->p.T_d / h > cap - 2 || s->n_pending == cap) {
        snprintf(msg, size, "h: the delay T_d = %g s holds more than %d commands of steps of "
                 "%g s (the native plant's delay line); take longer steps", s->p.T_d, cap - 2, h);
        return 0;
    }
    s->pending_t[(s->pending_head + s->n_pending) % cap] = t + s->p.T_d;
    s->pending_u[(s->pending_head + s->n_pending) % cap] = u;
    s->n_pending++;
    for (;;) {
        double stop;
        if (s->n_pending > 0 && s->pending_t[s->pending_head] <= now + snap) {
            s->ud = s->pending_u[s->pending_head];
            s->pending_head = (s->pending_head + 1) % cap;
            s->n_pending--;
            continue;
        }
        stop = s->n_pending > 0 && s->pending_t[s->pending_head] < end - snap
                   ? s->pending_t[s->pending_head] : end;
        if (!advance_segment(s, stop - now, tau_h, msg, size)) {
            return 0;
        }
        if (stop == end) {
            return 1;
        }
        now = stop;
    }
}

int sea_plant_step(SeaPlant *s, double t, double h, double omega_d, double phi_L_in,
                   double tau_h, char *msg, size_t size)
{
    double wmax = s->p.omega_max;
    double u = omega_d > wmax ? wmax : (omega_d < -wmax ? -wmax : omega_d);
    double saved[5], omega_L = 0.0, bad, saved_ud = s->ud;
    int saved_head = s->pending_head, saved_n = s->n_pending;
    const char *name;
    if (h != s->map_h && !set_step_size(s, h, msg, size)) {
        return 0;
    }
    saved[0] = s->phi_A;
    saved[1] = s->omega_A;
    saved[2] = s->z;
    saved[3] = s->phi_L;
    saved[4] = s->omega_L;
    if (s->p.load_mode == LOAD_PRESCRIBED) {
        omega_L = s->has_prev ? (phi_L_in - s->prev_phi_L_in) / h : 0.0;
        s->phi_L = phi_L_in;
    }
    if (s->p.T_d > 0.0) {
        if (!advance_delayed(s, t, h, u, tau_h, msg, size)) {
            s->phi_A = saved[0];
            s->omega_A = saved[1];
            s->z = saved[2];
            s->phi_L = saved[3];
            s->omega_L = saved[4];
            s->ud = saved_ud;
            s->pending_head = saved_head;
            s->n_pending = saved_n;
            return 0;
        }
    } else if (s->p.load_mode == LOAD_FREE) {
        advance_free(s, u, tau_h);
    } else {
        advance_clamped(s, u);
    }
    if (s->p.load_mode == LOAD_FREE) {
        omega_L = s->omega_L;
    }
    name = update_outputs(s, omega_L, &bad);
    if (name != NULL) {
        char v[40], a[40], b[40], w[40], x[40], y[40];
        s->phi_A = saved[0];
        s->omega_A = saved[1];
        s->z = saved[2];
        s->phi_L = saved[3];
        s->omega_L = saved[4];
        s->ud = saved_ud;  /* the entries popped are still in the ring */
        s->pending_head = saved_head;
        s->n_pending = saved_n;
        sea_format_double(v, sizeof v, bad);
        sea_format_double(a, sizeof a, t);
        sea_format_double(b, sizeof b, t + h);
        sea_format_double(w, sizeof w, omega_d);
        sea_format_double(x, sizeof x, phi_L_in);
        sea_format_double(y, sizeof y, tau_h);
        snprintf(msg, size, "%s: would be %s after the step from t = %s s to %s s (inputs "
                 "omega_d = %s, phi_L_in = %s, tau_h = %s); the step is refused and the plant "
                 "keeps its state", name, v, a, b, w, x, y);
        return 0;
    }
    if (s->p.load_mode == LOAD_PRESCRIBED) {
        s->prev_phi_L_in = phi_L_in;
        s->has_prev = 1;
    }
    s->omega_cmd = u;
    return 1;
}
