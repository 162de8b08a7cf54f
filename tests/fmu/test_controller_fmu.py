"""The LADRC controller FMU, built with pythonfmu and run under fmpy like any FMI tool would.

References are independent of the adapter (``fmus/controller/LADRC.py``): the law
the FMU carries, driven in plain Python (``fmu_law``: its compiled law
``resources/stewart_ladrc_core.so`` through :class:`stewart_ladrc.core.CompiledLADRC`,
with ``B`` from the same library's plant core; :class:`stewart_ladrc.law.MimoLADRC` for
an FMU built without a C compiler), compared bit for bit; the numpy law
:class:`~stewart_ladrc.law.MimoLADRC` itself, to the 1e-12 the two laws agree to
(``tests/unit/test_ladrc_core.py``); and an analytic
discrete closed loop made of the plant's exact discretisation
(:class:`stewart_model.linearize.DiscreteLinearPlant`, the same fourth-order
Taylor base hold as the plant FMU) and the controller's state-space model
(:func:`stewart_ladrc.analysis.mimo_controller`), simulated step by step in numpy.
"""
from __future__ import annotations

import ctypes
import math
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.validation import validate_fmu

from stewart_ladrc.analysis import mimo_controller
from stewart_ladrc.decoupling import decoupling_matrix
from stewart_ladrc.law import LADRCParams, MimoLADRC
from stewart_model import Dynamics, Platform
from stewart_model.linearize import DiscreteLinearPlant, equilibrium, linearize
from stewart_model.parameter_table import B_PARAMETERS, INERTIA_PARAMETERS

pytestmark = pytest.mark.fmu
H = 5e-4
DISCARD, ERROR = 2, 3  # fmi2Status

POSE_IN = [f"payload.pose[{i}]" for i in range(1, 7)]
REF = [f"reference[{i}]" for i in range(1, 7)]
FORCE = [f"leg.force[{i}]" for i in range(1, 7)]
CMD = [f"leg.force_command[{i}]" for i in range(1, 7)]
Z1 = [f"estimate.pose[{i}]" for i in range(1, 7)]
Z2 = [f"estimate.velocity[{i}]" for i in range(1, 7)]
Z3 = [f"estimate.disturbance[{i}]" for i in range(1, 7)]
OUTPUTS = FORCE + CMD + Z1 + Z2 + Z3
PLANT_POSE = [f"payload.pose[{i}]" for i in range(1, 7)]
BASE_X = [f"base.{q}[1]" for q in ("pose", "velocity", "acceleration", "jerk", "snap")]

AMP, W_BASE = 1e-4, 60.6  # base x sine [m], [rad/s]


# ---------------------------------------------------------------------------- fixtures and helpers
@pytest.fixture(scope="module")
def ctrl_fmu(build):
    return build("LADRC")


@pytest.fixture(scope="module")
def plant_fmu(build):
    return build("StewartPlatform")


@pytest.fixture(scope="module")
def ctrl_md(ctrl_fmu):
    return read_model_description(ctrl_fmu)


@pytest.fixture(scope="module")
def plant_md(plant_fmu):
    return read_model_description(plant_fmu)


@pytest.fixture(scope="module")
def ctrl_dir(ctrl_fmu):
    return extract(ctrl_fmu)


@pytest.fixture(scope="module")
def plant_dir(plant_fmu):
    return extract(plant_fmu)


@pytest.fixture(scope="module")
def fmu_law(ctrl_dir):
    """``fmu_law(params, B=None, mass_scale=1.0, inertia_scale=1.0)``: the law the FMU runs, as a plain object.

    ``B=None``: the decoupling matrix of the calibrated model with the payload's mass and
    inertia scaled, computed as the FMU computes it (its plant core's
    ``plant_core_home_decoupling``, or ``decoupling_matrix`` for the numpy law).
    """
    from pathlib import Path

    from stewart_ladrc.core import CompiledLADRC, LADRCLibrary
    from stewart_model.codegen import N_PARAMS, PlantCore, param_slices
    from stewart_model.parameter_table import platform_values

    so = Path(ctrl_dir) / "resources" / "stewart_ladrc_core.so"
    platform = Platform.from_calibration()
    if not so.is_file():  # built without a compiler: the FMU runs the numpy law
        return lambda params, B=None, mass_scale=1.0, inertia_scale=1.0: MimoLADRC(
            params, decoupling_matrix(platform, mass_scale, inertia_scale) if B is None else B)
    library, core = LADRCLibrary(so), PlantCore(so)
    where, values = param_slices(), platform_values(platform)

    def make(params, B=None, mass_scale=1.0, inertia_scale=1.0):
        if B is None:
            p = np.zeros(N_PARAMS)
            for name, sl in where.items():
                p[sl] = values[name].ravel()
            p[where["payload.mass"]] *= mass_scale
            p[where["payload.inertia"]] *= inertia_scale
            B = core.home_decoupling(p)
        return CompiledLADRC(library, params, B)

    return make


@pytest.fixture(scope="module")
def B_model():
    """The controller's default decoupling matrix, computed here from the calibrated platform."""
    return decoupling_matrix(Platform.from_calibration())


