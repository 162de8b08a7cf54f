/*
 * bouncing_ball3.c - an FMI 3.0 model-exchange test FMU: the bouncing ball of bouncing_ball.c
 * (the FMI 2.0 one over the native layer) with the same arithmetic, on FMI 3.0's own API.
 *
 *   der(h) = v, der(v) = -g + push            (push: a Float64 input, held by the importer)
 *   state event   z = h: at h <= 0 while falling, v := -e v (bounces += 1); below v_min the
 *                 ball rests on the floor (h = 0, v = 0, der = 0)
 *   time event    at t = kick.time: v := v + kick.dv (once)
 *   step event    the first completed integrator step with h < h_mark sets `below`
 *
 * Value references: 0 time, 1 h, 2 der(h), 3 v, 4 der(v), 5 g, 6 e, 7 h0, 8 v0, 9 kick.time,
 * 10 kick.dv, 11 h_mark, 12 v_min, 13 bounces (Int32), 14 below (Boolean), 15 push (input),
 * 16 z (the event indicator).
 *
 * Modes: instantiated, initialization mode, event mode, continuous-time mode, terminated;
 * a call out of its modes is fmi3Error with a message naming it. Every other FMI 3.0
 * function is exported (fmpy loads them all) and returns fmi3Error, "not supported".
 * C99, libc only.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

enum { VR_TIME, VR_H, VR_DER_H, VR_V, VR_DER_V, VR_G, VR_E, VR_H0, VR_V0, VR_KICK_TIME, VR_KICK_DV, VR_H_MARK,
       VR_V_MIN, VR_BOUNCES, VR_BELOW, VR_PUSH, VR_Z, N_VR };
/* the Float64 parameters, from VR_G to VR_V_MIN */
#define FIRST_PAR VR_G
#define LAST_PAR VR_V_MIN

typedef enum { M_INSTANTIATED, M_INIT, M_EVENT, M_CONT, M_TERMINATED } Mode;
static const char *const MODE_NAMES[] = {"instantiated", "initialization mode", "event mode",
                                         "continuous-time mode", "terminated"};

typedef struct {
    char name[256];
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    Mode mode;
    double time;
    double par[LAST_PAR + 1]; /* indexed by value reference */
    double push;
    double h, v;
    int kicked, resting, bounces, below;
} Ball;

static void say(Ball *b, fmi3Status s, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (b->log) b->log(b->env, s, s > fmi3Warning ? "logStatusError" : "logAll", msg);
}

static int allowed(Ball *b, const char *fn, unsigned mask)
{
    if (mask & (1u << b->mode)) return 1;
    say(b, fmi3Error, "%s: not allowed in %s", fn, MODE_NAMES[b->mode]);
    return 0;
}
#define ANY 0x1Fu
#define BIT(m) (1u << (m))

static void defaults(Ball *b)
{
    b->par[VR_G] = 9.81;
    b->par[VR_E] = 0.8;
    b->par[VR_H0] = 1.0;
    b->par[VR_V0] = 0.0;
    b->par[VR_KICK_TIME] = 0.3;
    b->par[VR_KICK_DV] = 2.0;
    b->par[VR_H_MARK] = 0.5;
    b->par[VR_V_MIN] = 0.1;
    b->push = 0.0;
    b->h = b->par[VR_H0];
    b->v = b->par[VR_V0];
    b->kicked = b->resting = b->bounces = b->below = 0;
    b->time = 0.0;
}

#define P(b, name) ((b)->par[VR_##name])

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
    if (!instantiationToken || strcmp(instantiationToken, BALL_TOKEN) != 0) {
        if (logMessage) logMessage(env, fmi3Error, "logStatusError", "fmi3InstantiateModelExchange: wrong "
                                                                     "instantiationToken");
        return NULL;
    }
    Ball *b = (Ball *)calloc(1, sizeof *b);
    if (!b) return NULL;
    snprintf(b->name, sizeof b->name, "%s", instanceName ? instanceName : "?");
    b->env = env;
    b->log = logMessage;
    b->mode = M_INSTANTIATED;
    defaults(b);
    return b;
}

FMI3_Export fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference requiredIntermediateVariables[], size_t nRequiredIntermediateVariables,
    fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)eventModeUsed; (void)earlyReturnAllowed; (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables; (void)intermediateUpdate;
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", "this FMU offers model exchange only");
    return NULL;
}

FMI3_Export fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath, fmi3Boolean visible,
    fmi3Boolean loggingOn, fmi3InstanceEnvironment env, fmi3LogMessageCallback logMessage,
    fmi3ClockUpdateCallback clockUpdate, fmi3LockPreemptionCallback lockPreemption,
    fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(env, fmi3Error, "logStatusError", "this FMU offers model exchange only");
    return NULL;
}

