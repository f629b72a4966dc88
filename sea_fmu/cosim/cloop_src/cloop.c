/*
 * cloop.c - the co-simulation step loop of sea_fmu.cosim.master, in C, for native
 * FMI 2.0 co-simulation FMUs (shared libraries loaded with dlopen).
 *
 * Python (sea_fmu/cosim/compiled.py) works out everything that does not change
 * during a run and hands it over as one plan (cl_plan): the instances with their
 * value references and their slots in one array of doubles (the master's
 * _Layout), the set-up as a small program of operations (set a parameter, check
 * the logged errors, setupExperiment + enterInitializationMode, exit, or raise
 * an error Python has already formatted, in the order the master does them),
 * the coupling, the connections, the sources sampled on the whole grid and the
 * recorded slots. This file only executes it, with the semantics of the master:
 *
 *   - time is t_n = t0 + n h from an integer step count;
 *   - Gauss-Seidel: in `order`, each instance sets its inputs from the latest
 *     outputs, steps and reads every Real output; Jacobi: all set their inputs
 *     from the outputs at t_n, then all step;
 *   - an input is ((y * factor) + offset) + source[n] (the factor and the offset
 *     only where they are not 1 and 0, like the master's generated code; the
 *     final row applies both, like its eval_inputs);
 *   - every fmi2 status is checked (fmi2Warning goes on), every Real output is
 *     checked for NaN/inf after every step, recorded or not, every input before
 *     it is set, and an error an FMU logs while returning OK stops the run at the
 *     end of the step; the messages are the master's, word for word (the
 *     "instance ..., variable ..., t = ..." prefix is added by the caller from
 *     cl_error's fields, with the master's SimulationError);
 *   - row r of the record holds the time t_{r k}, the recorded outputs at that
 *     time and the inputs applied over [t_{r k}, t_{r k} + h); the last row's
 *     inputs are evaluated from the outputs at the stop time;
 *   - every instance is terminated and freed on every path (one that returned
 *     fmi2Error is only freed, one that returned fmi2Fatal is not called again).
 *
 * The run is stepped in chunks (cloop_step), so the caller can report progress
 * and act on Ctrl-C between two steps, and hand each chunk's rows to its writer
 * (cloop_set_chunk points the loop at a fresh buffer, and at the sources' next
 * samples): a run of any length records in a buffer of fixed size. There is no global mutable state: the
 * FMI logger finds its run through componentEnvironment, so runs may proceed in
 * several threads at once.
 *
 * Build: cc -shared -fPIC -O2 -std=c99 -ffp-contract=off -I<fmi2 headers>
 *        cloop.c -o cloop.so -ldl -lm
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#include "pace.c" /* real-time pacing: cloop_pacer_*, cloop_attach_pacer */

/* ------------------------------------------------------------------ the plan (ABI) */

/* Bump when a struct below changes; compiled.py checks it. */
#define CL_ABI 2

/* Return codes. */
#define CL_OK 0
#define CL_SIMULATION_ERROR 1 /* err: message, instance, variable, time */
#define CL_PLAN_OP_ERROR 2    /* err.op: an OP_FAIL of the plan was reached */
#define CL_BAD_PLAN 3         /* err.message: the plan is inconsistent or misused */
#define CL_NO_MEMORY 4
#define CL_REALTIME_ERROR 5  /* the pacer's overrun budget was exceeded (cloop_pacer_stats) */

/* Set-up operations, executed in order after every instance is instantiated. */
#define OP_CHECK_LOGGED 0 /* raise the first error an FMU logged so far */
#define OP_SET_REAL 1
#define OP_SET_INTEGER 2
#define OP_SET_BOOLEAN 3
#define OP_SET_STRING 4
#define OP_SETUP_ENTER 5 /* fmi2SetupExperiment + fmi2EnterInitializationMode */
#define OP_EXIT 6        /* fmi2ExitInitializationMode */
#define OP_FAIL 7        /* stop with CL_PLAN_OP_ERROR (an error Python formatted) */
#define OP_INSTANTIATE 8 /* load the library (once per file) and fmi2Instantiate */

/* The master's messages keep at most this much of one logged message (fmpy's
 * logger proxy formats into a buffer of this size). */
#define CL_LOG_MESSAGE_SIZE 2048
#define CL_MESSAGE_SIZE 16384

typedef struct {
    const char *library;          /* path of the shared library */
    const char *model_identifier; /* for the error messages */
    const char *guid;
    const char *resource_uri;
    const char *name;             /* instance name */
    int n_vars;                   /* every model variable: words of log messages are */
    const char *const *var_names; /* matched against these to name the variable */
    /* every Real output, read after every step: state[out_slot + j] */
    int n_out;
    const fmi2ValueReference *out_vr;
    const int *out_var;
    int out_slot;
    /* recorded values read only at recording steps: Real (contiguous), Integer, Boolean */
    int n_xr;
    const fmi2ValueReference *xr_vr;
    const int *xr_var;
    int xr_slot;
    int n_xi;
    const fmi2ValueReference *xi_vr;
    const int *xi_slot;
    int n_xb;
    const fmi2ValueReference *xb_vr;
    const int *xb_slot;
    /* inputs driven by a connection and/or a source: state[in_slot + j] */
    int n_in;
    const fmi2ValueReference *in_vr;
    const int *in_var;
    int in_slot;
    const int *in_src_slot;    /* slot of the connected output, -1: none */
    const double *in_factor;
    const double *in_offset;
    const int *in_apply;       /* bit 0: multiply by factor, bit 1: add offset */
    const int *in_source;      /* index into cl_plan.src, -1: none */
    const char *const *in_why; /* "... * a.y + ..." for the error message */
} cl_instance;

typedef struct {
    int op;
    int inst;
    fmi2ValueReference vr;
    int var;          /* variable named by a failed set, index into var_names */
    double real;      /* OP_SET_REAL */
    int integer;      /* OP_SET_INTEGER, OP_SET_BOOLEAN */
    const char *text; /* OP_SET_*: "setting it to <repr>: fmi2SetReal" */
    const char *string; /* OP_SET_STRING */
} cl_op;

typedef struct {
    int abi;
    int n_inst;
    const cl_instance *inst;
    int n_ops;
    const cl_op *ops;
    double t0;
    double h;
    long long n_steps;
    long long record_every;
    int jacobi;
    const int *order; /* stepping order (Gauss-Seidel), a permutation of 0..n_inst-1 */
    int width;        /* slots of the state array */
    int out_width;    /* slots below this are outputs (recorded before the step) */
    int n_src;
    const double *const *src; /* sample n at t_n is src[m][n - src_base] (cloop_set_chunk) */
    int n_rec;
    const int *rec_slot;
    double *rows;      /* rows x (1 + n_rec): time, values; room for the rows of each
                          cloop_step call (cloop_set_chunk moves it between calls) */
    const char *h_text; /* the step as Python's format(h, "g") */
} cl_plan;

