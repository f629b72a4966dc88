/*
 * sea_host.c - a minimal FMI 2.0 co-simulation host in C, with no Python in the
 * process: it loads the native SeaPlant and SeaController FMUs (and HumanArm
 * for the free handle), runs the closed loop at a fixed step and writes a CSV.
 *
 * Build:  cc -std=c99 -O2 -I<dir with fmi2Functions.h> sea_host.c -o sea_host -ldl -lm
 * win64:  x86_64-w64-mingw32-gcc -std=c99 -O2 -static-libgcc -I<dir> sea_host.c \
 *             -o sea_host.exe -lm        (runs on Windows, or under wine64)
 *
 * On Linux (and other POSIX systems) it loads binaries/linux64/<id>.so with dlopen;
 * built for Windows (_WIN32) it loads binaries/win64/<id>.dll with LoadLibrary.
 *
 * Usage:  sea_host plant=DIR controller=DIR [arm=DIR] [key=value ...]
 *
 *   DIR              an extracted FMU (modelDescription.xml, binaries/linux64/<id>.so
 *                    or, on Windows, binaries/win64/<id>.dll)
 *   stop=1.0 h=0.001 stop time and communication step [s]
 *   tau_ref=none|sine|chirp  tau_amp=0.033 tau_f0=2 tau_f1=5
 *                    torque reference: A sin(2 pi f0 t), or the chirp
 *                    A sin(2 pi (f0 t + (f1 - f0) t^2 / (2 stop)))
 *   phi_in=none|sine phi_amp=1 phi_f=2   prescribed handle angle phi_L_in [rad]
 *   p.NAME=V c.NAME=V a.NAME=V           set a parameter of plant, controller, arm
 *   out=FILE.csv     write the trajectory (columns below)
 *   bench=N          timing mode: run the loop N times, print closed-loop steps/s
 *   mode=run         the closed loop (default)
 *   mode=state       FMU state round trip: run to stop/2, save both FMUs' states
 *                    (fmi2GetFMUstate, and serialised), run to stop; restore the
 *                    saved states and run the second half again; deserialise them
 *                    into fresh instances and run it a third time: the three
 *                    second halves must be bit-identical (exit 1 otherwise)
 *   mode=hostile     calls out of order, NULL and foreign arguments, freed and
 *                    garbage states, bad serialised data, out-of-range inputs and
 *                    parameters: each must return its expected status (printed,
 *                    "ok ..." or "FAIL ..."; exit 1 on any FAIL). Needs arm=DIR.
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
#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#include <time.h>
#endif
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "xml_attribute.h"

/* ------------------------------------------------------------------ platform */

#ifdef _WIN32
#define PLATFORM_FOLDER "win64"
#define LIBRARY_SUFFIX ".dll"

/* LoadLibrary wants an absolute path with backslashes to load exactly that file. */
static void *library_open(const char *path, char *why, size_t size)
{
    char native[4400], full[4400];
    size_t i;
    HMODULE lib;
    DWORD n;
    snprintf(native, sizeof native, "%s", path);
    for (i = 0; native[i] != '\0'; i++) {
        if (native[i] == '/') {
            native[i] = '\\';
        }
    }
    n = GetFullPathNameA(native, (DWORD)sizeof full, full, NULL);
    if (n == 0 || n >= sizeof full) {
        snprintf(why, size, "GetFullPathName failed (error %lu)", (unsigned long)GetLastError());
        return NULL;
    }
    lib = LoadLibraryExA(full, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
    if (lib == NULL) {
        snprintf(why, size, "LoadLibrary(%s) failed (error %lu)", full,
                 (unsigned long)GetLastError());
    }
    return (void *)lib;
}

static void *library_symbol(void *lib, const char *name)
{
    FARPROC f = GetProcAddress((HMODULE)lib, name);
    void *p;
    memcpy(&p, &f, sizeof p);  /* a function pointer as void *, without a cast warning */
    return p;
}

static void library_close(void *lib)
{
    FreeLibrary((HMODULE)lib);
}

static double seconds_now(void)
{
    LARGE_INTEGER count, frequency;
    QueryPerformanceCounter(&count);
    QueryPerformanceFrequency(&frequency);
    return (double)count.QuadPart / (double)frequency.QuadPart;
}
#else
#define PLATFORM_FOLDER "linux64"
#define LIBRARY_SUFFIX ".so"

static void *library_open(const char *path, char *why, size_t size)
{
    /* RTLD_LOCAL: every FMU resolves its own fmi2* symbols */
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (lib == NULL) {
        snprintf(why, size, "%s", dlerror());
    }
    return lib;
}

static void *library_symbol(void *lib, const char *name)
{
    return dlsym(lib, name);
}

static void library_close(void *lib)
{
    dlclose(lib);
}

static double seconds_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}
#endif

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
    fmi2ResetTYPE *reset;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
    fmi2SerializedFMUstateSizeTYPE *state_size;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    fmi2GetIntegerTYPE *get_integer;
    fmi2GetRealStatusTYPE *get_real_status;
    fmi2CancelStepTYPE *cancel_step;
    fmi2GetDirectionalDerivativeTYPE *directional_derivative;
    fmi2SetDebugLoggingTYPE *set_debug_logging;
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
    void *f = library_symbol(fmu->lib, name);
    if (f == NULL) {
        die("%s: missing %s", fmu->label, name);
    }
    return f;
}

