/*
 * sea_host.c - a minimal FMI 2.0 co-simulation host in C, with no Python in the
 * process: it dlopens the native SeaPlant and SeaController FMUs (and HumanArm
 * for the free handle), runs the closed loop at a fixed step and writes a CSV.
 *
 * Build:  cc -std=c99 -O2 -I<dir with fmi2Functions.h> sea_host.c -o sea_host -ldl -lm
 *
 * Usage:  sea_host plant=DIR controller=DIR [arm=DIR] [key=value ...]
 *
 *   DIR              an extracted FMU (modelDescription.xml, binaries/linux64/<id>.so)
 *   stop=1.0 h=0.001 stop time and communication step [s]
 *   tau_ref=none|sine|chirp  tau_amp=0.033 tau_f0=2 tau_f1=5
 *                    torque reference: A sin(2 pi f0 t), or the chirp
 *                    A sin(2 pi (f0 t + (f1 - f0) t^2 / (2 stop)))
 *   phi_in=none|sine phi_amp=1 phi_f=2   prescribed handle angle phi_L_in [rad]
 *   p.NAME=V c.NAME=V a.NAME=V           set a parameter of plant, controller, arm
 *   out=FILE.csv     write the trajectory (columns below)
 *   bench=N          timing mode: run the loop N times, print closed-loop steps/s
 *
 * Master (Gauss-Seidel, controller first): at t_n = n h the controller reads the
 * plant's outputs at t_n and steps; the plant integrates the command over
 * [t_n, t_n + h]; the arm (if any) gives tau_h from the plant's outputs at t_n.
 * Row n of the CSV holds the plant's outputs at t_n and the controller's outputs
 * of the step that ended there (time, plant.tau_L, plant.tau_L_meas,
 * plant.phi_A, plant.omega_A, plant.phi_L, plant.omega_L, plant.omega_cmd,
 * controller.omega_d, controller.tau_d). Exit code 0 ok, 1 simulation failed,
 * 2 bad usage.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2Functions.h"

#define MAX_VARS 128
#define MAX_ARGS 64

typedef struct {
    char name[64];
    fmi2ValueReference vr;
    char type;  /* 'R', 'I', 'B', 'S' */
} Var;

typedef struct {
    const char *label;
    void *lib;
    char guid[128];
    char resources[4200];
    Var vars[MAX_VARS];
    int n_vars;
    fmi2Component c;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2DoStepTYPE *do_step;
} Fmu;

static void die(const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    fprintf(stderr, "sea_host: ");
    vfprintf(stderr, fmt, args);
    fprintf(stderr, "\n");
    va_end(args);
    exit(1);
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    va_list args;
    (void)env;
    fprintf(stderr, "[%s] %s (%s): ", category, instance, status == fmi2OK ? "ok" : "not ok");
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fprintf(stderr, "\n");
}

static char *read_file(const char *path)
{
    FILE *f = fopen(path, "rb");
    long size;
    char *text;
    if (f == NULL) {
        die("cannot open %s", path);
    }
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    fseek(f, 0, SEEK_SET);
    text = malloc((size_t)size + 1);
    if (text == NULL || fread(text, 1, (size_t)size, f) != (size_t)size) {
        die("cannot read %s", path);
    }
    text[size] = '\0';
    fclose(f);
    return text;
}

/* Value of attribute `key` in the element starting at `p` (up to its '>'). */
static int attribute(const char *p, const char *key, char *out, size_t size)
{
    const char *end = strchr(p, '>');
    char pattern[80];
    const char *a, *q;
    snprintf(pattern, sizeof pattern, " %s=\"", key);
    a = strstr(p, pattern);
    if (a == NULL || (end != NULL && a > end)) {
        return 0;
    }
    a += strlen(pattern);
    q = strchr(a, '"');
    if (q == NULL || (size_t)(q - a) >= size) {
        return 0;
    }
    memcpy(out, a, (size_t)(q - a));
    out[q - a] = '\0';
    return 1;
}

