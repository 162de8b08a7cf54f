/*
 * fmi3_host: a minimal FMI 3.0 co-simulation host in plain C (C99; libc, libdl).
 *
 * Runs one extracted FMU (a folder with binaries/<platform tuple>/MODEL_ID.so) with no
 * other runtime: no Python, no XML parser; what it would read from the model
 * description is given on the command line.
 *
 *     fmi3_host FMU_DIR PLATFORM MODEL_ID TOKEN STEP N_STEPS IN_VRS OUT_VR N_OUT
 *
 * IN_VRS: comma-separated value references of Float64 scalar inputs; before step k input
 * i (0-based) is set to ((k % 7) - 3) * 1e-5 * (i + 1) (exact in binary, so a Python
 * replay sets the same doubles). OUT_VR: one Float64 variable of N_OUT elements (an
 * array), read after each step. Prints "t_{k+1},out_1,...,out_N" with %.17g per step.
 * Calling sequence: fmi3InstantiateCoSimulation (no event mode, no early return),
 * fmi3EnterInitializationMode (start 0, no stop time), fmi3ExitInitializationMode,
 * then per step fmi3SetFloat64, fmi3DoStep(k * STEP, STEP), fmi3GetFloat64;
 * fmi3Terminate, fmi3FreeInstance. Exit status 0, or 1 with a message on stderr.
 *
 * Build: cc -O2 -std=c99 -Wall -Wextra -Werror -I<fmpy>/c-code fmi3_host.c -o fmi3_host -ldl
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    fprintf(stderr, "[%d] %s: %s\n", (int)status, category ? category : "", message ? message : "");
}

#define LOOKUP(type, name)                                                              \
    type *name = (type *)dlsym(lib, #name);                                             \
    if (!name) { fprintf(stderr, "fmi3_host: %s not found in the FMU\n", #name); return 1; }

#define OK(call)                                                                        \
    do {                                                                                \
        fmi3Status s_ = (call);                                                         \
        if (s_ > fmi3Warning) { fprintf(stderr, "fmi3_host: %s returned %d\n", #call, (int)s_); return 1; } \
    } while (0)

int main(int argc, char **argv)
{
    if (argc != 10) {
        fprintf(stderr, "usage: fmi3_host FMU_DIR PLATFORM MODEL_ID TOKEN STEP N_STEPS IN_VRS OUT_VR N_OUT\n");
        return 1;
    }
    const char *dir = argv[1], *platform = argv[2], *model = argv[3], *token = argv[4];
    const double h = strtod(argv[5], NULL);
    const long n_steps = strtol(argv[6], NULL, 10);
    fmi3ValueReference in_vr[64];
    size_t n_in = 0;
    for (char *p = strtok(argv[7], ","); p && n_in < 64; p = strtok(NULL, ",")) in_vr[n_in++] = (fmi3ValueReference)strtoul(p, NULL, 10);
    const fmi3ValueReference out_vr = (fmi3ValueReference)strtoul(argv[8], NULL, 10);
    const size_t n_out = (size_t)strtoul(argv[9], NULL, 10);

    char path[4096], resources[4096];
    snprintf(path, sizeof path, "%s/binaries/%s/%s.so", dir, platform, model);
    snprintf(resources, sizeof resources, "%s/resources/", dir);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) { fprintf(stderr, "fmi3_host: dlopen failed: %s\n", dlerror()); return 1; }
    LOOKUP(fmi3InstantiateCoSimulationTYPE, fmi3InstantiateCoSimulation)
    LOOKUP(fmi3EnterInitializationModeTYPE, fmi3EnterInitializationMode)
    LOOKUP(fmi3ExitInitializationModeTYPE, fmi3ExitInitializationMode)
    LOOKUP(fmi3SetFloat64TYPE, fmi3SetFloat64)
    LOOKUP(fmi3GetFloat64TYPE, fmi3GetFloat64)
    LOOKUP(fmi3DoStepTYPE, fmi3DoStep)
    LOOKUP(fmi3TerminateTYPE, fmi3Terminate)
    LOOKUP(fmi3FreeInstanceTYPE, fmi3FreeInstance)

    fmi3Instance c = fmi3InstantiateCoSimulation("host", token, resources, fmi3False, fmi3True, fmi3False, fmi3False,
                                                 NULL, 0, NULL, logger, NULL);
    if (!c) { fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation failed\n"); return 1; }
    OK(fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0));
    OK(fmi3ExitInitializationMode(c));
    double in[64], *out = calloc(n_out ? n_out : 1, sizeof *out);
    for (long k = 0; k < n_steps; k++) {
        for (size_t i = 0; i < n_in; i++) in[i] = (double)((k % 7) - 3) * 1e-5 * (double)(i + 1);
        if (n_in) OK(fmi3SetFloat64(c, in_vr, n_in, in, n_in));
        fmi3Boolean event = fmi3False, stop = fmi3False, early = fmi3False;
        fmi3Float64 last = 0.0;
        OK(fmi3DoStep(c, (double)k * h, h, fmi3True, &event, &stop, &early, &last));
        OK(fmi3GetFloat64(c, &out_vr, 1, out, n_out));
        printf("%.17g", (double)(k + 1) * h);
        for (size_t i = 0; i < n_out; i++) printf(",%.17g", out[i]);
        printf("\n");
    }
    OK(fmi3Terminate(c));
    fmi3FreeInstance(c);
    free(out);
    return 0;
}
