/*
 * Drives one FMI 2.0 Co-Simulation FMU binary (the <id>.so or <id>.dll extracted from the .fmu)
 * through its whole life cycle: for valgrind (memory errors, leaks), for resident-set growth, and
 * on every platform the FMU ships for (linux64 natively, win64 under wine64, aarch64-linux under
 * qemu-aarch64; tests/python/fmu/test_platforms.py). Portable C11: dlopen/dlsym/dlclose, or
 * LoadLibraryA/GetProcAddress/FreeLibrary under _WIN32. Builds with gcc, x86_64-w64-mingw32-gcc
 * (-static: the .exe imports only Windows system DLLs) and aarch64-linux-gnu-gcc, always with
 * -ffp-contract=off (gcc would otherwise fuse a*b+c into an FMA on aarch64 and change the bits).
 *
 *   lifecycle LIB GUID MODE --inputs 0,1 --outputs 2,3 [--steps N] [--cycles N] [--warmup N]
 *             [--h H] [--fixed VR] [--tunable VR] [--boolean VR]
 *             [--int VR=V]... [--continue M] [--state FILE] [--out FILE]
 *
 * --inputs may be empty ("--inputs ''", or "--inputs none") for a model without inputs
 * (TrajectoryGenerator): the inputs are then set with empty fmi2SetReal calls, and the one case
 * that needs an input (a NaN input) is skipped; "skipped_cases" in the JSON line counts it.
 * --int VR=V (repeatable) sets an Integer parameter with fmi2SetInteger in Instantiated, before
 * fmi2SetupExperiment (e.g. OftcController's law); --fixed/--tunable/--boolean name the variables
 * the cells mode probes (a fixed Real parameter, required there; a tunable Real parameter and a
 * Boolean parameter, optional).
 *
 * MODE
 *   lifecycle      instantiate, debug logging, setup, initialize, N steps with inputs set and
 *                  outputs read; FMU states: get, overwrite in place, serialize, deserialize,
 *                  set, free; rejected calls (wrong time, NaN input, NULL and unknown value
 *                  references, unsupported functions, wrong state) each followed by a restore
 *                  from a state taken in Error; status functions; terminate, reset and rerun; a
 *                  second interleaved instance; failing instantiations; FreeInstance(NULL);
 *                  unloading the library.
 *   forget-states  like a careless importer: FMU states taken (and deserialized) but never
 *                  freed before fmi2FreeInstance, which "frees all the allocated memory ...
 *                  allocated by the functions of the FMU interface" (FMI 2.0.5, 2.1.5).
 *   cycles         N cycles of instantiate/setup/initialize/steps/state round trip/
 *                  terminate/free; prints VmRSS (from /proc/self/status, Linux only; -1
 *                  elsewhere) after --warmup cycles and at the end.
 *   cells          the FMI 2.0 Co-Simulation state machine (FMI 2.0.5, 4.2.4): for each state an
 *                  instance can be in (instantiated, initializationMode, stepComplete,
 *                  terminated, and error entered from each of these four by a rejected call),
 *                  each probe (one call of one of the 34 functions with arguments valid where it
 *                  is allowed, the same probes as tests/python/fmu/test_state_machine.py) on a fresh
 *                  instance brought to that state. Records, per cell, the status returned and
 *                  the number of messages of status >= fmi2Error logged by the call:
 *                  "cells": {"<state>": {"<probe>": [status, errors_logged], ...}, ...} and
 *                  "probes": {"<probe>": "<fmi2 function>"}. Judged by the caller (the spec's
 *                  table); exits 2 only if a preparation step fails.
 *   save-state     deterministic inputs computed here with +, -, *, / only (the same bits on
 *                  every platform; no libm call), N steps of H from t = 0, then fmi2GetFMUstate +
 *                  fmi2SerializeFMUstate written to --state FILE, then M (--continue) more steps.
 *   restore-state  a fresh instance (same --int parameters, initialized the same way) takes the
 *                  bytes of --state FILE (fmi2DeSerializeFMUstate, fmi2SetFMUstate), checks that
 *                  fmi2LastSuccessfulTime is t_N bit for bit and that the state serializes back to
 *                  the same bytes, and continues the same M steps with the same inputs.
 *                  Both modes write --out FILE: one line per row, the outputs' IEEE-754 bits in
 *                  hex (16 digits each, space separated): row 0 the outputs at t_N (right after
 *                  the save / the restore), then one row after each of the M steps.
 *
 * Prints one JSON line; exits 0 if every call returned what it should, 2 otherwise (with the
 * reason on stderr).
 */
#define _GNU_SOURCE
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void (*any_function)(void);

#ifdef _WIN32
/* the four functions of KERNEL32.dll used (declared here: <windows.h> declares a GetVersion of its
   own, which would clash with fmi2GetVersion's pointer below) */
typedef void *library_handle; /* HMODULE */
__declspec(dllimport) library_handle __stdcall LoadLibraryA(const char *path);
__declspec(dllimport) any_function __stdcall GetProcAddress(library_handle module, const char *name);
__declspec(dllimport) int __stdcall FreeLibrary(library_handle module);
__declspec(dllimport) unsigned long __stdcall GetLastError(void);
#else
#include <dlfcn.h>
typedef void *library_handle;
#endif

typedef void *fmi2Component;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef int fmi2Status;
enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending };

typedef void (*fmi2CallbackLogger)(void *, const char *, fmi2Status, const char *, const char *, ...);
typedef struct {
    fmi2CallbackLogger logger;
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, fmi2Status);
    void *componentEnvironment;
} fmi2CallbackFunctions;

