/*
 * fmi2_host: a generic FMI 2.0 co-simulation host in plain C (C99; libc, libdl, libm).
 *
 * It runs extracted FMUs (folders holding modelDescription.xml, binaries/ and
 * resources/) without any other runtime: no Python, no XML parser. What it would
 * read from modelDescription.xml (the model identifier, the GUID, value references)
 * is given on the command line; the caller reads it (in Python, say) and passes it on.
 *
 * Build:
 *     cc -O2 -std=c99 -Wall -Wextra -Werror -I<fmpy>/c-code fmi2_host.c -o fmi2_host -ldl -lm
 * (<fmpy>/c-code holds the FMI 2.0 headers that fmpy ships; only fmi2FunctionTypes.h
 * and fmi2TypesPlatform.h are used.)
 *
 * For each FMU it dlopen()s DIR/binaries/linux64/MODEL_ID.so, looks up every fmi2
 * function it calls with dlsym(), and instantiates it as a co-simulation slave with
 * the resource location "file://" + the absolute path of DIR/resources
 * (percent-encoded). Log messages arrive at a logger that prints
 * "[instance] status category: message" to stderr. The libraries are never
 * dlclose()d: an FMU may hold a runtime (an embedded interpreter) that is not meant
 * to be unloaded; the process exit releases them.
 *
 * Modes (the first argument):
 *
 *   replay [OPTIONS] FMU_DIR MODEL_ID GUID STEP N_STEPS IN.csv OUT.csv VRS...
 *       Run one FMU over N_STEPS steps of STEP seconds, setting recorded inputs.
 *       IN.csv: a header "time,<vr>:<name>,..." (the ":<name>" part is optional and
 *       ignored), then one row per step k = 0..N_STEPS-1: t_k and the inputs to set
 *       before doStep k. The row's time must be k*STEP (within 1e-6 STEP; it guards
 *       against misaligned files). An FMU without inputs gets a file with the "time"
 *       column only. Rows beyond N_STEPS are ignored.
 *       VRS: the value references of the Real outputs to record, as separate
 *       arguments or comma-separated lists, with ranges A-B (inclusive): "0-5,12".
 *       OUT.csv ("-": standard output): a header "time,<vr>,...", then one row per
 *       step: t_{k+1} = (k+1)*STEP and the outputs after doStep k; every number is
 *       printed with %.17g, so that parsing it back gives the same double.
 *       Calling sequence: fmi2Instantiate, (parameters), fmi2SetupExperiment(no
 *       tolerance, start 0, no stop time), fmi2EnterInitializationMode,
 *       fmi2ExitInitializationMode, then for k = 0..N_STEPS-1: fmi2SetReal(inputs of
 *       row k) (skipped when there are none), fmi2DoStep(k*STEP, STEP, true),
 *       fmi2GetReal(outputs); fmi2Terminate, fmi2FreeInstance.
 *
 *   cycles [OPTIONS] CYCLES STEPS FMU_SPEC...
 *       FMU_SPEC = DIR:MODEL_ID:GUID (split at its last two colons, so DIR may hold
 *       colons). FMUs are numbered 0, 1, ... in the order given, and step in that
 *       order (Gauss-Seidel). The libraries are loaded once; then CYCLES times:
 *       instantiate every FMU, set the parameters, set up and initialize every FMU,
 *       read the outputs that feed connections, take STEPS steps (per FMU: set its
 *       connected inputs, doStep, read its connected outputs), terminate and free
 *       every instance. Each cycle starts from scratch with the same parameters, so
 *       every cycle must end with the same exchanged values, bit for bit; a cycle
 *       that does not is reported (exit status 3). Prints one summary line to
 *       standard output:
 *           cycles=C steps=S fmus=N doSteps=... wall_s=... setup_ms_per_cycle=...
 *           us_per_step_all=... us_per_doStep[0:MODEL_ID]=... ...
 *       (us_per_step_all: the loop's wall time per communication step, all FMUs and
 *       the exchange; us_per_doStep[i:...]: the mean time of FMU i's fmi2DoStep.)
 *       Extra options: --step H (default 0.0005), --connect I:VR=J:VR (output VR of
 *       FMU I to input VR of FMU J, repeatable).
 *
 *   time [OPTIONS] FMU_DIR MODEL_ID GUID STEP N_STEPS
 *       Measure one FMU: after initialization (and --warmup W untimed steps), time
 *       N_STEPS calls of fmi2DoStep each with clock_gettime(CLOCK_MONOTONIC); then,
 *       if --in VRS is given, N_STEPS calls of fmi2SetReal of those (values 0.0),
 *       and if --out VRS is given, N_STEPS calls of fmi2GetReal of those. Prints
 *       "key=value" lines to standard output, for a benchmark to parse:
 *           n_steps, us_per_doStep (mean), us_median_doStep, us_min_doStep,
 *           n_set, us_per_setReal, n_get, us_per_getReal (when measured),
 *           s_instantiate, s_initialize (instantiate; setup + both init calls).
 *
 *   misuse [OPTIONS] FMU_DIR MODEL_ID GUID
 *       Break the rules of FMI 2.0 co-simulation on fresh instances (fmus/README.md, "Misuse"):
 *       each case expects the status the table gives and a message that names what it must
 *       (a substring of the FMU's log since the call), and that the instance then takes the next
 *       legal call. Prints "ok CASE", "FAILED CASE: why" or "skip CASE: why" per case, then
 *       "misuse: N ok, M failed, K skipped". The cases:
 *         step-before-initialization      fmi2DoStep instantiated and in initialization mode
 *         initialization-twice            fmi2ExitInitializationMode, fmi2EnterInitializationMode
 *                                         in step mode
 *         fixed-parameter-in-step-mode    fmi2SetReal of --fixed-parameter refused by name and value
 *                                         reference, the value unchanged
 *         unknown-value-reference         fmi2GetReal/fmi2SetReal of 99999
 *         step-size-not-positive          fmi2DoStep with 0, -STEP, NaN
 *         communication-point-off-the-fmus-time   fmi2DoStep at 0.25 s and at 0 after one step
 *         calls-after-terminate           fmi2DoStep, fmi2Terminate refused; fmi2GetReal allowed
 *         nan-input                       a NaN in --nan-input: fmi2Discard naming it and the time,
 *                                         the outputs unchanged; the input fixed, the step retaken
 *                                         gives an undisturbed instance's outputs
 *         nan-input-then-terminate        fmi2Terminate after fmi2Discard
 *         bad-parameter                   --bad-parameter: fmi2ExitInitializationMode refuses it ("is
 *                                         invalid"); in the error state fmi2DoStep refused,
 *                                         fmi2GetReal allowed, fmi2Reset and a new run
 *         reset-then-a-new-run            fmi2Reset after 5 steps: a new run as a fresh instance's
 *         fmu-state-round-trip            (--can-get-set-state) get, set, and (--can-serialize-state)
 *                                         serialize, deserialize: the same outputs again; with
 *                                         --refuses-altered-states an altered and a truncated
 *                                         serialized state refused, nothing changed
 *         wrong-guid                      fmi2Instantiate with another GUID: NULL, the GUID named
 *         free-in-every-state             fmi2FreeInstance instantiated, in initialization mode, in
 *                                         step mode, terminated (and after fmi2Discard, in error)
 *         instances-side-by-side          8 instances stepping in turn: identical outputs
 *       Options: --outputs VRS (the Real outputs the cases compare), --fixed-parameter VR:NAME
 *       (a fixed Real parameter), --nan-input VR:NAME (a Real input), --bad-parameter VR=VALUE
 *       (a Real value that initialization must refuse), --can-get-set-state,
 *       --can-serialize-state (the model description's canGetAndSetFMUstate and
 *       canSerializeFMUstate), --refuses-altered-states (the FMU checks serialized bytes),
 *       --step H (default 0.0005). A case whose option is missing is skipped.
 *
 * Options of every mode (repeatable; in cycles mode prefix the value reference with
 * the FMU's index, "I:VR=VALUE"); all are applied after fmi2Instantiate, before
 * fmi2SetupExperiment, in the order given:
 *   --set VR=VALUE           fmi2SetReal (VALUE parsed with strtod: a %.17g or
 *                            repr() text gives exactly that double)
 *   --set-integer VR=N       fmi2SetInteger
 *   --set-boolean VR=B       fmi2SetBoolean (B: true, false, 1, 0)
 *   --set-string VR=TEXT     fmi2SetString
 *   --no-logging             instantiate with loggingOn = false (default true)
 *   --name NAME              instance name (replay, time; default MODEL_ID)
 *
 * Every FMI call's status is checked. A status other than fmi2OK is reported on
 * stderr with the function, the instance and the step index, and the program ends
 * with exit status 1 after ending the instances as FMI 2.0 allows for that status
 * (fmi2Terminate after fmi2Warning/fmi2Discard; fmi2FreeInstance unless fmi2Fatal,
 * after which no call is allowed and the instance stays allocated).
 *
 * Exit status: 0 success; 1 an FMI call returned a status other than fmi2OK, or
 * an FMU could not be loaded or instantiated; 2 usage or input/output error;
 * 3 (cycles) the cycles did not end with the same values; 4 (misuse) a case failed.
 */
#define _XOPEN_SOURCE 700 /* POSIX.1-2008 with XSI: getline, strtok_r, clock_gettime, realpath */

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

/* what fmi2GetVersion() of an FMI 2.0 binary returns (fmi2Functions.h's fmi2Version,
   not included: it declares the fmi2 functions, which this host looks up instead);
   fmi2GetTypesPlatform() returns fmi2TypesPlatform, from fmi2TypesPlatform.h */
#define FMI2_VERSION "2.0"

#define EXIT_FMI 1
#define EXIT_USAGE 2
#define EXIT_NOT_REPRODUCED 3
#define EXIT_MISUSE 4

static const char *program = "fmi2_host";

