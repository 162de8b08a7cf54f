"""The native FMUs as FMI 3.0 co-simulation (``LADRCNative3``, ``StewartPlatformNative3``): fmpy's
validation (the FMI 3.0 schema and its checks), run by fmpy's own ``FMU3Slave`` (no project code in the
loop) with the outputs of the FMI 2.0 native twin bit for bit, a plain C host (``tests/hosts/fmi3_host.c``)
with an empty environment giving fmpy's numbers bit for bit, refusals with messages, and the master's
adapter refusing what it does not support, naming component and variable."""
from __future__ import annotations

import subprocess
import zipfile
from pathlib import Path
from ctypes import byref, c_bool, c_double, c_uint

import numpy as np
import pytest

pytestmark = pytest.mark.fmu

PAIRS = {"controller": ("LADRCNative3", "LADRCNative"), "plant": ("StewartPlatformNative3", "StewartPlatformNative")}


@pytest.fixture(scope="module")
def fmus(fmu_dir):
    """The FMI 3.0 native FMUs and their FMI 2.0 twins, built into the session's FMU folder."""
    from cosim.fmi.compile import CompilerNotFound
    from stewart_cosim.native_fmus import build_native_fmu

    try:
        return {k: (build_native_fmu(a, fmu_dir), build_native_fmu(b, fmu_dir)) for k, (a, b) in PAIRS.items()}
    except CompilerNotFound as e:
        pytest.skip(str(e))


