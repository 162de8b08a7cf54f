/*
 * ladrc_core.h - the discrete six-channel LADRC law of stewart-cosim in plain C99.
 *
 * The same law as the Python reference fmus/controller/stewart_ladrc/law.py
 * (LADRCParams, MimoLADRC, validate_B) together with what one doStep of the FMU
 * adapter fmus/controller/LADRC.py does (checks before anything changes, pending
 * retune, the `active` switch), with the adapter's refusal messages word for word.
 * No FMI and no Python here: an FMU binary (or any C program) calls these
 * functions. Equations: fmus/controller/README.md.
 *
 * The whole controller lives in one plain struct, `ladrc_core`: fixed arrays, no
 * pointers, so it can be copied with memcpy (FMU state save/restore, serialisation
 * as bytes on the same build). Callers that do not want to see its fields use
 * ladrc_size() and treat it as an opaque block of memory aligned for double.
 *
 * Usage (what the FMU does):
 *
 *   ladrc_core c;  char msg[LADRC_MSG_SIZE];
 *   initialisation: ladrc_configure(&c, w_o, w_c, xi, b0, u_max, h, "current", "pole-mapped",
 *                                   active, B, msg, sizeof msg)
 *                   ladrc_initialize(&c, y0, r, u, u_cmd, z1, z2, z3, msg, sizeof msg)
 *                   (non-zero: refuse, fmi2Error, msg names the parameter, value and range)
 *   a tunable set:  ladrc_set_tuning(&c, w_o, w_c, xi, b0, u_max)   (validated by the next step)
 *   each doStep:    ladrc_step(&c, t, step_size, y, r, u, u_cmd, z1, z2, z3, msg, sizeof msg)
 *                   (non-zero: fmi2Discard; the struct and the outputs are unchanged)
 *
 * In initialization mode the FMU recomputes its outputs on every fmi2GetReal
 * (LADRC.update_initial_outputs): call ladrc_configure and ladrc_initialize again.
 *
 * Messages are written NUL-terminated into msg (msg_size bytes, truncated if
 * longer; msg may be NULL when msg_size is 0). Numbers in them are formatted as
 * Python formats them (repr for values, '.6g' for times), independently of the C
 * locale. A refusal's text is the adapter's; parameters are named as the FMU names
 * them (the law's h is sample_period; the inputs payload.pose[i] and reference[i]).
 *
 * Deliberate differences from the Python adapter (in cases it does not get right):
 * - a NaN communication step is refused (the adapter's abs(h - h0) > 1e-9 h0 lets it pass);
 * - the divergence check tests z and u element by element, and a refused step leaves the
 *   state as it was (the adapter tests only u @ u, which the clip keeps finite while z is
 *   already infinite, so it refuses one step later, after the law has stored the
 *   non-finite state; and u @ u overflows for finite forces when u_max > ~1e153).
 */
#ifndef STEWART_LADRC_CORE_H
#define STEWART_LADRC_CORE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#ifndef LADRC_API
#if defined(__GNUC__) && !defined(_WIN32)
#define LADRC_API __attribute__((visibility("default")))
#else
#define LADRC_API
#endif
#endif

/** Task-space channels (payload pose x, y, z, phi, theta, psi) and legs. */
#define LADRC_N 6
/** Length of the flat state of ladrc_get_state (as MimoLADRC.get_state). */
#define LADRC_STATE_SIZE 42
/** A message buffer that holds every message in full (B's refusal lists its 36 entries). */
#define LADRC_MSG_SIZE 2048
/** Value of ladrc_core.layout: changes whenever the struct's layout does. */
#define LADRC_LAYOUT 0x4c410001

/** Observer forms (LADRCParams.observer). */
enum ladrc_observer {
    LADRC_OBSERVER_CURRENT = 0,    /* "current": discrete ESO, current estimator */
    LADRC_OBSERVER_PREDICTIVE = 1, /* "predictive": discrete ESO, predictive estimator */
    LADRC_OBSERVER_EULER = 2       /* "euler": forward Euler of the continuous LESO */
};