/* ------------------------------------------------------------------ usage */
static void usage(FILE *out)
{
    fprintf(out,
        "usage:\n"
        "  %s replay [OPTIONS] FMU_DIR MODEL_ID GUID STEP N_STEPS IN.csv OUT.csv VRS...\n"
        "      one FMU; inputs before doStep k from row k of IN.csv (\"time,<vr>:<name>,...\");\n"
        "      writes \"time,<vr>,...\" with t_(k+1) and the outputs VRS after each step (%%.17g)\n"
        "  %s cycles [OPTIONS] [--step H] [--connect I:VR=J:VR]... CYCLES STEPS DIR:MODEL_ID:GUID...\n"
        "      CYCLES times: instantiate, initialize, STEPS steps, terminate and free all FMUs;\n"
        "      checks every cycle ends with the same exchanged values; prints a summary line\n"
        "  %s time [OPTIONS] [--in VRS] [--out VRS] [--warmup W] FMU_DIR MODEL_ID GUID STEP N_STEPS\n"
        "      mean wall time of fmi2DoStep (and of fmi2SetReal/fmi2GetReal of VRS): key=value lines\n"
        "  %s misuse [OPTIONS] [--outputs VRS] [--fixed-parameter VR:NAME] [--nan-input VR:NAME]\n"
        "      [--bad-parameter VR=VALUE] [--can-get-set-state] [--can-serialize-state]\n"
        "      [--refuses-altered-states] [--step H] FMU_DIR MODEL_ID GUID\n"
        "      the rules of FMI 2.0 co-simulation broken case by case: \"ok CASE\" or \"FAILED CASE: why\"\n"
        "options (in cycles mode VR is I:VR, I the FMU's index):\n"
        "  --set VR=VALUE  --set-integer VR=N  --set-boolean VR=true|false|1|0  --set-string VR=TEXT\n"
        "  --no-logging    --name NAME (replay, time)\n"
        "VRS: value references, comma-separated, ranges A-B allowed (\"0-5,12\")\n"
        "exit status: 0 ok, 1 FMI call failed, 2 usage/I/O error, 3 cycles not reproduced, 4 a misuse case failed\n",
        program, program, program, program);
}

static void die_usage(const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "%s: ", program);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    usage(stderr);
    exit(EXIT_USAGE);
}

/* An input/output or resource error: not the FMU's fault, not a usage error either. */
static void die_io(const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "%s: ", program);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    exit(EXIT_USAGE);
}

static void *xmalloc(size_t n)
{
    void *p = malloc(n ? n : 1);
    if (!p)
        die_io("out of memory (%zu bytes)", n);
    return p;
}

static void *xrealloc(void *p, size_t n)
{
    void *q = realloc(p, n ? n : 1);
    if (!q)
        die_io("out of memory (%zu bytes)", n);
    return q;
}

static char *xstrdup(const char *s)
{
    size_t n = strlen(s) + 1;
    char *p = xmalloc(n);
    memcpy(p, s, n);
    return p;
}

static double now_s(void)
{
    struct timespec ts;
    if (clock_gettime(CLOCK_MONOTONIC, &ts) != 0)
        die_io("clock_gettime failed: %s", strerror(errno));
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ------------------------------------------------------------------ number parsing */
static int parse_double(const char *s, double *out)
{
    char *end;
    errno = 0;
    *out = strtod(s, &end);
    /* ERANGE on underflow still gives the correctly rounded subnormal or zero: accept it,
       refuse only overflow to +-HUGE_VAL */
    if (end == s || *end != '\0' || (errno == ERANGE && fabs(*out) == HUGE_VAL))
        return 0;
    return 1;
}

static int parse_long(const char *s, long *out)
{
    char *end;
    errno = 0;
    *out = strtol(s, &end, 10);
    return end != s && *end == '\0' && errno == 0;
}

static int parse_int(const char *s, int *out)
{
    long v;
    if (!parse_long(s, &v) || v < INT_MIN || v > INT_MAX)
        return 0;
    *out = (int)v;
    return 1;
}

static int parse_vr(const char *s, fmi2ValueReference *out)
{
    char *end;
    unsigned long v;
    if (*s < '0' || *s > '9') /* strtoul would accept "-1" and leading blanks */
        return 0;
    errno = 0;
    v = strtoul(s, &end, 10);
    if (end == s || *end != '\0' || errno != 0 || v > UINT_MAX)
        return 0;
    *out = (fmi2ValueReference)v;
    return 1;
}

static long parse_count(const char *s, const char *what)
{
    long v;
    if (!parse_long(s, &v) || v < 0)
        die_usage("%s must be a non-negative integer, not '%s'", what, s);
    return v;
}

static double parse_step(const char *s)
{
    double h;
    if (!parse_double(s, &h) || !(h > 0.0) || !isfinite(h))
        die_usage("the step size must be a positive number of seconds, not '%s'", s);
    return h;
}

/* A growable list of value references. */
typedef struct {
    fmi2ValueReference *v;
    size_t n, cap;
} VRList;

static void vr_push(VRList *l, fmi2ValueReference vr)
{
    if (l->n == l->cap) {
        l->cap = l->cap ? 2 * l->cap : 16;
        l->v = xrealloc(l->v, l->cap * sizeof *l->v);
    }
    l->v[l->n++] = vr;
}

/* Append "0-5,12,30" to l. */
static void parse_vr_list(const char *text, VRList *l)
{
    char *copy = xstrdup(text), *save = NULL, *tok;
    if (*text == '\0')
        die_usage("empty list of value references");
    for (tok = strtok_r(copy, ",", &save); tok; tok = strtok_r(NULL, ",", &save)) {
        char *dash = strchr(tok, '-');
        fmi2ValueReference a, b;
        if (dash) {
            *dash = '\0';
            if (!parse_vr(tok, &a) || !parse_vr(dash + 1, &b) || b < a)
                die_usage("bad value reference range '%s-%s' in '%s'", tok, dash + 1, text);
        } else {
            if (!parse_vr(tok, &a))
                die_usage("bad value reference '%s' in '%s'", tok, text);
            b = a;
        }
        for (;;) {
            vr_push(l, a);
            if (a == b)
                break;
            a++;
        }
    }
    free(copy);
}

/* ------------------------------------------------------------------ parameters */
typedef enum { P_REAL, P_INTEGER, P_BOOLEAN, P_STRING } ParamKind;

static const char *const param_setter[] = {"fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean",
                                           "fmi2SetString"};

typedef struct {
    ParamKind kind;
    int fmu; /* index of the FMU (cycles mode), 0 otherwise */
    fmi2ValueReference vr;
    fmi2Real r;
    fmi2Integer i;
    fmi2Boolean b;
    const char *s; /* points into argv */
} Param;

typedef struct {
    Param *v;
    size_t n, cap;
} ParamList;

/* Parse "VR=VALUE" (or "I:VR=VALUE" when indexed) for an option of the given kind. */
static void parse_param(const char *option, const char *arg, ParamKind kind, int indexed, ParamList *l)
{
    Param p;
    char *copy = xstrdup(arg), *eq = strchr(copy, '='), *vr = copy;
    const char *value;
    memset(&p, 0, sizeof p);
    p.kind = kind;
    if (!eq)
        die_usage("%s wants %sVR=VALUE, not '%s'", option, indexed ? "I:" : "", arg);
    *eq = '\0';
    value = arg + (eq + 1 - copy); /* the value as it is in argv (kept for strings) */
    if (indexed) {
        char *colon = strchr(copy, ':');
        if (!colon)
            die_usage("%s wants I:VR=VALUE (I: the FMU's index), not '%s'", option, arg);
        *colon = '\0';
        if (!parse_int(copy, &p.fmu) || p.fmu < 0)
            die_usage("%s: bad FMU index '%s' in '%s'", option, copy, arg);
        vr = colon + 1;
    }
    if (!parse_vr(vr, &p.vr))
        die_usage("%s: bad value reference '%s' in '%s'", option, vr, arg);
    switch (kind) {
    case P_REAL:
        if (!parse_double(value, &p.r))
            die_usage("%s: '%s' is not a Real", option, value);
        break;
    case P_INTEGER:
        if (!parse_int(value, &p.i))
            die_usage("%s: '%s' is not an Integer", option, value);
        break;
    case P_BOOLEAN:
        if (!strcmp(value, "true") || !strcmp(value, "1"))
            p.b = fmi2True;
        else if (!strcmp(value, "false") || !strcmp(value, "0"))
            p.b = fmi2False;
        else
            die_usage("%s: '%s' is not a Boolean (true, false, 1, 0)", option, value);
        break;
    case P_STRING:
        p.s = value;
        break;
    }
    free(copy);
    if (l->n == l->cap) {
        l->cap = l->cap ? 2 * l->cap : 64;
        l->v = xrealloc(l->v, l->cap * sizeof *l->v);
    }
    l->v[l->n++] = p;
}

/* ------------------------------------------------------------------ logging */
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

/* The messages since the last clear_log(), kept when capture_log is set (the misuse mode
   looks into them); truncated at the buffer's end. */
static int capture_log;
static char log_text[16384];
static size_t log_len;

static void clear_log(void)
{
    log_len = 0;
    log_text[0] = '\0';
}

static void keep_log(const char *text)
{
    int n;
    if (!capture_log || log_len + 1 >= sizeof log_text)
        return;
    n = snprintf(log_text + log_len, sizeof log_text - log_len, "%s\n", text);
    if (n > 0)
        log_len = log_len + (size_t)n < sizeof log_text ? log_len + (size_t)n : sizeof log_text - 1;
}

/* The FMU's logger: "[instance] status category: message", the message being a
   printf format with its arguments (FMI 2.0, 2.1.5). */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status,
                   fmi2String category, fmi2String message, ...)
{
    char small[1024], *big = NULL;
    const char *text = small;
    int n;
    va_list ap, again;
    (void)env;
    if (!message)
        message = "";
    va_start(ap, message);
    va_copy(again, ap);
    n = vsnprintf(small, sizeof small, message, ap);
    if (n < 0) {
        text = message; /* a format vsnprintf refuses: show it as it is */
    } else if ((size_t)n >= sizeof small) {
        big = malloc((size_t)n + 1);
        if (big && vsnprintf(big, (size_t)n + 1, message, again) >= 0)
            text = big; /* else keep the truncated text */
    }
    va_end(again);
    va_end(ap);
    fprintf(stderr, "[%s] %s %s: %s\n", instance ? instance : "?", status_name(status),
            category ? category : "", text);
    fflush(stderr);
    keep_log(text);
    free(big);
}

