/*
 * plant_core.h - the nonlinear Stewart-platform plant in C: one communication step,
 * the state derivative, the outputs, the initial state and the home-pose mass matrix.
 *
 * The physics is not written here: it is the numpy model of fmus/plant/stewart_model,
 * traced with CasADi and generated as C by stewart_model/codegen.py
 * (stewart_plant_gen.c, a build artifact; `python -m stewart_model.codegen OUTDIR`).
 * This file and plant_core.c are the hand-written part: the integration of one
 * communication step exactly as the Python FMU's nonlinear mode does it
 * (StewartPlatform.step, stewart_model.integrate.rk4_step) and plain C entry points
 * around the generated functions. Compile plant_core.c with stewart_plant_gen.c,
 * with the folder of the generated headers on the include path, and link libm.
 *
 * Every function is reentrant (no global state, no allocation): work arrays live on
 * the stack. All arrays are double, C order.
 *
 * Vectors (fmus/INTERFACE.md, fmus/plant/README.md):
 *   X[12]       payload state: pose displacement from home [m, rad] (Cardan angles),
 *               then the twist [v, omega] (velocity of P's origin, angular velocity, in O)
 *   u[42]       the plant FMU's inputs in declaration order: leg.force[6],
 *               payload.wrench[6], base.pose[6], base.velocity[6], base.acceleration[6],
 *               base.jerk[6], base.snap[6]
 *   y[30]       its outputs: payload.pose[6], payload.velocity[6],
 *               payload.acceleration[6], leg.length[6], leg.velocity[6]
 *   params[81]  the platform parameters, stewart_model.parameter_table.PLATFORM_PARAMETERS
 *               flattened row-major (the FMU's parameter order)
 */
#ifndef STEWART_PLANT_CORE_H
#define STEWART_PLANT_CORE_H

#ifdef __cplusplus
extern "C" {
#endif

#if defined(_WIN32)
#define PLANT_CORE_API __declspec(dllexport)
#elif defined(__GNUC__)
#define PLANT_CORE_API __attribute__((visibility("default")))
#else
#define PLANT_CORE_API
#endif

#define PLANT_CORE_N_STATE 12
#define PLANT_CORE_N_INPUT 42
#define PLANT_CORE_N_OUTPUT 30
#define PLANT_CORE_N_PARAMS 81
/* version of this interface; bumped whenever a signature or a layout changes */
#define PLANT_CORE_ABI 1

typedef enum {
    PLANT_CORE_OK = 0,
    PLANT_CORE_DIVERGED = 1,     /* the new state is not finite, or the payload moved beyond
                                    sqrt(limit2) from home: X and y are left unchanged */
    PLANT_CORE_BAD_ARGUMENT = 2, /* substeps < 1, or h not finite */
    PLANT_CORE_EVAL_FAILED = 3   /* a generated function reported failure */
} PlantCoreStatus;

/* PLANT_CORE_ABI of the compiled library. */
PLANT_CORE_API int plant_core_abi(void);

/* Number of parameters the compiled code expects (PLANT_CORE_N_PARAMS). */
PLANT_CORE_API int plant_core_n_params(void);

/* The parameter layout the code was generated for: the scalar FMI names of
 * PLATFORM_PARAMETERS joined by ';' (a caller compares it with its own table). */
PLANT_CORE_API const char *plant_core_param_names(void);

/* One communication step of length h, as StewartPlatform.step in nonlinear mode:
 * `substeps` classical RK4 steps; the leg forces u[0:6] and the wrench u[6:12] held
 * constant, the base moving as the fourth-order Taylor polynomial of
 * (pose, velocity, acceleration, jerk, snap) = u[12:42] given at the step's start.
 * On success X holds the state at the step's end and y the outputs there (with the
 * base motion at t + h and the same held inputs). If the new state is not finite or
 * its position x^2 + y^2 + z^2 is not below limit2, returns PLANT_CORE_DIVERGED and
 * changes neither X nor y (pass limit2 = INFINITY to check finiteness only). */
PLANT_CORE_API int plant_core_step(double X[12], double y[30], const double u[42], const double params[81],
                                   double h, int substeps, double limit2);

/* State derivative Xdot = [v, theta_dot, v_dot, omega_dot] (Dynamics.derivative). */
PLANT_CORE_API int plant_core_derivative(const double X[12], const double base_pose[6], const double base_vel[6],
                                         const double base_acc[6], const double Fa[6], const double wrench[6],
                                         const double params[81], double Xdot[12]);

/* The outputs y at a state (Dynamics.outputs). */
PLANT_CORE_API int plant_core_outputs(const double X[12], const double base_pose[6], const double base_vel[6],
                                      const double base_acc[6], const double Fa[6], const double wrench[6],
                                      const double params[81], double y[30]);

/* Mass matrix M and leg-force map H_p at the home pose (payload and base at home),
 * both 6x6 row-major: B = M^-1 H_p is the controller's decoupling matrix
 * (stewart_ladrc.decoupling; scale the payload's mass and inertia in params first). */
PLANT_CORE_API int plant_core_home_mass_hp(const double params[81], double M[36], double Hp[36]);

/* State from the initial pose [m, rad] and pose rate [m/s, rad/s] (the FMU's
 * initial.pose, initial.velocity): X = [pose, rate[0:3], E(theta) rate[3:6]]. */
PLANT_CORE_API void plant_core_initial_state(const double pose[6], const double rate[6], double X[12]);

#ifdef __cplusplus
}
#endif

#endif