class Slave:
    """fmpy FMU2Slave addressing variables by name, with its log messages collected.

    Instantiated, experiment set up and in initialization mode; ``start`` values
    (any type, by name) are set there. Call :meth:`exit` to leave initialization mode.
    """

    def __init__(self, md, unzipped, name, start=None):
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.types = {v.name: v.type for v in md.modelVariables}
        self.log = []

        def logger(component, instance, status, category, message):
            self.log.append(message.decode() if isinstance(message, bytes) else str(message))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: ctypes.c_void_p(0))
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: None)
        self._cb = cb  # keep alive
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                           instanceName=name)
        self.f.instantiate(loggingOn=True, callbacks=cb)
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        self.set_values(start or {})

    def set_values(self, values):
        for name, value in values.items():
            setter = {"Real": self.f.setReal, "Integer": self.f.setInteger, "Boolean": self.f.setBoolean,
                      "String": self.f.setString}[self.types[name]]
            setter([self.vr[name]], [value])

    def exit(self):
        self.f.exitInitializationMode()
        return self

    def set(self, names, values):
        self.f.setReal([self.vr[n] for n in names], [float(v) for v in values])

    def get(self, names):
        return np.array(self.f.getReal([self.vr[n] for n in names]))

    def step(self, t, h=H):
        self.f.doStep(t, h)

    @property
    def text(self):
        return "\n".join(self.log)

    def close(self):
        try:
            self.f.terminate()
        finally:
            self.f.freeInstance()


def measurement(k):
    """A synthetic measured pose at sample k: six different sines, ~1e-5 m/rad."""
    t = k * H
    return 1e-5 * np.sin(np.array([60.0, 90.0, 130.0, 170.0, 230.0, 310.0]) * t + np.arange(6))


def law_outputs(ctrl):
    """The 30 FMU outputs of a MimoLADRC, in OUTPUTS order."""
    return np.concatenate([ctrl.u, ctrl.u_cmd, ctrl.z.ravel()])


def run_alone(slave, n, k0=0, h=H, before_step=None):
    """Step a controller FMU n times on the synthetic measurement; returns (n, 30) outputs."""
    out = []
    for k in range(k0, k0 + n):
        if before_step is not None:
            before_step(k)
        slave.set(POSE_IN, measurement(k + 1))
        slave.step(k * h, h)
        out.append(slave.get(OUTPUTS))
    return np.array(out)


def run_law(ctrl, n, k0=0, before_step=None):
    """The same as :func:`run_alone` for a MimoLADRC (already initialized)."""
    out = []
    r = np.zeros(6)
    for k in range(k0, k0 + n):
        if before_step is not None:
            before_step(k)
        ctrl.step(measurement(k + 1), r)
        out.append(law_outputs(ctrl))
    return np.array(out)


def base_sine(t):
    """Exact pose, velocity, acceleration, jerk and snap of AMP sin(W t)."""
    a, w = AMP, W_BASE
    return [a * math.sin(w * t), a * w * math.cos(w * t), -a * w**2 * math.sin(w * t),
            -a * w**3 * math.cos(w * t), a * w**4 * math.sin(w * t)]


def sine_amplitude(t, y, w=W_BASE):
    """Least-squares amplitude of the w component of y(t) (with an offset), and the fit residual."""
    M = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    c, *_ = np.linalg.lstsq(M, y, rcond=None)
    return float(np.hypot(c[0], c[1])), float(np.abs(M @ c - y).max())


# ---------------------------------------------------------------------------- 1. model description
def test_validates_clean(ctrl_fmu):
    assert validate_fmu(str(ctrl_fmu)) == []


POSE_UNITS = ["m"] * 3 + ["rad"] * 3


def expected_variables():
    """{name: (causality, variability, unit)} of every Real variable, from fmus/INTERFACE.md."""
    vel = ["m/s"] * 3 + ["rad/s"] * 3
    acc = ["m/s2"] * 3 + ["rad/s2"] * 3
    exp = {}
    for names, causality, units in ((POSE_IN, "input", POSE_UNITS), (REF, "input", POSE_UNITS),
                                    (FORCE, "output", ["N"] * 6), (CMD, "output", ["N"] * 6),
                                    (Z1, "output", POSE_UNITS), (Z2, "output", vel), (Z3, "output", acc)):
        for n, u in zip(names, units):
            exp[n] = (causality, "continuous", u)
    for n, u in (("omega_o", "rad/s"), ("omega_c", "rad/s"), ("xi", "1"), ("b0", "1"), ("u_max", "N")):
        exp[n] = ("parameter", "tunable", u)
    exp["sample_period"] = ("parameter", "fixed", "s")
    exp["model.mass_scale"] = ("parameter", "fixed", "1")
    exp["model.inertia_scale"] = ("parameter", "fixed", "1")
    for spec in INERTIA_PARAMETERS:
        for n in spec.scalar_names():
            exp["model." + n] = ("parameter", "fixed", spec.unit)
    for n, u in B_PARAMETERS:
        exp[n] = ("parameter", "fixed", u)
    return exp


