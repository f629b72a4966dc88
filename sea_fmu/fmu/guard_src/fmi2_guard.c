/*
 * fmi2_guard.c - an FMI 2.0 co-simulation front for pythonfmu's export library.
 *
 * pythonfmu 0.7's binary trusts its host: a NULL, freed or foreign FMU state is
 * dereferenced, any Python exception becomes fmi2Fatal after the instance's
 * Python objects were released (PySlaveInstance::handle_py_exception calls
 * cleanPyObject and leaves the pointers dangling), and the next call - even
 * fmi2FreeInstance, whose destructor releases them again - crashes the host.
 * It also accepts any call in any order and any GUID.
 *
 * This library is what the host loads as binaries/linux64/<model>.so. It loads
 * pythonfmu's library, shipped beside it as <model>_pythonfmu.so, with
 * RTLD_LOCAL and forwards every fmi2 function to it after checking:
 *
 *  - the component: only instances this library created and has not freed;
 *  - the FMI 2.0 co-simulation state machine (instantiated, initialization
 *    mode, stepComplete, stepFailed, terminated, error): a call the standard
 *    does not allow in the current state returns fmi2Error with the reason;
 *  - NULL pointers where the standard wants arrays, strings or states, and
 *    strings that are not UTF-8 (pythonfmu builds Python strings from them);
 *  - FMU states: the host gets handles of this library, kept in a list per
 *    instance, so a state of another instance, a freed one or garbage is
 *    refused without being dereferenced; serialised states carry a header
 *    (magic, format, model identifier, GUID, the state machine's mode, payload
 *    size and FNV-1a checksum) in front of pythonfmu's bytes, checked before
 *    the payload reaches pythonfmu;
 *  - the GUID and the interface type at fmi2Instantiate.
 *
 * The slave reports rejections by logging them with status fmi2Error (its
 * calls cannot return one safely, see fmu_src/seafmu_slave_base.py): a call
 * that returned fmi2OK but logged such a message returns fmi2Error here. A
 * doStep the slave refused returns fmi2Discard and puts the instance in
 * stepFailed, where (as the standard says) only fmi2SetFMUstate, fmi2Terminate,
 * fmi2Reset, fmi2FreeInstance, the getters and the status functions are
 * allowed. After pythonfmu returned fmi2Fatal the instance is dead: nothing of
 * pythonfmu is called for it again, not even fmi2FreeInstance (its objects
 * were already released); fmi2FreeInstance frees this library's part only.
 *
 * pythonfmu always runs with logging on; messages of status fmi2Error and
 * above reach the host whatever its logging settings, the others only with
 * logging on (and, if the host named categories, in one of them). A message
 * reaches the host's logger as its format argument with every '%' doubled, so
 * a host that formats it prints the text and one that does not (fmpy) reads it.
 *
 * Process exit. Two defects of the exit-time code make C hosts (fmusim,
 * OMSimulator) die after complete results with "free(): corrupted unsorted
 * chunks" (rc 134) or SIGSEGV (rc 139), as the heap's layout (the working
 * directory's length alone changes it) decides:
 *
 *  1. pythonfmu 0.7 (PySlaveInstance.cpp) keeps its interpreter in a
 *     namespace-scope std::shared_ptr<PyState> and releases it twice: exit()
 *     runs the atexit list, where the shared_ptr's static destructor frees the
 *     PyState (the 128-byte make_shared block), and then _dl_fini runs the
 *     library's __attribute__((destructor)), whose `pyState = nullptr` works on
 *     the destroyed shared_ptr, reads the freed use count and may destroy the
 *     PyState again (valgrind: invalid read in finalizePythonInterpreter of a
 *     block free'd by __run_exit_handlers).
 *  2. When pythonfmu initialised Python, ~PyState runs Py_Finalize in its
 *     worker thread, and extension modules do not all survive finalization:
 *     scipy 1.17's _uarray frees its BackendNotImplementedError type in its
 *     module's m_free while the module dict still holds it (valgrind: invalid
 *     read in free_keys_object from _PyGC_CollectNoFail in Py_FinalizeEx; the
 *     defect of Quansight-Labs/uarray PR 271; CPython documents that modules
 *     may not survive Py_FinalizeEx).
 *
 * So the guard owns the interpreter's lifetime. Before pythonfmu's first
 * instance it initialises Python itself if the host has not (Py_InitializeEx(0):
 * no Python signal handlers in a C host, so Ctrl-C still reaches the host) and
 * releases the GIL; pythonfmu then sees an initialised interpreter and never
 * finalizes it (its PyState worker ends at once). The interpreter is not
 * finalized at exit at all - the process's memory goes with it - but Python's
 * sys.stdout and sys.stderr are flushed. And after loading pythonfmu's library
 * (after its static destructors were registered) the guard registers with
 * atexit() a handler that calls pythonfmu's exported finalizePythonInterpreter;
 * atexit handlers run in reverse order of registration, so it runs first: the
 * one PyState is released once (it only joins the finished worker) and the
 * shared_ptr is left empty for the static destructor and the ELF destructor
 * that follow. The guard pins itself (RTLD_NODELETE) so the handler is still
 * mapped at exit. In a Python host (fmpy) the host owns the interpreter; the
 * handler only releases the PyState. Python is never finalized at the last
 * fmi2FreeInstance either: a host may instantiate again, and numpy cannot be
 * imported into a second interpreter.
 *
 * Built by sea_fmu.fmu.build with -DSEAFMU_MODEL="..." -DSEAFMU_GUID="..."
 * -DSEAFMU_CAN_GET_SET_STATE=0|1 -DSEAFMU_CAN_SERIALIZE=0|1.
 */

#define _GNU_SOURCE /* dladdr */

#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef SEAFMU_MODEL
#error "define SEAFMU_MODEL (the model identifier)"
#endif
#ifndef SEAFMU_GUID
#error "define SEAFMU_GUID (the guid of the model description)"
#endif
#ifndef SEAFMU_CAN_GET_SET_STATE
#define SEAFMU_CAN_GET_SET_STATE 1
#endif
#ifndef SEAFMU_CAN_SERIALIZE
#define SEAFMU_CAN_SERIALIZE 1
#endif