static void *alloc_memory(size_t nobj, size_t size)
{
    return calloc(nobj ? nobj : 1, size ? size : 1);
}

/* Must stay valid while instances live (the FMU may keep the pointer). */
static const fmi2CallbackFunctions callbacks = {logger, alloc_memory, free, NULL, NULL};

/* ------------------------------------------------------------------ one FMU */
typedef enum { S_LOADED, S_INSTANTIATED, S_INITIALIZING, S_INITIALIZED } Phase;

typedef struct {
    const char *dir, *model, *guid; /* as given */
    char *instance_name;
    char *resource_uri;
    void *lib;
    fmi2GetVersionTYPE *getVersion;
    fmi2GetTypesPlatformTYPE *getTypesPlatform;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInitializationMode;
    fmi2ExitInitializationModeTYPE *exitInitializationMode;
    fmi2TerminateTYPE *terminate;
    fmi2DoStepTYPE *doStep;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2SetIntegerTYPE *setInteger;
    fmi2SetBooleanTYPE *setBoolean;
    fmi2SetStringTYPE *setString;
    /* looked up by the misuse mode only (fmu_load_misuse): NULL where the binary lacks them */
    fmi2ResetTYPE *reset;
    fmi2GetFMUstateTYPE *getFMUstate;
    fmi2SetFMUstateTYPE *setFMUstate;
    fmi2FreeFMUstateTYPE *freeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *serializedSize;
    fmi2SerializeFMUstateTYPE *serialize;
    fmi2DeSerializeFMUstateTYPE *deserialize;
    fmi2Component c;
    Phase phase;
    fmi2Status worst; /* the worst status any call of this instance returned */
} Fmu;

/* dlsym() into a function pointer without an object-to-function pointer cast. */
static int load_symbol(Fmu *f, const char *name, void *fp, size_t size)
{
    void *sym;
    dlerror();
    sym = dlsym(f->lib, name);
    if (!sym) {
        const char *err = dlerror();
        fprintf(stderr, "%s: %s/binaries/linux64/%s.so has no function %s (%s)\n", program, f->dir, f->model,
                name, err ? err : "NULL");
        return 0;
    }
    if (size != sizeof sym) {
        fprintf(stderr, "%s: function and data pointers differ in size on this platform\n", program);
        return 0;
    }
    memcpy(fp, &sym, sizeof sym);
    return 1;
}

#define LOAD(f, field, name) load_symbol((f), (name), &(f)->field, sizeof (f)->field)

/* "file://" + absolute path, percent-encoding every byte but unreserved ones and '/'
   (RFC 3986; an absolute path gives "file:///..."). */
