"""BaseExcitationNative: the base-motion source in C, against the Python BaseExcitation, bit for bit.

Every deterministic signal (none, sine, ideal and smooth pulse, log and linear sweep),
on several axes with offsets and a start time, replayed under fmpy: the native FMU's
30 outputs after every step equal the Python FMU's exactly (the C follows the Python
expressions operation for operation, with the same libm functions). The same outputs
from the bare C host with an empty environment; the refusals name the parameter as
the Python FMU does; the random multisine is refused with the reason.
"""
from __future__ import annotations

import subprocess
import zipfile

import numpy as np
import pytest

from anyhost_testkit import STEP, HostFMU, first_differences, fmpy_replay, parameter_args, read_output_csv, \
    write_input_csv

pytestmark = pytest.mark.fmu

STEPS = 1200  # 0.6 s: past the pulse, well into the sweeps

SIGNALS = {
    "none": {"offset[3]": 0.002},
    "sine": {"signal": "sine", "axis": 1, "amplitude": 1e-4, "frequency": 60.6, "phase": 0.3, "start_time": 0.01,
             "offset[1]": 1e-3, "offset[5]": -0.002},
    "pulse-ideal": {"signal": "pulse", "axis": 3, "amplitude": 1e-3, "pulse.width": 1e-3, "start_time": 0.1},
    "pulse-smooth": {"signal": "pulse", "axis": 4, "amplitude": -2e-3, "pulse.width": 0.02, "pulse.edge": 0.0071,
                     "start_time": 0.05, "offset[4]": 0.01},
    "sweep-log": {"signal": "sweep", "axis": 2, "amplitude": 5e-5, "sweep.w_start": 10.0, "sweep.w_stop": 2000.0,
                  "sweep.duration": 0.5, "start_time": 0.02},
    "sweep-linear": {"signal": "sweep", "axis": 6, "amplitude": 1e-3, "sweep.w_start": 0.0, "sweep.w_stop": 300.0,
                     "sweep.duration": 0.4, "sweep.law": "linear"},
    "sweep-flat": {"signal": "sweep", "axis": 5, "amplitude": 1e-3, "sweep.w_start": 50.0, "sweep.w_stop": 50.0,
                   "sweep.duration": 0.3},
}


@pytest.fixture(scope="module")
def excitation_fmus(tmp_path_factory, host_fmus):
    """``(python, native)`` HostFMUs: the session's BaseExcitation and the native one built here."""
    from fmpy import read_model_description

    from stewart_cosim.native_fmus import build_native_fmu

    fmu = build_native_fmu("BaseExcitationNative", tmp_path_factory.mktemp("native_excitation"))
    folder = tmp_path_factory.mktemp("native_excitation_extracted") / "BaseExcitationNative"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    md = read_model_description(str(folder / "modelDescription.xml"), validate=False)
    native = HostFMU("excitation", folder, "BaseExcitationNative", md.guid, {v.name: v for v in md.modelVariables})
    return host_fmus["excitation"], native, fmu


def _parameters(fmu: HostFMU, values):
    kinds = {str: "String", int: "Integer", float: "Real"}
    return [(kinds[type(v)], fmu.vr(name), v) for name, v in values.items()]


def test_the_binary_needs_libc_and_libm_only_and_validates(excitation_fmus):
    from stewart_cosim.build import check_fmu

    python, native, fmu = excitation_fmus
    lib = native.directory / "binaries" / "linux64" / "BaseExcitationNative.so"
    dynamic = subprocess.run(["readelf", "-d", str(lib)], capture_output=True, text=True, check=True).stdout
    needed = sorted(line.split("[")[1].rstrip("]") for line in dynamic.splitlines() if "(NEEDED)" in line)
    assert needed == ["libc.so.6", "libm.so.6"], needed
    assert check_fmu(fmu) == []
    assert native.outputs == python.outputs and len(native.outputs) == 30
    assert {n: v.valueReference for n, v in native.variables.items()} == \
        {n: v.valueReference for n, v in python.variables.items()}


