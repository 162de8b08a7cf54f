"""The base-excitation FMU, built with pythonfmu and run under fmpy like any FMI tool would.

The reference is stewart_excitation evaluated at the communication points
t_k = t0 + k h, computed by count, never accumulated.
"""
from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.validation import validate_fmu

from stewart_excitation.factory import make_signal

pytestmark = pytest.mark.fmu
H = 5e-4
QUANTITIES = ("pose", "velocity", "acceleration", "jerk", "snap")
OUTPUTS = [f"base.{q}[{i}]" for q in QUANTITIES for i in range(1, 7)]  # row-major: quantity, axis
UNITS = {  # fmus/INTERFACE.md, "Excitation: BaseExcitation"
    "pose": ["m"] * 3 + ["rad"] * 3,
    "velocity": ["m/s"] * 3 + ["rad/s"] * 3,
    "acceleration": ["m/s2"] * 3 + ["rad/s2"] * 3,
    "jerk": ["m/s3"] * 3 + ["rad/s3"] * 3,
    "snap": ["m/s4"] * 3 + ["rad/s4"] * 3,
}
AXIS_DEPENDENT = ("amplitude", "random.rms")  # unit of base.pose[axis]: no FMI unit


@pytest.fixture(scope="module")
def fmu(build):
    return build("BaseExcitation")


@pytest.fixture(scope="module")
def md(fmu):
    return read_model_description(fmu)


@pytest.fixture(scope="module")
def unzipped(fmu):
    return extract(fmu)


class Slave:
    """fmpy FMU2Slave of BaseExcitation, addressing variables by name and keeping the log."""

    def __init__(self, md, unzipped, start_values=None, t0=0.0):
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
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="BaseExcitation",
                           instanceName="excitation")
        self.f.instantiate(loggingOn=True, callbacks=cb)
        for name, value in (start_values or {}).items():
            setter = {"Real": self.f.setReal, "Integer": self.f.setInteger, "String": self.f.setString}
            setter[self.types[name]]([self.vr[name]], [value])
        self.f.setupExperiment(startTime=t0)
        self.out = [self.vr[n] for n in OUTPUTS]

    def outputs(self) -> np.ndarray:
        """All 30 outputs as a (5, 6) array: quantity x axis."""
        return np.array(self.f.getReal(self.out)).reshape(5, 6)

    def close(self):
        try:
            self.f.terminate()
        finally:
            self.f.freeInstance()


def expected(signal, axis, offset, t):
    """(5, 6) outputs at time t: the signal's derivatives on `axis`, `offset` as the pose elsewhere."""
    y = np.zeros((5, 6))
    y[0] = offset
    y[:, axis - 1] += np.array(signal.derivatives(float(t)))
    return y


# ---------------------------------------------------------------------------- model description
def test_validates_clean(fmu):
    assert validate_fmu(str(fmu)) == []


def test_every_real_has_a_unit_and_a_description(md):
    defined = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        if v.type != "Real":
            continue
        assert v.description, v.name
        if v.name in AXIS_DEPENDENT:
            # one FMI unit cannot be m for axes 1-3 and rad for 4-6: none rather than a wrong one
            assert v.unit is None and "m for axis 1-3, rad for axis 4-6" in v.description, v.name
        else:
            assert v.unit in defined, v.name


@pytest.mark.parametrize("quantity", QUANTITIES)
def test_output_units_follow_the_interface(md, quantity):
    by_name = {v.name: v for v in md.modelVariables}
    for i, unit in enumerate(UNITS[quantity], start=1):
        v = by_name[f"base.{quantity}[{i}]"]
        assert (v.causality, v.variability, v.unit) == ("output", "continuous", unit)


def test_no_inputs_and_outputs_without_dependencies(md):
    assert not [v for v in md.modelVariables if v.causality == "input"]
    outs = {u.variable.name: u for u in md.outputs}
    assert sorted(outs) == sorted(OUTPUTS)
    assert all(u.dependencies == [] for u in outs.values())
    init = {u.variable.name for u in md.initialUnknowns}
    assert set(OUTPUTS) <= init
    assert float(md.defaultExperiment.stepSize) == H