/* ------------------------------------------------------------------ modes */

typedef enum {
    M_INSTANTIATED = 1 << 0,
    M_INIT = 1 << 1,
    M_STEP_COMPLETE = 1 << 2,
    M_STEP_FAILED = 1 << 3,
    M_TERMINATED = 1 << 4,
    M_ERROR = 1 << 5,
    M_FATAL = 1 << 6
} Mode;

/* Where each function is allowed (FMI 2.0.x, section 4.2.4; no stepInProgress
 * or stepCanceled here: doStep never returns fmi2Pending). */
#define ANY_LIVE (M_INSTANTIATED | M_INIT | M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED | M_ERROR)
#define MASK_SETUP M_INSTANTIATED
#define MASK_ENTER_INIT M_INSTANTIATED
#define MASK_EXIT_INIT M_INIT
#define MASK_TERMINATE (M_STEP_COMPLETE | M_STEP_FAILED)
#define MASK_RESET ANY_LIVE
#define MASK_GET (M_INIT | M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED | M_ERROR)
#define MASK_SET (M_INSTANTIATED | M_INIT | M_STEP_COMPLETE)
#define MASK_STATE ANY_LIVE
#define MASK_DIRECTIONAL (M_INIT | M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED | M_ERROR)
#define MASK_INPUT_DERIVATIVES (M_INSTANTIATED | M_INIT | M_STEP_COMPLETE)
#define MASK_OUTPUT_DERIVATIVES (M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED | M_ERROR)
#define MASK_DO_STEP M_STEP_COMPLETE
#define MASK_STATUS (M_STEP_COMPLETE | M_STEP_FAILED | M_TERMINATED)

static const char *mode_name(unsigned mode)
{
    switch (mode) {
    case M_INSTANTIATED: return "instantiated";
    case M_INIT: return "initializationMode";
    case M_STEP_COMPLETE: return "stepComplete";
    case M_STEP_FAILED: return "stepFailed";
    case M_TERMINATED: return "terminated";
    case M_ERROR: return "error";
    case M_FATAL: return "fatal";
    default: return "unknown";
    }
}

/* ------------------------------------------------------------------ the inner library */

typedef struct {
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2DoStepTYPE *DoStep;
} InnerApi;

/* load_inner fills InnerApi as an array of function pointers */
typedef char inner_api_is_an_array[sizeof(InnerApi) == 22 * sizeof(fmi2DoStepTYPE *) ? 1 : -1];

static InnerApi api;
static int api_loaded = 0;
static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static const char anchor = 0; /* an address inside this library, for dladdr */

/* Path of this library (from dladdr), or NULL. */
static const char *own_path(void)
{
    Dl_info info;
    if (dladdr(&anchor, &info) == 0 || info.dli_fname == NULL) {
        return NULL;
    }
    return info.dli_fname;
}

/* ------------------------------------------------------------------ process exit */

/* The parts of Python's C API the guard calls (see "Process exit" above), found in the
 * process (libpython is loaded: pythonfmu's library needs it). */
typedef struct {
    int (*IsInitialized)(void);
    void (*InitializeEx)(int);
    void *(*SaveThread)(void);
    int (*GILStateEnsure)(void);
    void (*GILStateRelease)(int);
    int (*RunSimpleStringFlags)(const char *, void *);
} PythonApi;

typedef void FinalizeFunction(void);
static FinalizeFunction *inner_finalize = NULL; /* pythonfmu's finalizePythonInterpreter */
static PythonApi py;
static int own_interpreter = 0; /* 1: this guard initialised Python */

static void *symbol(void *lib, const char *name)
{
    return dlsym(lib, name);
}

static int python_api(PythonApi *p)
{
    void *f[6];
    static const char *const names[] = {"Py_IsInitialized", "Py_InitializeEx",
        "PyEval_SaveThread", "PyGILState_Ensure", "PyGILState_Release",
        "PyRun_SimpleStringFlags"};
    size_t i;
    for (i = 0; i < 6; i++) {
        if ((f[i] = symbol(RTLD_DEFAULT, names[i])) == NULL) {
            return 0;
        }
    }
    memcpy(&p->IsInitialized, &f[0], sizeof f[0]);
    memcpy(&p->InitializeEx, &f[1], sizeof f[1]);
    memcpy(&p->SaveThread, &f[2], sizeof f[2]);
    memcpy(&p->GILStateEnsure, &f[3], sizeof f[3]);
    memcpy(&p->GILStateRelease, &f[4], sizeof f[4]);
    memcpy(&p->RunSimpleStringFlags, &f[5], sizeof f[5]);
    return 1;
}

static void at_exit(void)
{
    if (own_interpreter && py.IsInitialized()) {
        int gil = py.GILStateEnsure();
        py.RunSimpleStringFlags("import sys\nfor _f in (sys.stdout, sys.stderr):\n"
                                "    try:\n        _f.flush()\n    except Exception:\n"
                                "        pass\n", NULL);
        py.GILStateRelease(gil);
    }
    if (inner_finalize != NULL) {
        inner_finalize(); /* once: the shared_ptr is empty afterwards */
    }
}

/* Called once, right after pythonfmu's library was loaded (after its static destructors
 * were registered): own the interpreter, pin this library, register at_exit. */
static void own_the_exit(void *lib, const char *self)
{
    void *sym = symbol(lib, "finalizePythonInterpreter");
    if (python_api(&py) && !py.IsInitialized()) {
        py.InitializeEx(0);
        (void)py.SaveThread(); /* the GIL is free for pythonfmu's PyGILState_Ensure */
        own_interpreter = 1;
    }
    if (sym == NULL || dlopen(self, RTLD_LAZY | RTLD_NOLOAD | RTLD_NODELETE) == NULL) {
        return; /* not pythonfmu 0.7's library, or not pinned: leave its exit as it is */
    }
    memcpy(&inner_finalize, &sym, sizeof sym);
    atexit(at_exit);
}