typedef struct {
    int code;
    int inst;  /* -1: none */
    int var;   /* index into the instance's var_names, -1: none */
    int op;    /* CL_PLAN_OP_ERROR: index of the operation */
    double time;
    char message[CL_MESSAGE_SIZE];
} cl_error;

/* The API, in calling order (compiled.py declares the same with ctypes). */
typedef struct cl_run cl_run;
int cloop_abi(void);
cl_run *cloop_new(const cl_plan *plan, cl_error *err);
int cloop_init(cl_run *r, cl_error *err);
int cloop_step(cl_run *r, long long max_steps, long long *done, cl_error *err);
int cloop_finish(cl_run *r, cl_error *err);
int cloop_set_chunk(cl_run *r, double *rows, long long src_base, cl_error *err);
void cloop_shutdown(cl_run *r);
long long cloop_log_size(const cl_run *r);
int cloop_log_entry(const cl_run *r, long long k, int *inst, int *status, const char **category,
                    const char **message);
void cloop_free(cl_run *r);
int cloop_attach_pacer(cl_run *r, cl_pacer *p);

/* ------------------------------------------------------------------ run state */

typedef struct {
    const char *path;
    void *handle;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_init;
    fmi2ExitInitializationModeTYPE *exit_init;
    fmi2TerminateTYPE *terminate;
    fmi2DoStepTYPE *do_step;
    fmi2GetRealTYPE *get_real;
    fmi2GetIntegerTYPE *get_integer;
    fmi2GetBooleanTYPE *get_boolean;
    fmi2SetRealTYPE *set_real;
    fmi2SetIntegerTYPE *set_integer;
    fmi2SetBooleanTYPE *set_boolean;
    fmi2SetStringTYPE *set_string;
} Library;

typedef struct {
    const cl_instance *p;
    Library *lib;
    fmi2Component comp;
    int instantiated, initialized, failed, fatal;
    fmi2Integer *xi_buf;
    fmi2Boolean *xb_buf;
} Instance;

typedef struct {
    int inst;
    int status;
    char *category;
    char *message;
} LogEntry;

struct cl_run {
    cl_plan plan;
    Instance *inst;
    Library *libs;
    int n_libs;
    double *state;
    fmi2CallbackFunctions callbacks;
    LogEntry *log;
    long long n_log, log_capacity;
    long long first_error; /* first logged message with status >= fmi2Error, -1: none */
    int log_overflow;      /* a message could not be stored (out of memory) */
    long long n;           /* steps done */
    long long countdown;   /* steps to the next recorded row */
    double *row;           /* where the next recorded row goes */
    long long src_base;    /* sample n of source m is plan.src[m][n - src_base] */
    int *rec_out, *rec_in; /* indices into rec_slot: output part, input part */
    int n_rec_out, n_rec_in;
    int stage;             /* STAGE_* */
    cl_error saved;        /* the error that ended the run, returned again if called */
    cl_pacer *pacer;       /* paced to the wall clock (owned by the caller), or NULL */
};

#define STAGE_NEW 0
#define STAGE_STEPPING 1
#define STAGE_DONE 2
#define STAGE_FAILED 3

static const char *const STATUS_LABEL[] = {"OK", "Warning", "Discard", "Error", "Fatal",
                                           "Pending"};

/* Master._fail's "fmi2<label>": _STATUS[status], else "status <n>". */
static void status_label(char *buf, size_t size, int status)
{
    if (status >= 0 && status <= 5) {
        snprintf(buf, size, "fmi2%s", STATUS_LABEL[status]);
    } else {
        snprintf(buf, size, "fmi2status %d", status);
    }
}

/* Python's repr() of a non-finite double (the only values the checks report). */
static const char *nonfinite_repr(double v)
{
    if (isnan(v)) {
        return "nan";
    }
    return v > 0 ? "inf" : "-inf";
}

static char *copy_string(const char *s)
{
    size_t n = strlen(s) + 1;
    char *out = (char *)malloc(n);
    if (out != NULL) {
        memcpy(out, s, n);
    }
    return out;
}

/* ------------------------------------------------------------------ logging */

/* The index of this run's instance called `name`; -1 if none (or no run). */
static int instance_index(const cl_run *r, const char *name)
{
    int i;
    if (r == NULL) {
        return -1;
    }
    for (i = 0; i < r->plan.n_inst; i++) {
        if (strcmp(r->plan.inst[i].name, name) == 0) {
            return i;
        }
    }
    return -1;
}

/* A message of an instance that is not one of this run's: the master prints it. */
static void print_foreign_message(const char *name, fmi2Status status, const char *text)
{
    if ((int)status >= 0 && (int)status <= 5) {
        fprintf(stderr, "[%s] %s: %s\n", STATUS_LABEL[status], name, text);
    } else {
        fprintf(stderr, "[%d] %s: %s\n", (int)status, name, text);
    }
}

/* Room for one more log entry; 0 (and log_overflow) when out of memory. */
static int reserve_log_entry(cl_run *r)
{
    long long capacity;
    LogEntry *grown;
    if (r->n_log < r->log_capacity) {
        return 1;
    }
    capacity = r->log_capacity ? 2 * r->log_capacity : 16;
    grown = (LogEntry *)realloc(r->log, (size_t)capacity * sizeof *grown);
    if (grown == NULL) {
        r->log_overflow = 1;
        return 0;
    }
    r->log = grown;
    r->log_capacity = capacity;
    return 1;
}

/* Append a message of instance i to the log (log_overflow when out of memory). */
static void store_log_entry(cl_run *r, int i, fmi2Status status, fmi2String category,
                            const char *text)
{
    LogEntry *e;
    if (!reserve_log_entry(r)) {
        return;
    }
    e = &r->log[r->n_log];
    e->inst = i;
    e->status = (int)status;
    e->category = copy_string(category != NULL ? category : "");
    e->message = copy_string(text);
    if (e->category == NULL || e->message == NULL) {
        free(e->category);
        free(e->message);
        r->log_overflow = 1;
        return;
    }
    if ((int)status >= fmi2Error && r->first_error < 0) {
        r->first_error = r->n_log;
    }
    r->n_log++;
}

/* The FMI logger: the message of one of this run's instances goes into its log. */
static void logger(fmi2ComponentEnvironment env, fmi2String instance_name, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    cl_run *r = (cl_run *)env;
    char text[CL_LOG_MESSAGE_SIZE];
    const char *name = instance_name != NULL ? instance_name : "";
    va_list args;
    int found;
    if (message != NULL) {
        va_start(args, message);
        vsnprintf(text, sizeof text, message, args);
        va_end(args);
    } else {
        text[0] = '\0';
    }
    found = instance_index(r, name);
    if (found < 0) {
        print_foreign_message(name, status, text);
        return;
    }
    store_log_entry(r, found, status, category, text);
}

