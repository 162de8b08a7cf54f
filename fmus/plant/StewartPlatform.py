"""pythonfmu slave of the Stewart isolation platform (FMI 2.0 co-simulation).

A thin adapter: it declares the variables of ``fmus/INTERFACE.md`` and calls the
physics in :mod:`stewart_model`. Two solver modes (``solver.mode``):

* ``linear`` (default): the exact discretisation of the plant linearised about its
  static equilibrium, one matrix-vector product per step.
* ``nonlinear``: the full nonlinear dynamics, ``solver.substeps`` RK4 steps per
  communication step.

Both modes run in compiled C when the FMU carries the plant core
(``resources/stewart_plant_core.so``: ``fmus/native/plant_core.c`` and the C that
``stewart_model.codegen`` generates from the numpy model), else in numpy
(:mod:`stewart_model.linearize`, :func:`stewart_model.integrate.rk4_step`); the
instance logs which one it uses when it leaves initialization. The compiled path
builds the linear model too (equilibrium, linearization, matrix exponential) and
calls no BLAS: its numbers are the same doubles in every host and process, whichever
BLAS kernel the process picked. The numpy path is the readable reference; the two
agree to about 1e-13 relative (``tests/unit/test_codegen.py``,
``tests/unit/test_plant_core_linear.py``).

Both hold forces and wrench constant over a step and integrate the base motion as
the fourth-order Taylor polynomial of its pose, from the pose and its first four
derivatives at the step's start (INTERFACE.md, "Time and holds"). See
``fmus/plant/README.md``.
"""
from __future__ import annotations


import numpy as np

from stewart_slavekit import (ArraySlave, one_blas_thread, POSE_UNITS, VEL_UNITS, ACC_UNITS, JERK_UNITS, SNAP_UNITS,
                              WRENCH_UNITS)
from stewart_model import Platform, ParameterError, Dynamics, BaseMotion
from stewart_model.calibrated import load_calibrated
from stewart_model.codegen import LIBRARY_STEM, N_PARAMS, STATUS as CORE_STATUS, PlantCore, PlantCoreError
from stewart_model.compiled import find_compiled, library_files
from stewart_model.parameter_table import PLATFORM_PARAMETERS, platform_from_values, platform_values
from stewart_model.integrate import rk4_step
from stewart_model.linearize import DiscreteLinearPlant, equilibrium, linearize
from stewart_model.rotations import omega_matrix

MODES = ("linear", "nonlinear")

#: The compiled plant core for the nonlinear mode (module-level hook): ``None`` (default)
#: looks for ``stewart_plant_core.so`` (``.dylib``, ``.dll``) in the FMU's resources folder;
#: a path uses that library; ``False`` never uses one (numpy). Without a usable library
#: the nonlinear mode runs in numpy.
PLANT_CORE_LIBRARY = None
_PLANT_CORE_FILES = library_files(LIBRARY_STEM)
_LOADED_CORES = {}  # path -> PlantCore or PlantCoreError: each library is loaded and checked once per process


#: most RK4 substeps per communication step (a bound, so that a typo cannot stall a run: 2**31 substeps
#: would take hours per step)
MAX_SUBSTEPS = 1000

def find_plant_core(resources):
    """The compiled plant core to use, and a sentence saying which path the plant takes.

    Parameters
    ----------
    resources : str or None
        The FMU's resources folder.

    Returns
    -------
    core : PlantCore or None
        None: use numpy.
    why : str
        For the log.
    """
    return find_compiled(resources, PLANT_CORE_LIBRARY, _PLANT_CORE_FILES, PlantCore, PlantCoreError, _LOADED_CORES,
                         "compiled plant core", "StewartPlatform.PLANT_CORE_LIBRARY", label="plant core ")