/* Load pythonfmu's library (once); on failure write the reason to why. */
static int load_inner(char *why, size_t n)
{
    static const char *const names[] = {
        "fmi2Instantiate", "fmi2FreeInstance", "fmi2SetupExperiment",
        "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
        "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString",
        "fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString",
        "fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
        "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
        "fmi2DoStep"};
    const char *self;
    const char *slash;
    char path[4096];
    void *lib;
    size_t i;
    InnerApi loaded;
    int ok = 1;

    pthread_mutex_lock(&lock);
    if (api_loaded) {
        pthread_mutex_unlock(&lock);
        return 1;
    }
    self = own_path();
    slash = self != NULL ? strrchr(self, '/') : NULL;
    if (slash == NULL
        || (size_t)snprintf(path, sizeof path, "%.*s/%s_pythonfmu.so", (int)(slash - self), self,
                            SEAFMU_MODEL) >= sizeof path) {
        snprintf(why, n, "cannot find the folder of the FMU's library");
        pthread_mutex_unlock(&lock);
        return 0;
    }
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL); /* never closed: pythonfmu keeps a thread */
    if (lib == NULL) {
        const char *err = dlerror();
        snprintf(why, n, "cannot load %s: %s", path, err != NULL ? err : "unknown error");
        pthread_mutex_unlock(&lock);
        return 0;
    }
    for (i = 0; i < sizeof names / sizeof names[0]; i++) {
        void *sym = dlsym(lib, names[i]);
        if (sym == NULL) {
            snprintf(why, n, "%s has no %s", path, names[i]);
            ok = 0;
            break;
        }
        /* InnerApi is a sequence of function pointers in the order of names */
        memcpy((char *)&loaded + i * sizeof(fmi2DoStepTYPE *), &sym, sizeof sym);
    }
    if (ok) {
        api = loaded;
        api_loaded = 1;
        own_the_exit(lib, self);
    }
    pthread_mutex_unlock(&lock);
    return ok;
}

/* ------------------------------------------------------------------ instances and states */

typedef struct State {
    struct State *next;
    fmi2FMUstate inner;
    unsigned mode; /* the mode when it was taken: restored with it */
} State;

typedef struct Instance {
    struct Instance *next; /* registry of live instances */
    fmi2Component inner;
    unsigned mode;
    fmi2CallbackFunctions host;  /* the host's callbacks (a copy) */
    fmi2CallbackFunctions mine;  /* given to pythonfmu: our logger, env = this instance */
    char *name;
    int logging_on;
    size_t n_categories;
    char **categories;
    fmi2Status worst;    /* worst status pythonfmu logged during the current call */
    State *states;
    double last_time;    /* end of the last successful step (fmi2LastSuccessfulTime) */
    char failure[512];   /* what put the instance in stepFailed or error */
} Instance;

static Instance *instances = NULL;

static Instance *lookup(fmi2Component c)
{
    Instance *in;
    if (c == NULL) {
        return NULL;
    }
    pthread_mutex_lock(&lock);
    for (in = instances; in != NULL && (fmi2Component)in != c; in = in->next) {
    }
    pthread_mutex_unlock(&lock);
    return in;
}

static State *find_state(const Instance *in, fmi2FMUstate s)
{
    State *st;
    for (st = in->states; st != NULL && (fmi2FMUstate)st != s; st = st->next) {
    }
    return st;
}

/* ------------------------------------------------------------------ logging */

static int category_on(const Instance *in, fmi2String category)
{
    size_t i;
    if (!in->logging_on) {
        return 0;
    }
    if (in->n_categories == 0) {
        return 1;
    }
    for (i = 0; i < in->n_categories; i++) {
        if (category != NULL && strcmp(in->categories[i], category) == 0) {
            return 1;
        }
    }
    return 0;
}

/* The message as the host's logger gets it: the standard's logger takes a printf
 * format, and Python hosts (fmpy) cannot read its extra arguments, so the text is
 * the format, with every '%' doubled (a formatting host prints it once). */
static void escape_percent(const char *text, char *out, size_t size)
{
    size_t j = 0;
    for (; *text != '\0' && j + 2 < size; text++) {
        if (*text == '%') {
            out[j++] = '%';
        }
        out[j++] = *text;
    }
    out[j] = '\0';
}

static void forward(const Instance *in, fmi2Status status, fmi2String category, fmi2String text)
{
    char message[2048];
    if (in->host.logger != NULL && (status >= fmi2Error || category_on(in, category))) {
        escape_percent(text, message, sizeof message);
        in->host.logger(in->host.componentEnvironment, in->name, status, category, message);
    }
}

static const char *category_of(fmi2Status status)
{
    switch (status) {
    case fmi2OK: return "logAll";
    case fmi2Warning: return "logStatusWarning";
    case fmi2Discard: return "logStatusDiscard";
    case fmi2Error: return "logStatusError";
    default: return "logStatusFatal";
    }
}

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
static void guard_log(Instance *in, fmi2Status status, const char *format, ...)
{
    char text[1024];
    int head;
    va_list args;
    head = snprintf(text, sizeof text, "%s '%s': ", SEAFMU_MODEL, in->name);
    if (head < 0 || (size_t)head >= sizeof text) {
        head = 0;
    }
    va_start(args, format);
    vsnprintf(text + head, sizeof text - (size_t)head, format, args);
    va_end(args);
    forward(in, status, category_of(status), text);
}

/* The logger pythonfmu calls: message is the text itself (pythonfmu does not format). */
static void inner_logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                         fmi2String category, fmi2String message, ...)
{
    Instance *in = (Instance *)env;
    (void)name;
    if (in == NULL) {
        return;
    }
    if (status > in->worst && status <= fmi2Fatal) {
        in->worst = status;
    }
    forward(in, status, category, message != NULL ? message : "");
}

/* ------------------------------------------------------------------ checks */

static int utf8_ok(const char *s)
{
    const unsigned char *p = (const unsigned char *)s;
    while (*p) {
        unsigned c = *p++;
        int more;
        unsigned min;
        unsigned cp;
        if (c < 0x80) {
            continue;
        } else if ((c & 0xE0) == 0xC0) {
            more = 1, min = 0x80, cp = c & 0x1F;
        } else if ((c & 0xF0) == 0xE0) {
            more = 2, min = 0x800, cp = c & 0x0F;
        } else if ((c & 0xF8) == 0xF0) {
            more = 3, min = 0x10000, cp = c & 0x07;
        } else {
            return 0;
        }
        while (more-- > 0) {
            if ((*p & 0xC0) != 0x80) {
                return 0;
            }
            cp = (cp << 6) | (*p++ & 0x3F);
        }
        if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) {
            return 0;
        }
    }
    return 1;
}

