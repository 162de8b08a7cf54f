/*
 * fmi2_native_me.c - the FMI 2.0 model-exchange functions of the native layer.
 *
 * Not compiled on its own: fmi2_native.c includes it at its end when compiled with
 * NATIVE_MODEL_EXCHANGE (fmi2_native_me.h), so that one layer serves both interface
 * kinds with the same variables, value access rules, FMU states and messages. The model
 * provides the model_me_* functions of fmi2_native_me.h.
 *
 * Modes after fmi2ExitInitializationMode (the base's ST_STEP): event mode, then
 * continuous-time mode after fmi2EnterContinuousTimeMode; fmi2EnterEventMode goes back.
 * fmi2SetTime and fmi2SetContinuousStates are refused in event mode only where FMI 2.0
 * says so (fmi2SetContinuousStates: continuous-time mode; fmi2SetTime: event and
 * continuous-time mode); fmi2NewDiscreteStates in event mode only;
 * fmi2CompletedIntegratorStep in continuous-time mode only.
 */

int model_me_nx(void);
int model_me_nz(void);
void model_me_start(Values *v, void *model, double t);
void model_me_inputs_set(Values *v, void *model, double t, const fmi2ValueReference vr[], size_t n);
void model_me_get_states(const Values *v, const void *model, double x[]);
void model_me_set_states(Values *v, void *model, const double x[]);
void model_me_nominals(const Values *v, double x_nominal[]);
ModelStatus model_me_derivatives(Values *v, void *model, double t, double dx[], char *msg, size_t n);
ModelStatus model_me_outputs(Values *v, void *model, double t, char *msg, size_t n);
ModelStatus model_me_indicators(Values *v, void *model, double t, double z[], char *msg, size_t n);
ModelStatus model_me_event(Values *v, void *model, double t, fmi2EventInfo *info, char *msg, size_t n);
int model_me_step_event(Values *v, void *model, double t);

static void me_exit_initialization(Instance *c)
{
    c->me.event_mode = 1; /* FMI 2.0: fmi2ExitInitializationMode enters event mode */
    c->me.stale = 1;
    model_me_start(&c->v, c->model, c->b.time);
}

static fmi2Status me_prepare_get(Instance *c)
{
    if (!c->me.stale || c->b.mode != ST_STEP) return fmi2OK;
    c->msg[0] = 0;
    fmi2Status s = report(c, "fmi2GetReal", model_me_outputs(&c->v, c->model, c->b.time, c->msg, sizeof c->msg));
    if (s == fmi2OK) c->me.stale = 0;
    return s;
}

static void me_after_set_real(Instance *c, const fmi2ValueReference vr[], size_t nvr)
{
    model_me_inputs_set(&c->v, c->model, c->b.time, vr, nvr);
    c->me.stale = 1;
}

/* the instance of a model-exchange call in its allowed mode (event / continuous-time / either) */
enum { ME_EVENT = 1, ME_CONT = 2, ME_ANY = 3 };

static Instance *me_instance(fmi2Component c_, const char *fn, int modes)
{
    Instance *c = (Instance *)c_;
    if (!c) return NULL;
    if (!c->me.is_me) {
        ERR(c, "%s: %s was instantiated for co-simulation; %s is a model-exchange function", fn, c->b.name, fn);
        return NULL;
    }
    if (c->b.mode != ST_STEP) {
        fmi2_allowed(&c->b, fn, 0u); /* the message naming the state */
        return NULL;
    }
    const int here = c->me.event_mode ? ME_EVENT : ME_CONT;
    if (!(modes & here)) {
        ERR(c, "%s is not allowed in %s mode (FMI 2.0 allows it in %s mode only)", fn,
            c->me.event_mode ? "event" : "continuous-time", modes == ME_EVENT ? "event" : "continuous-time");
        return NULL;
    }
    return c;
}