FMI3_Export void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

FMI3_Export fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                                   fmi3Float64 tolerance, fmi3Float64 startTime,
                                                   fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    Ball *b = (Ball *)instance;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!allowed(b, "fmi3EnterInitializationMode", BIT(M_INSTANTIATED))) return fmi3Error;
    b->time = startTime;
    b->mode = M_INIT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3ExitInitializationMode", BIT(M_INIT))) return fmi3Error;
    if (!(P(b, G) > 0) || !(P(b, E) >= 0 && P(b, E) < 1) || !(P(b, H0) >= 0)) {
        say(b, fmi3Error, "parameters g = %g, e = %g, h0 = %g: need g > 0, 0 <= e < 1, h0 >= 0", P(b, G), P(b, E),
            P(b, H0));
        return fmi3Error;
    }
    b->h = P(b, H0);
    b->v = P(b, V0);
    b->kicked = b->resting = b->bounces = b->below = 0;
    b->mode = M_EVENT; /* FMI 3.0 model exchange: exit initialization mode enters event mode */
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3EnterEventMode", BIT(M_EVENT) | BIT(M_CONT))) return fmi3Error;
    b->mode = M_EVENT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Terminate(fmi3Instance instance)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3Terminate", BIT(M_EVENT) | BIT(M_CONT))) return fmi3Error;
    b->mode = M_TERMINATED;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3Reset(fmi3Instance instance)
{
    Ball *b = (Ball *)instance;
    b->mode = M_INSTANTIATED;
    defaults(b);
    return fmi3OK;
}

/* ------------------------------------------------------------------ values */
static int still(const Ball *b) { return b->resting; }

static int check_n(Ball *b, const char *fn, size_t nvr, size_t nValues)
{
    if (nvr == nValues) return 1;
    say(b, fmi3Error, "%s: %zu value references, but nValues = %zu (this FMU has scalars only)", fn, nvr, nValues);
    return 0;
}

FMI3_Export fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      fmi3Float64 values[], size_t nValues)
{
    Ball *b = (Ball *)instance;
    if (!check_n(b, "fmi3GetFloat64", nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        switch (vr[i]) {
        case VR_TIME: values[i] = b->time; break;
        case VR_H: values[i] = b->h; break;
        case VR_V: values[i] = b->v; break;
        case VR_DER_H: values[i] = still(b) ? 0.0 : b->v; break;
        case VR_DER_V: values[i] = still(b) ? 0.0 : -P(b, G) + b->push; break;
        case VR_PUSH: values[i] = b->push; break;
        case VR_Z: values[i] = b->resting ? 1.0 : b->h; break;
        default:
            if (vr[i] >= FIRST_PAR && vr[i] <= LAST_PAR) {
                values[i] = b->par[vr[i]];
                break;
            }
            say(b, fmi3Error, "fmi3GetFloat64: value reference %u is not a Float64 of this FMU", vr[i]);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      const fmi3Float64 values[], size_t nValues)
{
    Ball *b = (Ball *)instance;
    if (!check_n(b, "fmi3SetFloat64", nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] == VR_PUSH) {
            b->push = values[i];
        } else if (vr[i] >= FIRST_PAR && vr[i] <= LAST_PAR) {
            if (!allowed(b, "fmi3SetFloat64 (a fixed parameter)", BIT(M_INSTANTIATED) | BIT(M_INIT)))
                return fmi3Error;
            b->par[vr[i]] = values[i];
        } else {
            say(b, fmi3Error, "fmi3SetFloat64: value reference %u is not a parameter or input of this FMU", vr[i]);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    fmi3Int32 values[], size_t nValues)
{
    Ball *b = (Ball *)instance;
    if (!check_n(b, "fmi3GetInt32", nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_BOUNCES) {
            say(b, fmi3Error, "fmi3GetInt32: value reference %u is not an Int32 of this FMU", vr[i]);
            return fmi3Error;
        }
        values[i] = b->bounces;
    }
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                      fmi3Boolean values[], size_t nValues)
{
    Ball *b = (Ball *)instance;
    if (!check_n(b, "fmi3GetBoolean", nvr, nValues)) return fmi3Error;
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] != VR_BELOW) {
            say(b, fmi3Error, "fmi3GetBoolean: value reference %u is not a Boolean of this FMU", vr[i]);
            return fmi3Error;
        }
        values[i] = b->below ? fmi3True : fmi3False;
    }
    return fmi3OK;
}

/* ------------------------------------------------------------------ model exchange */
FMI3_Export fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3SetTime", BIT(M_EVENT) | BIT(M_CONT))) return fmi3Error;
    b->time = time;
    return fmi3OK;
}