/* "; FMU log: a | b" with the last five non-OK messages of instance i (Master._logged). */
static void logged_suffix(const cl_run *r, int i, char *buf, size_t size)
{
    long long k, picked[5];
    int n = 0, j;
    size_t used;
    buf[0] = '\0';
    for (k = r->n_log - 1; k >= 0 && n < 5; k--) {
        if (r->log[k].inst == i && r->log[k].status != fmi2OK) {
            picked[n++] = k;
        }
    }
    if (n == 0) {
        return;
    }
    snprintf(buf, size, "; FMU log: ");
    for (j = n - 1; j >= 0; j--) {
        used = strlen(buf);
        if (used + 1 >= size) {
            return;
        }
        snprintf(buf + used, size - used, "%s%s", r->log[picked[j]].message, j ? " | " : "");
    }
}

/* Python's str.split() whitespace, in ASCII. */
static int is_space(char c)
{
    return c == ' ' || (c >= '\t' && c <= '\r') || (c >= '\x1c' && c <= '\x1f');
}

/* What ends a word of a logged message: white space, ':', ',' and '\''. */
static int is_word_separator(char c)
{
    return is_space(c) || c == ':' || c == ',' || c == '\'';
}

/* Copy the next word of *m (after the separators before it) into word, move *m past it;
 * its length (0: no word left). */
static size_t next_word(const char **m, char *word)
{
    const char *s = *m;
    size_t n = 0;
    while (*s != '\0' && is_word_separator(*s)) {
        s++;
    }
    while (*s != '\0' && !is_word_separator(*s)) {
        word[n++] = *s++;
    }
    word[n] = '\0';
    *m = s;
    return n;
}

/* The index of the variable of p called `word`; -1 if none. */
static int variable_named(const cl_instance *p, const char *word)
{
    int v;
    for (v = 0; v < p->n_vars; v++) {
        if (strcmp(p->var_names[v], word) == 0) {
            return v;
        }
    }
    return -1;
}

/* The first word of message m that is a variable of p; -1 if none. */
static int variable_in_message(const cl_instance *p, const char *m)
{
    char word[CL_LOG_MESSAGE_SIZE];
    while (*m != '\0') {
        int v;
        if (next_word(&m, word) == 0) {
            break;
        }
        v = variable_named(p, word);
        if (v >= 0) {
            return v;
        }
    }
    return -1;
}

/* The variable a logged message names (Master._variable_from_log): the first word,
 * with ':', ',' and '\'' as separators too, of the latest non-OK message of the
 * instance that is one of its variables; -1 if none. */
static int variable_from_log(const cl_run *r, int i)
{
    const cl_instance *p = &r->plan.inst[i];
    long long k;
    for (k = r->n_log - 1; k >= 0; k--) {
        int v;
        if (r->log[k].inst != i || r->log[k].status == fmi2OK) {
            continue;
        }
        v = variable_in_message(p, r->log[k].message);
        if (v >= 0) {
            return v;
        }
    }
    return -1;
}

/* ------------------------------------------------------------------ errors */

static int set_error(cl_error *err, int code, int inst, int var, double t, const char *fmt, ...)
{
    va_list args;
    err->code = code;
    err->inst = inst;
    err->var = var;
    err->op = -1;
    err->time = t;
    va_start(args, fmt);
    vsnprintf(err->message, sizeof err->message, fmt, args);
    va_end(args);
    return code;
}

/* Master._fail: "<what> returned fmi2<label>[; FMU log: ...]"; fmi2Warning goes on (0). */
static int fail(cl_run *r, int i, const char *what, int status, double t, int var,
                cl_error *err)
{
    Instance *q = &r->inst[i];
    char label[32], suffix[CL_MESSAGE_SIZE];
    if (status == fmi2Warning) {
        return CL_OK;
    }
    if (status == fmi2Fatal) {
        q->fatal = 1;
    } else if (status == fmi2Error) {
        q->failed = 1;
    }
    if (var < 0) {
        var = variable_from_log(r, i);
    }
    status_label(label, sizeof label, status);
    logged_suffix(r, i, suffix, sizeof suffix);
    return set_error(err, CL_SIMULATION_ERROR, i, var, t, "%s returned %s%s", what, label,
                     suffix);
}

/* Master._raise_logged_errors */
static int check_logged(cl_run *r, double t, cl_error *err)
{
    const LogEntry *e;
    if (r->first_error < 0) {
        return CL_OK;
    }
    e = &r->log[r->first_error];
    return set_error(err, CL_SIMULATION_ERROR, e->inst, variable_from_log(r, e->inst), t,
                     "the FMU reported an error: %s", e->message);
}

static int check_outputs(const cl_run *r, int i, const double *values, int n, const int *var,
                         double t, cl_error *err)
{
    int j;
    for (j = 0; j < n; j++) {
        if (!isfinite(values[j])) {
            return set_error(err, CL_SIMULATION_ERROR, i, var[j], t, "output is %s",
                             nonfinite_repr(values[j]));
        }
    }
    (void)r;
    return CL_OK;
}

static int check_inputs(const cl_run *r, int i, double t, cl_error *err)
{
    const cl_instance *p = &r->plan.inst[i];
    const double *in = r->state + p->in_slot;
    int j;
    for (j = 0; j < p->n_in; j++) {
        if (!isfinite(in[j])) {
            return set_error(err, CL_SIMULATION_ERROR, i, p->in_var[j], t,
                             "input computed as %s (from %s); not set", nonfinite_repr(in[j]),
                             p->in_why[j]);
        }
    }
    return CL_OK;
}

/* ------------------------------------------------------------------ libraries */

static int symbol(Library *lib, const char *name, void *fn, char *why, size_t size)
{
    void *address = dlsym(lib->handle, name);
    if (address == NULL) {
        const char *e = dlerror();
        snprintf(why, size, "%s", e != NULL ? e : name);
        return 0;
    }
    memcpy(fn, &address, sizeof address); /* ISO C has no object -> function pointer cast */
    return 1;
}

/* The functions that create, initialise, step, terminate and free an instance. */
static int load_lifecycle_symbols(Library *lib, char *why, size_t size)
{
    int ok = 1;
    ok = ok && symbol(lib, "fmi2Instantiate", &lib->instantiate, why, size);
    ok = ok && symbol(lib, "fmi2FreeInstance", &lib->free_instance, why, size);
    ok = ok && symbol(lib, "fmi2SetupExperiment", &lib->setup_experiment, why, size);
    ok = ok && symbol(lib, "fmi2EnterInitializationMode", &lib->enter_init, why, size);
    ok = ok && symbol(lib, "fmi2ExitInitializationMode", &lib->exit_init, why, size);
    ok = ok && symbol(lib, "fmi2Terminate", &lib->terminate, why, size);
    ok = ok && symbol(lib, "fmi2DoStep", &lib->do_step, why, size);
    return ok;
}

/* The functions that get and set variables. */
static int load_access_symbols(Library *lib, char *why, size_t size)
{
    int ok = 1;
    ok = ok && symbol(lib, "fmi2GetReal", &lib->get_real, why, size);
    ok = ok && symbol(lib, "fmi2GetInteger", &lib->get_integer, why, size);
    ok = ok && symbol(lib, "fmi2GetBoolean", &lib->get_boolean, why, size);
    ok = ok && symbol(lib, "fmi2SetReal", &lib->set_real, why, size);
    ok = ok && symbol(lib, "fmi2SetInteger", &lib->set_integer, why, size);
    ok = ok && symbol(lib, "fmi2SetBoolean", &lib->set_boolean, why, size);
    ok = ok && symbol(lib, "fmi2SetString", &lib->set_string, why, size);
    return ok;
}