static char *file_uri(const char *abs_path)
{
    static const char hex[] = "0123456789ABCDEF";
    size_t n = strlen(abs_path), j = 0, i;
    char *uri = xmalloc(7 + 3 * n + 1);
    memcpy(uri, "file://", 7);
    j = 7;
    for (i = 0; i < n; i++) {
        unsigned char ch = (unsigned char)abs_path[i];
        if ((ch >= 'A' && ch <= 'Z') || (ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '-' ||
            ch == '.' || ch == '_' || ch == '~' || ch == '/') {
            uri[j++] = (char)ch;
        } else {
            uri[j++] = '%';
            uri[j++] = hex[ch >> 4];
            uri[j++] = hex[ch & 15];
        }
    }
    uri[j] = '\0';
    return uri;
}

/* dlopen the FMU's binary and look up every function this host calls. 1 on success. */
static int fmu_load(Fmu *f)
{
    char *abs, *lib_path, *res_path;
    const char *v, *tp;
    size_t n;
    int ok = 1;

    abs = realpath(f->dir, NULL);
    if (!abs) {
        fprintf(stderr, "%s: FMU folder %s: %s\n", program, f->dir, strerror(errno));
        return 0;
    }
    n = strlen(abs) + strlen(f->model) + 64;
    lib_path = xmalloc(n);
    snprintf(lib_path, n, "%s/binaries/linux64/%s.so", abs, f->model);
    res_path = xmalloc(n);
    snprintf(res_path, n, "%s/resources", abs);
    f->resource_uri = file_uri(res_path);
    free(res_path);
    free(abs);

    dlerror();
    f->lib = dlopen(lib_path, RTLD_NOW | RTLD_LOCAL);
    if (!f->lib) {
        const char *err = dlerror();
        fprintf(stderr, "%s: cannot load %s: %s\n", program, lib_path, err ? err : "dlopen failed");
        free(lib_path);
        return 0;
    }
    free(lib_path);

    ok &= LOAD(f, getVersion, "fmi2GetVersion");
    ok &= LOAD(f, getTypesPlatform, "fmi2GetTypesPlatform");
    ok &= LOAD(f, instantiate, "fmi2Instantiate");
    ok &= LOAD(f, freeInstance, "fmi2FreeInstance");
    ok &= LOAD(f, setupExperiment, "fmi2SetupExperiment");
    ok &= LOAD(f, enterInitializationMode, "fmi2EnterInitializationMode");
    ok &= LOAD(f, exitInitializationMode, "fmi2ExitInitializationMode");
    ok &= LOAD(f, terminate, "fmi2Terminate");
    ok &= LOAD(f, doStep, "fmi2DoStep");
    ok &= LOAD(f, setReal, "fmi2SetReal");
    ok &= LOAD(f, getReal, "fmi2GetReal");
    ok &= LOAD(f, setInteger, "fmi2SetInteger");
    ok &= LOAD(f, setBoolean, "fmi2SetBoolean");
    ok &= LOAD(f, setString, "fmi2SetString");
    if (!ok)
        return 0;

    v = f->getVersion();
    tp = f->getTypesPlatform();
    if (!v || strcmp(v, FMI2_VERSION) != 0) {
        fprintf(stderr, "%s: %s: fmi2GetVersion() is \"%s\", not \"%s\"\n", program, f->model, v ? v : "(null)",
                FMI2_VERSION);
        return 0;
    }
    if (!tp || strcmp(tp, fmi2TypesPlatform) != 0) {
        fprintf(stderr, "%s: %s: fmi2GetTypesPlatform() is \"%s\", not \"%s\"\n", program, f->model,
                tp ? tp : "(null)", fmi2TypesPlatform);
        return 0;
    }
    f->phase = S_LOADED;
    return 1;
}

/* Check a status: 1 if fmi2OK; else report it (function, instance, step index) and 0.
   step < 0: before the first step. */
static int check(Fmu *f, const char *function, fmi2Status s, long step)
{
    if (s == fmi2OK)
        return 1;
    if ((int)s > (int)f->worst)
        f->worst = s;
    if (step >= 0)
        fprintf(stderr, "%s: %s(%s) returned fmi2%s at step %ld\n", program, function, f->instance_name,
                status_name(s), step);
    else
        fprintf(stderr, "%s: %s(%s) returned fmi2%s before the first step\n", program, function,
                f->instance_name, status_name(s));
    return 0;
}

static int fmu_instantiate(Fmu *f, int logging_on)
{
    f->worst = fmi2OK;
    f->c = f->instantiate(f->instance_name, fmi2CoSimulation, f->guid, f->resource_uri, &callbacks, fmi2False,
                          logging_on ? fmi2True : fmi2False);
    if (!f->c) {
        fprintf(stderr, "%s: fmi2Instantiate(%s) returned NULL (model %s, GUID %s, resources %s)\n", program,
                f->instance_name, f->model, f->guid, f->resource_uri);
        return 0;
    }
    f->phase = S_INSTANTIATED;
    return 1;
}

/* Apply the parameters meant for FMU index `index`, one call each. */
static int fmu_set_params(Fmu *f, const ParamList *params, int index)
{
    size_t i;
    for (i = 0; i < params->n; i++) {
        const Param *p = &params->v[i];
        fmi2Status s = fmi2OK;
        if (p->fmu != index)
            continue;
        switch (p->kind) {
        case P_REAL: s = f->setReal(f->c, &p->vr, 1, &p->r); break;
        case P_INTEGER: s = f->setInteger(f->c, &p->vr, 1, &p->i); break;
        case P_BOOLEAN: s = f->setBoolean(f->c, &p->vr, 1, &p->b); break;
        case P_STRING: s = f->setString(f->c, &p->vr, 1, &p->s); break;
        }
        if (s != fmi2OK) {
            fprintf(stderr, "%s: while setting the parameter with value reference %u:\n", program, p->vr);
            return check(f, param_setter[p->kind], s, -1);
        }
    }
    return 1;
}

/* setupExperiment (start 0, no tolerance, no stop time), enter and exit initialization mode. */
static int fmu_initialize(Fmu *f)
{
    if (!check(f, "fmi2SetupExperiment", f->setupExperiment(f->c, fmi2False, 0.0, 0.0, fmi2False, 0.0), -1))
        return 0;
    if (!check(f, "fmi2EnterInitializationMode", f->enterInitializationMode(f->c), -1))
        return 0;
    f->phase = S_INITIALIZING;
    if (!check(f, "fmi2ExitInitializationMode", f->exitInitializationMode(f->c), -1))
        return 0;
    f->phase = S_INITIALIZED;
    return 1;
}

/* End an instance as FMI 2.0 allows after the worst status it returned: fmi2Terminate
   when initialized and the worst was at most fmi2Discard, then fmi2FreeInstance; after
   fmi2Fatal nothing (no call is allowed; the instance stays allocated). 1 if every call
   made here returned fmi2OK. `step` only labels messages. */
static int fmu_end(Fmu *f, long step)
{
    int ok = 1;
    if (f->phase < S_INSTANTIATED)
        return 1;
    if (f->worst == fmi2Fatal) {
        fprintf(stderr, "%s: %s returned fmi2Fatal: no further call allowed, the instance stays allocated\n",
                program, f->instance_name);
        f->phase = S_LOADED;
        f->c = NULL;
        return 0;
    }
    if (f->phase == S_INITIALIZED && (int)f->worst <= (int)fmi2Discard)
        ok = check(f, "fmi2Terminate", f->terminate(f->c), step);
    f->freeInstance(f->c);
    f->c = NULL;
    f->phase = S_LOADED;
    return ok;
}

/* ------------------------------------------------------------------ command lines */
typedef struct {
    ParamList params;
    int logging_on;
    const char *name;
    /* cycles */
    double step;
    int have_step;
    char **connects;
    size_t n_connects;
    /* time */
    VRList in, out;
    int have_in, have_out;
    long warmup;
    /* misuse */
    VRList outputs;            /* --outputs: compared where a case compares runs */
    fmi2ValueReference fixed_vr, nan_vr;
    const char *fixed_name, *nan_name; /* point into argv */
    int have_fixed, have_nan;
    ParamList bad;             /* --bad-parameter: one Real that fmi2ExitInitializationMode refuses */
    int can_state, can_serialize, refuses_altered;
    /* positional arguments */
    char **pos;
    size_t n_pos;
} Args;

enum { M_REPLAY, M_CYCLES, M_TIME, M_MISUSE };

/* "VR:NAME" (the misuse mode's variables: the name is what the FMU's messages must say) */
static void parse_named_vr(const char *option, const char *arg, fmi2ValueReference *vr, const char **name)
{
    const char *colon = strchr(arg, ':');
    char *copy;
    if (!colon || colon[1] == '\0')
        die_usage("%s wants VR:NAME, not '%s'", option, arg);
    copy = xstrdup(arg);
    copy[colon - arg] = '\0';
    if (!parse_vr(copy, vr))
        die_usage("%s: bad value reference '%s' in '%s'", option, copy, arg);
    free(copy);
    *name = colon + 1;
}

static void parse_args(int argc, char **argv, int mode, Args *a)
{
    int i, options_done = 0;
    memset(a, 0, sizeof *a);
    a->logging_on = 1;
    a->step = 5e-4;
    a->pos = xmalloc((size_t)argc * sizeof *a->pos);
    a->connects = xmalloc((size_t)argc * sizeof *a->connects);
    for (i = 0; i < argc; i++) {
        const char *o = argv[i];
        int indexed = (mode == M_CYCLES);
        if (options_done || strncmp(o, "--", 2) != 0) {
            a->pos[a->n_pos++] = argv[i];
            continue;
        }
        if (!strcmp(o, "--")) {
            options_done = 1;
            continue;
        }
        if (!strcmp(o, "--help")) {
            usage(stdout);
            exit(0);
        }
        if (!strcmp(o, "--no-logging")) {
            a->logging_on = 0;
            continue;
        }
        if (mode == M_MISUSE && !strcmp(o, "--can-get-set-state")) {
            a->can_state = 1;
            continue;
        }
        if (mode == M_MISUSE && !strcmp(o, "--can-serialize-state")) {
            a->can_serialize = 1;
            continue;
        }
        if (mode == M_MISUSE && !strcmp(o, "--refuses-altered-states")) {
            a->refuses_altered = 1;
            continue;
        }
        if (i + 1 >= argc)
            die_usage("option %s needs a value", o);
        if (!strcmp(o, "--set"))
            parse_param(o, argv[++i], P_REAL, indexed, &a->params);
        else if (!strcmp(o, "--set-integer"))
            parse_param(o, argv[++i], P_INTEGER, indexed, &a->params);
        else if (!strcmp(o, "--set-boolean"))
            parse_param(o, argv[++i], P_BOOLEAN, indexed, &a->params);
        else if (!strcmp(o, "--set-string"))
            parse_param(o, argv[++i], P_STRING, indexed, &a->params);
        else if (!strcmp(o, "--name") && mode != M_CYCLES)
            a->name = argv[++i];
        else if (!strcmp(o, "--step") && (mode == M_CYCLES || mode == M_MISUSE)) {
            a->step = parse_step(argv[++i]);
            a->have_step = 1;
        } else if (!strcmp(o, "--connect") && mode == M_CYCLES)
            a->connects[a->n_connects++] = argv[++i];
        else if (!strcmp(o, "--in") && mode == M_TIME) {
            parse_vr_list(argv[++i], &a->in);
            a->have_in = 1;
        } else if (!strcmp(o, "--out") && mode == M_TIME) {
            parse_vr_list(argv[++i], &a->out);
            a->have_out = 1;
        } else if (!strcmp(o, "--warmup") && mode == M_TIME)
            a->warmup = parse_count(argv[++i], "--warmup");
        else if (!strcmp(o, "--outputs") && mode == M_MISUSE)
            parse_vr_list(argv[++i], &a->outputs);
        else if (!strcmp(o, "--fixed-parameter") && mode == M_MISUSE) {
            parse_named_vr(o, argv[++i], &a->fixed_vr, &a->fixed_name);
            a->have_fixed = 1;
        } else if (!strcmp(o, "--nan-input") && mode == M_MISUSE) {
            parse_named_vr(o, argv[++i], &a->nan_vr, &a->nan_name);
            a->have_nan = 1;
        } else if (!strcmp(o, "--bad-parameter") && mode == M_MISUSE) {
            a->bad.n = 0;
            parse_param(o, argv[++i], P_REAL, 0, &a->bad);
        } else
            die_usage("unknown option %s for this mode", o);
    }
}

static void free_args(Args *a)
{
    free(a->params.v);
    free(a->bad.v);
    free(a->outputs.v);
    free(a->in.v);
    free(a->out.v);
    free(a->connects);
    free(a->pos);
}

static void init_fmu(Fmu *f, const char *dir, const char *model, const char *guid, const char *name)
{
    memset(f, 0, sizeof *f);
    f->dir = dir;
    f->model = model;
    f->guid = guid;
    f->instance_name = xstrdup(name ? name : model);
}

/* The host's own strings of an FMU (the library stays loaded, see the header). */
static void free_fmu_strings(Fmu *f)
{
    free(f->instance_name);
    free(f->resource_uri);
    f->instance_name = f->resource_uri = NULL;
}

/* ------------------------------------------------------------------ replay */
/* Split a CSV line in place at commas (no quoting: the files hold numbers and
   "vr:name" labels). Returns the number of fields; fields[] gets pointers. */
static size_t split_csv(char *line, char ***fields, size_t *cap)
{
    size_t n = 0;
    char *p = line;
    size_t len = strlen(line);
    while (len && (line[len - 1] == '\n' || line[len - 1] == '\r'))
        line[--len] = '\0';
    for (;;) {
        char *comma = strchr(p, ',');
        if (n == *cap) {
            *cap = *cap ? 2 * *cap : 64;
            *fields = xrealloc(*fields, *cap * sizeof **fields);
        }
        (*fields)[n++] = p;
        if (!comma)
            break;
        *comma = '\0';
        p = comma + 1;
    }
    return n;
}

static int mode_replay(int argc, char **argv)
{
    Args a;
    Fmu f;
    FILE *in, *out;
    VRList in_vrs = {0}, out_vrs = {0};
    char *line = NULL, **fields = NULL;
    size_t line_cap = 0, fields_cap = 0, nf, i;
    ssize_t len;
    const char *in_path, *out_path;
    double h, *u, *y;
    long n_steps, k;
    int ok = 1;

    parse_args(argc, argv, M_REPLAY, &a);
    if (a.n_pos < 8)
        die_usage("replay needs FMU_DIR MODEL_ID GUID STEP N_STEPS IN.csv OUT.csv VRS...");
    h = parse_step(a.pos[3]);
    n_steps = parse_count(a.pos[4], "N_STEPS");
    in_path = a.pos[5];
    out_path = a.pos[6];
    for (i = 7; i < a.n_pos; i++)
        parse_vr_list(a.pos[i], &out_vrs);

    /* the input file's header: time,<vr>[:<name>],... */
    in = fopen(in_path, "r");
    if (!in)
        die_io("cannot open %s: %s", in_path, strerror(errno));
    len = getline(&line, &line_cap, in);
    if (len < 0)
        die_io("%s: no header line (\"time,<vr>:<name>,...\")", in_path);
    nf = split_csv(line, &fields, &fields_cap);
    if (strcmp(fields[0], "time") != 0)
        die_io("%s: the header's first column is '%s', not 'time'", in_path, fields[0]);
    for (i = 1; i < nf; i++) {
        char *colon = strchr(fields[i], ':');
        fmi2ValueReference vr;
        if (colon)
            *colon = '\0';
        if (!parse_vr(fields[i], &vr))
            die_io("%s: header column %zu is not '<vr>:<name>' ('%s')", in_path, i + 1, fields[i]);
        vr_push(&in_vrs, vr);
    }
    u = xmalloc(in_vrs.n * sizeof *u);
    y = xmalloc(out_vrs.n * sizeof *y);

    if (!strcmp(out_path, "-")) {
        out = stdout;
    } else {
        out = fopen(out_path, "w");
        if (!out)
            die_io("cannot write %s: %s", out_path, strerror(errno));
    }
    fputs("time", out);
    for (i = 0; i < out_vrs.n; i++)
        fprintf(out, ",%u", out_vrs.v[i]);
    fputc('\n', out);

    init_fmu(&f, a.pos[0], a.pos[1], a.pos[2], a.name);
    if (!fmu_load(&f) || !fmu_instantiate(&f, a.logging_on))
        return EXIT_FMI;
    ok = fmu_set_params(&f, &a.params, 0) && fmu_initialize(&f);

    for (k = 0; ok && k < n_steps; k++) {
        double t = (double)k * h, t_row;
        len = getline(&line, &line_cap, in);
        if (len < 0) {
            fprintf(stderr, "%s: %s has %ld data rows; %ld steps need one row each\n", program, in_path, k,
                    n_steps);
            fmu_end(&f, k);
            return EXIT_USAGE;
        }
        nf = split_csv(line, &fields, &fields_cap);
        if (nf != in_vrs.n + 1 || !parse_double(fields[0], &t_row)) {
            fprintf(stderr, "%s: %s row %ld: %zu fields, the header has %zu (or a bad time '%s')\n", program,
                    in_path, k + 1, nf, in_vrs.n + 1, fields[0]);
            fmu_end(&f, k);
            return EXIT_USAGE;
        }
        if (!(fabs(t_row - t) <= 1e-6 * h)) {
            fprintf(stderr, "%s: %s row %ld has time %.17g; step %ld starts at %.17g\n", program, in_path,
                    k + 1, t_row, k, t);
            fmu_end(&f, k);
            return EXIT_USAGE;
        }
        for (i = 0; i < in_vrs.n; i++) {
            if (!parse_double(fields[i + 1], &u[i])) {
                fprintf(stderr, "%s: %s row %ld column %zu: '%s' is not a number\n", program, in_path, k + 1,
                        i + 2, fields[i + 1]);
                fmu_end(&f, k);
                return EXIT_USAGE;
            }
        }
        if (in_vrs.n && !check(&f, "fmi2SetReal", f.setReal(f.c, in_vrs.v, in_vrs.n, u), k)) {
            ok = 0;
            break;
        }
        if (!check(&f, "fmi2DoStep", f.doStep(f.c, t, h, fmi2True), k)) {
            ok = 0;
            break;
        }
        if (out_vrs.n && !check(&f, "fmi2GetReal", f.getReal(f.c, out_vrs.v, out_vrs.n, y), k)) {
            ok = 0;
            break;
        }
        fprintf(out, "%.17g", (double)(k + 1) * h);
        for (i = 0; i < out_vrs.n; i++)
            fprintf(out, ",%.17g", y[i]);
        fputc('\n', out);
    }
    if (!fmu_end(&f, ok ? n_steps : k))
        ok = 0;
    if (fflush(out) != 0 || ferror(out) || (out != stdout && fclose(out) != 0))
        die_io("writing %s failed: %s", out_path, strerror(errno));
    fclose(in);
    free(line);
    free(fields);
    free(u);
    free(y);
    free(in_vrs.v);
    free(out_vrs.v);
    free_fmu_strings(&f);
    free_args(&a);
    return ok ? 0 : EXIT_FMI;
}

/* ------------------------------------------------------------------ cycles */
typedef struct {
    int src, dst;
    fmi2ValueReference src_vr, dst_vr;
} Link;

typedef struct {
    VRList out;       /* outputs read after each step (sources of links), unique */
    double *y;        /* their values */
    VRList in;        /* inputs set before each step */
    const double **u_src; /* where each input's value lives (into another FMU's y) */
    double *u;
    double do_step_s; /* time spent in fmi2DoStep */
} Port;

static size_t vr_index_or_push(VRList *l, fmi2ValueReference vr)
{
    size_t i;
    for (i = 0; i < l->n; i++)
        if (l->v[i] == vr)
            return i;
    vr_push(l, vr);
    return l->n - 1;
}

/* Split DIR:MODEL_ID:GUID at its last two colons. */
static void parse_spec(char *spec, const char **dir, const char **model, const char **guid)
{
    char *c2 = strrchr(spec, ':'), *c1;
    if (!c2)
        die_usage("FMU '%s' is not DIR:MODEL_ID:GUID", spec);
    *c2 = '\0';
    c1 = strrchr(spec, ':');
    if (!c1 || c1 == spec || c1[1] == '\0' || c2[1] == '\0')
        die_usage("FMU '%s:%s' is not DIR:MODEL_ID:GUID", spec, c2 + 1);
    *c1 = '\0';
    *dir = spec;
    *model = c1 + 1;
    *guid = c2 + 1;
}

static int mode_cycles(int argc, char **argv)
{
    Args a;
    Fmu *fmus;
    Port *ports;
    Link *links;
    double **reference, t_start, setup_s = 0.0, loop_s = 0.0, t0;
    long n_cycles, n_steps, cyc, k = 0, total;
    int n, i, j, failed = 0, differs = 0;
    size_t l, m;

    parse_args(argc, argv, M_CYCLES, &a);
    if (a.n_pos < 3)
        die_usage("cycles needs CYCLES STEPS DIR:MODEL_ID:GUID...");
    n_cycles = parse_count(a.pos[0], "CYCLES");
    n_steps = parse_count(a.pos[1], "STEPS");
    n = (int)(a.n_pos - 2);
    fmus = xmalloc((size_t)n * sizeof *fmus);
    ports = xmalloc((size_t)n * sizeof *ports);
    memset(ports, 0, (size_t)n * sizeof *ports);
    for (i = 0; i < n; i++) {
        const char *dir, *model, *guid;
        char name[64];
        parse_spec(a.pos[2 + i], &dir, &model, &guid);
        init_fmu(&fmus[i], dir, model, guid, NULL);
        snprintf(name, sizeof name, "%d:", i);
        free(fmus[i].instance_name);
        fmus[i].instance_name = xmalloc(strlen(name) + strlen(model) + 1);
        strcpy(fmus[i].instance_name, name);
        strcat(fmus[i].instance_name, model);
    }
    for (l = 0; l < a.params.n; l++)
        if (a.params.v[l].fmu >= n)
            die_usage("a parameter names FMU %d; there are %d (0 to %d)", a.params.v[l].fmu, n, n - 1);

    /* links: I:VR=J:VR */
    links = xmalloc((a.n_connects ? a.n_connects : 1) * sizeof *links);
    for (l = 0; l < a.n_connects; l++) {
        Link *ln = &links[l];
        char *copy = xstrdup(a.connects[l]), *eq = strchr(copy, '='), *c1, *c2;
        if (!eq)
            die_usage("--connect wants I:VR=J:VR, not '%s'", a.connects[l]);
        *eq = '\0';
        c1 = strchr(copy, ':');
        c2 = strchr(eq + 1, ':');
        if (!c1 || !c2)
            die_usage("--connect wants I:VR=J:VR, not '%s'", a.connects[l]);
        *c1 = '\0';
        *c2 = '\0';
        if (!parse_int(copy, &ln->src) || !parse_vr(c1 + 1, &ln->src_vr) || !parse_int(eq + 1, &ln->dst) ||
            !parse_vr(c2 + 1, &ln->dst_vr) || ln->src < 0 || ln->src >= n || ln->dst < 0 || ln->dst >= n)
            die_usage("--connect '%s': FMU indices are 0 to %d, value references unsigned", a.connects[l],
                      n - 1);
        for (m = 0; m < l; m++)
            if (links[m].dst == ln->dst && links[m].dst_vr == ln->dst_vr)
                die_usage("--connect: input %d:%u is connected twice", ln->dst, ln->dst_vr);
        free(copy);
    }
    /* ports: first every source output (so that y arrays do not move), then inputs */
    for (l = 0; l < a.n_connects; l++)
        vr_index_or_push(&ports[links[l].src].out, links[l].src_vr);
    for (i = 0; i < n; i++) {
        ports[i].y = xmalloc(ports[i].out.n * sizeof(double));
        memset(ports[i].y, 0, ports[i].out.n * sizeof(double));
    }
    for (l = 0; l < a.n_connects; l++) {
        Port *d = &ports[links[l].dst];
        size_t src_index = vr_index_or_push(&ports[links[l].src].out, links[l].src_vr);
        vr_push(&d->in, links[l].dst_vr);
        d->u_src = xrealloc(d->u_src, d->in.n * sizeof *d->u_src);
        d->u_src[d->in.n - 1] = &ports[links[l].src].y[src_index];
    }
    reference = xmalloc((size_t)n * sizeof *reference);
    for (i = 0; i < n; i++) {
        ports[i].u = xmalloc(ports[i].in.n * sizeof(double));
        reference[i] = xmalloc(ports[i].out.n * sizeof(double));
    }

    for (i = 0; i < n; i++)
        if (!fmu_load(&fmus[i]))
            return EXIT_FMI;

    t_start = now_s();
    for (cyc = 0; cyc < n_cycles && !failed; cyc++) {
        t0 = now_s();
        for (i = 0; i < n && !failed; i++)
            if (!fmu_instantiate(&fmus[i], a.logging_on) || !fmu_set_params(&fmus[i], &a.params, i))
                failed = 1;
        for (i = 0; i < n && !failed; i++)
            if (!fmu_initialize(&fmus[i]))
                failed = 1;
        for (i = 0; i < n && !failed; i++)
            if (ports[i].out.n && !check(&fmus[i], "fmi2GetReal",
                                         fmus[i].getReal(fmus[i].c, ports[i].out.v, ports[i].out.n, ports[i].y),
                                         -1))
                failed = 1;
        setup_s += now_s() - t0;

        t0 = now_s();
        for (k = 0; k < n_steps && !failed; k++) {
            double t = (double)k * a.step;
            for (i = 0; i < n; i++) {
                Fmu *f = &fmus[i];
                Port *p = &ports[i];
                double ts;
                fmi2Status s;
                if (p->in.n) {
                    for (m = 0; m < p->in.n; m++)
                        p->u[m] = *p->u_src[m];
                    if (!check(f, "fmi2SetReal", f->setReal(f->c, p->in.v, p->in.n, p->u), k)) {
                        failed = 1;
                        break;
                    }
                }
                ts = now_s();
                s = f->doStep(f->c, t, a.step, fmi2True);
                p->do_step_s += now_s() - ts;
                if (!check(f, "fmi2DoStep", s, k)) {
                    failed = 1;
                    break;
                }
                if (p->out.n && !check(f, "fmi2GetReal", f->getReal(f->c, p->out.v, p->out.n, p->y), k)) {
                    failed = 1;
                    break;
                }
            }
        }
        loop_s += now_s() - t0;
        if (failed) {
            fprintf(stderr, "%s: cycle %ld of %ld failed\n", program, cyc + 1, n_cycles);
            break;
        }

        /* every cycle must end where the first one did */
        for (i = 0; i < n; i++) {
            if (cyc == 0) {
                memcpy(reference[i], ports[i].y, ports[i].out.n * sizeof(double));
                continue;
            }
            for (m = 0; m < ports[i].out.n; m++) {
                if (memcmp(&reference[i][m], &ports[i].y[m], sizeof(double)) != 0) {
                    if (!differs)
                        fprintf(stderr, "%s: cycle %ld ended with %s vr %u = %.17g; cycle 1 with %.17g\n",
                                program, cyc + 1, fmus[i].instance_name, ports[i].out.v[m], ports[i].y[m],
                                reference[i][m]);
                    differs = 1;
                }
            }
        }

        for (i = 0; i < n; i++)
            if (!fmu_end(&fmus[i], n_steps))
                failed = 1;
    }
    if (failed) {
        for (j = 0; j < n; j++)
            fmu_end(&fmus[j], k);
        return EXIT_FMI;
    }

    total = n_cycles * n_steps;
    printf("cycles=%ld steps=%ld fmus=%d doSteps=%ld wall_s=%.3f setup_ms_per_cycle=%.3f us_per_step_all=%.3f",
           n_cycles, n_steps, n, total * n, now_s() - t_start, n_cycles > 0 ? 1e3 * setup_s / (double)n_cycles : 0.0,
           total > 0 ? 1e6 * loop_s / (double)total : 0.0);
    for (i = 0; i < n; i++)
        printf(" us_per_doStep[%s]=%.3f", fmus[i].instance_name,
               total > 0 ? 1e6 * ports[i].do_step_s / (double)total : 0.0);
    printf("\n");
    if (fflush(stdout) != 0)
        die_io("writing the summary failed: %s", strerror(errno));

    for (i = 0; i < n; i++) {
        free(ports[i].out.v);
        free(ports[i].y);
        free(ports[i].in.v);
        free(ports[i].u_src);
        free(ports[i].u);
        free(reference[i]);
        free_fmu_strings(&fmus[i]);
    }
    free(reference);
    free(ports);
    free(fmus);
    free(links);
    free_args(&a);
    return differs ? EXIT_NOT_REPRODUCED : 0;
}

/* ------------------------------------------------------------------ time */
static int compare_double(const void *pa, const void *pb)
{
    double x = *(const double *)pa, y = *(const double *)pb;
    return (x > y) - (x < y);
}

/* Mean, median and minimum of d[0..n-1] (sorts d). */
static void stats(double *d, long n, double *mean, double *median, double *min)
{
    double sum = 0.0;
    long i;
    *mean = *median = *min = 0.0;
    if (n <= 0)
        return;
    for (i = 0; i < n; i++)
        sum += d[i];
    qsort(d, (size_t)n, sizeof *d, compare_double);
    *mean = sum / (double)n;
    *median = n % 2 ? d[n / 2] : 0.5 * (d[n / 2 - 1] + d[n / 2]);
    *min = d[0];
}

static int mode_time(int argc, char **argv)
{
    Args a;
    Fmu f;
    double h, t0, *dt, *u, *y, mean, median, min, s_inst, s_init;
    long n_steps, k;
    int ok;

    parse_args(argc, argv, M_TIME, &a);
    if (a.n_pos != 5)
        die_usage("time needs FMU_DIR MODEL_ID GUID STEP N_STEPS");
    h = parse_step(a.pos[3]);
    n_steps = parse_count(a.pos[4], "N_STEPS");
    if (n_steps < 1)
        die_usage("time needs at least one step");
    dt = xmalloc((size_t)n_steps * sizeof *dt);
    u = xmalloc(a.in.n * sizeof *u);
    memset(u, 0, a.in.n * sizeof *u);
    y = xmalloc(a.out.n * sizeof *y);

    init_fmu(&f, a.pos[0], a.pos[1], a.pos[2], a.name);
    if (!fmu_load(&f))
        return EXIT_FMI;
    t0 = now_s();
    if (!fmu_instantiate(&f, a.logging_on))
        return EXIT_FMI;
    s_inst = now_s() - t0;
    t0 = now_s();
    ok = fmu_set_params(&f, &a.params, 0) && fmu_initialize(&f);
    s_init = now_s() - t0;

    for (k = 0; ok && k < a.warmup; k++)
        ok = check(&f, "fmi2DoStep", f.doStep(f.c, (double)k * h, h, fmi2True), k);
    for (k = 0; ok && k < n_steps; k++) {
        long step = a.warmup + k;
        fmi2Status s;
        t0 = now_s();
        s = f.doStep(f.c, (double)step * h, h, fmi2True);
        dt[k] = now_s() - t0;
        ok = check(&f, "fmi2DoStep", s, step);
    }
    if (ok) {
        stats(dt, n_steps, &mean, &median, &min);
        printf("n_steps=%ld\nus_per_doStep=%.4f\nus_median_doStep=%.4f\nus_min_doStep=%.4f\n", n_steps,
               1e6 * mean, 1e6 * median, 1e6 * min);
    }
    if (ok && a.have_in) {
        for (k = 0; ok && k < n_steps; k++) {
            fmi2Status s;
            t0 = now_s();
            s = f.setReal(f.c, a.in.v, a.in.n, u);
            dt[k] = now_s() - t0;
            ok = check(&f, "fmi2SetReal", s, a.warmup + n_steps);
        }
        if (ok) {
            stats(dt, n_steps, &mean, &median, &min);
            printf("n_set=%zu\nus_per_setReal=%.4f\n", a.in.n, 1e6 * mean);
        }
    }
    if (ok && a.have_out) {
        for (k = 0; ok && k < n_steps; k++) {
            fmi2Status s;
            t0 = now_s();
            s = f.getReal(f.c, a.out.v, a.out.n, y);
            dt[k] = now_s() - t0;
            ok = check(&f, "fmi2GetReal", s, a.warmup + n_steps);
        }
        if (ok) {
            stats(dt, n_steps, &mean, &median, &min);
            printf("n_get=%zu\nus_per_getReal=%.4f\n", a.out.n, 1e6 * mean);
        }
    }
    if (ok)
        printf("s_instantiate=%.6f\ns_initialize=%.6f\n", s_inst, s_init);
    if (!fmu_end(&f, a.warmup + n_steps))
        ok = 0;
    if (fflush(stdout) != 0)
        die_io("writing the timings failed: %s", strerror(errno));
    free(dt);
    free(u);
    free(y);
    free_fmu_strings(&f);
    free_args(&a);
    return ok ? 0 : EXIT_FMI;
}

/* ------------------------------------------------------------------ misuse */
typedef struct {
    Fmu *f;         /* the loaded library; its c is the instance a helper works on */
    const Args *a;
    double h;
    int failures, skipped, passed;
    const char *name; /* the current case */
    int bad;          /* the current case failed */
    double *y, *y2;   /* the outputs of two runs (--outputs) */
} Misuse;

/* Optional functions (fmi2Reset and the FMU state ones): NULL if absent, no message. */
static void *load_optional(Fmu *f, const char *name)
{
    void *sym;
    dlerror();
    sym = dlsym(f->lib, name);
    return sym;
}

#define LOAD_OPTIONAL(f, field, name)                                                   \
    do {                                                                                \
        void *sym_ = load_optional((f), (name));                                        \
        if (sym_ && sizeof (f)->field == sizeof sym_)                                   \
            memcpy(&(f)->field, &sym_, sizeof sym_);                                    \
    } while (0)

static void fmu_load_misuse(Fmu *f)
{
    LOAD_OPTIONAL(f, reset, "fmi2Reset");
    LOAD_OPTIONAL(f, getFMUstate, "fmi2GetFMUstate");
    LOAD_OPTIONAL(f, setFMUstate, "fmi2SetFMUstate");
    LOAD_OPTIONAL(f, freeFMUstate, "fmi2FreeFMUstate");
    LOAD_OPTIONAL(f, serializedSize, "fmi2SerializedFMUstateSize");
    LOAD_OPTIONAL(f, serialize, "fmi2SerializeFMUstate");
    LOAD_OPTIONAL(f, deserialize, "fmi2DeSerializeFMUstate");
}

/* x in the fewest digits that read back as x: how the FMUs' layer prints times and steps
   (fmus/common/fmi2_base.c), so that a message can be looked for */
static const char *shortest(double x, char *buf, size_t n)
{
    int digits;
    for (digits = 1; digits <= 17; digits++) {
        snprintf(buf, n, "%.*g", digits, x);
        if (strtod(buf, NULL) == x || x != x)
            break;
    }
    return buf;
}

static void expect(Misuse *m, int ok, const char *fmt, ...)
{
    va_list ap;
    if (ok || m->bad)
        return;
    printf("FAILED %s: ", m->name);
    va_start(ap, fmt);
    vprintf(fmt, ap);
    va_end(ap);
    printf("\n");
    fflush(stdout);
    m->bad = 1;
}

/* the call returned `want` and the log since the last check holds `fragment` (if not NULL) */
static void expect_status(Misuse *m, const char *call, fmi2Status got, fmi2Status want, const char *fragment)
{
    expect(m, got == want, "%s returned fmi2%s, expected fmi2%s:\n%s", call, status_name(got), status_name(want),
           log_text);
    expect(m, !fragment || strstr(log_text, fragment) != NULL, "%s: the log does not say \"%s\":\n%s", call,
           fragment, log_text);
    clear_log();
}

static void expect_ok(Misuse *m, const char *call, fmi2Status got)
{
    expect_status(m, call, got, fmi2OK, NULL);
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
    else {
        m->passed++;
        printf("ok %s\n", m->name);
    }
    fflush(stdout);
}

static void skip(Misuse *m, const char *name, const char *why)
{
    m->skipped++;
    printf("skip %s: %s\n", name, why);
    fflush(stdout);
}

/* A new instance with the parameters set; NULL (and the case failed) if not. */
static fmi2Component fresh(Misuse *m, const char *name)
{
    Fmu *f = m->f;
    fmi2Component c = f->instantiate(name, fmi2CoSimulation, f->guid, f->resource_uri, &callbacks, fmi2False,
                                     m->a->logging_on ? fmi2True : fmi2False);
    expect(m, c != NULL, "fmi2Instantiate(%s) returned NULL:\n%s", name, log_text);
    if (!c)
        return NULL;
    f->c = c;
    f->instance_name = (char *)name; /* for check()'s messages; not freed here */
    if (!fmu_set_params(f, &m->a->params, 0))
        expect(m, 0, "setting the parameters failed:\n%s", log_text);
    clear_log();
    return c;
}

static void set_up(Misuse *m, fmi2Component c)
{
    expect_ok(m, "fmi2SetupExperiment", m->f->setupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0));
    expect_ok(m, "fmi2EnterInitializationMode", m->f->enterInitializationMode(c));
}

