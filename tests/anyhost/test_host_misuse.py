"""Our co-simulation FMUs (three Python, four native) under a host that misbehaves: every misuse gets
an FMI status and a log message, never a crash or a hang, and the instance stays usable where FMI
2.0 allows it.

Two hosts break the rules: this process, through the FMUs' raw FMI functions (ctypes, as a C host
calls them; the six FMUs of the default and the native system), and the C host's ``misuse`` mode
(``tests/hosts/fmi2_host.c``, in a child with an empty environment; the seven, ``LADRCVendor``
too), told on its command line what the model description says (:func:`anyhost_testkit.misuse_args`).

The table in ``fmus/README.md`` ("Misuse") lists what each call returns and says.
"""
from __future__ import annotations

import ctypes
import math
import zipfile
from ctypes import byref, c_char_p, c_double, c_int, c_uint, c_void_p
from pathlib import Path

import pytest

from anyhost_testkit import MISUSE_NAN_INPUT as NAN_INPUT
from anyhost_testkit import PYTHON_FMUS, expected_host_cases, misuse_args

pytestmark = pytest.mark.fmu

OK, DISCARD, ERROR = 0, 2, 3
H = 5e-4
PYTHON = PYTHON_FMUS
NATIVE = ("StewartPlatformNative", "LADRCNative", "BaseExcitationNative")
ALL = PYTHON + NATIVE
#: every co-simulation FMU the project builds: what the C host's misuse mode runs on
C_HOST = ALL + ("LADRCVendor",)


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    """``{model identifier: (extracted folder, model description)}`` for the seven FMUs."""
    from fmpy import read_model_description

    from stewart_cosim.build import build_fmu
    from stewart_cosim.native_fmus import build_native_fmu

    build = tmp_path_factory.mktemp("misuse_build")
    root = tmp_path_factory.mktemp("misuse_fmus")
    out = {}
    for ident in C_HOST:
        fmu = build_fmu(ident, build) if ident in PYTHON else build_native_fmu(ident, build)
        with zipfile.ZipFile(fmu) as z:
            z.extractall(root / ident)
        out[ident] = (root / ident, read_model_description(str(root / ident / "modelDescription.xml"),
                                                           validate=False))
    return out


class Instance:
    """One instance through the raw FMI 2.0 functions of the FMU's library; the log is collected."""

    _libs = {}

    def __init__(self, folder: Path, md, name: str = "x"):
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                               fmi2CallbackLoggerTYPE)

        ident = md.coSimulation.modelIdentifier
        path = str(folder / "binaries" / "linux64" / f"{ident}.so")
        if path not in self._libs:
            lib = ctypes.CDLL(path)
            lib.fmi2Instantiate.restype = c_void_p
            lib.fmi2Instantiate.argtypes = [c_char_p, c_int, c_char_p, c_char_p, c_void_p, c_int, c_int]
            lib.fmi2SetupExperiment.argtypes = [c_void_p, c_int, c_double, c_double, c_int, c_double]
            lib.fmi2DoStep.argtypes = [c_void_p, c_double, c_double, c_int]
            self._libs[path] = lib
        self.lib = self._libs[path]
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.var = {v.name: v for v in md.modelVariables}
        self.log = []

        def logger(env, instance, status, category, message):
            self.log.append((status, (message or b"").decode("utf-8", "replace")))

        self._keep = fmi2CallbackLoggerTYPE(logger)
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = self._keep
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, s: None)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: None)
        uri = (folder / "resources").as_uri().encode()
        self.c = c_void_p(self.lib.fmi2Instantiate(name.encode(), 1, md.guid.encode(), uri,
                                                   ctypes.cast(byref(self._cb), c_void_p), 0, 1))
        assert self.c, self.text

    @property
    def text(self) -> str:
        return "\n".join(m for _, m in self.log)

    def __call__(self, function, *args):
        return getattr(self.lib, function)(self.c, *args)

    def init(self):
        assert self("fmi2SetupExperiment", 0, 0.0, 0.0, 0, 0.0) == OK, self.text
        assert self("fmi2EnterInitializationMode") == OK, self.text
        return self("fmi2ExitInitializationMode")

    def step(self, k, h=H):
        return self("fmi2DoStep", k * H, h, 1)

    def set_real(self, names, values):
        vr = (c_uint * len(names))(*[self.vr[n] for n in names])
        return self("fmi2SetReal", vr, len(names), (c_double * len(names))(*values))

    def get_real(self, names):
        vr = (c_uint * len(names))(*[self.vr[n] for n in names])
        out = (c_double * len(names))()
        status = self("fmi2GetReal", vr, len(names), out)
        assert status == OK, self.text
        return list(out)

    @property
    def outputs(self):
        return [v.name for v in self.md.modelVariables if v.causality == "output" and v.type == "Real"]

    def free(self):
        self("fmi2FreeInstance")


@pytest.fixture
def instance(folders, request):
    made = []

    def make(ident, name="x"):
        made.append(Instance(*folders[ident], name=name))
        return made[-1]

    yield make
    for inst in made:
        inst.free()


@pytest.mark.parametrize("ident", ALL)
def test_a_step_before_initialization_is_refused_and_the_instance_goes_on(instance, ident):
    s = instance(ident)
    assert s.step(0) == ERROR
    assert "fmi2DoStep is not allowed in the instantiated state" in s.text, s.text
    assert s.init() == OK and s.step(0) == OK, s.text  # nothing was spoiled


@pytest.mark.parametrize("ident", ALL)
def test_exit_initialization_twice_is_refused(instance, ident):
    s = instance(ident)
    assert s.init() == OK
    assert s("fmi2ExitInitializationMode") == ERROR
    assert "fmi2ExitInitializationMode is not allowed in the step mode state" in s.text, s.text
    assert s.step(0) == OK, s.text


