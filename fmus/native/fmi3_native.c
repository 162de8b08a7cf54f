/*
 * fmi3_native.c - the FMI 3.0 co-simulation layer of stewart-cosim's native FMUs.
 *
 * The same models as the FMI 2.0 layer (fmi2_native.c: <model>_model.c behind
 * native_model.h, every value in the instance's Values indexed by the FMI 2.0 twin's
 * value references, native_vars.h), presented as FMI 3.0 co-simulation:
 *
 * - the variables are the FMI 2.0 table grouped into FMI 3.0 variables:
 *   native_vars3.h (written by `stewart-cosim build`, cosim/native_fmus.py) gives, for
 *   every FMI 3.0 value reference, the first element in Values and the number of
 *   elements (an array `leg.force` of dimension 6 is the six values of `leg.force[1]`
 *   .. `leg.force[6]`, a 6 x 6 `B` the 36 of `B[1,1]` .. `B[6,6]`, row-major); an FMI
 *   3.0 value reference is the FMI 2.0 one of its first element; `time` is N_VARS;
 * - Float64, Int32, Boolean and String access with FMI 3.0's nValues check, and the
 *   causality/variability rules of the FMI 2.0 layer (fixed parameters before
 *   fmi3ExitInitializationMode only, tunable ones and inputs also in step mode);
 * - the FMI 3.0 co-simulation state machine without event mode (instantiated,
 *   initialization mode, step mode, terminated, error): calls out of order are
 *   fmi3Error with a message naming the call; a refused step (MODEL_DISCARD) leaves
 *   values and state as before the call, returns fmi3Discard with
 *   lastSuccessfulTime at the step's start and stays in step mode;
 * - FMU state get/set/free/serialize as copies of the plain-data values and model;
 * - every other FMI 3.0 function (model exchange, scheduled execution, event mode,
 *   clocks, configuration mode, derivatives) is exported, as FMI 3.0 requires, and
 *   returns fmi3Error with a message saying it is not supported.
 *
 * C99, libc only; no dynamic memory after fmi3InstantiateCoSimulation except for FMU states.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "native_model.h"
#include "native_vars.h"
#include "native_vars3.h"

/* the model (native_model.h); Values is defined by native_vars.h */
size_t model_size(void);
ModelStatus model_initial_outputs(Values *v, void *model, char *msg, size_t n);
ModelStatus model_initialize(Values *v, void *model, double start_time, char *msg, size_t n);
#ifdef NATIVE_PARAMETER_CHECK
ModelStatus model_check_parameters(const Values *v, char *msg, size_t n);
#endif
ModelStatus model_step(Values *v, void *model, double t, double h, char *msg, size_t n);

typedef enum { M_INSTANTIATED, M_INIT, M_STEP, M_TERMINATED, M_ERROR } Mode;
static const char *const MODE_NAMES[] = {"instantiated", "initialization mode", "step mode", "terminated", "error"};

typedef struct {
    char name[256];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    int logging_on;
    Mode mode;
    double time;
    Values v;
    Values v_backup;
    unsigned char *model;
    unsigned char *model_backup;
    size_t model_bytes;
    char msg[2048];
} Instance;

#include "native_state.h" /* FMU states and their serialized form (shared with fmi2_native.c) */

#define N_MODES (M_ERROR + 1)

/* ------------------------------------------------------------------ logging */
static void logf_(Instance *c, fmi3Status status, const char *category, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 4, 5)))
#endif
    ;
static void logf_(Instance *c, fmi3Status status, const char *category, const char *fmt, ...)
{
    char text[4096];
    va_list ap;
    if (!c || !c->log || (status == fmi3OK && !c->logging_on)) return;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    c->log(c->env, status, category, text); /* FMI 3.0: the message is plain text, not a format */
}
#define ERR(c, ...) logf_((c), fmi3Error, "logStatusError", __VA_ARGS__)

