/*
 * Drives one FMI 3.0 binary (the <id>.so extracted from a target/fmu3 package) through a
 * Co-Simulation loop or a Scheduled Execution tick loop, for valgrind memcheck
 * (tests/python/fmu3/test_fmi3_memory.py). C11, Linux: dlopen/dlsym/dlclose.
 *
 *   fmi3_loop LIB TOKEN MODE --inputs VR:N,... --outputs VR:N,... [--steps N] [--h H]
 *             [--clock VR] [--interval T] [--resources DIR/]
 *
 * --inputs/--outputs list the FMI 3.0 Float64 variables (value reference : number of elements);
 * --inputs may be "none" (TrajectoryGenerator). --resources is the resourcePath passed (default NULL).
 *
 * MODE
 *   cs   fmi3InstantiateCoSimulation, debug logging, initialization, N steps (inputs set, fmi3DoStep,
 *        outputs read); every 50 steps an FMU-state round trip (get, serialize, deserialize, set,
 *        free); rejected calls (a step off the FMU's time, a NaN input, an unknown value reference,
 *        an unsupported function, a function of another interface type); terminate, reset and a
 *        short rerun; an FMU state left for fmi3FreeInstance to free; a refused instantiation;
 *        fmi3FreeInstance(NULL); unloading the library.
 *   se   the same for fmi3InstantiateScheduledExecution, with fmi3ActivateModelPartition of the
 *        clock --clock at the ticks k * --interval, and activations off the tick grid and of a
 *        wrong clock among the rejected calls.
 *
 * Prints one JSON line; exits 0 if every call returned what it should, 2 otherwise (reason on stderr).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Inst;
typedef void (*LogFn)(void *env, int status, const char *category, const char *message);
typedef void (*VoidFn)(void *env);
typedef void (*LockFn)(void);
typedef Inst (*InstCsFn)(const char *, const char *, const char *, bool, bool, bool, bool, const uint32_t *,
                         size_t, void *, LogFn, void *);
typedef Inst (*InstSeFn)(const char *, const char *, const char *, bool, bool, void *, LogFn, VoidFn, LockFn,
                         LockFn);
typedef void (*FreeFn)(Inst);
typedef int (*InstFn)(Inst);
typedef int (*DebugFn)(Inst, bool, size_t, const char *const *);
typedef int (*EnterInitFn)(Inst, bool, double, double, bool, double);
typedef int (*GetF64Fn)(Inst, const uint32_t *, size_t, double *, size_t);
typedef int (*SetF64Fn)(Inst, const uint32_t *, size_t, const double *, size_t);
typedef int (*DoStepFn)(Inst, double, double, bool, bool *, bool *, bool *, double *);
typedef int (*ActivateFn)(Inst, uint32_t, double);
typedef int (*StateFn)(Inst, void **);
typedef int (*SetStateFn)(Inst, void *);
typedef int (*SizeFn)(Inst, void *, size_t *);
typedef int (*SerializeFn)(Inst, void *, uint8_t *, size_t);
typedef int (*DeserializeFn)(Inst, const uint8_t *, size_t, void **);
typedef int (*DirDerFn)(Inst, const uint32_t *, size_t, const uint32_t *, size_t, const double *, size_t,
                        double *, size_t);

enum { OK = 0, ERROR = 3, MAX_VARS = 32, MAX_VALUES = 256 };

static struct {
    void *lib;
    InstCsFn inst_cs;
    InstSeFn inst_se;
    FreeFn free_instance;
    DebugFn debug;
    EnterInitFn enter_init;
    InstFn exit_init, terminate, reset;
    GetF64Fn get;
    SetF64Fn set;
    DoStepFn do_step;
    ActivateFn activate;
    StateFn get_state, free_state;
    SetStateFn set_state;
    SizeFn size;
    SerializeFn serialize;
    DeserializeFn deserialize;
    DirDerFn dir_der;
} F;

static long error_messages = 0, rejected = 0, checks_failed = 0;

static void on_log(void *env, int status, const char *category, const char *message) {
    (void)env;
    (void)category;
    if (status >= ERROR) error_messages++;
    if (message == NULL) checks_failed++;
}

static void noop_env(void *env) { (void)env; }
static void noop(void) {}

static void *sym(const char *name) {
    void *p = dlsym(F.lib, name);
    if (p == NULL) {
        fprintf(stderr, "missing symbol %s\n", name);
        exit(2);
    }
    return p;
}

static void load(const char *path) {
    F.lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (F.lib == NULL) {
        fprintf(stderr, "dlopen: %s\n", dlerror());
        exit(2);
    }
    *(void **)&F.inst_cs = sym("fmi3InstantiateCoSimulation");
    *(void **)&F.inst_se = sym("fmi3InstantiateScheduledExecution");
    *(void **)&F.free_instance = sym("fmi3FreeInstance");
    *(void **)&F.debug = sym("fmi3SetDebugLogging");
    *(void **)&F.enter_init = sym("fmi3EnterInitializationMode");
    *(void **)&F.exit_init = sym("fmi3ExitInitializationMode");
    *(void **)&F.terminate = sym("fmi3Terminate");
    *(void **)&F.reset = sym("fmi3Reset");
    *(void **)&F.get = sym("fmi3GetFloat64");
    *(void **)&F.set = sym("fmi3SetFloat64");
    *(void **)&F.do_step = sym("fmi3DoStep");
    *(void **)&F.activate = sym("fmi3ActivateModelPartition");
    *(void **)&F.get_state = sym("fmi3GetFMUState");
    *(void **)&F.free_state = sym("fmi3FreeFMUState");
    *(void **)&F.set_state = sym("fmi3SetFMUState");
    *(void **)&F.size = sym("fmi3SerializedFMUStateSize");
    *(void **)&F.serialize = sym("fmi3SerializeFMUState");
    *(void **)&F.deserialize = sym("fmi3DeserializeFMUState");
    *(void **)&F.dir_der = sym("fmi3GetDirectionalDerivative");
}

typedef struct {
    uint32_t vr[MAX_VARS];
    size_t n_vr, n_values;
} Vars;

static void parse_vars(const char *text, Vars *out) {
    out->n_vr = out->n_values = 0;
    if (strcmp(text, "none") == 0 || text[0] == '\0') return;
    char *copy = strdup(text), *save = NULL;
    for (char *item = strtok_r(copy, ",", &save); item; item = strtok_r(NULL, ",", &save)) {
        unsigned vr = 0, n = 0;
        if (sscanf(item, "%u:%u", &vr, &n) != 2 || out->n_vr == MAX_VARS || out->n_values + n > MAX_VALUES) {
            fprintf(stderr, "bad variable list %s\n", text);
            exit(2);
        }
        out->vr[out->n_vr++] = vr;
        out->n_values += n;
    }
    free(copy);
}

static void expect(int status, int wanted, const char *what) {
    if (status != wanted) {
        fprintf(stderr, "%s: status %d, expected %d\n", what, status, wanted);
        checks_failed++;
    }
    if (wanted == ERROR) rejected++;
}

/* Inputs at step k: +, -, *, / only (no libm), bounded. */
static void inputs_at(long k, size_t n, double *u) {
    for (size_t i = 0; i < n; i++) u[i] = 0.1 * (double)((k + 3 * (long)i) % 17 - 8) / 8.0;
}