/* Load the library (first use of its file) and its functions; 0 with `why` on failure. */
static int load_library(Library *lib, char *why, size_t size)
{
    const char *e;
    int ok;
    if (lib->handle != NULL) {
        return 1;
    }
    lib->handle = dlopen(lib->path, RTLD_NOW | RTLD_LOCAL);
    if (lib->handle == NULL) {
        e = dlerror();
        /* fmpy's text: "Failed to load shared library <path>. <ctypes OSError>" */
        snprintf(why, size, "Failed to load shared library %s. %s", lib->path,
                 e != NULL ? e : "");
        return 0;
    }
    ok = load_lifecycle_symbols(lib, why, size) && load_access_symbols(lib, why, size);
    if (!ok) {
        dlclose(lib->handle);
        lib->handle = NULL;
    }
    return ok;
}

/* ------------------------------------------------------------------ plan checks */

static int slot_ok(const cl_plan *pl, int slot, int n)
{
    return n == 0 || (slot >= 0 && n >= 0 && slot + n <= pl->width);
}

/* The first of n slots that lies outside a state array of `width`; -1 if none does. */
static int first_slot_outside(const int *slots, int n, int width)
{
    int j;
    for (j = 0; j < n; j++) {
        if (slots[j] < 0 || slots[j] >= width) {
            return j;
        }
    }
    return -1;
}

/* A plan problem: CL_BAD_PLAN with the message, from the check functions below (each
 * has `pl` and `err`). */
#define BAD(...) return set_error(err, CL_BAD_PLAN, -1, -1, pl->t0, __VA_ARGS__)

/* The ABI, the instances, the time grid and the state array's width. */
static int check_plan_grid(const cl_plan *pl, cl_error *err)
{
    if (pl->abi != CL_ABI) {
        BAD("plan ABI %d, library ABI %d: rebuild the loop", pl->abi, CL_ABI);
    }
    if (pl->n_inst < 1 || pl->inst == NULL || pl->order == NULL) {
        BAD("no instances");
    }
    if (pl->n_steps < 1 || pl->record_every < 1 || !(pl->h > 0.0) || !isfinite(pl->t0)) {
        BAD("bad time grid");
    }
    if (pl->width < 1 || pl->out_width < 0 || pl->out_width > pl->width) {
        BAD("bad state width");
    }
    return CL_OK;
}

/* The plan's own arrays: the record, the recorded slots, the operations, the sources. */
static int check_plan_arrays(const cl_plan *pl, cl_error *err)
{
    int j;
    if (pl->rows == NULL || pl->h_text == NULL || (pl->n_rec > 0 && pl->rec_slot == NULL)
        || (pl->n_ops > 0 && pl->ops == NULL) || (pl->n_src > 0 && pl->src == NULL)) {
        BAD("missing arrays");
    }
    if ((j = first_slot_outside(pl->rec_slot, pl->n_rec, pl->width)) >= 0) {
        BAD("recorded slot %d out of range", pl->rec_slot[j]);
    }
    for (j = 0; j < pl->n_src; j++) {
        if (pl->src[j] == NULL) {
            BAD("source %d has no values", j);
        }
    }
    return CL_OK;
}

/* The stepping order is a permutation of the instances. */
static int check_plan_order(const cl_plan *pl, cl_error *err)
{
    int i;
    char *seen = (char *)calloc((size_t)pl->n_inst, 1);
    if (seen == NULL) {
        return set_error(err, CL_NO_MEMORY, -1, -1, pl->t0, "out of memory");
    }
    for (i = 0; i < pl->n_inst; i++) {
        int o = pl->order[i];
        if (o < 0 || o >= pl->n_inst || seen[o]) {
            free(seen);
            BAD("order is not a permutation of the instances");
        }
        seen[o] = 1;
    }
    free(seen);
    return CL_OK;
}

/* n values are described by the arrays a and b, and one of them is missing. */
static int pair_missing(int n, const void *a, const void *b)
{
    return n && (!a || !b);
}

/* Instance p has inputs and one of their arrays is missing. */
static int input_arrays_missing(const cl_instance *p)
{
    return p->n_in && (!p->in_vr || !p->in_var || !p->in_src_slot || !p->in_factor
                       || !p->in_offset || !p->in_apply || !p->in_source || !p->in_why);
}

/* Instance i's strings: its library, model, GUID, resources, name and variables. */
static int check_instance_strings(const cl_plan *pl, int i, cl_error *err)
{
    const cl_instance *p = &pl->inst[i];
    if (p->library == NULL || p->guid == NULL || p->resource_uri == NULL
        || p->name == NULL || p->model_identifier == NULL
        || (p->n_vars > 0 && p->var_names == NULL)) {
        BAD("instance %d: missing strings", i);
    }
    return CL_OK;
}

/* Instance i's slot ranges and the arrays that describe its values. */
static int check_instance_arrays(const cl_plan *pl, int i, cl_error *err)
{
    const cl_instance *p = &pl->inst[i];
    if (!slot_ok(pl, p->out_slot, p->n_out) || !slot_ok(pl, p->xr_slot, p->n_xr)
        || !slot_ok(pl, p->in_slot, p->n_in) || p->n_xi < 0 || p->n_xb < 0) {
        BAD("instance %d: slots out of range", i);
    }
    if (pair_missing(p->n_out, p->out_vr, p->out_var)
        || pair_missing(p->n_xr, p->xr_vr, p->xr_var)
        || pair_missing(p->n_xi, p->xi_vr, p->xi_slot)
        || pair_missing(p->n_xb, p->xb_vr, p->xb_slot) || input_arrays_missing(p)) {
        BAD("instance %d: missing arrays", i);
    }
    return CL_OK;
}

/* Instance i's Integer and Boolean slots lie in the state array. */
static int check_instance_extra_slots(const cl_plan *pl, int i, cl_error *err)
{
    const cl_instance *p = &pl->inst[i];
    if (first_slot_outside(p->xi_slot, p->n_xi, pl->width) >= 0) {
        BAD("instance %d: integer slot out of range", i);
    }
    if (first_slot_outside(p->xb_slot, p->n_xb, pl->width) >= 0) {
        BAD("instance %d: boolean slot out of range", i);
    }
    return CL_OK;
}

/* Every input of instance i is driven by an output and/or a source, and every output
 * names a variable of the instance (or none). */