/* the 34 functions */
static const char *(*GetTypesPlatform)(void);
static const char *(*GetVersion)(void);
static fmi2Status (*SetDebugLogging)(fmi2Component, int, size_t, const char *const[]);
static fmi2Component (*Instantiate)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int);
static void (*FreeInstance)(fmi2Component);
static fmi2Status (*SetupExperiment)(fmi2Component, int, double, double, int, double);
static fmi2Status (*EnterInitializationMode)(fmi2Component);
static fmi2Status (*ExitInitializationMode)(fmi2Component);
static fmi2Status (*Terminate)(fmi2Component);
static fmi2Status (*Reset)(fmi2Component);
static fmi2Status (*GetReal)(fmi2Component, const fmi2ValueReference[], size_t, double[]);
static fmi2Status (*GetInteger)(fmi2Component, const fmi2ValueReference[], size_t, int[]);
static fmi2Status (*GetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, int[]);
static fmi2Status (*GetString)(fmi2Component, const fmi2ValueReference[], size_t, const char *[]);
static fmi2Status (*SetReal)(fmi2Component, const fmi2ValueReference[], size_t, const double[]);
static fmi2Status (*SetInteger)(fmi2Component, const fmi2ValueReference[], size_t, const int[]);
static fmi2Status (*SetBoolean)(fmi2Component, const fmi2ValueReference[], size_t, const int[]);
static fmi2Status (*SetString)(fmi2Component, const fmi2ValueReference[], size_t, const char *const[]);
static fmi2Status (*GetFMUstate)(fmi2Component, fmi2FMUstate *);
static fmi2Status (*SetFMUstate)(fmi2Component, fmi2FMUstate);
static fmi2Status (*FreeFMUstate)(fmi2Component, fmi2FMUstate *);
static fmi2Status (*SerializedFMUstateSize)(fmi2Component, fmi2FMUstate, size_t *);
static fmi2Status (*SerializeFMUstate)(fmi2Component, fmi2FMUstate, char[], size_t);
static fmi2Status (*DeSerializeFMUstate)(fmi2Component, const char[], size_t, fmi2FMUstate *);
static fmi2Status (*GetDirectionalDerivative)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2ValueReference[], size_t, const double[], double[]);
static fmi2Status (*SetRealInputDerivatives)(fmi2Component, const fmi2ValueReference[], size_t, const int[], const double[]);
static fmi2Status (*GetRealOutputDerivatives)(fmi2Component, const fmi2ValueReference[], size_t, const int[], double[]);
static fmi2Status (*DoStep)(fmi2Component, double, double, int);
static fmi2Status (*CancelStep)(fmi2Component);
static fmi2Status (*GetStatus)(fmi2Component, int, int *);
static fmi2Status (*GetRealStatus)(fmi2Component, int, double *);
static fmi2Status (*GetIntegerStatus)(fmi2Component, int, int *);
static fmi2Status (*GetBooleanStatus)(fmi2Component, int, int *);
static fmi2Status (*GetStringStatus)(fmi2Component, int, const char **);

static library_handle lib;
static const char *guid;
static fmi2ValueReference inputs[64], outputs[64];
static size_t n_inputs, n_outputs;
static long messages, error_messages, skipped_cases;
static int inputs_given;
static char last_message[1024];
/* cells mode: the probed variables (-1: none) */
static long fixed_vr = -1, tunable_vr = -1, boolean_vr = -1;
/* --int VR=V */
static fmi2ValueReference int_vrs[16];
static int int_values[16];
static size_t n_ints;

/* --- the platform's loader ------------------------------------------------------------------ */
static library_handle open_library(const char *path)
{
#ifdef _WIN32
    return LoadLibraryA(path);
#else
    return dlopen(path, RTLD_NOW | RTLD_LOCAL);
#endif
}

static const char *loader_error(void)
{
#ifdef _WIN32
    static char text[64];
    snprintf(text, sizeof text, "Windows error %lu", (unsigned long)GetLastError());
    return text;
#else
    const char *e = dlerror();
    return e ? e : "(no dlerror)";
#endif
}

/* the exported function `name`, or NULL */
static any_function find_symbol(const char *name)
{
    any_function f = NULL;
#ifdef _WIN32
    f = GetProcAddress(lib, name);
#else
    void *p = dlsym(lib, name);
    memcpy(&f, &p, sizeof f);
#endif
    return f;
}

static int close_library(void)
{
#ifdef _WIN32
    return FreeLibrary(lib) ? 0 : -1;
#else
    return dlclose(lib);
#endif
}

static void logger(void *env, const char *name, fmi2Status status, const char *category, const char *fmt, ...)
{
    (void)env; (void)name; (void)category;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(last_message, sizeof last_message, fmt, ap);
    va_end(ap);
    messages++;
    if (status >= fmi2Error) error_messages++;
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};

static void fail(const char *what, int got, int want)
{
    fprintf(stderr, "lifecycle: %s returned %d, expected %d (last message: %s)\n", what, got, want, last_message);
    exit(2);
}

#define EXPECT(call, want) do { int s_ = (call); if (s_ != (want)) fail(#call, s_, (want)); } while (0)

static any_function sym(const char *name)
{
    any_function p = find_symbol(name);
    if (!p) {
        fprintf(stderr, "lifecycle: missing symbol %s\n", name);
        exit(2);
    }
    return p;
}

static void load(const char *path)
{
    lib = open_library(path);
    if (!lib) {
        fprintf(stderr, "lifecycle: loading %s: %s\n", path, loader_error());
        exit(2);
    }
#define LOAD(f) do { any_function p_ = sym("fmi2" #f); memcpy(&f, &p_, sizeof f); } while (0)
    LOAD(GetTypesPlatform); LOAD(GetVersion); LOAD(SetDebugLogging); LOAD(Instantiate);
    LOAD(FreeInstance); LOAD(SetupExperiment); LOAD(EnterInitializationMode);
    LOAD(ExitInitializationMode); LOAD(Terminate); LOAD(Reset); LOAD(GetReal); LOAD(GetInteger);
    LOAD(GetBoolean); LOAD(GetString); LOAD(SetReal); LOAD(SetInteger); LOAD(SetBoolean);
    LOAD(SetString); LOAD(GetFMUstate); LOAD(SetFMUstate); LOAD(FreeFMUstate);
    LOAD(SerializedFMUstateSize); LOAD(SerializeFMUstate); LOAD(DeSerializeFMUstate);
    LOAD(GetDirectionalDerivative); LOAD(SetRealInputDerivatives); LOAD(GetRealOutputDerivatives);
    LOAD(DoStep); LOAD(CancelStep); LOAD(GetStatus); LOAD(GetRealStatus); LOAD(GetIntegerStatus);
    LOAD(GetBooleanStatus); LOAD(GetStringStatus);
#undef LOAD
}

