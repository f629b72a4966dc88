/*
 * fmi3_host.c - a minimal FMI 3.0 host in C (no Python in the process): the
 * native FMI 3.0 SeaController (co-simulation) in closed loop with a plant that is
 * either the FMI 3.0 co-simulation SeaPlant or the FMI 3.0 model-exchange
 * SeaPlantME, which this host integrates itself (classical RK4, fixed substeps,
 * time events at every communication point, a state event handled at the end of
 * the substep in which an event indicator changed sign). Writes a CSV.
 *
 * Build:  cc -std=c99 -O2 -I<dir with fmi3Functions.h> fmi3_host.c -o fmi3_host -ldl -lm
 *
 * Usage:  fmi3_host plant=DIR controller=DIR [key=value ...]
 *   DIR                 an extracted FMU (modelDescription.xml, binaries/x86_64-linux/)
 *   stop=1.0 h=0.001    stop time and communication step [s]
 *   substeps=10         RK4 substeps per step (model-exchange plant)
 *   tau_amp=0.033 tau_f=2     torque reference A sin(2 pi f t) (0: none)
 *   phi_amp=0 phi_f=2         prescribed handle angle phi_L_in [rad]
 *   p.NAME=V c.NAME=V         set a Float64 (or, with an integral value, Int32/Boolean)
 *                             parameter of the plant or the controller
 *   out=FILE.csv        time, plant.tau_L, plant.phi_A, plant.slack, controller.omega_d
 *
 * Master (Gauss-Seidel, controller first), as tests/c_host/sea_host.c. Exit code 0 ok,
 * 1 simulation failed, 2 bad usage.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "../c_host/xml_attribute.h"

#define MAX_X 8
#define MAX_Z 8

typedef struct {
    void *lib;
    char token[128];
    char xml[65536 * 4];
    int me;  /* model exchange */
    size_t nx, nz;
    fmi3Instance inst;
    fmi3InstantiateCoSimulationTYPE *instantiate_cs;
    fmi3InstantiateModelExchangeTYPE *instantiate_me;
    fmi3FreeInstanceTYPE *free_instance;
    fmi3EnterInitializationModeTYPE *enter_init;
    fmi3ExitInitializationModeTYPE *exit_init;
    fmi3TerminateTYPE *terminate;
    fmi3GetFloat64TYPE *get_f64;
    fmi3SetFloat64TYPE *set_f64;
    fmi3GetInt32TYPE *get_i32;
    fmi3SetInt32TYPE *set_i32;
    fmi3SetBooleanTYPE *set_bool;
    fmi3DoStepTYPE *do_step;
    fmi3EnterEventModeTYPE *enter_event;
    fmi3UpdateDiscreteStatesTYPE *update;
    fmi3EnterContinuousTimeModeTYPE *enter_ct;
    fmi3SetTimeTYPE *set_time;
    fmi3GetContinuousStatesTYPE *get_x;
    fmi3SetContinuousStatesTYPE *set_x;
    fmi3GetContinuousStateDerivativesTYPE *get_dx;
    fmi3GetEventIndicatorsTYPE *get_z;
    double next_event;
    int next_defined;
} Fmu;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message)
{
    (void)env;
    if (status != fmi3OK) {
        fprintf(stderr, "[%s] %s\n", category, message);
    }
}

static void die(const char *fmt, ...)
{
    va_list args;
    va_start(args, fmt);
    vfprintf(stderr, fmt, args);
    va_end(args);
    fputc('\n', stderr);
    exit(1);
}

static void *sym(Fmu *f, const char *name)
{
    void *p = dlsym(f->lib, name);
    if (p == NULL) {
        die("missing symbol %s", name);
    }
    return p;
}

