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
 * Every function is reentrant (no global state): work arrays live on the stack, but
 * for plant_core_discretize's (about 220 kB, from malloc). All arrays are double,
 * C order. Nothing here calls BLAS or depends on the CPU's vector units: the sums run
 * in the order the loops are written (compile without -ffast-math; the build adds
 * -ffp-contract=off), so a library gives the same doubles in every host and process.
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
/* the continuous linear model's inputs (stewart_model.linearize): leg forces, wrench,
 * base pose, velocity and acceleration; the discrete plant's are the 42 of u above */
#define PLANT_CORE_N_LIN_INPUT 30
/* the discrete linear plant [x'; y'] = W [x; u; 1]: 42 rows, 55 columns */
#define PLANT_CORE_W_ROWS (PLANT_CORE_N_STATE + PLANT_CORE_N_OUTPUT)
#define PLANT_CORE_W_COLS (PLANT_CORE_N_STATE + PLANT_CORE_N_INPUT + 1)
/* version of this interface; bumped whenever a signature or a layout changes */
#define PLANT_CORE_ABI 2

typedef enum {
    PLANT_CORE_OK = 0,
    PLANT_CORE_DIVERGED = 1,     /* the new state is not finite, or the payload moved beyond
                                    sqrt(limit2) from home: X and y are left unchanged */
    PLANT_CORE_BAD_ARGUMENT = 2, /* substeps < 1, or h not finite */
    PLANT_CORE_EVAL_FAILED = 3,  /* a generated function reported failure */
    PLANT_CORE_NO_EQUILIBRIUM = 4, /* Newton's method found no static equilibrium */
    PLANT_CORE_SINGULAR = 5,     /* a matrix to be solved with is singular, or not finite */
    PLANT_CORE_NO_MEMORY = 6     /* malloc failed */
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

/* The controller's decoupling matrix B = M^-1 H_p at home (stewart_ladrc.decoupling),
 * 6x6 row-major, by Gaussian elimination with partial pivoting. PLANT_CORE_SINGULAR
 * when M is singular or not finite. */
PLANT_CORE_API int plant_core_home_decoupling(const double params[81], double B[36]);

/* ------------------------------------------------------------------ the linear mode
 * The plant linearised about its static equilibrium and discretised exactly over the
 * communication step (stewart_model.linearize: equilibrium, linearize,
 * DiscreteLinearPlant), here without BLAS or LAPACK: Jacobians by forward-mode
 * automatic differentiation of the generated dynamics (numpy: the complex step),
 * Gaussian elimination with partial pivoting, and the matrix exponential by Pade
 * approximation of degree 13 with scaling and squaring (Higham 2005; scipy picks the
 * degree and the scaling by norm estimates, Al-Mohy & Higham 2009). The results agree
 * with numpy's to rounding, and are the same doubles in every process. */

/* Static equilibrium with the base at home and at rest, no force (equilibrium()):
 * Newton's method on the six twist rates from X = 0, stopped when the largest is
 * below 1e-13 (times the largest gravity component, if above 1) or the update has
 * reached 1e-15; at most 50 iterations. X[6:12] (the twist) is 0. On
 * PLANT_CORE_NO_EQUILIBRIUM the last residual is in *residual (may be NULL). */
PLANT_CORE_API int plant_core_equilibrium(const double params[81], double X[12], double *residual);

/* x_dot = f0 + A dx + B du, y = y0 + C dx + D du about (X0, u0) (linearize()): A 12x12,
 * B 12x30, C 30x12, D 30x30, row-major; u0 in the continuous model's input order. */
PLANT_CORE_API int plant_core_linearize(const double X0[12], const double u0[30], const double params[81],
                                        double A[144], double B[360], double C[360], double D[900], double f0[12],
                                        double y0[30]);

/* W (42x55, row-major) of DiscreteLinearPlant(lin, h): forces and wrench held over the
 * step, the base moving as the Taylor polynomial of pose .. snap, the affine term f0;
 * [x_{k+1} - x0; y_{k+1}] = W [x_k - x0; u_k; 1] with u the 42 inputs. Allocates its
 * work arrays (PLANT_CORE_NO_MEMORY); PLANT_CORE_SINGULAR if the exponential cannot be
 * formed (h or the model not finite). */
PLANT_CORE_API int plant_core_discretize(const double A[144], const double B[360], const double C[360],
                                         const double D[900], const double f0[12], const double y0[30], double h,
                                         double W[2310]);

/* The matrix exponential of the n x n row-major matrix M into E (Pade 13, scaling and
 * squaring). PLANT_CORE_SINGULAR for a non-finite M; PLANT_CORE_NO_MEMORY. */
PLANT_CORE_API int plant_core_expm(int n, const double *M, double *E);

/* One step of the linear mode (StewartPlatform.step): r = W xin, r = [x_{k+1}; y]
 * (42), xin = [x_k; u; 1] (55). If the new position's squared norm is not below limit2
 * (or not a number), returns PLANT_CORE_DIVERGED and changes nothing; else writes r and
 * copies x_{k+1} into xin[0:12]. */
PLANT_CORE_API int plant_core_linear_step(const double W[2310], double xin[55], double r[42], double limit2);

/* The linear model's outputs y = (y0 + C dx) + D u (the plant's initial outputs). */
PLANT_CORE_API void plant_core_linear_outputs(const double C[360], const double D[900], const double y0[30],
                                              const double dx[12], const double u[30], double y[30]);

#ifdef __cplusplus
}
#endif

#endif