static int allowed(Instance *c, const char *fn, unsigned mask)
{
    if (mask & (1u << c->mode)) return 1;
    ERR(c, "%s is not allowed in the %s state", fn, MODE_NAMES[c->mode]);
    return 0;
}
#define MODE(m) (1u << (m))
#define CAN_SET (MODE(M_INSTANTIATED) | MODE(M_INIT) | MODE(M_STEP))
#define CAN_GET (CAN_SET | MODE(M_TERMINATED) | MODE(M_ERROR))
#define CHECK(c, fn, mask)                      \
    Instance *c = (Instance *)instance;         \
    if (!c) return fmi3Error;                   \
    if (!allowed(c, fn, mask)) return fmi3Error

/* ------------------------------------------------------------------ start values and parameter checks */
static void set_defaults(Values *v)
{
    memset(v, 0, sizeof *v);
    for (int vr = 0; vr < N_VARS; vr++) {
        const NativeVariable *var = &VARIABLES[vr];
        if (var->type == T_REAL) v->r[vr] = var->start;
        else if (var->type == T_STRING) snprintf(v->s[var->string_index], NATIVE_STRING_MAX, "%s", var->start_string);
        else v->i[vr] = (int)var->start;
    }
}

/* every Real parameter finite (bounds = 0) or within its min/max (bounds = 1); else the message names it */
static int check_parameters(const Values *v, int bounds, char *msg, size_t n)
{
    for (int vr = 0; vr < N_VARS; vr++) {
        const NativeVariable *var = &VARIABLES[vr];
        if (var->type != T_REAL || var->causality != C_PARAMETER) continue;
        const double x = v->r[vr];
        if (!bounds && !isfinite(x)) {
            snprintf(msg, n, "parameter %s = %.17g is invalid: must be finite", var->name, x);
            return 0;
        }
        if (bounds && (x < var->min || x > var->max)) {
            snprintf(msg, n, "parameter %s = %.17g is invalid: must be %s %.17g (its %s in the model description)",
                     var->name, x, x < var->min ? ">=" : "<=", x < var->min ? var->min : var->max,
                     x < var->min ? "min" : "max");
            return 0;
        }
    }
    return 1;
}

static fmi3Status report(Instance *c, const char *fn, ModelStatus s)
{
    if (s == MODEL_OK) return fmi3OK;
    if (s == MODEL_DISCARD) {
        logf_(c, fmi3Discard, "logStatusDiscard", "%s", c->msg);
        return fmi3Discard;
    }
    ERR(c, "%s: %s", fn, c->msg);
    c->mode = M_ERROR;
    return fmi3Error;
}

/* ------------------------------------------------------------------ inquiry, logging, lifecycle */
FMI3_Export const char *fmi3GetVersion(void) { return fmi3Version; }

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                                           const fmi3String categories[])
{
    Instance *c = (Instance *)instance;
    (void)nCategories; (void)categories;
    if (!c) return fmi3Error;
    c->logging_on = loggingOn ? 1 : 0;
    return fmi3OK;
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[], size_t nRequiredIntermediateVariables,
    fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
    fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance tmp;
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    memset(&tmp, 0, sizeof tmp);
    snprintf(tmp.name, sizeof tmp.name, "%s", instanceName ? instanceName : "");
    tmp.env = instanceEnvironment;
    tmp.log = logMessage;
    tmp.logging_on = loggingOn ? 1 : 0;
    if (!instanceName || !*instanceName) {
        ERR(&tmp, "fmi3InstantiateCoSimulation: instanceName must be a non-empty string");
        return NULL;
    }
    if (instantiationToken && strcmp(instantiationToken, MODEL_GUID) != 0) {
        ERR(&tmp, "fmi3InstantiateCoSimulation: instantiationToken %s does not match this binary's %s (model "
                  "description and binary from different builds?)", instantiationToken, MODEL_GUID);
        return NULL;
    }
    if (eventModeUsed) {
        ERR(&tmp, "fmi3InstantiateCoSimulation: %s has no event mode (hasEventMode = false); instantiate it with "
                  "eventModeUsed = false", MODEL_IDENTIFIER_STR);
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    size_t nb = model_size();
    unsigned char *m = calloc(1, nb ? nb : 1), *mb = calloc(1, nb ? nb : 1);
    if (!c || !m || !mb) {
        free(c); free(m); free(mb);
        ERR(&tmp, "fmi3InstantiateCoSimulation: out of memory");
        return NULL;
    }
    *c = tmp;
    c->model = m;
    c->model_backup = mb;
    c->model_bytes = nb;
    set_defaults(&c->v);
    return c;
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                      fmi3String resourcePath, fmi3Boolean visible,
                                                      fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                                      fmi3LogMessageCallback logMessage)
{
    (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateModelExchange: " MODEL_IDENTIFIER_STR " supports co-simulation only");
    (void)instanceName;
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "fmi3InstantiateScheduledExecution: " MODEL_IDENTIFIER_STR " supports co-simulation only");
    return NULL;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    if (!c) return;
    free(c->model);
    free(c->model_backup);
    free(c);
}

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    CHECK(c, "fmi3EnterInitializationMode", MODE(M_INSTANTIATED));
    (void)toleranceDefined; (void)tolerance;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        ERR(c, "fmi3EnterInitializationMode: startTime = %g, stopTime = %g: need a finite start time and "
               "stopTime >= startTime", startTime, stopTime);
        return fmi3Error;
    }
    c->time = startTime;
    c->mode = M_INIT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    CHECK(c, "fmi3ExitInitializationMode", MODE(M_INIT));
    c->msg[0] = 0;
    /* a model's own parameter checks if it has them first (NATIVE_PARAMETER_CHECK: its twin's verdicts
     * and messages); then every Real parameter finite; then model_initialize's checks; then the bounds */
    ModelStatus ms = MODEL_OK;