static void load(Fmu *fmu, const char *label, const char *dir)
{
    char identifier[128], path[4400], why[4600];
    memset(fmu, 0, sizeof *fmu);
    fmu->label = label;
    read_description(fmu, dir, identifier, sizeof identifier);
    snprintf(path, sizeof path, "%s/binaries/" PLATFORM_FOLDER "/%s" LIBRARY_SUFFIX, dir,
             identifier);
    fmu->lib = library_open(path, why, sizeof why);
    if (fmu->lib == NULL) {
        die("cannot load %s: %s", path, why);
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
    fmu->reset = (fmi2ResetTYPE *)symbol(fmu, "fmi2Reset");
    fmu->get_state = (fmi2GetFMUstateTYPE *)symbol(fmu, "fmi2GetFMUstate");
    fmu->set_state = (fmi2SetFMUstateTYPE *)symbol(fmu, "fmi2SetFMUstate");
    fmu->free_state = (fmi2FreeFMUstateTYPE *)symbol(fmu, "fmi2FreeFMUstate");
    fmu->state_size = (fmi2SerializedFMUstateSizeTYPE *)symbol(fmu,
                                                               "fmi2SerializedFMUstateSize");
    fmu->serialize = (fmi2SerializeFMUstateTYPE *)symbol(fmu, "fmi2SerializeFMUstate");
    fmu->deserialize = (fmi2DeSerializeFMUstateTYPE *)symbol(fmu, "fmi2DeSerializeFMUstate");
    fmu->get_integer = (fmi2GetIntegerTYPE *)symbol(fmu, "fmi2GetInteger");
    fmu->get_real_status = (fmi2GetRealStatusTYPE *)symbol(fmu, "fmi2GetRealStatus");
    fmu->cancel_step = (fmi2CancelStepTYPE *)symbol(fmu, "fmi2CancelStep");
    fmu->directional_derivative = (fmi2GetDirectionalDerivativeTYPE *)symbol(
        fmu, "fmi2GetDirectionalDerivative");
    fmu->set_debug_logging = (fmi2SetDebugLoggingTYPE *)symbol(fmu, "fmi2SetDebugLogging");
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
#define N_COLUMNS (1 + N_PLANT_OUT + 2)
static const char *PLANT_OUT[N_PLANT_OUT] = {"tau_L", "tau_L_meas", "phi_A", "omega_A",
                                             "phi_L", "omega_L", "omega_cmd"};

/* The closed loop: instances, value references and the signals between them. */
typedef struct {
    Fmu *plant, *ctrl, *arm;
    double stop, h;
    fmi2ValueReference p_out[N_PLANT_OUT], c_in[4], c_out[2], p_in[3], a_in[2], a_out[1];
    double y[N_PLANT_OUT], u[2], tau_h;
} Loop;

/* The signals the host holds, read back from the FMUs (after a state was restored). */
static void read_signals(Loop *L, double t)
{
    check(L->plant, L->plant->get_real(L->plant->c, L->p_out, N_PLANT_OUT, L->y),
          "fmi2GetReal", t);
    check(L->ctrl, L->ctrl->get_real(L->ctrl->c, L->c_out, 2, L->u), "fmi2GetReal", t);
}

static void loop_setup(Loop *L, Fmu *plant, Fmu *ctrl, Fmu *arm)
{
    int i;
    memset(L, 0, sizeof *L);
    L->plant = plant;
    L->ctrl = ctrl;
    L->arm = arm;
    L->stop = number("stop", 1.0);
    L->h = number("h", 1e-3);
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
        L->p_out[i] = vr_of(plant, PLANT_OUT[i]);
    }
    L->c_in[0] = vr_of(ctrl, "tau_ref");
    L->c_in[1] = vr_of(ctrl, "phi_L_ref");
    L->c_in[2] = vr_of(ctrl, "tau_meas");
    L->c_in[3] = vr_of(ctrl, "phi_L_meas");
    L->c_out[0] = vr_of(ctrl, "omega_d");
    L->c_out[1] = vr_of(ctrl, "tau_d");
    L->p_in[0] = vr_of(plant, "omega_d");
    L->p_in[1] = vr_of(plant, "phi_L_in");
    L->p_in[2] = vr_of(plant, "tau_h");
    if (arm) {
        L->a_in[0] = vr_of(arm, "phi_L");
        L->a_in[1] = vr_of(arm, "omega_L");
        L->a_out[0] = vr_of(arm, "tau_h");
    }
    read_signals(L, 0.0);
}

static void write_row(FILE *csv, const double *row)
{
    int i;
    fprintf(csv, "%.17g", row[0]);
    for (i = 1; i < N_COLUMNS; i++) {
        fprintf(csv, ",%.17g", row[i]);
    }
    fprintf(csv, "\n");
}

/* Steps n0 .. n1-1; each step's row (time, plant outputs, controller outputs) goes to
 * csv and/or rows[(n - n0) * N_COLUMNS ...] when they are not NULL. */
static void loop_steps(Loop *L, long n0, long n1, FILE *csv, double *rows)
{
    const char *tau_kind = option("tau_ref", "none"), *phi_kind = option("phi_in", "none");
    double tau_amp = number("tau_amp", 0.033), tau_f0 = number("tau_f0", 2.0);
    double tau_f1 = number("tau_f1", 5.0), phi_amp = number("phi_amp", 1.0);
    double phi_f = number("phi_f", 2.0), h = L->h;
    const double pi = 3.141592653589793;
    double cin[4], pin[3], ain[2], row[N_COLUMNS];
    Fmu *plant = L->plant, *ctrl = L->ctrl, *arm = L->arm;
    long n;
    int i;
    for (n = n0; n < n1; n++) {
        double t = (double)n * h;  /* t0 + n h, never t += h */
        if (arm) {
            ain[0] = L->y[4];
            ain[1] = L->y[5];
            check(arm, arm->set_real(arm->c, L->a_in, 2, ain), "fmi2SetReal", t);
            check(arm, arm->get_real(arm->c, L->a_out, 1, &L->tau_h), "fmi2GetReal", t);
        }
        cin[0] = tau_reference(tau_kind, t, L->stop, tau_amp, tau_f0, tau_f1);
        cin[1] = 0.0;
        cin[2] = L->y[1];
        cin[3] = L->y[4];
        check(ctrl, ctrl->set_real(ctrl->c, L->c_in, 4, cin), "fmi2SetReal", t);
        check(ctrl, ctrl->do_step(ctrl->c, t, h, fmi2True), "fmi2DoStep", t);
        check(ctrl, ctrl->get_real(ctrl->c, L->c_out, 2, L->u), "fmi2GetReal", t);
        pin[0] = L->u[0];
        pin[1] = strcmp(phi_kind, "sine") == 0 ? phi_amp * sin(2.0 * pi * phi_f * t) : 0.0;
        pin[2] = L->tau_h;
        check(plant, plant->set_real(plant->c, L->p_in, 3, pin), "fmi2SetReal", t);
        check(plant, plant->do_step(plant->c, t, h, fmi2True), "fmi2DoStep", t);
        if (arm) {
            check(arm, arm->do_step(arm->c, t, h, fmi2True), "fmi2DoStep", t);
        }
        check(plant, plant->get_real(plant->c, L->p_out, N_PLANT_OUT, L->y), "fmi2GetReal", t);
        row[0] = (double)(n + 1) * h;
        for (i = 0; i < N_PLANT_OUT; i++) {
            row[1 + i] = L->y[i];
        }
        row[1 + N_PLANT_OUT] = L->u[0];
        row[2 + N_PLANT_OUT] = L->u[1];
        if (csv) {
            write_row(csv, row);
        }
        if (rows) {
            memcpy(rows + (n - n0) * N_COLUMNS, row, sizeof row);
        }
    }
}

static void loop_free(Loop *L)
{
    Fmu *fmus[3];
    int i;
    fmus[0] = L->plant;
    fmus[1] = L->ctrl;
    fmus[2] = L->arm;
    for (i = 0; i < 3; i++) {
        if (fmus[i]) {
            check(fmus[i], fmus[i]->terminate(fmus[i]->c), "fmi2Terminate", L->stop);
            fmus[i]->free_instance(fmus[i]->c);
            fmus[i]->c = NULL;
        }
    }
}

static long run(Fmu *plant, Fmu *ctrl, Fmu *arm, FILE *csv)
{
    Loop L;
    long n_steps;
    double row[N_COLUMNS];
    int i;
    loop_setup(&L, plant, ctrl, arm);
    n_steps = lround(L.stop / L.h);
    if (csv) {
        fprintf(csv, "time,plant.tau_L,plant.tau_L_meas,plant.phi_A,plant.omega_A,plant.phi_L,"
                "plant.omega_L,plant.omega_cmd,controller.omega_d,controller.tau_d\n");
        row[0] = 0.0;
        for (i = 0; i < N_PLANT_OUT; i++) {
            row[1 + i] = L.y[i];
        }
        row[1 + N_PLANT_OUT] = 0.0;
        row[2 + N_PLANT_OUT] = 0.0;
        write_row(csv, row);
    }
    loop_steps(&L, 0, n_steps, csv, NULL);
    loop_free(&L);
    return n_steps;
}

/* ------------------------------------------------------------------ mode=state */

/* Save fmu's state (in memory) and its serialised bytes. */
static void save_state(Fmu *fmu, fmi2FMUstate *state, fmi2Byte **blob, size_t *size)
{
    *state = NULL;
    check(fmu, fmu->get_state(fmu->c, state), "fmi2GetFMUstate", 0.0);
    check(fmu, fmu->state_size(fmu->c, *state, size), "fmi2SerializedFMUstateSize", 0.0);
    *blob = (fmi2Byte *)malloc(*size);
    if (*blob == NULL) {
        die("out of memory");
    }
    check(fmu, fmu->serialize(fmu->c, *state, *blob, *size), "fmi2SerializeFMUstate", 0.0);
}

/* Restore `blob` into fmu's (fresh) instance through fmi2DeSerializeFMUstate. */
static void load_blob(Fmu *fmu, const fmi2Byte *blob, size_t size)
{
    fmi2FMUstate state = NULL;
    check(fmu, fmu->deserialize(fmu->c, blob, size, &state), "fmi2DeSerializeFMUstate", 0.0);
    check(fmu, fmu->set_state(fmu->c, state), "fmi2SetFMUstate", 0.0);
    check(fmu, fmu->free_state(fmu->c, &state), "fmi2FreeFMUstate", 0.0);
}

/* save_state for each of the three FMUs that is there. */
static void save_states(Fmu *fmus[3], fmi2FMUstate states[3], fmi2Byte *blobs[3],
                        size_t sizes[3])
{
    int i;
    for (i = 0; i < 3; i++) {
        if (fmus[i]) {
            save_state(fmus[i], &states[i], &blobs[i], &sizes[i]);
        }
    }
}

/* Roll each FMU that is there back to its saved state, in the same instance. */
static void roll_back(Fmu *fmus[3], fmi2FMUstate states[3])
{
    int i;
    for (i = 0; i < 3; i++) {
        if (fmus[i]) {
            check(fmus[i], fmus[i]->set_state(fmus[i]->c, states[i]), "fmi2SetFMUstate", 0.0);
        }
    }
}

/* Free each saved state. */
static void free_states(Fmu *fmus[3], fmi2FMUstate states[3])
{
    int i;
    for (i = 0; i < 3; i++) {
        if (fmus[i]) {
            check(fmus[i], fmus[i]->free_state(fmus[i]->c, &states[i]), "fmi2FreeFMUstate",
                  0.0);
        }
    }
}

/* load_blob into each FMU that is there (fresh instances), then free the bytes. */
static void load_blobs(Fmu *fmus[3], fmi2Byte *blobs[3], const size_t sizes[3])
{
    int i;
    for (i = 0; i < 3; i++) {
        if (fmus[i]) {
            load_blob(fmus[i], blobs[i], sizes[i]);
            free(blobs[i]);
        }
    }
}

static int state_round_trip(Fmu *plant, Fmu *ctrl, Fmu *arm)
{
    Fmu *fmus[3];
    fmi2FMUstate states[3] = {NULL, NULL, NULL};
    fmi2Byte *blobs[3] = {NULL, NULL, NULL};
    size_t sizes[3] = {0, 0, 0};
    Loop L;
    long n_steps, half;
    double *first, *again, *fresh;
    int same_again, same_fresh;
    fmus[0] = plant;
    fmus[1] = ctrl;
    fmus[2] = arm;
    loop_setup(&L, plant, ctrl, arm);
    n_steps = lround(L.stop / L.h);
    half = n_steps / 2;
    first = (double *)calloc((size_t)(n_steps - half) * N_COLUMNS, sizeof(double));
    again = (double *)calloc((size_t)(n_steps - half) * N_COLUMNS, sizeof(double));
    fresh = (double *)calloc((size_t)(n_steps - half) * N_COLUMNS, sizeof(double));
    if (!first || !again || !fresh) {
        die("out of memory");
    }
    loop_steps(&L, 0, half, NULL, NULL);
    save_states(fmus, states, blobs, sizes);
    loop_steps(&L, half, n_steps, NULL, first);
    roll_back(fmus, states);
    read_signals(&L, (double)half * L.h);
    loop_steps(&L, half, n_steps, NULL, again);
    free_states(fmus, states);
    loop_free(&L);
    loop_setup(&L, plant, ctrl, arm);      /* fresh instances, deserialised states */
    load_blobs(fmus, blobs, sizes);
    read_signals(&L, (double)half * L.h);
    loop_steps(&L, half, n_steps, NULL, fresh);
    loop_free(&L);
    same_again = memcmp(first, again, (size_t)(n_steps - half) * N_COLUMNS * sizeof(double));
    same_fresh = memcmp(first, fresh, (size_t)(n_steps - half) * N_COLUMNS * sizeof(double));
    printf("state round trip over %ld steps from step %ld: rolled back %s, deserialised %s\n",
           n_steps - half, half, same_again == 0 ? "identical" : "DIFFERENT",
           same_fresh == 0 ? "identical" : "DIFFERENT");
    free(first);
    free(again);
    free(fresh);
    return same_again == 0 && same_fresh == 0 ? 0 : 1;
}

/* ------------------------------------------------------------------ mode=hostile */

static int failures;

static void expect(const char *what, int status, int expected)
{
    if (status == expected) {
        printf("ok %s\n", what);
    } else {
        printf("FAIL %s: status %d, expected %d\n", what, status, expected);
        failures++;
    }
}

static void expect_true(const char *what, int ok)
{
    expect(what, ok ? 0 : 1, 0);
}

/* A fresh instance of fmu (parameters p.*, c.*, a.* not applied). */
static fmi2Component fresh_instance(Fmu *fmu)
{
    fmi2Component c = fmu->instantiate(fmu->label, fmi2CoSimulation, fmu->guid, fmu->resources,
                                       &CALLBACKS, fmi2False, fmi2True);
    if (c == NULL) {
        die("%s: fmi2Instantiate failed", fmu->label);
    }
    return c;
}

/* A fresh instance in step mode, with the Real parameter `name` set to `value` if name. */
static fmi2Component ready_instance(Fmu *fmu, const char *name, double value, int *status)
{
    fmi2Component c = fresh_instance(fmu);
    int st[4] = {fmi2OK, fmi2OK, fmi2OK, fmi2OK}, i, worst = fmi2OK;
    if (name != NULL) {
        fmi2ValueReference vr = vr_of(fmu, name);
        st[0] = fmu->set_real(c, &vr, 1, &value);
    }
    st[1] = fmu->setup_experiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    st[2] = fmu->enter_init(c);
    st[3] = fmu->exit_init(c);
    for (i = 0; i < 4; i++) {
        worst = st[i] > worst ? st[i] : worst;
    }
    if (status != NULL) {
        *status = worst;
    }
    return c;
}

static fmi2Status set1(Fmu *fmu, fmi2Component c, const char *name, double value)
{
    fmi2ValueReference vr = vr_of(fmu, name);
    return fmu->set_real(c, &vr, 1, &value);
}

static uint64_t fnv1a(const unsigned char *p, size_t n)
{
    uint64_t h = 14695981039346656037ULL;
    size_t i;
    for (i = 0; i < n; i++) {
        h = (h ^ p[i]) * 1099511628211ULL;
    }
    return h;
}

/* Serialised layout (core/fmu_core.c): 96-byte header (checksum at 88), then InstanceState:
 * int phase (padded to 8), t0, t_base, h, n, value[] at 40. */
#define SERIAL_HEADER 96
#define SERIAL_CHECKSUM 88
#define PAYLOAD_VALUE 40

static void reseal(fmi2Byte *blob, size_t size)
{
    uint64_t sum = fnv1a((const unsigned char *)blob + SERIAL_HEADER, size - SERIAL_HEADER);
    memcpy(blob + SERIAL_CHECKSUM, &sum, 8);
}

static int hostile(Fmu *plant, Fmu *ctrl, Fmu *arm)
{
    fmi2Component p, q, a, k;
    fmi2FMUstate s = NULL, s2 = NULL, sa = NULL, sc = NULL;
    fmi2ValueReference vr_bad = 9999, vr_tau = vr_of(plant, "tau_L");
    fmi2Byte *blob, *other, *tampered;
    size_t size = 0, osize = 0;
    double x = 0.0, garbage[64];
    fmi2Integer ix = 0;
    int st;
    const char *wrong = "{00000000-0000-0000-0000-000000000000}";
    memset(garbage, 0xAB, sizeof garbage);

    /* instantiation */
    expect_true("instantiate: wrong GUID gives NULL",
                plant->instantiate("g", fmi2CoSimulation, wrong, plant->resources, &CALLBACKS,
                                   fmi2False, fmi2True) == NULL);
    expect_true("instantiate: NULL GUID gives NULL",
                plant->instantiate("g", fmi2CoSimulation, NULL, plant->resources, &CALLBACKS,
                                   fmi2False, fmi2True) == NULL);
    expect_true("instantiate: NULL callbacks give NULL",
                plant->instantiate("g", fmi2CoSimulation, plant->guid, plant->resources, NULL,
                                   fmi2False, fmi2True) == NULL);
    expect_true("instantiate: NULL instance name gives NULL",
                plant->instantiate(NULL, fmi2CoSimulation, plant->guid, plant->resources,
                                   &CALLBACKS, fmi2False, fmi2True) == NULL);
    expect_true("instantiate: model exchange gives NULL",
                plant->instantiate("g", fmi2ModelExchange, plant->guid, plant->resources,
                                   &CALLBACKS, fmi2False, fmi2True) == NULL);

    /* a NULL component */
    expect("NULL component: fmi2DoStep", plant->do_step(NULL, 0.0, 1e-3, fmi2True), fmi2Error);
    expect("NULL component: fmi2GetReal", plant->get_real(NULL, &vr_tau, 1, &x), fmi2Error);
    expect("NULL component: fmi2SetReal", plant->set_real(NULL, &vr_tau, 1, &x), fmi2Error);
    expect("NULL component: fmi2GetFMUstate", plant->get_state(NULL, &s), fmi2Error);
    expect("NULL component: fmi2Terminate", plant->terminate(NULL), fmi2Error);
    expect("NULL component: fmi2Reset", plant->reset(NULL), fmi2Error);
    plant->free_instance(NULL);
    expect_true("NULL component: fmi2FreeInstance returns", 1);

    /* calls out of order */
    p = fresh_instance(plant);
    expect("instantiated: fmi2DoStep", plant->do_step(p, 0.0, 1e-3, fmi2True), fmi2Error);
    expect("error state: fmi2SetReal", set1(plant, p, "omega_d", 1.0), fmi2Error);
    expect("error state: fmi2Reset", plant->reset(p), fmi2OK);
    expect("instantiated: fmi2ExitInitializationMode", plant->exit_init(p), fmi2Error);
    expect("error state: fmi2Reset", plant->reset(p), fmi2OK);
    expect("instantiated: fmi2GetReal", plant->get_real(p, &vr_tau, 1, &x), fmi2Error);
    expect("error state: fmi2GetReal (diagnostics allowed)",
           plant->get_real(p, &vr_tau, 1, &x), fmi2OK);
    expect("error state: fmi2Reset", plant->reset(p), fmi2OK);
    expect("instantiated: fmi2Terminate", plant->terminate(p), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, &st);
    expect("step mode: initialised", st, fmi2OK);
    expect("step mode: fmi2SetupExperiment", plant->setup_experiment(p, fmi2False, 0.0, 0.0,
                                                                      fmi2False, 0.0),
           fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("step mode: fmi2EnterInitializationMode", plant->enter_init(p), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("step mode: fmi2Terminate", plant->terminate(p), fmi2OK);
    expect("terminated: fmi2Terminate again", plant->terminate(p), fmi2Error);
    expect("error state: fmi2DoStep", plant->do_step(p, 0.0, 1e-3, fmi2True), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("step mode: fmi2Terminate", plant->terminate(p), fmi2OK);
    expect("terminated: fmi2DoStep", plant->do_step(p, 0.0, 1e-3, fmi2True), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("step mode: fmi2CancelStep", plant->cancel_step(p), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("step mode: fmi2GetDirectionalDerivative",
           plant->directional_derivative(p, &vr_tau, 1, &vr_tau, 1, &x, &x), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("step mode: fmi2GetRealStatus(fmi2LastSuccessfulTime)",
           plant->get_real_status(p, fmi2LastSuccessfulTime, &x), fmi2OK);
    expect("step mode: fmi2GetRealStatus(NULL value)",
           plant->get_real_status(p, fmi2LastSuccessfulTime, NULL), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    {
        fmi2String bogus[1] = {"noSuchCategory"};
        expect("fmi2SetDebugLogging: unknown category",
               plant->set_debug_logging(p, fmi2True, 1, bogus), fmi2Error);
    }
    plant->free_instance(p);

    /* arguments */
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2GetReal: nvr 0 with NULL arrays", plant->get_real(p, NULL, 0, NULL), fmi2OK);
    expect("fmi2GetReal: unknown value reference", plant->get_real(p, &vr_bad, 1, &x),
           fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2GetReal: NULL vr array", plant->get_real(p, NULL, 1, &x), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2GetReal: NULL value array", plant->get_real(p, &vr_tau, 1, NULL), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2GetInteger: a Real variable", plant->get_integer(p, &vr_tau, 1, &ix),
           fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2SetReal: fixed parameter K_s while stepping", set1(plant, p, "K_s", 0.05),
           fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2SetReal: an output", set1(plant, p, "tau_L", 1.0), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    a = ready_instance(arm, NULL, 0.0, NULL);
    expect("fmi2DoStep: HumanArm's component into SeaPlant", plant->do_step(a, 0.0, 1e-3,
                                                                           fmi2True),
           fmi2Error);
    expect("fmi2DoStep: the arm itself still steps", arm->do_step(a, 0.0, 1e-3, fmi2True),
           fmi2OK);

    /* FMU states */
    expect("fmi2SetFMUstate: NULL", plant->set_state(p, NULL), fmi2Error);
    plant->reset(p);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2GetFMUstate (arm)", arm->get_state(a, &sa), fmi2OK);
    expect("fmi2SetFMUstate: HumanArm's state into SeaPlant", plant->set_state(p, sa),
           fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2SetFMUstate: a garbage pointer", plant->set_state(p, garbage), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    q = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2GetFMUstate (other instance)", plant->get_state(q, &s2), fmi2OK);
    expect("fmi2SetFMUstate: another instance's state", plant->set_state(p, s2), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2GetFMUstate", plant->get_state(p, &s), fmi2OK);
    {
        fmi2FMUstate dangling = s, again = s;
        expect("fmi2FreeFMUstate", plant->free_state(p, &s), fmi2OK);
        expect_true("fmi2FreeFMUstate sets the state to NULL", s == NULL);
        expect("fmi2FreeFMUstate: a NULL state is ignored", plant->free_state(p, &s), fmi2OK);
        expect("fmi2SetFMUstate: a freed state", plant->set_state(p, dangling), fmi2Error);
        plant->reset(p);
        expect("fmi2FreeFMUstate: freed twice", plant->free_state(p, &again), fmi2Error);
    }
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    {
        fmi2FMUstate foreign = garbage;
        expect("fmi2GetFMUstate: into a foreign non-NULL pointer",
               plant->get_state(p, &foreign), fmi2Error);
    }
    plant->free_instance(p);

    /* serialised states */
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2GetFMUstate", plant->get_state(p, &s), fmi2OK);
    expect("fmi2SerializedFMUstateSize", plant->state_size(p, s, &size), fmi2OK);
    expect("fmi2SerializedFMUstateSize: NULL size", plant->state_size(p, s, NULL), fmi2Error);
    plant->reset(p);
    blob = (fmi2Byte *)malloc(size);
    tampered = (fmi2Byte *)malloc(size);
    if (blob == NULL || tampered == NULL) {
        die("out of memory");
    }
    p = (plant->free_instance(p), ready_instance(plant, NULL, 0.0, NULL));
    s = NULL;
    expect("fmi2GetFMUstate", plant->get_state(p, &s), fmi2OK);
    expect("fmi2SerializeFMUstate: NULL buffer", plant->serialize(p, s, NULL, size), fmi2Error);
    plant->reset(p);
    expect("fmi2SerializeFMUstate: buffer too small", plant->serialize(p, s, blob, size - 1),
           fmi2Error);
    plant->reset(p);
    expect("fmi2SerializeFMUstate: NULL state", plant->serialize(p, NULL, blob, size),
           fmi2Error);
    plant->reset(p);
    expect("fmi2SerializeFMUstate", plant->serialize(p, s, blob, size), fmi2OK);
    s2 = NULL;
    expect("fmi2DeSerializeFMUstate: garbage bytes",
           plant->deserialize(p, (const fmi2Byte *)garbage, sizeof garbage, &s2), fmi2Error);
    plant->reset(p);
    expect("fmi2DeSerializeFMUstate: truncated", plant->deserialize(p, blob, size - 1, &s2),
           fmi2Error);
    plant->reset(p);
    expect("fmi2DeSerializeFMUstate: NULL data", plant->deserialize(p, NULL, size, &s2),
           fmi2Error);
    plant->reset(p);
    memcpy(tampered, blob, size);
    tampered[size - 3] ^= 0x5A;
    expect("fmi2DeSerializeFMUstate: one byte changed (checksum)",
           plant->deserialize(p, tampered, size, &s2), fmi2Error);
    plant->reset(p);
    memcpy(tampered, blob, size);
    tampered[SERIAL_HEADER] = 99;  /* the phase code */
    reseal(tampered, size);
    expect("fmi2DeSerializeFMUstate: resealed, phase code 99",
           plant->deserialize(p, tampered, size, &s2), fmi2Error);
    plant->reset(p);
    {
        double big = 1e300;
        memcpy(tampered, blob, size);
        memcpy(tampered + SERIAL_HEADER + PAYLOAD_VALUE + 8 * vr_of(plant, "load_mode"), &big,
               8);
        reseal(tampered, size);
        expect("fmi2DeSerializeFMUstate: resealed, Integer load_mode = 1e300",
               plant->deserialize(p, tampered, size, &s2), fmi2Error);
        plant->reset(p);
        big = 1e6;
        memcpy(tampered, blob, size);
        memcpy(tampered + SERIAL_HEADER + PAYLOAD_VALUE + 8 * vr_of(plant, "K_s"), &big, 8);
        reseal(tampered, size);
        expect("fmi2DeSerializeFMUstate: resealed, K_s = 1e6 (beyond the substep limit)",
               plant->deserialize(p, tampered, size, &s2), fmi2Error);
        plant->reset(p);
    }
    expect("fmi2GetFMUstate (arm, again)", arm->get_state(a, &sa), fmi2OK);
    expect("fmi2SerializedFMUstateSize (arm)", arm->state_size(a, sa, &osize), fmi2OK);
    other = (fmi2Byte *)malloc(osize);
    if (other == NULL) {
        die("out of memory");
    }
    expect("fmi2SerializeFMUstate (arm)", arm->serialize(a, sa, other, osize), fmi2OK);
    expect("fmi2DeSerializeFMUstate: HumanArm's bytes into SeaPlant",
           plant->deserialize(p, other, osize, &s2), fmi2Error);
    plant->reset(p);
    expect("fmi2DeSerializeFMUstate: its own bytes", plant->deserialize(p, blob, size, &s2),
           fmi2OK);
    expect("fmi2SetFMUstate: the deserialised state", plant->set_state(p, s2), fmi2OK);
    expect("fmi2FreeFMUstate", plant->free_state(p, &s2), fmi2OK);
    plant->free_instance(p);  /* frees the state s it still owns */
    plant->free_instance(q);  /* and s2 of q's */
    free(blob);
    free(tampered);
    free(other);

    /* out-of-range parameters and inputs */
    p = ready_instance(plant, "K_s", 1.0e6, &st);
    expect("SeaPlant K_s = 1e6: fmi2ExitInitializationMode", st, fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, "J_A", 1.0e-15, &st);
    expect("SeaPlant J_A = 1e-15: fmi2ExitInitializationMode", st, fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, "max_substep", 1.0e-12, &st);
    expect("SeaPlant max_substep = 1e-12: initialised", st, fmi2OK);
    expect("SeaPlant max_substep = 1e-12: fmi2DoStep (too many substeps)",
           plant->do_step(p, 0.0, 1e-3, fmi2True), fmi2Error);
    plant->free_instance(p);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("SeaPlant: a 1e4 s step (too many substeps)", plant->do_step(p, 0.0, 1e4, fmi2True),
           fmi2Error);
    plant->free_instance(p);
    p = fresh_instance(plant);
    {
        fmi2ValueReference vr = vr_of(plant, "load_mode");
        fmi2Integer one = 1;
        double out[N_PLANT_OUT];
        fmi2ValueReference outs[N_PLANT_OUT];
        int i, finite = 1;
        plant->set_integer(p, &vr, 1, &one);
        plant->setup_experiment(p, fmi2False, 0.0, 0.0, fmi2False, 0.0);
        plant->enter_init(p);
        expect("SeaPlant load_mode 1: initialised", plant->exit_init(p), fmi2OK);
        expect("SeaPlant: phi_L_in = 1e308 is set", set1(plant, p, "phi_L_in", 1e308), fmi2OK);
        expect("SeaPlant: phi_L_in = 1e308, fmi2DoStep", plant->do_step(p, 0.0, 1e-3, fmi2True),
               fmi2Error);
        for (i = 0; i < N_PLANT_OUT; i++) {
            outs[i] = vr_of(plant, PLANT_OUT[i]);
        }
        expect("SeaPlant: outputs after the refused step",
               plant->get_real(p, outs, N_PLANT_OUT, out), fmi2OK);
        for (i = 0; i < N_PLANT_OUT; i++) {
            finite &= isfinite(out[i]) != 0;
        }
        expect_true("SeaPlant: outputs after the refused step are finite", finite);
    }
    expect("SeaPlant: fmi2Reset after the error", plant->reset(p), fmi2OK);
    plant->setup_experiment(p, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    plant->enter_init(p);
    expect("SeaPlant: initialised again", plant->exit_init(p), fmi2OK);
    expect("SeaPlant: steps again", plant->do_step(p, 0.0, 1e-3, fmi2True), fmi2OK);
    plant->free_instance(p);

    /* the controller: multi-rate and out-of-range inputs */
    k = ready_instance(ctrl, NULL, 0.0, NULL);
    expect("SeaController: a 10 ms step (10 samples)", ctrl->do_step(k, 0.0, 0.01, fmi2True),
           fmi2OK);
    expect("SeaController: then a 2 ms step", ctrl->do_step(k, 0.01, 0.002, fmi2True), fmi2OK);
    expect("SeaController: then a 1 ms step", ctrl->do_step(k, 0.012, 0.001, fmi2True), fmi2OK);
    expect("SeaController: a 1.5 ms step", ctrl->do_step(k, 0.013, 0.0015, fmi2True),
           fmi2Error);
    ctrl->free_instance(k);
    k = ready_instance(ctrl, NULL, 0.0, NULL);
    expect("SeaController: a 0.5 ms step", ctrl->do_step(k, 0.0, 0.0005, fmi2True), fmi2Error);
    ctrl->free_instance(k);
    k = ready_instance(ctrl, NULL, 0.0, NULL);
    expect("SeaController: a step of 200001 samples",
           ctrl->do_step(k, 0.0, 200.001, fmi2True), fmi2Error);
    ctrl->free_instance(k);
    k = ready_instance(ctrl, NULL, 0.0, NULL);
    expect("fmi2GetFMUstate (controller)", ctrl->get_state(k, &sc), fmi2OK);
    p = ready_instance(plant, NULL, 0.0, NULL);
    expect("fmi2SetFMUstate: SeaController's state into SeaPlant", plant->set_state(p, sc),
           fmi2Error);
    plant->free_instance(p);
    set1(ctrl, k, "tau_meas", 1e308);
    expect("SeaController: tau_meas = 1e308", ctrl->do_step(k, 0.0, 0.001, fmi2True),
           fmi2Error);
    expect("SeaController: restore the saved state", ctrl->set_state(k, sc), fmi2OK);
    set1(ctrl, k, "tau_meas", 1e100);
    expect("SeaController: tau_meas = 1e100", ctrl->do_step(k, 0.0, 0.001, fmi2True),
           fmi2Error);
    expect("SeaController: restore the saved state", ctrl->set_state(k, sc), fmi2OK);
    set1(ctrl, k, "tau_meas", 0.01);
    expect("SeaController: steps on", ctrl->do_step(k, 0.0, 0.001, fmi2True), fmi2OK);
    {
        fmi2ValueReference vr = vr_of(ctrl, "omega_d");
        expect("SeaController: omega_d", ctrl->get_real(k, &vr, 1, &x), fmi2OK);
        expect_true("SeaController: omega_d is finite and not latched", isfinite(x)
                    && fabs(x) < 50.0);
    }
    ctrl->free_instance(k);  /* frees sc */
    arm->free_instance(a);   /* frees sa */
    printf("%d failures\n", failures);
    return failures ? 1 : 0;
}

/* ------------------------------------------------------------------ main */

/* The key=value arguments into args_key/args_value; 0, or 2 (said) on a malformed one. */
static int parse_args(int argc, char **argv)
{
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
    return 0;
}

/* mode=run bench=N: N closed-loop runs, their steps per second. */
static int bench_runs(long repeats, Fmu *plant, Fmu *ctrl, Fmu *arm)
{
    long total = 0, r;
    double t0 = seconds_now(), seconds;
    for (r = 0; r < repeats; r++) {
        total += run(plant, ctrl, arm, NULL);
    }
    seconds = seconds_now() - t0;
    printf("closed-loop steps: %ld\nseconds: %.6f\nclosed-loop steps/s: %.0f\n", total,
           seconds, (double)total / seconds);
    return 0;
}

/* mode=run: one closed-loop run, its CSV to out=FILE or stdout. */
static int run_to_csv(Fmu *plant, Fmu *ctrl, Fmu *arm)
{
    const char *out = option("out", NULL);
    if (out) {
        FILE *csv = fopen(out, "wb");  /* the same bytes on every platform */
        if (csv == NULL) {
            die("cannot write %s", out);
        }
        run(plant, ctrl, arm, csv);
        fclose(csv);
    } else {
        run(plant, ctrl, arm, stdout);
    }
    return 0;
}

/* What mode=... asks for; its exit status (2, said, on a bad mode). */
static int run_mode(Fmu *plant, Fmu *ctrl, Fmu *arm)
{
    const char *mode = option("mode", "run");
    long repeats;
    if (strcmp(mode, "state") == 0) {
        return state_round_trip(plant, ctrl, arm);
    }
    if (strcmp(mode, "hostile") == 0) {
        if (!arm) {
            fprintf(stderr, "sea_host: mode=hostile needs arm=DIR\n");
            return 2;
        }
        return hostile(plant, ctrl, arm);
    }
    if (strcmp(mode, "run") != 0) {
        fprintf(stderr, "sea_host: mode must be run, state or hostile, got %s\n", mode);
        return 2;
    }
    if ((repeats = (long)number("bench", 0.0)) > 0) {
        return bench_runs(repeats, plant, ctrl, arm);
    }
    return run_to_csv(plant, ctrl, arm);
}

int main(int argc, char **argv)
{
    static Fmu plant, ctrl, arm;
    const char *arm_dir;
    int status;
    if (parse_args(argc, argv) != 0) {
        return 2;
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
    status = run_mode(&plant, &ctrl, arm_dir ? &arm : NULL);
    library_close(plant.lib);
    library_close(ctrl.lib);
    if (arm_dir) {
        library_close(arm.lib);
    }
    return status;
}
