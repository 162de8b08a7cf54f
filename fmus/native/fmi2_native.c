/*
 * fmi2_native.c - the FMI 2.0 co-simulation layer of stewart-cosim's native FMUs.
 *
 * Compiled once per FMU with that FMU's variable table native_vars.h (written by
 * `stewart-cosim build` from the Python FMU's model description, cosim/native_fmus.py)
 * and linked with the model (<model>_model.c, see native_model.h). This
 * file knows FMI, not Stewart platforms:
 *
 * - the FMI 2.0 state machine (instantiated, initialization mode, step mode, step
 *   failed, terminated, error); calls out of order are refused with fmi2Error and a
 *   message naming the call;
 * - value access by value reference with the causality/variability rules of FMI 2.0
 *   (fixed parameters only before leaving initialization mode, tunable ones and
 *   inputs also in step mode, outputs never settable); an unknown or mistyped value
 *   reference is fmi2Error naming it;
 * - doStep checks (positive step, communication point = the FMU's time) and the
 *   model's verdict: MODEL_DISCARD leaves values and state exactly as before the step
 *   (the layer restores its copy) and returns fmi2Discard, with the message;
 * - FMU state get/set/free/serialize as copies of the plain-data values and model;
 * - logging through the host's callback, '%' doubled so that hosts that format the
 *   message and hosts that do not both show it as it is.
 *
 * Compiled with NATIVE_MODEL_EXCHANGE, the same layer also serves FMI 2.0 model exchange
 * (fmi2_native_me.h, fmi2_native_me.c, included at the end): the model-exchange plant
 * StewartPlatformNativeME and the tests' bouncing ball.
 *
 * What it shares with the Python FMUs' layer (state machine refusals, logging, the doStep
 * checks, status inquiries and the unsupported functions) is in fmus/common/fmi2_base.c.
 *
 * C99, libc only; no dynamic memory after fmi2Instantiate except for FMU states.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_base.h"
#include "native_model.h"
#include "native_vars.h"
#include "fmi2_native_me.h" /* the model-exchange hooks (empty unless NATIVE_MODEL_EXCHANGE) */

/* the model (native_model.h); Values is defined by native_vars.h */
size_t model_size(void);
ModelStatus model_initial_outputs(Values *v, void *model, double start_time, char *msg, size_t n);
#ifdef NATIVE_FEEDTHROUGH
/* Compiled with NATIVE_FEEDTHROUGH (test models only): outputs that follow the inputs between
 * steps (direct feedthrough) are recomputed from the values as they are before every get. */
void model_feedthrough(Values *v, void *model, double t);
#endif
ModelStatus model_initialize(Values *v, void *model, double start_time, char *msg, size_t n);
#ifdef NATIVE_PARAMETER_CHECK
ModelStatus model_check_parameters(const Values *v, char *msg, size_t n);
#endif
ModelStatus model_step(Values *v, void *model, double t, double h, char *msg, size_t n);

typedef struct {
    Fmi2Base b; /* name, callbacks, logging, FMI state, time (fmi2_base.h); first member */
    Values v;
    Values v_backup;
    unsigned char *model;
    unsigned char *model_backup;
    size_t model_bytes;
    char msg[2048];
    ME_FIELDS
} Instance;

#include "native_state.h" /* FMU states and their serialized form (shared with fmi3_native.c) */

#ifdef NATIVE_MODEL_EXCHANGE /* a state keeps model exchange's event or continuous-time mode */
#define STATE_FLAG(c) ((c)->me.event_mode)
#define STATE_FLAG_RESTORE(c, f) do { (c)->me.event_mode = (f); (c)->me.stale = 1; } while (0)
#else
#define STATE_FLAG(c) 0
#define STATE_FLAG_RESTORE(c, f) ((void)(f))
#endif
#define N_MODES (ST_FATAL + 1)

/* every variable at its start value */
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

#define ERR(c, ...) FMI2_ERROR(c, __VA_ARGS__)
#define CHECK(c, fn, mask) FMI2_CHECK(Instance, c, fn, mask)