#ifdef NATIVE_PARAMETER_CHECK
    ms = model_check_parameters(&c->v, c->msg, sizeof c->msg);
#endif
    if (ms == MODEL_OK)
        ms = check_parameters(&c->v, 0, c->msg, sizeof c->msg)
                 ? model_initialize(&c->v, c->model, c->time, c->msg, sizeof c->msg) : MODEL_ERROR;
    if (ms == MODEL_OK && !check_parameters(&c->v, 1, c->msg, sizeof c->msg)) ms = MODEL_ERROR;
    fmi3Status s = report(c, "fmi3ExitInitializationMode", ms);
    if (s == fmi3OK) c->mode = M_STEP; /* co-simulation without event mode: straight to step mode */
    return s;
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance)
{
    CHECK(c, "fmi3Terminate", MODE(M_STEP));
    c->mode = M_TERMINATED;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance)
{
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    memset(c->model, 0, c->model_bytes);
    set_defaults(&c->v);
    c->mode = M_INSTANTIATED;
    c->time = 0.0;
    return fmi3OK;
}

/* ------------------------------------------------------------------ values */
static const char *const TYPE_NAMES[] = {"Float64", "Int32", "Boolean", "String"};

/* The first element and count of FMI 3.0 variable vr of the given type; -1 and a message if there is none. */
static int variable(Instance *c, const char *fn, fmi3ValueReference vr, int type, int *count)
{
    if (vr == VR3_TIME) {
        ERR(c, "%s: value reference %u is time, the independent variable; it cannot be accessed", fn, (unsigned)vr);
        return -1;
    }
    if (vr >= N_VARS || V3_COUNT[vr] == 0) {
        ERR(c, "%s: unknown value reference %u (not a variable of this FMU)", fn, (unsigned)vr);
        return -1;
    }
    const NativeVariable *var = &VARIABLES[vr];
    if (var->type != type) {
        ERR(c, "%s: value reference %u is %s, a %s, not a %s", fn, (unsigned)vr, V3_NAMES[vr], TYPE_NAMES[var->type],
            TYPE_NAMES[type]);
        return -1;
    }
    *count = V3_COUNT[vr];
    return (int)vr;
}