@pytest.mark.parametrize("component", list(PAIRS))
def test_fmpy_validates_it_and_the_binary_needs_libc_and_libm_only(fmus, component, tmp_path):
    from fmpy import platform_tuple, read_model_description
    from fmpy.validation import validate_fmu

    fmu = fmus[component][0]
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))  # validates against fmpy's FMI 3.0 XSD as well
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None
    shapes = {v.name: v.shape for v in md.modelVariables}
    assert shapes["leg.force"] == (6,) and "leg.force[1]" not in shapes
    assert next(v for v in md.modelVariables if v.name == "leg.force").unit == "N"
    name = md.coSimulation.modelIdentifier
    with zipfile.ZipFile(fmu) as z:
        z.extract(f"binaries/{platform_tuple}/{name}.so", tmp_path)
    out = subprocess.run(["readelf", "-d", str(tmp_path / "binaries" / platform_tuple / f"{name}.so")],
                         capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip("readelf is not available")
    needed = sorted(l.split("[")[1].rstrip("]") for l in out.stdout.splitlines() if "(NEEDED)" in l)
    assert needed == ["libc.so.6", "libm.so.6"]


class _Raw3:
    """fmpy's FMU3Slave, its log kept."""

    def __init__(self, fmu, tmp):
        from fmpy import extract, read_model_description
        from fmpy.fmi3 import FMU3Slave

        self.md = read_model_description(str(fmu))
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.log = []
        self.f = FMU3Slave(guid=self.md.guid, unzipDirectory=extract(str(fmu), str(tmp)),
                           modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="x")
        self.f.instantiate(loggingOn=True, logMessage=lambda env, status, cat, msg: self.log.append(msg.decode()))

    def vr(self, name):
        return self.vars[name].valueReference


def test_fmpys_fmu3slave_gives_the_fmi2_twins_outputs_bit_for_bit(fmus, tmp_path):
    """The controller, fed the same measurement sequence, under fmpy's FMU3Slave and FMU2Slave."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    fmu3, fmu2 = fmus["controller"]
    s3 = _Raw3(fmu3, tmp_path / "a")
    md2 = read_model_description(str(fmu2))
    v2 = {v.name: v.valueReference for v in md2.modelVariables}
    s2 = FMU2Slave(guid=md2.guid, unzipDirectory=extract(str(fmu2), str(tmp_path / "b")),
                   modelIdentifier=md2.coSimulation.modelIdentifier, instanceName="y")
    s2.instantiate()
    s2.setupExperiment(startTime=0.0)
    s2.enterInitializationMode()
    s2.exitInitializationMode()
    s3.f.enterInitializationMode(startTime=0.0)
    s3.f.exitInitializationMode()
    rng = np.random.default_rng(3)
    pose = [f"payload.pose[{i}]" for i in range(1, 7)]
    h = 5e-4
    for k in range(200):
        y = list(rng.normal(scale=1e-4, size=6))
        s2.setReal([v2[n] for n in pose], y)
        s3.f.setFloat64([s3.vr(n) for n in pose], y)
        s2.doStep(k * h, h)
        s3.f.doStep(k * h, h)
        f2 = s2.getReal([v2[f"leg.force[{i}]"] for i in range(1, 7)])
        f3 = s3.f.getFloat64([s3.vr("leg.force")], nValues=6)
        assert f3 == f2, k
    assert max(abs(x) for x in f3) > 0
    s2.terminate(); s2.freeInstance(); s3.f.terminate(); s3.f.freeInstance()


def test_refusals_name_the_call_the_variable_and_the_count(fmus, tmp_path):
    from fmpy.fmi3 import fmi3Float64

    s = _Raw3(fmus["controller"][0], tmp_path)
    f = s.f._functions
    vr = (c_uint * 1)(s.vr("leg.force"))
    three = (fmi3Float64 * 3)()
    s.f.enterInitializationMode(startTime=0.0)
    assert f["fmi3GetFloat64"](s.f.component, vr, 1, three, 3) == 3
    assert "nValues = 3, but the 1 value reference(s) have 6 element(s)" in s.log[-1]
    assert f["fmi3SetFloat64"](s.f.component, vr, 1, (fmi3Float64 * 6)(), 6) == 3
    assert "leg.force (value reference 12) cannot be set" in s.log[-1]
    assert f["fmi3GetFloat64"](s.f.component, (c_uint * 1)(13), 1, three, 1) == 3
    assert "unknown value reference 13" in s.log[-1]
    s.f.exitInitializationMode()
    flags = [c_bool() for _ in range(3)] + [c_double()]
    assert f["fmi3DoStep"](s.f.component, 0.25, 5e-4, True, *[byref(x) for x in flags]) == 3
    assert "currentCommunicationPoint = 0.25 s, but the FMU is at t = 0 s" in s.log[-1]
    assert f["fmi3EnterEventMode"](s.f.component) == 3 and "not supported" in s.log[-1]
    bad = (c_uint * 1)(s.vr("omega_o"))
    s.f.reset()
    f["fmi3SetFloat64"](s.f.component, bad, 1, (fmi3Float64 * 1)(0.0), 1)
    s.f.enterInitializationMode(startTime=0.0)
    assert f["fmi3ExitInitializationMode"](s.f.component) == 3
    assert "omega_o" in s.log[-1]
    s.f.freeInstance()


def test_the_fmi3_plant_refuses_platform_parameters_as_the_python_plant(fmus, tmp_path):
    """The plant's own checks come first in the FMI 3.0 layer too (platform_check.h): a zero stiffness
    in the leg.stiffness array is refused with the Python plant's message, naming the element."""
    from fmpy.fmi3 import fmi3Float64

    s = _Raw3(fmus["plant"][0], tmp_path)
    f = s.f._functions
    k = list(s.f.getFloat64([s.vr("leg.stiffness")], nValues=6))
    k[1] = 0.0
    s.f.enterInitializationMode(startTime=0.0)
    assert f["fmi3SetFloat64"](s.f.component, (c_uint * 1)(s.vr("leg.stiffness")), 1, (fmi3Float64 * 6)(*k), 6) == 0
    assert f["fmi3ExitInitializationMode"](s.f.component) == 3
    assert ("fmi3ExitInitializationMode: parameter leg.stiffness[2] = 0.0 is invalid: must be finite and > 0"
            in s.log[-1]), s.log
    s.f.freeInstance()


# --------------------------------------------------------------------------- the adapter's refusals
def _md_with(fmu, tmp_path, extra_xml):
    from fmpy import read_model_description

    with zipfile.ZipFile(fmu) as z:
        text = z.read("modelDescription.xml").decode()
    text = text.replace("</ModelVariables>", extra_xml + "</ModelVariables>")
    path = tmp_path / "modelDescription.xml"
    path.write_text(text)
    return read_model_description(str(path), validate=False)


@pytest.mark.parametrize("xml,fragment", [
    ('<Clock name="tick" valueReference="900" causality="input" intervalVariability="triggered"/>',
     "variable 'tick' (value reference 900, Clock): clocks are not supported"),
    ('<UInt64 name="count" valueReference="902" causality="parameter" variability="fixed" start="4294967296"/>',
     "variable 'count' (value reference 902, UInt64): start value 4294967296 does not fit the master's Integer"),
    ('<UInt32 name="n" valueReference="903" causality="structuralParameter" variability="fixed" start="3"/>',
     "variable 'n' (value reference 903, UInt32)"),
    ('<Int32 name="mode" valueReference="904" causality="structuralParameter" variability="tunable" start="3"/>',
     "structural parameters are supported only as array dimensions"),
], ids=["clock", "uint64-start", "uint32-structural", "structural"])
def test_the_adapter_refuses_what_it_cannot_run_naming_component_and_variable(fmus, tmp_path, xml, fragment):
    from cosim.fmi.fmi3 import UnsupportedFMI3Error, flat_model_description

    md = _md_with(fmus["controller"][0], tmp_path, xml)
    with pytest.raises(UnsupportedFMI3Error) as e:
        flat_model_description("controller", md)
    assert str(e.value).startswith("component 'controller': ") and fragment in str(e.value)


@pytest.mark.parametrize("variability", ["fixed", "tunable"])
def test_a_structural_parameter_that_fixes_a_dimension_is_accepted(fmus, tmp_path, variability):
    """Fixed or tunable (the Reference FMU StateSpace's m, n, r are tunable): configuration mode is
    never entered, so the dimension keeps its start value."""
    from cosim.fmi.fmi3 import flat_model_description

    xml = (f'<UInt64 name="n" valueReference="905" causality="structuralParameter" variability="{variability}" '
           'start="2"/>'
           '<Float64 name="gain" valueReference="906" causality="parameter" variability="tunable" start="1 2">'
           '<Dimension valueReference="905"/></Float64>')
    flat = flat_model_description("controller", _md_with(fmus["controller"][0], tmp_path, xml))
    names = {v.name: v for v in flat.modelVariables}
    assert names["gain[1]"].start == "1" and names["gain[2]"].start == "2" and "n" not in names
    assert names["leg.force[6]"].unit == "N" and names["leg.force[6]"].type == "Real"
    assert [v.valueReference for v in flat.modelVariables] == list(range(len(flat.modelVariables)))


def test_the_master_refuses_an_fmu_without_co_simulation_or_model_exchange_naming_the_component(fmus, tmp_path):
    from cosim.fmi.components import master_view
    from cosim.errors import CosimError

    md = _md_with(fmus["controller"][0], tmp_path, "")
    md.coSimulation = None  # (FMI 3.0 model exchange: tests/master/test_model_exchange_fmi3.py)
    with pytest.raises(CosimError, match=r"component 'ctrl': x.fmu is FMI 3.0 \(no interface type, neither "
                                         r"co-simulation nor model exchange\); this master runs FMI 3.0 FMUs as "
                                         r"co-simulation or model exchange only"):
        master_view("ctrl", "x.fmu", md)


# --------------------------------------------------------------------------- a plain C host
def _fmpy_replay(fmu, tmp, in_vrs, out_vr, n_out, steps, h):
    """What ``tests/hosts/fmi3_host.c`` does, under fmpy's FMU3Slave."""
    s = _Raw3(fmu, tmp)
    s.f.enterInitializationMode(startTime=0.0)
    s.f.exitInitializationMode()
    rows = []
    for k in range(steps):
        if in_vrs:
            s.f.setFloat64(in_vrs, [((k % 7) - 3) * 1e-5 * (i + 1) for i in range(len(in_vrs))])
        s.f.doStep(k * h, h)
        rows.append(s.f.getFloat64([out_vr], nValues=n_out))
    s.f.terminate()
    s.f.freeInstance()
    return np.array(rows)


@pytest.mark.parametrize("component,inputs,output", [
    ("controller", [f"payload.pose[{i}]" for i in range(1, 7)], "leg.force"),
    ("plant", [], "leg.length"),
], ids=["controller", "plant"])
def test_a_plain_c_host_with_an_empty_environment_gives_fmpys_numbers(fmus, component, inputs, output, tmp_path):
    from fmpy import extract, platform_tuple

    from cosim.fmi.compile import CompilerNotFound, fmi_headers, find_compiler

    try:
        cc = find_compiler()
    except CompilerNotFound as e:
        pytest.skip(str(e))
    host = tmp_path / "fmi3_host"
    src = Path(__file__).resolve().parent.parent / "hosts" / "fmi3_host.c"
    subprocess.run([*cc.command, "-O2", "-std=c99", "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers('3')}", str(src),
                    "-o", str(host), "-ldl"], check=True, capture_output=True)
    fmu = fmus[component][0]
    folder = Path(extract(str(fmu), str(tmp_path / "fmu")))
    s = _Raw3(fmu, tmp_path / "probe")
    in_vrs = [s.vr(n) for n in inputs]
    out = s.vars[output]
    s.f.freeInstance()
    steps, h = 400, 5e-4
    run = subprocess.run([str(host), str(folder), platform_tuple, s.md.coSimulation.modelIdentifier, s.md.guid,
                          repr(h), str(steps), ",".join(map(str, in_vrs)), str(out.valueReference),
                          str(out.shape[0])], env={}, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    got = np.array([[float(x) for x in line.split(",")] for line in run.stdout.splitlines()])
    assert got.shape == (steps, 1 + out.shape[0])
    assert np.array_equal(got[:, 0], (np.arange(steps) + 1) * h)
    expected = _fmpy_replay(fmu, tmp_path / "replay", in_vrs, out.valueReference, out.shape[0], steps, h)
    assert np.array_equal(got[:, 1:], expected)
    assert np.ptp(expected) > 0, "nothing moves: the comparison would say little"


@pytest.mark.parametrize("component", list(PAIRS))
def test_a_serialized_fmi3_state_round_trips_and_a_corrupted_one_is_refused(fmus, component, tmp_path):
    """The FMI 3.0 layer shares the FMI 2.0 one's states (``native_state.h``): the same header and checks."""
    s = _Raw3(fmus[component][0], tmp_path / "x")
    s.f.enterInitializationMode(startTime=0.0)
    s.f.exitInitializationMode()
    for k in range(4):
        s.f.doStep(currentCommunicationPoint=k * 5e-4, communicationStepSize=5e-4)
    state = s.f.getFMUState()
    blob = bytes(s.f.serializeFMUState(state))
    assert blob[:8] == b"STWCSTAT"
    copy = s.f.deserializeFMUState(blob)
    s.f.setFMUState(copy)
    bad = blob[:200] + bytes([blob[200] ^ 0x10]) + blob[201:]
    with pytest.raises(Exception):
        s.f.deserializeFMUState(bad)
    assert "fmi3DeserializeFMUState: refused: the bytes were altered" in s.log[-1]
    with pytest.raises(Exception):
        s.f.deserializeFMUState(blob[:-8])
    assert "fmi3DeserializeFMUState: refused: " in s.log[-1] and "a state of this FMU is" in s.log[-1]
    s.f.doStep(currentCommunicationPoint=4 * 5e-4, communicationStepSize=5e-4)  # the instance steps on
    for st in (state, copy):
        s.f.freeFMUState(st)
    s.f.terminate()
    s.f.freeInstance()