static int check_nx(Ball *b, const char *fn, size_t n, size_t expected)
{
    if (n == expected) return 1;
    say(b, fmi3Error, "%s: asked for %zu values, but %s has %zu", fn, n, b->name, expected);
    return 0;
}

FMI3_Export fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3SetContinuousStates", BIT(M_CONT)) || !check_nx(b, "fmi3SetContinuousStates", nx, 2))
        return fmi3Error;
    b->h = x[0];
    b->v = x[1];
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3GetContinuousStates", BIT(M_INIT) | BIT(M_EVENT) | BIT(M_CONT)) ||
        !check_nx(b, "fmi3GetContinuousStates", nx, 2))
        return fmi3Error;
    x[0] = b->h;
    x[1] = b->v;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3GetContinuousStateDerivatives", BIT(M_INIT) | BIT(M_EVENT) | BIT(M_CONT)) ||
        !check_nx(b, "fmi3GetContinuousStateDerivatives", nx, 2))
        return fmi3Error;
    dx[0] = still(b) ? 0.0 : b->v;
    dx[1] = still(b) ? 0.0 : -P(b, G) + b->push;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3GetEventIndicators", BIT(M_INIT) | BIT(M_EVENT) | BIT(M_CONT)) ||
        !check_nx(b, "fmi3GetEventIndicators", nz, 1))
        return fmi3Error;
    z[0] = b->resting ? 1.0 : b->h; /* a resting ball does not bounce */
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx)
{
    Ball *b = (Ball *)instance;
    if (!check_nx(b, "fmi3GetNominalsOfContinuousStates", nx, 2)) return fmi3Error;
    nominals[0] = nominals[1] = 1.0;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n)
{
    (void)instance;
    *n = 1;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n)
{
    (void)instance;
    *n = 2;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3EnterContinuousTimeMode", BIT(M_EVENT))) return fmi3Error;
    b->mode = M_CONT;
    return fmi3OK;
}

FMI3_Export fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    Ball *b = (Ball *)instance;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(b, "fmi3CompletedIntegratorStep", BIT(M_CONT))) return fmi3Error;
    *enterEventMode = (!b->below && b->h < P(b, H_MARK)) ? fmi3True : fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

/* the bounce at the floor: the new velocity, or rest (bouncing_ball.c's bounce) */
static void bounce(Ball *b)
{
    b->h = 0.0;
    b->v = -P(b, E) * b->v;
    b->bounces += 1;
    if (b->v < P(b, V_MIN)) {
        b->v = 0.0;
        b->resting = 1;
    }
}

FMI3_Export fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                                fmi3Boolean *terminateSimulation,
                                                fmi3Boolean *nominalsOfContinuousStatesChanged,
                                                fmi3Boolean *valuesOfContinuousStatesChanged,
                                                fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    Ball *b = (Ball *)instance;
    if (!allowed(b, "fmi3UpdateDiscreteStates", BIT(M_EVENT))) return fmi3Error;
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    if (!b->resting && b->h <= 0.0 && b->v < 0.0) {
        bounce(b);
        if (b->resting) b->h = 0.0;
        else b->h = 1e-300; /* just above the floor: the indicator is back in its domain z > 0 */
        *valuesOfContinuousStatesChanged = fmi3True;
    }
    if (!b->kicked && b->time >= P(b, KICK_TIME)) {
        b->v += P(b, KICK_DV);
        b->kicked = 1;
        b->resting = 0;
        *valuesOfContinuousStatesChanged = fmi3True;
    }
    if (b->h < P(b, H_MARK) && !b->below) b->below = 1;
    if (!b->kicked) {
        *nextEventTimeDefined = fmi3True;
        *nextEventTime = P(b, KICK_TIME);
    }
    return fmi3OK;
}

/* ------------------------------------------------------------------ not supported */
static fmi3Status unsupported(fmi3Instance instance, const char *fn)
{
    if (instance) say((Ball *)instance, fmi3Error, "%s is not supported by this FMU", fn);
    return fmi3Error;
}

