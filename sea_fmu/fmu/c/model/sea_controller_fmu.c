/*
 * sea_controller_fmu.c - SeaController glue: FMI variables <-> sea_controller_model.c.
 *
 * No equations and no FMI calls. Every communication step must be a whole
 * number m >= 1 of samples Ts (checked by the plumbing through
 * model_sample_time, relative tolerance 1e-9 on h/Ts): doStep(t, m Ts) runs the
 * samples at t, t + Ts, ..., t + (m-1) Ts with the inputs held over the step (as
 * a sampled controller sees a host with a coarser step) and publishes the last
 * sample's outputs. With m = 1 the output omega_d is the command computed from
 * the inputs at t, to be held over [t, t + Ts] (a master steps the controller
 * before the plant). If any sample is refused (an input out of range, see
 * sea_controller_model.c) the whole step fails with the controller as it was.
 *
 * Every parameter is read here when the FMU leaves initialisation mode, and the
 * controller is designed then, in C (sea_synthesis.c): the H2 2-DOF or PI design,
 * the compensator, the velocity filter and their discretisation, from the plant
 * parameters, weights, gains, Ts, T_f, method and cutoff the host set. A
 * parameter whose variability is tunable (none today: the interface makes them
 * fixed, as the pythonfmu controller's) may change between steps; the next doStep
 * then designs again, keeping the states of blocks whose size is unchanged.
 */
#include <math.h>
#include <string.h>

#include "fmu_core.h"

#define V(name) (s->value[VR_##name])

static void publish(InstanceState *s)
{
    V(omega_d) = s->model.omega_d;
    V(tau_d) = s->model.tau_d;
}

static void read_settings(const InstanceState *s, ControllerSettings *c)
{
    SynthesisParams *d = &c->design;
    c->mode = (int)V(mode);
    c->compensator = V(compensator) != 0.0;
    c->B_d = V(B_d);
    d->J_A = V(J_A);
    d->b_f = V(b_f);
    d->K_s = V(K_s);
    d->K_pv = V(K_pv);
    d->K_iv = V(K_iv);
    d->omega_max = V(omega_max);
    d->rho = V(rho);
    d->lam = V(lam);
    d->k = V(k);
    d->Kp = V(Kp);
    d->Ki = V(Ki);
    d->Ts = V(Ts);
    d->T_f = V(T_f);
    d->compensator_cutoff_hz = V(compensator_cutoff_hz);
    d->I_d = V(I_d);
    d->T_d = V(T_d);
    d->pade_order = (int)V(pade_order);
    d->structure = (int)V(structure);
    d->compensator_kind = (int)V(compensator_kind);
    d->method = (int)V(method);
}

FmuStatus model_initialize(ModelInstance *comp)
{
    InstanceState *s = &comp->s;
    ControllerSettings c;
    char msg[1024];
    read_settings(s, &c);
    if (!sea_controller_check(&c, msg, sizeof msg)
        || !sea_controller_reset(&s->model, &c, msg, sizeof msg)) {
        fmu_log(comp, FMU_ERROR, "bad parameter: %s", msg);
        return FMU_ERROR;
    }
    publish(s);
    return FMU_OK;
}

/* The sample time Ts of the instance (a parameter). */
double model_sample_time(const InstanceState *s)
{
    return V(Ts);
}

static int plant_equal(const SynthesisParams *x, const SynthesisParams *y)
{
    return x->J_A == y->J_A && x->b_f == y->b_f && x->K_s == y->K_s && x->K_pv == y->K_pv
           && x->K_iv == y->K_iv && x->omega_max == y->omega_max && x->T_d == y->T_d;
}

static int design_equal(const SynthesisParams *x, const SynthesisParams *y)
{
    return x->rho == y->rho && x->lam == y->lam && x->k == y->k && x->Kp == y->Kp
           && x->Ki == y->Ki && x->Ts == y->Ts && x->T_f == y->T_f
           && x->compensator_cutoff_hz == y->compensator_cutoff_hz && x->I_d == y->I_d
           && x->pade_order == y->pade_order && x->structure == y->structure
           && x->compensator_kind == y->compensator_kind && x->method == y->method;
}

static int settings_equal(const ControllerSettings *a, const ControllerSettings *b)
{
    return a->mode == b->mode && a->compensator == b->compensator && a->B_d == b->B_d
           && plant_equal(&a->design, &b->design) && design_equal(&a->design, &b->design);
}

/* A tunable parameter changed since the design was made: design again, keeping the
 * states of the blocks whose size is the same. Returns 0 (logged) on a refusal, the
 * controller unchanged. */
static int redesign_if_changed(ModelInstance *comp, double t)
{
    InstanceState *s = &comp->s;
    ControllerSettings c;
    SeaController fresh;
    char msg[1024];
    read_settings(s, &c);
    if (settings_equal(&c, &s->model.c)) {
        return 1;
    }
    if (!sea_controller_check(&c, msg, sizeof msg)
        || !sea_controller_reset(&fresh, &c, msg, sizeof msg)) {
        fmu_log(comp, FMU_ERROR, "doStep at t = %g s: the changed parameters cannot be "
                    "used: %s", t, msg);
        return 0;
    }
    if (fresh.torque.n == s->model.torque.n) {
        memcpy(fresh.x_torque, s->model.x_torque, sizeof fresh.x_torque);
    }
    if (fresh.compensator.n == s->model.compensator.n) {
        memcpy(fresh.compensator.x, s->model.compensator.x, sizeof fresh.compensator.x);
    }
    if (fresh.velocity.n == s->model.velocity.n) {
        memcpy(fresh.velocity.x, s->model.velocity.x, sizeof fresh.velocity.x);
    }
    fresh.omega_d = s->model.omega_d;
    fresh.tau_d = s->model.tau_d;
    s->model = fresh;
    return 1;
}

FmuStatus model_do_step(ModelInstance *comp, double t, double h)
{
    InstanceState *s = &comp->s;
    double ts = model_sample_time(s);
    long m = (long)nearbyint(h / ts), k;  /* a whole number, checked by the plumbing */
    SeaController before;
    char msg[1024];
    if (!redesign_if_changed(comp, t)) {
        return FMU_ERROR;
    }
    if (m > 1) {  /* a refused sample after the first leaves the controller as before the step */
        memcpy(&before, &s->model, sizeof before);
    }
    for (k = 0; k < m; k++) {
        if (!sea_controller_step(&s->model, V(tau_ref), V(phi_L_ref), V(tau_meas),
                                 V(phi_L_meas), msg, sizeof msg)) {
            if (k > 0) {
                memcpy(&s->model, &before, sizeof before);
            }
            fmu_log(comp, FMU_ERROR, "doStep at t = %g s failed at sample %ld of %ld "
                        "(t = %g s): %s", t, k + 1, m, t + (double)k * ts, msg);
            return FMU_ERROR;
        }
    }
    publish(s);
    return FMU_OK;
}

void model_refresh(ModelInstance *comp)
{
    (void)comp;  /* outputs change only at samples */
}

int model_check_state(InstanceState *s, char *msg, size_t size)
{
    ControllerSettings c;
    read_settings(s, &c);
    if (!sea_controller_check(&c, msg, size)
        || !sea_controller_restore(&s->model, &c, msg, size)) {
        return 0;
    }
    publish(s);
    return 1;
}