FMI2_Export fmi2Status fmi2EnterEventMode(fmi2Component c_)
{
    Instance *c = me_instance(c_, "fmi2EnterEventMode", ME_ANY);
    if (!c) return fmi2Error;
    c->me.event_mode = 1;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2NewDiscreteStates(fmi2Component c_, fmi2EventInfo *info)
{
    Instance *c = me_instance(c_, "fmi2NewDiscreteStates", ME_EVENT);
    if (!c) return fmi2Error;
    if (!info) { ERR(c, "fmi2NewDiscreteStates: eventInfo is NULL"); return fmi2Error; }
    memset(info, 0, sizeof *info);
    c->msg[0] = 0;
    fmi2Status s = report(c, "fmi2NewDiscreteStates",
                          model_me_event(&c->v, c->model, c->b.time, info, c->msg, sizeof c->msg));
    c->me.stale = 1;
    return s;
}

FMI2_Export fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c_)
{
    Instance *c = me_instance(c_, "fmi2EnterContinuousTimeMode", ME_EVENT);
    if (!c) return fmi2Error;
    c->me.event_mode = 0;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2CompletedIntegratorStep(fmi2Component c_, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                                   fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    Instance *c = me_instance(c_, "fmi2CompletedIntegratorStep", ME_CONT);
    if (!c) return fmi2Error;
    if (!enterEventMode || !terminateSimulation) {
        ERR(c, "fmi2CompletedIntegratorStep: enterEventMode and terminateSimulation must not be NULL");
        return fmi2Error;
    }
    *enterEventMode = model_me_step_event(&c->v, c->model, c->b.time) ? fmi2True : fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetTime(fmi2Component c_, fmi2Real time)
{
    Instance *c = (Instance *)c_;
    if (!c) return fmi2Error;
    if (!c->me.is_me) {
        ERR(c, "fmi2SetTime: %s was instantiated for co-simulation; fmi2SetTime is a model-exchange function",
            c->b.name);
        return fmi2Error;
    }
    if (!fmi2_allowed(&c->b, "fmi2SetTime", FMI2_MODE(ST_INSTANTIATED) | FMI2_MODE(ST_INIT) | FMI2_MODE(ST_STEP)))
        return fmi2Error;
    if (!isfinite(time)) { ERR(c, "fmi2SetTime: time = %g is not finite", time); return fmi2Error; }
    c->b.time = time;
    c->me.stale = 1;
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2SetContinuousStates(fmi2Component c_, const fmi2Real x[], size_t nx)
{
    Instance *c = me_instance(c_, "fmi2SetContinuousStates", ME_CONT);
    if (!c) return fmi2Error;
    if (nx != (size_t)model_me_nx() || (nx && !x)) {
        ERR(c, "fmi2SetContinuousStates: nx = %zu, but %s has %d continuous states", nx, MODEL_IDENTIFIER_STR,
            model_me_nx());
        return fmi2Error;
    }
    model_me_set_states(&c->v, c->model, x);
    c->me.stale = 1;
    return fmi2OK;
}

static Instance *me_values_instance(fmi2Component c_, const char *fn)
{
    /* the getters of states, derivatives and indicators: after initialization in either mode,
     * and in initialization mode (the initial values) */
    Instance *c = (Instance *)c_;
    if (!c) return NULL;
    if (!c->me.is_me) {
        ERR(c, "%s: %s was instantiated for co-simulation; %s is a model-exchange function", fn, c->b.name, fn);
        return NULL;
    }
    if (!fmi2_allowed(&c->b, fn, FMI2_MODE(ST_INIT) | FMI2_MODE(ST_STEP) | FMI2_MODE(ST_TERMINATED) |
                                     FMI2_MODE(ST_ERROR)))
        return NULL;
    return c;
}

static int me_count_ok(Instance *c, const char *fn, size_t n, int expected, const void *p)
{
    if (n == (size_t)expected && (n == 0 || p)) return 1;
    ERR(c, "%s: asked for %zu values, but %s has %d", fn, n, MODEL_IDENTIFIER_STR, expected);
    return 0;
}

FMI2_Export fmi2Status fmi2GetContinuousStates(fmi2Component c_, fmi2Real x[], size_t nx)
{
    Instance *c = me_values_instance(c_, "fmi2GetContinuousStates");
    if (!c || !me_count_ok(c, "fmi2GetContinuousStates", nx, model_me_nx(), x)) return fmi2Error;
    if (c->b.mode == ST_INIT) {
        ERR(c, "fmi2GetContinuousStates: the state is set up by fmi2ExitInitializationMode; call it after that");
        return fmi2Error;
    }
    model_me_get_states(&c->v, c->model, x);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c_, fmi2Real x_nominal[], size_t nx)
{
    Instance *c = me_values_instance(c_, "fmi2GetNominalsOfContinuousStates");
    if (!c) {
        Instance *i = (Instance *)c_;
        if (!i || !i->me.is_me || i->b.mode != ST_INSTANTIATED) return fmi2Error;
        c = i; /* also allowed right after fmi2Instantiate */
    }
    if (!me_count_ok(c, "fmi2GetNominalsOfContinuousStates", nx, model_me_nx(), x_nominal)) return fmi2Error;
    model_me_nominals(&c->v, x_nominal);
    return fmi2OK;
}

FMI2_Export fmi2Status fmi2GetDerivatives(fmi2Component c_, fmi2Real dx[], size_t nx)
{
    Instance *c = me_values_instance(c_, "fmi2GetDerivatives");
    if (!c || !me_count_ok(c, "fmi2GetDerivatives", nx, model_me_nx(), dx)) return fmi2Error;
    if (c->b.mode == ST_INIT) {
        ERR(c, "fmi2GetDerivatives: the derivatives are available after fmi2ExitInitializationMode");
        return fmi2Error;
    }
    c->msg[0] = 0;
    ModelStatus ms = model_me_derivatives(&c->v, c->model, c->b.time, dx, c->msg, sizeof c->msg);
    if (ms == MODEL_DISCARD) { /* the state or an input is out of the model's domain; nothing changed */
        fmi2_log(&c->b, fmi2Discard, "logStatusDiscard", "fmi2GetDerivatives: %s", c->msg);
        return fmi2Discard;
    }
    return report(c, "fmi2GetDerivatives", ms);
}

FMI2_Export fmi2Status fmi2GetEventIndicators(fmi2Component c_, fmi2Real z[], size_t nz)
{
    Instance *c = me_values_instance(c_, "fmi2GetEventIndicators");
    if (!c || !me_count_ok(c, "fmi2GetEventIndicators", nz, model_me_nz(), z)) return fmi2Error;
    if (nz == 0) return fmi2OK;
    c->msg[0] = 0;
    return report(c, "fmi2GetEventIndicators",
                  model_me_indicators(&c->v, c->model, c->b.time, z, c->msg, sizeof c->msg));
}
