/*
 * decay3.c - an FMI 3.0 model-exchange test FMU whose continuous state is an array.
 *
 *   der(x) = A x + b u,    x(t0) = x0,    y = x[1] + x[2] + x[3]
 *
 * x, der(x), x0 and b have the dimension n (a structural parameter, UInt64, fixed at 3);
 * A is a 3 x 3 Float64 array (row-major, as FMI 3.0 serializes arrays); u is a scalar input.
 * The default A is a decay on the diagonal plus a rotation generator, so every element of x
 * drives the others; the closed form for an input held at u is
 *   x(t) = expm(M t) [x0; u] (first three rows),  M = [[A, b], [0, 0]].
 *
 * Value references: 0 time, 1 n, 2 x, 3 der(x), 4 x0, 5 A, 6 b, 7 u, 8 y.
 *
 * Modes: instantiated, initialization mode, event mode, continuous-time mode, terminated;
 * a call out of its modes is fmi3Error with a message naming it. A Get or Set whose nValues is
 * not the number of elements of the variables asked for is fmi3Error, naming both counts.
 * The FMU has no event indicators and no events. Every other FMI 3.0 function is exported
 * (fmpy loads them all) and returns fmi3Error, "not supported". C99, libc only.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#define N 3

enum { VR_TIME, VR_N, VR_X, VR_DER_X, VR_X0, VR_A, VR_B, VR_U, VR_Y, N_VR };

typedef enum { M_INSTANTIATED, M_INIT, M_EVENT, M_CONT, M_TERMINATED } Mode;
static const char *const MODE_NAMES[] = {"instantiated", "initialization mode", "event mode",
                                         "continuous-time mode", "terminated"};
#define BIT(m) (1u << (m))
#define BEFORE_RUN (BIT(M_INSTANTIATED) | BIT(M_INIT))
#define RUNNING (BIT(M_INIT) | BIT(M_EVENT) | BIT(M_CONT))

typedef struct {
    char name[256];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    Mode mode;
    double time;
    double x[N], x0[N], A[N * N], b[N], u;
} Decay;

static void say(Decay *d, fmi3Status s, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (d->log) d->log(d->env, s, s > fmi3Warning ? "logStatusError" : "logAll", msg);
}

static int allowed(Decay *d, const char *fn, unsigned modes)
{
    if (modes & BIT(d->mode)) return 1;
    say(d, fmi3Error, "%s: not allowed in %s", fn, MODE_NAMES[d->mode]);
    return 0;
}

static void defaults(Decay *d)
{
    static const double A[N * N] = {-0.3, -2.0, -0.8,
                                    2.0, -0.6, -0.6,
                                    0.8, 0.6, -1.0};
    static const double b[N] = {1.0, 0.5, -0.25};
    static const double x0[N] = {1.0, 0.0, -0.5};
    memcpy(d->A, A, sizeof A);
    memcpy(d->b, b, sizeof b);
    memcpy(d->x0, x0, sizeof x0);
    memcpy(d->x, x0, sizeof x0);
    d->u = 0.0;
    d->time = 0.0;
    d->mode = M_INSTANTIATED;
}

static void derivatives(const Decay *d, double dx[N])
{
    for (int i = 0; i < N; i++) {
        dx[i] = d->b[i] * d->u;
        for (int j = 0; j < N; j++) dx[i] += d->A[i * N + j] * d->x[j];
    }
}

/* ------------------------------------------------------------------ values */
/* the Float64 storage behind a value reference and its number of elements (der(x), y: computed) */
static double *storage(Decay *d, fmi3ValueReference vr, size_t *count)
{
    switch (vr) {
    case VR_TIME: *count = 1; return &d->time;
    case VR_X: *count = N; return d->x;
    case VR_DER_X: *count = N; return NULL;
    case VR_X0: *count = N; return d->x0;
    case VR_A: *count = N * N; return d->A;
    case VR_B: *count = N; return d->b;
    case VR_U: *count = 1; return &d->u;
    case VR_Y: *count = 1; return NULL;
    default: *count = 0; return NULL;
    }
}

static int check_count(Decay *d, const char *fn, const fmi3ValueReference vr[], size_t nvr, size_t nValues)
{
    size_t total = 0, count;
    for (size_t i = 0; i < nvr; i++) {
        storage(d, vr[i], &count);
        if (count == 0) {
            say(d, fmi3Error, "%s: value reference %u is not a Float64 of this FMU", fn, vr[i]);
            return 0;
        }
        total += count;
    }
    if (total == nValues) return 1;
    say(d, fmi3Error, "%s: the %zu value references have %zu elements, but nValues = %zu", fn, nvr, total,
        nValues);
    return 0;
}

FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      fmi3Float64 values[], size_t nValues)
{
    Decay *d = (Decay *)instance;
    if (!check_count(d, "fmi3GetFloat64", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0, k = 0; i < nvr; i++) {
        size_t count;
        double *p = storage(d, vr[i], &count);
        if (p) {
            memcpy(values + k, p, count * sizeof *p);
        } else if (vr[i] == VR_DER_X) {
            derivatives(d, values + k);
        } else { /* VR_Y */
            values[k] = d->x[0] + d->x[1] + d->x[2];
        }
        k += count;
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      const fmi3Float64 values[], size_t nValues)
{
    Decay *d = (Decay *)instance;
    if (!check_count(d, "fmi3SetFloat64", vr, nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_U) continue;
        if (vr[i] != VR_X0 && vr[i] != VR_A && vr[i] != VR_B) {
            say(d, fmi3Error, "fmi3SetFloat64: value reference %u is not a parameter or input of this FMU", vr[i]);
            return fmi3Error;
        }
        if (!allowed(d, "fmi3SetFloat64 (a fixed parameter)", BEFORE_RUN)) return fmi3Error;
    }
    for (size_t i = 0, k = 0; i < nvr; i++) {
        size_t count;
        double *p = storage(d, vr[i], &count);
        memcpy(p, values + k, count * sizeof *p);
        k += count;
    }
    if (d->mode == M_INSTANTIATED || d->mode == M_INIT) memcpy(d->x, d->x0, sizeof d->x); /* x is calculated */
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     fmi3UInt64 values[], size_t nValues)
{
    Decay *d = (Decay *)instance;
    if (nvr != nValues) {
        say(d, fmi3Error, "fmi3GetUInt64: %zu value references, but nValues = %zu", nvr, nValues);
        return fmi3Error;
    }
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_N) {
            say(d, fmi3Error, "fmi3GetUInt64: value reference %u is not a UInt64 of this FMU", vr[i]);
            return fmi3Error;
        }
        values[i] = N;
    }
    return fmi3OK;
}

/* ------------------------------------------------------------------ lifecycle */
FMI3_Export const char *fmi3GetVersion(void) { return fmi3Version; }

FMI3_Export fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                                           const fmi3String categories[])
{
    (void)instance; (void)loggingOn; (void)nCategories; (void)categories;
    return fmi3OK;
}

FMI3_Export fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                                      fmi3String resourcePath, fmi3Boolean visible,
                                                      fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                                      fmi3LogMessageCallback logMessage)
{
    (void)resourcePath; (void)visible; (void)loggingOn;
    if (!instantiationToken || strcmp(instantiationToken, DECAY_TOKEN) != 0) {
        if (logMessage) logMessage(env, fmi3Error, "logStatusError", "fmi3InstantiateModelExchange: wrong "
                                                                     "instantiationToken");
        return NULL;
    }
    Decay *d = (Decay *)calloc(1, sizeof *d);
    if (!d) return NULL;
    snprintf(d->name, sizeof d->name, "%s", instanceName ? instanceName : "?");
    d->env = env;
    d->log = logMessage;
    defaults(d);
    return d;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Decay *d = (Decay *)instance;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!allowed(d, "fmi3EnterInitializationMode", BIT(M_INSTANTIATED))) return fmi3Error;
    d->time = startTime;
    d->mode = M_INIT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Decay *d = (Decay *)instance;
    if (!allowed(d, "fmi3ExitInitializationMode", BIT(M_INIT))) return fmi3Error;
    memcpy(d->x, d->x0, sizeof d->x);
    d->mode = M_EVENT; /* FMI 3.0 model exchange: exit initialization mode enters event mode */
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    Decay *d = (Decay *)instance;
    if (!allowed(d, "fmi3EnterEventMode", BIT(M_EVENT) | BIT(M_CONT))) return fmi3Error;
    d->mode = M_EVENT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    Decay *d = (Decay *)instance;
    if (!allowed(d, "fmi3EnterContinuousTimeMode", BIT(M_EVENT))) return fmi3Error;
    d->mode = M_CONT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Decay *d = (Decay *)instance;
    if (!allowed(d, "fmi3Terminate", BIT(M_EVENT) | BIT(M_CONT))) return fmi3Error;
    d->mode = M_TERMINATED;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance)
{
    defaults((Decay *)instance);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    Decay *d = (Decay *)instance;
    if (!allowed(d, "fmi3UpdateDiscreteStates", BIT(M_EVENT))) return fmi3Error;
    *discreteStatesNeedUpdate = *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    Decay *d = (Decay *)instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(d, "fmi3CompletedIntegratorStep", BIT(M_CONT))) return fmi3Error;
    *enterEventMode = *terminateSimulation = fmi3False;
    return fmi3OK;
}