/* Read GUID, model identifier and the variables from modelDescription.xml. */
static void read_description(Fmu *fmu, const char *dir, char *identifier, size_t size)
{
    char path[4096], vr[32];
    char *xml, *p;
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    xml = read_file(path);
    if (!attribute(strstr(xml, "<fmiModelDescription"), "guid", fmu->guid, sizeof fmu->guid)) {
        die("%s: no guid", path);
    }
    p = strstr(xml, "<CoSimulation");
    if (p == NULL || !attribute(p, "modelIdentifier", identifier, size)) {
        die("%s: not a co-simulation FMU", path);
    }
    for (p = strstr(xml, "<ScalarVariable"); p != NULL; p = strstr(p + 1, "<ScalarVariable")) {
        Var *v = &fmu->vars[fmu->n_vars];
        const char *type = strchr(p, '>');
        if (fmu->n_vars >= MAX_VARS) {
            die("%s: too many variables", path);
        }
        if (!attribute(p, "name", v->name, sizeof v->name)
            || !attribute(p, "valueReference", vr, sizeof vr) || type == NULL) {
            die("%s: malformed ScalarVariable", path);
        }
        v->vr = (fmi2ValueReference)strtoul(vr, NULL, 10);
        type = strchr(type, '<');
        v->type = type ? type[1] : '?';
        fmu->n_vars++;
    }
    free(xml);
}

static const Var *find_var(const Fmu *fmu, const char *name)
{
    int i;
    for (i = 0; i < fmu->n_vars; i++) {
        if (strcmp(fmu->vars[i].name, name) == 0) {
            return &fmu->vars[i];
        }
    }
    die("%s has no variable %s", fmu->label, name);
    return NULL;
}

static fmi2ValueReference vr_of(const Fmu *fmu, const char *name)
{
    return find_var(fmu, name)->vr;
}

static void *symbol(Fmu *fmu, const char *name)
{
    void *f = dlsym(fmu->lib, name);
    if (f == NULL) {
        die("%s: missing %s", fmu->label, name);
    }
    return f;
}

static void load(Fmu *fmu, const char *label, const char *dir)
{
    char identifier[128], path[4400];
    memset(fmu, 0, sizeof *fmu);
    fmu->label = label;
    read_description(fmu, dir, identifier, sizeof identifier);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", dir, identifier);
    /* RTLD_LOCAL: every FMU resolves its own fmi2* symbols */
    fmu->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (fmu->lib == NULL) {
        die("cannot load %s: %s", path, dlerror());
    }
    snprintf(fmu->resources, sizeof fmu->resources, "file://%s/resources", dir);
    fmu->instantiate = (fmi2InstantiateTYPE *)symbol(fmu, "fmi2Instantiate");
    fmu->free_instance = (fmi2FreeInstanceTYPE *)symbol(fmu, "fmi2FreeInstance");
    fmu->setup_experiment = (fmi2SetupExperimentTYPE *)symbol(fmu, "fmi2SetupExperiment");
    fmu->enter_init = (fmi2EnterInitializationModeTYPE *)symbol(fmu,
                                                                "fmi2EnterInitializationMode");
    fmu->exit_init = (fmi2ExitInitializationModeTYPE *)symbol(fmu, "fmi2ExitInitializationMode");
    fmu->terminate = (fmi2TerminateTYPE *)symbol(fmu, "fmi2Terminate");
    fmu->set_real = (fmi2SetRealTYPE *)symbol(fmu, "fmi2SetReal");
    fmu->get_real = (fmi2GetRealTYPE *)symbol(fmu, "fmi2GetReal");
    fmu->set_integer = (fmi2SetIntegerTYPE *)symbol(fmu, "fmi2SetInteger");
    fmu->set_boolean = (fmi2SetBooleanTYPE *)symbol(fmu, "fmi2SetBoolean");
    fmu->do_step = (fmi2DoStepTYPE *)symbol(fmu, "fmi2DoStep");
}

static const fmi2CallbackFunctions CALLBACKS = {logger, calloc, free, NULL, NULL};

static void check(const Fmu *fmu, fmi2Status status, const char *what, double t)
{
    if (status > fmi2Warning) {
        die("%s: %s failed at t = %g s (status %d)", fmu->label, what, t, (int)status);
    }
}

static void instantiate(Fmu *fmu)
{
    fmu->c = fmu->instantiate(fmu->label, fmi2CoSimulation, fmu->guid, fmu->resources,
                              &CALLBACKS, fmi2False, fmi2True);
    if (fmu->c == NULL) {
        die("%s: fmi2Instantiate failed", fmu->label);
    }
}

static void set_parameter(Fmu *fmu, const char *name, const char *text)
{
    const Var *v = find_var(fmu, name);
    double x = strtod(text, NULL);
    fmi2Status status;
    if (v->type == 'R') {
        status = fmu->set_real(fmu->c, &v->vr, 1, &x);
    } else if (v->type == 'I') {
        fmi2Integer i = (fmi2Integer)x;
        status = fmu->set_integer(fmu->c, &v->vr, 1, &i);
    } else if (v->type == 'B') {
        fmi2Boolean b = (x != 0.0 || strcmp(text, "true") == 0) ? fmi2True : fmi2False;
        status = fmu->set_boolean(fmu->c, &v->vr, 1, &b);
    } else {
        die("%s: cannot set %s", fmu->label, name);
        return;
    }
    check(fmu, status, name, 0.0);
}