/* the elements of vr[0..nvr-1] of `type`, which must add up to nValues; 0 and a message otherwise */
static int check_request(Instance *c, const char *fn, const fmi3ValueReference vr[], size_t nvr, int type,
                         size_t nValues, int set)
{
    size_t total = 0;
    for (size_t i = 0; i < nvr; i++) {
        int count;
        if (variable(c, fn, vr[i], type, &count) < 0) return 0;
        if (set) {
            const NativeVariable *var = &VARIABLES[vr[i]];
            int ok;
            if (var->causality == C_INPUT) ok = 1;
            else if (var->causality == C_PARAMETER && var->variability == V_TUNABLE) ok = 1;
            else if (var->causality == C_PARAMETER && var->variability == V_FIXED)
                ok = c->mode == M_INSTANTIATED || c->mode == M_INIT;
            else ok = 0;
            if (!ok) {
                ERR(c, "%s: %s (value reference %u) cannot be set in the %s state (%s)", fn, V3_NAMES[vr[i]],
                    (unsigned)vr[i], MODE_NAMES[c->mode],
                    var->causality == C_PARAMETER ? "a fixed parameter: set it before fmi3ExitInitializationMode"
                                                  : "only inputs and parameters can be set");
                return 0;
            }
        }
        total += (size_t)count;
    }
    if (total != nValues) {
        ERR(c, "%s: nValues = %zu, but the %zu value reference(s) have %zu element(s)", fn, nValues, nvr, total);
        return 0;
    }
    return 1;
}

static fmi3Status prepare_get(Instance *c, const char *fn)
{
    if (c->mode != M_INIT) return fmi3OK;
    c->msg[0] = 0;
    return report(c, fn, model_initial_outputs(&c->v, c->model, c->msg, sizeof c->msg));
}

FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      fmi3Float64 values[], size_t nValues)
{
    CHECK(c, "fmi3GetFloat64", CAN_GET);
    if (!check_request(c, "fmi3GetFloat64", vr, nvr, T_REAL, nValues, 0)) return fmi3Error;
    fmi3Status s = prepare_get(c, "fmi3GetFloat64");
    if (s != fmi3OK) return s;
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++)
        for (int e = 0; e < V3_COUNT[vr[i]]; e++) values[k++] = c->v.r[vr[i] + e];
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    fmi3Int32 values[], size_t nValues)
{
    CHECK(c, "fmi3GetInt32", CAN_GET);
    if (!check_request(c, "fmi3GetInt32", vr, nvr, T_INTEGER, nValues, 0)) return fmi3Error;
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++)
        for (int e = 0; e < V3_COUNT[vr[i]]; e++) values[k++] = c->v.i[vr[i] + e];
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      fmi3Boolean values[], size_t nValues)
{
    CHECK(c, "fmi3GetBoolean", CAN_GET);
    if (!check_request(c, "fmi3GetBoolean", vr, nvr, T_BOOLEAN, nValues, 0)) return fmi3Error;
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++)
        for (int e = 0; e < V3_COUNT[vr[i]]; e++) values[k++] = c->v.i[vr[i] + e] ? fmi3True : fmi3False;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     fmi3String values[], size_t nValues)
{
    CHECK(c, "fmi3GetString", CAN_GET);
    if (!check_request(c, "fmi3GetString", vr, nvr, T_STRING, nValues, 0)) return fmi3Error;
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++)
        for (int e = 0; e < V3_COUNT[vr[i]]; e++) values[k++] = c->v.s[VARIABLES[vr[i] + e].string_index];
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      const fmi3Float64 values[], size_t nValues)
{
    CHECK(c, "fmi3SetFloat64", CAN_SET);
    if (!check_request(c, "fmi3SetFloat64", vr, nvr, T_REAL, nValues, 1)) return fmi3Error;
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++)
        for (int e = 0; e < V3_COUNT[vr[i]]; e++) c->v.r[vr[i] + e] = values[k++];
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 values[], size_t nValues)
{
    CHECK(c, "fmi3SetInt32", CAN_SET);
    if (!check_request(c, "fmi3SetInt32", vr, nvr, T_INTEGER, nValues, 1)) return fmi3Error;
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++)
        for (int e = 0; e < V3_COUNT[vr[i]]; e++) c->v.i[vr[i] + e] = values[k++];
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      const fmi3Boolean values[], size_t nValues)
{
    CHECK(c, "fmi3SetBoolean", CAN_SET);
    if (!check_request(c, "fmi3SetBoolean", vr, nvr, T_BOOLEAN, nValues, 1)) return fmi3Error;
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++)
        for (int e = 0; e < V3_COUNT[vr[i]]; e++) c->v.i[vr[i] + e] = values[k++] ? 1 : 0;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     const fmi3String values[], size_t nValues)
{
    CHECK(c, "fmi3SetString", CAN_SET);
    if (!check_request(c, "fmi3SetString", vr, nvr, T_STRING, nValues, 1)) return fmi3Error;
    for (size_t k = 0; k < nValues; k++)
        if (!values[k] || strlen(values[k]) >= NATIVE_STRING_MAX) {
            ERR(c, "fmi3SetString: the value must be a string of fewer than %d bytes", NATIVE_STRING_MAX);
            return fmi3Error;
        }
    size_t k = 0;
    for (size_t i = 0; i < nvr; i++)
        for (int e = 0; e < V3_COUNT[vr[i]]; e++)
            snprintf(c->v.s[VARIABLES[vr[i] + e].string_index], NATIVE_STRING_MAX, "%s", values[k++]);
    return fmi3OK;
}