/* The value reference and type (element name) of variable `name`. */
static fmi3ValueReference vr_of(const Fmu *f, const char *name, char *type, size_t size)
{
    char key[160], value[32];
    const char *p, *q;
    snprintf(key, sizeof key, "name=\"%s\"", name);
    p = strstr(f->xml, key);
    if (p == NULL) {
        die("no variable %s", name);
    }
    for (q = p; q > f->xml && *q != '<'; q--) {
    }
    if (type != NULL) {
        size_t n = strcspn(q + 1, " \t\n");
        snprintf(type, size, "%.*s", (int)n, q + 1);
    }
    if (!attribute(q, "valueReference", value, sizeof value)) {
        die("no valueReference for %s", name);
    }
    return (fmi3ValueReference)strtoul(value, NULL, 10);
}

static void load(Fmu *f, const char *dir)
{
    char path[1024], id[128];
    const char *root, *me;
    FILE *fp;
    size_t n;
    memset(f, 0, sizeof *f);
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    fp = fopen(path, "rb");
    if (fp == NULL) {
        die("cannot open %s", path);
    }
    n = fread(f->xml, 1, sizeof f->xml - 1, fp);
    fclose(fp);
    f->xml[n] = '\0';
    root = strstr(f->xml, "<fmiModelDescription");
    if (root == NULL || !attribute(root, "instantiationToken", f->token, sizeof f->token)) {
        die("%s: not an FMI 3.0 model description", path);
    }
    me = strstr(f->xml, "<ModelExchange");
    f->me = me != NULL && strstr(f->xml, "<CoSimulation") == NULL;
    if (!attribute(f->me ? me : strstr(f->xml, "<CoSimulation"), "modelIdentifier", id,
                   sizeof id)) {
        die("%s: no modelIdentifier", path);
    }
    snprintf(path, sizeof path, "%s/binaries/x86_64-linux/%s.so", dir, id);
    f->lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (f->lib == NULL) {
        die("cannot load %s: %s", path, dlerror());
    }
    f->free_instance = (fmi3FreeInstanceTYPE *)sym(f, "fmi3FreeInstance");
    f->enter_init = (fmi3EnterInitializationModeTYPE *)sym(f, "fmi3EnterInitializationMode");
    f->exit_init = (fmi3ExitInitializationModeTYPE *)sym(f, "fmi3ExitInitializationMode");
    f->terminate = (fmi3TerminateTYPE *)sym(f, "fmi3Terminate");
    f->get_f64 = (fmi3GetFloat64TYPE *)sym(f, "fmi3GetFloat64");
    f->set_f64 = (fmi3SetFloat64TYPE *)sym(f, "fmi3SetFloat64");
    f->get_i32 = (fmi3GetInt32TYPE *)sym(f, "fmi3GetInt32");
    f->set_i32 = (fmi3SetInt32TYPE *)sym(f, "fmi3SetInt32");
    f->set_bool = (fmi3SetBooleanTYPE *)sym(f, "fmi3SetBoolean");
    if (f->me) {
        size_t k;
        const char *p;
        f->instantiate_me = (fmi3InstantiateModelExchangeTYPE *)sym(
            f, "fmi3InstantiateModelExchange");
        f->enter_event = (fmi3EnterEventModeTYPE *)sym(f, "fmi3EnterEventMode");
        f->update = (fmi3UpdateDiscreteStatesTYPE *)sym(f, "fmi3UpdateDiscreteStates");
        f->enter_ct = (fmi3EnterContinuousTimeModeTYPE *)sym(f, "fmi3EnterContinuousTimeMode");
        f->set_time = (fmi3SetTimeTYPE *)sym(f, "fmi3SetTime");
        f->get_x = (fmi3GetContinuousStatesTYPE *)sym(f, "fmi3GetContinuousStates");
        f->set_x = (fmi3SetContinuousStatesTYPE *)sym(f, "fmi3SetContinuousStates");
        f->get_dx = (fmi3GetContinuousStateDerivativesTYPE *)sym(
            f, "fmi3GetContinuousStateDerivatives");
        f->get_z = (fmi3GetEventIndicatorsTYPE *)sym(f, "fmi3GetEventIndicators");
        for (k = 0, p = f->xml; (p = strstr(p, "<ContinuousStateDerivative")) != NULL; p++) {
            k++;
        }
        f->nx = k;
        for (k = 0, p = f->xml; (p = strstr(p, "<EventIndicator")) != NULL; p++) {
            k++;
        }
        f->nz = k;
        if (f->nx > MAX_X || f->nz > MAX_Z) {
            die("too many states or event indicators");
        }
        f->inst = f->instantiate_me("inst", f->token, NULL, fmi3False, fmi3False, NULL, logger);
    } else {
        f->instantiate_cs = (fmi3InstantiateCoSimulationTYPE *)sym(
            f, "fmi3InstantiateCoSimulation");
        f->do_step = (fmi3DoStepTYPE *)sym(f, "fmi3DoStep");
        f->inst = f->instantiate_cs("inst", f->token, NULL, fmi3False, fmi3False, fmi3False,
                                    fmi3False, NULL, 0, NULL, logger, NULL);
    }
    if (f->inst == NULL) {
        die("%s: instantiation failed", dir);
    }
}