@pytest.mark.parametrize("ident", ALL)
def test_a_fixed_parameter_set_after_initialization_is_refused_by_name(instance, ident):
    s = instance(ident)
    name = next(v.name for v in s.md.modelVariables if v.causality == "parameter" and v.variability == "fixed"
                and v.type == "Real")
    assert s.init() == OK
    assert s.set_real([name], [1.0]) == ERROR
    assert f"{name} (value reference {s.vr[name]}) cannot be set in the step mode state (a fixed parameter" \
        in s.text, s.text
    assert s.step(0) == OK, s.text  # refused, not spoiled


@pytest.mark.parametrize("ident", ALL)
def test_an_unknown_value_reference_is_refused(instance, ident):
    s = instance(ident)
    assert s.init() == OK
    bad = (c_uint * 1)(99_999)
    assert s("fmi2GetReal", bad, 1, (c_double * 1)()) == ERROR
    assert s("fmi2SetReal", bad, 1, (c_double * 1)(1.0)) == ERROR
    assert "unknown value reference 99999" in s.text, s.text
    assert s.step(0) == OK, s.text


@pytest.mark.parametrize("h", [0.0, -H, math.nan], ids=["zero", "negative", "nan"])
@pytest.mark.parametrize("ident", ALL)
def test_a_step_size_that_is_not_positive_is_refused(instance, ident, h):
    s = instance(ident)
    assert s.init() == OK
    assert s.step(0, h) == ERROR
    assert "it must be a positive number" in s.text, s.text
    assert s.step(0) == OK, s.text


@pytest.mark.parametrize("ident", ALL)
def test_a_communication_point_off_the_fmus_time_is_refused(instance, ident):
    s = instance(ident)
    assert s.init() == OK and s.step(0) == OK
    assert s("fmi2DoStep", 0.25, H, 1) == ERROR
    assert "currentCommunicationPoint = 0.25 s, but the FMU is at t = 0.0005" in s.text, s.text
    assert s.step(1) == OK, s.text


@pytest.mark.parametrize("ident", list(NAN_INPUT))
def test_a_nan_input_discards_the_step_with_its_name_and_time(instance, ident):
    s = instance(ident)
    assert s.init() == OK and s.step(0) == OK
    name = NAN_INPUT[ident]
    assert s.set_real([name], [math.nan]) == OK
    assert s.step(1) == DISCARD
    assert f"input {name} = nan is not finite in the step from t = 0.0005 s" in s.text, s.text
    assert s("fmi2Terminate") == OK, s.text  # allowed after fmi2Discard


@pytest.mark.parametrize("ident", ALL)
def test_reset_then_a_new_run_equals_a_fresh_instance(instance, ident):
    a = instance(ident, "a")
    assert a.init() == OK
    for k in range(5):
        assert a.step(k) == OK
    assert a("fmi2Reset") == OK, a.text
    assert a.init() == OK
    b = instance(ident, "b")
    assert b.init() == OK
    for k in range(5):
        assert a.step(k) == OK and b.step(k) == OK, a.text + b.text
    assert a.get_real(a.outputs) == b.get_real(b.outputs)


@pytest.mark.parametrize("ident", ALL)
def test_fmu_state_round_trips_and_serializes(instance, ident):
    s = instance(ident)
    assert s.init() == OK
    for k in range(3):
        assert s.step(k) == OK
    state = c_void_p()
    assert s("fmi2GetFMUstate", byref(state)) == OK, s.text
    for k in range(3, 6):
        assert s.step(k) == OK
    after = s.get_real(s.outputs)
    size = ctypes.c_size_t()
    assert s("fmi2SerializedFMUstateSize", state, byref(size)) == OK, s.text
    blob = (ctypes.c_char * size.value)()
    assert s("fmi2SerializeFMUstate", state, blob, size) == OK, s.text
    copy = c_void_p()
    assert s("fmi2DeSerializeFMUstate", blob, size, byref(copy)) == OK, s.text
    for st in (state, copy):
        assert s("fmi2SetFMUstate", st) == OK, s.text
        for k in range(3, 6):
            assert s.step(k) == OK, s.text
        assert s.get_real(s.outputs) == after
    for st in (state, copy):
        assert s("fmi2FreeFMUstate", byref(st)) == OK


@pytest.mark.parametrize("ident", ALL)
def test_many_instances_at_once(instance, ident):
    many = [instance(ident, f"i{j}") for j in range(8)]
    for s in many:
        assert s.init() == OK
    for k in range(20):
        for s in many:
            assert s.step(k) == OK, s.text
    values = [s.get_real(s.outputs) for s in many]
    assert all(v == values[0] for v in values)


# --------------------------------------------------------------------------- the C host's misuse mode
@pytest.mark.parametrize("ident", C_HOST)
def test_the_c_hosts_misuse_mode(folders, run_host, ident):
    """``fmi2_host misuse`` in an empty environment: every case of the table that applies to the FMU
    gets the status and the message the table gives, and the instance goes on; exit status 0."""
    folder, md = folders[ident]
    run = run_host("misuse", *misuse_args(folder, md), timeout=900)
    lines = run.stdout.splitlines()
    assert run.returncode == 0, run.describe()
    assert not [line for line in lines if line.startswith("FAILED")], run.describe()
    ok = {line[3:] for line in lines if line.startswith("ok ")}
    assert ok == expected_host_cases(md), run.describe()
    for fragment in ("fmi2DoStep is not allowed in the instantiated state", "unknown value reference 99999",
                     "it must be a positive number", "does not match this"):
        assert fragment in run.stderr, run.describe()
    if ident not in PYTHON_FMUS:
        assert "fmi2DeSerializeFMUstate: refused: the bytes were altered" in run.stderr, run.describe()