static size_t parse_vrs(const char *s, fmi2ValueReference *out)
{
    size_t n = 0;
    if (s && !strcmp(s, "none")) return 0;
    while (s && *s && n < 64) {
        char *end;
        out[n++] = (fmi2ValueReference)strtoul(s, &end, 10);
        s = (*end == ',') ? end + 1 : end;
        if (end == s && *s) break;
    }
    return n;
}

static long rss_kib(void)
{
#ifdef __linux__
    FILE *f = fopen("/proc/self/status", "r");
    char line[256];
    long kib = -1;
    while (f && fgets(line, sizeof line, f))
        if (strncmp(line, "VmRSS:", 6) == 0) kib = strtol(line + 6, NULL, 10);
    if (f) fclose(f);
    return kib;
#else
    return -1; /* no /proc: the resident-set test runs on linux64 only */
#endif
}

static double checksum;

static fmi2Component make(const char *name, int logging_on)
{
    fmi2Component c = Instantiate(name, 1, guid, "file:///tmp/lifecycle/resources", &callbacks, 0, logging_on);
    if (!c) fail("fmi2Instantiate", 0, 1);
    return c;
}

static void set_inputs(fmi2Component c, double t)
{
    double u[64];
    for (size_t k = 0; k < n_inputs; k++) u[k] = 0.3 * sin((3.0 + 1.7 * k) * t + 0.5 * k);
    EXPECT(SetReal(c, inputs, n_inputs, u), fmi2OK);
}

static void read_outputs(fmi2Component c)
{
    double y[64];
    EXPECT(GetReal(c, outputs, n_outputs, y), fmi2OK);
    for (size_t k = 0; k < n_outputs; k++) {
        if (!isfinite(y[k])) fail("non-finite output", 0, 1);
        checksum += y[k];
    }
}

static void initialize(fmi2Component c, double stop)
{
    EXPECT(SetupExperiment(c, 0, 0.0, 0.0, 1, stop), fmi2OK);
    EXPECT(EnterInitializationMode(c), fmi2OK);
    set_inputs(c, 0.0);
    read_outputs(c);
    EXPECT(ExitInitializationMode(c), fmi2OK);
}

/* serialize `s`, deserialize into a new state, return it */
static fmi2FMUstate round_trip(fmi2Component c, fmi2FMUstate s)
{
    size_t size = 0;
    EXPECT(SerializedFMUstateSize(c, s, &size), fmi2OK);
    char *bytes = malloc(size);
    EXPECT(SerializeFMUstate(c, s, bytes, size), fmi2OK);
    fmi2FMUstate back = NULL;
    EXPECT(DeSerializeFMUstate(c, bytes, size, &back), fmi2OK);
    /* and a corrupt copy is refused */
    bytes[size / 2] ^= 0x10;
    fmi2FMUstate bad = NULL;
    EXPECT(DeSerializeFMUstate(c, bytes, size, &bad), fmi2Error);
    if (bad) fail("rejected DeSerializeFMUstate wrote a handle", 1, 0);
    EXPECT(DeSerializeFMUstate(c, bytes, size / 2, &bad), fmi2Error);
    free(bytes);
    return back;
}

/* a rejected call, then back from Error via a state taken in Error */
static void recover(fmi2Component c)
{
    fmi2FMUstate in_error = NULL;
    EXPECT(GetFMUstate(c, &in_error), fmi2OK);
    EXPECT(SetFMUstate(c, in_error), fmi2OK);
    EXPECT(FreeFMUstate(c, &in_error), fmi2OK);
}

static void run(fmi2Component c, double h, long steps, double *t)
{
    for (long k = 0; k < steps; k++) {
        set_inputs(c, *t);
        EXPECT(DoStep(c, *t, h, 1), fmi2OK);
        *t += h;
        read_outputs(c);
    }
}

