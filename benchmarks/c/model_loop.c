/*
 * model_loop.c - the closed loop of the native models with no FMI layer and no
 * Python: sea_controller_step and sea_plant_step (sea_fmu/fmu/c/model) called
 * directly, Gauss-Seidel as the sweep's loop (controller first, then the plant over
 * [t, t + h] with the command), a sine torque reference, the plant's sensor noise.
 * Each run designs the controller and resets the plant, as an FMU's initialisation
 * does. What the FMUs' own arithmetic costs per run, the floor under any host of them
 * (benchmarks/bench_sweep.py, case "ceiling").
 *
 * Build: cc -std=c99 -O2 -I<model dir> model_loop.c <model dir>/{sea_controller_model,
 *        sea_synthesis,sea_plant_model,poly,sea_linalg}.c -lm
 * Usage: model_loop runs=N stop=S h=H tau_amp=A tau_f0=F c.NAME=V ... p.NAME=V ...
 *        (every parameter of SeaController and SeaPlant, by its FMU name)
 * Prints "runs N seconds S checksum X" (X: the sum of tau_L over every step, so the
 * loop cannot be optimised away); exit 2 on bad usage, 1 if a run fails.
 */
#define _POSIX_C_SOURCE 200809L
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <math.h>

#include "sea_controller_model.h"
#include "sea_plant_model.h"

typedef struct {
    const char *name;
    size_t offset;
    int integer;
} Field;

#define CD(f) {#f, offsetof(ControllerSettings, design) + offsetof(SynthesisParams, f), 0}
#define CI(f) {#f, offsetof(ControllerSettings, design) + offsetof(SynthesisParams, f), 1}
static const Field CONTROLLER[] = {
    {"mode", offsetof(ControllerSettings, mode), 1},
    {"compensator", offsetof(ControllerSettings, compensator), 1},
    {"B_d", offsetof(ControllerSettings, B_d), 0},
    CD(J_A), CD(b_f), CD(K_s), CD(K_pv), CD(K_iv), CD(omega_max), CD(rho), CD(lam), CD(k),
    CD(Kp), CD(Ki), CD(Ts), CD(T_f), CD(compensator_cutoff_hz), CD(I_d), CD(T_d),
    CI(pade_order), CI(structure), CI(compensator_kind), CI(method), {NULL, 0, 0}};

#define PD(f) {#f, offsetof(SeaPlantParams, f), 0}
static const Field PLANT[] = {
    PD(J_A), PD(b_f), PD(K_s), PD(K_pv), PD(K_iv), PD(omega_max), PD(r_winch),
    {"load_mode", offsetof(SeaPlantParams, load_mode), 1}, PD(J_L), PD(b_L),
    PD(spring_free_length), PD(spring_max_length), PD(spring_pretension),
    PD(stop_stiffness_ratio), PD(encoder_resolution), PD(noise_variance), PD(seed),
    PD(max_substep), PD(T_d), {NULL, 0, 0}};

static int set_field(const Field *fields, void *base, const char *name, double v)
{
    const Field *f;
    for (f = fields; f->name; f++) {
        if (strcmp(f->name, name) == 0) {
            if (f->integer) {
                *(int *)((char *)base + f->offset) = (int)v;
            } else {
                *(double *)((char *)base + f->offset) = v;
            }
            return 1;
        }
    }
    return 0;
}

static double seconds_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    static ControllerSettings c;
    static SeaPlantParams p;
    static SeaController ctl;
    static SeaPlant plant;
    double stop = 5.0, h = 1e-3, amp = 0.033, f0 = 2.0, phi_A0 = 0.0, phi_L0 = 0.0;
    double checksum = 0.0, t0, *ref;
    long runs = 1, r, n, steps;
    char msg[1024];
    int i;
    for (i = 1; i < argc; i++) {
        char *eq = strchr(argv[i], '='), *end;
        double v;
        int ok = 1;
        if (eq == NULL) {
            fprintf(stderr, "model_loop: expected key=value, got %s\n", argv[i]);
            return 2;
        }
        *eq = '\0';
        v = strtod(eq + 1, &end);
        if (end == eq + 1 || *end != '\0' || !isfinite(v)) {
            fprintf(stderr, "model_loop: %s: expected a finite number, got %s\n", argv[i],
                    eq + 1);
            return 2;
        }
        if (strcmp(argv[i], "runs") == 0) runs = (long)v;
        else if (strcmp(argv[i], "stop") == 0) stop = v;
        else if (strcmp(argv[i], "h") == 0) h = v;
        else if (strcmp(argv[i], "tau_amp") == 0) amp = v;
        else if (strcmp(argv[i], "tau_f0") == 0) f0 = v;
        else if (strcmp(argv[i], "p.phi_A0") == 0) phi_A0 = v;
        else if (strcmp(argv[i], "p.phi_L0") == 0) phi_L0 = v;
        else if (strncmp(argv[i], "c.", 2) == 0) ok = set_field(CONTROLLER, &c, argv[i] + 2, v);
        else if (strncmp(argv[i], "p.", 2) == 0) ok = set_field(PLANT, &p, argv[i] + 2, v);
        else ok = 0;
        if (!ok) {
            fprintf(stderr, "model_loop: unknown key %s\n", argv[i]);
            return 2;
        }
    }
    steps = (long)floor(stop / h + 0.5);
    if (runs < 1 || steps < 1 || !(h > 0.0)) {
        fprintf(stderr, "model_loop: runs, stop and h must be positive\n");
        return 2;
    }
    ref = malloc(sizeof *ref * (size_t)steps);
    if (ref == NULL) {
        return 1;
    }
    for (n = 0; n < steps; n++) {  /* sampled once, as the sweep samples its sources */
        ref[n] = amp * sin(6.283185307179586 * f0 * (double)n * h);
    }
    t0 = seconds_now();
    for (r = 0; r < runs; r++) {
        if (!sea_controller_check(&c, msg, sizeof msg)
            || !sea_controller_reset(&ctl, &c, msg, sizeof msg)
            || !sea_plant_check(&p, msg, sizeof msg)
            || !sea_plant_reset(&plant, &p, phi_A0, phi_L0, msg, sizeof msg)) {
            fprintf(stderr, "model_loop: %s\n", msg);
            return 1;
        }
        for (n = 0; n < steps; n++) {
            if (!sea_controller_step(&ctl, ref[n], 0.0, plant.tau_L_meas, plant.phi_L, msg,
                                     sizeof msg)
                || !sea_plant_step(&plant, (double)n * h, h, ctl.omega_d, 0.0, 0.0, msg,
                                   sizeof msg)) {
                fprintf(stderr, "model_loop: step %ld: %s\n", n, msg);
                return 1;
            }
            checksum += plant.tau_L;
        }
    }
    printf("runs %ld seconds %.6f checksum %.17g\n", runs, seconds_now() - t0, checksum);
    free(ref);
    return 0;
}