static fmi2Status report(Instance *c, const char *fn, ModelStatus s)
{
    if (s == MODEL_OK) return fmi2OK;
    if (s == MODEL_DISCARD) {
        fmi2_log(&c->b, fmi2Discard, "logStatusDiscard", "%s", c->msg);
        return fmi2Discard;
    }
    ERR(c, "%s: %s", fn, c->msg);
    c->b.mode = ST_ERROR;
    return fmi2Error;
}

#ifdef NATIVE_MODEL_EXCHANGE
static void me_exit_initialization(Instance *c);
static fmi2Status me_prepare_get(Instance *c);
static void me_after_set_real(Instance *c, const fmi2ValueReference vr[], size_t nvr);
#endif

/* ------------------------------------------------------------------ lifecycle */
FMI2_Export fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                                          fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                                          fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance tmp;
    (void)fmuResourceLocation;
    (void)visible;
    memset(&tmp, 0, sizeof tmp);
    fmi2_base_init(&tmp.b, instanceName, functions, loggingOn);
    if (fmuType != fmi2CoSimulation && !ME_ACCEPTS(fmuType)) {
        ERR(&tmp, "fmi2Instantiate: %s supports co-simulation only (fmuType = %d)", MODEL_IDENTIFIER_STR, (int)fmuType);
        return NULL;
    }
    if (!instanceName || !*instanceName) {
        ERR(&tmp, "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuGUID && strcmp(fmuGUID, MODEL_GUID) != 0) {
        ERR(&tmp, "fmi2Instantiate: fmuGUID %s does not match this binary's GUID %s (model description and binary "
                  "from different builds?)", fmuGUID, MODEL_GUID);
        return NULL;
    }
    Instance *c = calloc(1, sizeof *c);
    size_t nb = model_size();
    unsigned char *m = calloc(1, nb ? nb : 1), *mb = calloc(1, nb ? nb : 1);
    if (!c || !m || !mb) {
        free(c); free(m); free(mb);
        ERR(&tmp, "fmi2Instantiate: out of memory");
        return NULL;
    }
    *c = tmp;
    c->model = m;
    c->model_backup = mb;
    c->model_bytes = nb;
    set_defaults(&c->v);
#ifdef NATIVE_MODEL_EXCHANGE
    c->me.is_me = fmuType == fmi2ModelExchange;
#endif
    return c;
}

FMI2_Export void fmi2FreeInstance(fmi2Component c_)
{
    Instance *c = (Instance *)c_;
    if (!c) return;
    free(c->model);
    free(c->model_backup);
    free(c);
}