/** PD gain designs (LADRCParams.gains). */
enum ladrc_gains {
    LADRC_GAINS_POLE_MAPPED = 0, /* "pole-mapped" */
    LADRC_GAINS_CONTINUOUS = 1   /* "continuous": kp = w_c^2, kd = 2 xi w_c */
};

/** Return codes. 1-9: refusals of a configuration (the FMU: fmi2Error); 10: a
 * communication step that is not a whole multiple of h (the FMU: fmi2Error, it would not
 * work on a retry); 11-19: refused steps (fmi2Discard). After any refused step nothing has
 * changed. */
enum ladrc_status {
    LADRC_OK = 0,
    LADRC_BAD_PARAMETER = 1,     /* a tuning value, h, observer or gains out of range */
    LADRC_BAD_B = 2,             /* B not finite or not invertible (condition number >= 1e12) */
    LADRC_BAD_INITIAL_INPUT = 3, /* a non-finite y0 or r in ladrc_initialize */
    LADRC_NOT_READY = 4,         /* not configured, or stepped before ladrc_initialize/ladrc_set_state */
    LADRC_ERROR_STEP_SIZE = 10,   /* communication step not n h, n >= 1 (relative 1e-9) */
    LADRC_DISCARD_INPUT = 11,     /* a non-finite y or r */
    LADRC_DISCARD_RETUNE = 12,    /* the pending tuning is out of range (it stays pending) */
    LADRC_DISCARD_DIVERGED = 13   /* the observer state or the force would no longer be finite */
};

/** The tuning and everything derived from it (one set: the six channels share it). */
typedef struct ladrc_design {
    double omega_o, omega_c, xi, b0, u_max; /* the tuning in effect */
    double Phi[3][3];                       /* observer transition (ZOH model, or I + A h for euler) */
    double Gamma[3];                        /* observer input vector */
    double L[3];                            /* observer gain (Lc, Lp, or h L of eq. 22) */
    double kp, kd;                          /* PD gains */
    /* One product gives the new z and U_cmd of each channel j from
     * S_j = [z1 z2 z3 U y r]_j: rows 0-2 the new z (the r column is 0), row 3 U_cmd
     * (MimoLADRC._M). */
    double M[4][6];
} ladrc_design;

/** The whole controller. Plain data: copy it with memcpy to save and restore it. */
typedef struct ladrc_core {
    double h;             /* sample period [s] */
    double B[6][6];       /* decoupling matrix, row-major: U = B u (eq. 36) */
    double B_inv[6][6];   /* its inverse (LU with partial pivoting): u_cmd = B_inv U_cmd */
    ladrc_design d;       /* the tuning in effect */
    double pending[5];    /* tuning set by ladrc_set_tuning, applied by the next step */
    /* the dynamic state, as MimoLADRC.get_state: */
    double z[3][6];       /* observer state: rows z1, z2, z3; columns channels */
    double U[6];          /* virtual control of the applied force, B u (the observer's input) */
    double y[6];          /* the last measurement */
    double u_cmd[6];      /* unsaturated command B^-1 U_cmd [N] */
    double u[6];          /* applied force, clipped to +-u_max [N] */
    int32_t observer;     /* enum ladrc_observer */
    int32_t gains;        /* enum ladrc_gains */
    int32_t active;       /* 0: zero force and command, the observer does not run */
    int32_t configured;   /* ladrc_configure succeeded */
    int32_t initialized;  /* ladrc_initialize or ladrc_set_state was called */
    int32_t has_pending;  /* pending holds a tuning for the next step */
    int32_t layout;       /* LADRC_LAYOUT once configured */
    int32_t reserved;
} ladrc_core;

/** sizeof(ladrc_core), for callers that keep it as opaque memory (align it for double). */
LADRC_API size_t ladrc_size(void);

/** Check a tuning (LADRCParams) in Python's order: omega_o, omega_c, xi, b0, u_max, h
 * (named sample_period, as the FMU adapter names it), observer, gains. */