/* Get, serialize, deserialize, set and free an FMU state; the instance continues unchanged. */
static void state_round_trip(Inst c) {
    void *state = NULL, *copy = NULL;
    size_t size = 0;
    expect(F.get_state(c, &state), OK, "fmi3GetFMUState");
    expect(F.get_state(c, &state), OK, "fmi3GetFMUState (overwrite in place)");
    expect(F.size(c, state, &size), OK, "fmi3SerializedFMUStateSize");
    uint8_t *bytes = malloc(size ? size : 1);
    expect(F.serialize(c, state, bytes, size), OK, "fmi3SerializeFMUState");
    expect(F.deserialize(c, bytes, size, &copy), OK, "fmi3DeserializeFMUState");
    expect(F.deserialize(c, bytes, size / 2, &copy), ERROR, "fmi3DeserializeFMUState (truncated)");
    expect(F.set_state(c, copy), OK, "fmi3SetFMUState (also out of the Error the truncated bytes caused)");
    expect(F.free_state(c, &copy), OK, "fmi3FreeFMUState (copy)");
    expect(F.free_state(c, &state), OK, "fmi3FreeFMUState");
    free(bytes);
}

typedef struct {
    bool se;
    const char *token, *resources;
    Vars in, out;
    long steps;
    double h;
    uint32_t clock;
} Run;

static int advance(Inst c, const Run *r, long k) {
    if (r->se) return F.activate(c, r->clock, (double)k * r->h);
    bool event = false, terminate = false, early = false;
    double last = 0.0;
    return F.do_step(c, (double)k * r->h, r->h, true, &event, &terminate, &early, &last);
}

static Inst instantiate(const Run *r, const char *token) {
    if (r->se) return F.inst_se("loop", token, r->resources, false, true, NULL, on_log, noop_env, noop, noop);
    return F.inst_cs("loop", token, r->resources, false, true, false, false, NULL, 0, NULL, on_log, NULL);
}

/* After fmi3Error the instance is in Error; the FMU state taken there is the last good one, and setting it
 * is the way on that FMI 3.0 offers (besides fmi3Reset). */
static void refused(Inst c, int status, const char *what) {
    void *state = NULL;
    expect(status, ERROR, what);
    expect(F.get_state(c, &state), OK, "fmi3GetFMUState (in Error)");
    expect(F.set_state(c, state), OK, "fmi3SetFMUState (out of Error)");
    expect(F.free_state(c, &state), OK, "fmi3FreeFMUState");
}

