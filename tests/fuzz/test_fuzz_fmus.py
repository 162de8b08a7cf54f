"""Fuzzing the FMUs' parameter validation: hostile parameters and inputs, then initialization and a few steps.

The Python FMUs are driven through their slave classes directly (``fmus/*/``, as the
FMI layer calls them); the native FMUs, built as ``stewart-cosim build`` builds them,
through fmpy's ``FMU2Slave``. Values are random and hostile: NaN, infinities, huge,
tiny and negative numbers, 32-bit extremes, arbitrary strings.

Contract (``fmus/INTERFACE.md``, "Errors"): a slave either accepts the values or
refuses them in initialization with a ``ParameterError`` naming the parameter (the
FMI layer turns it into fmi2Error with the message in the log); a native FMU returns
fmi2Error with a log message naming the parameter. A step never raises: it
succeeds, with finite outputs, or is refused (``False``, fmi2Discard). Nothing
crashes or hangs.
"""
from __future__ import annotations

import ctypes
import math
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from fuzzkit import FAST_FEW, SLOW_FEW, hostile_floats, hostile_text

ROOT = Path(__file__).resolve().parents[2]
H = 5e-4
INT32 = st.one_of(st.sampled_from([0, -1, 1, 2 ** 31 - 1, -2 ** 31, 7, 1000, 10 ** 6]), st.integers(-2 ** 31, 2 ** 31 - 1))

# ----------------------------------------------------------------------------- the Python slaves
SLAVES = {"StewartPlatform": "plant", "LADRC": "controller", "BaseExcitation": "excitation"}


@pytest.fixture(scope="module")
def slave_classes(tmp_path_factory):
    """``{name: factory}`` of the three slave classes as plain Python objects (no FMU build)."""
    saved, before = list(sys.path), set(sys.modules)
    sys.path[:0] = [str(ROOT / "fmus" / "common")] + [str(ROOT / "fmus" / d) for d in SLAVES.values()]
    try:
        import importlib

        classes = {name: getattr(importlib.import_module(name), name) for name in SLAVES}
    finally:
        sys.path[:] = saved
    res = tmp_path_factory.mktemp("slave_resources")
    (res / "pyfmu.cfg").write_text("")  # refusals raise plainly, as under the project's FMI layer
    yield {name: (lambda cls=cls: cls(instance_name="fuzz", resources=str(res))) for name, cls in classes.items()}
    for name in list(SLAVES) + ["stewart_slavekit"]:  # the FMU tests import these from the FMUs' resources
        if name not in before:
            sys.modules.pop(name, None)


def slave_variables(slave):
    """``{name: (vr, type, causality)}`` of the settable variables (parameters and inputs)."""
    from pythonfmu.enums import Fmi2Causality

    out = {}
    for vr, v in slave.vars.items():
        if v.causality in (Fmi2Causality.parameter, Fmi2Causality.input):
            out[v.name] = (vr, type(v).__name__, v.causality.name)
    return out


def value_for(kind):
    text = hostile_text(24).map(lambda s: s.encode("utf-8", "replace").decode("utf-8"))  # what a C string can hold
    return {"Real": hostile_floats(), "Integer": INT32, "Boolean": st.booleans(), "String": text}[kind]


@st.composite
def assignments(draw, variables, focus=()):
    """1 to 3 ``(name, value)`` pairs, the names drawn from ``variables`` (``focus`` more often)."""
    names = sorted(variables)
    pick = st.one_of(st.sampled_from(list(focus)), st.sampled_from(names)) if focus else st.sampled_from(names)
    chosen = draw(st.lists(pick, min_size=1, max_size=3, unique=True))
    return [(n, draw(value_for(variables[n][1]))) for n in chosen]


def is_parameter_error(e):
    return type(e).__name__ == "ParameterError" and isinstance(e, ValueError)


def named(error_name, names):
    return any(n == error_name or n.startswith(error_name + "[") or n.startswith(error_name + ".") for n in names)


def set_on_slave(slave, variables, name, value):
    vr, kind, _ = variables[name]
    {"Real": slave.set_real, "Integer": slave.set_integer, "Boolean": slave.set_boolean,
     "String": slave.set_string}[kind]([vr], [value])