LADRC_API int ladrc_validate_params(double omega_o, double omega_c, double xi, double b0, double u_max, double h,
                                    const char *observer, const char *gains, char *msg, size_t msg_size);

/** Check a decoupling matrix (validate_B): every entry finite, 2-norm condition number
 * below 1e12 (refused when sigma_min <= sigma_max / 1e12), as numpy's SVD decides it.
 * B is row-major. */
LADRC_API int ladrc_validate_B(const double B[36], char *msg, size_t msg_size);

/** Validate the parameters, then B (the adapter's order), and set up the law
 * (MimoLADRC(params, B)). Clears the state and any pending tuning; the controller must
 * then be initialised. On a refusal *c is left as it was. */
LADRC_API int ladrc_configure(ladrc_core *c, double omega_o, double omega_c, double xi, double b0, double u_max,
                              double h, const char *observer, const char *gains, int active, const double B[36],
                              char *msg, size_t msg_size);

/** Start from the measurement y0 (MimoLADRC.initialize, and the adapter's initial
 * outputs): z = [y0, 0, 0] per channel, u = clip(B^-1 kp (r - y0) / b0). Writes the
 * outputs the FMU publishes (u and u_cmd are 0 when inactive); any output pointer may
 * be NULL. Refuses a non-finite y0 or r (naming payload.pose[i] or reference[i]). */
LADRC_API int ladrc_initialize(ladrc_core *c, const double y0[6], const double r[6], double u[6], double u_cmd[6],
                               double z1[6], double z2[6], double z3[6], char *msg, size_t msg_size);

/** Record a new tuning (the FMU: a tunable parameter was set). Not checked here: the
 * next ladrc_step validates it after the inputs and applies it, or refuses the step. */
LADRC_API void ladrc_set_tuning(ladrc_core *c, double omega_o, double omega_c, double xi, double b0, double u_max);

/** Change the tuning now (MimoLADRC.set_params): the observer state and the last
 * outputs are kept. Does not touch a pending tuning. */
LADRC_API int ladrc_retune(ladrc_core *c, double omega_o, double omega_c, double xi, double b0, double u_max,
                           char *msg, size_t msg_size);

/** One communication step from t (the adapter's doStep): checks step_size against h
 * and the inputs, applies a pending tuning, then (if active) folds y and the force last
 * applied into the observer and computes the force to hold over the next step. Writes
 * the outputs as the FMU publishes them (u, u_cmd 0 when inactive, z as it stands);
 * any output pointer may be NULL. On a refusal the struct is unchanged (byte for byte) and
 * no output is written; the step may be repeated. */
LADRC_API int ladrc_step(ladrc_core *c, double t, double step_size, const double y[6], const double r[6],
                         double u[6], double u_cmd[6], double z1[6], double z2[6], double z3[6], char *msg,
                         size_t msg_size);

/** The current outputs as the FMU publishes them (e.g. after a state restore). */
LADRC_API void ladrc_outputs(const ladrc_core *c, double u[6], double u_cmd[6], double z1[6], double z2[6],
                             double z3[6]);

/** The dynamic state as MimoLADRC.get_state lays it out: z (z1 of channels 1-6, z2,
 * z3), U, y, u_cmd, u. */
LADRC_API void ladrc_get_state(const ladrc_core *c, double state[LADRC_STATE_SIZE]);

/** Restore a state of ladrc_get_state (or of MimoLADRC.get_state) into a configured
 * controller; it counts as initialised. */
LADRC_API int ladrc_set_state(ladrc_core *c, const double state[LADRC_STATE_SIZE]);

/** Python's repr of a double ("0.0005", "1e-05", "nan", "-inf"), NUL-terminated;
 * returns its length. 32 bytes always suffice. */
LADRC_API int ladrc_repr(double x, char *buf, size_t size);

#ifdef __cplusplus
}
#endif

#endif /* STEWART_LADRC_CORE_H */