static void check(fmi3Status s, const char *what)
{
    if (s != fmi3OK) {
        die("%s returned status %d", what, (int)s);
    }
}

static void set_real(Fmu *f, const char *name, double v)
{
    fmi3ValueReference vr = vr_of(f, name, NULL, 0);
    check(f->set_f64(f->inst, &vr, 1, &v, 1), name);
}

static double get_real(Fmu *f, const char *name)
{
    fmi3ValueReference vr = vr_of(f, name, NULL, 0);
    double v;
    check(f->get_f64(f->inst, &vr, 1, &v, 1), name);
    return v;
}

static int get_int(Fmu *f, const char *name)
{
    fmi3ValueReference vr = vr_of(f, name, NULL, 0);
    fmi3Int32 v;
    check(f->get_i32(f->inst, &vr, 1, &v, 1), name);
    return (int)v;
}

static void set_param(Fmu *f, const char *name, double v)
{
    char type[32];
    fmi3ValueReference vr = vr_of(f, name, type, sizeof type);
    if (strcmp(type, "Float64") == 0) {
        check(f->set_f64(f->inst, &vr, 1, &v, 1), name);
    } else if (strcmp(type, "Int32") == 0) {
        fmi3Int32 i = (fmi3Int32)v;
        check(f->set_i32(f->inst, &vr, 1, &i, 1), name);
    } else {
        fmi3Boolean b = v != 0.0;
        check(f->set_bool(f->inst, &vr, 1, &b, 1), name);
    }
}

static void event_update(Fmu *f)
{
    fmi3Boolean need = fmi3True, term, nom, val, defined;
    double next;
    while (need) {
        check(f->update(f->inst, &need, &term, &nom, &val, &defined, &next),
              "fmi3UpdateDiscreteStates");
    }
    f->next_defined = defined;
    f->next_event = next;
}

static void start(Fmu *f)
{
    check(f->enter_init(f->inst, fmi3False, 0.0, 0.0, fmi3False, 0.0),
          "fmi3EnterInitializationMode");
    check(f->exit_init(f->inst), "fmi3ExitInitializationMode");
    if (f->me) {
        event_update(f);
        check(f->enter_ct(f->inst), "fmi3EnterContinuousTimeMode");
    }
}

static void rhs(Fmu *f, double t, const double *x, double *dx)
{
    check(f->set_time(f->inst, t), "fmi3SetTime");
    check(f->set_x(f->inst, x, f->nx), "fmi3SetContinuousStates");
    check(f->get_dx(f->inst, dx, f->nx), "fmi3GetContinuousStateDerivatives");
}

static void event(Fmu *f, double t)
{
    check(f->set_time(f->inst, t), "fmi3SetTime");
    check(f->enter_event(f->inst), "fmi3EnterEventMode");
    event_update(f);
    check(f->enter_ct(f->inst), "fmi3EnterContinuousTimeMode");
}