/* ------------------------------------------------------------------ continuous states */
FMI3_Export fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    Decay *d = (Decay *)instance;
    if (!allowed(d, "fmi3SetTime", BIT(M_EVENT) | BIT(M_CONT))) return fmi3Error;
    d->time = time;
    return fmi3OK;
}

static int check_nx(Decay *d, const char *fn, size_t n, size_t expected)
{
    if (n == expected) return 1;
    say(d, fmi3Error, "%s: asked for %zu values, but %s has %zu", fn, n, d->name, expected);
    return 0;
}

FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n)
{
    (void)instance;
    *n = N;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n)
{
    (void)instance;
    *n = 0;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx)
{
    Decay *d = (Decay *)instance;
    if (!allowed(d, "fmi3SetContinuousStates", BIT(M_CONT)) || !check_nx(d, "fmi3SetContinuousStates", nx, N))
        return fmi3Error;
    memcpy(d->x, x, sizeof d->x);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx)
{
    Decay *d = (Decay *)instance;
    if (!allowed(d, "fmi3GetContinuousStates", RUNNING) || !check_nx(d, "fmi3GetContinuousStates", nx, N))
        return fmi3Error;
    memcpy(x, d->x, sizeof d->x);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx)
{
    Decay *d = (Decay *)instance;
    if (!allowed(d, "fmi3GetContinuousStateDerivatives", RUNNING) ||
        !check_nx(d, "fmi3GetContinuousStateDerivatives", nx, N))
        return fmi3Error;
    derivatives(d, dx);
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx)
{
    Decay *d = (Decay *)instance;
    if (!check_nx(d, "fmi3GetNominalsOfContinuousStates", nx, N)) return fmi3Error;
    for (int i = 0; i < N; i++) nominals[i] = 1.0;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz)
{
    Decay *d = (Decay *)instance;
    (void)z;
    if (!check_nx(d, "fmi3GetEventIndicators", nz, 0)) return fmi3Error;
    return fmi3OK;
}

/* ------------------------------------------------------------------ not supported */
static fmi3Status unsupported(fmi3Instance instance, const char *fn)
{
    if (instance) say((Decay *)instance, fmi3Error, "%s is not supported by this FMU", fn);
    return fmi3Error;
}

