/*
 * fmi2_native_me.h - what the FMI 2.0 model-exchange part of the native layer adds to
 * fmi2_native.c when that file is compiled with NATIVE_MODEL_EXCHANGE defined (the
 * native plant's model-exchange FMU, StewartPlatformNativeME). Without the macro every
 * hook below is empty and fmi2_native.c is the co-simulation layer alone.
 *
 * A model that offers model exchange implements, besides native_model.h's functions
 * (model_size, model_initial_outputs, model_initialize; model_step is not called):
 *
 *   int model_me_nx(void), model_me_nz(void);      continuous states, event indicators
 *   void model_me_start(Values *v, void *model, double t);
 *       after fmi2ExitInitializationMode: the state is set up (model_initialize ran)
 *   void model_me_inputs_set(Values *v, void *model, double t, const fmi2ValueReference vr[], size_t n);
 *       fmi2SetReal of inputs at the FMU's time t (the plant starts its base-motion hold there)
 *   void model_me_get_states(const Values *v, const void *model, double x[]);
 *   void model_me_set_states(Values *v, void *model, const double x[]);
 *   void model_me_nominals(const Values *v, double x_nominal[]);
 *   ModelStatus model_me_derivatives(Values *v, void *model, double t, double dx[], char *msg, size_t n);
 *   ModelStatus model_me_outputs(Values *v, void *model, double t, char *msg, size_t n);
 *       outputs (and the state and derivative variables) at time t and the current state
 *   ModelStatus model_me_indicators(Values *v, void *model, double t, double z[], char *msg, size_t n);
 *   ModelStatus model_me_event(Values *v, void *model, double t, fmi2EventInfo *info, char *msg, size_t n);
 *       one fmi2NewDiscreteStates (info zeroed by the layer except nextEventTime)
 *   int model_me_step_event(Values *v, void *model, double t);   fmi2CompletedIntegratorStep
 */
#ifndef STEWART_FMI2_NATIVE_ME_H
#define STEWART_FMI2_NATIVE_ME_H

#ifdef NATIVE_MODEL_EXCHANGE
typedef struct {
    int is_me;        /* instantiated as model exchange */
    int event_mode;   /* 1: event mode, 0: continuous-time mode (after initialization) */
    int stale;        /* outputs not computed for the current time, state and inputs */
} MeState;
#define ME_FIELDS MeState me;
#define ME_ACCEPTS(type) ((type) == fmi2ModelExchange)
#else
#define ME_FIELDS
#define ME_ACCEPTS(type) 0
#endif

#endif