static void lifecycle(long steps, double h)
{
    const char *version = GetVersion(), *platform = GetTypesPlatform();
    if (strcmp(version, "2.0") || strcmp(platform, "default")) fail("version/platform", 0, 1);

    /* failing instantiations: NULL with a logged reason */
    if (Instantiate("x", 1, "{wrong-guid}", NULL, &callbacks, 0, 0)) fail("wrong GUID accepted", 1, 0);
    /* fmi2ModelExchange: refused by a Co-Simulation-only FMU; an FMU with both interfaces
       (it exports fmi2SetTime) gives an instance, freed right away */
    fmi2Component me = Instantiate("x", 0, guid, NULL, &callbacks, 0, 0);
    if (me && !find_symbol("fmi2SetTime")) fail("fmi2ModelExchange accepted", 1, 0);
    if (me) FreeInstance(me);
    if (Instantiate("", 1, guid, NULL, &callbacks, 0, 0)) fail("empty name accepted", 1, 0);
    if (Instantiate("x", 1, guid, NULL, NULL, 0, 0)) fail("NULL callbacks accepted", 1, 0);
    FreeInstance(NULL);

    fmi2Component c = make("lifecycle %s%n%d", 1);
    fmi2Component other = make("other", 0);
    const char *cats[] = {"logEvents", "logStatusError"};
    EXPECT(SetDebugLogging(c, 1, 2, cats), fmi2OK);
    EXPECT(SetDebugLogging(c, 1, 0, NULL), fmi2OK);
    double stop = (steps + 10) * h * 3;
    initialize(c, stop);
    initialize(other, stop);

    double t = 0.0, t_other = 0.0;
    fmi2FMUstate s1 = NULL, s2 = NULL;
    double tau = NAN;
    int b = 0;
    double status_time = 0.0, t_s1 = 0.0;
    for (long k = 0; k < steps; k++) {
        set_inputs(c, t);
        EXPECT(DoStep(c, t, h, 1), fmi2OK);
        t += h;
        read_outputs(c);
        run(other, h, 1, &t_other);
        if (k == steps / 4) {
            EXPECT(GetFMUstate(c, &s1), fmi2OK);
            EXPECT(GetFMUstate(c, &s1), fmi2OK); /* overwrite in place */
            t_s1 = t;
        }
        if (k == steps / 3) {
            s2 = round_trip(c, s1);
            EXPECT(SetFMUstate(c, s2), fmi2OK);
            EXPECT(FreeFMUstate(c, &s2), fmi2OK);
            EXPECT(FreeFMUstate(c, &s2), fmi2OK); /* NULL slot: no-op */
            t = t_s1;
        }
        if (k == steps / 2) {
            /* rejected calls, each followed by a restore from Error */
            EXPECT(DoStep(c, t + 1.0, h, 1), fmi2Error); recover(c);
            if (n_inputs) { EXPECT(SetReal(c, inputs, 1, &tau), fmi2Error); recover(c); }
            else skipped_cases++; /* no input to set to NaN */
            EXPECT(DoStep(c, t, -h, 1), fmi2Error); recover(c);
            EXPECT(EnterInitializationMode(c), fmi2Error); recover(c);
            EXPECT(SetReal(c, outputs, 1, &tau), fmi2Error); recover(c);
            EXPECT(GetDirectionalDerivative(c, outputs, 1, inputs, 1, &tau, &tau), fmi2Error); recover(c);
            EXPECT(SetRealInputDerivatives(c, inputs, 1, &b, &tau), fmi2Error); recover(c);
            EXPECT(GetRealOutputDerivatives(c, outputs, 1, &b, &tau), fmi2Error); recover(c);
            EXPECT(CancelStep(c), fmi2Error); recover(c);
            EXPECT(GetReal(c, NULL, 1, &tau), fmi2Error); recover(c);
            fmi2ValueReference unknown = 100000;
            EXPECT(GetReal(c, &unknown, 1, &tau), fmi2Error); recover(c);
            EXPECT(GetInteger(c, &unknown, 1, &b), fmi2Error); recover(c);
            EXPECT(GetBoolean(c, &unknown, 1, &b), fmi2Error); recover(c);
            const char *str = "x";
            EXPECT(GetString(c, &unknown, 1, &str), fmi2Error); recover(c);
            EXPECT(SetInteger(c, &unknown, 1, &b), fmi2Error); recover(c);
            EXPECT(SetBoolean(c, &unknown, 1, &b), fmi2Error); recover(c);
            EXPECT(SetString(c, &unknown, 1, &str), fmi2Error); recover(c);
            const char *bad_cat[] = {"no such category %s%n"};
            EXPECT(SetDebugLogging(c, 1, 1, bad_cat), fmi2Error); recover(c);
            EXPECT(SetFMUstate(c, NULL), fmi2Error); recover(c);
            /* status functions */
            EXPECT(GetRealStatus(c, 2, &status_time), fmi2OK);
            EXPECT(GetBooleanStatus(c, 3, &b), fmi2OK);
            EXPECT(GetStatus(c, 0, &b), fmi2Discard);
            EXPECT(GetIntegerStatus(c, 0, &b), fmi2Discard);
            EXPECT(GetStringStatus(c, 0, &str), fmi2Discard);
            /* empty calls */
            EXPECT(GetInteger(c, NULL, 0, NULL), fmi2OK);
            EXPECT(SetString(c, NULL, 0, NULL), fmi2OK);
        }
    }
    EXPECT(Terminate(c), fmi2OK);
    EXPECT(GetFMUstate(c, &s2), fmi2OK); /* in Terminated */
    EXPECT(Reset(c), fmi2OK);
    initialize(c, stop);
    t = 0.0;
    run(c, h, steps / 4, &t);
    EXPECT(SetFMUstate(c, s1), fmi2OK);
    EXPECT(FreeFMUstate(c, &s1), fmi2OK);
    EXPECT(FreeFMUstate(c, &s2), fmi2OK);
    EXPECT(Terminate(c), fmi2OK);
    FreeInstance(c);
    EXPECT(Terminate(other), fmi2OK);
    FreeInstance(other);
}

static void forget_states(long steps, double h)
{
    fmi2Component c = make("forgetful", 0);
    initialize(c, 0.0 + (steps + 1) * h * 2);
    double t = 0.0;
    fmi2FMUstate s = NULL, t_state = NULL, d = NULL;
    run(c, h, steps, &t);
    EXPECT(GetFMUstate(c, &s), fmi2OK);
    EXPECT(GetFMUstate(c, &t_state), fmi2OK);
    d = round_trip(c, s);
    (void)d;
    FreeInstance(c); /* s, t_state and d were never freed by the importer */
}

static void cycles(long n, long warmup, long steps, double h, long *rss_warm, long *rss_end)
{
    for (long i = 0; i < n; i++) {
        if (i == warmup) *rss_warm = rss_kib();
        fmi2Component c = make("cycle", 0);
        initialize(c, (steps + 1) * h * 2);
        double t = 0.0;
        run(c, h, steps, &t);
        fmi2FMUstate s = NULL;
        EXPECT(GetFMUstate(c, &s), fmi2OK);
        fmi2FMUstate back = round_trip(c, s);
        EXPECT(SetFMUstate(c, back), fmi2OK);
        EXPECT(FreeFMUstate(c, &back), fmi2OK);
        EXPECT(FreeFMUstate(c, &s), fmi2OK);
        EXPECT(DoStep(c, t + 1.0, h, 1), fmi2Error); /* a logged error */
        recover(c);
        EXPECT(Terminate(c), fmi2OK);
        FreeInstance(c);
    }
    *rss_end = rss_kib();
}

/* --- the mode-specific part of the JSON line ---------------------------------------------------- */
static char *json;
static size_t json_len, json_cap;

static void emit(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    int n = vsnprintf(NULL, 0, fmt, ap);
    va_end(ap);
    if (n < 0) fail("vsnprintf", n, 0);
    if (json_len + (size_t)n + 1 > json_cap) {
        json_cap = 2 * (json_len + (size_t)n + 1);
        json = realloc(json, json_cap);
        if (!json) fail("realloc", 0, 1);
    }
    va_start(ap, fmt);
    vsnprintf(json + json_len, json_cap - json_len, fmt, ap);
    va_end(ap);
    json_len += (size_t)n;
}

/* --- cells: the state machine, every probe in every state ------------------------------------------ */
enum { INST, INIT, SC, TERM, N_LIVE };
static const char *const STATE_NAMES[N_LIVE] = {"instantiated", "initializationMode", "stepComplete", "terminated"};
#define CELL_H 1e-3
#define CELL_STOP 1.0