/* the types this FMU has no variables of: any value reference is refused, none is fine */
#define NO_SUCH_TYPE(fn, ctype, constness)                                                                      \
    FMI3_Export fmi3Status fn(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,                 \
                              constness ctype values[], size_t nValues)                                        \
    {                                                                                                          \
        CHECK(c, #fn, CAN_GET);                                                                                \
        (void)values; (void)nValues;                                                                           \
        if (nvr == 0) return fmi3OK;                                                                           \
        ERR(c, "%s: value reference %u: this FMU has no variable of this type", #fn, (unsigned)vr[0]);          \
        return fmi3Error;                                                                                      \
    }
#define NOTHING
NO_SUCH_TYPE(fmi3GetFloat32, fmi3Float32, NOTHING)
NO_SUCH_TYPE(fmi3GetInt8, fmi3Int8, NOTHING)
NO_SUCH_TYPE(fmi3GetUInt8, fmi3UInt8, NOTHING)
NO_SUCH_TYPE(fmi3GetInt16, fmi3Int16, NOTHING)
NO_SUCH_TYPE(fmi3GetUInt16, fmi3UInt16, NOTHING)
NO_SUCH_TYPE(fmi3GetUInt32, fmi3UInt32, NOTHING)
NO_SUCH_TYPE(fmi3GetInt64, fmi3Int64, NOTHING)
NO_SUCH_TYPE(fmi3GetUInt64, fmi3UInt64, NOTHING)
NO_SUCH_TYPE(fmi3SetFloat32, fmi3Float32, const)
NO_SUCH_TYPE(fmi3SetInt8, fmi3Int8, const)
NO_SUCH_TYPE(fmi3SetUInt8, fmi3UInt8, const)
NO_SUCH_TYPE(fmi3SetInt16, fmi3Int16, const)
NO_SUCH_TYPE(fmi3SetUInt16, fmi3UInt16, const)
NO_SUCH_TYPE(fmi3SetUInt32, fmi3UInt32, const)
NO_SUCH_TYPE(fmi3SetInt64, fmi3Int64, const)
NO_SUCH_TYPE(fmi3SetUInt64, fmi3UInt64, const)

/* ------------------------------------------------------------------ stepping */
/* x in the fewest digits that read back as x (as Python's repr does), into buf */
static const char *shortest(double x, char *buf, size_t n)
{
    for (int digits = 1; digits <= 17; digits++) {
        snprintf(buf, n, "%.*g", digits, x);
        if (strtod(buf, NULL) == x || x != x) break;
    }
    return buf;
}

FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                                  fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, "fmi3DoStep", MODE(M_STEP));
    const double t = currentCommunicationPoint, h = communicationStepSize;
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation) *terminateSimulation = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (lastSuccessfulTime) *lastSuccessfulTime = c->time;
    char tb[32], hb[32], fb[32];
    if (!(h > 0.0) || !isfinite(h)) {
        ERR(c, "fmi3DoStep at t = %s s: communicationStepSize = %s; it must be a positive number",
            shortest(t, tb, sizeof tb), shortest(h, hb, sizeof hb));
        return fmi3Error;
    }
    /* the master's t_k = t0 + k h and the FMU's sum of steps differ in the last bits: the FMI 2.0 layer's tolerance */
    const double scale = fabs(c->time) > h ? fabs(c->time) : h;
    if (!(fabs(t - c->time) <= 1e-9 * scale)) {
        ERR(c, "fmi3DoStep: currentCommunicationPoint = %s s, but the FMU is at t = %s s (the end of its last "
               "step); steps must follow each other unless a state is restored with fmi3SetFMUState",
            shortest(t, tb, sizeof tb), shortest(c->time, fb, sizeof fb));
        return fmi3Error;
    }
    /* a refused step leaves no trace: keep a copy to restore */
    memcpy(&c->v_backup, &c->v, sizeof c->v);
    memcpy(c->model_backup, c->model, c->model_bytes);
    c->msg[0] = 0;
    ModelStatus ms = model_step(&c->v, c->model, t, h, c->msg, sizeof c->msg);
    if (ms == MODEL_OK) {
        c->time = t + h;
        if (lastSuccessfulTime) *lastSuccessfulTime = c->time;
        return fmi3OK;
    }
    memcpy(&c->v, &c->v_backup, sizeof c->v);
    memcpy(c->model, c->model_backup, c->model_bytes);
    return report(c, "fmi3DoStep", ms);
}