/* an exported function that only says it is not supported: name, then its parameters after the instance */
#define UNSUPPORTED(fn, ...)                                                                                      \
    FMI3_Export fmi3Status fn(fmi3Instance instance, __VA_ARGS__) { return unsupported(instance, #fn); }
#define UNSUPPORTED0(fn)                                                                                          \
    FMI3_Export fmi3Status fn(fmi3Instance instance) { return unsupported(instance, #fn); }
#define NO_GET(fn, T) UNSUPPORTED(fn, const fmi3ValueReference vr[], size_t nvr, T values[], size_t nValues)
#define NO_SET(fn, T) UNSUPPORTED(fn, const fmi3ValueReference vr[], size_t nvr, const T values[], size_t nValues)

#if defined(__GNUC__)
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif

NO_GET(fmi3GetFloat32, fmi3Float32)
NO_GET(fmi3GetInt8, fmi3Int8)
NO_GET(fmi3GetUInt8, fmi3UInt8)
NO_GET(fmi3GetInt16, fmi3Int16)
NO_GET(fmi3GetUInt16, fmi3UInt16)
NO_GET(fmi3GetInt32, fmi3Int32)
NO_GET(fmi3GetUInt32, fmi3UInt32)
NO_GET(fmi3GetInt64, fmi3Int64)
NO_GET(fmi3GetBoolean, fmi3Boolean)
NO_GET(fmi3GetString, fmi3String)
NO_SET(fmi3SetFloat32, fmi3Float32)
NO_SET(fmi3SetInt8, fmi3Int8)
NO_SET(fmi3SetUInt8, fmi3UInt8)
NO_SET(fmi3SetInt16, fmi3Int16)
NO_SET(fmi3SetUInt16, fmi3UInt16)
NO_SET(fmi3SetInt32, fmi3Int32)
NO_SET(fmi3SetUInt32, fmi3UInt32)
NO_SET(fmi3SetInt64, fmi3Int64)
NO_SET(fmi3SetUInt64, fmi3UInt64) /* n is structural; configuration mode is not offered */
NO_SET(fmi3SetBoolean, fmi3Boolean)
NO_SET(fmi3SetString, fmi3String)
UNSUPPORTED(fmi3GetBinary, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[], fmi3Binary values[],
            size_t nValues)
UNSUPPORTED(fmi3SetBinary, const fmi3ValueReference vr[], size_t nvr, const size_t valueSizes[],
            const fmi3Binary values[], size_t nValues)
UNSUPPORTED(fmi3GetClock, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[])
UNSUPPORTED(fmi3SetClock, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[])
UNSUPPORTED(fmi3GetNumberOfVariableDependencies, fmi3ValueReference valueReference, size_t *n)
UNSUPPORTED(fmi3GetVariableDependencies, fmi3ValueReference dependent, size_t elementIndicesOfDependent[],
            fmi3ValueReference independents[], size_t elementIndicesOfIndependents[],
            fmi3DependencyKind dependencyKinds[], size_t nDependencies)
UNSUPPORTED(fmi3GetFMUState, fmi3FMUState *s)
UNSUPPORTED(fmi3SetFMUState, fmi3FMUState s)
UNSUPPORTED(fmi3FreeFMUState, fmi3FMUState *s)
UNSUPPORTED(fmi3SerializedFMUStateSize, fmi3FMUState s, size_t *size)
UNSUPPORTED(fmi3SerializeFMUState, fmi3FMUState s, fmi3Byte state[], size_t size)
UNSUPPORTED(fmi3DeserializeFMUState, const fmi3Byte state[], size_t size, fmi3FMUState *s)
UNSUPPORTED(fmi3GetDirectionalDerivative, const fmi3ValueReference unknowns[], size_t nUnknowns,
            const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
            fmi3Float64 sensitivity[], size_t nSensitivity)
UNSUPPORTED(fmi3GetAdjointDerivative, const fmi3ValueReference unknowns[], size_t nUnknowns,
            const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
            fmi3Float64 sensitivity[], size_t nSensitivity)
UNSUPPORTED0(fmi3EnterConfigurationMode)
UNSUPPORTED0(fmi3ExitConfigurationMode)
UNSUPPORTED0(fmi3EvaluateDiscreteStates)
UNSUPPORTED0(fmi3EnterStepMode)
UNSUPPORTED(fmi3GetIntervalDecimal, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 intervals[],
            fmi3IntervalQualifier qualifiers[])
UNSUPPORTED(fmi3GetIntervalFraction, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
            fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
UNSUPPORTED(fmi3GetShiftDecimal, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 shifts[])
UNSUPPORTED(fmi3GetShiftFraction, const fmi3ValueReference vr[], size_t nvr, fmi3UInt64 counters[],
            fmi3UInt64 resolutions[])
UNSUPPORTED(fmi3SetIntervalDecimal, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 intervals[])
UNSUPPORTED(fmi3SetIntervalFraction, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
            const fmi3UInt64 resolutions[])
UNSUPPORTED(fmi3SetShiftDecimal, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 shifts[])
UNSUPPORTED(fmi3SetShiftFraction, const fmi3ValueReference vr[], size_t nvr, const fmi3UInt64 counters[],
            const fmi3UInt64 resolutions[])
UNSUPPORTED(fmi3GetOutputDerivatives, const fmi3ValueReference vr[], size_t nvr, const fmi3Int32 orders[],
            fmi3Float64 values[], size_t nValues)
UNSUPPORTED(fmi3DoStep, fmi3Float64 currentCommunicationPoint, fmi3Float64 communicationStepSize,
            fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean *eventHandlingNeeded,
            fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
UNSUPPORTED(fmi3ActivateModelPartition, fmi3ValueReference clockReference, fmi3Float64 activationTime)

/* model exchange only: the other interfaces refuse to instantiate */
FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[], size_t nRequiredIntermediateVariables,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3IntermediateUpdateCallback intermediateUpdate)
{
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", "this FMU offers model exchange only");
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption)
{
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", "this FMU offers model exchange only");
    return NULL;
}