typedef struct {
    fmi2Component c;
    int state;           /* INST..TERM: where it was brought (before entering Error, if so) */
    double time;         /* the instance's current time */
    fmi2FMUstate scratch; /* prepared FMU state (PREP_STATE, PREP_BYTES) */
    char *bytes;         /* its serialized form (PREP_BYTES) */
    size_t size;
} Cell;

static void reach(Cell *x, int state)
{
    memset(x, 0, sizeof *x);
    x->c = make("cell", 1);
    x->state = state;
    if (state == INST) return;
    EXPECT(SetupExperiment(x->c, 0, 0.0, 0.0, 1, CELL_STOP), fmi2OK);
    EXPECT(EnterInitializationMode(x->c), fmi2OK);
    if (state == INIT) return;
    EXPECT(ExitInitializationMode(x->c), fmi2OK);
    EXPECT(DoStep(x->c, 0.0, CELL_H, 1), fmi2OK);
    x->time = CELL_H;
    if (state == SC) return;
    EXPECT(Terminate(x->c), fmi2OK);
}

/* a call illegal in the instance's state: Error from there (as test_state_machine.TO_ERROR) */
static void enter_error(Cell *x)
{
    long before = error_messages;
    switch (x->state) {
    case INST: case INIT: EXPECT(DoStep(x->c, 0.0, CELL_H, 1), fmi2Error); break;
    case SC: EXPECT(EnterInitializationMode(x->c), fmi2Error); break;
    default: EXPECT(DoStep(x->c, x->time, CELL_H, 1), fmi2Error); break;
    }
    if (error_messages == before) fail("entering Error logged nothing", 0, 1);
}

enum { PREP_NONE, PREP_SETUP_IF_INST, PREP_STATE, PREP_BYTES };
enum { NEED_NONE, NEED_INPUT, NEED_TUNABLE, NEED_BOOLEAN };

typedef struct {
    const char *label, *function;
    int prepare, needs;
    int (*call)(Cell *);
} Probe;

static double dbuf[4];
static int ibuf[4];
static const char *sbuf[4];
static double fixed_start; /* the fixed parameter's value, read in Initialization Mode */
static int boolean_start;
static fmi2ValueReference vr(long v) { return (fmi2ValueReference)v; }

static int p_debug_all(Cell *x) { return SetDebugLogging(x->c, 1, 0, NULL); }
static int p_debug_events(Cell *x) { const char *cats[] = {"logEvents"}; return SetDebugLogging(x->c, 1, 1, cats); }
static int p_setup(Cell *x) { return SetupExperiment(x->c, 0, 0.0, 0.0, 1, CELL_STOP); }
static int p_enter(Cell *x) { return EnterInitializationMode(x->c); }
static int p_exit(Cell *x) { return ExitInitializationMode(x->c); }
static int p_terminate(Cell *x) { return Terminate(x->c); }
static int p_reset(Cell *x) { return Reset(x->c); }
static int p_get_output(Cell *x) { return GetReal(x->c, outputs, 1, dbuf); }
static int p_get_parameter(Cell *x) { fmi2ValueReference v = vr(fixed_vr); return GetReal(x->c, &v, 1, dbuf); }
static int p_get_real_empty(Cell *x) { return GetReal(x->c, outputs, 0, dbuf); }
static int p_get_integer_empty(Cell *x) { return GetInteger(x->c, outputs, 0, ibuf); }
static int p_get_boolean_empty(Cell *x) { return GetBoolean(x->c, outputs, 0, ibuf); }
static int p_get_string_empty(Cell *x) { return GetString(x->c, outputs, 0, sbuf); }
static int p_set_real_empty(Cell *x) { return SetReal(x->c, outputs, 0, dbuf); }
static int p_set_fixed(Cell *x) { fmi2ValueReference v = vr(fixed_vr); return SetReal(x->c, &v, 1, &fixed_start); }
static int p_set_integer_empty(Cell *x) { return SetInteger(x->c, outputs, 0, ibuf); }
static int p_set_boolean_empty(Cell *x) { return SetBoolean(x->c, outputs, 0, ibuf); }
static int p_set_string_empty(Cell *x) { return SetString(x->c, outputs, 0, sbuf); }
static int p_get_state(Cell *x) { fmi2FMUstate s = NULL; return GetFMUstate(x->c, &s); /* freed by FreeInstance */ }
static int p_set_state(Cell *x) { return SetFMUstate(x->c, x->scratch); }
static int p_free_state(Cell *x)
{
    int s = FreeFMUstate(x->c, &x->scratch);
    if (s == fmi2OK && x->scratch) fail("fmi2FreeFMUstate left the handle in place", 1, 0);
    return s;
}
static int p_state_size(Cell *x) { size_t n = 0; return SerializedFMUstateSize(x->c, x->scratch, &n); }
static int p_serialize(Cell *x)
{
    char *b = malloc(x->size);
    int s = SerializeFMUstate(x->c, x->scratch, b, x->size);
    free(b);
    return s;
}
static int p_deserialize(Cell *x) { fmi2FMUstate s = NULL; return DeSerializeFMUstate(x->c, x->bytes, x->size, &s); }
static int p_directional(Cell *x)
{
    fmi2ValueReference known = n_inputs ? inputs[0] : vr(fixed_vr);
    double seed = 1.0;
    return GetDirectionalDerivative(x->c, outputs, 1, &known, 1, &seed, dbuf);
}
static int p_input_derivatives(Cell *x)
{
    fmi2ValueReference known = n_inputs ? inputs[0] : vr(fixed_vr);
    int order = 1;
    double value = 0.0;
    return SetRealInputDerivatives(x->c, &known, 1, &order, &value);
}
static int p_output_derivatives(Cell *x) { int order = 1; return GetRealOutputDerivatives(x->c, outputs, 1, &order, dbuf); }
static int p_do_step(Cell *x) { return DoStep(x->c, x->time, CELL_H, 1); }
static int p_cancel(Cell *x) { return CancelStep(x->c); }
static int p_status(Cell *x) { return GetStatus(x->c, 0, ibuf); }
static int p_real_status(Cell *x) { return GetRealStatus(x->c, 2, dbuf); }
static int p_integer_status(Cell *x) { return GetIntegerStatus(x->c, 0, ibuf); }
static int p_boolean_status(Cell *x) { return GetBooleanStatus(x->c, 3, ibuf); }
static int p_string_status(Cell *x) { return GetStringStatus(x->c, 1, sbuf); }
static int p_set_input(Cell *x) { double zero = 0.0; return SetReal(x->c, inputs, 1, &zero); }
static int p_set_tunable(Cell *x) { fmi2ValueReference v = vr(tunable_vr); return SetReal(x->c, &v, 1, &dbuf[3]); }
static int p_get_boolean(Cell *x) { fmi2ValueReference v = vr(boolean_vr); return GetBoolean(x->c, &v, 1, ibuf); }
static int p_set_boolean(Cell *x) { fmi2ValueReference v = vr(boolean_vr); return SetBoolean(x->c, &v, 1, &boolean_start); }

