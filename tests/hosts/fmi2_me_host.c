/*
 * fmi2_me_host: an FMI 2.0 model-exchange host in plain C (C99; libc, libdl, libm).
 *
 * It integrates one extracted FMU (a folder with binaries/linux64/MODEL_ID.so) with a
 * fixed-step method of its own, without any other runtime: no Python, no XML parser.
 * What it would read from modelDescription.xml (model identifier, GUID, the numbers of
 * continuous states NX and event indicators NZ, value references) is given on the
 * command line.
 *
 * Build:
 *     cc -O2 -std=c99 -ffp-contract=off -Wall -Wextra -Werror -I<fmpy>/c-code fmi2_me_host.c \
 *        -o fmi2_me_host -ldl -lm
 * (-ffp-contract=off: no fused multiply-adds, so the integrator's sums are the ones written,
 * as in cosim.fmi.fmi2_me, whose numbers this host reproduces.)
 *
 * The integration is cosim.fmi.fmi2_me's fixed-step solver, call for call:
 *
 *   fmi2Instantiate(fmi2ModelExchange), the --set* options, fmi2SetupExperiment (no
 *   tolerance, start 0, no stop time), fmi2EnterInitializationMode,
 *   fmi2ExitInitializationMode; the initial event iteration (fmi2NewDiscreteStates until
 *   newDiscreteStatesNeeded is false, at most 100 calls), fmi2EnterContinuousTimeMode,
 *   fmi2GetContinuousStates, fmi2GetEventIndicators (NZ > 0).
 *   Communication step k from t = k*STEP: the inputs of row k (fmi2SetReal); with NZ > 0
 *   an indicator that changed sign by them is an event at t; then SUBSTEPS substeps of
 *   dt = STEP/SUBSTEPS. A substep [t+s, t+s+dt] is one step of the method: RK4 (default)
 *       k1 = f(t+s, x), k2 = f(t+(s+dt/2), x + dt/2 k1), k3 = f(t+(s+dt/2), x + dt/2 k2),
 *       k4 = f(t+(s+dt), x + dt k3),  x <- x + dt/6 (k1 + 2 k2 + 2 k3 + k4)
 *   or explicit Euler (--method euler: x <- x + dt f(t+s, x)), where f(t, x) is
 *   fmi2SetTime(t), fmi2SetContinuousStates(x), fmi2GetDerivatives. After each piece the
 *   FMU is put at its end (fmi2SetTime, fmi2SetContinuousStates) and its indicators read:
 *   - state event: an indicator changed sign; the crossing is bracketed by bisection to
 *     --event-tolerance (1e-10 s), re-integrating from the piece's start, and the event
 *     handled at the bracket's right end;
 *   - time event: the substep is cut at the nextEventTime of the last event iteration;
 *   - step event: fmi2CompletedIntegratorStep asks for it (skipped with
 *     --no-completed-integrator-step, as for completedIntegratorStepNotNeeded).
 *   An event: fmi2SetTime, fmi2SetContinuousStates, fmi2EnterEventMode, the event
 *   iteration, fmi2EnterContinuousTimeMode, fmi2GetContinuousStates. More than
 *   --max-events (1000) in one communication step is an error (chattering).
 *   terminateSimulation ends the run after the communication point reached.
 *   Then the outputs (fmi2GetReal, fmi2GetInteger, fmi2GetBoolean) at t_(k+1).
 *   At the end fmi2Terminate, fmi2FreeInstance.
 *
 * Modes (the first argument):
 *
 *   replay [OPTIONS] FMU_DIR MODEL_ID GUID NX NZ STEP N_STEPS IN.csv OUT.csv VRS...
 *       IN.csv as fmi2_host's replay takes it: "time,<vr>:<name>,...", one row per step
 *       (t_k = k*STEP within 1e-6 STEP, the inputs set before step k); "time" alone for
 *       no inputs. OUT.csv ("-": standard output): "time,<vr>,...[,I<vr>...][,B<vr>...]",
 *       one row per step with t_(k+1) and the Real outputs VRS (then those of --out-integer
 *       and --out-boolean), %.17g. VRS: comma-separated, ranges A-B ("0-5,12"), or none.
 *
 *   cycles [OPTIONS] CYCLES N_STEPS FMU_DIR MODEL_ID GUID NX NZ STEP
 *       The library loaded once; CYCLES times instantiate, initialize, integrate N_STEPS
 *       steps with no inputs set, terminate, free. Every cycle must end with the same
 *       states, bit for bit (else exit status 3). Prints one line:
 *           cycles=C steps=S events=E derivatives=D wall_s=...
 *
 *   misuse [OPTIONS] FMU_DIR MODEL_ID GUID NX NZ
 *       Breaks the model-exchange rules on fresh instances (fmus/README.md, "Misuse"; the
 *       native layer's fmi2_native_me.c): every case must get fmi2Error (a NaN input:
 *       fmi2Discard) with the layer's message, after which the instance takes the next
 *       legal call. Prints "ok CASE" or "FAILED CASE: why" per case, "skip CASE: why" for
 *       one that does not apply. Needs NX >= 1.
 *
 * Options (the --set* ones applied after fmi2Instantiate in the order given):
 *   --set VR=VALUE  --set-integer VR=N  --set-boolean VR=true|false|1|0  --set-string VR=TEXT
 *   --substeps N (1)  --method rk4|euler  --event-tolerance T (1e-10)  --max-events N (1000)
 *   --no-completed-integrator-step  --no-logging  --name NAME (default MODEL_ID)
 *   --out-integer VRS  --out-boolean VRS   (replay) discrete outputs to record too
 *   --events FILE     (replay) "time,kind" of every event handled (initial, input, time,
 *                     state, step), %.17g
 *   --nan-input VR    (misuse) a Real input that must make fmi2GetDerivatives discard
 *
 * Log messages go to stderr as "[instance] status category: message".
 * Exit status: 0 success; 1 an FMI call failed (the function, instance and time on
 * stderr); 2 usage or input/output error; 3 (cycles) the cycles did not end alike;
 * 4 (misuse) a case failed.
 */
#define _XOPEN_SOURCE 700 /* getline, strtok_r, clock_gettime, realpath */

#include <dlfcn.h>
#include <errno.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"

#define EXIT_FMI 1
#define EXIT_USAGE 2
#define EXIT_NOT_REPRODUCED 3
#define EXIT_MISUSE 4
#define MAX_EVENT_ITERATIONS 100

static const char *program = "fmi2_me_host";

/* ------------------------------------------------------------------ errors, memory */
static void die(int code, const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "%s: ", program);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    if (code == EXIT_USAGE)
        fprintf(stderr, "usage: %s replay|cycles|misuse ... (see the header of fmi2_me_host.c)\n", program);
    exit(code);
}

static void *xcalloc(size_t n, size_t size)
{
    void *p = calloc(n ? n : 1, size ? size : 1);
    if (!p)
        die(EXIT_USAGE, "out of memory");
    return p;
}