# ---------------------------------------------------------------------------- stepping at 2 kHz
RUNS = {  # id: (FMU start values, signal to compare with, axis, offset, start time t0, steps)
    "none-with-offset": (
        {"signal": "none", "axis": 2, "offset[2]": 1e-3, "offset[6]": -2e-3},
        make_signal("none"), 2, [0, 1e-3, 0, 0, 0, -2e-3], 0.0, 200),
    "sine-fig7": (
        {"signal": "sine", "axis": 1, "amplitude": 1e-4, "frequency": 60.6},
        make_signal("sine", amplitude=1e-4, frequency=60.6), 1, [0] * 6, 0.0, 2000),
    "sine-pitch-phase-start": (
        {"signal": "sine", "axis": 5, "amplitude": 2e-3, "frequency": 300.0, "phase": 0.7, "start_time": 0.05,
         "offset[5]": 1e-2},
        make_signal("sine", amplitude=2e-3, frequency=300.0, phase=0.7, start=0.05), 5,
        [0, 0, 0, 0, 1e-2, 0], 0.0, 600),
    "pulse-ideal-fig8": (
        {"signal": "pulse", "axis": 3, "amplitude": 1e-3, "start_time": 0.1, "pulse.width": 1e-3},
        make_signal("pulse", amplitude=1e-3, width=1e-3, start=0.1), 3, [0] * 6, 0.0, 400),
    "pulse-smooth": (
        {"signal": "pulse", "axis": 2, "amplitude": -1e-3, "start_time": 0.1, "pulse.width": 4e-3,
         "pulse.edge": 2e-3},
        make_signal("pulse", amplitude=-1e-3, width=4e-3, start=0.1, edge=2e-3), 2, [0] * 6, 0.0, 400),
    "sweep-log-yaw": (
        {"signal": "sweep", "axis": 6, "amplitude": 1e-4, "sweep.w_start": 10.0, "sweep.w_stop": 1000.0,
         "sweep.duration": 0.8, "start_time": 0.1},
        make_signal("sweep", amplitude=1e-4, w_start=10.0, w_stop=1000.0, duration=0.8, start=0.1), 6,
        [0] * 6, 0.0, 2000),
    "sweep-linear-from-t0": (
        {"signal": "sweep", "axis": 4, "amplitude": 1e-4, "sweep.w_start": 5.0, "sweep.w_stop": 200.0,
         "sweep.duration": 0.5, "sweep.law": "linear", "start_time": 0.25},
        make_signal("sweep", amplitude=1e-4, w_start=5.0, w_stop=200.0, duration=0.5, law="linear", start=0.25),
        4, [0] * 6, 0.25, 1200),
    "random-log": (
        {"signal": "random", "axis": 1, "random.rms": 1e-5, "random.w_min": 10.0, "random.w_max": 1000.0,
         "random.lines": 100, "random.seed": 11},
        make_signal("random", rms=1e-5, w_min=10.0, w_max=1000.0, n_lines=100, seed=11), 1, [0] * 6, 0.0, 1000),
    "random-linear-period": (
        {"signal": "random", "axis": 3, "random.rms": 1e-5, "random.w_min": 5.0, "random.w_max": 500.0,
         "random.lines": 30, "random.seed": 0, "random.spacing": "linear", "random.period": 5.0},
        make_signal("random", rms=1e-5, w_min=5.0, w_max=500.0, n_lines=30, seed=0, spacing="linear", period=5.0),
        3, [0] * 6, 0.0, 600),
}


def _tolerance(signal, axis, offset, t):
    """Per quantity: 1e-11 of the largest magnitude over the run (a few ulp of time)."""
    y = np.array([expected(signal, axis, offset, tk) for tk in t])
    return 1e-11 * np.maximum(np.abs(y).max(axis=(0, 2)), 1e-300)[:, None]