#define NO_TYPE(fn, T, C)                                                                                         \
    FMI3_Export fmi3Status fn(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, C T values[],    \
                              size_t nValues)                                                                     \
    {                                                                                                             \
        (void)vr; (void)nvr; (void)values; (void)nValues;                                                         \
        return unsupported(instance, #fn);                                                                        \
    }
#define NOTHING
NO_TYPE(fmi3GetFloat32, fmi3Float32, NOTHING)
NO_TYPE(fmi3GetInt8, fmi3Int8, NOTHING)
NO_TYPE(fmi3GetUInt8, fmi3UInt8, NOTHING)
NO_TYPE(fmi3GetInt16, fmi3Int16, NOTHING)
NO_TYPE(fmi3GetUInt16, fmi3UInt16, NOTHING)
NO_TYPE(fmi3GetUInt32, fmi3UInt32, NOTHING)
NO_TYPE(fmi3GetInt64, fmi3Int64, NOTHING)
NO_TYPE(fmi3GetUInt64, fmi3UInt64, NOTHING)
NO_TYPE(fmi3GetString, fmi3String, NOTHING)
NO_TYPE(fmi3SetFloat32, fmi3Float32, const)
NO_TYPE(fmi3SetInt8, fmi3Int8, const)
NO_TYPE(fmi3SetUInt8, fmi3UInt8, const)
NO_TYPE(fmi3SetInt16, fmi3Int16, const)
NO_TYPE(fmi3SetUInt16, fmi3UInt16, const)
NO_TYPE(fmi3SetInt32, fmi3Int32, const)
NO_TYPE(fmi3SetUInt32, fmi3UInt32, const)
NO_TYPE(fmi3SetInt64, fmi3Int64, const)
NO_TYPE(fmi3SetUInt64, fmi3UInt64, const)
NO_TYPE(fmi3SetBoolean, fmi3Boolean, const)
NO_TYPE(fmi3SetString, fmi3String, const)

FMI3_Export fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetBinary");
}
FMI3_Export fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                     const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)valueSizes; (void)values; (void)nValues;
    return unsupported(instance, "fmi3SetBinary");
}
FMI3_Export fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return unsupported(instance, "fmi3GetClock");
}
FMI3_Export fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Clock values[])
{
    (void)vr; (void)nvr; (void)values;
    return unsupported(instance, "fmi3SetClock");
}
FMI3_Export fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                                           size_t *n)
{
    (void)valueReference; (void)n;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}
FMI3_Export fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                                   size_t elementIndicesOfDependent[],
                                                   fmi3ValueReference independents[],
                                                   size_t elementIndicesOfIndependents[],
                                                   fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}
FMI3_Export fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *s)
{
    (void)s;
    return unsupported(instance, "fmi3GetFMUState");
}
FMI3_Export fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState s)
{
    (void)s;
    return unsupported(instance, "fmi3SetFMUState");
}
FMI3_Export fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *s)
{
    (void)s;
    return unsupported(instance, "fmi3FreeFMUState");
}
FMI3_Export fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState s, size_t *size)
{
    (void)s; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}
FMI3_Export fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState s, fmi3Byte state[], size_t size)
{
    (void)s; (void)state; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState");
}
FMI3_Export fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte state[], size_t size,
                                               fmi3FMUState *s)
{
    (void)s; (void)state; (void)size;
    return unsupported(instance, "fmi3DeserializeFMUState");
}
FMI3_Export fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                                    size_t nUnknowns, const fmi3ValueReference knowns[],
                                                    size_t nKnowns, const fmi3Float64 seed[], size_t nSeed,
                                                    fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative");
}
FMI3_Export fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                                size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                                const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                                size_t nSensitivity)
{
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}
FMI3_Export fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode");
}
FMI3_Export fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode");
}
FMI3_Export fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                              fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)intervals; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal");
}
FMI3_Export fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                               fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                               fmi3IntervalQualifier qualifiers[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions; (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction");
}
FMI3_Export fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                           fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}
FMI3_Export fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                            fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}
FMI3_Export fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                              const fmi3Float64 intervals[])
{
    (void)vr; (void)nvr; (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}
FMI3_Export fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                               const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}
FMI3_Export fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                           const fmi3Float64 shifts[])
{
    (void)vr; (void)nvr; (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}
FMI3_Export fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                            const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)vr; (void)nvr; (void)counters; (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}
FMI3_Export fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}
FMI3_Export fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterStepMode"); }
FMI3_Export fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                                const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}
FMI3_Export fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                                  fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                  fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                                  fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    (void)currentCommunicationPoint; (void)communicationStepSize; (void)noSetFMUStatePriorToCurrentPoint;
    (void)eventHandlingNeeded; (void)terminateSimulation; (void)earlyReturn; (void)lastSuccessfulTime;
    return unsupported(instance, "fmi3DoStep (this FMU offers model exchange only)");
}
FMI3_Export fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                                  fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}
