"""pythonfmu slave of the MIMO LADRC controller (FMI 2.0 co-simulation).

A thin adapter over :class:`stewart_ladrc.law.MimoLADRC`: it declares the
variables of ``fmus/INTERFACE.md`` ("Controller: LADRC"), builds the decoupling
matrix from the controller's own plant model (``model.*`` parameters, or an
explicit ``B``), and runs one controller sample per communication step. Timing:
each ``doStep`` folds the measurement it was given and the force it last applied
into the observer, then outputs the force to hold over the next step. See
``fmus/controller/README.md``.

The law runs in compiled C when the FMU carries it (``resources/stewart_ladrc_core.so``:
``fmus/native/ladrc_core.c``, with ``B = M^-1 H_p`` from the plant core), else in
numpy (:class:`stewart_ladrc.law.MimoLADRC`); the instance logs which when it leaves
initialization. The compiled law calls no BLAS, so its numbers are the same doubles in
every host and process, and the same as the native twin ``LADRCNative``'s.
"""
from __future__ import annotations

import math

import numpy as np

from stewart_slavekit import ArraySlave, POSE_UNITS, VEL_UNITS, ACC_UNITS
from stewart_model import ParameterError
from stewart_model.calibrated import load_calibrated
from stewart_model.codegen import N_PARAMS, PlantCore, PlantCoreError, param_slices
from stewart_model.parameter_table import B_PARAMETERS, INERTIA_PARAMETERS, platform_from_values, platform_values
from stewart_ladrc.core import STEP_SIZE_ERROR, CompiledLADRC, find_library
from stewart_ladrc.decoupling import decoupling_matrix
from stewart_ladrc.law import LADRCParams, MimoLADRC, validate_B

TUNABLE = ("omega_o", "omega_c", "xi", "b0", "u_max")


class CommunicationStepError(ValueError):
    """A communication step that is not a whole multiple of the sample period (fmi2Error)."""


def samples_in(h: float, period: float):
    """The number n >= 1 of sample periods in the communication step ``h`` (within 1e-9 of the
    step, as ``ladrc_core.c`` decides it), or None (NaN, too small, or not a multiple)."""
    ratio = h / period
    if not (0.5 <= ratio < 1e9):
        return None
    n = int(round(ratio))
    return n if n >= 1 and abs(h - n * period) <= 1e-9 * h else None


def step_size_message(t: float, h: float, period: float) -> str:
    return (f"communication step {h!r} s at t = {t:.6g} s is not a whole multiple of the controller's sample "
            f"period sample_period = {period!r} s; run the master at a multiple of {period!r} s or set "
            "sample_period (the controller is a sampled-data law designed for one period)")

#: The compiled law (module-level hook): ``None`` (default) looks for ``stewart_ladrc_core.so``
#: (``.dylib``, ``.dll``) in the FMU's resources folder; a path uses that library; ``False``
#: never uses one (numpy).
LADRC_CORE_LIBRARY = None
_PLANT_CORES = {}  # library path -> PlantCore (B = M^-1 H_p) or PlantCoreError


