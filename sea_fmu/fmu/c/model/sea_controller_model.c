/*
 * sea_controller_model.c - the sampled torque / impedance controller
 * (sea_fmu/core/controller.py in C).
 *
 * Each sample, with the inputs read at the sample instant:
 *
 *     omega_L = D(z) phi_L_meas                    filtered derivative s/(T_f s + 1)
 *     tau_d   = tau_ref                                          (mode 0, torque)
 *     tau_d   = I_d (phi_L_ref - phi_L_meas) - B_d omega_L       (mode 1, impedance)
 *     c       = C_L(z) phi_L_meas                  (stepped even when switched off)
 *     r       = tau_d - c   if the compensator is on, else tau_d
 *     omega_d = sat(C1 r - C2 tau_meas)
 *
 * The torque loop C1 = n1/p, C2 = q/p runs in the observer form of
 * Astrom & Wittenmark, f u = n1 r - q y + (f - p) sat(u), whose state does not
 * wind up while the command saturates. With Tustin, sat(u) has a direct
 * feedthrough D_u: the scalar loop u = v + D_u sat(u) is solved exactly.
 *
 * Inputs out of range (as in controller.py): a sample is refused, the state kept,
 * when the command it asks for before saturation is not finite or exceeds
 * SC_COMMAND_LIMIT_RATIO omega_max, at this sample or (when the inputs' magnitudes
 * sum to more than SC_FAST_INPUTS) at the next sample with the inputs held.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sea_controller_model.h"

static void append(char *msg, size_t size, const char *text)
{
    size_t used = strlen(msg);
    if (used + 4 < size) {
        snprintf(msg + used, size - used, "%s%s", used ? "; " : "", text);
    }
}

/* check_value of sea_fmu/core/params.py: finite, and > minimum (strict) or >= it. */
static int check_value(char *msg, size_t size, const char *name, double v, int strict)
{
    char text[256];
    if (!isfinite(v)) {
        snprintf(text, sizeof text, "%s: must be finite, got %s", name,
                 isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf"));
    } else if (strict && !(v > 0.0)) {
        snprintf(text, sizeof text, "%s: must be > 0, got %g", name, v);
    } else if (!strict && !(v >= 0.0)) {
        snprintf(text, sizeof text, "%s: must be >= 0, got %g", name, v);
    } else {
        return 1;
    }
    append(msg, size, text);
    return 0;
}

/* check_value's maximum (only for a finite value that passed the lower bound). */
static int check_at_most(char *msg, size_t size, const char *name, double v, double maximum)
{
    char text[256];
    if (!isfinite(v) || v < 0.0 || v <= maximum) {
        return 1;
    }
    snprintf(text, sizeof text, "%s: must be <= %g, got %g", name, maximum, v);
    append(msg, size, text);
    return 0;
}

/* controller.check_sample_time: Ts finite, > 0 and in core.controller.TS_RANGE (the
 * same bounds; a test reads them here and compares). */
#define SC_TS_MIN 1e-6
#define SC_TS_MAX 1.0

static int check_sample_time(char *msg, size_t size, double Ts)
{
    char text[256];
    if (!isfinite(Ts) || !(Ts > 0.0)) {
        return check_value(msg, size, "Ts", Ts, 1);
    }
    if (Ts >= SC_TS_MIN && Ts <= SC_TS_MAX) {
        return 1;
    }
    snprintf(text, sizeof text, Ts < SC_TS_MIN ? "Ts: must be >= %g, got %g"
             : "Ts: must be <= %g, got %g", Ts < SC_TS_MIN ? SC_TS_MIN : SC_TS_MAX, Ts);
    append(msg, size, text);
    return 0;
}

/* synthesis.check_pade_order */
static int check_order(char *msg, size_t size, int order)
{
    char text[256];
    if (order >= 1 && order <= SS_PADE_ORDER_MAX) {
        return 1;
    }
    snprintf(text, sizeof text, "pade_order: must be %s %d, got %d", order < 1 ? ">=" : "<=",
             order < 1 ? 1 : SS_PADE_ORDER_MAX, order);
    append(msg, size, text);
    return 0;
}

static int check_code(char *msg, size_t size, const char *name, int v, const char *codes)
{
    char text[256];
    if (v == 0 || v == 1) {
        return 1;
    }
    snprintf(text, sizeof text, "%s: must be one of %s; got %d", name, codes, v);
    append(msg, size, text);
    return 0;
}

int sea_controller_check(const ControllerSettings *c, char *msg, size_t size)
{
    const SynthesisParams *d = &c->design;
    int ok = 1;
    msg[0] = '\0';
    /* the order of ControllerConfig.from_values: method, the plant, the weights, the
     * gains, then the controller's own fields */
    ok &= check_code(msg, size, "method", d->method, "0 tustin, 1 zoh");
    ok &= check_value(msg, size, "J_A", d->J_A, 1);
    ok &= check_value(msg, size, "b_f", d->b_f, 0);
    ok &= check_value(msg, size, "K_s", d->K_s, 1);
    ok &= check_value(msg, size, "K_pv", d->K_pv, 1);
    ok &= check_value(msg, size, "K_iv", d->K_iv, 1);
    ok &= check_value(msg, size, "omega_max", d->omega_max, 1);
    ok &= check_value(msg, size, "T_d", d->T_d, 0);
    ok &= check_at_most(msg, size, "T_d", d->T_d, SS_T_D_MAX);
    ok &= check_value(msg, size, "rho", d->rho, 1);
    ok &= check_value(msg, size, "lam", d->lam, 1);
    ok &= check_value(msg, size, "k", d->k, 1);
    ok &= check_value(msg, size, "Kp", d->Kp, 1);
    ok &= check_value(msg, size, "Ki", d->Ki, 0);
    ok &= check_code(msg, size, "mode", c->mode, "0 torque, 1 impedance");
    ok &= check_code(msg, size, "structure", d->structure, "0 two_dof, 1 pi");
    ok &= check_code(msg, size, "compensator_kind", d->compensator_kind, "0 paper, 1 inverse");
    ok &= check_sample_time(msg, size, d->Ts);
    ok &= check_value(msg, size, "I_d", d->I_d, 0);
    ok &= check_value(msg, size, "B_d", c->B_d, 0);
    ok &= check_value(msg, size, "T_f", d->T_f, 1);
    ok &= check_order(msg, size, d->pade_order);
    ok &= check_value(msg, size, "compensator_cutoff_hz", d->compensator_cutoff_hz, 1);
    return ok;
}

/* Single-input block from input column 0 of a design block. */
static void siso_from(SisoBlock *b, const DiscreteSS *ss)
{
    int i, m;
    memset(b, 0, sizeof *b);
    b->n = ss->n;
    for (i = 0; i < ss->n; i++) {
        for (m = 0; m < ss->n; m++) {
            b->A[i][m] = ss->A[i][m];
        }
        b->B[i] = ss->B[i][0];
        b->C[i] = ss->C[i];
    }
    b->D = ss->D[0];
}

int sea_controller_reset(SeaController *ctl, const ControllerSettings *c, char *msg,
                         size_t size)
{
    Synthesis d;
    if (!sea_synthesise(&c->design, &d, msg, size)) {
        return 0;
    }
    memset(ctl, 0, sizeof *ctl);
    ctl->c = *c;
    ctl->torque = d.torque;
    siso_from(&ctl->velocity, &d.velocity);
    siso_from(&ctl->compensator, &d.compensator);
    return 1;
}

/* y = C x + D u, then x <- A x + B u. */
static double siso_step(SisoBlock *b, double u)
{
    double y = 0.0, next[SC_MAX_ORDER];
    int i, m;
    for (i = 0; i < b->n; i++) {
        y += b->C[i] * b->x[i];
    }
    y += b->D * u;
    for (i = 0; i < b->n; i++) {
        double acc = 0.0;
        for (m = 0; m < b->n; m++) {
            acc += b->A[i][m] * b->x[m];
        }
        next[i] = acc + b->B[i] * u;
    }
    memcpy(b->x, next, sizeof(double) * (size_t)b->n);
    return y;
}

/* The torque loop: returns sat(u), the command before saturation in *unsat, and
 * advances its state. */
static double torque_step(SeaController *ctl, double r, double y, double *unsat)
{
    const DiscreteSS *t = &ctl->torque;
    double *x = ctl->x_torque;
    double lim = ctl->c.design.omega_max, du = t->D[2], v = 0.0, u, us, in[3], next[SC_MAX_ORDER];
    int i, m;
    for (i = 0; i < t->n; i++) {
        v += t->C[i] * x[i];
    }
    v += t->D[0] * r + t->D[1] * y;
    u = v / (1.0 - du);
    if (u > lim) {
        us = lim;
        u = v + du * lim;
    } else if (u < -lim) {
        us = -lim;
        u = v - du * lim;
    } else {
        us = u;
    }
    *unsat = u;
    in[0] = r;
    in[1] = y;
    in[2] = us;
    for (i = 0; i < t->n; i++) {
        double acc = 0.0;
        for (m = 0; m < t->n; m++) {
            acc += t->A[i][m] * x[m];
        }
        next[i] = acc + (t->B[i][0] * in[0] + t->B[i][1] * in[1] + t->B[i][2] * in[2]);
    }
    memcpy(x, next, sizeof(double) * (size_t)t->n);
    return us;
}

/* One sample; returns the command before saturation. */
static double sample(SeaController *ctl, double tau_ref, double phi_L_ref, double tau_meas,
                     double phi_L_meas)
{
    const ControllerSettings *c = &ctl->c;
    double omega_L = siso_step(&ctl->velocity, phi_L_meas);
    double comp, r, u;
    if (c->mode == MODE_IMPEDANCE) {
        ctl->tau_d = c->design.I_d * (phi_L_ref - phi_L_meas) - c->B_d * omega_L;
    } else {
        ctl->tau_d = tau_ref;
    }
    comp = siso_step(&ctl->compensator, phi_L_meas);
    r = c->compensator ? ctl->tau_d - comp : ctl->tau_d;
    ctl->omega_d = torque_step(ctl, r, tau_meas, &u);
    return u;
}

/* The state of the running controller (what a refused sample restores). */
typedef struct {
    double x_torque[SC_MAX_ORDER], x_comp[SC_MAX_ORDER], x_vel[SC_MAX_ORDER];
    double omega_d, tau_d;
} ControllerSnapshot;

static void snapshot(const SeaController *ctl, ControllerSnapshot *snap)
{
    memcpy(snap->x_torque, ctl->x_torque, sizeof snap->x_torque);
    memcpy(snap->x_comp, ctl->compensator.x, sizeof snap->x_comp);
    memcpy(snap->x_vel, ctl->velocity.x, sizeof snap->x_vel);
    snap->omega_d = ctl->omega_d;
    snap->tau_d = ctl->tau_d;
}

static void restore(SeaController *ctl, const ControllerSnapshot *snap)
{
    memcpy(ctl->x_torque, snap->x_torque, sizeof snap->x_torque);
    memcpy(ctl->compensator.x, snap->x_comp, sizeof snap->x_comp);
    memcpy(ctl->velocity.x, snap->x_vel, sizeof snap->x_vel);
    ctl->omega_d = snap->omega_d;
    ctl->tau_d = snap->tau_d;
}

static void format_g(char *buf, size_t size, double x)
{
    if (isnan(x)) {
        snprintf(buf, size, "nan");
    } else {
        snprintf(buf, size, "%g", x);
    }
}

int sea_controller_step(SeaController *ctl, double tau_ref, double phi_L_ref, double tau_meas,
                        double phi_L_meas, char *msg, size_t size)
{
    static const char *names[4] = {"tau_ref", "phi_L_ref", "tau_meas", "phi_L_meas"};
    double in[4], lim = SC_COMMAND_LIMIT_RATIO * ctl->c.design.omega_max, u, magnitude = 0.0;
    const char *where = "at this sample";
    char a[40], b[40];
    ControllerSnapshot before;
    int i, worst = 0;
    in[0] = tau_ref;
    in[1] = phi_L_ref;
    in[2] = tau_meas;
    in[3] = phi_L_meas;
    for (i = 0; i < 4; i++) {
        if (!isfinite(in[i])) {
            snprintf(msg, size, "%s: input must be finite, got %s", names[i],
                     isnan(in[i]) ? "nan" : "inf");
            return 0;
        }
        magnitude += fabs(in[i]);
        if (fabs(in[i]) > fabs(in[worst])) {
            worst = i;
        }
    }
    if (magnitude <= SC_FAST_INPUTS) {  /* the fast path: no snapshot (as controller.py) */
        u = sample(ctl, tau_ref, phi_L_ref, tau_meas, phi_L_meas);
        if (-lim <= u && u <= lim) {
            return 1;
        }
        format_g(a, sizeof a, u);
        snprintf(msg, size, "state: the controller state asks for a command of %s rad/s, "
                 "beyond %g x omega_max = %g rad/s, with inputs of normal size: the state was "
                 "out of range before this sample", a, SC_COMMAND_LIMIT_RATIO, lim);
        return 0;
    }
    snapshot(ctl, &before);
    u = sample(ctl, tau_ref, phi_L_ref, tau_meas, phi_L_meas);
    if (-lim <= u && u <= lim) {
        SeaController trial = *ctl;
        u = sample(&trial, tau_ref, phi_L_ref, tau_meas, phi_L_meas);
        where = "at the next sample with the inputs held (through the controller state)";
        if (-lim <= u && u <= lim) {
            return 1;
        }
    }
    restore(ctl, &before);
    format_g(a, sizeof a, in[worst]);
    format_g(b, sizeof b, u);
    snprintf(msg, size, "%s: input %s asks for a command of %s rad/s %s, beyond %g x "
             "omega_max = %g rad/s; the sample is refused and the controller state is "
             "unchanged", names[worst], a, b, where, SC_COMMAND_LIMIT_RATIO, lim);
    return 0;
}

int sea_controller_restore(SeaController *ctl, const ControllerSettings *c, char *msg,
                           size_t size)
{
    ControllerSnapshot snap;
    SeaController fresh;
    int i;
    snapshot(ctl, &snap);
    for (i = 0; i < SC_MAX_ORDER; i++) {
        if (!isfinite(snap.x_torque[i]) || !isfinite(snap.x_comp[i]) || !isfinite(snap.x_vel[i])) {
            snprintf(msg, size, "a controller state is not finite");
            return 0;
        }
    }
    if (!isfinite(snap.omega_d) || !isfinite(snap.tau_d)) {
        snprintf(msg, size, "the controller's outputs are not finite");
        return 0;
    }
    if (!sea_controller_reset(&fresh, c, msg, size)) {  /* the blocks, from the parameters */
        return 0;
    }
    if (fresh.torque.n != ctl->torque.n || fresh.compensator.n != ctl->compensator.n
        || fresh.velocity.n != ctl->velocity.n) {
        snprintf(msg, size, "its controller blocks have %d, %d and %d states; the parameters "
                 "give %d, %d and %d", ctl->torque.n, ctl->compensator.n, ctl->velocity.n,
                 fresh.torque.n, fresh.compensator.n, fresh.velocity.n);
        return 0;
    }
    *ctl = fresh;
    restore(ctl, &snap);
    return 1;
}