def test_variables_follow_the_interface(ctrl_md):
    """Every Real variable has the causality, variability and unit of INTERFACE.md, a unit that is in
    UnitDefinitions (dimensionless ones carry unit "1") and a description; nothing else is declared."""
    defined = {u.name for u in ctrl_md.unitDefinitions}
    exp = expected_variables()
    reals = {v.name: v for v in ctrl_md.modelVariables if v.type == "Real"}
    assert set(reals) == set(exp)
    for name, v in reals.items():
        assert v.description, name
        assert v.unit in defined, f"{name}: unit {v.unit!r} not in UnitDefinitions {sorted(defined)}"
        assert (v.causality, v.variability, v.unit) == exp[name], name
    others = {v.name: (v.type, v.causality, v.variability) for v in ctrl_md.modelVariables if v.type != "Real"}
    assert others == {"active": ("Boolean", "parameter", "fixed"), "observer": ("String", "parameter", "fixed"),
                      "gains": ("String", "parameter", "fixed"), "use_explicit_B": ("Boolean", "parameter", "fixed")}
    assert float(ctrl_md.defaultExperiment.stepSize) == H
    assert ctrl_md.coSimulation.canHandleVariableCommunicationStepSize is False


def test_default_parameters_are_the_papers_and_the_calibrated_model(ctrl_md, B_model):
    start = {v.name: v.start for v in ctrl_md.modelVariables}
    p = LADRCParams.from_paper()
    assert [float(start[n]) for n in ("omega_o", "omega_c", "xi", "b0", "u_max", "sample_period")] == \
        [p.omega_o, p.omega_c, p.xi, p.b0, p.u_max, p.h]
    assert (start["observer"], start["gains"]) == ("current", "pole-mapped")
    B = np.array([float(start[n]) for n, _ in B_PARAMETERS]).reshape(6, 6)
    np.testing.assert_allclose(B, B_model, rtol=1e-15, atol=0)


