"""The plant FMU, built with pythonfmu and run under fmpy like any FMI tool would."""
import xml.etree.ElementTree as ET
import zipfile

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from stewart_model import Dynamics, Platform
from stewart_model.linearize import base_frequency_response, linearize

pytestmark = pytest.mark.fmu
H = 5e-4


@pytest.fixture(scope="module")
def plant_fmu(build):
    return build("StewartPlatform")


@pytest.fixture(scope="module")
def md(plant_fmu):
    return read_model_description(plant_fmu)


class Slave:
    """A small fmpy FMU2Slave wrapper addressing variables by name."""

    def __init__(self, path, md, start=None, strings=None, integers=None):
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.log = []
        self.f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                           instanceName="plant")
        self.f.instantiate(loggingOn=False, callbacks=None)
        self.f.setupExperiment(startTime=0.0)
        self.f.enterInitializationMode()
        for name, value in (start or {}).items():
            self.f.setReal([self.vr[name]], [value])
        for name, value in (strings or {}).items():
            self.f.setString([self.vr[name]], [value])
        for name, value in (integers or {}).items():
            self.f.setInteger([self.vr[name]], [value])

    def exit(self):
        self.f.exitInitializationMode()
        return self

    def set(self, names, values):
        self.f.setReal([self.vr[n] for n in names], list(values))

    def get(self, names):
        return np.array(self.f.getReal([self.vr[n] for n in names]))

    def close(self):
        try:
            self.f.terminate()
        finally:
            self.f.freeInstance()


BASE = [f"base.{q}[1]" for q in ("pose", "velocity", "acceleration", "jerk", "snap")]


def base_sine(t, amp, w):
    return [amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w**2 * np.sin(w * t),
            -amp * w**3 * np.cos(w * t), amp * w**4 * np.sin(w * t)]


def test_validates_clean(plant_fmu):
    assert validate_fmu(str(plant_fmu)) == []


def test_every_real_has_a_unit_and_a_description(md):
    for v in md.modelVariables:
        if v.type == "Real":
            assert v.description, v.name
            pose_angle = any(v.name.startswith(p) and v.name.endswith(("[4]", "[5]", "[6]")) for p in ("payload.", "base."))
            assert v.unit, f"{v.name} has no unit"
            if pose_angle and "wrench" not in v.name:
                assert v.unit.startswith("rad"), v.name
    units = {u.name for u in md.unitDefinitions}
    assert {"m", "rad", "N", "m/s2", "rad/s4"} <= units