def check_slave(factory, values, inputs=(), steps=3):
    slave = factory()
    variables = slave_variables(slave)
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    for name, value in values:
        set_on_slave(slave, variables, name, value)
    outputs = [vr for vr, v in slave.vars.items() if v.causality.name == "output"]
    try:
        slave.get_real(outputs)  # the initial outputs (built from the parameters in initialization mode)
        slave.exit_initialization_mode()
    except Exception as e:
        assert is_parameter_error(e), f"{type(e).__name__}: {e} (set {values})"
        assert named(e.name, variables), f"the refusal names {e.name!r}, no variable of the slave (set {values})"
        assert repr(e.value)[:10] in str(e) or str(e.value)[:10] in str(e), str(e)
        return "refused"
    for name, value in inputs:
        set_on_slave(slave, variables, name, value)
    for k in range(steps):
        try:
            ok = slave.do_step(k * H, H)  # must not raise, but for a step the sample period does not divide
        except ValueError as e:
            assert type(e).__name__ == "CommunicationStepError" and "is not a whole multiple" in str(e), e
            return "refused"  # the FMI layer's fmi2Error
        assert ok in (True, False), ok
        if not ok:
            return "discarded"
        y = np.array(slave.get_real(outputs))
        assert np.isfinite(y).all() or not all(math.isfinite(v) for _, v in inputs if isinstance(v, float)), \
            f"outputs not finite after an accepted step: {dict(values)}, inputs {dict(inputs)}"
    return "accepted"


SLAVE_FOCUS = {
    "StewartPlatform": ["solver.mode", "solver.substeps", "initial.pose[1]", "initial.velocity[4]",
                        "payload.mass", "legs.stiffness", "legs.damping", "geometry.base_joint[1,1]"],
    "LADRC": ["omega_o", "omega_c", "xi", "b0", "u_max", "sample_period", "observer", "gains",
              "model.payload.mass", "model.mass_scale", "use_explicit_B", "B[1,1]", "active"],
    "BaseExcitation": ["signal", "axis", "amplitude", "frequency", "pulse.width", "pulse.edge", "sweep.duration",
                       "sweep.w_start", "random.lines", "random.seed", "random.period", "random.w_min",
                       "random.w_max", "random.spacing", "sweep.law", "start_time"],
}


def slave_strategy(factory_name, slave_classes):
    slave = slave_classes[factory_name]()
    variables = slave_variables(slave)
    focus = [n for n in SLAVE_FOCUS[factory_name] if n in variables]
    inputs = {n: v for n, v in variables.items() if v[2] == "input"}
    return st.tuples(assignments(variables, focus),
                     st.lists(st.tuples(st.sampled_from(sorted(inputs)), hostile_floats()), max_size=2)
                     if inputs else st.just([]))


@pytest.mark.parametrize("name", list(SLAVES))
def test_slave_parameters(slave_classes, name):
    @FAST_FEW
    @given(slave_strategy(name, slave_classes))
    def run(case):
        check_slave(slave_classes[name], *case)

    run()


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SLAVES))
def test_slave_parameters_slow(slave_classes, name):
    @SLOW_FEW
    @given(slave_strategy(name, slave_classes))
    def run(case):
        check_slave(slave_classes[name], *case)

    run()