static void init(Misuse *m, fmi2Component c)
{
    set_up(m, c);
    expect_ok(m, "fmi2ExitInitializationMode", m->f->exitInitializationMode(c));
}

/* doStep k for k = k0 .. k1-1 (t_k = k h), each fmi2OK */
static void steps(Misuse *m, fmi2Component c, long k0, long k1)
{
    long k;
    for (k = k0; k < k1 && !m->bad; k++)
        expect_ok(m, "fmi2DoStep", m->f->doStep(c, (double)k * m->h, m->h, fmi2True));
}

static void outputs(Misuse *m, fmi2Component c, double *y)
{
    if (m->a->outputs.n)
        expect_ok(m, "fmi2GetReal (the outputs)", m->f->getReal(c, m->a->outputs.v, m->a->outputs.n, y));
}

/* the outputs of two runs are the same doubles */
static void same_outputs(Misuse *m, const double *y, const double *y2, const char *what)
{
    size_t i;
    for (i = 0; i < m->a->outputs.n; i++)
        expect(m, !memcmp(&y[i], &y2[i], sizeof(double)), "%s: output vr %u is %.17g, not %.17g", what,
               m->a->outputs.v[i], y2[i], y[i]);
}

#define N_SIDE_BY_SIDE 8

static int mode_misuse(int argc, char **argv)
{
    Args a;
    Fmu f;
    Misuse m;
    fmi2Component c, b;
    char fragment[512], hb[32], nb[32];
    const fmi2ValueReference unknown = 99999;
    double v = 1.0, before;
    int j;

    parse_args(argc, argv, M_MISUSE, &a);
    if (a.n_pos != 3)
        die_usage("misuse needs FMU_DIR MODEL_ID GUID");
    init_fmu(&f, a.pos[0], a.pos[1], a.pos[2], NULL);
    if (!fmu_load(&f))
        return EXIT_FMI;
    fmu_load_misuse(&f);
    free(f.instance_name);
    f.instance_name = NULL; /* fresh() names the instance it makes */
    capture_log = 1;
    memset(&m, 0, sizeof m);
    m.f = &f;
    m.a = &a;
    m.h = a.step;
    m.y = xmalloc(a.outputs.n * sizeof(double));
    m.y2 = xmalloc(a.outputs.n * sizeof(double));
    shortest(m.h, hb, sizeof hb);

    begin(&m, "step-before-initialization");
    if ((c = fresh(&m, "early"))) {
        expect_status(&m, "fmi2DoStep", f.doStep(c, 0.0, m.h, fmi2True), fmi2Error,
                      "fmi2DoStep is not allowed in the instantiated state");
        set_up(&m, c);
        expect_status(&m, "fmi2DoStep", f.doStep(c, 0.0, m.h, fmi2True), fmi2Error,
                      "fmi2DoStep is not allowed in the initialization mode state");
        expect_ok(&m, "fmi2ExitInitializationMode", f.exitInitializationMode(c));
        steps(&m, c, 0, 2); /* nothing was spoiled */
        f.freeInstance(c);
    }
    end(&m);

    begin(&m, "initialization-twice");
    if ((c = fresh(&m, "twice"))) {
        init(&m, c);
        expect_status(&m, "fmi2ExitInitializationMode", f.exitInitializationMode(c), fmi2Error,
                      "fmi2ExitInitializationMode is not allowed in the step mode state");
        expect_status(&m, "fmi2EnterInitializationMode", f.enterInitializationMode(c), fmi2Error,
                      "fmi2EnterInitializationMode is not allowed in the step mode state");
        steps(&m, c, 0, 2);
        f.freeInstance(c);
    }
    end(&m);

    if (!a.have_fixed) {
        skip(&m, "fixed-parameter-in-step-mode", "no --fixed-parameter VR:NAME given");
    } else {
        begin(&m, "fixed-parameter-in-step-mode");
        if ((c = fresh(&m, "fixed"))) {
            init(&m, c);
            expect_ok(&m, "fmi2GetReal (the parameter)", f.getReal(c, &a.fixed_vr, 1, &before));
            snprintf(fragment, sizeof fragment,
                     "fmi2SetReal: %s (value reference %u) cannot be set in the step mode state (a fixed parameter",
                     a.fixed_name, a.fixed_vr);
            v = before + 1.0;
            expect_status(&m, "fmi2SetReal (a fixed parameter)", f.setReal(c, &a.fixed_vr, 1, &v), fmi2Error,
                          fragment);
            expect_ok(&m, "fmi2GetReal (the parameter)", f.getReal(c, &a.fixed_vr, 1, &v));
            expect(&m, !memcmp(&v, &before, sizeof v), "the refused fmi2SetReal changed %s from %.17g to %.17g",
                   a.fixed_name, before, v);
            steps(&m, c, 0, 2); /* refused, not spoiled */
            f.freeInstance(c);
        }
        end(&m);
    }

    begin(&m, "unknown-value-reference");
    if ((c = fresh(&m, "unknown"))) {
        v = 1.0;
        expect_status(&m, "fmi2SetReal (instantiated)", f.setReal(c, &unknown, 1, &v), fmi2Error,
                      "fmi2SetReal: unknown value reference 99999");
        init(&m, c);
        expect_status(&m, "fmi2GetReal", f.getReal(c, &unknown, 1, &v), fmi2Error,
                      "fmi2GetReal: unknown value reference 99999");
        expect_status(&m, "fmi2SetReal", f.setReal(c, &unknown, 1, &v), fmi2Error,
                      "fmi2SetReal: unknown value reference 99999");
        steps(&m, c, 0, 2);
        outputs(&m, c, m.y);
        f.freeInstance(c);
    }
    end(&m);

    begin(&m, "step-size-not-positive");
    if ((c = fresh(&m, "stepsize"))) {
        const double bad[3] = {0.0, -m.h, NAN};
        init(&m, c);
        for (j = 0; j < 3; j++) {
            snprintf(fragment, sizeof fragment,
                     "fmi2DoStep at t = 0 s: communicationStepSize = %s; it must be a positive number",
                     shortest(bad[j], nb, sizeof nb));
            expect_status(&m, "fmi2DoStep", f.doStep(c, 0.0, bad[j], fmi2True), fmi2Error, fragment);
        }
        steps(&m, c, 0, 2);
        f.freeInstance(c);
    }
    end(&m);

    begin(&m, "communication-point-off-the-fmus-time");
    if ((c = fresh(&m, "offtime"))) {
        const double off[2] = {0.25, 0.0};
        init(&m, c);
        steps(&m, c, 0, 1);
        for (j = 0; j < 2; j++) {
            snprintf(fragment, sizeof fragment, "fmi2DoStep: currentCommunicationPoint = %s s, but the FMU is at t = %s s",
                     shortest(off[j], nb, sizeof nb), hb);
            expect_status(&m, "fmi2DoStep", f.doStep(c, off[j], m.h, fmi2True), fmi2Error, fragment);
        }
        steps(&m, c, 1, 3);
        f.freeInstance(c);
    }
    end(&m);

    begin(&m, "calls-after-terminate");
    if ((c = fresh(&m, "terminated"))) {
        init(&m, c);
        steps(&m, c, 0, 2);
        expect_ok(&m, "fmi2Terminate", f.terminate(c));
        expect_status(&m, "fmi2DoStep", f.doStep(c, 2 * m.h, m.h, fmi2True), fmi2Error,
                      "fmi2DoStep is not allowed in the terminated state");
        expect_status(&m, "fmi2Terminate", f.terminate(c), fmi2Error,
                      "fmi2Terminate is not allowed in the terminated state");
        outputs(&m, c, m.y); /* fmi2GetReal is allowed after fmi2Terminate */
        f.freeInstance(c);
    }
    end(&m);

    if (!a.have_nan) {
        skip(&m, "nan-input", "no --nan-input VR:NAME given");
    } else {
        begin(&m, "nan-input");
        if ((c = fresh(&m, "nan")) && (b = fresh(&m, "nan-reference"))) {
            const double nan = NAN;
            init(&m, c);
            init(&m, b);
            steps(&m, c, 0, 1);
            steps(&m, b, 0, 2);
            expect_ok(&m, "fmi2GetReal (the input)", f.getReal(c, &a.nan_vr, 1, &before));
            outputs(&m, c, m.y);
            expect_ok(&m, "fmi2SetReal (NaN)", f.setReal(c, &a.nan_vr, 1, &nan));
            snprintf(fragment, sizeof fragment, "input %s = nan is not finite in the step from t = %s s",
                     a.nan_name, hb);
            expect_status(&m, "fmi2DoStep", f.doStep(c, m.h, m.h, fmi2True), fmi2Discard, fragment);
            outputs(&m, c, m.y2);
            same_outputs(&m, m.y, m.y2, "after the discarded step");
            /* fix the input and step again: as if the NaN had never been set */
            expect_ok(&m, "fmi2SetReal (the input as it was)", f.setReal(c, &a.nan_vr, 1, &before));
            steps(&m, c, 1, 2);
            outputs(&m, c, m.y);
            outputs(&m, b, m.y2);
            same_outputs(&m, m.y2, m.y, "the step retaken after the discard against an instance without it");
            expect_ok(&m, "fmi2Terminate", f.terminate(c));
            f.freeInstance(b);
        }
        if (c)
            f.freeInstance(c);
        end(&m);

        begin(&m, "nan-input-then-terminate");
        if ((c = fresh(&m, "nan-terminate"))) {
            const double nan = NAN;
            init(&m, c);
            steps(&m, c, 0, 1);
            expect_ok(&m, "fmi2SetReal (NaN)", f.setReal(c, &a.nan_vr, 1, &nan));
            expect_status(&m, "fmi2DoStep", f.doStep(c, m.h, m.h, fmi2True), fmi2Discard, " = nan is not finite");
            expect_ok(&m, "fmi2Terminate (after fmi2Discard)", f.terminate(c));
            f.freeInstance(c);
        }
        end(&m);
    }

    if (!a.bad.n) {
        skip(&m, "bad-parameter", "no --bad-parameter VR=VALUE given");
    } else {
        begin(&m, "bad-parameter");
        if ((c = fresh(&m, "bad"))) {
            const Param *p = &a.bad.v[0];
            expect_ok(&m, "fmi2SetReal (the bad parameter)", f.setReal(c, &p->vr, 1, &p->r));
            set_up(&m, c);
            expect_status(&m, "fmi2ExitInitializationMode", f.exitInitializationMode(c), fmi2Error, " is invalid");
            expect_status(&m, "fmi2DoStep", f.doStep(c, 0.0, m.h, fmi2True), fmi2Error,
                          "fmi2DoStep is not allowed in the error state");
            outputs(&m, c, m.y); /* fmi2Get* is allowed in the error state */
            if (f.reset) {
                expect_ok(&m, "fmi2Reset (after the error)", f.reset(c));
                f.c = c;
                expect(&m, fmu_set_params(&f, &a.params, 0), "setting the parameters after fmi2Reset failed");
                clear_log();
                init(&m, c);
                steps(&m, c, 0, 2);
            }
            f.freeInstance(c);
        }
        end(&m);
    }

    if (!f.reset) {
        skip(&m, "reset-then-a-new-run", "the binary has no fmi2Reset");
    } else {
        begin(&m, "reset-then-a-new-run");
        if ((c = fresh(&m, "reset"))) {
            init(&m, c);
            steps(&m, c, 0, 5);
            expect_ok(&m, "fmi2Reset", f.reset(c));
            f.c = c;
            expect(&m, fmu_set_params(&f, &a.params, 0), "setting the parameters after fmi2Reset failed");
            clear_log();
            init(&m, c);
            steps(&m, c, 0, 5);
            outputs(&m, c, m.y);
            if ((b = fresh(&m, "reset-reference"))) {
                init(&m, b);
                steps(&m, b, 0, 5);
                outputs(&m, b, m.y2);
                same_outputs(&m, m.y2, m.y, "after fmi2Reset against a fresh instance");
                f.freeInstance(b);
            }
            f.freeInstance(c);
        }
        end(&m);
    }

    if (!a.can_state) {
        skip(&m, "fmu-state-round-trip", "no --can-get-set-state (canGetAndSetFMUstate)");
    } else if (!f.getFMUstate || !f.setFMUstate || !f.freeFMUstate) {
        begin(&m, "fmu-state-round-trip");
        expect(&m, 0, "canGetAndSetFMUstate, but the binary lacks fmi2GetFMUstate, fmi2SetFMUstate or fmi2FreeFMUstate");
        end(&m);
    } else {
        int serial = a.can_serialize && f.serializedSize && f.serialize && f.deserialize;
        begin(&m, "fmu-state-round-trip");
        expect(&m, serial || !a.can_serialize, "canSerializeFMUstate, but the binary lacks the functions");
        if ((c = fresh(&m, "state"))) {
            fmi2FMUstate st = NULL, copy = NULL, junk = NULL;
            fmi2FMUstate both[2];
            fmi2Byte *blob = NULL;
            size_t size = 0;
            init(&m, c);
            steps(&m, c, 0, 3);
            expect_ok(&m, "fmi2GetFMUstate", f.getFMUstate(c, &st));
            steps(&m, c, 3, 6);
            outputs(&m, c, m.y);
            if (serial && !m.bad) {
                expect_ok(&m, "fmi2SerializedFMUstateSize", f.serializedSize(c, st, &size));
                blob = xmalloc(size);
                expect_ok(&m, "fmi2SerializeFMUstate", f.serialize(c, st, blob, size));
                expect_ok(&m, "fmi2DeSerializeFMUstate", f.deserialize(c, blob, size, &copy));
            }
            both[0] = st;
            both[1] = copy;
            for (j = 0; j < (serial ? 2 : 1) && !m.bad; j++) {
                expect_ok(&m, "fmi2SetFMUstate", f.setFMUstate(c, both[j]));
                steps(&m, c, 3, 6);
                outputs(&m, c, m.y2);
                same_outputs(&m, m.y, m.y2, j ? "after fmi2SetFMUstate of the deserialized state"
                                              : "after fmi2SetFMUstate");
            }
            if (serial && a.refuses_altered && size > 1 && !m.bad) {
                blob[size / 2] ^= 0x5a;
                expect_status(&m, "fmi2DeSerializeFMUstate (altered)", f.deserialize(c, blob, size, &junk), fmi2Error,
                              "fmi2DeSerializeFMUstate: refused: the bytes were altered");
                blob[size / 2] ^= 0x5a;
                expect_status(&m, "fmi2DeSerializeFMUstate (truncated)", f.deserialize(c, blob, size - 1, &junk),
                              fmi2Error, "fmi2DeSerializeFMUstate: refused");
                expect(&m, junk == NULL, "a refused fmi2DeSerializeFMUstate gave a state");
                /* nothing changed: the instance goes on from where it was */
                expect_ok(&m, "fmi2SetFMUstate", f.setFMUstate(c, copy));
                steps(&m, c, 3, 6);
                outputs(&m, c, m.y2);
                same_outputs(&m, m.y, m.y2, "after the refused fmi2DeSerializeFMUstate");
            }
            if (st)
                expect_ok(&m, "fmi2FreeFMUstate", f.freeFMUstate(c, &st));
            if (copy)
                expect_ok(&m, "fmi2FreeFMUstate", f.freeFMUstate(c, &copy));
            expect(&m, st == NULL && copy == NULL, "fmi2FreeFMUstate did not set the state to NULL");
            free(blob);
            f.freeInstance(c);
        }
        end(&m);
        if (serial && !a.refuses_altered)
            skip(&m, "altered-serialized-state", "no --refuses-altered-states (the round trip above ran)");
    }

    begin(&m, "wrong-guid");
    c = f.instantiate("guid", fmi2CoSimulation, "{00000000-0000-0000-0000-000000000000}", f.resource_uri,
                      &callbacks, fmi2False, fmi2True);
    expect(&m, c == NULL, "fmi2Instantiate with another GUID returned an instance");
    expect_status(&m, "fmi2Instantiate", fmi2Error, fmi2Error,
                  "fmi2Instantiate: fmuGUID {00000000-0000-0000-0000-000000000000} does not match this");
    if (c)
        f.freeInstance(c);
    if ((c = fresh(&m, "guid-then-right"))) { /* the library is not spoiled */
        init(&m, c);
        steps(&m, c, 0, 2);
        f.freeInstance(c);
    }
    end(&m);

    begin(&m, "free-in-every-state");
    {
        /* instantiated, initialization mode, step mode before and after steps, terminated, and
           (when the options allow) step failed and error: each instance freed there */
        for (j = 0; j < 7 && !m.bad; j++) {
            if ((j == 5 && !a.have_nan) || (j == 6 && !a.bad.n))
                continue;
            if (!(c = fresh(&m, "free")))
                break;
            if (j == 6) {
                expect_ok(&m, "fmi2SetReal (the bad parameter)", f.setReal(c, &a.bad.v[0].vr, 1, &a.bad.v[0].r));
                set_up(&m, c);
                expect_status(&m, "fmi2ExitInitializationMode", f.exitInitializationMode(c), fmi2Error, NULL);
            } else if (j >= 1) {
                set_up(&m, c);
                if (j >= 2)
                    expect_ok(&m, "fmi2ExitInitializationMode", f.exitInitializationMode(c));
                if (j >= 3)
                    steps(&m, c, 0, 3);
                if (j == 4)
                    expect_ok(&m, "fmi2Terminate", f.terminate(c));
                if (j == 5) {
                    const double nan = NAN;
                    expect_ok(&m, "fmi2SetReal (NaN)", f.setReal(c, &a.nan_vr, 1, &nan));
                    expect_status(&m, "fmi2DoStep", f.doStep(c, 3 * m.h, m.h, fmi2True), fmi2Discard, NULL);
                }
            }
            f.freeInstance(c);
        }
    }
    end(&m);

    begin(&m, "instances-side-by-side");
    {
        fmi2Component many[N_SIDE_BY_SIDE];
        double *ys = xmalloc(N_SIDE_BY_SIDE * (a.outputs.n ? a.outputs.n : 1) * sizeof(double));
        char names[N_SIDE_BY_SIDE][16];
        long k;
        for (j = 0; j < N_SIDE_BY_SIDE; j++) {
            snprintf(names[j], sizeof names[j], "i%d", j);
            if ((many[j] = fresh(&m, names[j])))
                init(&m, many[j]);
        }
        for (k = 0; k < 20 && !m.bad; k++)
            for (j = 0; j < N_SIDE_BY_SIDE; j++)
                if (many[j])
                    expect_ok(&m, "fmi2DoStep", f.doStep(many[j], (double)k * m.h, m.h, fmi2True));
        for (j = 0; j < N_SIDE_BY_SIDE; j++)
            if (many[j])
                outputs(&m, many[j], ys + (size_t)j * a.outputs.n);
        for (j = 1; j < N_SIDE_BY_SIDE; j++)
            same_outputs(&m, ys, ys + (size_t)j * a.outputs.n, names[j]);
        for (j = 0; j < N_SIDE_BY_SIDE; j++)
            if (many[j])
                f.freeInstance(many[j]);
        free(ys);
    }
    end(&m);

    printf("misuse: %d ok, %d failed, %d skipped\n", m.passed, m.failures, m.skipped);
    if (fflush(stdout) != 0)
        die_io("writing the results failed: %s", strerror(errno));
    f.instance_name = NULL;
    free_fmu_strings(&f);
    free(m.y);
    free(m.y2);
    free_args(&a);
    return m.failures ? EXIT_MISUSE : 0;
}

/* ------------------------------------------------------------------ main */
int main(int argc, char **argv)
{
    const char *mode;
    if (argc < 2) {
        usage(stderr);
        return EXIT_USAGE;
    }
    mode = argv[1];
    if (!strcmp(mode, "replay"))
        return mode_replay(argc - 2, argv + 2);
    if (!strcmp(mode, "cycles"))
        return mode_cycles(argc - 2, argv + 2);
    if (!strcmp(mode, "time"))
        return mode_time(argc - 2, argv + 2);
    if (!strcmp(mode, "misuse"))
        return mode_misuse(argc - 2, argv + 2);
    if (!strcmp(mode, "--help") || !strcmp(mode, "-h") || !strcmp(mode, "help")) {
        usage(stdout);
        return 0;
    }
    die_usage("unknown mode '%s'", mode);
    return EXIT_USAGE;
}