static char *xstrdup(const char *s)
{
    char *p = xcalloc(strlen(s) + 1, 1);
    memcpy(p, s, strlen(s) + 1);
    return p;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ------------------------------------------------------------------ parsing */
static double parse_double(const char *s, const char *what)
{
    char *end;
    errno = 0;
    double x = strtod(s, &end);
    if (end == s || *end || (errno == ERANGE && isinf(x)))
        die(EXIT_USAGE, "%s: '%s' is not a number", what, s);
    return x;
}

static long parse_long(const char *s, const char *what, long min)
{
    char *end;
    errno = 0;
    long x = strtol(s, &end, 10);
    if (end == s || *end || errno || x < min)
        die(EXIT_USAGE, "%s: '%s' is not an integer >= %ld", what, s, min);
    return x;
}

typedef struct {
    fmi2ValueReference *v;
    size_t n, cap;
} VRList;

static void vr_push(VRList *l, fmi2ValueReference vr)
{
    if (l->n == l->cap) {
        l->cap = l->cap ? 2 * l->cap : 16;
        fmi2ValueReference *p = realloc(l->v, l->cap * sizeof *p);
        if (!p)
            die(EXIT_USAGE, "out of memory");
        l->v = p;
    }
    l->v[l->n++] = vr;
}

/* "0-5,12" appended to l */
static void parse_vrs(const char *text, VRList *l)
{
    char *copy = xstrdup(text), *save = NULL;
    for (char *tok = strtok_r(copy, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        char *dash = strchr(tok, '-');
        if (dash) {
            *dash = 0;
            long a = parse_long(tok, "value reference", 0), b = parse_long(dash + 1, "value reference", 0);
            if (b < a)
                die(EXIT_USAGE, "value reference range %ld-%ld is empty", a, b);
            for (long v = a; v <= b; v++)
                vr_push(l, (fmi2ValueReference)v);
        } else {
            vr_push(l, (fmi2ValueReference)parse_long(tok, "value reference", 0));
        }
    }
    free(copy);
}

typedef enum { P_REAL, P_INTEGER, P_BOOLEAN, P_STRING } ParamKind;

typedef struct {
    ParamKind kind;
    fmi2ValueReference vr;
    double r;
    int i;
    const char *s;
} Param;

typedef struct {
    Param *p;
    size_t n;
} ParamList;

/* ------------------------------------------------------------------ logger */
static const char *status_name(fmi2Status s)
{
    switch (s) {
    case fmi2OK: return "OK";
    case fmi2Warning: return "Warning";
    case fmi2Discard: return "Discard";
    case fmi2Error: return "Error";
    case fmi2Fatal: return "Fatal";
    case fmi2Pending: return "Pending";
    }
    return "(invalid status)";
}

/* the messages since the last clear_log(), for the misuse cases to look into */
static char log_text[16384];
static size_t log_len;

static void clear_log(void)
{
    log_len = 0;
    log_text[0] = 0;
}

static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...)
{
    char text[4096];
    va_list ap;
    (void)env;
    va_start(ap, message);
    if (vsnprintf(text, sizeof text, message ? message : "", ap) < 0)
        snprintf(text, sizeof text, "%s", message);
    va_end(ap);
    fprintf(stderr, "[%s] %s %s: %s\n", instance ? instance : "?", status_name(status), category ? category : "",
            text);
    fflush(stderr);
    int n = snprintf(log_text + log_len, sizeof log_text - log_len, "%s\n", text);
    if (n > 0)
        log_len = log_len + (size_t)n < sizeof log_text ? log_len + (size_t)n : sizeof log_text - 1;
}

static void *alloc_memory(size_t nobj, size_t size)
{
    return calloc(nobj ? nobj : 1, size ? size : 1);
}

static const fmi2CallbackFunctions callbacks = {logger, alloc_memory, free, NULL, NULL};

/* ------------------------------------------------------------------ the FMU's functions */
typedef struct {
    void *lib;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2GetIntegerTYPE *getInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2GetBooleanTYPE *getBoolean;
    fmi2SetStringTYPE *setString;
    fmi2EnterEventModeTYPE *enterEventMode;
    fmi2NewDiscreteStatesTYPE *newDiscreteStates;
    fmi2EnterContinuousTimeModeTYPE *enterContinuousTimeMode;
    fmi2CompletedIntegratorStepTYPE *completedIntegratorStep;
    fmi2SetTimeTYPE *setTime;
    fmi2SetContinuousStatesTYPE *setContinuousStates;
    fmi2GetDerivativesTYPE *getDerivatives;
    fmi2GetEventIndicatorsTYPE *getEventIndicators;
    fmi2GetContinuousStatesTYPE *getContinuousStates;
    fmi2GetNominalsOfContinuousStatesTYPE *getNominals;
    fmi2GetFMUstateTYPE *getFMUstate;
    fmi2SetFMUstateTYPE *setFMUstate;
    fmi2FreeFMUstateTYPE *freeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *serializedSize;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    fmi2DoStepTYPE *doStep; /* optional: only to see it refused */
} Api;

typedef struct {
    const char *dir, *model, *guid, *name;
    char *resource_uri;
    int nx, nz, logging_on;
    Api f;
} Fmu;

static void *symbol(void *lib, const char *name)
{
    dlerror();
    return dlsym(lib, name);
}

/* dlsym() into a function pointer without an object-to-function pointer cast */
static int load(Fmu *u, void *fp, const char *name, int required)
{
    void *sym = symbol(u->f.lib, name);
    if (!sym) {
        if (required)
            fprintf(stderr, "%s: %s/binaries/linux64/%s.so has no function %s\n", program, u->dir, u->model, name);
        return !required;
    }
    memcpy(fp, &sym, sizeof sym);
    return 1;
}

/* "file://" + the absolute path, percent-encoded but for unreserved characters and '/' */
static char *file_uri(const char *path)
{
    static const char *hex = "0123456789ABCDEF";
    size_t n = strlen(path);
    char *out = xcalloc(7 + 3 * n + 1, 1), *o = out;
    memcpy(o, "file://", 7);
    o += 7;
    for (const unsigned char *p = (const unsigned char *)path; *p; p++) {
        if ((*p >= 'a' && *p <= 'z') || (*p >= 'A' && *p <= 'Z') || (*p >= '0' && *p <= '9') || strchr("-._~/", *p)) {
            *o++ = (char)*p;
        } else {
            *o++ = '%';
            *o++ = hex[*p >> 4];
            *o++ = hex[*p & 15];
        }
    }
    return out;
}

static void fmu_load(Fmu *u)
{
    char path[PATH_MAX], real[PATH_MAX];
    if (snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", u->dir, u->model) >= (int)sizeof path)
        die(EXIT_USAGE, "path too long: %s", u->dir);
    u->f.lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!u->f.lib) {
        fprintf(stderr, "%s: cannot load %s: %s\n", program, path, dlerror());
        exit(EXIT_FMI);
    }
    if (snprintf(path, sizeof path, "%s/resources", u->dir) >= (int)sizeof path)
        die(EXIT_USAGE, "path too long: %s", u->dir);
    u->resource_uri = file_uri(realpath(path, real) ? real : path);
    int ok = 1;
#define REQ(field, name) ok &= load(u, &u->f.field, name, 1)
    REQ(instantiate, "fmi2Instantiate");
    REQ(freeInstance, "fmi2FreeInstance");
    REQ(setupExperiment, "fmi2SetupExperiment");
    REQ(enterInitializationMode, "fmi2EnterInitializationMode");
    REQ(exitInitializationMode, "fmi2ExitInitializationMode");
    REQ(terminate, "fmi2Terminate");
    REQ(reset, "fmi2Reset");
    REQ(setReal, "fmi2SetReal");
    REQ(getReal, "fmi2GetReal");
    REQ(setInteger, "fmi2SetInteger");
    REQ(getInteger, "fmi2GetInteger");
    REQ(setBoolean, "fmi2SetBoolean");
    REQ(getBoolean, "fmi2GetBoolean");
    REQ(setString, "fmi2SetString");
    REQ(enterEventMode, "fmi2EnterEventMode");
    REQ(newDiscreteStates, "fmi2NewDiscreteStates");
    REQ(enterContinuousTimeMode, "fmi2EnterContinuousTimeMode");
    REQ(completedIntegratorStep, "fmi2CompletedIntegratorStep");
    REQ(setTime, "fmi2SetTime");
    REQ(setContinuousStates, "fmi2SetContinuousStates");
    REQ(getDerivatives, "fmi2GetDerivatives");
    REQ(getEventIndicators, "fmi2GetEventIndicators");
    REQ(getContinuousStates, "fmi2GetContinuousStates");
    REQ(getNominals, "fmi2GetNominalsOfContinuousStates");
    REQ(getFMUstate, "fmi2GetFMUstate");
    REQ(setFMUstate, "fmi2SetFMUstate");
    REQ(freeFMUstate, "fmi2FreeFMUstate");
    REQ(serializedSize, "fmi2SerializedFMUstateSize");
    REQ(serialize, "fmi2SerializeFMUstate");
    REQ(deserialize, "fmi2DeSerializeFMUstate");
#undef REQ
    load(u, &u->f.doStep, "fmi2DoStep", 0);
    if (!ok)
        exit(EXIT_FMI);
}

static fmi2Component fmu_instantiate(const Fmu *u, const char *guid)
{
    return u->f.instantiate(u->name, fmi2ModelExchange, guid, u->resource_uri, &callbacks, fmi2False,
                            u->logging_on ? fmi2True : fmi2False);
}

/* ------------------------------------------------------------------ the integrator */
typedef struct {
    int substeps, euler, cis, max_events;
    double event_tolerance;
} Settings;

typedef struct {
    const Fmu *u;
    fmi2Component c;
    Settings set;
    int nx, nz;
    double *x, *dx, *z, *z_new, *k1, *k2, *k3, *k4, *xt, *x_new, *x_hi, *x_mid;
    int has_next;
    double next_event;
    int terminate_requested;
    long events, derivatives;
    FILE *event_log;
} Run;

/* the failure of a call: report and return 1 */
static int failed(const char *function, const Fmu *u, fmi2Status s, double t)
{
    fprintf(stderr, "%s: %s(%s) returned fmi2%s at t = %.17g s\n", program, function, u->name, status_name(s), t);
    return 1;
}

/* FMI 2.0's camel case from the field name: fmi2 + upper-cased first letter */
static const char *fmi_name(const char *field)
{
    static char buf[64];
    snprintf(buf, sizeof buf, "fmi2%c%s", field[0] - 'a' + 'A', field + 1);
    return buf;
}

#define CALL0(run, t, fn)                                                                        \
    do {                                                                                         \
        fmi2Status s_ = (run)->u->f.fn((run)->c);                                                \
        if (s_ != fmi2OK)                                                                        \
            return failed(fmi_name(#fn), (run)->u, s_, (t));                                     \
    } while (0)

#define CALL(run, t, fn, ...)                                                                    \
    do {                                                                                         \
        fmi2Status s_ = (run)->u->f.fn((run)->c, __VA_ARGS__);                                   \
        if (s_ != fmi2OK)                                                                        \
            return failed(fmi_name(#fn), (run)->u, s_, (t));                                     \
    } while (0)

static void run_alloc(Run *r, const Fmu *u, fmi2Component c, Settings set)
{
    memset(r, 0, sizeof *r);
    r->u = u;
    r->c = c;
    r->set = set;
    r->nx = u->nx;
    r->nz = u->nz;
    double **vecs[] = {&r->x, &r->dx, &r->k1, &r->k2, &r->k3, &r->k4, &r->xt, &r->x_new, &r->x_hi, &r->x_mid};
    for (size_t i = 0; i < sizeof vecs / sizeof vecs[0]; i++)
        *vecs[i] = xcalloc((size_t)r->nx, sizeof(double));
    r->z = xcalloc((size_t)r->nz, sizeof(double));
    r->z_new = xcalloc((size_t)r->nz, sizeof(double));
}

static void run_free(Run *r)
{
    double *vecs[] = {r->x, r->dx, r->k1, r->k2, r->k3, r->k4, r->xt, r->x_new, r->x_hi, r->x_mid, r->z, r->z_new};
    for (size_t i = 0; i < sizeof vecs / sizeof vecs[0]; i++)
        free(vecs[i]);
}

/* out = f(t, x) */
static int derivatives(Run *r, double t, const double *x, double *out)
{
    CALL(r, t, setTime, t);
    if (r->nx)
        CALL(r, t, setContinuousStates, x, (size_t)r->nx);
    CALL(r, t, getDerivatives, out, (size_t)r->nx);
    r->derivatives++;
    return 0;
}

static int indicators(Run *r, double t, double *z)
{
    if (r->nz)
        CALL(r, t, getEventIndicators, z, (size_t)r->nz);
    return 0;
}

/* the FMU at (t, x); its indicators into z */
static int put_at(Run *r, double t, const double *x, double *z)
{
    CALL(r, t, setTime, t);
    if (r->nx)
        CALL(r, t, setContinuousStates, x, (size_t)r->nx);
    return indicators(r, t, z);
}

static int crossed(const Run *r, const double *z0, const double *z1)
{
    for (int i = 0; i < r->nz; i++)
        if ((z0[i] > 0) != (z1[i] > 0))
            return 1;
    return 0;
}

/* in event mode at t: fmi2NewDiscreteStates until settled, then continuous-time mode */
static int event_iteration(Run *r, double t, const char *kind)
{
    fmi2EventInfo info;
    int settled = 0;
    for (int i = 0; i < MAX_EVENT_ITERATIONS; i++) {
        memset(&info, 0, sizeof info);
        CALL(r, t, newDiscreteStates, &info);
        if (info.terminateSimulation)
            r->terminate_requested = 1;
        if (!info.newDiscreteStatesNeeded) {
            settled = 1;
            break;
        }
    }
    if (!settled) {
        fprintf(stderr, "%s: the event iteration at t = %.17g s did not settle after %d calls\n", program, t,
                MAX_EVENT_ITERATIONS);
        return 1;
    }
    CALL0(r, t, enterContinuousTimeMode);
    r->has_next = info.nextEventTimeDefined != fmi2False;
    r->next_event = info.nextEventTime;
    r->events++;
    if (r->event_log)
        fprintf(r->event_log, "%.17g,%s\n", t, kind);
    return 0;
}

static int handle_event(Run *r, double t, double *x, const char *kind, int *in_step)
{
    if (*in_step >= r->set.max_events) {
        fprintf(stderr, "%s: more than %d events in the communication step ending after t = %.17g s\n", program,
                r->set.max_events, t);
        return 1;
    }
    (*in_step)++;
    CALL(r, t, setTime, t);
    if (r->nx)
        CALL(r, t, setContinuousStates, x, (size_t)r->nx);
    CALL0(r, t, enterEventMode);
    if (event_iteration(r, t, kind))
        return 1;
    if (r->nx)
        CALL(r, t, getContinuousStates, x, (size_t)r->nx);
    return 0;
}

/* one step of the method over [t, t + dt] from x into out; base times t + (s + ...) */
static int method_step(Run *r, double t, double s, double dt, const double *x, double *out)
{
    const int n = r->nx;
    if (r->set.euler) {
        if (derivatives(r, t + s, x, r->k1))
            return 1;
        for (int i = 0; i < n; i++)
            out[i] = x[i] + dt * r->k1[i];
        return 0;
    }
    const double hd = 0.5 * dt, c = dt / 6.0;
    if (derivatives(r, t + s, x, r->k1))
        return 1;
    for (int i = 0; i < n; i++)
        r->xt[i] = x[i] + hd * r->k1[i];
    if (derivatives(r, t + (s + 0.5 * dt), r->xt, r->k2))
        return 1;
    for (int i = 0; i < n; i++)
        r->xt[i] = x[i] + hd * r->k2[i];
    if (derivatives(r, t + (s + 0.5 * dt), r->xt, r->k3))
        return 1;
    for (int i = 0; i < n; i++)
        r->xt[i] = x[i] + dt * r->k3[i];
    if (derivatives(r, t + (s + dt), r->xt, r->k4))
        return 1;
    for (int i = 0; i < n; i++)
        out[i] = x[i] + c * (((r->k1[i] + 2.0 * r->k2[i]) + 2.0 * r->k3[i]) + r->k4[i]);
    return 0;
}

static double eps_at(double t)
{
    return 4e-16 * (fabs(t) > 1.0 ? fabs(t) : 1.0);
}

/* one communication step [t, t + h] */
static int comm_step(Run *r, double t, double h, int inputs_set)
{
    const size_t bytes = (size_t)r->nx * sizeof(double);
    int in_step = 0;
    if (inputs_set && r->nz) {
        if (indicators(r, t, r->z_new))
            return 1;
        if (crossed(r, r->z, r->z_new) && handle_event(r, t, r->x, "input", &in_step))
            return 1;
        if (indicators(r, t, r->z))
            return 1;
    }
    const double dt = h / r->set.substeps;
    double s = 0.0;
    for (int j = 0; j < r->set.substeps; j++) {
        const double s_end = s + dt, t_end = t + s_end;
        double t_cur = t + s;
        for (;;) {
            if (r->has_next && r->next_event <= t_cur + eps_at(t_cur)) { /* due now */
                if (handle_event(r, t_cur, r->x, "time", &in_step) || put_at(r, t_cur, r->x, r->z))
                    return 1;
            }
            int timed = r->has_next && !(r->next_event > t_end + eps_at(t_end));
            double t_target = timed && r->next_event < t_end - eps_at(t_end) ? r->next_event : t_end;
            if (t_cur == t + s && t_target == t_end) {
                if (method_step(r, t, s, dt, r->x, r->x_new))
                    return 1;
            } else if (method_step(r, t_cur, 0.0, t_target - t_cur, r->x, r->x_new)) {
                return 1;
            }
            if (put_at(r, t_target, r->x_new, r->z_new))
                return 1;
            if (r->nz && crossed(r, r->z, r->z_new)) {
                double lo = t_cur, hi = t_target;
                memcpy(r->x_hi, r->x_new, bytes);
                while (hi - lo > r->set.event_tolerance) {
                    double mid = lo + 0.5 * (hi - lo);
                    if (mid <= lo || mid >= hi)
                        break;
                    if (method_step(r, t_cur, 0.0, mid - t_cur, r->x, r->x_mid) || put_at(r, mid, r->x_mid, r->z_new))
                        return 1;
                    if (crossed(r, r->z, r->z_new)) {
                        hi = mid;
                        memcpy(r->x_hi, r->x_mid, bytes);
                    } else {
                        lo = mid;
                    }
                }
                memcpy(r->x, r->x_hi, bytes);
                if (handle_event(r, hi, r->x, "state", &in_step))
                    return 1;
                t_cur = hi;
                if (put_at(r, t_cur, r->x, r->z))
                    return 1;
                continue;
            }
            memcpy(r->x, r->x_new, bytes);
            t_cur = t_target;
            memcpy(r->z, r->z_new, (size_t)r->nz * sizeof(double));
            if (r->set.cis) {
                fmi2Boolean enter = fmi2False, terminate = fmi2False;
                CALL(r, t_cur, completedIntegratorStep, fmi2True, &enter, &terminate);
                if (terminate)
                    r->terminate_requested = 1;
                if (enter && (handle_event(r, t_cur, r->x, "step", &in_step) || put_at(r, t_cur, r->x, r->z)))
                    return 1;
            }
            if (timed && (handle_event(r, t_cur, r->x, "time", &in_step) || put_at(r, t_cur, r->x, r->z)))
                return 1;
            if (t_cur >= t_end)
                break;
        }
        s = s_end;
    }
    return 0;
}

static int set_params(Run *r, const ParamList *params)
{
    for (size_t i = 0; i < params->n; i++) {
        const Param *p = &params->p[i];
        switch (p->kind) {
        case P_REAL: CALL(r, 0.0, setReal, &p->vr, 1, &p->r); break;
        case P_INTEGER: CALL(r, 0.0, setInteger, &p->vr, 1, &p->i); break;
        case P_BOOLEAN: CALL(r, 0.0, setBoolean, &p->vr, 1, &p->i); break;
        case P_STRING: CALL(r, 0.0, setString, &p->vr, 1, &p->s); break;
        }
    }
    return 0;
}

/* parameters, set-up, initialization and the initial event iteration */
static int initialize(Run *r, const ParamList *params)
{
    if (set_params(r, params))
        return 1;
    CALL(r, 0.0, setupExperiment, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    CALL0(r, 0.0, enterInitializationMode);
    CALL0(r, 0.0, exitInitializationMode);
    if (event_iteration(r, 0.0, "initial"))
        return 1;
    if (r->nx)
        CALL(r, 0.0, getContinuousStates, r->x, (size_t)r->nx);
    return indicators(r, 0.0, r->z);
}

/* ------------------------------------------------------------------ options */
typedef struct {
    ParamList params;
    Settings set;
    const char *name, *events;
    VRList out_int, out_bool;
    int have_nan_input;
    fmi2ValueReference nan_input;
    int logging_on;
    char **pos; /* positional arguments */
    int npos;
} Args;

static void parse_param(Args *a, ParamKind kind, const char *text)
{
    const char *eq = strchr(text, '=');
    if (!eq)
        die(EXIT_USAGE, "'%s': expected VR=VALUE", text);
    char vr[32];
    size_t n = (size_t)(eq - text);
    if (n == 0 || n >= sizeof vr)
        die(EXIT_USAGE, "'%s': bad value reference", text);
    memcpy(vr, text, n);
    vr[n] = 0;
    Param *p = realloc(a->params.p, (a->params.n + 1) * sizeof *p);
    if (!p)
        die(EXIT_USAGE, "out of memory");
    a->params.p = p;
    p = &p[a->params.n++];
    memset(p, 0, sizeof *p);
    p->kind = kind;
    p->vr = (fmi2ValueReference)parse_long(vr, "value reference", 0);
    const char *v = eq + 1;
    switch (kind) {
    case P_REAL: p->r = parse_double(v, "--set"); break;
    case P_INTEGER: p->i = (int)parse_long(v, "--set-integer", LONG_MIN); break;
    case P_BOOLEAN:
        if (!strcmp(v, "true") || !strcmp(v, "1")) p->i = fmi2True;
        else if (!strcmp(v, "false") || !strcmp(v, "0")) p->i = fmi2False;
        else die(EXIT_USAGE, "--set-boolean: '%s' is not true, false, 1 or 0", v);
        break;
    case P_STRING: p->s = v; break;
    }
}

static void parse_args(int argc, char **argv, Args *a)
{
    memset(a, 0, sizeof *a);
    a->set = (Settings){1, 0, 1, 1000, 1e-10};
    a->logging_on = 1;
    a->pos = xcalloc((size_t)argc, sizeof(char *));
    for (int i = 2; i < argc; i++) {
        const char *o = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
#define TAKES(name) (!strcmp(o, name) && (v || (die(EXIT_USAGE, "%s needs a value", name), 0)) && ++i)
        if (TAKES("--set")) parse_param(a, P_REAL, v);
        else if (TAKES("--set-integer")) parse_param(a, P_INTEGER, v);
        else if (TAKES("--set-boolean")) parse_param(a, P_BOOLEAN, v);
        else if (TAKES("--set-string")) parse_param(a, P_STRING, v);
        else if (TAKES("--substeps")) a->set.substeps = (int)parse_long(v, "--substeps", 1);
        else if (TAKES("--method")) {
            if (!strcmp(v, "euler")) a->set.euler = 1;
            else if (strcmp(v, "rk4")) die(EXIT_USAGE, "--method: '%s' is not rk4 or euler", v);
        }
        else if (TAKES("--event-tolerance")) a->set.event_tolerance = parse_double(v, "--event-tolerance");
        else if (TAKES("--max-events")) a->set.max_events = (int)parse_long(v, "--max-events", 1);
        else if (TAKES("--name")) a->name = v;
        else if (TAKES("--events")) a->events = v;
        else if (TAKES("--out-integer")) parse_vrs(v, &a->out_int);
        else if (TAKES("--out-boolean")) parse_vrs(v, &a->out_bool);
        else if (TAKES("--nan-input")) {
            a->have_nan_input = 1;
            a->nan_input = (fmi2ValueReference)parse_long(v, "--nan-input", 0);
        }
        else if (!strcmp(o, "--no-completed-integrator-step")) a->set.cis = 0;
        else if (!strcmp(o, "--no-logging")) a->logging_on = 0;
        else if (!strncmp(o, "--", 2)) die(EXIT_USAGE, "unknown option %s", o);
        else a->pos[a->npos++] = argv[i];
#undef TAKES
    }
    if (!(a->set.event_tolerance > 0))
        die(EXIT_USAGE, "--event-tolerance must be positive");
}

static void free_args(Args *a)
{
    free(a->params.p);
    free(a->out_int.v);
    free(a->out_bool.v);
    free(a->pos);
}

/* FMU_DIR MODEL_ID GUID NX NZ from pos[at..] */
static void fmu_from_args(Fmu *u, const Args *a, int at)
{
    memset(u, 0, sizeof *u);
    u->dir = a->pos[at];
    u->model = a->pos[at + 1];
    u->guid = a->pos[at + 2];
    u->nx = (int)parse_long(a->pos[at + 3], "NX", 0);
    u->nz = (int)parse_long(a->pos[at + 4], "NZ", 0);
    u->name = a->name ? a->name : u->model;
    u->logging_on = a->logging_on;
    fmu_load(u);
}

/* end an instance after a failure as FMI 2.0 allows: terminate is not called, free is */
static int end_run(Run *r, int failed_already)
{
    int rc = failed_already;
    if (!failed_already) {
        fmi2Status s = r->u->f.terminate(r->c);
        if (s != fmi2OK)
            rc = failed("fmi2Terminate", r->u, s, 0.0);
    }
    r->u->f.freeInstance(r->c);
    run_free(r);
    return rc;
}

/* ------------------------------------------------------------------ replay */
static size_t split_fields(char *line, char **fields, size_t max)
{
    size_t n = 0;
    line[strcspn(line, "\r\n")] = 0;
    for (char *p = line;; p++) {
        if (n < max)
            fields[n] = p;
        n++;
        p = strchr(p, ',');
        if (!p)
            break;
        *p = 0;
    }
    return n;
}

static int mode_replay(const Args *a)
{
    if (a->npos < 9)
        die(EXIT_USAGE, "replay needs FMU_DIR MODEL_ID GUID NX NZ STEP N_STEPS IN.csv OUT.csv [VRS...]");
    Fmu u;
    fmu_from_args(&u, a, 0);
    const double h = parse_double(a->pos[5], "STEP");
    const long n_steps = parse_long(a->pos[6], "N_STEPS", 0);
    if (!(h > 0 && isfinite(h)))
        die(EXIT_USAGE, "STEP must be a positive number");
    VRList out = {0};
    for (int i = 9; i < a->npos; i++)
        parse_vrs(a->pos[i], &out);

    FILE *in = fopen(a->pos[7], "r");
    if (!in)
        die(EXIT_USAGE, "cannot read %s: %s", a->pos[7], strerror(errno));
    char *line = NULL;
    size_t cap = 0;
    if (getline(&line, &cap, in) < 0)
        die(EXIT_USAGE, "%s is empty", a->pos[7]);
    size_t max_fields = strlen(line) + 1;
    char **fields = xcalloc(max_fields, sizeof(char *));
    const size_t nf = split_fields(line, fields, max_fields);
    if (nf < 1 || strcmp(fields[0], "time"))
        die(EXIT_USAGE, "%s: the header must start with 'time'", a->pos[7]);
    const size_t n_in = nf - 1;
    fmi2ValueReference *in_vr = xcalloc(n_in, sizeof *in_vr);
    for (size_t i = 0; i < n_in; i++) {
        char *colon = strchr(fields[i + 1], ':');
        if (colon)
            *colon = 0;
        in_vr[i] = (fmi2ValueReference)parse_long(fields[i + 1], "input value reference", 0);
    }
    double *in_val = xcalloc(n_in, sizeof(double));

    FILE *o = strcmp(a->pos[8], "-") ? fopen(a->pos[8], "w") : stdout;
    if (!o)
        die(EXIT_USAGE, "cannot write %s: %s", a->pos[8], strerror(errno));
    FILE *ev = NULL;
    if (a->events && !(ev = fopen(a->events, "w")))
        die(EXIT_USAGE, "cannot write %s: %s", a->events, strerror(errno));
    fprintf(o, "time");
    for (size_t i = 0; i < out.n; i++)
        fprintf(o, ",%u", (unsigned)out.v[i]);
    for (size_t i = 0; i < a->out_int.n; i++)
        fprintf(o, ",I%u", (unsigned)a->out_int.v[i]);
    for (size_t i = 0; i < a->out_bool.n; i++)
        fprintf(o, ",B%u", (unsigned)a->out_bool.v[i]);
    fputc('\n', o);
    if (ev)
        fprintf(ev, "time,kind\n");

    fmi2Component c = fmu_instantiate(&u, u.guid);
    if (!c) {
        fprintf(stderr, "%s: fmi2Instantiate(%s) returned NULL\n", program, u.name);
        return EXIT_FMI;
    }
    Run r;
    run_alloc(&r, &u, c, a->set);
    r.event_log = ev;
    double *y = xcalloc(out.n, sizeof(double));
    fmi2Integer *yi = xcalloc(a->out_int.n, sizeof *yi);
    fmi2Boolean *yb = xcalloc(a->out_bool.n, sizeof *yb);
    int rc = initialize(&r, &a->params);
    for (long k = 0; !rc && k < n_steps && !r.terminate_requested; k++) {
        const double t = (double)k * h;
        if (getline(&line, &cap, in) < 0)
            die(EXIT_USAGE, "%s has %ld rows, %ld needed", a->pos[7], k, n_steps);
        if (split_fields(line, fields, max_fields) != nf)
            die(EXIT_USAGE, "%s: row %ld has another number of fields than the header", a->pos[7], k + 1);
        if (fabs(parse_double(fields[0], "time") - t) > 1e-6 * h)
            die(EXIT_USAGE, "%s: row %ld has time %s, expected %.17g", a->pos[7], k + 1, fields[0], t);
        for (size_t i = 0; i < n_in; i++)
            in_val[i] = parse_double(fields[i + 1], "input");
        if (n_in) {
            fmi2Status s = u.f.setReal(c, in_vr, n_in, in_val);
            if (s != fmi2OK) {
                rc = failed("fmi2SetReal", &u, s, t);
                break;
            }
        }
        if ((rc = comm_step(&r, t, h, n_in > 0)))
            break;
        const double t1 = (double)(k + 1) * h;
        fmi2Status s = out.n ? u.f.getReal(c, out.v, out.n, y) : fmi2OK;
        if (s == fmi2OK && a->out_int.n) s = u.f.getInteger(c, a->out_int.v, a->out_int.n, yi);
        if (s == fmi2OK && a->out_bool.n) s = u.f.getBoolean(c, a->out_bool.v, a->out_bool.n, yb);
        if (s != fmi2OK) {
            rc = failed("fmi2Get*", &u, s, t1);
            break;
        }
        fprintf(o, "%.17g", t1);
        for (size_t i = 0; i < out.n; i++)
            fprintf(o, ",%.17g", y[i]);
        for (size_t i = 0; i < a->out_int.n; i++)
            fprintf(o, ",%d", (int)yi[i]);
        for (size_t i = 0; i < a->out_bool.n; i++)
            fprintf(o, ",%d", yb[i] ? 1 : 0);
        fputc('\n', o);
    }
    if (r.terminate_requested)
        fprintf(stderr, "%s: %s asked to terminate the simulation\n", program, u.name);
    rc = end_run(&r, rc);
    if (o != stdout && fclose(o) != 0)
        die(EXIT_USAGE, "cannot write %s", a->pos[8]);
    if (ev)
        fclose(ev);
    fclose(in);
    free(line);
    free(fields);
    free(in_vr);
    free(in_val);
    free(y);
    free(yi);
    free(yb);
    free(out.v);
    free(u.resource_uri);
    return rc ? EXIT_FMI : 0;
}

/* ------------------------------------------------------------------ cycles */
static int mode_cycles(const Args *a)
{
    if (a->npos != 8)
        die(EXIT_USAGE, "cycles needs CYCLES N_STEPS FMU_DIR MODEL_ID GUID NX NZ STEP");
    const long cycles = parse_long(a->pos[0], "CYCLES", 1), n_steps = parse_long(a->pos[1], "N_STEPS", 0);
    Fmu u;
    fmu_from_args(&u, a, 2);
    const double h = parse_double(a->pos[7], "STEP");
    if (!(h > 0 && isfinite(h)))
        die(EXIT_USAGE, "STEP must be a positive number");
    double *first = xcalloc((size_t)u.nx, sizeof(double));
    long events = 0, derivs = 0;
    int rc = 0, differ = 0;
    const double t0 = now_s();
    for (long cyc = 0; cyc < cycles && !rc; cyc++) {
        fmi2Component c = fmu_instantiate(&u, u.guid);
        if (!c) {
            fprintf(stderr, "%s: fmi2Instantiate(%s) returned NULL in cycle %ld\n", program, u.name, cyc);
            rc = 1;
            break;
        }
        Run r;
        run_alloc(&r, &u, c, a->set);
        rc = initialize(&r, &a->params);
        for (long k = 0; !rc && k < n_steps && !r.terminate_requested; k++)
            rc = comm_step(&r, (double)k * h, h, 0);
        if (!rc) {
            if (cyc == 0)
                memcpy(first, r.x, (size_t)u.nx * sizeof(double));
            else if (memcmp(first, r.x, (size_t)u.nx * sizeof(double)))
                differ++;
        }
        events += r.events;
        derivs += r.derivatives;
        rc = end_run(&r, rc);
    }
    if (!rc)
        printf("cycles=%ld steps=%ld events=%ld derivatives=%ld wall_s=%.3f\n", cycles, n_steps, events, derivs,
               now_s() - t0);
    if (differ)
        fprintf(stderr, "%s: %d of %ld cycles ended with other states than the first\n", program, differ, cycles);
    free(first);
    free(u.resource_uri);
    return rc ? EXIT_FMI : differ ? EXIT_NOT_REPRODUCED : 0;
}

/* ------------------------------------------------------------------ misuse */
typedef struct {
    const Fmu *u;
    const Args *a;
    int failures;
    const char *name; /* the current case */
    int bad;          /* the current case failed */
} Misuse;

static void expect(Misuse *m, int ok, const char *fmt, ...)
{
    if (ok || m->bad)
        return;
    va_list ap;
    printf("FAILED %s: ", m->name);
    va_start(ap, fmt);
    vprintf(fmt, ap);
    va_end(ap);
    printf("\n");
    m->bad = 1;
}

/* the call returned `want` and the log since the last check holds `fragment` */
static void expect_refusal(Misuse *m, const char *call, fmi2Status got, fmi2Status want, const char *fragment)
{
    expect(m, got == want, "%s returned fmi2%s, expected fmi2%s", call, status_name(got), status_name(want));
    expect(m, !fragment || strstr(log_text, fragment), "%s: the log does not say \"%s\":\n%s", call, fragment,
           log_text);
    clear_log();
}

static void expect_ok(Misuse *m, const char *call, fmi2Status got)
{
    expect(m, got == fmi2OK, "%s returned fmi2%s after the refusal (the instance must go on):\n%s", call,
           status_name(got), log_text);
    clear_log();
}

static void begin(Misuse *m, const char *name)
{
    m->name = name;
    m->bad = 0;
    clear_log();
}

static void end(Misuse *m)
{
    if (m->bad)
        m->failures++;
    else
        printf("ok %s\n", m->name);
    fflush(stdout);
}

/* a new instance with the parameters set; NULL (and the case failed) if not */
static fmi2Component fresh(Misuse *m)
{
    fmi2Component c = fmu_instantiate(m->u, m->u->guid);
    expect(m, c != NULL, "fmi2Instantiate returned NULL:\n%s", log_text);
    if (!c)
        return NULL;
    Run r = {.u = m->u, .c = c};
    if (set_params(&r, &m->a->params))
        expect(m, 0, "setting the parameters failed:\n%s", log_text);
    clear_log();
    return c;
}

/* set up, enter and (if `exit`) exit initialization mode */
static void init(Misuse *m, fmi2Component c, int exit_init)
{
    const Api *f = &m->u->f;
    expect_ok(m, "fmi2SetupExperiment", f->setupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    expect_ok(m, "fmi2EnterInitializationMode", f->enterInitializationMode(c));
    if (exit_init)
        expect_ok(m, "fmi2ExitInitializationMode", f->exitInitializationMode(c));
}

/* from event mode (after initialization) into continuous-time mode */
static void to_continuous(Misuse *m, fmi2Component c)
{
    fmi2EventInfo info;
    memset(&info, 0, sizeof info);
    expect_ok(m, "fmi2NewDiscreteStates", m->u->f.newDiscreteStates(c, &info));
    expect_ok(m, "fmi2EnterContinuousTimeMode", m->u->f.enterContinuousTimeMode(c));
}

/* n explicit Euler steps of h from the FMU's state at t0: x, dx after them */
static void euler(Misuse *m, fmi2Component c, double t0, int n, double h, double *x, double *dx)
{
    const Api *f = &m->u->f;
    const size_t nx = (size_t)m->u->nx;
    expect_ok(m, "fmi2GetContinuousStates", f->getContinuousStates(c, x, nx));
    for (int k = 0; k < n; k++) {
        expect_ok(m, "fmi2SetTime", f->setTime(c, t0 + k * h));
        expect_ok(m, "fmi2SetContinuousStates", f->setContinuousStates(c, x, nx));
        expect_ok(m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx));
        for (size_t i = 0; i < nx; i++)
            x[i] += h * dx[i];
    }
    expect_ok(m, "fmi2SetTime", f->setTime(c, t0 + n * h));
    expect_ok(m, "fmi2SetContinuousStates", f->setContinuousStates(c, x, nx));
    expect_ok(m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx));
}

static int mode_misuse(const Args *a)
{
    if (a->npos != 5)
        die(EXIT_USAGE, "misuse needs FMU_DIR MODEL_ID GUID NX NZ");
    Fmu u;
    fmu_from_args(&u, a, 0);
    if (u.nx < 1)
        die(EXIT_USAGE, "misuse needs an FMU with continuous states (NX >= 1)");
    const Api *f = &u.f;
    const size_t nx = (size_t)u.nx, nz = (size_t)u.nz;
    double *x = xcalloc(nx + 1, sizeof(double)), *dx = xcalloc(nx + 1, sizeof(double));
    double *x2 = xcalloc(nx + 1, sizeof(double)), *dx2 = xcalloc(nx + 1, sizeof(double));
    double *z = xcalloc(nz + 1, sizeof(double));
    const double h = 1e-4;
    char fragment[256];
    Misuse m = {&u, a, 0, "", 0};
    fmi2Component c;

    begin(&m, "derivatives-before-initialization");
    if ((c = fresh(&m))) {
        expect_refusal(&m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx), fmi2Error,
                       "fmi2GetDerivatives is not allowed in the instantiated state");
        expect_refusal(&m, "fmi2SetContinuousStates", f->setContinuousStates(c, x, nx), fmi2Error,
                       "fmi2SetContinuousStates is not allowed in the instantiated state");
        expect_refusal(&m, "fmi2EnterContinuousTimeMode", f->enterContinuousTimeMode(c), fmi2Error,
                       "fmi2EnterContinuousTimeMode is not allowed in the instantiated state");
        expect_ok(&m, "fmi2GetNominalsOfContinuousStates", f->getNominals(c, x, nx)); /* allowed here */
        init(&m, c, 1);
        to_continuous(&m, c);
        expect_ok(&m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx));
        f->freeInstance(c);
    }
    end(&m);

    begin(&m, "states-in-initialization-mode");
    if ((c = fresh(&m))) {
        init(&m, c, 0);
        expect_refusal(&m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx), fmi2Error,
                       "the derivatives are available after fmi2ExitInitializationMode");
        expect_refusal(&m, "fmi2GetContinuousStates", f->getContinuousStates(c, x, nx), fmi2Error,
                       "the state is set up by fmi2ExitInitializationMode");
        expect_ok(&m, "fmi2ExitInitializationMode", f->exitInitializationMode(c));
        expect_ok(&m, "fmi2GetContinuousStates", f->getContinuousStates(c, x, nx));
        f->freeInstance(c);
    }
    end(&m);

    begin(&m, "wrong-number-of-states");
    if ((c = fresh(&m))) {
        init(&m, c, 1);
        snprintf(fragment, sizeof fragment, "asked for %zu values, but %s has %zu", nx + 1, u.model, nx);
        expect_refusal(&m, "fmi2GetContinuousStates", f->getContinuousStates(c, x, nx + 1), fmi2Error, fragment);
        expect_refusal(&m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx + 1), fmi2Error, fragment);
        expect_refusal(&m, "fmi2GetNominalsOfContinuousStates", f->getNominals(c, x, nx + 1), fmi2Error, fragment);
        snprintf(fragment, sizeof fragment, "asked for %zu values, but %s has %zu", nz + 1, u.model, nz);
        expect_refusal(&m, "fmi2GetEventIndicators", f->getEventIndicators(c, z, nz + 1), fmi2Error, fragment);
        to_continuous(&m, c);
        expect_ok(&m, "fmi2GetContinuousStates", f->getContinuousStates(c, x, nx));
        snprintf(fragment, sizeof fragment, "fmi2SetContinuousStates: nx = %zu, but %s has %zu continuous states",
                 nx - 1, u.model, nx);
        expect_refusal(&m, "fmi2SetContinuousStates", f->setContinuousStates(c, x, nx - 1), fmi2Error, fragment);
        expect_refusal(&m, "fmi2SetContinuousStates", f->setContinuousStates(c, NULL, nx), fmi2Error,
                       "fmi2SetContinuousStates: nx = ");
        expect_ok(&m, "fmi2SetContinuousStates", f->setContinuousStates(c, x, nx));
        expect_ok(&m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx));
        f->freeInstance(c);
    }
    end(&m);

    begin(&m, "calls-in-the-wrong-mode");
    if ((c = fresh(&m))) {
        fmi2Boolean enter, terminate;
        fmi2EventInfo info;
        init(&m, c, 1); /* event mode */
        expect_refusal(&m, "fmi2SetContinuousStates", f->setContinuousStates(c, x, nx), fmi2Error,
                       "fmi2SetContinuousStates is not allowed in event mode (FMI 2.0 allows it in continuous-time "
                       "mode only)");
        expect_refusal(&m, "fmi2CompletedIntegratorStep", f->completedIntegratorStep(c, fmi2True, &enter, &terminate),
                       fmi2Error, "fmi2CompletedIntegratorStep is not allowed in event mode");
        expect_refusal(&m, "fmi2NewDiscreteStates", f->newDiscreteStates(c, NULL), fmi2Error,
                       "fmi2NewDiscreteStates: eventInfo is NULL");
        to_continuous(&m, c);
        expect_refusal(&m, "fmi2EnterContinuousTimeMode", f->enterContinuousTimeMode(c), fmi2Error,
                       "fmi2EnterContinuousTimeMode is not allowed in continuous-time mode");
        memset(&info, 0, sizeof info);
        expect_refusal(&m, "fmi2NewDiscreteStates", f->newDiscreteStates(c, &info), fmi2Error,
                       "fmi2NewDiscreteStates is not allowed in continuous-time mode");
        expect_refusal(&m, "fmi2CompletedIntegratorStep", f->completedIntegratorStep(c, fmi2True, NULL, NULL),
                       fmi2Error, "enterEventMode and terminateSimulation must not be NULL");
        expect_refusal(&m, "fmi2SetTime", f->setTime(c, NAN), fmi2Error, "fmi2SetTime: time = nan is not finite");
        expect_ok(&m, "fmi2CompletedIntegratorStep", f->completedIntegratorStep(c, fmi2True, &enter, &terminate));
        expect_ok(&m, "fmi2EnterEventMode", f->enterEventMode(c));
        expect_ok(&m, "fmi2EnterEventMode", f->enterEventMode(c)); /* allowed in event mode too */
        to_continuous(&m, c);
        expect_ok(&m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx));
        expect_ok(&m, "fmi2Terminate", f->terminate(c));
        expect_refusal(&m, "fmi2SetContinuousStates", f->setContinuousStates(c, x, nx), fmi2Error,
                       "fmi2SetContinuousStates is not allowed in the terminated state");
        expect_refusal(&m, "fmi2EnterEventMode", f->enterEventMode(c), fmi2Error,
                       "fmi2EnterEventMode is not allowed in the terminated state");
        expect_ok(&m, "fmi2GetContinuousStates", f->getContinuousStates(c, x, nx)); /* allowed after terminate */
        f->freeInstance(c);
    }
    end(&m);

    begin(&m, "co-simulation-call-and-unknown-references");
    if ((c = fresh(&m))) {
        const fmi2ValueReference bad = 99999;
        double v = 1.0;
        init(&m, c, 1);
        to_continuous(&m, c);
        if (f->doStep)
            expect_refusal(&m, "fmi2DoStep", f->doStep(c, 0.0, h, fmi2True), fmi2Error,
                           "was instantiated for model exchange, which has no fmi2DoStep");
        expect_refusal(&m, "fmi2GetReal", f->getReal(c, &bad, 1, &v), fmi2Error, "unknown value reference 99999");
        expect_refusal(&m, "fmi2SetReal", f->setReal(c, &bad, 1, &v), fmi2Error, "unknown value reference 99999");
        expect_ok(&m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx));
        f->freeInstance(c);
    }
    end(&m);

    begin(&m, "wrong-guid");
    c = fmu_instantiate(&u, "{00000000-0000-0000-0000-000000000000}");
    expect(&m, c == NULL, "fmi2Instantiate with another GUID returned an instance");
    expect_refusal(&m, "fmi2Instantiate", fmi2Error, fmi2Error, "does not match this binary's GUID");
    if (c)
        f->freeInstance(c);
    end(&m);

    begin(&m, "nan-input");
    if (!a->have_nan_input) {
        printf("skip nan-input: no --nan-input VR given\n");
    } else if ((c = fresh(&m))) {
        const double nan = NAN, zero = 0.0;
        init(&m, c, 1);
        to_continuous(&m, c);
        expect_ok(&m, "fmi2GetContinuousStates", f->getContinuousStates(c, x, nx));
        expect_ok(&m, "fmi2SetReal", f->setReal(c, &a->nan_input, 1, &nan));
        expect_refusal(&m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx), fmi2Discard,
                       " = nan is not finite at t = 0 s");
        expect_ok(&m, "fmi2SetReal", f->setReal(c, &a->nan_input, 1, &zero));
        expect_ok(&m, "fmi2GetDerivatives", f->getDerivatives(c, dx, nx));
        f->freeInstance(c);
    }
    if (a->have_nan_input)
        end(&m);

    begin(&m, "fmu-state-round-trip");
    if ((c = fresh(&m))) {
        fmi2FMUstate st = NULL, copy = NULL;
        size_t size = 0;
        init(&m, c, 1);
        to_continuous(&m, c);
        euler(&m, c, 0.0, 3, h, x, dx);
        expect_ok(&m, "fmi2GetFMUstate", f->getFMUstate(c, &st));
        euler(&m, c, 3 * h, 3, h, x, dx);
        expect_ok(&m, "fmi2SerializedFMUstateSize", f->serializedSize(c, st, &size));
        fmi2Byte *blob = xcalloc(size, 1);
        expect_ok(&m, "fmi2SerializeFMUstate", f->serialize(c, st, blob, size));
        expect_ok(&m, "fmi2DeSerializeFMUstate", f->deserialize(c, blob, size, &copy));
        fmi2FMUstate both[2] = {st, copy};
        for (int j = 0; j < 2 && !m.bad; j++) {
            expect_ok(&m, "fmi2SetFMUstate", f->setFMUstate(c, both[j]));
            euler(&m, c, 3 * h, 3, h, x2, dx2);
            expect(&m, !memcmp(x, x2, nx * sizeof(double)) && !memcmp(dx, dx2, nx * sizeof(double)),
                   "after fmi2SetFMUstate (%s) the same steps gave other states", j ? "deserialized" : "got");
        }
        /* bytes that are not a state of this FMU: altered, truncated */
        if (size > 0) {
            fmi2FMUstate junk = NULL;
            blob[size / 2] ^= 0x5a;
            expect_refusal(&m, "fmi2DeSerializeFMUstate (altered)", f->deserialize(c, blob, size, &junk), fmi2Error,
                           "fmi2DeSerializeFMUstate: refused");
            blob[size / 2] ^= 0x5a;
            expect_refusal(&m, "fmi2DeSerializeFMUstate (truncated)", f->deserialize(c, blob, size - 1, &junk),
                           fmi2Error, "fmi2DeSerializeFMUstate: refused");
            expect(&m, junk == NULL, "a refused fmi2DeSerializeFMUstate gave a state");
        }
        expect_ok(&m, "fmi2FreeFMUstate", f->freeFMUstate(c, &st));
        expect_ok(&m, "fmi2FreeFMUstate", f->freeFMUstate(c, &copy));
        free(blob);
        f->freeInstance(c);
    }
    end(&m);

    begin(&m, "reset-then-a-new-run");
    if ((c = fresh(&m))) {
        fmi2Component b;
        init(&m, c, 1);
        to_continuous(&m, c);
        euler(&m, c, 0.0, 5, h, x, dx);
        expect_ok(&m, "fmi2Reset", f->reset(c));
        Run r = {.u = &u, .c = c};
        if (set_params(&r, &a->params))
            expect(&m, 0, "setting the parameters after fmi2Reset failed");
        init(&m, c, 1);
        to_continuous(&m, c);
        euler(&m, c, 0.0, 5, h, x, dx);
        if ((b = fresh(&m))) {
            init(&m, b, 1);
            to_continuous(&m, b);
            euler(&m, b, 0.0, 5, h, x2, dx2);
            expect(&m, !memcmp(x, x2, nx * sizeof(double)) && !memcmp(dx, dx2, nx * sizeof(double)),
                   "after fmi2Reset the run differs from a fresh instance's");
            f->freeInstance(b);
        }
        f->freeInstance(c);
    }
    end(&m);

    begin(&m, "four-instances-side-by-side");
    {
        fmi2Component many[4] = {0};
        double *xs[4], *dxs[4];
        for (int j = 0; j < 4; j++) {
            xs[j] = xcalloc(nx, sizeof(double));
            dxs[j] = xcalloc(nx, sizeof(double));
            if ((many[j] = fresh(&m))) {
                init(&m, many[j], 1);
                to_continuous(&m, many[j]);
            }
        }
        for (int k = 0; k < 4 && !m.bad; k++)
            for (int j = 0; j < 4; j++)
                if (many[j])
                    euler(&m, many[j], k * 2 * h, 2, h, xs[j], dxs[j]);
        for (int j = 1; j < 4; j++)
            expect(&m, !memcmp(xs[0], xs[j], nx * sizeof(double)), "instance %d differs from instance 0", j);
        for (int j = 0; j < 4; j++) {
            if (many[j])
                f->freeInstance(many[j]);
            free(xs[j]);
            free(dxs[j]);
        }
    }
    end(&m);

    free(x);
    free(dx);
    free(x2);
    free(dx2);
    free(z);
    free(u.resource_uri);
    return m.failures ? EXIT_MISUSE : 0;
}

int main(int argc, char **argv)
{
    if (argc < 2)
        die(EXIT_USAGE, "no mode given");
    Args a;
    parse_args(argc, argv, &a);
    int rc;
    if (!strcmp(argv[1], "replay")) rc = mode_replay(&a);
    else if (!strcmp(argv[1], "cycles")) rc = mode_cycles(&a);
    else if (!strcmp(argv[1], "misuse")) rc = mode_misuse(&a);
    else die(EXIT_USAGE, "unknown mode '%s'", argv[1]);
    free_args(&a);
    return rc;
}