def _structure(ctrl_fmu):
    with zipfile.ZipFile(ctrl_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    names = [sv.get("name") for sv in root.find("ModelVariables")]

    def unknowns(tag):
        return {names[int(u.get("index")) - 1]: u.get("dependencies")
                for u in root.find(f"ModelStructure/{tag}")}

    return names, unknowns("Outputs"), unknowns("InitialUnknowns")


def test_outputs_declare_no_direct_feedthrough(ctrl_fmu):
    _, outputs, _ = _structure(ctrl_fmu)
    assert list(outputs) == OUTPUTS
    assert all(d == "" for d in outputs.values()), outputs


def test_initial_unknowns_declare_the_initial_measurement(ctrl_fmu):
    """In initialization mode the forces are computed from the measured pose and the reference (and
    the parameters); estimate.pose[i] = payload.pose[i]; z2 = z3 = 0 depend on nothing."""
    names, _, init = _structure(ctrl_fmu)
    assert list(init) == OUTPUTS

    def deps(name):
        d = init[name]
        return {names[int(i) - 1] for i in d.split()} if d else set()

    for n in FORCE + CMD:
        assert set(POSE_IN) | set(REF) | {"omega_c", "b0", "u_max"} <= deps(n), n
        assert not deps(n) & set(OUTPUTS), n
    for i, n in enumerate(Z1):
        assert POSE_IN[i] in deps(n) and deps(n) <= set(POSE_IN), (n, deps(n))
    for n in Z2 + Z3:
        assert deps(n) == set(), n


# ---------------------------------------------------------------------------- 2. closed loop with the plant
INITIAL_POSE = np.array([0.0, 0.0, 2e-5, 1e-5, 0.0, 0.0])  # so that the initial exchange is not trivial


def run_fmu_loop(plant_md, plant_dir, ctrl_md, ctrl_dir, n, scheme="gauss-seidel", ctrl_start=None,
                 with_controller=True, extra_controllers=()):
    """Plant + controller under a hand-written fmpy master. Returns (y, u) with y[k] = payload.pose at
    t_k and u[k] the force the plant holds over [t_k, t_k+1] (k = 0..n), and the extra controllers'
    outputs (they get the same measurement, their forces are not applied)."""
    plant = Slave(plant_md, plant_dir, "plant", {f"initial.pose[{i + 1}]": v for i, v in enumerate(INITIAL_POSE)})
    ctrl = Slave(ctrl_md, ctrl_dir, "ctrl", ctrl_start) if with_controller else None
    ys, us, extra = [], [], [[] for _ in extra_controllers]
    try:
        plant.set(BASE_X, base_sine(0.0))
        # initial exchange in initialization mode: plant outputs -> controller inputs -> controller outputs
        y = plant.get(PLANT_POSE)
        u = np.zeros(6)
        if ctrl is not None:
            ctrl.set(POSE_IN, y)
            for c in extra_controllers:
                c.set(POSE_IN, y)
            u = ctrl.get(FORCE)
            plant.set(FORCE, u)
            ctrl.exit()
            for c in extra_controllers:
                c.exit()
        plant.exit()
        ys.append(y)
        us.append(u)
        for j, c in enumerate(extra_controllers):
            extra[j].append(c.get(OUTPUTS))
        for k in range(n):
            t = k * H
            if ctrl is not None and scheme == "jacobi":  # both step on the values at t_k
                ctrl.set(POSE_IN, y)
                ctrl.step(t)
            plant.set(BASE_X, base_sine(t))
            plant.step(t)
            y = plant.get(PLANT_POSE)
            if ctrl is not None:
                if scheme == "gauss-seidel":  # plant first: the controller sees y(t_k+1)
                    ctrl.set(POSE_IN, y)
                    ctrl.step(t)
                    for j, c in enumerate(extra_controllers):
                        c.set(POSE_IN, y)
                        c.step(t)
                        extra[j].append(c.get(OUTPUTS))
                u = ctrl.get(FORCE)
                plant.set(FORCE, u)
            ys.append(y)
            us.append(u)
    finally:
        plant.close()
        if ctrl is not None:
            ctrl.close()
    return np.array(ys), np.array(us), [np.array(e) for e in extra]


def run_analytic_loop(params, B, n, scheme="gauss-seidel"):
    """The same loop from the plant's exact discretisation and the controller's state-space model.

    Controller (analysis.mimo_controller): inputs [y (6), r (6)], output u (6) leg forces,
    u(j) = C x_c(j) + D [m_j; r], x_c(j+1) = A x_c(j) + B [m_j; r], x_c(0) = [y0, 0, 0] per channel,
    sample j = 0 being initialize(y0). Measurement m_j: y0 at j = 0, then y(t_j) (Gauss-Seidel) or
    y(t_j-1) (Jacobi). The plant holds u(k) over [t_k, t_k+1].
    """
    dyn = Dynamics(Platform.from_calibration())
    xeq = equilibrium(dyn)
    plant = DiscreteLinearPlant(linearize(dyn, xeq), H)
    assert not np.any(plant.lin.D[:6])
    Ac, Bc, Cc, Dc = mimo_controller(params, B)
    r = np.zeros(6)
    x = np.concatenate([INITIAL_POSE, np.zeros(6)]) - xeq
    lin = plant.lin
    y = lin.y0[:6] + lin.C[:6] @ x  # payload pose at t_0 (no feedthrough from the inputs to the pose)
    xc = np.concatenate([y, np.zeros(12)])
    ys, us = [y], []
    m = y
    for k in range(n + 1):
        u = Cc @ xc + Dc @ np.concatenate([m, r])
        us.append(u)
        if k == n:
            break
        xc = Ac @ xc + Bc @ np.concatenate([m, r])
        uin = np.zeros(42)
        uin[0:6] = u
        uin[12::6] = base_sine(k * H)  # base x: pose, velocity, acceleration, jerk, snap
        y_prev = y
        x, out = plant.step(x, uin)
        y = out[0:6]
        ys.append(y)
        m = y if scheme == "gauss-seidel" else y_prev
    return np.array(ys), np.array(us)


@pytest.fixture(scope="module")
def open_loop_amplitude(plant_md, plant_dir):
    """Steady payload x amplitude of the plant alone (zero leg force) under the base sine."""
    n_settle, n_fit = int(6.0 / H), int(round(4 * 2 * np.pi / W_BASE / H))
    y, _, _ = run_fmu_loop(plant_md, plant_dir, None, None, n_settle + n_fit, with_controller=False)
    t = np.arange(n_settle + n_fit + 1) * H
    amp, resid = sine_amplitude(t[-n_fit:], y[-n_fit:, 0])
    assert resid < 0.02 * amp  # steady state
    return amp


N_LOOP = int(1.5 / H)
N_FIT = int(round(4 * 2 * np.pi / W_BASE / H))  # four periods


def test_closed_loop_isolates_the_payload(plant_md, plant_dir, ctrl_md, ctrl_dir, open_loop_amplitude):
    """omega_o = omega_c = 500 (the defaults): the steady payload x amplitude under a 1e-4 m, 60.6 rad/s
    base sine is far below the open-loop one (which sits on the x/y resonance)."""
    y, u, _ = run_fmu_loop(plant_md, plant_dir, ctrl_md, ctrl_dir, N_LOOP)
    t = np.arange(N_LOOP + 1) * H
    closed, resid = sine_amplitude(t[-N_FIT:], y[-N_FIT:, 0])
    print(f"\nbase x sine {AMP:g} m at {W_BASE} rad/s: payload x amplitude open loop {open_loop_amplitude:.4e} m, "
          f"closed loop {closed:.4e} m (ratio {closed / open_loop_amplitude:.3e}, "
          f"{20 * np.log10(closed / open_loop_amplitude):.1f} dB); max |leg.force| {np.abs(u).max():.3g} N")
    assert open_loop_amplitude > 5 * AMP  # the resonance
    assert resid < 0.05 * closed  # steady state reached: a clean sine
    assert closed < 1e-2 * open_loop_amplitude
    assert closed < 0.1 * AMP


@pytest.mark.parametrize("scheme, observer, gains", [
    ("gauss-seidel", "current", "pole-mapped"),
    ("gauss-seidel", "predictive", "pole-mapped"),
    ("gauss-seidel", "euler", "continuous"),
    ("gauss-seidel", "current", "continuous"),
    ("jacobi", "current", "pole-mapped"),
], ids=["gs-current", "gs-predictive", "gs-euler-continuous", "gs-current-continuous", "jacobi-current"])
def test_closed_loop_matches_the_analytic_discrete_loop(plant_md, plant_dir, ctrl_md, ctrl_dir, B_model,
                                                        scheme, observer, gains):
    """The FMU loop and the analytic discrete loop agree step by step within 1e-9 of the signal's
    size: pose and force, from the initial exchange (nonzero initial pose) through the transient to
    the steady sine. Any one-step slip of the adapter's timing (which measurement a doStep folds in,
    which force it outputs, what it does in initialization mode) is far outside this band."""
    n = int(0.5 / H)
    y, u, _ = run_fmu_loop(plant_md, plant_dir, ctrl_md, ctrl_dir, n, scheme,
                           ctrl_start={"observer": observer, "gains": gains})
    p = LADRCParams.from_paper(observer=observer, gains=gains)
    ya, ua = run_analytic_loop(p, B_model, n, scheme)
    assert np.abs(ua).max() < p.u_max  # unsaturated: the analytic model holds
    dy = np.abs(y - ya).max() / np.abs(ya).max()
    du = np.abs(u - ua).max() / np.abs(ua).max()
    print(f"\n{scheme} {observer} {gains}: max relative deviation FMU vs analytic: pose {dy:.2e}, force {du:.2e}")
    assert dy < 1e-9 and du < 1e-9
    # the comparison has teeth: the other scheme's loop (one step more or less delay) is far off
    other = "jacobi" if scheme == "gauss-seidel" else "gauss-seidel"
    yo, uo = run_analytic_loop(p, B_model, n, other)
    assert np.abs(u - uo).max() / np.abs(ua).max() > 1e-3


# ---------------------------------------------------------------------------- 3. communication step
def test_a_step_that_is_not_a_multiple_of_the_sample_period_is_an_error(ctrl_md, ctrl_dir):
    """fmi2Error, not fmi2Discard (a master that retries a discarded step would retry for ever),
    and the message names the step and the period."""
    s = Slave(ctrl_md, ctrl_dir, "ctrl").exit()
    try:
        s.set(POSE_IN, measurement(1))
        with pytest.raises(FMICallException) as e:
            s.step(0.0, 7.5e-4)
        assert e.value.status == ERROR
        assert ("communication step 0.00075 s at t = 0 s is not a whole multiple of the controller's sample "
                "period sample_period = 0.0005 s") in s.text, s.text
    finally:
        s.f.freeInstance()  # after fmi2Error only fmi2FreeInstance (or fmi2Reset) is allowed


def test_a_step_of_several_periods_is_that_many_samples_with_the_inputs_held(ctrl_md, ctrl_dir, B_model):
    """Steps of 2 periods (as fmpy.simulate_fmu takes them by default): bit for bit the same as two
    steps of one period with the same measurement, and the law's to rounding."""
    two, one = Slave(ctrl_md, ctrl_dir, "two").exit(), Slave(ctrl_md, ctrl_dir, "one").exit()
    ref = MimoLADRC(LADRCParams.from_paper(), B_model)
    ref.initialize(np.zeros(6), np.zeros(6))
    try:
        for k in range(50):
            y = measurement(2 * k + 1)
            two.set(POSE_IN, y)
            two.step(2 * k * H, 2 * H)
            for j in range(2):
                one.set(POSE_IN, y)
                one.step((2 * k + j) * H, H)
                ref.step(y, np.zeros(6))
            np.testing.assert_array_equal(two.get(OUTPUTS), one.get(OUTPUTS))
        expected = law_outputs(ref)
        assert np.abs(two.get(OUTPUTS) - expected).max() <= 1e-12 * np.abs(expected).max()
    finally:
        two.close()
        one.close()


def test_the_fmus_law_is_the_numpy_law_to_rounding(ctrl_md, ctrl_dir, B_model):
    """400 steps of the FMU on the synthetic measurement against the numpy law with numpy's B:
    each output block (force, command, z1, z2, z3) within 1e-12 of its largest value."""
    s = Slave(ctrl_md, ctrl_dir, "ctrl").exit()
    try:
        got = run_alone(s, 400)
    finally:
        s.close()
    ref = MimoLADRC(LADRCParams.from_paper(), B_model)
    ref.initialize(np.zeros(6), np.zeros(6))
    want = run_law(ref, 400)
    for block in range(5):
        g, w = got[:, 6 * block:6 * block + 6], want[:, 6 * block:6 * block + 6]
        assert np.abs(w).max() > 0
        assert np.abs(g - w).max() <= 1e-12 * np.abs(w).max(), (block, np.abs(g - w).max() / np.abs(w).max())


def test_sample_period_sets_the_step(ctrl_md, ctrl_dir, B_model, fmu_law):
    """sample_period = 1e-3 with steps of 1e-3 runs, and is the law at h = 1e-3."""
    h = 1e-3
    s = Slave(ctrl_md, ctrl_dir, "ctrl", {"sample_period": h}).exit()
    try:
        got = run_alone(s, 50, h=h)
        with pytest.raises(FMICallException) as e:  # and now 5e-4 is the wrong step: half a period
            s.step(50 * h, H)
        assert e.value.status == ERROR
    finally:
        s.f.freeInstance()
    ref = fmu_law(LADRCParams.from_paper(h=h))
    ref.initialize(np.zeros(6), np.zeros(6))
    np.testing.assert_array_equal(got, run_law(ref, 50))
    ref5 = MimoLADRC(LADRCParams.from_paper(), B_model)
    ref5.initialize(np.zeros(6), np.zeros(6))
    assert np.abs(got - run_law(ref5, 50)).max() > 1e-3 * np.abs(got).max()


# ---------------------------------------------------------------------------- 4. rollback
@pytest.mark.parametrize("how", ["get-set", "serialized", "serialized-into-new-instance",
                                 "serialized-into-other-configuration", "retuned-after-save"])
def test_state_rollback_is_exact(ctrl_md, ctrl_dir, how):
    """getFMUstate, step N, setFMUstate, step N again: identical outputs (also through
    serializeFMUstate/deSerializeFMUstate, into the same instance, a fresh one, or one started with
    other parameters). The FMU state holds the parameters: 'retuned-after-save' changes omega_c after
    the save, and the restored instance is back on the saved omega_c and its gains;
    'other-configuration' restores into an instance with another observer, gains and model, and it
    continues as the saved one."""
    n = 20
    s = Slave(ctrl_md, ctrl_dir, "ctrl").exit()
    other = None
    try:
        run_alone(s, 30)
        saved = s.get(OUTPUTS)
        state = s.f.getFMUstate()
        first = run_alone(s, n, k0=30)
        target = s
        if how in ("get-set", "retuned-after-save"):
            s.f.setFMUstate(state)
            if how == "retuned-after-save":
                s.set(["omega_c"], [200.0])
                tuned = run_alone(s, n, k0=30)
                assert np.abs(tuned - first).max() > 1e-3 * np.abs(first).max()  # the retune mattered
                s.f.setFMUstate(state)
                assert s.get(["omega_c"])[0] == 500.0
        else:
            blob = s.f.serializeFMUstate(state)
            if how == "serialized-into-new-instance":
                other = target = Slave(ctrl_md, ctrl_dir, "ctrl2").exit()
            elif how == "serialized-into-other-configuration":
                other = target = Slave(ctrl_md, ctrl_dir, "ctrl2", {
                    "observer": "predictive", "gains": "continuous", "omega_c": 100.0, "model.mass_scale": 2.0}).exit()
            state2 = target.f.deSerializeFMUstate(blob)
            target.f.setFMUstate(state2)
            target.f.freeFMUstate(state2)
        assert np.array_equal(target.get(OUTPUTS), saved)
        again = run_alone(target, n, k0=30)
        s.f.freeFMUstate(state)
    finally:
        s.close()
        if other is not None:
            other.close()
    assert np.abs(np.diff(first, axis=0)).max() > 0  # the outputs move over the N steps
    assert np.array_equal(first, again)


# ---------------------------------------------------------------------------- 5. bad parameters
ZERO_B = {name: 0.0 for name, _ in B_PARAMETERS}
BAD_PARAMETERS = [
    # (values set in initialization mode, fragments the log must contain: name, value, valid range)
    pytest.param({"omega_o": 0.0}, ["omega_o = 0.0", "must be finite and > 0"], id="omega_o-zero"),
    pytest.param({"omega_c": -1.0}, ["omega_c = -1.0", "must be finite and > 0"], id="omega_c-negative"),
    pytest.param({"b0": 0.0}, ["b0 = 0.0", "must be finite and != 0"], id="b0-zero"),
    pytest.param({"u_max": 0.0}, ["u_max = 0.0", "must be finite and > 0"], id="u_max-zero"),
    pytest.param({"xi": math.nan}, ["xi = nan", "must be finite and > 0"], id="xi-nan"),
    pytest.param({"omega_o": math.inf}, ["omega_o = inf", "must be finite and > 0"], id="omega_o-inf"),
    pytest.param({"sample_period": 0.0}, ["sample_period = 0.0", "must be finite and > 0"], id="sample_period-zero"),
    pytest.param({"observer": "bogus"}, ["observer = 'bogus'", "'current', 'predictive', 'euler'"],
                 id="observer-bogus"),
    pytest.param({"gains": "bogus"}, ["gains = 'bogus'", "'pole-mapped', 'continuous'"], id="gains-bogus"),
    pytest.param({"use_explicit_B": True, **ZERO_B}, ["B = [[0.0, 0.0", "must be invertible"], id="explicit-B-singular"),
    pytest.param({"use_explicit_B": True, "B[2,3]": math.nan}, ["B = [[", "nan", "every entry must be finite"],
                 id="explicit-B-nan"),
    pytest.param({"model.mass_scale": 0.0}, ["model.mass_scale = 0.0", "must be finite and > 0"], id="mass_scale-zero"),
    pytest.param({"model.inertia_scale": -2.0}, ["model.inertia_scale = -2.0", "must be finite and > 0"],
                 id="inertia_scale-negative"),
    pytest.param({"model.payload.mass": -1.0}, ["model.payload.mass = -1.0", "must be finite and > 0"],
                 id="model-payload-mass"),
    pytest.param({"payload.pose[2]": math.nan}, ["payload.pose[2] = nan", "finite"], id="initial-input-nan"),
]


@pytest.mark.parametrize("values, fragments", BAD_PARAMETERS)
def test_bad_parameters_are_refused_at_initialization(ctrl_md, ctrl_dir, values, fragments):
    """fmi2Error from exitInitializationMode (the FMI layer maps the slave's exception), with an error
    message naming the parameter, its value and the valid range."""
    s = Slave(ctrl_md, ctrl_dir, "ctrl", values)
    with pytest.raises(FMICallException) as e:
        s.f.exitInitializationMode()
    assert e.value.status == ERROR
    s.f.freeInstance()  # after fmi2Error: fmi2Reset or fmi2FreeInstance (safe: see the next test)
    for frag in fragments:
        assert frag in s.text, f"{frag!r} not in the log:\n{s.text}"


HOST_SCRIPT = r"""
import gc, os, sys
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
where = extract(path)

def run(omega_o):
    f = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier="LADRC", instanceName="x")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setReal([vr["omega_o"]], [omega_o])
    try:
        f.exitInitializationMode()
        f.doStep(0.0, 5e-4)
        f.terminate()
    except FMICallException:
        pass
    f.freeInstance()

for k in range(20):
    run(0.0)        # refused: fmi2Error, then fmi2FreeInstance
    gc.collect()
run(500.0)          # and a good instance still runs
gc.collect()
print("healthy", flush=True)
"""


def test_refusals_leave_the_host_process_healthy(ctrl_fmu, tmp_path):
    """20 refusals then a good run in one plain fmpy process, which then exits normally (no exit
    trick): status 0. (pythonfmu 0.7.0's binary over-released the slave after an exception and
    corrupted the heap at exit; the project's FMI layer does neither.)"""
    import subprocess
    import sys

    script = tmp_path / "host.py"
    script.write_text(HOST_SCRIPT)
    done = subprocess.run([sys.executable, str(script), str(ctrl_fmu)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "healthy" in done.stdout, (done.returncode, done.stderr[-2000:])


def test_explicit_B_is_used(ctrl_md, ctrl_dir, B_model, fmu_law):
    """use_explicit_B = true with a valid B: the law with that B (and the model parameters ignored)."""
    B = B_model @ np.diag([1.0, 1.1, 0.9, 1.2, 0.8, 1.05])
    start = {name: float(v) for (name, _), v in zip(B_PARAMETERS, B.ravel())}
    s = Slave(ctrl_md, ctrl_dir, "ctrl", {"use_explicit_B": True, "model.mass_scale": 3.0, **start}).exit()
    try:
        got = run_alone(s, 20)
    finally:
        s.close()
    ref = fmu_law(LADRCParams.from_paper(), B)
    ref.initialize(np.zeros(6), np.zeros(6))
    np.testing.assert_array_equal(got, run_law(ref, 20))


def test_model_scale_changes_B(ctrl_md, ctrl_dir, platform):
    s = Slave(ctrl_md, ctrl_dir, "ctrl", {"model.mass_scale": 5.0, "model.inertia_scale": 0.2}).exit()
    try:
        got = run_alone(s, 20)
    finally:
        s.close()
    ref = MimoLADRC(LADRCParams.from_paper(), decoupling_matrix(platform, 5.0, 0.2))
    ref.initialize(np.zeros(6), np.zeros(6))
    np.testing.assert_allclose(got, run_law(ref, 20), rtol=0, atol=1e-12 * np.abs(got).max())


# ---------------------------------------------------------------------------- 6. tuning during the run
@pytest.mark.parametrize("name, value", [("omega_c", 200.0), ("omega_o", 900.0), ("xi", 0.7), ("b0", 1.3),
                                         ("u_max", 1.0)])
def test_retuning_takes_effect_at_the_next_step_and_keeps_the_observer(ctrl_md, ctrl_dir, fmu_law, name, value):
    """A tunable parameter changed after step 40 changes the outputs of step 41 on; the observer state
    is carried over (the law's set_params driven the same way in plain Python, bit-exact)."""
    n, k_tune = 80, 40
    s = Slave(ctrl_md, ctrl_dir, "ctrl").exit()
    try:
        got = run_alone(s, n, before_step=lambda k: s.set([name], [value]) if k == k_tune else None)
    finally:
        s.close()
    ref = fmu_law(LADRCParams.from_paper())
    ref.initialize(np.zeros(6), np.zeros(6))
    want = run_law(ref, n, before_step=lambda k: ref.set_params(ref.params.replace(**{name: value}))
                   if k == k_tune else None)
    np.testing.assert_array_equal(got, want)
    plain = fmu_law(LADRCParams.from_paper())
    plain.initialize(np.zeros(6), np.zeros(6))
    untuned = run_law(plain, n)
    np.testing.assert_array_equal(got[:k_tune], untuned[:k_tune])  # nothing changes before
    assert np.abs(got[k_tune:, :12] - untuned[k_tune:, :12]).max() > 1e-6 * np.abs(untuned[:, :12]).max()
    if name not in ("omega_o", "b0"):
        # the observer update of the first retuned step depends on omega_o, b0 and the state only:
        # the same estimate as without the retune, so the state was carried over, not reset
        np.testing.assert_array_equal(got[k_tune, 12:], untuned[k_tune, 12:])


def test_a_bad_retune_is_discarded_and_names_the_parameter(ctrl_md, ctrl_dir):
    s = Slave(ctrl_md, ctrl_dir, "ctrl").exit()
    try:
        run_alone(s, 5)
        before = s.get(OUTPUTS)
        s.set(["omega_c"], [-3.0])
        with pytest.raises(FMICallException) as e:
            s.step(5 * H)
        assert e.value.status == DISCARD
        assert "omega_c = -3.0" in s.text and "t = 0.0025" in s.text, s.text
        assert np.array_equal(s.get(OUTPUTS), before)
        s.set(["omega_c"], [300.0])  # a good value: the run goes on
        s.step(5 * H)
    finally:
        s.close()


# ---------------------------------------------------------------------------- 7. active, saturation
def test_inactive_controller_outputs_zero_force(ctrl_md, ctrl_dir):
    s = Slave(ctrl_md, ctrl_dir, "ctrl", {"active": False})
    try:
        s.set(POSE_IN, measurement(0) + 1e-4)
        s.set(REF, [1e-3] * 6)
        assert not np.any(s.get(FORCE + CMD))  # initialization mode
        s.exit()
        out = run_alone(s, 20)
    finally:
        s.close()
    assert not np.any(out[:, :12])
    active = Slave(ctrl_md, ctrl_dir, "ctrl").exit()
    try:
        assert np.abs(run_alone(active, 20)[:, :6]).min() > 0  # the same input gives forces when active
    finally:
        active.close()


def test_large_reference_step_saturates_the_force_not_the_command(ctrl_md, ctrl_dir, fmu_law):
    """A 1 cm reference step in z: leg.force is clipped to +-u_max (= 20 N here), leg.force_command
    exceeds it; both are the law's, bit-exact, in initialization mode and over 40 steps."""
    u_max = 20.0
    r = np.array([0.0, 0.0, 1e-2, 0.0, 0.0, 0.0])
    s = Slave(ctrl_md, ctrl_dir, "ctrl", {"u_max": u_max})
    try:
        s.set(REF, r)
        init = s.get(OUTPUTS)
        s.exit()
        out = [init]
        for k in range(40):
            s.step(k * H)
            out.append(s.get(OUTPUTS))
    finally:
        s.close()
    out = np.array(out)
    ref = fmu_law(LADRCParams.from_paper(u_max=u_max))
    ref.initialize(np.zeros(6), r)
    want = [law_outputs(ref)]
    for k in range(40):
        ref.step(np.zeros(6), r)
        want.append(law_outputs(ref))
    np.testing.assert_array_equal(out, np.array(want))
    force, cmd = out[:, :6], out[:, 6:12]
    assert np.abs(force).max() == u_max
    assert np.abs(cmd).max() > 5 * u_max
    np.testing.assert_array_equal(force, np.clip(cmd, -u_max, u_max))
    assert np.all(np.abs(force[0]) == u_max)  # every leg saturated at the first sample


# ---------------------------------------------------------------------------- 8. NaN input
@pytest.mark.parametrize("observer", ["current", "predictive", "euler"])
@pytest.mark.parametrize("name, value", [("payload.pose[2]", math.nan), ("payload.pose[6]", math.inf),
                                         ("reference[4]", math.nan)], ids=["pose-nan", "pose-inf", "reference-nan"])
def test_non_finite_input_ends_the_step_with_discard(ctrl_md, ctrl_dir, fmu_law, observer, name, value):
    """fmi2Discard in the very step that gets the bad input, with a message naming it and the time;
    the outputs and the state are untouched (a retry with a finite input continues the run as if the
    bad step had not been tried), and terminate is allowed."""
    s = Slave(ctrl_md, ctrl_dir, "ctrl", {"observer": observer}).exit()
    try:
        run_alone(s, 3)
        before = s.get(OUTPUTS)
        s.set(POSE_IN, measurement(4))
        s.set([name], [value])
        with pytest.raises(FMICallException) as e:
            s.step(3 * H)
        assert e.value.status == DISCARD
        assert f"input {name} = {value!r} is not finite" in s.text and "t = 0.0015" in s.text, s.text
        assert np.array_equal(s.get(OUTPUTS), before)
        s.set([name], [measurement(4)[int(name[-2]) - 1] if name.startswith("payload") else 0.0])
        s.step(3 * H)
        retried = np.vstack([s.get(OUTPUTS), run_alone(s, 3, k0=4)])
        s.f.terminate()
    finally:
        s.f.freeInstance()
    ref = fmu_law(LADRCParams.from_paper(observer=observer))
    ref.initialize(np.zeros(6), np.zeros(6))
    np.testing.assert_array_equal(retried, run_law(ref, 7)[3:])


# ---------------------------------------------------------------------------- 9. two controllers and the plant
def test_two_controllers_and_the_plant_in_one_process(plant_md, plant_dir, ctrl_md, ctrl_dir, B_model, fmu_law):
    """Two LADRC instances (different tuning and observer) next to the plant in one process (the
    FMUs share Python's module cache: stewart_model is bundled in both). One closes the loop, both
    get the same measurement; each is its own law, bit-exact, and the loop is the analytic one."""
    n = 400
    tune_b = {"omega_o": 300.0, "omega_c": 100.0, "observer": "predictive", "model.mass_scale": 1.5}
    second = Slave(ctrl_md, ctrl_dir, "ctrl-b", tune_b)
    y, u, (out_b,) = run_fmu_loop(plant_md, plant_dir, ctrl_md, ctrl_dir, n, extra_controllers=(second,))
    second.close()
    ya, ua = run_analytic_loop(LADRCParams.from_paper(), B_model, n)
    assert np.abs(u - ua).max() < 1e-9 * np.abs(ua).max()
    ref_b = fmu_law(LADRCParams.from_paper(omega_o=300.0, omega_c=100.0, observer="predictive"), mass_scale=1.5)
    ref_b.initialize(y[0], np.zeros(6))
    want = [law_outputs(ref_b)]
    for k in range(n):
        ref_b.step(y[k + 1], np.zeros(6))
        want.append(law_outputs(ref_b))
    np.testing.assert_array_equal(out_b, np.array(want))
    assert np.abs(out_b[:, :6] - u).max() > 1e-3 * np.abs(u).max()  # they really differ