static int check_instance_wiring(const cl_plan *pl, int i, cl_error *err)
{
    const cl_instance *p = &pl->inst[i];
    int j;
    for (j = 0; j < p->n_in; j++) {
        if (p->in_src_slot[j] >= pl->out_width || p->in_source[j] >= pl->n_src
            || (p->in_src_slot[j] < 0 && p->in_source[j] < 0) || p->in_why[j] == NULL) {
            BAD("instance %d: input %d has a bad driver", i, j);
        }
    }
    for (j = 0; j < p->n_out; j++) {
        if (p->out_var[j] < -1 || p->out_var[j] >= p->n_vars) {
            BAD("instance %d: bad variable index", i);
        }
    }
    return CL_OK;
}

static int check_plan_instances(const cl_plan *pl, cl_error *err)
{
    int i, code;
    for (i = 0; i < pl->n_inst; i++) {
        if ((code = check_instance_strings(pl, i, err)) != CL_OK
            || (code = check_instance_arrays(pl, i, err)) != CL_OK
            || (code = check_instance_extra_slots(pl, i, err)) != CL_OK
            || (code = check_instance_wiring(pl, i, err)) != CL_OK) {
            return code;
        }
    }
    return CL_OK;
}

/* Operation op is unknown, names no instance where it needs one, or lacks its text. */
static int op_malformed(const cl_plan *pl, const cl_op *op)
{
    return op->op < OP_CHECK_LOGGED || op->op > OP_INSTANTIATE
           || (op->op != OP_CHECK_LOGGED && op->op != OP_FAIL
               && (op->inst < 0 || op->inst >= pl->n_inst))
           || ((op->op >= OP_SET_REAL && op->op <= OP_SET_STRING) && op->text == NULL)
           || (op->op == OP_SET_STRING && op->string == NULL);
}

static int check_plan_ops(const cl_plan *pl, cl_error *err)
{
    int j;
    for (j = 0; j < pl->n_ops; j++) {
        if (op_malformed(pl, &pl->ops[j])) {
            BAD("operation %d is malformed", j);
        }
    }
    return CL_OK;
}

#undef BAD

/* The plan, section by section; the first problem found. */
static int check_plan(const cl_plan *pl, cl_error *err)
{
    int code;
    if ((code = check_plan_grid(pl, err)) != CL_OK || (code = check_plan_arrays(pl, err)) != CL_OK
        || (code = check_plan_order(pl, err)) != CL_OK
        || (code = check_plan_instances(pl, err)) != CL_OK
        || (code = check_plan_ops(pl, err)) != CL_OK) {
        return code;
    }
    return CL_OK;
}

/* ------------------------------------------------------------------ public API */

int cloop_abi(void)
{
    return CL_ABI;
}

/* Free what a run holds (its instances' buffers, its log, its arrays) and the run; the
 * instances must be shut down. Safe on a run cloop_new could not complete. */
static void release_run(cl_run *r)
{
    int i;
    long long k;
    if (r->inst) {
        for (i = 0; i < r->plan.n_inst; i++) {
            free(r->inst[i].xi_buf);
            free(r->inst[i].xb_buf);
        }
    }
    for (k = 0; k < r->n_log; k++) {
        free(r->log[k].category);
        free(r->log[k].message);
    }
    free(r->log);
    free(r->inst);
    free(r->libs);
    free(r->state);
    free(r->rec_out);
    free(r->rec_in);
    free(r);
}

/* The run's arrays, sized from its plan; 0 when out of memory. */
static int allocate_run_arrays(cl_run *r)
{
    const cl_plan *plan = &r->plan;
    r->inst = (Instance *)calloc((size_t)plan->n_inst, sizeof *r->inst);
    r->libs = (Library *)calloc((size_t)plan->n_inst, sizeof *r->libs);
    r->state = (double *)calloc((size_t)plan->width, sizeof *r->state);
    r->rec_out = (int *)calloc((size_t)plan->n_rec + 1, sizeof *r->rec_out);
    r->rec_in = (int *)calloc((size_t)plan->n_rec + 1, sizeof *r->rec_in);
    return r->inst && r->libs && r->state && r->rec_out && r->rec_in;
}

/* The run's library of the file `path`: one handle per library file. */
static Library *library_for(cl_run *r, const char *path)
{
    int k;
    for (k = 0; k < r->n_libs; k++) {
        if (strcmp(r->libs[k].path, path) == 0) {
            return &r->libs[k];
        }
    }
    r->libs[k].path = path;
    r->n_libs++;
    return &r->libs[k];
}

/* Each instance's plan, buffers and library; 0 when out of memory. */
static int attach_instances(cl_run *r)
{
    int i;
    for (i = 0; i < r->plan.n_inst; i++) {
        const cl_instance *p = &r->plan.inst[i];
        Instance *q = &r->inst[i];
        q->p = p;
        q->xi_buf = (fmi2Integer *)calloc((size_t)p->n_xi + 1, sizeof *q->xi_buf);
        q->xb_buf = (fmi2Boolean *)calloc((size_t)p->n_xb + 1, sizeof *q->xb_buf);
        if (!q->xi_buf || !q->xb_buf) {
            return 0;
        }
        q->lib = library_for(r, p->library);
    }
    return 1;
}

/* The recorded slots that are outputs (recorded before the step) and inputs (after). */
static void split_recorded_slots(cl_run *r)
{
    const cl_plan *plan = &r->plan;
    int j;
    for (j = 0; j < plan->n_rec; j++) {
        if (plan->rec_slot[j] < plan->out_width) {
            r->rec_out[r->n_rec_out++] = j;
        } else {
            r->rec_in[r->n_rec_in++] = j;
        }
    }
}

/* A run of `plan` (which must outlive it); NULL with err on a bad plan. */
cl_run *cloop_new(const cl_plan *plan, cl_error *err)
{
    cl_run *r;
    memset(err, 0, sizeof *err);
    err->inst = err->var = err->op = -1;
    if (plan == NULL) {
        set_error(err, CL_BAD_PLAN, -1, -1, 0.0, "no plan");
        return NULL;
    }
    if (check_plan(plan, err) != CL_OK) {
        return NULL;
    }
    r = (cl_run *)calloc(1, sizeof *r);
    if (r == NULL) {
        set_error(err, CL_NO_MEMORY, -1, -1, plan->t0, "out of memory");
        return NULL;
    }
    r->plan = *plan;
    r->first_error = -1;
    if (!allocate_run_arrays(r) || !attach_instances(r)) {
        release_run(r);
        set_error(err, CL_NO_MEMORY, -1, -1, plan->t0, "out of memory");
        return NULL;
    }
    split_recorded_slots(r);
    r->callbacks.logger = logger;
    r->callbacks.allocateMemory = calloc;
    r->callbacks.freeMemory = free;
    r->callbacks.stepFinished = NULL;
    r->callbacks.componentEnvironment = r;
    r->row = plan->rows;
    r->stage = STAGE_NEW;
    return r;
}

static int end_with(cl_run *r, int code, cl_error *err)
{
    if (code != CL_OK) {
        r->stage = STAGE_FAILED;
        r->saved = *err;
    }
    return code;
}

/* A call out of its stage: the error that ended the run if one did, else CL_BAD_PLAN. */
static int wrong_stage(const cl_run *r, const char *message, cl_error *err)
{
    if (r != NULL && r->stage == STAGE_FAILED) {
        *err = r->saved;
        return err->code;
    }
    return set_error(err, CL_BAD_PLAN, -1, -1, 0.0, "%s", message);
}