@pytest.mark.parametrize("signal", list(SIGNALS))
def test_the_native_excitation_gives_the_python_outputs_bit_for_bit(excitation_fmus, signal):
    python, native, _ = excitation_fmus
    values = SIGNALS[signal]
    no_inputs = np.zeros((STEPS, 0))
    expected = fmpy_replay(python, _parameters(python, values), [], no_inputs, python.outputs)
    got = fmpy_replay(native, _parameters(native, values), [], no_inputs, native.outputs)
    moving = np.abs(expected).max(axis=0) > 0
    assert moving.any()
    if signal != "none":
        axis, orders = values["axis"], 1 if signal == "pulse-ideal" else 5  # an ideal pulse reports no derivatives
        assert all(moving[axis - 1 + 6 * d] for d in range(orders)), "the signal moves its axis"
    assert np.array_equal(got, expected), first_differences(got, expected, native.outputs)


def test_a_bare_c_host_gives_the_same_numbers(excitation_fmus, run_host, tmp_path):
    python, native, _ = excitation_fmus
    values = SIGNALS["pulse-smooth"]
    params = _parameters(native, values)
    expected = fmpy_replay(python, _parameters(python, values), [], np.zeros((400, 0)), python.outputs)
    in_csv = write_input_csv(tmp_path / "in.csv", native, [], np.zeros((400, 0)))
    out_csv = tmp_path / "out.csv"
    run = run_host("replay", *parameter_args(params), *native.replay_args, repr(STEP), 400, in_csv, out_csv,
                   ",".join(str(native.vr(n)) for n in native.outputs))
    assert run.returncode == 0, run.describe()
    _, rows = read_output_csv(out_csv)
    assert np.array_equal(rows[:, 1:], expected), first_differences(rows[:, 1:], expected, native.outputs)


@pytest.mark.parametrize("values, fragment", [
    ({"signal": "pulse", "pulse.width": 1e-3, "pulse.edge": 2e-3},
     "parameter pulse.edge = 0.002 is invalid: must be <= the pulse width (0.001 s) (signal = 'pulse')"),
    ({"signal": "sweep", "sweep.w_start": 0.0},
     "parameter sweep.w_start = 0.0 is invalid: must be finite and > 0 (signal = 'sweep')"),
    ({"signal": "sweep", "sweep.law": "cubic"},
     "parameter sweep.law = 'cubic' is invalid: must be one of 'log', 'linear' (signal = 'sweep')"),
    ({"signal": "pulse", "pulse.width": -1.0},
     "parameter pulse.width = -1.0 is invalid: must be finite and > 0 (signal = 'pulse')"),
    ({"signal": "sine", "axis": 7}, "parameter axis = 7 is invalid: must be an integer in 1..6 (signal = 'sine')"),
    ({"signal": "chirp"}, "parameter signal = 'chirp' is invalid: must be one of none, sine, pulse, sweep, random"),
])
def test_refusals_read_as_the_python_fmus(excitation_fmus, values, fragment):
    """The same message from both FMUs, as fmi2Error of fmi2ExitInitializationMode."""
    for fmu in excitation_fmus[:2]:
        assert any(fragment in line for line in _refusal(fmu, values)), fmu.model_identifier


def test_the_random_multisine_is_refused_with_the_reason(excitation_fmus):
    log = _refusal(excitation_fmus[1], {"signal": "random"})
    assert any("signal = 'random' is not available in BaseExcitationNative" in line and
               "use the Python BaseExcitation" in line for line in log), log


def _refusal(fmu: HostFMU, values):
    """Instantiate, set ``values``, initialize: the log of the refused fmi2ExitInitializationMode."""
    from fmpy import read_model_description

    from cosim import FMICallError
    from cosim.fmi.fmi2 import FMUInstance

    md = read_model_description(str(fmu.directory / "modelDescription.xml"), validate=False)
    inst = FMUInstance("excitation", md, str(fmu.directory))
    inst.instantiate()
    try:
        inst.set_values([(fmu.variables[name], value) for name, value in values.items()])
        inst.setup_experiment(0.0)
        inst.enter_initialization_mode(0.0)
        with pytest.raises(FMICallError) as e:
            inst.exit_initialization_mode(0.0)
        assert e.value.function == "fmi2ExitInitializationMode" and e.value.status == 3
        return inst.log_lines()
    finally:
        inst.shutdown()