/* The instance of c if fn is allowed in its mode, else NULL (logged, mode -> error). */
static Instance *enter(fmi2Component c, const char *fn, unsigned mask)
{
    Instance *in = lookup(c);
    if (in == NULL) {
        return NULL; /* not an instance of this FMU (NULL, freed or foreign): no logger */
    }
    if (in->mode == M_FATAL) {
        guard_log(in, fmi2Error, "%s: the instance is dead after fmi2Fatal; only "
                  "fmi2FreeInstance may be called", fn);
        return NULL;
    }
    if (!(in->mode & mask)) {
        if (in->mode == M_STEP_FAILED || in->mode == M_ERROR) {
            guard_log(in, fmi2Error, "%s is not allowed in state %s (%s); allowed now: "
                      "fmi2SetFMUstate, fmi2Reset, fmi2FreeInstance%s", fn,
                      mode_name(in->mode), in->failure,
                      in->mode == M_STEP_FAILED ? ", fmi2Terminate, the getters" : "");
        } else {
            guard_log(in, fmi2Error, "%s is not allowed in state %s", fn, mode_name(in->mode));
        }
        if (in->mode != M_ERROR) {
            snprintf(in->failure, sizeof in->failure, "%s was called in state %s", fn,
                     mode_name(in->mode));
        }
        in->mode = M_ERROR;
        return NULL;
    }
    in->worst = fmi2OK;
    return in;
}

/* Refuse the call: logged, mode -> error. */
#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
static fmi2Status refuse(Instance *in, const char *fn, const char *format, ...)
{
    char text[400];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    guard_log(in, fmi2Error, "%s: %s", fn, text);
    snprintf(in->failure, sizeof in->failure, "%s returned fmi2Error: %s", fn, text);
    in->mode = M_ERROR;
    return fmi2Error;
}

/* The status of a forwarded call: fmi2Error if the slave logged an error. */
static fmi2Status finish(Instance *in, const char *fn, fmi2Status status)
{
    if (status == fmi2Fatal || in->worst == fmi2Fatal) {
        in->mode = M_FATAL;
        guard_log(in, fmi2Fatal, "%s: pythonfmu returned fmi2Fatal; this instance is not "
                  "called again", fn);
        return fmi2Fatal;
    }
    if ((status == fmi2OK || status == fmi2Warning) && in->worst >= fmi2Error) {
        status = fmi2Error;
    }
    if (status == fmi2Error) {
        snprintf(in->failure, sizeof in->failure, "%s returned fmi2Error (see the message "
                 "logged before)", fn);
        in->mode = M_ERROR;
    } else if (status != fmi2OK && status != fmi2Warning && status != fmi2Discard) {
        in->mode = M_ERROR; /* pending or a status that is not FMI 2.0 */
        status = fmi2Error;
    }
    return status;
}

#define NEED(cond, fn, what) \
    do { if (!(cond)) return refuse(in, fn, "%s", what); } while (0)

/* ------------------------------------------------------------------ inquiry */

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

/* ------------------------------------------------------------------ life cycle */

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
static void say(const fmi2CallbackFunctions *f, fmi2String name, const char *format, ...)
{
    char text[1024];
    va_list args;
    if (f == NULL || f->logger == NULL) {
        return;
    }
    char message[2048];
    va_start(args, format);
    vsnprintf(text, sizeof text, format, args);
    va_end(args);
    escape_percent(text, message, sizeof message);
    f->logger(f->componentEnvironment, name != NULL ? name : "", fmi2Error, "logStatusError",
              message);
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

static void free_categories(Instance *in)
{
    size_t i;
    for (i = 0; i < in->n_categories; i++) {
        free(in->categories[i]);
    }
    free(in->categories);
    in->categories = NULL;
    in->n_categories = 0;
}

/* fmi2Instantiate's arguments: a UTF-8 instance name, co-simulation, this build's GUID;
 * 1 (with the reason said through the host's logger) when they are refused. */
static int instantiate_refused(const fmi2CallbackFunctions *functions, fmi2String instanceName,
                               fmi2Type fmuType, fmi2String fmuGUID)
{
    if (instanceName == NULL || !utf8_ok(instanceName)) {
        say(functions, NULL, "%s: fmi2Instantiate: the instance name is %s", SEAFMU_MODEL,
            instanceName == NULL ? "NULL" : "not UTF-8");
        return 1;
    }
    if (fmuType != fmi2CoSimulation) {
        say(functions, instanceName, "%s '%s': fmi2Instantiate: this FMU supports "
            "co-simulation only (fmuType = %d)", SEAFMU_MODEL, instanceName, (int)fmuType);
        return 1;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, SEAFMU_GUID) != 0) {
        say(functions, instanceName, "%s '%s': fmi2Instantiate: wrong GUID %s%s%s; this FMU's "
            "is %s (is the modelDescription.xml of another build?)", SEAFMU_MODEL, instanceName,
            fmuGUID == NULL ? "" : "'", fmuGUID == NULL ? "NULL" :
            (utf8_ok(fmuGUID) ? fmuGUID : "(not UTF-8)"), fmuGUID == NULL ? "" : "'",
            SEAFMU_GUID);
        return 1;
    }
    return 0;
}

/* The FMU's own resources/ folder, from this library's path (three folders up, the
 * FMU's root: <root>/binaries/<platform>/<library>); "" when it cannot be found. */
static void own_resources(char *resources, size_t size)
{
    const char *self = own_path();
    resources[0] = '\0';
    if (self != NULL) {
        const char *cut = self + strlen(self);
        int slashes = 0;
        while (cut > self && slashes < 3) {
            if (*--cut == '/') {
                slashes++;
            }
        }
        if (slashes == 3 && (size_t)(cut - self) + sizeof "/resources" < size) {
            memcpy(resources, self, (size_t)(cut - self));
            strcpy(resources + (cut - self), "/resources");
        }
    }
}