def test_outputs_declare_no_direct_feedthrough(plant_fmu):
    with zipfile.ZipFile(plant_fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    outputs = root.find("ModelStructure/Outputs")
    assert len(outputs) == 30
    assert all(u.get("dependencies") == "" for u in outputs)
    init = root.find("ModelStructure/InitialUnknowns")
    assert len(init) == 30
    names = [sv.get("name") for sv in root.find("ModelVariables")]
    deps_of_pose = next(u for u in init if names[int(u.get("index")) - 1] == "payload.pose[1]").get("dependencies")
    assert {names[int(i) - 1] for i in deps_of_pose.split()} == {f"initial.pose[{i}]" for i in range(1, 7)}


@pytest.mark.parametrize("w", [30.0, 60.6, 116.0, 600.0], ids=lambda w: f"w{w:g}")
def test_open_loop_sine_matches_the_analytic_transmissibility(plant_fmu, md, w):
    """Plant alone under a base sine (exact derivatives at t_k): the steady-state x response equals the
    continuous linear transmissibility within 0.02 dB and 0.3 deg."""
    s = Slave(plant_fmu, md).exit()
    amp = 1e-5
    n_settle = int(6.0 / H)
    n_fit = int(round(4 * 2 * np.pi / w / H))
    ys = np.empty(n_fit)
    try:
        for k in range(n_settle + n_fit):
            s.set(BASE, base_sine(k * H, amp, w))
            s.f.doStep(k * H, H)
            if k >= n_settle:
                ys[k - n_settle] = s.get(["payload.pose[1]"])[0]
    finally:
        s.close()
    t = (np.arange(n_settle, n_settle + n_fit) + 1) * H
    M = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    c = np.linalg.lstsq(M, ys, rcond=None)[0]
    T_meas = (c[0] + 1j * c[1]) / amp
    T = base_frequency_response(linearize(Dynamics(Platform.from_calibration())), [w], 0)[0, 0]
    assert 20 * np.log10(abs(T_meas) / abs(T)) == pytest.approx(0.0, abs=0.02)
    assert np.degrees(np.angle(T_meas / T)) == pytest.approx(0.0, abs=0.3)


def _run(path, md, mode, n, forces):
    s = Slave(path, md, strings={"solver.mode": mode}, integers={"solver.substeps": 2}).exit()
    out = []
    try:
        for k in range(n):
            s.set([f"leg.force[{i}]" for i in range(1, 7)], forces)
            s.set(BASE, base_sine(k * H, 1e-5, 200.0))
            s.f.doStep(k * H, H)
            out.append(s.get([f"payload.pose[{i}]" for i in range(1, 7)] + ["leg.length[1]"]))
    finally:
        s.close()
    return np.array(out)


def test_nonlinear_mode_agrees_with_linear_mode_at_small_amplitude(plant_fmu, md):
    forces = [0.02, -0.01, 0.015, 0.0, -0.02, 0.01]
    lin = _run(plant_fmu, md, "linear", 200, forces)
    nl = _run(plant_fmu, md, "nonlinear", 200, forces)
    scale = np.abs(lin[:, :6]).max()
    assert scale > 1e-7
    assert np.abs(nl[:, :6] - lin[:, :6]).max() < 1e-4 * scale
    assert np.abs(nl[:, 6] - lin[:, 6]).max() < 1e-4 * np.abs(lin[:, 6] - 0.4).max()


@pytest.mark.parametrize("mode", ["linear", "nonlinear"])
def test_state_rollback_is_exact(plant_fmu, md, mode):
    s = Slave(plant_fmu, md, strings={"solver.mode": mode}).exit()
    names = [f"payload.pose[{i}]" for i in range(1, 7)]
    try:
        for k in range(20):
            s.set(["leg.force[1]", "base.pose[1]"], [1.0, 1e-5 * k])
            s.f.doStep(k * H, H)
        state = s.f.getFMUstate()
        first = []
        for k in range(20, 40):
            s.set(["leg.force[1]"], [np.sin(k)])
            s.f.doStep(k * H, H)
            first.append(s.get(names))
        s.f.setFMUstate(state)
        again = []
        for k in range(20, 40):
            s.set(["leg.force[1]"], [np.sin(k)])
            s.f.doStep(k * H, H)
            again.append(s.get(names))
        # serialised state round trip
        blob = s.f.serializeFMUstate(state)
        s.f.freeFMUstate(state)
        state2 = s.f.deSerializeFMUstate(blob)
        s.f.setFMUstate(state2)
        third = []
        for k in range(20, 40):
            s.set(["leg.force[1]"], [np.sin(k)])
            s.f.doStep(k * H, H)
            third.append(s.get(names))
        s.f.freeFMUstate(state2)
    finally:
        s.close()
    assert np.array_equal(np.array(first), np.array(again))
    assert np.array_equal(np.array(first), np.array(third))
    assert np.abs(np.array(first)).max() > 0


def _log_collector():
    messages = []

    def logger(component, instance, status, category, message):
        messages.append(message.decode() if isinstance(message, bytes) else str(message))

    return messages, logger


def _instantiate_with_log(path, md):
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \
        fmi2CallbackFreeMemoryTYPE
    import ctypes
    messages, logger = _log_collector()
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier="StewartPlatform", instanceName="plant")
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(logger)
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: ctypes.c_void_p(0))
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: None)
    f._callbacks = callbacks  # keep alive
    f.instantiate(loggingOn=True, callbacks=callbacks)
    return f, messages


@pytest.mark.parametrize("name, value, fragment", [
    ("payload.mass", -1.0, "payload.mass"),
    ("payload.inertia[3,3]", -0.08, "payload.inertia"),
    ("leg.stiffness[2]", 0.0, "leg.stiffness[2]"),
    ("geometry.payload_joint[1,1]", float("nan"), "geometry.payload_joint"),
], ids=["mass", "inertia", "stiffness", "nan-joint"])
def test_bad_parameters_are_refused_at_initialization(plant_fmu, md, name, value, fragment):
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f, messages = _instantiate_with_log(plant_fmu, md)
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setReal([vr[name]], [value])
    with pytest.raises(FMICallException):
        f.exitInitializationMode()
    f.freeInstance()
    text = "\n".join(messages)
    assert fragment in text and ("invalid" in text or "must" in text), text


def test_nan_input_ends_the_step_with_discard_and_names_it(plant_fmu, md):
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f, messages = _instantiate_with_log(plant_fmu, md)
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    f.doStep(0.0, H)
    f.setReal([vr["base.velocity[3]"]], [float("nan")])
    with pytest.raises(FMICallException) as e:
        f.doStep(H, H)
    assert e.value.status == 2  # fmi2Discard
    f.terminate()  # still allowed after Discard
    f.freeInstance()
    text = "\n".join(messages)
    assert "input base.velocity[3] = nan is not finite" in text and "t = 0.0005" in text, text


def test_runs_alone_under_fmpy_simulate_fmu_with_an_input_table(plant_fmu):
    """The plant open loop under a base sine, the way an fmpy user would drive it."""
    w, amp = 60.6, 1e-4
    t = np.arange(0, 2.0 + H, H)
    dtype = [("time", float)] + [(n, float) for n in BASE]
    table = np.array(list(zip(t, *[np.array(c) for c in base_sine(t, amp, w)])), dtype=dtype)
    res = simulate_fmu(str(plant_fmu), stop_time=2.0, output_interval=H, input=table,
                       output=["payload.pose[1]", "leg.length[1]"])
    assert res["time"][-1] == pytest.approx(2.0)
    assert np.abs(res["payload.pose[1]"]).max() > 5 * amp  # resonance builds up (24.6 dB at steady state)