/* Integrate the model-exchange plant from t to t + h with the inputs held. */
static void me_step(Fmu *f, double t, double h, int substeps)
{
    double x[MAX_X], k1[MAX_X], k2[MAX_X], k3[MAX_X], k4[MAX_X], y[MAX_X];
    double z0[MAX_Z], z1[MAX_Z], dt = h / substeps;
    size_t i;
    int k, j;
    check(f->get_x(f->inst, x, f->nx), "fmi3GetContinuousStates");
    check(f->set_time(f->inst, t), "fmi3SetTime");
    check(f->get_z(f->inst, z0, f->nz), "fmi3GetEventIndicators");
    for (k = 0; k < substeps; k++) {
        double tk = t + k * dt, t1 = k == substeps - 1 ? t + h : t + (k + 1) * dt;
        int crossed = 0;
        rhs(f, tk, x, k1);
        for (i = 0; i < f->nx; i++) y[i] = x[i] + 0.5 * dt * k1[i];
        rhs(f, tk + 0.5 * dt, y, k2);
        for (i = 0; i < f->nx; i++) y[i] = x[i] + 0.5 * dt * k2[i];
        rhs(f, tk + 0.5 * dt, y, k3);
        for (i = 0; i < f->nx; i++) y[i] = x[i] + dt * k3[i];
        rhs(f, tk + dt, y, k4);
        for (i = 0; i < f->nx; i++) {
            x[i] += dt / 6.0 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]);
        }
        check(f->set_time(f->inst, t1), "fmi3SetTime");
        check(f->set_x(f->inst, x, f->nx), "fmi3SetContinuousStates");
        check(f->get_z(f->inst, z1, f->nz), "fmi3GetEventIndicators");
        for (j = 0; j < (int)f->nz; j++) {
            crossed |= signbit(z0[j]) != signbit(z1[j]);
            z0[j] = z1[j];
        }
        if (crossed || (k == substeps - 1 && f->next_defined
                        && t1 >= f->next_event - 1e-12 * fmax(1.0, fabs(t1)))) {
            event(f, t1);
            check(f->get_x(f->inst, x, f->nx), "fmi3GetContinuousStates");
            check(f->get_z(f->inst, z0, f->nz), "fmi3GetEventIndicators");
        }
    }
}

/* The command line's settings (defaults in options_default). */
typedef struct {
    const char *plant_dir, *ctl_dir, *out;
    double stop, h, tau_amp, tau_f, phi_amp, phi_f;
    int substeps;
} Options;

static const double two_pi = 6.283185307179586;

/* One key=value setting into o; 0 if the key is unknown (p.* and c.* are known: they
 * are parameters, set after loading). */
static int set_option(Options *o, const char *key, const char *value)
{
    if (!strcmp(key, "plant")) o->plant_dir = value;
    else if (!strcmp(key, "controller")) o->ctl_dir = value;
    else if (!strcmp(key, "out")) o->out = value;
    else if (!strcmp(key, "stop")) o->stop = atof(value);
    else if (!strcmp(key, "h")) o->h = atof(value);
    else if (!strcmp(key, "substeps")) o->substeps = atoi(value);
    else if (!strcmp(key, "tau_amp")) o->tau_amp = atof(value);
    else if (!strcmp(key, "tau_f")) o->tau_f = atof(value);
    else if (!strcmp(key, "phi_amp")) o->phi_amp = atof(value);
    else if (!strcmp(key, "phi_f")) o->phi_f = atof(value);
    else if (strncmp(key, "p.", 2) != 0 && strncmp(key, "c.", 2) != 0) {
        return 0;
    }
    return 1;
}