/* The resource location to hand on: the host's (UTF-8), or with none the FMU's own
 * (written into `resources`); NULL (said) when neither will do. */
static fmi2String resource_location(const fmi2CallbackFunctions *functions,
                                    fmi2String instanceName, fmi2String fmuResourceLocation,
                                    char *resources, size_t size)
{
    if (fmuResourceLocation == NULL) {
        own_resources(resources, size);
        if (resources[0] == '\0') {
            say(functions, instanceName, "%s '%s': fmi2Instantiate: no fmuResourceLocation "
                "and the FMU's folder cannot be found", SEAFMU_MODEL, instanceName);
            return NULL;
        }
        return resources;
    }
    if (!utf8_ok(fmuResourceLocation)) {
        say(functions, instanceName, "%s '%s': fmi2Instantiate: fmuResourceLocation is not "
            "UTF-8", SEAFMU_MODEL, instanceName);
        return NULL;
    }
    return fmuResourceLocation;
}

/* A new guard instance in M_INSTANTIATED, its logger between pythonfmu and the host's;
 * NULL (said) when out of memory. */
static Instance *new_instance(const fmi2CallbackFunctions *functions, fmi2String instanceName,
                              fmi2Boolean loggingOn)
{
    Instance *in = (Instance *)calloc(1, sizeof *in);
    if (in == NULL || (in->name = copy_string(instanceName)) == NULL) {
        free(in);
        say(functions, instanceName, "%s '%s': fmi2Instantiate: out of memory", SEAFMU_MODEL,
            instanceName);
        return NULL;
    }
    in->host = *functions;
    in->mine = *functions;
    in->mine.logger = inner_logger;
    in->mine.componentEnvironment = in;
    in->logging_on = loggingOn != fmi2False;
    in->mode = M_INSTANTIATED;
    in->worst = fmi2OK;
    return in;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    char why[4300];
    char resources[4096];
    Instance *in;

    if (functions == NULL || functions->logger == NULL) {
        return NULL; /* the standard requires a logger; nothing to report through */
    }
    if (instantiate_refused(functions, instanceName, fmuType, fmuGUID)) {
        return NULL;
    }
    fmuResourceLocation = resource_location(functions, instanceName, fmuResourceLocation,
                                            resources, sizeof resources);
    if (fmuResourceLocation == NULL) {
        return NULL;
    }
    if (!load_inner(why, sizeof why)) {
        say(functions, instanceName, "%s '%s': fmi2Instantiate: %s", SEAFMU_MODEL, instanceName,
            why);
        return NULL;
    }
    in = new_instance(functions, instanceName, loggingOn);
    if (in == NULL) {
        return NULL;
    }
    in->inner = api.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation, &in->mine,
                                visible, fmi2True);
    if (in->inner == NULL) {
        say(functions, instanceName, "%s '%s': fmi2Instantiate: pythonfmu could not create the "
            "instance (see the messages before)", SEAFMU_MODEL, instanceName);
        free(in->name);
        free(in);
        return NULL;
    }
    pthread_mutex_lock(&lock);
    in->next = instances;
    instances = in;
    pthread_mutex_unlock(&lock);
    return in;
}

static void free_states(Instance *in, int call_inner)
{
    while (in->states != NULL) {
        State *st = in->states;
        in->states = st->next;
        if (call_inner && st->inner != NULL) {
            api.FreeFMUstate(in->inner, &st->inner);
        }
        free(st);
    }
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *in = lookup(c);
    Instance **link;
    if (in == NULL) {
        return;
    }
    pthread_mutex_lock(&lock);
    for (link = &instances; *link != NULL && *link != in; link = &(*link)->next) {
    }
    if (*link == in) {
        *link = in->next;
    }
    pthread_mutex_unlock(&lock);
    if (in->mode != M_FATAL) {
        free_states(in, 1);
        api.FreeInstance(in->inner);
    } else {
        free_states(in, 0); /* pythonfmu's objects are gone: leak their Python states */
    }
    free_categories(in);
    free(in->name);
    free(in);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    static const char fn[] = "fmi2SetDebugLogging";
    Instance *in = enter(c, fn, ANY_LIVE);
    char **copy = NULL;
    size_t i;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED(nCategories == 0 || categories != NULL, fn, "categories is NULL");
    if (nCategories > 0) {
        copy = (char **)calloc(nCategories, sizeof *copy);
        NEED(copy != NULL, fn, "out of memory");
        for (i = 0; i < nCategories; i++) {
            if (categories[i] == NULL || (copy[i] = copy_string(categories[i])) == NULL) {
                size_t j;
                for (j = 0; j < i; j++) {
                    free(copy[j]);
                }
                free(copy);
                return refuse(in, fn, "category %lu is NULL", (unsigned long)i);
            }
        }
    }
    free_categories(in);
    in->categories = copy;
    in->n_categories = nCategories;
    in->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    static const char fn[] = "fmi2SetupExperiment";
    Instance *in = enter(c, fn, MASK_SETUP);
    fmi2Status status;
    if (in == NULL) {
        return fmi2Error;
    }
    status = finish(in, fn, api.SetupExperiment(in->inner, toleranceDefined, tolerance,
                                                startTime, stopTimeDefined, stopTime));
    if (status <= fmi2Warning) {
        in->last_time = startTime;
    }
    return status;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    static const char fn[] = "fmi2EnterInitializationMode";
    Instance *in = enter(c, fn, MASK_ENTER_INIT);
    fmi2Status status;
    if (in == NULL) {
        return fmi2Error;
    }
    status = finish(in, fn, api.EnterInitializationMode(in->inner));
    if (status <= fmi2Warning) {
        in->mode = M_INIT;
    }
    return status;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    static const char fn[] = "fmi2ExitInitializationMode";
    Instance *in = enter(c, fn, MASK_EXIT_INIT);
    fmi2Status status;
    if (in == NULL) {
        return fmi2Error;
    }
    status = finish(in, fn, api.ExitInitializationMode(in->inner));
    if (status <= fmi2Warning) {
        in->mode = M_STEP_COMPLETE;
    }
    return status;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    static const char fn[] = "fmi2Terminate";
    Instance *in = enter(c, fn, MASK_TERMINATE);
    fmi2Status status;
    if (in == NULL) {
        return fmi2Error;
    }
    status = finish(in, fn, api.Terminate(in->inner));
    if (status <= fmi2Warning) {
        in->mode = M_TERMINATED;
    }
    return status;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    static const char fn[] = "fmi2Reset";
    Instance *in = enter(c, fn, MASK_RESET);
    fmi2Status status;
    if (in == NULL) {
        return fmi2Error;
    }
    status = finish(in, fn, api.Reset(in->inner));
    if (status <= fmi2Warning) {
        in->mode = M_INSTANTIATED;
        in->last_time = 0.0;
        in->failure[0] = '\0';
    }
    return status;
}