@pytest.mark.parametrize("run", list(RUNS), ids=list(RUNS))
def test_outputs_are_the_signal_at_each_communication_point(md, unzipped, run):
    start, signal, axis, offset, t0, n = RUNS[run]
    t = t0 + H * np.arange(n + 1)
    tol = _tolerance(signal, axis, offset, t)
    s = Slave(md, unzipped, start, t0=t0)
    try:
        s.f.enterInitializationMode()
        np.testing.assert_allclose(s.outputs(), expected(signal, axis, offset, t0), rtol=0, atol=0)
        s.f.exitInitializationMode()
        np.testing.assert_allclose(s.outputs(), expected(signal, axis, offset, t0), rtol=0, atol=0)
        worst = np.zeros((5, 1))
        for k in range(n):
            s.f.doStep(currentCommunicationPoint=t[k], communicationStepSize=H)
            err = np.abs(s.outputs() - expected(signal, axis, offset, t[k + 1]))
            worst = np.maximum(worst, err.max(axis=1, keepdims=True))
        assert np.all(worst <= tol), (worst.ravel(), tol.ravel())
    finally:
        s.close()
    assert not s.log, s.log


def test_pulse_is_on_for_exactly_two_communication_points(md, unzipped):
    """The Fig. 8 pulse: 1 ms at t = 0.1 s is the points 0.1 and 0.1005 at h = 0.5 ms."""
    s = Slave(md, unzipped, RUNS["pulse-ideal-fig8"][0])
    try:
        s.f.enterInitializationMode()
        s.f.exitInitializationMode()
        on = []
        for k in range(400):
            s.f.doStep(k * H, H)
            if s.outputs()[0, 2] != 0.0:
                on.append(k + 1)
    finally:
        s.close()
    assert on == [200, 201]


def test_variable_step_size_evaluates_at_the_end_of_each_step(md, unzipped):
    start, signal, axis, offset, _, _ = RUNS["sine-fig7"]
    steps = [1e-4, 7e-4, 2.5e-3, 3e-5, 1e-2]
    s = Slave(md, unzipped, start)
    try:
        s.f.enterInitializationMode()
        s.f.exitInitializationMode()
        t = 0.0
        for h in steps:
            s.f.doStep(t, h)
            t = t + h
            np.testing.assert_allclose(s.outputs(), expected(signal, axis, offset, t), rtol=0, atol=1e-15)
    finally:
        s.close()


@pytest.mark.parametrize("serialize", [False, True], ids=["get-set", "serialized"])
def test_state_rollback_is_exact(md, unzipped, serialize):
    s = Slave(md, unzipped, RUNS["random-log"][0])
    try:
        s.f.enterInitializationMode()
        s.f.exitInitializationMode()
        for k in range(50):
            s.f.doStep(k * H, H)
        state = s.f.getFMUstate()
        if serialize:
            blob = s.f.serializeFMUstate(state)
            s.f.freeFMUstate(state)
            state = s.f.deSerializeFMUstate(blob)
        snapshot = s.outputs()
        first = []
        for k in range(50, 80):
            s.f.doStep(k * H, H)
            first.append(s.outputs())
        s.f.setFMUstate(state)
        np.testing.assert_array_equal(s.outputs(), snapshot)
        again = []
        for k in range(50, 80):
            s.f.doStep(k * H, H)
            again.append(s.outputs())
        s.f.freeFMUstate(state)
    finally:
        s.close()
    np.testing.assert_array_equal(np.array(first), np.array(again))
    assert np.abs(np.array(first)).max() > 0


# ---------------------------------------------------------------------------- under simulate_fmu
SIMULATED = ["sine-fig7", "pulse-ideal-fig8", "pulse-smooth", "sweep-log-yaw", "random-log"]


