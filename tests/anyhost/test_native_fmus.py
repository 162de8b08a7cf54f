"""The native FMUs (C only): libc and libm, fmpy validation, a bare C host, the Python twin's numbers,
and FMI errors where the Python FMUs can only raise: fmi2Error for refusals and misuse, fmi2Discard
for a bad input with the time in the message, FMU states that round-trip exactly.
"""
from __future__ import annotations

import ctypes
import subprocess
import zipfile
from ctypes import byref, c_char_p, c_double, c_int, c_uint, c_void_p

import numpy as np
import pytest

from anyhost_testkit import (REPO, STEP, HostFMU, first_differences, fmpy_replay, parameter_args, read_output_csv,
                             write_input_csv)

pytestmark = pytest.mark.fmu

NATIVE = {"plant": "StewartPlatformNative", "controller": "LADRCNative"}
OK, DISCARD, ERROR = 0, 2, 3


@pytest.fixture(scope="module")
def native_fmus(tmp_path_factory):
    """``{component: (fmu path, HostFMU)}``: the native FMUs, built into a folder of their own."""
    from fmpy import read_model_description

    from stewart_cosim.native_fmus import build_native_fmu

    out = {}
    root = tmp_path_factory.mktemp("native_extracted")
    build = tmp_path_factory.mktemp("native_build")
    for component, ident in NATIVE.items():
        fmu = build_native_fmu(ident, build)
        folder = root / ident
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder)
        md = read_model_description(str(folder / "modelDescription.xml"), validate=False)
        out[component] = (fmu, HostFMU(component, folder, ident, md.guid, {v.name: v for v in md.modelVariables}))
    return out


@pytest.mark.parametrize("component", list(NATIVE), ids=list(NATIVE.values()))
def test_the_binary_needs_libc_and_libm_only_and_validates(native_fmus, component):
    from stewart_cosim.build import check_fmu

    fmu, host = native_fmus[component]
    lib = host.directory / "binaries" / "linux64" / f"{host.model_identifier}.so"
    dynamic = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True, check=True).stdout
    needed = sorted(line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line)
    assert needed == ["libc.so.6", "libm.so.6"], needed
    assert check_fmu(fmu) == []
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    assert all(any(n == f"sources/{s}" for n in names) for s in ("fmi2_native.c", "native_vars.h", "plant_core.c"))
    assert not any(n.startswith("resources/") for n in names), "a native FMU carries no Python"


@pytest.mark.parametrize("component", list(NATIVE), ids=list(NATIVE.values()))
def test_a_bare_c_host_gives_fmpys_numbers_bit_for_bit(native_fmus, component, system_parameters, fmpy_reference,
                                                       run_host, tmp_path):
    """The closed-loop inputs replayed by the C host (empty environment) and by fmpy: the same doubles."""
    _, fmu = native_fmus[component]
    names, inputs, _ = fmpy_reference(component)
    parameters = system_parameters[component]  # the twin's value references are the native FMU's
    expected = fmpy_replay(fmu, parameters, names, inputs, fmu.outputs)
    in_csv = write_input_csv(tmp_path / "in.csv", fmu, names, inputs)
    out_csv = tmp_path / "out.csv"
    run = run_host("replay", *parameter_args(parameters), *fmu.replay_args, repr(STEP), len(inputs), in_csv, out_csv,
                   ",".join(str(fmu.vr(n)) for n in fmu.outputs))
    assert run.returncode == 0, run.describe()
    _, rows = read_output_csv(out_csv)
    got = rows[:, 1:]
    assert np.any(expected != 0.0)
    assert np.array_equal(got, expected), first_differences(got, expected, fmu.outputs)