/* ------------------------------------------------------------------ get and set */

#define GETTER(Name, T)                                                                     \
    fmi2Status fmi2Get##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,    \
                             T value[])                                                     \
    {                                                                                       \
        static const char fn[] = "fmi2Get" #Name;                                           \
        Instance *in = enter(c, fn, MASK_GET);                                              \
        if (in == NULL) {                                                                   \
            return fmi2Error;                                                               \
        }                                                                                   \
        if (nvr == 0) {                                                                     \
            return fmi2OK;                                                                  \
        }                                                                                   \
        NEED(vr != NULL, fn, "vr is NULL");                                                 \
        NEED(value != NULL, fn, "value is NULL");                                           \
        return finish(in, fn, api.Get##Name(in->inner, vr, nvr, value));                    \
    }

GETTER(Real, fmi2Real)
GETTER(Integer, fmi2Integer)
GETTER(Boolean, fmi2Boolean)
GETTER(String, fmi2String)

#define SETTER(Name, T, CHECK)                                                              \
    fmi2Status fmi2Set##Name(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,    \
                             const T value[])                                               \
    {                                                                                       \
        static const char fn[] = "fmi2Set" #Name;                                           \
        Instance *in = enter(c, fn, MASK_SET);                                              \
        if (in == NULL) {                                                                   \
            return fmi2Error;                                                               \
        }                                                                                   \
        if (nvr == 0) {                                                                     \
            return fmi2OK;                                                                  \
        }                                                                                   \
        NEED(vr != NULL, fn, "vr is NULL");                                                 \
        NEED(value != NULL, fn, "value is NULL");                                           \
        CHECK                                                                               \
        return finish(in, fn, api.Set##Name(in->inner, vr, nvr, value));                    \
    }

SETTER(Real, fmi2Real, )
SETTER(Integer, fmi2Integer, )
SETTER(Boolean, fmi2Boolean, )
SETTER(String, fmi2String, {
    size_t i;
    for (i = 0; i < nvr; i++) {
        if (value[i] == NULL || !utf8_ok(value[i])) {
            return refuse(in, fn, "value[%lu] (value reference %u) is %s", (unsigned long)i,
                          (unsigned)vr[i], value[i] == NULL ? "NULL" : "not UTF-8");
        }
    }
})

/* ------------------------------------------------------------------ FMU states */

#define HEADER_SIZE 144
static const char STATE_MAGIC[8] = {'S', 'E', 'A', 'F', 'M', 'U', 'S', 'T'};
#define STATE_FORMAT 1u
#define MODEL_FIELD 64
#define GUID_FIELD 48

static void put_u32(unsigned char *p, uint32_t v)
{
    int i;
    for (i = 0; i < 4; i++) {
        p[i] = (unsigned char)(v >> (8 * i));
    }
}

static void put_u64(unsigned char *p, uint64_t v)
{
    int i;
    for (i = 0; i < 8; i++) {
        p[i] = (unsigned char)(v >> (8 * i));
    }
}

static uint32_t get_u32(const unsigned char *p)
{
    uint32_t v = 0;
    int i;
    for (i = 3; i >= 0; i--) {
        v = (v << 8) | p[i];
    }
    return v;
}

static uint64_t get_u64(const unsigned char *p)
{
    uint64_t v = 0;
    int i;
    for (i = 7; i >= 0; i--) {
        v = (v << 8) | p[i];
    }
    return v;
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

static int valid_mode(uint32_t mode)
{
    return mode == M_INSTANTIATED || mode == M_INIT || mode == M_STEP_COMPLETE
        || mode == M_STEP_FAILED || mode == M_TERMINATED || mode == M_ERROR;
}

/* The state handle *FMUstate of in for fn: NULL -> a new one is wanted (*fresh = 1). */
static fmi2Status state_slot(Instance *in, const char *fn, fmi2FMUstate *FMUstate, State **slot)
{
    *slot = NULL;
    if (FMUstate == NULL) {
        return refuse(in, fn, "FMUstate is NULL");
    }
    if (*FMUstate != NULL) {
        *slot = find_state(in, *FMUstate);
        if (*slot == NULL) {
            return refuse(in, fn, "*FMUstate is not a live state of this instance (another "
                          "instance's, freed, or garbage); pass NULL for a new state");
        }
    }
    return fmi2OK;
}

/* Keep inner as the state *FMUstate (a new handle, or replacing that of slot). */
static fmi2Status keep_state(Instance *in, const char *fn, fmi2FMUstate *FMUstate, State *slot,
                             fmi2FMUstate inner, unsigned mode)
{
    if (slot == NULL) {
        slot = (State *)calloc(1, sizeof *slot);
        if (slot == NULL) {
            api.FreeFMUstate(in->inner, &inner);
            return refuse(in, fn, "out of memory");
        }
        slot->next = in->states;
        in->states = slot;
    } else if (slot->inner != NULL) {
        api.FreeFMUstate(in->inner, &slot->inner);
    }
    slot->inner = inner;
    slot->mode = mode;
    *FMUstate = (fmi2FMUstate)slot;
    return fmi2OK;
}

#if SEAFMU_CAN_GET_SET_STATE
#define NEED_GET_SET(fn) do { } while (0)
#else
#define NEED_GET_SET(fn) return refuse(in, fn, "this FMU cannot save or restore its state " \
                                       "(canGetAndSetFMUstate = false)")
#endif
#if SEAFMU_CAN_SERIALIZE
#define NEED_SERIALIZE(fn) do { } while (0)
#else
#define NEED_SERIALIZE(fn) return refuse(in, fn, "this FMU cannot serialise its state " \
                                         "(canSerializeFMUstate = false)")