@pytest.mark.parametrize("run", SIMULATED, ids=SIMULATED)
def test_runs_alone_under_simulate_fmu(fmu, run):
    start, signal, axis, offset, _, _ = RUNS[run]
    stop = 0.5
    names = [f"base.{q}[{axis}]" for q in QUANTITIES]
    res = simulate_fmu(str(fmu), start_time=0.0, stop_time=stop, output_interval=H, start_values=start,
                       output=names)
    assert res.size == round(stop / H) + 1
    np.testing.assert_allclose(res["time"], H * np.arange(res.size), rtol=0, atol=1e-12)
    want = signal.derivatives(res["time"])
    for name, w in zip(names, want):
        scale = max(np.abs(w).max(), 1e-300)
        np.testing.assert_allclose(res[name] - (offset[axis - 1] if "pose" in name else 0.0), w,
                                   rtol=0, atol=1e-11 * scale, err_msg=name)
    if run == "pulse-ideal-fig8":
        assert np.flatnonzero(res[names[0]]).tolist() == [200, 201]


# ---------------------------------------------------------------------------- refusals
REFUSED = {  # id: (start values, the parameter the log must name, its value as logged)
    "pulse-edge-beyond-width": ({"signal": "pulse", "pulse.edge": 2e-3}, "pulse.edge", "0.002"),
    "pulse-width-zero": ({"signal": "pulse", "pulse.width": 0.0}, "pulse.width", "0.0"),
    "axis-7": ({"signal": "sine", "axis": 7}, "axis", "7"),
    "axis-0-even-without-signal": ({"axis": 0}, "axis", "0"),
    "unknown-signal": ({"signal": "square"}, "signal", "'square'"),
    "sine-frequency-negative": ({"signal": "sine", "frequency": -1.0}, "frequency", "-1.0"),
    "sweep-law-unknown": ({"signal": "sweep", "sweep.law": "cubic"}, "sweep.law", "'cubic'"),
    "sweep-log-from-zero": ({"signal": "sweep", "sweep.w_start": 0.0}, "sweep.w_start", "0.0"),
    "random-no-lines": ({"signal": "random", "random.lines": 0}, "random.lines", "0"),
    "random-seed-negative": ({"signal": "random", "random.seed": -1}, "random.seed", "-1"),
    "random-period-negative": ({"signal": "random", "random.period": -1.0}, "random.period", "-1.0"),
    "random-period-too-short": ({"signal": "random", "random.period": 0.1}, "random.lines", "100"),
    "offset-nan": ({"signal": "none", "offset[2]": math.nan}, "offset[2]", "nan"),
}


@pytest.mark.parametrize("case", list(REFUSED), ids=list(REFUSED))
def test_bad_parameter_is_refused_with_its_name_in_the_log(md, unzipped, case):
    start, name, value = REFUSED[case]
    s = Slave(md, unzipped, start)
    s.f.enterInitializationMode()
    with pytest.raises(FMICallException) as e:
        s.f.exitInitializationMode()
    assert e.value.status == 3  # fmi2Error: the FMI layer maps the slave's exception (INTERFACE.md)
    s.f.freeInstance()
    text = "\n".join(s.log)
    assert f"parameter {name} = {value} is invalid: must" in text, text


HOST_SCRIPT = r"""
import gc, os, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
md = read_model_description(path)
vr = {v.name: v.valueReference for v in md.modelVariables}
where = extract(path)

def run(axis):
    f = FMU2Slave(guid=md.guid, unzipDirectory=where, modelIdentifier="BaseExcitation", instanceName="x")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.setInteger([vr["axis"]], [axis])
    f.enterInitializationMode()
    try:
        f.exitInitializationMode()
        f.doStep(0.0, 5e-4)
        f.terminate()
    except Exception:
        pass
    f.freeInstance()

for k in range(20):
    run(9)          # refused: fmi2Error, then fmi2FreeInstance
    gc.collect()
run(1)              # and a good instance still runs
gc.collect()
print("healthy", flush=True)
"""


def test_refusals_leave_the_host_process_healthy(fmu, tmp_path):
    """20 refusals then a good run in one plain fmpy process that exits normally: status 0.

    (pythonfmu 0.7.0's binary over-released the slave after an exception and corrupted the
    heap at exit; the project's FMI layer does neither.)
    """
    import subprocess
    import sys

    script = tmp_path / "host.py"
    script.write_text(HOST_SCRIPT)
    done = subprocess.run([sys.executable, str(script), str(fmu)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0 and "healthy" in done.stdout, (done.returncode, done.stderr[-2000:])