static int instantiate(cl_run *r, int i, cl_error *err)
{
    Instance *q = &r->inst[i];
    const cl_instance *p = q->p;
    double t0 = r->plan.t0;
    char why[1200], suffix[CL_MESSAGE_SIZE];
    if (!load_library(q->lib, why, sizeof why)) {
        logged_suffix(r, i, suffix, sizeof suffix);
        return set_error(err, CL_SIMULATION_ERROR, i, -1, t0, "fmi2Instantiate failed: %s%s",
                         why, suffix);
    }
    q->comp = q->lib->instantiate(p->name, fmi2CoSimulation, p->guid, p->resource_uri,
                                  &r->callbacks, fmi2False, fmi2True);
    if (q->comp == NULL) {
        logged_suffix(r, i, suffix, sizeof suffix);
        return set_error(err, CL_SIMULATION_ERROR, i, -1, t0,
                         "fmi2Instantiate failed: Failed to instantiate model%s", suffix);
    }
    q->instantiated = 1;
    return CL_OK;
}

/* OP_SET_*: set the operation's variable; the status. */
static fmi2Status set_variable(Instance *q, const cl_op *op)
{
    switch (op->op) {
    case OP_SET_REAL:
        return q->lib->set_real(q->comp, &op->vr, 1, &op->real);
    case OP_SET_INTEGER:
        return q->lib->set_integer(q->comp, &op->vr, 1, &op->integer);
    case OP_SET_BOOLEAN:
        return q->lib->set_boolean(q->comp, &op->vr, 1, &op->integer);
    default:
        return q->lib->set_string(q->comp, &op->vr, 1, &op->string);
    }
}

/* OP_SETUP_ENTER: fmi2SetupExperiment over the plan's grid, fmi2EnterInitializationMode. */
static int setup_and_enter(cl_run *r, const cl_op *op, cl_error *err)
{
    const cl_plan *pl = &r->plan;
    double t0 = pl->t0, t_stop = pl->t0 + (double)pl->n_steps * pl->h;
    Instance *q = &r->inst[op->inst];
    fmi2Status s = q->lib->setup_experiment(q->comp, fmi2False, 0.0, t0, fmi2True, t_stop);
    if ((int)s > fmi2Warning) {
        return fail(r, op->inst, "fmi2SetupExperiment", (int)s, t0, -1, err);
    }
    s = q->lib->enter_init(q->comp);
    if ((int)s > fmi2Warning) {
        return fail(r, op->inst, "fmi2EnterInitializationMode", (int)s, t0, -1, err);
    }
    q->initialized = 1;
    return CL_OK;
}

/* OP_EXIT: fmi2ExitInitializationMode. */
static int exit_initialization(cl_run *r, const cl_op *op, cl_error *err)
{
    Instance *q = &r->inst[op->inst];
    fmi2Status s = q->lib->exit_init(q->comp);
    if ((int)s > fmi2Warning) {
        return fail(r, op->inst, "fmi2ExitInitializationMode", (int)s, r->plan.t0, -1, err);
    }
    return CL_OK;
}

static int run_op(cl_run *r, int k, cl_error *err)
{
    const cl_op *op = &r->plan.ops[k];
    double t0 = r->plan.t0;
    fmi2Status s;
    switch (op->op) {
    case OP_CHECK_LOGGED:
        return check_logged(r, t0, err);
    case OP_FAIL:
        set_error(err, CL_PLAN_OP_ERROR, -1, -1, t0, "operation %d", k);
        err->op = k;
        return CL_PLAN_OP_ERROR;
    case OP_INSTANTIATE:
        return instantiate(r, op->inst, err);
    case OP_SET_REAL:
    case OP_SET_INTEGER:
    case OP_SET_BOOLEAN:
    case OP_SET_STRING:
        s = set_variable(&r->inst[op->inst], op);
        break;
    case OP_SETUP_ENTER:
        return setup_and_enter(r, op, err);
    case OP_EXIT:
        return exit_initialization(r, op, err);
    default:
        return set_error(err, CL_BAD_PLAN, -1, -1, t0, "unknown operation %d", op->op);
    }
    /* a set: fmpy raises only above fmi2Warning; the master names the variable */
    if ((int)s > fmi2Warning) {
        return fail(r, op->inst, op->text, (int)s, t0, op->var, err);
    }
    return CL_OK;
}

/* Instantiate and initialise (the plan's operations), read the outputs at t0. */
int cloop_init(cl_run *r, cl_error *err)
{
    int k, i, code;
    double t0;
    if (r == NULL || r->stage != STAGE_NEW) {
        return wrong_stage(r, "cloop_init called twice", err);
    }
    t0 = r->plan.t0;
    for (k = 0; k < r->plan.n_ops; k++) {
        code = run_op(r, k, err);
        if (code != CL_OK) {
            return end_with(r, code, err);
        }
    }
    for (i = 0; i < r->plan.n_inst; i++) { /* the outputs at t0 */
        Instance *q = &r->inst[i];
        const cl_instance *p = q->p;
        double *out = r->state + p->out_slot;
        if (!q->instantiated) {
            return end_with(r, set_error(err, CL_BAD_PLAN, i, -1, t0,
                                         "the plan does not instantiate %s", p->name), err);
        }
        if (p->n_out) {
            int s = (int)q->lib->get_real(q->comp, p->out_vr, (size_t)p->n_out, out);
            if (s && (code = fail(r, i, "fmi2GetReal", s, t0, -1, err)) != CL_OK) {
                return end_with(r, code, err);
            }
            if ((code = check_outputs(r, i, out, p->n_out, p->out_var, t0, err)) != CL_OK) {
                return end_with(r, code, err);
            }
        }
    }
    r->n = 0;
    r->countdown = 0;
    r->stage = STAGE_STEPPING;
    return CL_OK;
}

/* Read the recorded values that are not read every step (Master._fetch_extras). */
static int fetch_extras(cl_run *r, double t, cl_error *err)
{
    int i, j, s, code;
    double *state = r->state;
    for (i = 0; i < r->plan.n_inst; i++) {
        Instance *q = &r->inst[i];
        const cl_instance *p = q->p;
        if (p->n_xr) {
            s = (int)q->lib->get_real(q->comp, p->xr_vr, (size_t)p->n_xr, state + p->xr_slot);
            if (s && (code = fail(r, i, "fmi2GetReal", s, t, -1, err)) != CL_OK) {
                return code;
            }
            code = check_outputs(r, i, state + p->xr_slot, p->n_xr, p->xr_var, t, err);
            if (code != CL_OK) {
                return code;
            }
        }
        if (p->n_xi) {
            s = (int)q->lib->get_integer(q->comp, p->xi_vr, (size_t)p->n_xi, q->xi_buf);
            if (s && (code = fail(r, i, "fmi2GetInteger", s, t, -1, err)) != CL_OK) {
                return code;
            }
            for (j = 0; j < p->n_xi; j++) {
                state[p->xi_slot[j]] = (double)q->xi_buf[j];
            }
        }
        if (p->n_xb) {
            s = (int)q->lib->get_boolean(q->comp, p->xb_vr, (size_t)p->n_xb, q->xb_buf);
            if (s && (code = fail(r, i, "fmi2GetBoolean", s, t, -1, err)) != CL_OK) {
                return code;
            }
            for (j = 0; j < p->n_xb; j++) {
                state[p->xb_slot[j]] = q->xb_buf[j] ? 1.0 : 0.0;
            }
        }
    }
    return CL_OK;
}