#endif

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    static const char fn[] = "fmi2GetFMUstate";
    Instance *in = enter(c, fn, MASK_STATE);
    State *slot;
    fmi2FMUstate inner = NULL;
    fmi2Status status;
    unsigned mode;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED_GET_SET(fn);
    if (state_slot(in, fn, FMUstate, &slot) != fmi2OK) {
        return fmi2Error;
    }
    mode = in->mode;
    status = finish(in, fn, api.GetFMUstate(in->inner, &inner));
    if (status > fmi2Warning || inner == NULL) {
        if (inner != NULL && in->mode != M_FATAL) {
            api.FreeFMUstate(in->inner, &inner);
        }
        return status > fmi2Warning ? status : refuse(in, fn, "pythonfmu returned no state");
    }
    return keep_state(in, fn, FMUstate, slot, inner, mode);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    static const char fn[] = "fmi2SetFMUstate";
    Instance *in = enter(c, fn, MASK_STATE);
    State *st;
    fmi2Status status;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED_GET_SET(fn);
    NEED(FMUstate != NULL, fn, "FMUstate is NULL");
    st = find_state(in, FMUstate);
    NEED(st != NULL, fn, "FMUstate is not a live state of this instance (another instance's, "
         "freed, or garbage)");
    status = finish(in, fn, api.SetFMUstate(in->inner, st->inner));
    if (status <= fmi2Warning) {
        in->mode = st->mode;
        if (st->mode != M_ERROR && st->mode != M_STEP_FAILED) {
            in->failure[0] = '\0';
        }
    }
    return status;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    static const char fn[] = "fmi2FreeFMUstate";
    Instance *in = enter(c, fn, MASK_STATE);
    State *slot;
    State **link;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED_GET_SET(fn);
    if (FMUstate != NULL && *FMUstate == NULL) {
        return fmi2OK; /* the standard: a NULL state is ignored */
    }
    if (state_slot(in, fn, FMUstate, &slot) != fmi2OK) {
        return fmi2Error;
    }
    for (link = &in->states; *link != slot; link = &(*link)->next) {
    }
    *link = slot->next;
    api.FreeFMUstate(in->inner, &slot->inner);
    free(slot);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    static const char fn[] = "fmi2SerializedFMUstateSize";
    Instance *in = enter(c, fn, MASK_STATE);
    State *st;
    size_t n = 0;
    fmi2Status status;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED_SERIALIZE(fn);
    NEED(size != NULL, fn, "size is NULL");
    NEED(FMUstate != NULL, fn, "FMUstate is NULL");
    st = find_state(in, FMUstate);
    NEED(st != NULL, fn, "FMUstate is not a live state of this instance");
    status = finish(in, fn, api.SerializedFMUstateSize(in->inner, st->inner, &n));
    if (status <= fmi2Warning) {
        *size = HEADER_SIZE + n;
    }
    return status;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size)
{
    static const char fn[] = "fmi2SerializeFMUstate";
    Instance *in = enter(c, fn, MASK_STATE);
    State *st;
    unsigned char *out = (unsigned char *)serializedState;
    size_t n = 0;
    fmi2Status status;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED_SERIALIZE(fn);
    NEED(FMUstate != NULL, fn, "FMUstate is NULL");
    st = find_state(in, FMUstate);
    NEED(st != NULL, fn, "FMUstate is not a live state of this instance");
    NEED(serializedState != NULL, fn, "serializedState is NULL");
    status = finish(in, fn, api.SerializedFMUstateSize(in->inner, st->inner, &n));
    if (status > fmi2Warning) {
        return status;
    }
    if (size < HEADER_SIZE || size - HEADER_SIZE < n) {
        return refuse(in, fn, "the buffer has %lu bytes, the state needs %lu "
                      "(fmi2SerializedFMUstateSize)", (unsigned long)size,
                      (unsigned long)(HEADER_SIZE + n));
    }
    in->worst = fmi2OK;
    status = finish(in, fn, api.SerializeFMUstate(in->inner, st->inner,
                                                  serializedState + HEADER_SIZE, n));
    if (status > fmi2Warning) {
        return status;
    }
    memset(out, 0, HEADER_SIZE);
    memcpy(out, STATE_MAGIC, sizeof STATE_MAGIC);
    put_u32(out + 8, STATE_FORMAT);
    put_u32(out + 12, st->mode);
    put_u64(out + 16, (uint64_t)n);
    put_u64(out + 24, fnv1a(out + HEADER_SIZE, n));
    strncpy((char *)out + 32, SEAFMU_MODEL, MODEL_FIELD - 1);
    strncpy((char *)out + 32 + MODEL_FIELD, SEAFMU_GUID, GUID_FIELD - 1);
    return status;
}

