/*
 * native_model.h - the contract between the FMI 2.0 layer of the native FMUs
 * (fmi2_native.c) and a model (plant_model.c, ladrc_model.c).
 *
 * The variables are those of the Python FMU of the same component (same names, value
 * references, units and start values): `stewart-cosim build` writes them into
 * <model>_vars.h from that FMU's model description (cosim/native_fmus.py). Every
 * value lives in the instance's Values, indexed by value reference; a model reads its
 * parameters and inputs there and writes its outputs there. A model's own state
 * follows in its Model struct. Both are plain data (no pointers): the layer copies
 * them with memcpy to save, restore and serialize FMU states, and to leave a refused
 * step without a trace.
 */
#ifndef STEWART_NATIVE_MODEL_H
#define STEWART_NATIVE_MODEL_H

#include <stddef.h>

enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING };
enum { C_PARAMETER, C_CALCULATED, C_INPUT, C_OUTPUT, C_LOCAL };
enum { V_CONSTANT, V_FIXED, V_TUNABLE, V_DISCRETE, V_CONTINUOUS };

#define NATIVE_STRING_MAX 64 /* bytes of a String value, terminator included */

typedef struct {
    const char *name;
    int type, causality, variability;
    int string_index; /* T_STRING: index into Values.s */
    double start;     /* Real, Integer, Boolean start */
    const char *start_string;
    double min, max;  /* Real bounds from the model description (-inf, +inf when none) */
} NativeVariable;

/* A model implements (Values is defined in native_vars.h; `model` is its own plain-data
 * state, model_size() bytes, zeroed at instantiation and reset; msg is a buffer of n bytes
 * for the message of a refusal):
 *
 *   size_t model_size(void);
 *   ModelStatus model_initial_outputs(Values *v, void *model, double start_time, char *msg, size_t n);
 *       in initialization mode, before an output is read: the outputs from the
 *       parameters and inputs as they are now, at the start time (fmi2SetupExperiment)
 *   ModelStatus model_initialize(Values *v, void *model, double start_time, char *msg, size_t n);
 *       fmi2ExitInitializationMode: check the parameters (the layer has checked that
 *       every Real parameter is finite, and checks their min/max afterwards), set up
 *       the state and the outputs; MODEL_ERROR refuses with msg
 *   ModelStatus model_step(Values *v, void *model, double t, double h, char *msg, size_t n);
 *       one communication step; MODEL_DISCARD refuses it (the layer restores the
 *       values and the state as they were before the call)
 *
 *   ModelStatus model_check_parameters(const Values *v, char *msg, size_t n);
 *       only in a layer compiled with NATIVE_PARAMETER_CHECK: fmi2ExitInitializationMode's
 *       (fmi3ExitInitializationMode's) first check, before the layer's own, for a model that
 *       refuses parameters as its Python twin does (the plant: the same verdicts, the same
 *       messages); MODEL_ERROR refuses with msg
 *
 * The layer sets the start values of every variable from the table. */

/* What a model function reports; the layer logs `message` and returns the status. */
typedef enum { MODEL_OK = 0, MODEL_DISCARD = 2, MODEL_ERROR = 3 } ModelStatus;

#endif