@pytest.mark.parametrize("component", list(NATIVE), ids=list(NATIVE.values()))
def test_the_native_fmu_gives_its_python_twins_outputs(native_fmus, component, host_fmus, system_parameters,
                                                       fmpy_reference):
    """Same inputs, same parameters: the controller to 1e-12 relative; the plant against the Python
    plant in nonlinear mode (both step the same generated C)."""
    _, fmu = native_fmus[component]
    names, inputs, _ = fmpy_reference(component)
    python = host_fmus[component]
    params = list(system_parameters[component])
    if component == "plant":
        params.append(("String", python.vr("solver.mode"), "nonlinear"))
    twin = fmpy_replay(python, params, names, inputs, python.outputs)
    native = fmpy_replay(fmu, system_parameters[component], names, inputs, fmu.outputs)
    assert python.outputs == fmu.outputs
    scale = np.abs(twin).max(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    assert np.max(np.abs(native - twin) / scale.max()) <= 1e-12


# --------------------------------------------------------------------------- FMI errors, from ctypes
class Raw:
    """One native FMU instance driven through its raw FMI functions, collecting the log."""

    def __init__(self, host: HostFMU, fmu_type: int = 1):
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)

        self.host = host
        self.log = []
        self.lib = ctypes.CDLL(str(host.directory / "binaries" / "linux64" / f"{host.model_identifier}.so"))

        def logger(env, name, status, category, message):
            self.log.append((status, (message or b"").decode()))

        self._cb = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(logger)
        self._cb.logger = self._logger
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: None)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: None)
        f = self.lib.fmi2Instantiate
        f.restype = c_void_p
        f.argtypes = [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]
        self.c = c_void_p(f(b"x", fmu_type, host.guid.encode(), b"file:///nowhere", ctypes.cast(byref(self._cb), c_void_p),
                            0, 1))
        assert self.c, self.log
        for name, args in {"fmi2SetupExperiment": [c_void_p, c_int, c_double, c_double, c_int, c_double],
                           "fmi2DoStep": [c_void_p, c_double, c_double, c_int]}.items():
            getattr(self.lib, name).argtypes = args

    @property
    def text(self) -> str:
        return "\n".join(m for _, m in self.log)

    def call(self, name, *args):
        return getattr(self.lib, name)(self.c, *args)

    def set_real(self, names, values):
        vr = (c_uint * len(names))(*[self.host.vr(n) for n in names])
        return self.call("fmi2SetReal", vr, len(names), (c_double * len(names))(*values))

    def set_string(self, name, value):
        return self.call("fmi2SetString", (c_uint * 1)(self.host.vr(name)), 1, (c_char_p * 1)(value.encode()))

    def get_real(self, names):
        vr = (c_uint * len(names))(*[self.host.vr(n) for n in names])
        out = (c_double * len(names))()
        assert self.call("fmi2GetReal", vr, len(names), out) == OK, self.text
        return list(out)

    def init(self):
        assert self.call("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == OK, self.text
        assert self.call("fmi2EnterInitializationMode") == OK, self.text
        return self.call("fmi2ExitInitializationMode")

    def step(self, k):
        return self.call("fmi2DoStep", k * STEP, STEP, 1)

    def free(self):
        self.call("fmi2FreeInstance")


@pytest.mark.parametrize("component, name, value, fragment", [
    ("controller", "omega_o", 0.0, "parameter omega_o = 0.0 is invalid: observer bandwidth [rad/s]: must be finite"),
    ("controller", "model.mass_scale", -1.0, "parameter model.mass_scale = -1 is invalid: must be finite and > 0"),
    ("controller", "sample_period", float("nan"), "parameter sample_period = nan is invalid: must be finite"),
    ("plant", "payload.mass", -1.0, "parameter payload.mass = -1.0 is invalid: must be finite and > 0"),
    ("plant", "initial.pose[1]", 1.0, "parameter initial.pose = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0] is invalid"),
], ids=["omega_o-zero", "mass_scale-negative", "sample_period-nan", "plant-mass-negative", "initial-pose-far"])
def test_bad_parameters_are_refused_with_fmi2Error_naming_them(native_fmus, component, name, value, fragment):
    s = Raw(native_fmus[component][1])
    try:
        assert s.set_real([name], [value]) == OK
        assert s.init() == ERROR
        assert fragment in s.text, s.text
        assert s.step(0) == ERROR and "not allowed in the error state" in s.text  # no step after the refusal
    finally:
        s.free()


# --------------------------------------------------------------------------- the plant's twin verdicts
def _trial_values(start: float):
    """What a user might set a platform parameter to, by mistake or not: zero, its opposite (or -1),
    NaN, infinity, a thousand times it (or 1000)."""
    return sorted({0.0, -start if start else -1.0, float("nan"), float("inf"), 1e3 * start if start else 1e3},
                  key=repr)


@pytest.fixture(scope="module")
def python_plant(host_fmus):
    """``verdict(name, value)``: ``None`` if the Python plant accepts ``name = value`` at the end of
    initialization, else its refusal's text. The slave class the Python FMU runs, over that FMU's own
    resources (its compiled plant core: the equilibrium the native plant computes)."""
    import sys

    for d in ("fmus/common", "fmus/plant"):
        if str(REPO / d) not in sys.path:
            sys.path.insert(0, str(REPO / d))
    import StewartPlatform

    resources = str(host_fmus["plant"].directory / "resources")

    def verdict(name, value):
        s = StewartPlatform.StewartPlatform(instance_name="plant", resources=resources)
        assert s._plant_core()[0] is not None, "the Python plant runs without its compiled core"
        s.enter_initialization_mode()
        s.set_real([s.vr(name)], [value])
        try:
            s.exit_initialization_mode()
        except Exception as e:  # ParameterError: the text its FMU logs
            return str(e)
        return None

    return verdict


def _native_verdict(host, name, value):
    s = Raw(host)
    try:
        assert s.set_real([name], [value]) == OK
        status = s.init()
        assert status in (OK, ERROR), s.text
        return None if status == OK else s.text
    finally:
        s.free()


def test_the_native_plant_refuses_what_the_python_plant_refuses_with_its_message(native_fmus, python_plant):
    """Every scalar of the platform parameter table, and elements of the initial pose and velocity,
    each set alone to each of five trial values: the
    native plant accepts exactly what the Python plant accepts, and refuses the rest with the Python
    plant's message (values as repr writes them, the renamed leg inertias, the missing equilibrium
    with its residual and the parameters changed). Before platform_check.h, 284 of the 405 cases
    differed: 95 accepted by the native plant only (zero stiffness, negative inertia, ...)."""
    from stewart_model.parameter_table import scalar_names

    host = native_fmus["plant"][1]
    refused, accepted, differ = [], [], []
    for name in scalar_names() + ["initial.pose[1]", "initial.pose[5]", "initial.velocity[1]", "initial.velocity[6]"]:
        for value in _trial_values(float(host.variables[name].start or 0.0)):
            python, native = python_plant(name, value), _native_verdict(host, name, value)
            (accepted if python is None else refused).append((name, value))
            if (python is None) != (native is None) or (python is not None and
                                                        f"fmi2ExitInitializationMode: {python}" not in native):
                differ.append(f"{name} = {value!r}:\n  Python: {python}\n  native: {native}")
    assert not differ, f"{len(differ)} of {len(refused) + len(accepted)} verdicts differ:\n" + "\n".join(differ[:8])
    # the trials reach every kind of refusal, and acceptance too
    texts = {python_plant(n, v) for n, v in refused}
    for kind in ("must be finite and > 0", "every entry must be finite", "must be symmetric",
                 "no static equilibrium found", "leg.upper.inertia_axial", "must not exceed twice the longest",
                 "initial.pose = [", "initial.velocity = ["):
        assert any(kind in t for t in texts), kind
    assert len(accepted) > 50


def test_the_native_plant_refuses_a_singular_joint_layout_as_the_python_plant(native_fmus, python_plant):
    """Every payload joint moved onto joint 1 (six legs through one point: no moment about it): the
    same refusal, its text to the condition number (whose digits depend on the SVD)."""
    host = native_fmus["plant"][1]
    names = [f"geometry.payload_joint[{i},{j}]" for i in range(2, 7) for j in (1, 2, 3)]
    values = [float(host.variables[f"geometry.payload_joint[1,{j}]"].start) for i in range(2, 7) for j in (1, 2, 3)]
    s = Raw(host)
    try:
        assert s.set_real(names, values) == OK
        assert s.init() == ERROR
        native = s.text
    finally:
        s.free()
    import StewartPlatform

    p = StewartPlatform.StewartPlatform(instance_name="plant", resources=str(host.directory / "resources"))
    p.enter_initialization_mode()
    p.set_real([p.vr(n) for n in names], values)
    with pytest.raises(Exception) as e:
        p.exit_initialization_mode()
    head = str(e.value).split("(condition number")[0]
    assert "geometry.home_position) makes H_p singular at the home pose" in head and head in native, \
        (str(e.value), native)


def test_the_model_exchange_plant_checks_its_parameters_as_the_co_simulation_one(tmp_path, python_plant):
    """StewartPlatformNativeME is the same model compiled for model exchange: a zero stiffness and a
    mover's centre of mass far beyond the leg are refused there with the Python plant's message too."""
    from fmpy import read_model_description

    from stewart_cosim.native_fmus import build_native_fmu

    folder = tmp_path / "me"
    with zipfile.ZipFile(build_native_fmu("StewartPlatformNativeME", tmp_path / "build")) as z:
        z.extractall(folder)
    md = read_model_description(str(folder / "modelDescription.xml"), validate=False)
    host = HostFMU("plant", folder, "StewartPlatformNativeME", md.guid, {v.name: v for v in md.modelVariables})
    for name, value in (("leg.stiffness[3]", 0.0), ("leg.upper.com_distance", 1e3)):
        s = Raw(host, fmu_type=0)
        try:
            assert s.set_real([name], [value]) == OK
            assert s.init() == ERROR
            assert f"fmi2ExitInitializationMode: {python_plant(name, value)}" in s.text, s.text
        finally:
            s.free()


def test_the_native_plant_refuses_the_linear_mode(native_fmus):
    s = Raw(native_fmus["plant"][1])
    try:
        assert s.set_string("solver.mode", "linear") == OK
        assert s.init() == ERROR
        assert "solver.mode = 'linear' is invalid: the native plant integrates the nonlinear dynamics only" in s.text
    finally:
        s.free()


@pytest.mark.parametrize("component, name", [("plant", "base.velocity[3]"), ("controller", "payload.pose[2]")],
                         ids=["plant", "controller"])
def test_a_nan_input_discards_the_step_with_the_time_and_changes_nothing(native_fmus, component, name):
    host = native_fmus[component][1]
    s = Raw(host)
    try:
        assert s.init() == OK
        drive = host.names("input")[0]
        for k in range(3):
            assert s.set_real([drive], [1e-4 * (k + 1)]) == OK and s.step(k) == OK, s.text
        before = s.get_real(host.outputs)
        assert s.set_real([name], [float("nan")]) == OK
        assert s.step(3) == DISCARD
        assert f"input {name} = nan is not finite in the step from t = 0.0015 s" in s.text, s.text
        assert s.get_real(host.outputs) == before
        assert s.set_real([name], [0.0]) == OK and s.step(3) == OK, s.text  # the step again, with a finite input
        assert s.call("fmi2Terminate") == OK
    finally:
        s.free()


@pytest.mark.parametrize("component", list(NATIVE), ids=list(NATIVE.values()))
def test_calls_out_of_order_and_unknown_references_are_fmi2Error(native_fmus, component):
    host = native_fmus[component][1]
    s = Raw(host)
    try:
        assert s.step(0) == ERROR and "fmi2DoStep is not allowed in the instantiated state" in s.text
        bad = (c_uint * 1)(10_000)
        assert s.call("fmi2GetReal", bad, 1, (c_double * 1)()) == ERROR and "unknown value reference 10000" in s.text
        assert s.init() == OK
        assert s.call("fmi2ExitInitializationMode") == ERROR
        fixed = next(n for n, v in host.variables.items() if v.causality == "parameter" and v.variability == "fixed"
                     and v.type == "Real")
        assert s.set_real([fixed], [1.0]) == ERROR and f"{fixed}" in s.text and "fixed parameter" in s.text
    finally:
        s.free()
    s = Raw(host)
    try:
        assert s.init() == OK
        assert s.call("fmi2DoStep", 0.0, -STEP, 1) == ERROR and "it must be a positive number" in s.text
        assert s.call("fmi2DoStep", 1.0, STEP, 1) == ERROR and "but the FMU is at t = 0" in s.text
    finally:
        s.free()


@pytest.mark.parametrize("component", list(NATIVE), ids=list(NATIVE.values()))
def test_fmu_state_round_trips_exactly_also_serialized(native_fmus, component):
    host = native_fmus[component][1]
    s = Raw(host)
    drive = host.names("input")[0]
    try:
        assert s.init() == OK

        def steps(k0, n):
            out = []
            for k in range(k0, k0 + n):
                assert s.set_real([drive], [1e-4 * np.sin(0.3 * k)]) == OK and s.step(k) == OK, s.text
                out.append(s.get_real(host.outputs))
            return out

        steps(0, 10)
        state = c_void_p()
        assert s.call("fmi2GetFMUstate", byref(state)) == OK
        first = steps(10, 10)
        assert s.call("fmi2SetFMUstate", state) == OK
        assert steps(10, 10) == first
        size = ctypes.c_size_t()
        assert s.call("fmi2SerializedFMUstateSize", state, byref(size)) == OK
        blob = (ctypes.c_char * size.value)()
        assert s.call("fmi2SerializeFMUstate", state, blob, size) == OK
        copy = c_void_p()
        assert s.call("fmi2DeSerializeFMUstate", blob, size, byref(copy)) == OK
        assert s.call("fmi2SetFMUstate", copy) == OK
        assert steps(10, 10) == first
        for st in (state, copy):
            assert s.call("fmi2FreeFMUstate", byref(st)) == OK
    finally:
        s.free()


# --------------------------------------------------------------------------- serialized states are checked
#: SerialHeader of fmus/native/native_state.h: magic[8], format u32, header_bytes u32, model[64], guid[64],
#: payload_bytes u64, checksum u64
FORMAT_AT, MODEL_AT, GUID_AT, HEADER_BYTES = 8, 16, 80, 160


def _serialized(s: "Raw"):
    state = c_void_p()
    assert s.call("fmi2GetFMUstate", byref(state)) == OK, s.text
    size = ctypes.c_size_t()
    assert s.call("fmi2SerializedFMUstateSize", state, byref(size)) == OK
    blob = (ctypes.c_char * size.value)()
    assert s.call("fmi2SerializeFMUstate", state, blob, size) == OK, s.text
    assert s.call("fmi2FreeFMUstate", byref(state)) == OK
    return bytes(blob)


def _deserialize(s: "Raw", data: bytes):
    buf = (ctypes.c_char * max(len(data), 1)).from_buffer_copy(data or b"\0")
    copy = c_void_p()
    status = s.call("fmi2DeSerializeFMUstate", buf, ctypes.c_size_t(len(data)), byref(copy))
    return status, copy


def _edit(data: bytes, at: int, new: bytes) -> bytes:
    return data[:at] + new + data[at + len(new):]


@pytest.fixture(scope="module")
def serialized_states(native_fmus):
    """``{component: bytes}``: a state of each native FMU after 5 steps, serialized."""
    out = {}
    for component in NATIVE:
        host = native_fmus[component][1]
        s = Raw(host)
        try:
            assert s.init() == OK
            for k in range(5):
                assert s.step(k) == OK, s.text
            out[component] = _serialized(s)
        finally:
            s.free()
    return out


@pytest.mark.parametrize("case, reason", [
    ("empty", "0 bytes are too few for a serialized state"),
    ("truncated", "a state of this FMU is"),
    ("one byte more", "a state of this FMU is"),
    ("no header", "no STWCSTAT header"),
    ("another format", "serialized in format 2"),
    ("another FMU's", "a state of the FMU"),
    ("another build's", "a state of another build of"),
    ("a flipped bit", "the bytes were altered"),
    ("the last byte altered", "the bytes were altered"),
])
@pytest.mark.parametrize("component", list(NATIVE), ids=list(NATIVE.values()))
def test_a_serialized_state_that_is_not_this_fmus_is_refused_and_changes_nothing(native_fmus, serialized_states,
                                                                                 component, case, reason):
    """fmi2DeSerializeFMUstate checks the header (magic, format, FMU, GUID, size) and the payload's checksum:
    fmi2Error with the reason, no state created, and the instance steps on as if nothing happened."""
    import struct

    host = native_fmus[component][1]
    good = serialized_states[component]
    other = serialized_states["controller" if component == "plant" else "plant"]
    data = {
        "empty": b"",
        "truncated": good[:-1],
        "one byte more": good + b"\0",
        "no header": _edit(good, 0, b"XTWCSTAT"),
        "another format": _edit(good, FORMAT_AT, struct.pack("=I", 2)),
        "another FMU's": other,
        "another build's": _edit(good, GUID_AT + 1, b"#"),
        "a flipped bit": _edit(good, HEADER_BYTES + 40, bytes([good[HEADER_BYTES + 40] ^ 0x01])),
        "the last byte altered": _edit(good, len(good) - 1, bytes([good[-1] ^ 0xFF])),
    }[case]
    drive = host.names("input")[0]
    outputs = []
    for refuse in (False, True):
        s = Raw(host)
        try:
            assert s.init() == OK
            for k in range(8):
                if refuse and k == 3:
                    status, copy = _deserialize(s, data)
                    assert status == ERROR and copy.value is None
                    assert "fmi2DeSerializeFMUstate: refused: " in s.text and reason in s.text, s.text
                assert s.set_real([drive], [1e-4 * np.sin(0.3 * k)]) == OK and s.step(k) == OK, s.text
            outputs.append(s.get_real(host.outputs))
        finally:
            s.free()
    assert outputs[0] == outputs[1]


@pytest.mark.parametrize("component", list(NATIVE), ids=list(NATIVE.values()))
def test_the_header_names_the_fmu_and_a_good_state_still_loads(native_fmus, serialized_states, component):
    host = native_fmus[component][1]
    good = serialized_states[component]
    assert good[:8] == b"STWCSTAT"
    assert good[MODEL_AT:MODEL_AT + 64].rstrip(b"\0").decode() == host.model_identifier
    assert good[GUID_AT:GUID_AT + 64].rstrip(b"\0").decode() == host.guid
    s = Raw(host)
    try:
        assert s.init() == OK
        status, copy = _deserialize(s, good)
        assert status == OK and copy.value is not None, s.text
        assert s.call("fmi2SetFMUstate", copy) == OK, s.text
        assert s.step(5) == OK, s.text  # the state is at t = 5 steps
        assert s.call("fmi2FreeFMUstate", byref(copy)) == OK
    finally:
        s.free()