/* ------------------------------------------------------------------ FMU state (native_state.h) */
FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    CHECK(c, "fmi3GetFMUState", CAN_GET & ~MODE(M_ERROR));
    if (!FMUState) { ERR(c, "fmi3GetFMUState: FMUState is NULL"); return fmi3Error; }
    NativeState *st = native_state_save((NativeState *)*FMUState, (int)c->mode, 0, c->time, &c->v, c->model,
                                        c->model_bytes);
    if (!st) { ERR(c, "fmi3GetFMUState: out of memory"); return fmi3Error; }
    *FMUState = st;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    CHECK(c, "fmi3SetFMUState", CAN_GET);
    const NativeState *st = (const NativeState *)FMUState;
    char why[256];
    if (!native_state_valid(st, N_MODES, why, sizeof why)) { ERR(c, "fmi3SetFMUState: %s", why); return fmi3Error; }
    c->mode = (Mode)st->mode;
    c->time = st->time;
    native_state_restore(st, &c->v, c->model, c->model_bytes);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    if (!instance) return fmi3Error;
    if (FMUState && *FMUState) {
        free(*FMUState);
        *FMUState = NULL;
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    CHECK(c, "fmi3SerializedFMUStateSize", CAN_GET);
    (void)FMUState;
    if (!size) return fmi3Error;
    *size = native_serial_bytes(c->model_bytes);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                             size_t size)
{
    CHECK(c, "fmi3SerializeFMUState", CAN_GET);
    const size_t need = native_serial_bytes(c->model_bytes);
    char why[256];
    if (!serializedState || size < need) {
        ERR(c, "fmi3SerializeFMUState: need a buffer of %zu bytes (got %zu)", need, size);
        return fmi3Error;
    }
    if (!native_state_valid((const NativeState *)FMUState, N_MODES, why, sizeof why)) {
        ERR(c, "fmi3SerializeFMUState: %s", why);
        return fmi3Error;
    }
    native_serialize((const NativeState *)FMUState, c->model_bytes, (unsigned char *)serializedState);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                               fmi3FMUState *FMUState)
{
    CHECK(c, "fmi3DeserializeFMUState", CAN_GET);
    char why[512];
    if (!FMUState) { ERR(c, "fmi3DeserializeFMUState: FMUState is NULL"); return fmi3Error; }
    NativeState *st = native_deserialize((const unsigned char *)serializedState, size, c->model_bytes, N_MODES,
                                         (NativeState *)*FMUState, why, sizeof why);
    if (!st) { ERR(c, "fmi3DeserializeFMUState: refused: %s", why); return fmi3Error; }
    *FMUState = st;
    return fmi3OK;
}

