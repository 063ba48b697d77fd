/*
 * Drives one FMI 2.0 Co-Simulation FMU binary (dlopen of the extracted <id>.so) through its
 * whole life cycle, for valgrind (memory errors, leaks) and for resident-set growth.
 *
 *   lifecycle LIB.so GUID MODE --inputs 0,1 --outputs 2,3 [--steps N] [--cycles N]
 *             [--warmup N] [--h H]
 *
 * --inputs may be empty ("--inputs ''") for a model without inputs (TrajectoryGenerator): the
 * inputs are then set with empty fmi2SetReal calls, and the one case that needs an input (a NaN
 * input) is skipped; "skipped_cases" in the JSON line counts it.
 *
 * MODE
 *   lifecycle      instantiate, debug logging, setup, initialize, N steps with inputs set and
 *                  outputs read; FMU states: get, overwrite in place, serialize, deserialize,
 *                  set, free; rejected calls (wrong time, NaN input, unsupported functions,
 *                  wrong state) each followed by a restore from a state taken in Error; status
 *                  functions; terminate, reset and rerun; a second interleaved instance;
 *                  failing instantiations; FreeInstance(NULL); dlclose.
 *   forget-states  like a careless importer: FMU states taken (and deserialized) but never
 *                  freed before fmi2FreeInstance, which "frees all the allocated memory ...
 *                  allocated by the functions of the FMU interface" (FMI 2.0.5, 2.1.5).
 *   cycles         N cycles of instantiate/setup/initialize/steps/state round trip/
 *                  terminate/free; prints VmRSS (from /proc/self/status) after --warmup
 *                  cycles and at the end.
 *
 * Prints one JSON line; exits 0 if every call returned what it should, 2 otherwise (with the
 * reason on stderr).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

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

static void *lib;
static const char *guid;
static fmi2ValueReference inputs[64], outputs[64];
static size_t n_inputs, n_outputs;
static long messages, error_messages, skipped_cases;
static int inputs_given;
static char last_message[1024];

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

static void *sym(const char *name)
{
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "lifecycle: missing symbol %s\n", name);
        exit(2);
    }
    return p;
}

static void load(const char *path)
{
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "lifecycle: dlopen %s: %s\n", path, dlerror());
        exit(2);
    }
#define LOAD(f) *(void **)(&f) = sym("fmi2" #f)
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
    FILE *f = fopen("/proc/self/status", "r");
    char line[256];
    long kib = -1;
    while (f && fgets(line, sizeof line, f))
        if (strncmp(line, "VmRSS:", 6) == 0) kib = strtol(line + 6, NULL, 10);
    if (f) fclose(f);
    return kib;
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
    if (me && !dlsym(lib, "fmi2SetTime")) fail("fmi2ModelExchange accepted", 1, 0);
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

int main(int argc, char **argv)
{
    if (argc < 4) {
        fprintf(stderr, "usage: lifecycle LIB.so GUID lifecycle|forget-states|cycles [options]\n");
        return 2;
    }
    guid = argv[2];
    const char *mode = argv[3];
    long steps = 200, n_cycles = 2000, warmup = 200;
    double h = 1e-3;
    for (int i = 4; i + 1 < argc; i += 2) {
        if (!strcmp(argv[i], "--inputs")) { n_inputs = parse_vrs(argv[i + 1], inputs); inputs_given = 1; }
        else if (!strcmp(argv[i], "--outputs")) n_outputs = parse_vrs(argv[i + 1], outputs);
        else if (!strcmp(argv[i], "--steps")) steps = atol(argv[i + 1]);
        else if (!strcmp(argv[i], "--cycles")) n_cycles = atol(argv[i + 1]);
        else if (!strcmp(argv[i], "--warmup")) warmup = atol(argv[i + 1]);
        else if (!strcmp(argv[i], "--h")) h = atof(argv[i + 1]);
        else { fprintf(stderr, "lifecycle: unknown option %s\n", argv[i]); return 2; }
    }
    if (!inputs_given || !n_outputs) {
        fprintf(stderr, "lifecycle: --inputs (possibly empty) and --outputs (not empty) are required\n");
        return 2;
    }
    load(argv[1]);
    long rss_warm = -1, rss_end = -1;
    if (!strcmp(mode, "lifecycle")) lifecycle(steps, h);
    else if (!strcmp(mode, "forget-states")) forget_states(steps, h);
    else if (!strcmp(mode, "cycles")) cycles(n_cycles, warmup, steps, h, &rss_warm, &rss_end);
    else { fprintf(stderr, "lifecycle: unknown mode %s\n", mode); return 2; }
    if (dlclose(lib) != 0) {
        fprintf(stderr, "lifecycle: dlclose: %s\n", dlerror());
        return 2;
    }
    printf("{\"mode\": \"%s\", \"steps\": %ld, \"cycles\": %ld, \"messages\": %ld, \"error_messages\": %ld, "
           "\"rss_warm_kib\": %ld, \"rss_end_kib\": %ld, \"checksum\": %.17g, \"inputs\": %zu, \"skipped_cases\": %ld}\n",
           mode, steps, strcmp(mode, "cycles") ? 0 : n_cycles, messages, error_messages, rss_warm, rss_end, checksum,
           n_inputs, skipped_cases);
    return 0;
}