FMI2_Export fmi2Status fmi2SetupExperiment(fmi2Component c_, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                                           fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    CHECK(c, "fmi2SetupExperiment", FMI2_MODE(ST_INSTANTIATED));
    (void)toleranceDefined; (void)tolerance;
    if (!isfinite(startTime) || (stopTimeDefined && !(stopTime >= startTime))) {
        ERR(c, "fmi2SetupExperiment: startTime = %g, stopTime = %g: need a finite start time and stopTime >= "
               "startTime", startTime, stopTime);
        return fmi2Error;
    }
    c->b.time = startTime;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2EnterInitializationMode(fmi2Component c_)
{
    CHECK(c, "fmi2EnterInitializationMode", FMI2_MODE(ST_INSTANTIATED));
    c->b.mode = ST_INIT;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2ExitInitializationMode(fmi2Component c_)
{
    CHECK(c, "fmi2ExitInitializationMode", FMI2_MODE(ST_INIT));
    c->msg[0] = 0;
    /* a model's own parameter checks if it has them first (NATIVE_PARAMETER_CHECK: its twin's verdicts
     * and messages); then every Real parameter finite; then model_initialize's checks; then the bounds */
    ModelStatus ms = MODEL_OK;
#ifdef NATIVE_PARAMETER_CHECK
    ms = model_check_parameters(&c->v, c->msg, sizeof c->msg);
#endif
    if (ms == MODEL_OK)
        ms = check_parameters(&c->v, 0, c->msg, sizeof c->msg)
                 ? model_initialize(&c->v, c->model, c->b.time, c->msg, sizeof c->msg) : MODEL_ERROR;
    if (ms == MODEL_OK && !check_parameters(&c->v, 1, c->msg, sizeof c->msg)) ms = MODEL_ERROR;
    fmi2Status s = report(c, "fmi2ExitInitializationMode", ms);
    if (s == fmi2OK) c->b.mode = ST_STEP;
#ifdef NATIVE_MODEL_EXCHANGE
    if (s == fmi2OK && c->me.is_me) me_exit_initialization(c);
#endif
    return s;
}

FMI2_Export fmi2Status fmi2Terminate(fmi2Component c_)
{
    CHECK(c, "fmi2Terminate", FMI2_MODE(ST_STEP) | FMI2_MODE(ST_STEP_FAILED));
    c->b.mode = ST_TERMINATED;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2Reset(fmi2Component c_)
{
    Instance *c = (Instance *)c_;
    if (!c) return fmi2Error;
    memset(c->model, 0, c->model_bytes);
    set_defaults(&c->v);
    c->b.mode = ST_INSTANTIATED;
    c->b.time = 0.0;
#ifdef NATIVE_MODEL_EXCHANGE
    c->me.event_mode = 0;
    c->me.stale = 1;
#endif
    return fmi2OK;
}

/* ------------------------------------------------------------------ values */
static const NativeVariable *variable(Instance *c, const char *fn, fmi2ValueReference vr, int type)
{
    static const char *const TYPES[] = {"Real", "Integer", "Boolean", "String"};
    if (vr >= N_VARS) {
        ERR(c, "%s: unknown value reference %u (this FMU has 0 .. %d)", fn, (unsigned)vr, N_VARS - 1);
        return NULL;
    }
    const NativeVariable *var = &VARIABLES[vr];
    if (var->type != type) {
        ERR(c, "%s: value reference %u is %s, a %s, not a %s", fn, (unsigned)vr, var->name, TYPES[var->type],
            TYPES[type]);
        return NULL;
    }
    return var;
}

static int settable(Instance *c, const char *fn, fmi2ValueReference vr, const NativeVariable *var)
{
    int ok;
    if (var->causality == C_INPUT) ok = 1;
    else if (var->causality == C_PARAMETER && var->variability == V_TUNABLE) ok = 1;
    else if (var->causality == C_PARAMETER && var->variability == V_FIXED)
        ok = c->b.mode == ST_INSTANTIATED || c->b.mode == ST_INIT;
    else ok = 0;
    if (!ok)
        ERR(c, "%s: %s (value reference %u) cannot be set in the %s state (%s)", fn, var->name, (unsigned)vr,
            FMI2_MODE_NAMES[c->b.mode],
            var->causality == C_PARAMETER ? "a fixed parameter: set it before fmi2ExitInitializationMode"
                                          : "only inputs and parameters can be set");
    return ok;
}

static fmi2Status prepare_get(Instance *c)
{
#ifdef NATIVE_MODEL_EXCHANGE
    if (c->me.is_me && c->b.mode != ST_INIT) return me_prepare_get(c);
#endif
#ifdef NATIVE_FEEDTHROUGH
    if (c->b.mode != ST_INIT) {
        model_feedthrough(&c->v, c->model, c->b.time);
        return fmi2OK;
    }
#endif
    if (c->b.mode != ST_INIT) return fmi2OK;
    c->msg[0] = 0;
    return report(c, "fmi2GetReal", model_initial_outputs(&c->v, c->model, c->b.time, c->msg, sizeof c->msg));
}

FMI2_Export fmi2Status fmi2GetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    CHECK(c, "fmi2GetReal", FMI2_CAN_GET);
    for (size_t i = 0; i < nvr; i++)
        if (!variable(c, "fmi2GetReal", vr[i], T_REAL)) return fmi2Error;
    fmi2Status s = prepare_get(c);
    if (s != fmi2OK) return s;
    for (size_t i = 0; i < nvr; i++) value[i] = c->v.r[vr[i]];
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetInteger(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    CHECK(c, "fmi2GetInteger", FMI2_CAN_GET);
    for (size_t i = 0; i < nvr; i++) {
        if (!variable(c, "fmi2GetInteger", vr[i], T_INTEGER)) return fmi2Error;
        value[i] = c->v.i[vr[i]];
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetBoolean(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    CHECK(c, "fmi2GetBoolean", FMI2_CAN_GET);
    for (size_t i = 0; i < nvr; i++) {
        if (!variable(c, "fmi2GetBoolean", vr[i], T_BOOLEAN)) return fmi2Error;
        value[i] = c->v.i[vr[i]] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetString(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    CHECK(c, "fmi2GetString", FMI2_CAN_GET);
    for (size_t i = 0; i < nvr; i++) {
        const NativeVariable *var = variable(c, "fmi2GetString", vr[i], T_STRING);
        if (!var) return fmi2Error;
        value[i] = c->v.s[var->string_index];
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    CHECK(c, "fmi2SetReal", FMI2_CAN_SET);
    for (size_t i = 0; i < nvr; i++) {
        const NativeVariable *var = variable(c, "fmi2SetReal", vr[i], T_REAL);
        if (!var || !settable(c, "fmi2SetReal", vr[i], var)) return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) c->v.r[vr[i]] = value[i];
#ifdef NATIVE_MODEL_EXCHANGE
    if (c->me.is_me) me_after_set_real(c, vr, nvr);
#endif
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetInteger(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Integer value[])
{
    CHECK(c, "fmi2SetInteger", FMI2_CAN_SET);
    for (size_t i = 0; i < nvr; i++) {
        const NativeVariable *var = variable(c, "fmi2SetInteger", vr[i], T_INTEGER);
        if (!var || !settable(c, "fmi2SetInteger", vr[i], var)) return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) c->v.i[vr[i]] = value[i];
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetBoolean(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Boolean value[])
{
    CHECK(c, "fmi2SetBoolean", FMI2_CAN_SET);
    for (size_t i = 0; i < nvr; i++) {
        const NativeVariable *var = variable(c, "fmi2SetBoolean", vr[i], T_BOOLEAN);
        if (!var || !settable(c, "fmi2SetBoolean", vr[i], var)) return fmi2Error;
    }
    for (size_t i = 0; i < nvr; i++) c->v.i[vr[i]] = value[i] ? 1 : 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetString(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                     const fmi2String value[])
{
    CHECK(c, "fmi2SetString", FMI2_CAN_SET);
    for (size_t i = 0; i < nvr; i++) {
        const NativeVariable *var = variable(c, "fmi2SetString", vr[i], T_STRING);
        if (!var || !settable(c, "fmi2SetString", vr[i], var)) return fmi2Error;
        if (!value[i] || strlen(value[i]) >= NATIVE_STRING_MAX) {
            ERR(c, "fmi2SetString: %s: the value must be a string of fewer than %d bytes", var->name,
                NATIVE_STRING_MAX);
            return fmi2Error;
        }
    }
    for (size_t i = 0; i < nvr; i++) snprintf(c->v.s[VARIABLES[vr[i]].string_index], NATIVE_STRING_MAX, "%s", value[i]);
    return fmi2OK;
}

/* ------------------------------------------------------------------ stepping */
FMI2_Export fmi2Status fmi2DoStep(fmi2Component c_, fmi2Real currentCommunicationPoint,
                                  fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    CHECK(c, "fmi2DoStep", FMI2_MODE(ST_STEP) | FMI2_MODE(ST_STEP_FAILED));
#ifdef NATIVE_MODEL_EXCHANGE
    if (c->me.is_me) {
        ERR(c, "fmi2DoStep: %s was instantiated for model exchange, which has no fmi2DoStep", c->b.name);
        return fmi2Error;
    }
#endif
    const double t = currentCommunicationPoint, h = communicationStepSize;
    if (!fmi2_step_arguments_ok(&c->b, t, h)) return fmi2Error;
    /* a refused step leaves no trace: keep a copy to restore */
    memcpy(&c->v_backup, &c->v, sizeof c->v);
    memcpy(c->model_backup, c->model, c->model_bytes);
    c->msg[0] = 0;
    ModelStatus ms = model_step(&c->v, c->model, t, h, c->msg, sizeof c->msg);
    if (ms == MODEL_OK) {
        c->b.time = t + h;
        c->b.mode = ST_STEP;
        return fmi2OK;
    }
    memcpy(&c->v, &c->v_backup, sizeof c->v);
    memcpy(c->model, c->model_backup, c->model_bytes);
    if (ms == MODEL_DISCARD) c->b.mode = ST_STEP_FAILED;
    return report(c, "fmi2DoStep", ms);
}

/* ------------------------------------------------------------------ FMU state (native_state.h) */
FMI2_Export fmi2Status fmi2GetFMUstate(fmi2Component c_, fmi2FMUstate *FMUstate)
{
    CHECK(c, "fmi2GetFMUstate", FMI2_CAN_STATE & ~FMI2_MODE(ST_ERROR));
    if (!FMUstate) { ERR(c, "fmi2GetFMUstate: FMUstate is NULL"); return fmi2Error; }
    NativeState *st = native_state_save((NativeState *)*FMUstate, (int)c->b.mode, STATE_FLAG(c), c->b.time, &c->v,
                                        c->model, c->model_bytes);
    if (!st) { ERR(c, "fmi2GetFMUstate: out of memory"); return fmi2Error; }
    *FMUstate = st;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetFMUstate(fmi2Component c_, fmi2FMUstate FMUstate)
{
    CHECK(c, "fmi2SetFMUstate", FMI2_CAN_STATE);
    const NativeState *st = (const NativeState *)FMUstate;
    char why[256];
    if (!native_state_valid(st, N_MODES, why, sizeof why)) { ERR(c, "fmi2SetFMUstate: %s", why); return fmi2Error; }
    c->b.mode = (Fmi2Mode)st->mode;
    c->b.time = st->time;
    STATE_FLAG_RESTORE(c, st->flag);
    native_state_restore(st, &c->v, c->model, c->model_bytes);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2FreeFMUstate(fmi2Component c_, fmi2FMUstate *FMUstate)
{
    Instance *c = (Instance *)c_;
    if (!c) return fmi2Error;
    if (FMUstate && *FMUstate) {
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializedFMUstateSize(fmi2Component c_, fmi2FMUstate FMUstate, size_t *size)
{
    CHECK(c, "fmi2SerializedFMUstateSize", FMI2_CAN_STATE);
    (void)FMUstate;
    if (!size) return fmi2Error;
    *size = native_serial_bytes(c->model_bytes);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SerializeFMUstate(fmi2Component c_, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                             size_t size)
{
    CHECK(c, "fmi2SerializeFMUstate", FMI2_CAN_STATE);
    const size_t need = native_serial_bytes(c->model_bytes);
    char why[256];
    if (!serializedState || size < need) {
        ERR(c, "fmi2SerializeFMUstate: need a buffer of %zu bytes (got %zu)", need, size);
        return fmi2Error;
    }
    if (!native_state_valid((const NativeState *)FMUstate, N_MODES, why, sizeof why)) {
        ERR(c, "fmi2SerializeFMUstate: %s", why);
        return fmi2Error;
    }
    native_serialize((const NativeState *)FMUstate, c->model_bytes, (unsigned char *)serializedState);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2DeSerializeFMUstate(fmi2Component c_, const fmi2Byte serializedState[], size_t size,
                                               fmi2FMUstate *FMUstate)
{
    CHECK(c, "fmi2DeSerializeFMUstate", FMI2_CAN_STATE);
    char why[512];
    if (!FMUstate) { ERR(c, "fmi2DeSerializeFMUstate: FMUstate is NULL"); return fmi2Error; }
    NativeState *st = native_deserialize((const unsigned char *)serializedState, size, c->model_bytes, N_MODES,
                                         (NativeState *)*FMUstate, why, sizeof why);
    if (!st) { ERR(c, "fmi2DeSerializeFMUstate: refused: %s", why); return fmi2Error; }
    *FMUstate = st;
    return fmi2OK;
}

#ifdef NATIVE_MODEL_EXCHANGE
#include "fmi2_native_me.c" /* the model-exchange functions */
#endif