/* Compute, check and set the inputs of instance i for step n (the generated set_inputs). */
static int set_inputs(cl_run *r, int i, long long n, double t, cl_error *err)
{
    Instance *q = &r->inst[i];
    const cl_instance *p = q->p;
    double *state = r->state, *in = state + p->in_slot;
    int j, bad = 0, s;
    if (!p->n_in) {
        return CL_OK;
    }
    for (j = 0; j < p->n_in; j++) {
        int c = p->in_src_slot[j], m = p->in_source[j];
        double v;
        if (c >= 0) {
            v = state[c];
            if (p->in_apply[j] & 1) {
                v = v * p->in_factor[j];
            }
            if (p->in_apply[j] & 2) {
                v = v + p->in_offset[j];
            }
            if (m >= 0) {
                v = v + r->plan.src[m][n - r->src_base];
            }
        } else {
            v = r->plan.src[m][n - r->src_base];
        }
        in[j] = v;
        bad |= !isfinite(v);
    }
    if (bad) {
        return check_inputs(r, i, t, err);
    }
    s = (int)q->lib->set_real(q->comp, p->in_vr, (size_t)p->n_in, in);
    return s ? fail(r, i, "fmi2SetReal", s, t, -1, err) : CL_OK;
}

/* doStep and read every Real output (the generated step_and_get). */
static int step_and_get(cl_run *r, int i, long long n, double t, cl_error *err)
{
    Instance *q = &r->inst[i];
    const cl_instance *p = q->p;
    double *out = r->state + p->out_slot;
    int s, j, bad = 0;
    s = (int)q->lib->do_step(q->comp, t, r->plan.h, fmi2True);
    if (s) {
        char what[160];
        snprintf(what, sizeof what, "fmi2DoStep(t = %.9g s, h = %s s)", t, r->plan.h_text);
        if ((s = fail(r, i, what, s, t, -1, err)) != CL_OK) {
            return s;
        }
    }
    if (!p->n_out) {
        return CL_OK;
    }
    s = (int)q->lib->get_real(q->comp, p->out_vr, (size_t)p->n_out, out);
    if (s) {
        double t1 = r->plan.t0 + (double)(n + 1) * r->plan.h;
        if ((s = fail(r, i, "fmi2GetReal", s, t1, -1, err)) != CL_OK) {
            return s;
        }
    }
    for (j = 0; j < p->n_out; j++) {
        bad |= !isfinite(out[j]);
    }
    if (bad) {
        return check_outputs(r, i, out, p->n_out, p->out_var,
                             r->plan.t0 + (double)(n + 1) * r->plan.h, err);
    }
    return CL_OK;
}

/* Row start: the time and the recorded outputs at t (before the step). */
static void record_outputs(cl_run *r, double t)
{
    const cl_plan *pl = &r->plan;
    int k;
    r->row[0] = t;
    for (k = 0; k < r->n_rec_out; k++) {
        int j = r->rec_out[k];
        r->row[1 + j] = r->state[pl->rec_slot[j]];
    }
}

/* Row end: the recorded inputs applied over the step; move to the next row. */
static void record_inputs(cl_run *r)
{
    const cl_plan *pl = &r->plan;
    int k;
    for (k = 0; k < r->n_rec_in; k++) {
        int j = r->rec_in[k];
        r->row[1 + j] = r->state[pl->rec_slot[j]];
    }
    r->row += 1 + pl->n_rec;
}

/* Every instance sets its inputs and steps from t_n: Jacobi (all set, then all step) or
 * Gauss-Seidel (each in turn, from the latest outputs). */
static int step_instances(cl_run *r, long long n, double t, cl_error *err)
{
    const cl_plan *pl = &r->plan;
    int code = CL_OK, k;
    if (pl->jacobi) {
        for (k = 0; k < pl->n_inst && code == CL_OK; k++) {
            code = set_inputs(r, pl->order[k], n, t, err);
        }
        for (k = 0; k < pl->n_inst && code == CL_OK; k++) {
            code = step_and_get(r, pl->order[k], n, t, err);
        }
    } else {
        for (k = 0; k < pl->n_inst && code == CL_OK; k++) {
            code = set_inputs(r, pl->order[k], n, t, err);
            if (code == CL_OK) {
                code = step_and_get(r, pl->order[k], n, t, err);
            }
        }
    }
    return code;
}

/* Step n: record (at recording steps), step every instance, stop at a logged error. */
static int take_step(cl_run *r, long long n, cl_error *err)
{
    const cl_plan *pl = &r->plan;
    double t = pl->t0 + (double)n * pl->h;
    int code, rec = r->countdown == 0;
    if (rec) {
        r->countdown = pl->record_every;
    }
    r->countdown--;
    if (rec) {
        if ((code = fetch_extras(r, t, err)) != CL_OK) {
            return code;
        }
        record_outputs(r, t);
    }
    if ((code = step_instances(r, n, t, err)) != CL_OK) {
        return code;
    }
    if (rec) {
        record_inputs(r);
    }
    if (r->first_error >= 0) {
        return check_logged(r, t, err);
    }
    return CL_OK;
}

/* Pace the run with p (started, owned by the caller, outliving the run); NULL: unpaced. */
int cloop_attach_pacer(cl_run *r, cl_pacer *p)
{
    if (r == NULL || r->stage != STAGE_STEPPING || (p != NULL && !p->started)) {
        return CL_BAD_PLAN;
    }
    r->pacer = p;
    return CL_OK;
}

/* The pacer's budget was exceeded: the error (Python words it from cloop_pacer_stats). */
static int pace_failure(cl_run *r, cl_error *err)
{
    cl_pace_stats s;
    cloop_pacer_stats(r->pacer, &s);
    return set_error(err, CL_REALTIME_ERROR, -1, -1,
                     r->plan.t0 + (double)(s.failed_step + 1) * r->plan.h,
                     "the overrun budget was exceeded at step %lld", s.failed_step + 1);
}

/* Paced steps up to step `end` (pace.c): the pending wait first, then each step and the
 * wait for its deadline; returns right after the work of the first step whose deadline
 * is past the pacer's slice, or of the chunk's last step, with its wait pending (the
 * caller's work happens in its slack). */