# regressions and edge cases (kept explicit); the expected outcome is what the slave must do
SLAVE_REGRESSIONS = [
    # were: a 2**31-line multisine allocated until the process was killed (out of memory)
    ("BaseExcitation", [("signal", "random"), ("random.lines", 2 ** 31 - 1)], "refused"),
    # were: OverflowError (cannot convert float infinity to integer), naming no parameter
    ("BaseExcitation", [("signal", "random"), ("random.period", 1e308)], "refused"),
    # were: ZeroDivisionError, naming no parameter (lines closer together than a double resolves)
    ("BaseExcitation", [("signal", "random"), ("random.w_min", 10.0), ("random.w_max", 10.000000000000002),
                        ("random.lines", 1000)], "refused"),
    # were: OverflowError (w**2 of a float), naming no parameter
    ("BaseExcitation", [("signal", "sine"), ("frequency", 1e308)], "refused"),
    # were: ZeroDivisionError (edge**4 underflows to 0), naming no parameter
    ("BaseExcitation", [("signal", "pulse"), ("pulse.edge", 5e-324)], "refused"),
    # were: accepted, with infinite jerk and snap outputs (a w^4 overflows)
    ("BaseExcitation", [("signal", "random"), ("random.w_max", 1e300)], "refused"),
    ("BaseExcitation", [("signal", "sweep"), ("sweep.duration", 1e308)], None),
    ("LADRC", [("sample_period", 1e-308)], None),
    ("LADRC", [("omega_o", 1e308)], None),
    ("StewartPlatform", [("solver.substeps", 2 ** 31 - 1), ("solver.mode", "nonlinear")], None),
    ("StewartPlatform", [("payload.mass", 5e-324)], None),
    # were: LinAlgError (singular matrix) and RuntimeError (no static equilibrium), naming no parameter
    ("StewartPlatform", [("geometry.base_joint[1,1]", 1e30)], "refused"),
    ("StewartPlatform", [("geometry.base_joint[1,1]", 2.0 ** 53)], "refused"),
    # were: refusals naming leg.lower.inertia / payload.mass, which are no variables of the FMU
    ("StewartPlatform", [("leg.lower.inertia_axial", -1.0)], "refused"),
    ("LADRC", [("model.leg.lower.inertia_axial", math.nan)], "refused"),
    ("LADRC", [("model.payload.mass", 1e-308), ("model.mass_scale", 7.707465785637762e-168)], "refused"),
]

# were: accepted steps with infinite leg.force_command and estimates (the forces saturated, finite)
HUGE_INPUT = [("payload.pose[1]", 1e308)]


@pytest.mark.parametrize("omega_o", [1.0, 1e308])
def test_ladrc_refuses_a_step_that_leaves_its_state_infinite(slave_classes, omega_o):
    assert check_slave(slave_classes["LADRC"], [("omega_o", omega_o)], HUGE_INPUT) == "discarded"


@pytest.mark.parametrize("name,values,expected", SLAVE_REGRESSIONS,
                         ids=[f"{n}-{v[-1][0]}" for n, v, _ in SLAVE_REGRESSIONS])
def test_slave_regressions(slave_classes, name, values, expected):
    outcome = check_slave(slave_classes[name], values)
    assert outcome == expected if expected else outcome in ("refused", "accepted", "discarded")


# ----------------------------------------------------------------------------- the native FMUs under fmpy
NATIVE = ["StewartPlatformNative", "LADRCNative"]


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    """``{name: (model description, extracted folder)}`` of the native FMUs as ``stewart-cosim build`` builds them."""
    from fmpy import read_model_description

    from cosim.fmi import compile as N
    from stewart_cosim.native_fmus import build_native_fmu

    try:
        N.find_compiler()
    except N.CompilerNotFound as e:
        pytest.skip(f"the native FMUs are compiled on this machine and there is no C compiler: {e}")
    out = {}
    build = tmp_path_factory.mktemp("native_fuzz")
    for name in NATIVE:
        fmu = build_native_fmu(name, build)
        folder = build / f"{name}_x"
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder)
        out[name] = (read_model_description(str(folder / "modelDescription.xml"), validate=False), folder)
    return out


class Native:
    """One native FMU instance under fmpy, with its log collected."""

    def __init__(self, md, folder):
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

        self.vars = {v.name: v for v in md.modelVariables}
        self.log = []

        def logger(component, instance, status, category, message):
            self.log.append(message.decode("utf-8", "replace") if isinstance(message, bytes) else str(message))

        libc = ctypes.CDLL(None)
        libc.calloc.restype, libc.calloc.argtypes = ctypes.c_void_p, [ctypes.c_size_t, ctypes.c_size_t]
        libc.free.argtypes = [ctypes.c_void_p]
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: libc.calloc(n, s))
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: libc.free(p))
        self._cb = cb
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=str(folder), modelIdentifier=md.coSimulation.modelIdentifier,
                           instanceName="fuzz")
        self.f.instantiate(loggingOn=True, callbacks=cb)

    def set(self, name, value):
        v = self.vars[name]
        {"Real": self.f.setReal, "Integer": self.f.setInteger, "Boolean": self.f.setBoolean,
         "String": self.f.setString}[v.type]([v.valueReference], [value])

    def outputs(self):
        return [v.valueReference for v in self.vars.values() if v.causality == "output"]