/* The key=value arguments into o; 0, or 2 (said) on bad usage. */
static int parse_options(int argc, char **argv, Options *o)
{
    int i;
    for (i = 1; i < argc; i++) {
        char *eq = strchr(argv[i], '=');
        if (eq == NULL) {
            fprintf(stderr, "bad argument %s (key=value expected)\n", argv[i]);
            return 2;
        }
        *eq = '\0';
        if (!set_option(o, argv[i], eq + 1)) {
            fprintf(stderr, "unknown key %s\n", argv[i]);
            return 2;
        }
        *eq = '=';
    }
    if (o->plant_dir == NULL || o->ctl_dir == NULL || o->substeps < 1 || !(o->h > 0.0)) {
        fprintf(stderr, "usage: fmi3_host plant=DIR controller=DIR [key=value ...]\n");
        return 2;
    }
    return 0;
}

/* The p.NAME=V and c.NAME=V arguments: parameters of the plant and the controller. */
static void set_params(int argc, char **argv, Fmu *plant, Fmu *ctl)
{
    int i;
    for (i = 1; i < argc; i++) {
        char *eq = strchr(argv[i], '=');
        if (!strncmp(argv[i], "p.", 2) || !strncmp(argv[i], "c.", 2)) {
            *eq = '\0';
            set_param(argv[i][0] == 'p' ? plant : ctl, argv[i] + 2, atof(eq + 1));
            *eq = '=';
        }
    }
}

/* One communication step from t: the controller, then the plant (Gauss-Seidel). */
static void loop_step(Fmu *plant, Fmu *ctl, const Options *o, double t)
{
    fmi3Boolean ev, term, early;
    double last;
    set_real(ctl, "tau_meas", get_real(plant, "tau_L_meas"));
    set_real(ctl, "phi_L_meas", get_real(plant, "phi_L"));
    set_real(ctl, "tau_ref", o->tau_amp * sin(two_pi * o->tau_f * t));
    check(ctl->do_step(ctl->inst, t, o->h, fmi3True, &ev, &term, &early, &last),
          "controller fmi3DoStep");
    set_real(plant, "omega_d", get_real(ctl, "omega_d"));
    set_real(plant, "phi_L_in", o->phi_amp * sin(two_pi * o->phi_f * t));
    if (plant->me) {
        me_step(plant, t, o->h, o->substeps);
    } else {
        check(plant->do_step(plant->inst, t, o->h, fmi3True, &ev, &term, &early, &last),
              "plant fmi3DoStep");
    }
}

/* The closed loop from 0 to the stop time, a CSV row at every communication point. */
static void run_loop(Fmu *plant, Fmu *ctl, const Options *o, FILE *csv)
{
    long n, steps;
    if (csv) {
        fprintf(csv, "time,plant.tau_L,plant.phi_A,plant.slack,controller.omega_d\n");
    }
    steps = lround(o->stop / o->h);
    for (n = 0; n <= steps; n++) {
        double t = n * o->h;
        if (csv) {
            fprintf(csv, "%.17g,%.17g,%.17g,%d,%.17g\n", t, get_real(plant, "tau_L"),
                    get_real(plant, "phi_A"), get_int(plant, "slack"),
                    get_real(ctl, "omega_d"));
        }
        if (n == steps) {
            break;
        }
        loop_step(plant, ctl, o, t);
    }
}

int main(int argc, char **argv)
{
    Options o = {NULL, NULL, NULL, 1.0, 1e-3, 0.033, 2.0, 0.0, 2.0, 10};
    Fmu *plant = calloc(1, sizeof(Fmu)), *ctl = calloc(1, sizeof(Fmu));
    FILE *csv = NULL;
    if (parse_options(argc, argv, &o) != 0) {
        return 2;
    }
    load(plant, o.plant_dir);
    load(ctl, o.ctl_dir);
    set_params(argc, argv, plant, ctl);
    if (o.out != NULL && (csv = fopen(o.out, "w")) == NULL) {
        die("cannot write %s", o.out);
    }
    start(ctl);
    start(plant);
    run_loop(plant, ctl, &o, csv);
    check(ctl->terminate(ctl->inst), "fmi3Terminate");
    check(plant->terminate(plant->inst), "fmi3Terminate");
    ctl->free_instance(ctl->inst);
    plant->free_instance(plant->inst);
    if (csv) {
        fclose(csv);
    }
    return 0;
}