/* Calls that must be refused, mid-run; each leaves the instance as it was. */
static void rejected_calls(Inst c, const Run *r, long k) {
    double u[MAX_VALUES], y[MAX_VALUES];
    uint32_t unknown = 100000;
    bool b = false;
    double last = 0.0;
    inputs_at(k, r->in.n_values, u);
    if (r->in.n_values > 0) {
        u[0] = NAN;
        refused(c, F.set(c, r->in.vr, r->in.n_vr, u, r->in.n_values), "fmi3SetFloat64 (NaN input)");
    }
    refused(c, F.get(c, &unknown, 1, y, 1), "fmi3GetFloat64 (unknown value reference)");
    refused(c, F.get(c, r->out.vr, r->out.n_vr, y, r->out.n_values + 1), "fmi3GetFloat64 (wrong nValues)");
    refused(c, F.dir_der(c, r->out.vr, 1, r->out.vr, 1, u, 1, y, 1), "fmi3GetDirectionalDerivative");
    if (r->se) {
        refused(c, F.activate(c, r->clock, ((double)k + 0.5) * r->h), "fmi3ActivateModelPartition (off tick)");
        refused(c, F.activate(c, unknown, (double)k * r->h), "fmi3ActivateModelPartition (wrong clock)");
        refused(c, F.do_step(c, (double)k * r->h, r->h, true, &b, &b, &b, &last), "fmi3DoStep (in SE)");
    } else {
        refused(c, F.do_step(c, ((double)k + 0.5) * r->h, r->h, true, &b, &b, &b, &last), "fmi3DoStep (off time)");
        refused(c, F.activate(c, 0, (double)k * r->h), "fmi3ActivateModelPartition (in CS)");
    }
}

static void run_steps(Inst c, const Run *r, long from, long to) {
    double u[MAX_VALUES], y[MAX_VALUES];
    for (long k = from; k < to; k++) {
        inputs_at(k, r->in.n_values, u);
        expect(F.set(c, r->in.vr, r->in.n_vr, u, r->in.n_values), OK, "fmi3SetFloat64 (inputs)");
        if (k % 50 == 25) rejected_calls(c, r, k);
        if (k % 50 == 10) state_round_trip(c);
        expect(advance(c, r, k), OK, r->se ? "fmi3ActivateModelPartition" : "fmi3DoStep");
        expect(F.get(c, r->out.vr, r->out.n_vr, y, r->out.n_values), OK, "fmi3GetFloat64 (outputs)");
    }
}

static void initialize(Inst c) {
    const char *categories[] = {"logStatusError", "logEvents"};
    expect(F.debug(c, true, 2, categories), OK, "fmi3SetDebugLogging");
    expect(F.enter_init(c, false, 0.0, 0.0, false, 0.0), OK, "fmi3EnterInitializationMode");
    expect(F.exit_init(c), OK, "fmi3ExitInitializationMode");
}

static void life_cycle(const Run *r) {
    Inst c = instantiate(r, r->token);
    if (c == NULL) {
        fprintf(stderr, "instantiation failed\n");
        exit(2);
    }
    initialize(c);
    run_steps(c, r, 0, r->steps);
    expect(F.terminate(c), OK, "fmi3Terminate");
    expect(F.reset(c), OK, "fmi3Reset");
    initialize(c);
    run_steps(c, r, 0, 20);
    void *forgotten = NULL;
    expect(F.get_state(c, &forgotten), OK, "fmi3GetFMUState (left for fmi3FreeInstance)");
    F.free_instance(c);
    if (instantiate(r, "{not the token}") != NULL) {
        fprintf(stderr, "a wrong token was accepted\n");
        checks_failed++;
    }
    F.free_instance(NULL);
}

static const char *option(int argc, char **argv, const char *name, const char *fallback) {
    for (int i = 4; i + 1 < argc; i++)
        if (strcmp(argv[i], name) == 0) return argv[i + 1];
    return fallback;
}

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: fmi3_loop LIB TOKEN cs|se --inputs VR:N,... --outputs VR:N,... [options]\n");
        return 2;
    }
    Run r = {.se = strcmp(argv[3], "se") == 0, .token = argv[2]};
    parse_vars(option(argc, argv, "--inputs", "none"), &r.in);
    parse_vars(option(argc, argv, "--outputs", "none"), &r.out);
    r.steps = atol(option(argc, argv, "--steps", "200"));
    r.h = atof(option(argc, argv, r.se ? "--interval" : "--h", "0.001"));
    r.clock = (uint32_t)atol(option(argc, argv, "--clock", "0"));
    r.resources = option(argc, argv, "--resources", NULL);
    load(argv[1]);
    life_cycle(&r);
    dlclose(F.lib);
    printf("{\"mode\": \"%s\", \"steps\": %ld, \"error_messages\": %ld, \"rejected\": %ld, \"checks_failed\": %ld}\n",
           argv[3], r.steps, error_messages, rejected, checks_failed);
    return checks_failed == 0 ? 0 : 2;
}