/* the labels of tests/python/fmu/test_state_machine.py's probes */
static const Probe PROBES[] = {
    {"SetDebugLogging(all)", "fmi2SetDebugLogging", PREP_NONE, NEED_NONE, p_debug_all},
    {"SetDebugLogging(logEvents)", "fmi2SetDebugLogging", PREP_NONE, NEED_NONE, p_debug_events},
    {"SetupExperiment", "fmi2SetupExperiment", PREP_NONE, NEED_NONE, p_setup},
    {"EnterInitializationMode", "fmi2EnterInitializationMode", PREP_SETUP_IF_INST, NEED_NONE, p_enter},
    {"ExitInitializationMode", "fmi2ExitInitializationMode", PREP_NONE, NEED_NONE, p_exit},
    {"Terminate", "fmi2Terminate", PREP_NONE, NEED_NONE, p_terminate},
    {"Reset", "fmi2Reset", PREP_NONE, NEED_NONE, p_reset},
    {"GetReal(output)", "fmi2GetReal", PREP_NONE, NEED_NONE, p_get_output},
    {"GetReal(parameter)", "fmi2GetReal", PREP_NONE, NEED_NONE, p_get_parameter},
    {"GetReal(empty)", "fmi2GetReal", PREP_NONE, NEED_NONE, p_get_real_empty},
    {"GetInteger(empty)", "fmi2GetInteger", PREP_NONE, NEED_NONE, p_get_integer_empty},
    {"GetBoolean(empty)", "fmi2GetBoolean", PREP_NONE, NEED_NONE, p_get_boolean_empty},
    {"GetString(empty)", "fmi2GetString", PREP_NONE, NEED_NONE, p_get_string_empty},
    {"SetReal(empty)", "fmi2SetReal", PREP_NONE, NEED_NONE, p_set_real_empty},
    {"SetReal(fixed parameter)", "fmi2SetReal", PREP_NONE, NEED_NONE, p_set_fixed},
    {"SetInteger(empty)", "fmi2SetInteger", PREP_NONE, NEED_NONE, p_set_integer_empty},
    {"SetBoolean(empty)", "fmi2SetBoolean", PREP_NONE, NEED_NONE, p_set_boolean_empty},
    {"SetString(empty)", "fmi2SetString", PREP_NONE, NEED_NONE, p_set_string_empty},
    {"GetFMUstate", "fmi2GetFMUstate", PREP_NONE, NEED_NONE, p_get_state},
    {"SetFMUstate", "fmi2SetFMUstate", PREP_STATE, NEED_NONE, p_set_state},
    {"FreeFMUstate", "fmi2FreeFMUstate", PREP_STATE, NEED_NONE, p_free_state},
    {"SerializedFMUstateSize", "fmi2SerializedFMUstateSize", PREP_STATE, NEED_NONE, p_state_size},
    {"SerializeFMUstate", "fmi2SerializeFMUstate", PREP_BYTES, NEED_NONE, p_serialize},
    {"DeSerializeFMUstate", "fmi2DeSerializeFMUstate", PREP_BYTES, NEED_NONE, p_deserialize},
    {"GetDirectionalDerivative", "fmi2GetDirectionalDerivative", PREP_NONE, NEED_NONE, p_directional},
    {"SetRealInputDerivatives", "fmi2SetRealInputDerivatives", PREP_NONE, NEED_NONE, p_input_derivatives},
    {"GetRealOutputDerivatives", "fmi2GetRealOutputDerivatives", PREP_NONE, NEED_NONE, p_output_derivatives},
    {"DoStep", "fmi2DoStep", PREP_NONE, NEED_NONE, p_do_step},
    {"CancelStep", "fmi2CancelStep", PREP_NONE, NEED_NONE, p_cancel},
    {"GetStatus(DoStepStatus)", "fmi2GetStatus", PREP_NONE, NEED_NONE, p_status},
    {"GetRealStatus(LastSuccessfulTime)", "fmi2GetRealStatus", PREP_NONE, NEED_NONE, p_real_status},
    {"GetIntegerStatus", "fmi2GetIntegerStatus", PREP_NONE, NEED_NONE, p_integer_status},
    {"GetBooleanStatus(Terminated)", "fmi2GetBooleanStatus", PREP_NONE, NEED_NONE, p_boolean_status},
    {"GetStringStatus", "fmi2GetStringStatus", PREP_NONE, NEED_NONE, p_string_status},
    {"SetReal(input)", "fmi2SetReal", PREP_NONE, NEED_INPUT, p_set_input},
    {"SetReal(tunable parameter)", "fmi2SetReal", PREP_NONE, NEED_TUNABLE, p_set_tunable},
    {"GetBoolean(parameter)", "fmi2GetBoolean", PREP_NONE, NEED_BOOLEAN, p_get_boolean},
    {"SetBoolean(parameter)", "fmi2SetBoolean", PREP_NONE, NEED_BOOLEAN, p_set_boolean},
};
#define N_PROBES (sizeof PROBES / sizeof PROBES[0])

static int probe_applies(const Probe *p)
{
    switch (p->needs) {
    case NEED_INPUT: return n_inputs > 0;
    case NEED_TUNABLE: return tunable_vr >= 0;
    case NEED_BOOLEAN: return boolean_vr >= 0;
    default: return 1;
    }
}