/* ------------------------------------------------------------------ not supported (exported, as FMI 3.0 requires) */
static fmi3Status unsupported(fmi3Instance instance, const char *fn)
{
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    ERR(c, "%s is not supported by %s (FMI 3.0 co-simulation without event mode, clocks, configuration mode or "
           "derivatives)", fn, MODEL_IDENTIFIER_STR);
    return fmi3Error;
}

#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterEventMode"); }
FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterStepMode"); }
FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{ return unsupported(instance, "fmi3EnterConfigurationMode"); }
FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{ return unsupported(instance, "fmi3ExitConfigurationMode"); }
FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{ return unsupported(instance, "fmi3EvaluateDiscreteStates"); }
FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{ return unsupported(instance, "fmi3EnterContinuousTimeMode"); }
FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     size_t valueSizes[], fmi3Binary values[], size_t nValues)
{ return unsupported(instance, "fmi3GetBinary"); }
FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{ return unsupported(instance, "fmi3SetBinary"); }
FMI3_Export fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    fmi3Clock values[])
{ return unsupported(instance, "fmi3GetClock"); }
FMI3_Export fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Clock values[])
{ return unsupported(instance, "fmi3SetClock"); }
FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                                           size_t *nDependencies)
{ return unsupported(instance, "fmi3GetNumberOfVariableDependencies"); }
FMI3_Export fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                                   size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                                   size_t elementIndicesOfIndependents[],
                                                   fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{ return unsupported(instance, "fmi3GetVariableDependencies"); }
FMI3_Export fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                                    const fmi3Float64 seed[], size_t nSeed,
                                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{ return unsupported(instance, "fmi3GetDirectionalDerivative"); }
FMI3_Export fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                                size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                                const fmi3Float64 seed[], size_t nSeed,
                                                fmi3Float64 sensitivity[], size_t nSensitivity)
{ return unsupported(instance, "fmi3GetAdjointDerivative"); }
FMI3_Export fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                              fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{ return unsupported(instance, "fmi3GetIntervalDecimal"); }
FMI3_Export fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                               fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                               fmi3IntervalQualifier qualifiers[])
{ return unsupported(instance, "fmi3GetIntervalFraction"); }
FMI3_Export fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                           fmi3Float64 shifts[])
{ return unsupported(instance, "fmi3GetShiftDecimal"); }
FMI3_Export fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                            fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{ return unsupported(instance, "fmi3GetShiftFraction"); }
FMI3_Export fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                              const fmi3Float64 intervals[])
{ return unsupported(instance, "fmi3SetIntervalDecimal"); }
FMI3_Export fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                               const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{ return unsupported(instance, "fmi3SetIntervalFraction"); }
FMI3_Export fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                           const fmi3Float64 shifts[])
{ return unsupported(instance, "fmi3SetShiftDecimal"); }
FMI3_Export fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                            const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{ return unsupported(instance, "fmi3SetShiftFraction"); }
FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{ return unsupported(instance, "fmi3UpdateDiscreteStates"); }
FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{ return unsupported(instance, "fmi3CompletedIntegratorStep"); }
FMI3_Export fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{ return unsupported(instance, "fmi3SetTime"); }
FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{ return unsupported(instance, "fmi3SetContinuousStates"); }
FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                                         size_t nContinuousStates)
{ return unsupported(instance, "fmi3GetContinuousStateDerivatives"); }
FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[],
                                              size_t nEventIndicators)
{ return unsupported(instance, "fmi3GetEventIndicators"); }
FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                               size_t nContinuousStates)
{ return unsupported(instance, "fmi3GetContinuousStates"); }
FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                                         size_t nContinuousStates)
{ return unsupported(instance, "fmi3GetNominalsOfContinuousStates"); }
FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{ return unsupported(instance, "fmi3GetNumberOfEventIndicators"); }
FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{ return unsupported(instance, "fmi3GetNumberOfContinuousStates"); }
FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                                const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{ return unsupported(instance, "fmi3GetOutputDerivatives"); }
FMI3_Export fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                                  fmi3Float64 activationTime)
{ return unsupported(instance, "fmi3ActivateModelPartition"); }