static void initialise(Fmu *fmu)
{
    check(fmu, fmu->setup_experiment(fmu->c, fmi2False, 0.0, 0.0, fmi2False, 0.0),
          "fmi2SetupExperiment", 0.0);
    check(fmu, fmu->enter_init(fmu->c), "fmi2EnterInitializationMode", 0.0);
    check(fmu, fmu->exit_init(fmu->c), "fmi2ExitInitializationMode", 0.0);
}

/* ------------------------------------------------------------------ options */

static int n_args;
static char *args_key[MAX_ARGS], *args_value[MAX_ARGS];

static const char *option(const char *key, const char *fallback)
{
    int i;
    for (i = 0; i < n_args; i++) {
        if (strcmp(args_key[i], key) == 0) {
            return args_value[i];
        }
    }
    return fallback;
}

static double number(const char *key, double fallback)
{
    const char *v = option(key, NULL);
    return v ? strtod(v, NULL) : fallback;
}

static void apply_parameters(Fmu *fmu, const char *prefix)
{
    size_t n = strlen(prefix);
    int i;
    for (i = 0; i < n_args; i++) {
        if (strncmp(args_key[i], prefix, n) == 0) {
            set_parameter(fmu, args_key[i] + n, args_value[i]);
        }
    }
}

/* ------------------------------------------------------------------ signals */

static double tau_reference(const char *kind, double t, double stop, double amp, double f0,
                            double f1)
{
    const double pi = 3.141592653589793;
    if (strcmp(kind, "sine") == 0) {
        return amp * sin(2.0 * pi * f0 * t);
    }
    if (strcmp(kind, "chirp") == 0) {
        return amp * sin(2.0 * pi * (f0 * t + (f1 - f0) * t * t / (2.0 * stop)));
    }
    return 0.0;
}

/* ------------------------------------------------------------------ the loop */

#define N_PLANT_OUT 7
static const char *PLANT_OUT[N_PLANT_OUT] = {"tau_L", "tau_L_meas", "phi_A", "omega_A",
                                             "phi_L", "omega_L", "omega_cmd"};