static int paced_steps(cl_run *r, long long end, cl_error *err)
{
    cl_pacer *p = r->pacer;
    long long slice_end;
    pace_origin(p);
    slice_end = pace_now(p) + (long long)(p->cfg.slice * 1e9);
    int exceeded = 0, code;
    if (pace_wait(p, slice_end, &exceeded)) {
        return CL_OK;
    }
    while (!exceeded && r->n < end) {
        if ((code = take_step(r, r->n, err)) != CL_OK) {
            return code;
        }
        r->n++;
        p->pending = 1; /* its deadline: r->n h; past the slice: return with the wait */
        if (r->n >= end || r->n * p->h_ns >= slice_end || pace_wait(p, slice_end, &exceeded)) {
            return CL_OK;
        }
    }
    return exceeded ? pace_failure(r, err) : CL_OK;
}

/* Take up to max_steps steps; *done receives the steps taken in total. Paced (a pacer
 * attached), the call returns within the pacer's slice, perhaps with fewer steps. */
int cloop_step(cl_run *r, long long max_steps, long long *done, cl_error *err)
{
    const cl_plan *pl;
    long long n, end;
    int code = CL_OK;
    if (r == NULL || r->stage != STAGE_STEPPING) {
        return wrong_stage(r, "cloop_step outside the stepping stage", err);
    }
    pl = &r->plan;
    end = max_steps > pl->n_steps - r->n ? pl->n_steps : r->n + max_steps;
    if (r->pacer != NULL) {
        code = paced_steps(r, end, err);
        n = r->n;
    } else {
        for (n = r->n; n < end; n++) {
            if ((code = take_step(r, n, err)) != CL_OK) {
                break;
            }
        }
        r->n = n;
    }
    if (done != NULL) {
        *done = n;
    }
    if (code == CL_OK && r->log_overflow) {
        code = set_error(err, CL_NO_MEMORY, -1, -1, pl->t0 + (double)n * pl->h,
                         "out of memory for the FMUs' log messages");
    }
    return end_with(r, code, err);
}

/* eval_inputs at the stop time (factor and offset always, the sources' sample `last`),
 * each instance's checked. */
static int evaluate_final_inputs(cl_run *r, long long last, double t_stop, cl_error *err)
{
    const cl_plan *pl = &r->plan;
    int i, j, code;
    for (i = 0; i < pl->n_inst; i++) {
        const cl_instance *p = &pl->inst[i];
        double *in = r->state + p->in_slot;
        for (j = 0; j < p->n_in; j++) {
            int c = p->in_src_slot[j], m = p->in_source[j];
            double v = 0.0;
            if (c >= 0) {
                v = r->state[c] * p->in_factor[j] + p->in_offset[j];
            }
            if (m >= 0) {
                v = c >= 0 ? v + pl->src[m][last] : pl->src[m][last];
            }
            in[j] = v;
        }
        if ((code = check_inputs(r, i, t_stop, err)) != CL_OK) {
            return code;
        }
    }
    return CL_OK;
}

/* The row of the stop time: the recorded values, the inputs from the final outputs. */
static int record_final_row(cl_run *r, double t_stop, cl_error *err)
{
    const cl_plan *pl = &r->plan;
    double *row = r->row; /* the row after the last one written */
    long long last = pl->n_steps - r->src_base;
    int j, code;
    if ((code = fetch_extras(r, t_stop, err)) != CL_OK) {
        return code;
    }
    if ((code = evaluate_final_inputs(r, last, t_stop, err)) != CL_OK) {
        return code;
    }
    row[0] = t_stop;
    for (j = 0; j < pl->n_rec; j++) {
        row[1 + j] = r->state[pl->rec_slot[j]];
    }
    return CL_OK;
}

/* After the last step: the final row (if the stop time is a recording time), then
 * fmi2Terminate for every instance. */
int cloop_finish(cl_run *r, cl_error *err)
{
    const cl_plan *pl;
    double t_stop;
    int i, code;
    if (r == NULL || r->stage != STAGE_STEPPING || r->n != r->plan.n_steps) {
        return wrong_stage(r, "cloop_finish before the last step", err);
    }
    pl = &r->plan;
    t_stop = pl->t0 + (double)pl->n_steps * pl->h;
    if (pl->n_steps % pl->record_every == 0
        && (code = record_final_row(r, t_stop, err)) != CL_OK) {
        return end_with(r, code, err);
    }
    for (i = 0; i < pl->n_inst; i++) {
        Instance *q = &r->inst[i];
        int s = (int)q->lib->terminate(q->comp);
        if (s > fmi2Warning) {
            return end_with(r, fail(r, i, "fmi2Terminate", s, t_stop, -1, err), err);
        }
        q->initialized = 0;
    }
    r->stage = STAGE_DONE;
    return CL_OK;
}

/* Record the rows of the next cloop_step (or cloop_finish) call from `rows` on, and read
 * sample n of source m at plan.src[m][n - src_base] (the caller refills the sources'
 * buffers in place between calls). Streamed recording: the caller hands the rows of
 * each call to its writer and points the loop at the start of the buffer again. */
int cloop_set_chunk(cl_run *r, double *rows, long long src_base, cl_error *err)
{
    if (r == NULL || rows == NULL || src_base < 0) {
        return set_error(err, CL_BAD_PLAN, -1, -1, 0.0, "cloop_set_chunk: bad arguments");
    }
    r->row = rows;
    r->src_base = src_base;
    return CL_OK;
}

long long cloop_log_size(const cl_run *r)
{
    return r != NULL ? r->n_log : 0;
}

/* Entry k of the log: instance index, status, category, message (owned by the run). */
int cloop_log_entry(const cl_run *r, long long k, int *inst, int *status, const char **category,
                    const char **message)
{
    if (r == NULL || k < 0 || k >= r->n_log) {
        return 0;
    }
    *inst = r->log[k].inst;
    *status = r->log[k].status;
    *category = r->log[k].category;
    *message = r->log[k].message;
    return 1;
}

/* Terminate (if initialised and not failed) and free every instance (Master._shutdown:
 * one that returned fmi2Fatal is not called again) and close the libraries. What the
 * FMUs log meanwhile is kept. Safe at any stage and more than once; never fails. */
void cloop_shutdown(cl_run *r)
{
    int i;
    if (r == NULL) {
        return;
    }
    for (i = 0; i < r->plan.n_inst; i++) {
        Instance *q = &r->inst[i];
        if (q->comp != NULL && q->instantiated && !q->fatal) {
            if (q->initialized && !q->failed) {
                q->lib->terminate(q->comp);
            }
            q->lib->free_instance(q->comp);
        }
        q->comp = NULL;
        q->instantiated = q->initialized = 0;
    }
    for (i = 0; i < r->n_libs; i++) {
        if (r->libs[i].handle != NULL) {
            dlclose(r->libs[i].handle);
            r->libs[i].handle = NULL;
        }
    }
    if (r->stage != STAGE_FAILED) {
        r->stage = STAGE_DONE;
    }
}

/* cloop_shutdown, then release the run and its log. */
void cloop_free(cl_run *r)
{
    if (r == NULL) {
        return;
    }
    cloop_shutdown(r);
    release_run(r);
}