/* The text of a NUL-padded header field, made printable. */
static void field_text(const unsigned char *p, size_t n, char *out, size_t size)
{
    size_t i;
    for (i = 0; i < n && i + 1 < size && p[i] != 0; i++) {
        out[i] = (p[i] >= 0x20 && p[i] < 0x7F) ? (char)p[i] : '?';
    }
    out[i] = '\0';
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate)
{
    static const char fn[] = "fmi2DeSerializeFMUstate";
    Instance *in = enter(c, fn, MASK_STATE);
    const unsigned char *p = (const unsigned char *)serializedState;
    char model[MODEL_FIELD];
    char guid[GUID_FIELD];
    State *slot;
    fmi2FMUstate inner = NULL;
    fmi2Status status;
    uint64_t n;
    uint32_t mode;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED_SERIALIZE(fn);
    NEED(serializedState != NULL, fn, "serializedState is NULL");
    if (state_slot(in, fn, FMUstate, &slot) != fmi2OK) {
        return fmi2Error;
    }
    if (size < HEADER_SIZE || memcmp(p, STATE_MAGIC, sizeof STATE_MAGIC) != 0) {
        return refuse(in, fn, "not a serialised state of a sea-fmu FMU (%lu bytes%s)",
                      (unsigned long)size, size < HEADER_SIZE ? ", shorter than the header"
                      : ", no sea-fmu header");
    }
    if (get_u32(p + 8) != STATE_FORMAT) {
        return refuse(in, fn, "serialised state of format %lu, this FMU reads format %u",
                      (unsigned long)get_u32(p + 8), STATE_FORMAT);
    }
    field_text(p + 32, MODEL_FIELD, model, sizeof model);
    if (memchr(p + 32, 0, MODEL_FIELD) == NULL || strcmp(model, SEAFMU_MODEL) != 0) {
        return refuse(in, fn, "a serialised state of %s, not of %s", model, SEAFMU_MODEL);
    }
    field_text(p + 32 + MODEL_FIELD, GUID_FIELD, guid, sizeof guid);
    if (memchr(p + 32 + MODEL_FIELD, 0, GUID_FIELD) == NULL || strcmp(guid, SEAFMU_GUID) != 0) {
        return refuse(in, fn, "a serialised state of another build of %s (GUID %s, this one "
                      "is %s)", SEAFMU_MODEL, guid, SEAFMU_GUID);
    }
    n = get_u64(p + 16);
    if (n != (uint64_t)(size - HEADER_SIZE)) {
        return refuse(in, fn, "serialised state of %lu bytes, its header says %llu + %d "
                      "(truncated or padded)", (unsigned long)size, (unsigned long long)n,
                      HEADER_SIZE);
    }
    if (fnv1a(p + HEADER_SIZE, (size_t)n) != get_u64(p + 24)) {
        return refuse(in, fn, "serialised state corrupted (checksum mismatch)");
    }
    mode = get_u32(p + 12);
    if (!valid_mode(mode)) {
        return refuse(in, fn, "serialised state with an invalid mode %lu", (unsigned long)mode);
    }
    status = finish(in, fn, api.DeSerializeFMUstate(in->inner, serializedState + HEADER_SIZE,
                                                    (size_t)n, &inner));
    if (status > fmi2Warning || inner == NULL) {
        if (inner != NULL && in->mode != M_FATAL) {
            api.FreeFMUstate(in->inner, &inner);
        }
        return status > fmi2Warning ? status : refuse(in, fn, "pythonfmu returned no state");
    }
    return keep_state(in, fn, FMUstate, slot, inner, mode);
}

/* ------------------------------------------------------------------ not provided */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown[],
                                        size_t nUnknown, const fmi2ValueReference vKnown[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[])
{
    static const char fn[] = "fmi2GetDirectionalDerivative";
    Instance *in = enter(c, fn, MASK_DIRECTIONAL);
    (void)vUnknown, (void)nUnknown, (void)vKnown, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    if (in == NULL) {
        return fmi2Error;
    }
    return refuse(in, fn, "not provided (providesDirectionalDerivative = false)");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[])
{
    static const char fn[] = "fmi2SetRealInputDerivatives";
    Instance *in = enter(c, fn, MASK_INPUT_DERIVATIVES);
    (void)vr, (void)nvr, (void)order, (void)value;
    if (in == NULL) {
        return fmi2Error;
    }
    return refuse(in, fn, "this FMU does not interpolate inputs (canInterpolateInputs = false)");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[])
{
    static const char fn[] = "fmi2GetRealOutputDerivatives";
    Instance *in = enter(c, fn, MASK_OUTPUT_DERIVATIVES);
    (void)vr, (void)nvr, (void)order, (void)value;
    if (in == NULL) {
        return fmi2Error;
    }
    return refuse(in, fn, "not provided (maxOutputDerivativeOrder = 0)");
}

/* ------------------------------------------------------------------ stepping */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    static const char fn[] = "fmi2DoStep";
    Instance *in = enter(c, fn, MASK_DO_STEP);
    fmi2Status status;
    if (in == NULL) {
        return fmi2Error;
    }
    status = finish(in, fn, api.DoStep(in->inner, currentCommunicationPoint,
                                       communicationStepSize, noSetFMUStatePriorToCurrentPoint));
    if (status == fmi2OK || status == fmi2Warning) {
        in->last_time = currentCommunicationPoint + communicationStepSize;
    } else if (status == fmi2Discard) {
        in->mode = M_STEP_FAILED;
        snprintf(in->failure, sizeof in->failure, "fmi2DoStep at t = %.17g s returned "
                 "fmi2Discard: see the message logged before", currentCommunicationPoint);
    }
    return status;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    static const char fn[] = "fmi2CancelStep";
    Instance *in = enter(c, fn, 0); /* only in stepInProgress, which never happens here */
    (void)in;
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    static const char fn[] = "fmi2GetStatus";
    Instance *in = enter(c, fn, MASK_STATUS);
    (void)s;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED(value != NULL, fn, "value is NULL");
    return fmi2Discard; /* fmi2DoStepStatus is only defined after fmi2Pending */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    static const char fn[] = "fmi2GetRealStatus";
    Instance *in = enter(c, fn, MASK_STATUS);
    if (in == NULL) {
        return fmi2Error;
    }
    NEED(value != NULL, fn, "value is NULL");
    if (s != fmi2LastSuccessfulTime) {
        return fmi2Discard;
    }
    *value = in->last_time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    static const char fn[] = "fmi2GetIntegerStatus";
    Instance *in = enter(c, fn, MASK_STATUS);
    (void)s;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED(value != NULL, fn, "value is NULL");
    return fmi2Discard; /* no integer status is defined in FMI 2.0 */
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    static const char fn[] = "fmi2GetBooleanStatus";
    Instance *in = enter(c, fn, MASK_STATUS);
    if (in == NULL) {
        return fmi2Error;
    }
    NEED(value != NULL, fn, "value is NULL");
    if (s != fmi2Terminated) {
        return fmi2Discard;
    }
    /* These FMUs never ask to end the simulation: a discarded step was refused
     * (the reason is logged) and may be retried after fmi2SetFMUstate. */
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    static const char fn[] = "fmi2GetStringStatus";
    Instance *in = enter(c, fn, MASK_STATUS);
    (void)s;
    if (in == NULL) {
        return fmi2Error;
    }
    NEED(value != NULL, fn, "value is NULL");
    return fmi2Discard; /* fmi2PendingStatus is only defined after fmi2Pending */
}