static long run(Fmu *plant, Fmu *ctrl, Fmu *arm, FILE *csv)
{
    double stop = number("stop", 1.0), h = number("h", 1e-3);
    const char *tau_kind = option("tau_ref", "none"), *phi_kind = option("phi_in", "none");
    double tau_amp = number("tau_amp", 0.033), tau_f0 = number("tau_f0", 2.0);
    double tau_f1 = number("tau_f1", 5.0), phi_amp = number("phi_amp", 1.0);
    double phi_f = number("phi_f", 2.0);
    const double pi = 3.141592653589793;
    long n_steps = lround(stop / h), n;
    fmi2ValueReference p_out[N_PLANT_OUT], c_in[4], c_out[2], p_in[3], a_in[2], a_out[1];
    double y[N_PLANT_OUT], u[2] = {0.0, 0.0}, cin[4], pin[3], ain[2], tau_h = 0.0;
    int i;

    instantiate(plant);
    instantiate(ctrl);
    apply_parameters(plant, "p.");
    apply_parameters(ctrl, "c.");
    if (arm) {
        instantiate(arm);
        apply_parameters(arm, "a.");
    }
    initialise(plant);
    initialise(ctrl);
    if (arm) {
        initialise(arm);
    }
    for (i = 0; i < N_PLANT_OUT; i++) {
        p_out[i] = vr_of(plant, PLANT_OUT[i]);
    }
    c_in[0] = vr_of(ctrl, "tau_ref");
    c_in[1] = vr_of(ctrl, "phi_L_ref");
    c_in[2] = vr_of(ctrl, "tau_meas");
    c_in[3] = vr_of(ctrl, "phi_L_meas");
    c_out[0] = vr_of(ctrl, "omega_d");
    c_out[1] = vr_of(ctrl, "tau_d");
    p_in[0] = vr_of(plant, "omega_d");
    p_in[1] = vr_of(plant, "phi_L_in");
    p_in[2] = vr_of(plant, "tau_h");
    if (arm) {
        a_in[0] = vr_of(arm, "phi_L");
        a_in[1] = vr_of(arm, "omega_L");
        a_out[0] = vr_of(arm, "tau_h");
    }

    check(plant, plant->get_real(plant->c, p_out, N_PLANT_OUT, y), "fmi2GetReal", 0.0);
    if (csv) {
        fprintf(csv, "time,plant.tau_L,plant.tau_L_meas,plant.phi_A,plant.omega_A,plant.phi_L,"
                "plant.omega_L,plant.omega_cmd,controller.omega_d,controller.tau_d\n");
        fprintf(csv, "%.17g", 0.0);
        for (i = 0; i < N_PLANT_OUT; i++) {
            fprintf(csv, ",%.17g", y[i]);
        }
        fprintf(csv, ",%.17g,%.17g\n", u[0], u[1]);
    }
    for (n = 0; n < n_steps; n++) {
        double t = (double)n * h;  /* t0 + n h, never t += h */
        if (arm) {
            ain[0] = y[4];
            ain[1] = y[5];
            check(arm, arm->set_real(arm->c, a_in, 2, ain), "fmi2SetReal", t);
            check(arm, arm->get_real(arm->c, a_out, 1, &tau_h), "fmi2GetReal", t);
        }
        cin[0] = tau_reference(tau_kind, t, stop, tau_amp, tau_f0, tau_f1);
        cin[1] = 0.0;
        cin[2] = y[1];
        cin[3] = y[4];
        check(ctrl, ctrl->set_real(ctrl->c, c_in, 4, cin), "fmi2SetReal", t);
        check(ctrl, ctrl->do_step(ctrl->c, t, h, fmi2True), "fmi2DoStep", t);
        check(ctrl, ctrl->get_real(ctrl->c, c_out, 2, u), "fmi2GetReal", t);
        pin[0] = u[0];
        pin[1] = strcmp(phi_kind, "sine") == 0 ? phi_amp * sin(2.0 * pi * phi_f * t) : 0.0;
        pin[2] = tau_h;
        check(plant, plant->set_real(plant->c, p_in, 3, pin), "fmi2SetReal", t);
        check(plant, plant->do_step(plant->c, t, h, fmi2True), "fmi2DoStep", t);
        if (arm) {
            check(arm, arm->do_step(arm->c, t, h, fmi2True), "fmi2DoStep", t);
        }
        check(plant, plant->get_real(plant->c, p_out, N_PLANT_OUT, y), "fmi2GetReal", t);
        if (csv) {
            fprintf(csv, "%.17g", (double)(n + 1) * h);
            for (i = 0; i < N_PLANT_OUT; i++) {
                fprintf(csv, ",%.17g", y[i]);
            }
            fprintf(csv, ",%.17g,%.17g\n", u[0], u[1]);
        }
    }
    plant->terminate(plant->c);
    ctrl->terminate(ctrl->c);
    plant->free_instance(plant->c);
    ctrl->free_instance(ctrl->c);
    if (arm) {
        arm->terminate(arm->c);
        arm->free_instance(arm->c);
    }
    return n_steps;
}

int main(int argc, char **argv)
{
    static Fmu plant, ctrl, arm;
    const char *out, *arm_dir;
    long repeats, total = 0, r;
    int i;
    for (i = 1; i < argc && n_args < MAX_ARGS; i++) {
        char *eq = strchr(argv[i], '=');
        if (eq == NULL) {
            fprintf(stderr, "sea_host: expected key=value, got %s\n", argv[i]);
            return 2;
        }
        *eq = '\0';
        args_key[n_args] = argv[i];
        args_value[n_args] = eq + 1;
        n_args++;
    }
    if (option("plant", NULL) == NULL || option("controller", NULL) == NULL) {
        fprintf(stderr, "usage: sea_host plant=DIR controller=DIR [arm=DIR] [key=value ...]\n");
        return 2;
    }
    load(&plant, "plant", option("plant", NULL));
    load(&ctrl, "controller", option("controller", NULL));
    arm_dir = option("arm", NULL);
    if (arm_dir) {
        load(&arm, "arm", arm_dir);
    }
    repeats = (long)number("bench", 0.0);
    if (repeats > 0) {
        struct timespec t0, t1;
        double seconds;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (r = 0; r < repeats; r++) {
            total += run(&plant, &ctrl, arm_dir ? &arm : NULL, NULL);
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        seconds = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
        printf("closed-loop steps: %ld\nseconds: %.6f\nclosed-loop steps/s: %.0f\n", total,
               seconds, (double)total / seconds);
        return 0;
    }
    out = option("out", NULL);
    if (out) {
        FILE *csv = fopen(out, "w");
        if (csv == NULL) {
            die("cannot write %s", out);
        }
        run(&plant, &ctrl, arm_dir ? &arm : NULL, csv);
        fclose(csv);
    } else {
        run(&plant, &ctrl, arm_dir ? &arm : NULL, stdout);
    }
    return 0;
}