def check_native(md, folder, values, inputs=(), steps=3):
    from fmpy.fmi1 import FMICallException

    fmu = Native(md, folder)
    names = [n for n, v in fmu.vars.items()]
    try:
        fmu.f.setupExperiment(startTime=0.0)
        fmu.f.enterInitializationMode()
        try:
            for name, value in values:
                fmu.set(name, value)
            fmu.f.getReal(fmu.outputs())
            fmu.f.exitInitializationMode()
        except FMICallException as e:
            assert e.status == 3, (e, fmu.log)  # fmi2Error, never fmi2Fatal for a bad value
            text = " ".join(fmu.log)
            # the parameter, the vector or matrix it is an element of (initial.pose for initial.pose[1]), or
            # for a model that cannot be built from valid values (a singular mass matrix) its group (model.*)
            assert any(n in text or n.split("[")[0] in text or n.split(".")[0] + ".*" in text for n, _ in values), \
                f"the log names none of {[n for n, _ in values]}: {fmu.log}"
            return "refused"
        for name, value in inputs:
            fmu.set(name, value)
        for k in range(steps):
            try:
                fmu.f.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)
            except FMICallException as e:
                if e.status == 3 and "is not a whole multiple of the controller's sample period" in " ".join(fmu.log):
                    return "refused"  # a step the sample period does not divide: fmi2Error, never a retry
                assert e.status == 2, (e, fmu.log)  # fmi2Discard, with the reason logged
                assert fmu.log, "a discarded step says why"
                return "discarded"
            y = np.array(fmu.f.getReal(fmu.outputs()))
            assert np.isfinite(y).all() or any(not math.isfinite(v) for _, v in inputs), (values, inputs, y)
        fmu.f.terminate()
        return "accepted"
    finally:
        fmu.f.freeInstance()


def native_strategy(md):
    variables = {v.name: (v.valueReference, v.type, v.causality) for v in md.modelVariables
                 if v.causality in ("parameter", "input")}
    focus = [n for f in SLAVE_FOCUS.values() for n in f if n in variables]
    inputs = sorted(n for n, v in variables.items() if v[2] == "input")
    return st.tuples(assignments(variables, focus), st.lists(st.tuples(st.sampled_from(inputs), hostile_floats()),
                                                             max_size=2))


@pytest.mark.parametrize("name", NATIVE)
def test_native_parameters(native, name):
    md, folder = native[name]

    @FAST_FEW
    @given(native_strategy(md))
    def run(case):
        check_native(md, folder, *case)

    run()


@pytest.mark.slow
@pytest.mark.parametrize("name", NATIVE)
def test_native_parameters_slow(native, name):
    md, folder = native[name]

    @SLOW_FEW
    @given(native_strategy(md))
    def run(case):
        check_native(md, folder, *case)

    run()


NATIVE_REGRESSIONS = [
    ("StewartPlatformNative", [("solver.mode", "nonlinear\x00x")]),
    ("StewartPlatformNative", [("solver.mode", "x" * 300)]),
    ("StewartPlatformNative", [("solver.substeps", 2 ** 31 - 1)]),
    ("LADRCNative", [("observer", "")]),
    ("LADRCNative", [("sample_period", 5e-324)]),
    ("LADRCNative", [("omega_o", math.inf)]),
    ("LADRCNative", [("model.geometry.base_joint[1,1]", 1e30)]),  # the message now says B came from model.*
]


def test_native_ladrc_refuses_a_step_that_leaves_its_command_infinite(native):
    md, folder = native["LADRCNative"]
    assert check_native(md, folder, [("omega_o", 1.0)], HUGE_INPUT) == "discarded"


@pytest.mark.parametrize("name,values", NATIVE_REGRESSIONS, ids=[f"{n}-{v[-1][0]}" for n, v in NATIVE_REGRESSIONS])
def test_native_regressions(native, name, values):
    md, folder = native[name]
    assert check_native(md, folder, values) in ("refused", "accepted", "discarded")