class StewartPlatform(ArraySlave):
    author = "stewart-cosim"
    description = "Hybrid six-axis Stewart isolation platform: payload on six VCM legs (spring, damper, two-body legs)"
    version = "0.1.0"
    default_step_size = 5e-4

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        defaults = load_calibrated()
        # Layout of self.values for the linear mode's in-place step
        #   [x (12) | inputs (42) | 1 | x_next (12) | outputs (30) | parameters]
        # so that [x_next; y] = W @ [x; u; 1] is one np.dot between two views.
        self.x_slice = self.reserve(12)
        # --- inputs (order = stewart_model.linearize input vector)
        first = None
        first = self.real_vector("leg.force", 6, "input", 0.0, "N", "Actuator force along the leg, positive extends")
        self.real_vector("payload.wrench", 6, "input", 0.0, WRENCH_UNITS,
                         "External force at the payload centre of mass (1-3) and torque about it (4-6), in O")
        self.real_vector("base.pose", 6, "input", 0.0, POSE_UNITS, "Base displacement from home: position in O, Cardan angles")
        self.real_vector("base.velocity", 6, "input", 0.0, VEL_UNITS, "Time derivative of base.pose")
        self.real_vector("base.acceleration", 6, "input", 0.0, ACC_UNITS, "Second time derivative of base.pose")
        self.real_vector("base.jerk", 6, "input", 0.0, JERK_UNITS,
                         "Third time derivative of base.pose (shapes the hold within a step; 0 if unknown)")
        last = self.real_vector("base.snap", 6, "input", 0.0, SNAP_UNITS,
                                "Fourth time derivative of base.pose (shapes the hold within a step; 0 if unknown)")
        self.u_slice = slice(first.start, last.stop)
        self.one_slice = self.reserve(1, 1.0)
        self.xn_slice = self.reserve(12)
        # --- outputs (order = stewart_model dynamics output vector)
        first = self.real_vector("payload.pose", 6, "output", 0.0, POSE_UNITS, "Payload displacement from home: position in O, Cardan angles")
        self.real_vector("payload.velocity", 6, "output", 0.0, VEL_UNITS, "Time derivative of payload.pose")
        self.real_vector("payload.acceleration", 6, "output", 0.0, ACC_UNITS, "Second time derivative of payload.pose")
        self.real_vector("leg.length", 6, "output", defaults.legs.free_length, "m", "Leg length, joint to joint")
        last = self.real_vector("leg.velocity", 6, "output", 0.0, "m/s", "Rate of change of the leg length")
        self.y_slice = slice(first.start, last.stop)
        # --- parameters: the platform table (stewart_model.parameter_table), then the initial state
        self.params = {}
        for spec, value in zip(PLATFORM_PARAMETERS, platform_values(defaults).values()):
            kw = {"min": spec.min} if spec.min is not None else {}
            self.params[spec.name] = self.real_array(spec.name, spec.shape, "parameter", value, spec.unit,
                                                     spec.description, **kw)
        self.s_x0 = self.real_vector("initial.pose", 6, "parameter", 0.0, POSE_UNITS, "Payload pose at the start time")
        self.s_v0 = self.real_vector("initial.velocity", 6, "parameter", 0.0, VEL_UNITS, "Payload velocity at the start time")
        self.p_slice = slice(self.params[PLATFORM_PARAMETERS[0].name].start, self.s_v0.stop)
        self.string("solver.mode", "linear",
                    "linear: exact discretisation of the plant linearised about its equilibrium (default, fast); "
                    "nonlinear: full nonlinear dynamics integrated with RK4 substeps")
        self.integer("solver.substeps", 1, f"RK4 steps per communication step in nonlinear mode (1..{MAX_SUBSTEPS})")
        self.finalize()
        # --- model structure: no direct feedthrough in step mode (default: no output dependencies)
        inputs = self.names_in(self.u_slice)
        params = self.names_in(self.p_slice)
        by = {n: [] for n in self.names_in(self.y_slice)}
        for n in by:
            if n.startswith("payload.pose"):
                by[n] = self.names_in(self.s_x0)
            elif n.startswith("payload.velocity"):
                by[n] = self.names_in(self.s_x0) + self.names_in(self.s_v0)
            else:
                by[n] = inputs + params
        self.initial_dependencies = by
        self._cache_key = None
        self._discrete = {}
        self._found_core = None

    # ------------------------------------------------------------------ model
    def _platform(self) -> Platform:
        v = self.values
        return platform_from_values({name: v[sl] for name, sl in self.params.items()})

    def _plant_core(self):
        """``(PlantCore or None, why)``: the compiled core this instance uses, looked up once."""
        if self._found_core is None:
            self._found_core = find_plant_core(self.resources)
        return self._found_core

    def _param_vector(self) -> np.ndarray:
        """The platform parameters as the compiled core takes them (PLATFORM_PARAMETERS, flat)."""
        first, last = self.params[PLATFORM_PARAMETERS[0].name], self.params[PLATFORM_PARAMETERS[-1].name]
        p = np.array(self.values[first.start:last.stop], dtype=np.float64)
        assert p.size == N_PARAMS
        return p

    def _model(self):
        """(mode, Dynamics, equilibrium state, LinearModel or None), cached on the parameters."""
        mode = self.other("solver.mode")
        substeps = self.other("solver.substeps")
        if mode not in MODES:
            raise ParameterError("solver.mode", mode, f"must be one of {', '.join(MODES)}")
        if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= MAX_SUBSTEPS:
            raise ParameterError("solver.substeps", substeps, f"must be an integer in 1..{MAX_SUBSTEPS} (RK4 steps "
                                 "of 0.5 us at the 0.5 ms communication step are far below the plant's fastest time "
                                 "constant; more only cost time)")
        key = (self.values[self.p_slice].tobytes(), mode)
        if key != self._cache_key:
            platform = self._platform()  # ParameterError for values out of their ranges
            core, _ = self._plant_core()
            try:
                with one_blas_thread():  # matrices large enough for OpenBLAS's pool (see stewart_slavekit)
                    dyn = Dynamics(platform)
                    if core is not None:  # no BLAS: the same doubles in every process
                        pv = self._param_vector()
                        xeq = core.equilibrium(pv)
                        lin = core.linearize(xeq, pv) if mode == "linear" else None
                    else:
                        xeq = equilibrium(dyn)
                        lin = linearize(dyn, xeq) if mode == "linear" else None
                    if lin is not None and not all(np.isfinite(a).all() for a in (lin.A, lin.B, lin.C, lin.D,
                                                                                  lin.f0, lin.y0)):
                        raise FloatingPointError("the linearization about the equilibrium is not finite")
            except (np.linalg.LinAlgError, RuntimeError, FloatingPointError, ZeroDivisionError, OverflowError) as e:
                # valid values one by one, but together no platform (a joint moved far away, a leg
                # stiffness that leaves no equilibrium): refused, naming what was changed
                raise ParameterError(*self.model_failure(e, self.p_slice, "these parameters give no usable "
                                                                              "platform model")) from None
            self._model_value = (mode, dyn, xeq, lin)
            self._discrete = {}
            self._cache_key = key
        return self._model_value

    def _initial_state(self, dyn):
        pose = self.values[self.s_x0]
        rate = self.values[self.s_v0]
        core, _ = self._plant_core()
        if core is not None:
            X = core.initial_state(pose, rate)
        else:
            X = np.concatenate([pose, rate[:3], omega_matrix(pose[3:]) @ rate[3:]])
        L = dyn.platform.geometry.home_lengths()
        if not np.all(np.isfinite(pose)) or pose[:3] @ pose[:3] >= L.min() ** 2:
            raise ParameterError("initial.pose", pose.tolist(), f"must be finite and within {L.min():.3g} m of home")
        if not np.all(np.isfinite(rate)) or not np.all(np.isfinite(X)):
            raise ParameterError("initial.velocity", rate.tolist(), "every entry must be finite (and the initial "
                                 "twist it gives)")
        return X

    def update_initial_outputs(self):
        try:
            mode, dyn, xeq, lin = self._model()
            X = self._initial_state(dyn)
        except ParameterError as e:
            self.refuse(e)
        u = self.values[self.u_slice]
        core, _ = self._plant_core()
        if lin is None:
            base = BaseMotion(u[12:18], u[18:24], u[24:30])
            if core is not None:
                y = core.outputs(X, base, u[0:6], u[6:12], self._param_vector())
            else:
                y = dyn.outputs(X, base, u[0:6], u[6:12])
        elif core is not None:
            y = core.linear_outputs(lin, X - xeq, u[:30])
        else:
            y = lin.y0 + lin.C @ (X - xeq) + lin.D @ u[:30]
        self.values[self.y_slice] = y

    def initialize(self):
        try:
            mode, dyn, xeq, lin = self._model()
            X = self._initial_state(dyn)
        except ParameterError as e:
            self.refuse(e)
        self.mode = mode
        self.dyn = dyn
        self.xeq = xeq
        self.substeps = self.other("solver.substeps")
        self.X = X.copy()  # nonlinear state
        v = self.values
        self.xin = v[self.x_slice.start:self.one_slice.stop]  # [x - xeq, u, 1], a view
        self.r = v[self.xn_slice.start:self.y_slice.stop]  # [x_next - xeq, y], a view
        assert self.xin.size == 55 and self.r.size == 42
        v[self.x_slice] = X - xeq
        v[self.one_slice] = 1.0
        self._xin_x, self._r_x = self.xin[:12], self.r[:12]
        self._r_next = np.empty(self.r.size)  # the numpy linear step's result, committed if it is accepted
        self.limit2 = float(dyn.platform.geometry.home_lengths().min() ** 2)
        self._h = None
        self._core_step = None
        self._linear_step = None
        self._bind_plant_core()
        self.update_initial_outputs()

    def _bind_plant_core(self):
        """Step in the compiled plant core if there is one (logged either way).

        The core steps in place. Nonlinear mode: the state in ``self.X`` (never rebound
        while bound, restored in place), the inputs and outputs in ``self.values``
        (never rebound after ``finalize``), the parameters in a private copy taken here
        (they are fixed after initialization, as ``self.dyn`` is). Linear mode:
        ``[x; u; 1]`` and ``[x_next; y]`` in ``self.values``, ``W`` in the cache of
        :meth:`_set_step`.
        """
        core, why = self._plant_core()
        self.log(f"{self.mode} mode in {why}")
        if core is None:
            return
        self._core = core
        base, item = self.values.ctypes.data, self.values.itemsize
        if self.mode == "linear":
            self._linear_step = core.linear_step_raw
            self._lin_args = (base + self.x_slice.start * item, base + self.xn_slice.start * item)
            return
        self._core_params = self._param_vector()
        self.X = np.ascontiguousarray(self.X, dtype=np.float64)
        self._core_args = (self.X.ctypes.data, base + self.y_slice.start * item, base + self.u_slice.start * item,
                           self._core_params.ctypes.data)
        self._core_step = core.step_raw

    # ------------------------------------------------------------------ stepping
    def step(self, t, h):
        if self.mode == "linear":
            if h != self._h:
                self._set_step(h)
            if self._linear_step is not None:  # compiled: [x_next; y] = W [x; u; 1] in place, or nothing changes
                if self._linear_step(self._W_address, *self._lin_args, self.limit2):
                    return self._step_error(t, h)
                return None
            r = self._r_next
            np.dot(self._W, self.xin, out=r)
            x, y, z = r[:3].tolist()
            if not x * x + y * y + z * z < self.limit2:  # also catches NaN; a refused step changes nothing
                return self._step_error(t, h)
            self.r[:] = r  # outputs land in place
            self._xin_x[:] = self._r_x
            return None
        if self._core_step is not None:  # compiled plant core: X and the outputs in place
            X, y, u, p = self._core_args
            status = self._core_step(X, y, u, p, h, self.substeps, self.limit2)
            if status:
                return self._step_error(t, h) if status == 1 else self._core_failure(status, t, h)
            return None
        v = self.values
        u = v[self.u_slice]
        base = BaseMotion(u[12:18].copy(), u[18:24].copy(), u[24:30].copy(), u[30:36].copy(), u[36:42].copy())
        X = rk4_step(self.dyn, self.X, h, self.substeps, base, u[0:6].copy(), u[6:12].copy())
        if not (np.all(np.isfinite(X)) and float(X[:3] @ X[:3]) < self.limit2):
            return self._step_error(t, h)
        self.X = X
        v[self.y_slice] = self.dyn.outputs(X, base.taylor(h), u[0:6], u[6:12])
        return None

    def _set_step(self, h):
        W = self._discrete.get(h)
        if W is None:
            lin = self._model()[3]
            if self._linear_step is not None:  # the matrix exponential, on the first step of each step size
                W = self._core.discretize(lin, h)
            else:
                with one_blas_thread():
                    W = DiscreteLinearPlant(lin, h).W
            W = self._discrete[h] = np.ascontiguousarray(W, dtype=np.float64)
        self._W, self._h = W, h
        self._W_address = W.ctypes.data

    def _core_failure(self, status, t, h):
        return (f"the compiled plant core ({self._core.path}) failed in the step from t = {t:.6g} s "
                f"with h = {h!r}: {CORE_STATUS.get(status, status)}")

    def _step_error(self, t, h):
        bad = self.first_nonfinite(self.u_slice)
        if bad is not None:
            return (f"input {bad} = {float(self.values[self.pos(bad)])!r} is not finite in the step from t = {t:.6g} s; "
                    "every input must be a finite number")
        return (f"the payload state diverged in the step from t = {t:.6g} s to {t + h:.6g} s "
                f"(displacement beyond the shortest leg length, {self.limit2 ** 0.5:.3g} m); "
                "check the inputs' magnitudes and the controller's stability")

    # ------------------------------------------------------------------ FMU state
    # the linear state lives in self.values and is saved with it
    def internal_state(self):
        return {"X": self.X.tolist()} if self.initialized else {}

    def restore_internal_state(self, state):
        if state:
            if getattr(self, "_core_step", None) is not None:
                self.X[:] = state["X"]  # in place: the compiled core holds its address
            else:
                self.X = np.array(state["X"])