static void prepare(Cell *x, int how)
{
    if (how == PREP_STATE || how == PREP_BYTES) EXPECT(GetFMUstate(x->c, &x->scratch), fmi2OK);
    if (how == PREP_BYTES) {
        EXPECT(SerializedFMUstateSize(x->c, x->scratch, &x->size), fmi2OK);
        x->bytes = malloc(x->size);
        EXPECT(SerializeFMUstate(x->c, x->scratch, x->bytes, x->size), fmi2OK);
    }
}

static void cells(void)
{
    if (fixed_vr < 0) { fprintf(stderr, "lifecycle: cells needs --fixed VR\n"); exit(2); }
    /* the start values the Set probes write back, read from a scratch instance */
    Cell x;
    reach(&x, INIT);
    fmi2ValueReference v = vr(fixed_vr);
    EXPECT(GetReal(x.c, &v, 1, &fixed_start), fmi2OK);
    if (tunable_vr >= 0) { v = vr(tunable_vr); EXPECT(GetReal(x.c, &v, 1, &dbuf[3]), fmi2OK); }
    if (boolean_vr >= 0) { v = vr(boolean_vr); EXPECT(GetBoolean(x.c, &v, 1, &boolean_start), fmi2OK); }
    FreeInstance(x.c);
    double tunable_start = dbuf[3];

    emit("\"probes\": {");
    int first = 1;
    for (size_t i = 0; i < N_PROBES; i++)
        if (probe_applies(&PROBES[i])) {
            emit("%s\"%s\": \"%s\"", first ? "" : ", ", PROBES[i].label, PROBES[i].function);
            first = 0;
        }
    emit("}, \"cells\": {");
    for (int in_error = 0; in_error < 2; in_error++)
        for (int state = 0; state < N_LIVE; state++) {
            emit("%s\"%s%s\": {", in_error || state ? ", " : "", in_error ? "error-from-" : "", STATE_NAMES[state]);
            first = 1;
            for (size_t i = 0; i < N_PROBES; i++) {
                const Probe *p = &PROBES[i];
                if (!probe_applies(p)) continue;
                reach(&x, state);
                if (in_error) enter_error(&x);
                if (p->prepare == PREP_SETUP_IF_INST && state == INST && !in_error)
                    EXPECT(SetupExperiment(x.c, 0, 0.0, 0.0, 1, CELL_STOP), fmi2OK);
                prepare(&x, p->prepare);
                dbuf[3] = tunable_start;
                long before = error_messages;
                int status = p->call(&x);
                emit("%s\"%s\": [%d, %ld]", first ? "" : ", ", p->label, status, error_messages - before);
                first = 0;
                FreeInstance(x.c); /* reclaims the FMU states left behind */
                free(x.bytes);
            }
            emit("}");
        }
    emit("}");
}

/* --- save-state / restore-state ------------------------------------------------------------------ */
/* inputs with +, -, *, / only: bounded, smooth, distinct per input, the same bits everywhere */
static void set_exact_inputs(fmi2Component c, double t)
{
    double u[64];
    for (size_t k = 0; k < n_inputs; k++) {
        double w = 3.0 + 1.7 * (double)k, x = w * t - (0.25 + 0.5 * (double)k);
        u[k] = 0.3 * x / (1.0 + x * x);
    }
    EXPECT(SetReal(c, inputs, n_inputs, u), fmi2OK);
}

static void set_int_parameters(fmi2Component c)
{
    for (size_t i = 0; i < n_ints; i++) EXPECT(SetInteger(c, &int_vrs[i], 1, &int_values[i]), fmi2OK);
}

static void write_row(FILE *f, fmi2Component c)
{
    double y[64];
    EXPECT(GetReal(c, outputs, n_outputs, y), fmi2OK);
    for (size_t k = 0; k < n_outputs; k++) {
        if (!isfinite(y[k])) fail("non-finite output", 0, 1);
        uint64_t b;
        memcpy(&b, &y[k], sizeof b);
        char hex[17];
        for (int d = 15; d >= 0; d--, b >>= 4) hex[d] = "0123456789abcdef"[b & 15];
        hex[16] = 0;
        fprintf(f, "%s%s", k ? " " : "", hex);
        checksum += y[k];
    }
    fputc('\n', f);
}

static FILE *open_file(const char *path, const char *how)
{
    if (!path) { fprintf(stderr, "lifecycle: --state FILE and --out FILE are required\n"); exit(2); }
    FILE *f = fopen(path, how);
    if (!f) { fprintf(stderr, "lifecycle: cannot open %s\n", path); exit(2); }
    return f;
}

static double exact_start(fmi2Component c, long steps, long more, double h)
{
    set_int_parameters(c);
    EXPECT(SetupExperiment(c, 0, 0.0, 0.0, 1, (double)(steps + more + 10) * h), fmi2OK);
    EXPECT(EnterInitializationMode(c), fmi2OK);
    set_exact_inputs(c, 0.0);
    EXPECT(ExitInitializationMode(c), fmi2OK);
    double t = 0.0;
    for (long k = 0; k < steps; k++) t += h; /* t_N as the saver's loop sums it */
    return t;
}

static void continue_steps(FILE *out, fmi2Component c, long more, double h, double t)
{
    write_row(out, c);
    for (long k = 0; k < more; k++) {
        set_exact_inputs(c, t);
        EXPECT(DoStep(c, t, h, 1), fmi2OK);
        t += h;
        write_row(out, c);
    }
}

/* The instance's current FMU state, serialized (malloc'd, *size bytes). */
static char *serialized_state(fmi2Component c, size_t *size)
{
    fmi2FMUstate s = NULL;
    EXPECT(GetFMUstate(c, &s), fmi2OK);
    EXPECT(SerializedFMUstateSize(c, s, size), fmi2OK);
    char *bytes = malloc(*size);
    if (bytes == NULL) fail("malloc for the serialized state", 0, 1);
    EXPECT(SerializeFMUstate(c, s, bytes, *size), fmi2OK);
    EXPECT(FreeFMUstate(c, &s), fmi2OK);
    return bytes;
}