class LADRC(ArraySlave):
    author = "stewart-cosim"
    description = ("Six-channel linear active disturbance rejection controller with decoupling u = B^-1 U "
                   "(discrete ESO on the zero-order-hold model, force limit)")
    version = "0.1.0"
    default_step_size = 5e-4

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        model = load_calibrated()
        # --- inputs
        self.s_y = self.real_vector("payload.pose", 6, "input", 0.0, POSE_UNITS,
                                    "Measured payload displacement from home: position in O, Cardan angles")
        self.s_r = self.real_vector("reference", 6, "input", 0.0, POSE_UNITS,
                                    "Desired payload pose (0: hold the payload at home, still in O)")
        # --- outputs
        self.s_u = self.real_vector("leg.force", 6, "output", 0.0, "N",
                                    "Leg force to apply over the next step, saturated to +-u_max, positive extends")
        self.s_ucmd = self.real_vector("leg.force_command", 6, "output", 0.0, "N", "Unsaturated leg-force command B^-1 U")
        self.s_z1 = self.real_vector("estimate.pose", 6, "output", 0.0, POSE_UNITS, "Observer state z1 per channel")
        self.s_z2 = self.real_vector("estimate.velocity", 6, "output", 0.0, VEL_UNITS, "Observer state z2 per channel")
        self.s_z3 = self.real_vector("estimate.disturbance", 6, "output", 0.0, ACC_UNITS,
                                     "Observer state z3, the generalised disturbance, per channel")
        # --- tuning (tunable) and configuration (fixed)
        p = LADRCParams.from_paper()
        self.v = {
            "omega_o": self.real("omega_o", "parameter", p.omega_o, "rad/s", "Observer bandwidth w_o", "tunable", min=0.0),
            "omega_c": self.real("omega_c", "parameter", p.omega_c, "rad/s", "Controller bandwidth w_c", "tunable", min=0.0),
            "xi": self.real("xi", "parameter", p.xi, "1", "Damping ratio of the PD poles", "tunable", min=0.0),
            "b0": self.real("b0", "parameter", p.b0, "1", "Nominal input gain per channel (1 with exact decoupling)",
                            "tunable"),
            "u_max": self.real("u_max", "parameter", p.u_max, "N", "Force limit per leg (saturation at +-u_max)",
                               "tunable", min=0.0),
            "sample_period": self.real("sample_period", "parameter", p.h, "s",
                                       "Controller sample period; the communication step must equal it", min=0.0),
        }
        self.boolean("active", True, "false: output zero forces (the passive platform); the observer does not run")
        self.string("observer", p.observer, "Discrete observer: current (default), predictive or euler")
        self.string("gains", p.gains, "PD gains: pole-mapped (default, poles at exp(-w_c h)) or continuous (w_c^2, 2 xi w_c)")
        # --- the controller's model of the plant (for B = J_p^-1 H_p)
        self.model = {}
        for spec, value in zip(INERTIA_PARAMETERS, platform_values(model, INERTIA_PARAMETERS).values()):
            kw = {"min": spec.min} if spec.min is not None else {}
            self.model[spec.name] = self.real_array("model." + spec.name, spec.shape, "parameter", value, spec.unit,
                                                    "Controller model: " + spec.description, **kw)
        self.v["mass_scale"] = self.real("model.mass_scale", "parameter", 1.0, "1",
                                         "Factor on the model's payload mass (model error studies)", min=0.0)
        self.v["inertia_scale"] = self.real("model.inertia_scale", "parameter", 1.0, "1",
                                            "Factor on the model's payload inertia (model error studies)", min=0.0)
        self.boolean("use_explicit_B", False, "true: use the B[i,j] parameters instead of the model's J_p^-1 H_p")
        B0 = decoupling_matrix(model)
        first = None
        for (name, unit), value in zip(B_PARAMETERS, B0.ravel()):
            pos = self.real(name, "parameter", float(value), unit,
                            "Explicit decoupling matrix B = J_p^-1 H_p (used when use_explicit_B)")
            first = pos if first is None else first
        self.s_B = slice(first, first + 36)
        # everything B is built from: model.*, the two scales, B[i,j] (consecutive positions)
        self._s_config = slice(next(iter(self.model.values())).start, self.s_B.stop)
        self._law_lookup = None
        self.finalize()
        # --- model structure: step mode has no feedthrough; in initialization mode the
        # first force is computed from the initial measurement and the reference.
        depends = self.names_in(self.s_y) + self.names_in(self.s_r)
        tuning = ["omega_o", "omega_c", "xi", "b0", "u_max", "sample_period"]
        model_names = [n for sl in self.model.values() for n in self.names_in(sl)]
        everything = depends + tuning + model_names + ["model.mass_scale", "model.inertia_scale"] + self.names_in(self.s_B)
        self.initial_dependencies = {}
        for sl in (self.s_u, self.s_ucmd):
            for n in self.names_in(sl):
                self.initial_dependencies[n] = everything
        for n, y in zip(self.names_in(self.s_z1), self.names_in(self.s_y)):
            self.initial_dependencies[n] = [y]  # z1 = y0, channel by channel
        self._ctrl = None

    # ------------------------------------------------------------------ configuration
    def _law_library(self):
        """``(LADRCLibrary or None, PlantCore or None, why)``: the compiled law this instance uses."""
        if self._law_lookup is None:
            lib, why = find_library(self.resources, LADRC_CORE_LIBRARY)
            core = None
            if lib is not None:
                core = _PLANT_CORES.get(lib.path)
                if core is None:
                    try:
                        core = PlantCore(lib.path)
                    except PlantCoreError as e:
                        core = e
                    _PLANT_CORES[lib.path] = core
                if isinstance(core, PlantCoreError):
                    lib, core, why = None, None, f"numpy: the compiled law's plant model is unusable ({core})"
            self._law_lookup = (lib, core, why)
        return self._law_lookup

    def _model_vector(self, mass_scale: float, inertia_scale: float) -> np.ndarray:
        """The controller's model as the plant core takes it (PLATFORM_PARAMETERS, flat; the
        parameters the mass matrix does not use are 0), the payload's mass and inertia scaled
        as the native twin scales them."""
        p = np.zeros(N_PARAMS)
        where = param_slices()
        for name, sl in self.model.items():
            p[where[name]] = self.values[sl]
        p[where["payload.mass"]] *= mass_scale
        p[where["payload.inertia"]] *= inertia_scale
        return p

    def _params(self) -> LADRCParams:
        v = self.values
        try:
            return LADRCParams(
                omega_o=v[self.v["omega_o"]], omega_c=v[self.v["omega_c"]], xi=v[self.v["xi"]], b0=v[self.v["b0"]],
                u_max=v[self.v["u_max"]], h=v[self.v["sample_period"]],
                observer=self.other("observer"), gains=self.other("gains"),
            )
        except ParameterError as e:
            if e.name == "h":  # the law's name for the FMU's sample_period
                raise ParameterError("sample_period", e.value, e.valid) from None
            raise

    def _B(self) -> np.ndarray:
        v = self.values
        if self.other("use_explicit_B"):
            return validate_B(v[self.s_B].reshape(6, 6), "B")
        try:
            model = platform_from_values({name: v[sl] for name, sl in self.model.items()})
        except ParameterError as e:  # name the FMU variable: model.payload.mass, not payload.mass
            raise ParameterError("model." + e.name, e.value, e.valid) from None
        ms, js = v[self.v["mass_scale"]], v[self.v["inertia_scale"]]
        for name, value in (("model.mass_scale", ms), ("model.inertia_scale", js)):
            if not (math.isfinite(value) and value > 0):
                raise ParameterError(name, float(value), "must be finite and > 0")
        try:
            _, core, _ = self._law_library()
            if core is not None:  # no LAPACK: the same doubles in every process, and the native twin's
                model.with_payload_scale(ms, js)  # the scaled model's checks, as decoupling_matrix makes them
                return core.home_decoupling(self._model_vector(float(ms), float(js)))
            return decoupling_matrix(model, ms, js)
        except ParameterError as e:  # the scaled model (e.g. a payload mass scaled to 0): name the FMU variable
            name = e.name if e.name.startswith("model.") else "model." + e.name
            raise ParameterError(name, e.value, f"{e.valid} (with model.mass_scale = {float(ms)!r}, "
                                                f"model.inertia_scale = {float(js)!r})") from None

    def _law(self, params: LADRCParams, B):
        """The law: compiled if the FMU carries it, else numpy."""
        lib, _, _ = self._law_library()
        if lib is not None:
            return CompiledLADRC(lib, params, validate_B(B, "B"), active=bool(self.other("active")))
        return MimoLADRC(params, B)

    def _build(self):
        try:
            ctrl = self._law(self._params(), self._B())
        except ParameterError as e:
            if e.name == "h":  # the law's h is the FMU's sample_period
                e = ParameterError("sample_period", e.value, e.valid)
            elif e.name == "B" and not self.other("use_explicit_B"):  # B came from the model: name what changed
                e = ParameterError(*self.model_failure(e, self._s_config, "B = J_p^-1 H_p of the controller's "
                                                                          "model is not usable"))
            self.refuse(e)
        except Exception as e:  # a model that cannot be built (singular matrices): refused, naming what changed
            self.refuse(ParameterError(*self.model_failure(e, self._s_config, "the controller's model of the "
                                                                              "plant gives no decoupling matrix")))
        y = self.values[self.s_y]
        r = self.values[self.s_r]
        bad = self.first_nonfinite(self.s_y) or self.first_nonfinite(self.s_r)
        if bad:
            self.refuse(ParameterError(bad, float(self.values[self.pos(bad)]), "the initial input must be finite"))
        ctrl.initialize(y, r)
        return ctrl

    def _publish(self, ctrl):
        out = self.values[self.s_u.start:self.s_z3.stop].reshape(5, 6)  # u, u_cmd, z1, z2, z3 (contiguous)
        if self.other("active"):
            out[0] = ctrl.u
            out[1] = ctrl.u_cmd
        else:
            out[:2] = 0.0
        out[2:] = ctrl.z

    def update_initial_outputs(self):
        self._publish(self._build())

    def initialize(self):
        self.log(f"law in {self._law_library()[2]}")
        self._ctrl = self._build()
        self._configure()
        self._publish(self._ctrl)

    def _configure(self):
        """Cache what a step needs (fixed parameters, views into self.values)."""
        self._h = float(self.values[self.v["sample_period"]])
        self._active = bool(self.other("active"))
        self._y_view = self.values[self.s_y]
        self._r_view = self.values[self.s_r]
        self._yr_view = self.values[self.s_y.start:self.s_r.stop]  # both inputs (consecutive)
        self._out = self.values[self.s_u.start:self.s_z3.stop].reshape(5, 6)
        self._config_key = self._config()
        self._compiled = isinstance(self._ctrl, CompiledLADRC)
        if self._compiled:  # y, r and the five output rows, in place in self.values
            base, item = self.values.ctypes.data, self.values.itemsize
            self._step_addresses = (base + self.s_y.start * item, base + self.s_r.start * item,
                                    base + self.s_u.start * item)

    def _config(self):
        """The fixed configuration the law is built from (to detect a restored state that changes it)."""
        return (self.values[self._s_config].tobytes(), bool(self.other("use_explicit_B")), bool(self.other("active")),
                self.other("observer"), self.other("gains"), float(self.values[self.v["sample_period"]]))

    # ------------------------------------------------------------------ stepping
    def step(self, t, h):
        if self._compiled:  # the whole doStep in C: checks, pending retune, law (ladrc_core.h)
            if self.tuned:
                v = self.values
                self._ctrl.set_tuning(*(v[self.v[k]] for k in TUNABLE))
                self.tuned = False
            msg = self._ctrl.fmu_step(t, h, *self._step_addresses)
            if msg is not None and self._ctrl.last_status == STEP_SIZE_ERROR:
                self.refuse(CommunicationStepError(msg))  # fmi2Error: a retry with the same step cannot work
            return msg
        n = samples_in(h, self._h)
        if n is None:
            self.refuse(CommunicationStepError(step_size_message(t, h, self._h)))
        if n > 1:  # n samples, the inputs held; all or none
            return self._samples(t, n)
        return self._sample(t)

    def _samples(self, t, n):
        """``n`` samples from ``t`` (the numpy law), the inputs held; a refusal in any leaves the
        law, its tuning and the outputs as before the step."""
        ctrl = self._ctrl
        saved_state, saved_params, saved_tuned = ctrl.get_state(), ctrl.params, self.tuned
        saved_out = self._out.copy()
        for k in range(n):
            err = self._sample(t + k * self._h)
            if err is not None:
                if ctrl.params is not saved_params:
                    ctrl.set_params(saved_params)
                ctrl.set_state(saved_state)
                self.tuned = saved_tuned
                self._out[:] = saved_out
                return err
        return None

    def _sample(self, t):
        """One sample of the numpy law from ``t`` (the step size checked)."""
        # Inputs first, before anything changes: a refused step leaves state and outputs as they
        # were (the predictive forms would otherwise only see y(k) in the next step).
        s = float(self._yr_view @ self._yr_view)
        if not s < math.inf:  # NaN or infinity (or an overflow of huge finite values: then go on)
            bad = self.first_nonfinite(self.s_y) or self.first_nonfinite(self.s_r)
            if bad:
                return (f"input {bad} = {float(self.values[self.pos(bad)])!r} is not finite in the step from "
                        f"t = {t:.6g} s; every input must be a finite number")
        ctrl = self._ctrl
        # a refused step changes nothing: the law's state and tuning as they were, to go back to
        saved_state, saved_params = (ctrl.get_state(), ctrl.params) if self._active else (None, None)
        retuned = False
        if self.tuned:
            try:
                ctrl.set_params(self._params())
            except ParameterError as e:
                return f"{e} (tuned at t = {t:.6g} s)"
            self.tuned, retuned = False, True
        if not self._active:
            return None
        with np.errstate(over="ignore", invalid="ignore"):
            u = ctrl.step(self._y_view, self._r_view)
            # u is saturated: the observer state and the unsaturated command say whether the loop diverged
            # (entry by entry, as the native twin checks them)
            s = float(u @ u)
        if not (math.isfinite(s) and np.isfinite(ctrl.z).all() and np.isfinite(ctrl.u_cmd).all()):
            # the inputs were finite: the observer state diverged. Back to before the step (the retune pending)
            if retuned:
                ctrl.set_params(saved_params)
                self.tuned = True
            ctrl.set_state(saved_state)
            return (f"the controller state is not finite after the step from t = {t:.6g} s "
                    "(the loop is unstable: check omega_o, omega_c, the observer form and the model B)")
        out = self._out
        out[0] = u
        out[1] = ctrl.u_cmd
        out[2:] = ctrl.z
        return None

    # ------------------------------------------------------------------ FMU state
    def internal_state(self):
        return {"ctrl": self._ctrl.get_state()} if self._ctrl is not None and self.initialized else {}

    def restore_internal_state(self, state):
        # The FMU state holds every parameter value too (self.values, restored before this):
        # make the law follow them, not what it was last built or tuned with.
        if not state:
            return
        if self._ctrl is None or self._config() != self._config_key:
            try:  # another configuration (or a fresh instance): rebuild, B included
                self._ctrl = self._law(self._params(), self._B())
            except Exception as e:
                self.refuse(e)
            self._configure()
        else:
            self._h = float(self.values[self.v["sample_period"]])
            self._active = bool(self.other("active"))
            self.tuned = True  # the tunables as restored: applied (and validated) at the next step
        self._ctrl.set_state(state["ctrl"])

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options=dict()):
        """The kit's model description, plus ``unit="1"`` on the dimensionless Reals (xi, b0,
        model.mass_scale, model.inertia_scale): they have a unit, and it is 1."""
        root = super().to_xml(model_options)
        for sv in root.find("ModelVariables"):
            real = sv.find("Real")
            if real is not None and "unit" not in real.attrib \
                    and self._meta.get(int(sv.get("valueReference")), {}).get("unit") == "1":
                real.set("unit", "1")
        return root