static void save_state(long steps, long more, double h, const char *state_path, const char *out_path)
{
    fmi2Component c = make("saver", 0);
    double t_n = exact_start(c, steps, more, h), t = 0.0;
    for (long k = 0; k < steps; k++) {
        set_exact_inputs(c, t);
        EXPECT(DoStep(c, t, h, 1), fmi2OK);
        t += h;
    }
    if (memcmp(&t, &t_n, sizeof t)) fail("time after N steps", 0, 1);
    size_t size = 0;
    char *bytes = serialized_state(c, &size);
    FILE *f = open_file(state_path, "wb");
    if (fwrite(bytes, 1, size, f) != size || fclose(f)) fail("writing the state file", 0, 1);
    free(bytes);
    FILE *out = open_file(out_path, "wb");
    continue_steps(out, c, more, h, t);
    if (fclose(out)) fail("writing the output file", 0, 1);
    EXPECT(Terminate(c), fmi2OK);
    FreeInstance(c);
    emit("\"state_bytes\": %lu, \"t_saved\": %.17g", (unsigned long)size, t);
}

static void restore_state(long steps, long more, double h, const char *state_path, const char *out_path)
{
    FILE *f = open_file(state_path, "rb");
    static char bytes[1 << 20];
    size_t size = fread(bytes, 1, sizeof bytes, f);
    fclose(f);
    if (size == 0 || size == sizeof bytes) fail("reading the state file", (int)size, 1);
    fmi2Component c = make("restorer", 0);
    double t = exact_start(c, steps, more, h);
    fmi2FMUstate s = NULL;
    EXPECT(DeSerializeFMUstate(c, bytes, size, &s), fmi2OK);
    EXPECT(SetFMUstate(c, s), fmi2OK);
    EXPECT(FreeFMUstate(c, &s), fmi2OK);
    double last = -1.0;
    EXPECT(GetRealStatus(c, 2, &last), fmi2OK);
    if (memcmp(&last, &t, sizeof t)) {
        fprintf(stderr, "lifecycle: restored fmi2LastSuccessfulTime %.17g, saved at %.17g\n", last, t);
        exit(2);
    }
    /* the restored instance serializes back to the same bytes */
    size_t again_size = 0;
    char *again = serialized_state(c, &again_size);
    int identical = again_size == size && !memcmp(again, bytes, size);
    free(again);
    FILE *out = open_file(out_path, "wb");
    continue_steps(out, c, more, h, t);
    if (fclose(out)) fail("writing the output file", 0, 1);
    EXPECT(Terminate(c), fmi2OK);
    FreeInstance(c);
    emit("\"state_bytes\": %lu, \"t_saved\": %.17g, \"reserialized_identical\": %s", (unsigned long)size, t,
         identical ? "true" : "false");
}

int main(int argc, char **argv)
{
    if (argc < 4) {
        fprintf(stderr, "usage: lifecycle LIB GUID lifecycle|forget-states|cycles|cells|save-state|restore-state "
                        "[options]\n");
        return 2;
    }
    guid = argv[2];
    const char *mode = argv[3];
    const char *state_path = NULL, *out_path = NULL;
    long steps = 200, n_cycles = 2000, warmup = 200, more = 200;
    double h = 1e-3;
    for (int i = 4; i + 1 < argc; i += 2) {
        const char *o = argv[i], *a = argv[i + 1];
        if (!strcmp(o, "--inputs")) { n_inputs = parse_vrs(a, inputs); inputs_given = 1; }
        else if (!strcmp(o, "--outputs")) n_outputs = parse_vrs(a, outputs);
        else if (!strcmp(o, "--steps")) steps = atol(a);
        else if (!strcmp(o, "--cycles")) n_cycles = atol(a);
        else if (!strcmp(o, "--warmup")) warmup = atol(a);
        else if (!strcmp(o, "--continue")) more = atol(a);
        else if (!strcmp(o, "--h")) h = atof(a);
        else if (!strcmp(o, "--fixed")) fixed_vr = atol(a);
        else if (!strcmp(o, "--tunable")) tunable_vr = atol(a);
        else if (!strcmp(o, "--boolean")) boolean_vr = atol(a);
        else if (!strcmp(o, "--state")) state_path = a;
        else if (!strcmp(o, "--out")) out_path = a;
        else if (!strcmp(o, "--int") && n_ints < 16 && strchr(a, '=')) {
            int_vrs[n_ints] = (fmi2ValueReference)strtoul(a, NULL, 10);
            int_values[n_ints++] = atoi(strchr(a, '=') + 1);
        }
        else { fprintf(stderr, "lifecycle: unknown option %s\n", o); return 2; }
    }
    if (!inputs_given || !n_outputs) {
        fprintf(stderr, "lifecycle: --inputs (possibly empty) and --outputs (not empty) are required\n");
        return 2;
    }
    load(argv[1]);
    long rss_warm = -1, rss_end = -1;
    emit("");
    if (!strcmp(mode, "lifecycle")) lifecycle(steps, h);
    else if (!strcmp(mode, "forget-states")) forget_states(steps, h);
    else if (!strcmp(mode, "cycles")) cycles(n_cycles, warmup, steps, h, &rss_warm, &rss_end);
    else if (!strcmp(mode, "cells")) cells();
    else if (!strcmp(mode, "save-state")) save_state(steps, more, h, state_path, out_path);
    else if (!strcmp(mode, "restore-state")) restore_state(steps, more, h, state_path, out_path);
    else { fprintf(stderr, "lifecycle: unknown mode %s\n", mode); return 2; }
    if (close_library() != 0) {
        fprintf(stderr, "lifecycle: unloading the library: %s\n", loader_error());
        return 2;
    }
    printf("{\"mode\": \"%s\", \"steps\": %ld, \"cycles\": %ld, \"messages\": %ld, \"error_messages\": %ld, "
           "\"rss_warm_kib\": %ld, \"rss_end_kib\": %ld, \"checksum\": %.17g, \"inputs\": %lu, \"skipped_cases\": %ld%s%s}\n",
           mode, steps, strcmp(mode, "cycles") ? 0 : n_cycles, messages, error_messages, rss_warm, rss_end, checksum,
           (unsigned long)n_inputs, skipped_cases, json_len ? ", " : "", json_len ? json : "");
    free(json);
    return 0;
}
