"""``stewart-cosim export``: the all-native system as one FMI 2.0 FMU gives our master's numbers in every host.

``ssp/native.ssd`` (StewartPlatformNative, LADRCNative, BaseExcitationNative; Gauss-Seidel,
plant -> controller -> excitation, h = 0.5 ms) is packed with freshly built native FMUs and
exported with :func:`cosim.master.container.export_fmu`. The container steps its components
with our master's compiled loop over the same plan (the same order of operations, the same
times (a + k b) / den rounded once, the step h passed as h), so the criterion is **bit for
bit**, not a band:

- fmpy (``simulate_fmu``, output interval h, stop 0.2 s): every output equals our master's
  run of the package (``cosim.simulate_ssp``, same scheme and step), row for row from t_0;
  with an output interval of 4 h (doStep of 4 h, four inner steps) the rows equal every
  fourth of ours;
- the C host (``tests/hosts/fmi2_host.c``, ``replay``, in an empty environment): fmpy's
  numbers, and so ours;
- libcosim (libcosimpy, the container as the one component of an OSP SSP): ours. libcosim
  gives ``fmi2DoStep`` the step t_(k+1) - t_k of its integer-nanosecond clock, an ulp off h in
  most steps; the container takes it as one step of h (within 1e-6 h) and steps on its own
  exact grid, which is why it agrees bit for bit where the components run directly in
  libcosim agree to ~1e-14 only (test_third_party_engines.py).

Refusals: a system with a Python component names it and why; a doStep that is not a whole
multiple of h is refused with fmi2Error, and the message names the step.
"""
from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from anyhost_testkit import read_output_csv

H = 5e-4
STOP = 0.2
STEPS = 400

pytestmark = pytest.mark.fmu

HERE = Path(__file__).resolve().parent


# --------------------------------------------------------------------------- the system and its FMU
def _pack(folder: Path, name: str, fmus: dict) -> Path:
    """``ssp/native.ssd`` packed as the package's SystemStructure.ssd with ``fmus`` (member -> file)."""
    from cosim.ssp import pack_ssp
    from stewart_cosim.system import SSP_SOURCE

    files = {"SystemStructure.ssd": SSP_SOURCE / "native.ssd", **fmus}
    files.update({p.relative_to(SSP_SOURCE).as_posix(): p for p in SSP_SOURCE.rglob("*.ssv")})
    return pack_ssp(folder / name, files=files)


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("export")


@pytest.fixture(scope="module")
def native_fmus(work) -> dict:
    from stewart_cosim.native_fmus import build_native_fmu

    return {f"resources/{stem}.fmu": build_native_fmu(stem, work / "fmus")
            for stem in ("StewartPlatformNative", "LADRCNative", "BaseExcitationNative")}


@pytest.fixture(scope="module")
def system(work, native_fmus) -> Path:
    return _pack(work, "StewartIsolation_native.ssp", native_fmus)


@pytest.fixture(scope="module")
def exported(system, work):
    from cosim.master.container import export_fmu

    return export_fmu(system, work / "StewartLoop.fmu", build_dir=work / "build")


@pytest.fixture(scope="module")
def ours(system) -> np.ndarray:
    """Our master's run of the system: every output, rows t_0 .. t_400."""
    import cosim

    res = cosim.simulate_ssp(system, stop_time=STOP, step_size=H, scheme="gauss-seidel")
    assert len(res) == STEPS + 1
    return res


@pytest.fixture(scope="module")
def fmpy_run(exported) -> np.ndarray:
    import fmpy

    return fmpy.simulate_fmu(str(exported.path), stop_time=STOP, output_interval=H)


@pytest.fixture(scope="module")
def extracted(exported, work) -> Path:
    folder = work / "StewartLoop"
    with zipfile.ZipFile(exported.path) as z:
        z.extractall(folder)
    return folder


def _outputs(exported):
    from fmpy import read_model_description

    md = read_model_description(str(exported.path))
    return md, [v for v in md.modelVariables if v.causality == "output"]


def _same(label: str, ref: np.ndarray, other, names, rows=slice(None)) -> None:
    """Every named column of ``other`` equals ``ref[rows]``, bit for bit (the differences reported if not)."""
    bad = {}
    for n in names:
        a, b = np.asarray(other[n], dtype=float), np.asarray(ref[n], dtype=float)[rows]
        assert a.shape == b.shape, f"{label}: {n} has {a.shape} rows, ours {b.shape}"
        if not np.array_equal(a, b):
            bad[n] = float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), 1e-300))
    assert not bad, f"{label}: not bit for bit with our master (max |difference| / max |value|): {bad}"
    print(f"{label}: {len(names)} outputs bit for bit with our master")


def _check_moves(ours: np.ndarray) -> None:
    peak = float(np.max(np.abs(ours["plant.payload.pose[1]"])))
    assert peak > 1e-7, f"the payload does not move (max |x| = {peak})"


# --------------------------------------------------------------------------- the FMU
def test_the_fmu_validates_clean(exported):
    from cosim.fmi.check import check_fmu

    assert check_fmu(exported.path) == []


def test_its_variables_are_the_unconnected_inputs_and_every_output_with_units(exported, system):
    from fmpy import read_model_description

    import cosim

    md, outputs = _outputs(exported)
    sim = cosim.Simulation(system, record=False)
    try:
        expected_outputs = [f"{c}.{v.name}" for c in sim.component_names
                            for v in sim.model_descriptions[c].modelVariables if v.causality == "output"]
        inner = {f"{c}.{v.name}": v for c in sim.component_names for v in sim.model_descriptions[c].modelVariables}
        loose = list(sim.unconnected_inputs)
    finally:
        sim.close()
    assert [v.name for v in outputs] == expected_outputs
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    assert inputs == loose == [f"plant.payload.wrench[{i}]" for i in range(1, 7)] + \
        [f"controller.reference[{i}]" for i in range(1, 7)]
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        w = inner[v.name]
        assert (v.unit, v.description, v.variability) == (w.unit, w.description, w.variability), v.name
        assert v.unit is None or v.unit in units, f"{v.name}: unit {v.unit} has no definition"
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["plant.payload.pose[1]"].unit == "m" and by_name["controller.leg.force[1]"].unit == "N"
    assert by_name["plant.payload.wrench[4]"].unit == "N.m"
    # the start values are the SSV values: excitation.ssv binds the sine, the FMU's own start is "none"
    assert (by_name["excitation.signal"].start, by_name["excitation.frequency"].start) == ("sine", "60.6")
    assert inner["excitation.signal"].start == "none"
    de = md.defaultExperiment
    assert (float(de.startTime), float(de.stopTime), float(de.stepSize)) == (0.0, 2.0, H)
    # the plant's outputs do not feed through; the container's outputs depend on none of its inputs
    assert all(u.dependencies == [] for u in md.outputs)
    # the GUID is the content's: the same system exports to the same GUID
    assert exported.guid == md.guid


def test_the_components_are_inside(exported):
    with zipfile.ZipFile(exported.path) as z:
        names = set(z.namelist())
    for comp, ident in (("plant", "StewartPlatformNative"), ("controller", "LADRCNative"),
                        ("excitation", "BaseExcitationNative")):
        assert f"resources/{comp}/binaries/linux64/{ident}.so" in names
        assert f"resources/{comp}/modelDescription.xml" in names
    assert f"binaries/linux64/{exported.model_identifier}.so" in names
    assert {"sources/fmu_container.c", "sources/stepping_kernel.c", "sources/container_plan.c"} <= names


# --------------------------------------------------------------------------- the numbers
def test_fmpy_gives_our_masters_numbers_bit_for_bit(fmpy_run, ours, exported):
    _check_moves(ours)
    _, outputs = _outputs(exported)
    assert len(fmpy_run) == STEPS + 1
    assert np.allclose(fmpy_run["time"], ours["time"], rtol=0, atol=1e-12)
    _same("fmpy, doStep h", ours, fmpy_run, [v.name for v in outputs])


def test_a_whole_multiple_of_the_step_takes_that_many_inner_steps(exported, ours):
    import fmpy

    res = fmpy.simulate_fmu(str(exported.path), stop_time=STOP, output_interval=4 * H)
    _, outputs = _outputs(exported)
    assert len(res) == STEPS // 4 + 1
    _same("fmpy, doStep 4 h", ours, res, [v.name for v in outputs], rows=slice(None, None, 4))


def _replay(run_host, extracted, exported, work, step: float, n: int, name: str):
    md, outputs = _outputs(exported)
    inputs = work / f"{name}_in.csv"
    inputs.write_text("time\n" + "".join(f"{float(k) * step!r}\n" for k in range(n)))
    out = work / f"{name}_out.csv"
    run = run_host("replay", extracted, exported.model_identifier, md.guid, repr(step), n, inputs, out,
                   ",".join(str(v.valueReference) for v in outputs))
    return run, out, outputs


def test_the_c_host_gives_fmpys_numbers(run_host, extracted, exported, work, fmpy_run, ours):
    run, out, outputs = _replay(run_host, extracted, exported, work, H, STEPS, "host")
    assert run.returncode == 0, run.describe()
    header, rows = read_output_csv(out)
    assert header[1:] == [str(v.valueReference) for v in outputs]
    table = {v.name: rows[:, j + 1] for j, v in enumerate(outputs)}
    _same("C host vs fmpy", {n: np.asarray(fmpy_run[n]) for n in table}, table, list(table), rows=slice(1, None))
    _same("C host", ours, table, list(table), rows=slice(1, None))


def test_a_step_that_is_not_a_multiple_is_refused_naming_it(run_host, extracted, exported, work):
    run, _, _ = _replay(run_host, extracted, exported, work, 3e-4, 10, "odd")
    assert run.returncode == 1, run.describe()
    assert ("fmi2DoStep: the communication step 0.00029999999999999997 s is not a whole multiple of the system's "
            "step h = 0.00050000000000000001 s") in run.stderr, run.describe()
    assert "fmi2DoStep" in run.stderr and "Error" in run.stderr, run.describe()


def test_the_c_host_takes_a_multiple_step(run_host, extracted, exported, work, ours):
    run, out, outputs = _replay(run_host, extracted, exported, work, 2 * H, STEPS // 2, "double")
    assert run.returncode == 0, run.describe()
    _, rows = read_output_csv(out)
    table = {v.name: rows[:, j + 1] for j, v in enumerate(outputs)}
    _same("C host, doStep 2 h", ours, table, list(table), rows=slice(2, None, 2))


@pytest.fixture(scope="module")
def vendor_system(work, native_fmus) -> Path:
    """``ssp/vendor_controller.ssd`` with the native plant and excitation: its controller (LADRCVendor, native)
    names its variables y[i]/u[i] and gives forces in mN, converted by LinearTransformations (factor 0.001)."""
    from cosim.ssp import pack_ssp
    from stewart_cosim.native_fmus import build_native_fmu
    from stewart_cosim.system import SSP_SOURCE

    ssd = (SSP_SOURCE / "vendor_controller.ssd").read_text()
    assert ssd.count("LinearTransformation") >= 6
    ssd = ssd.replace('source="resources/StewartPlatform.fmu"', 'source="resources/StewartPlatformNative.fmu"')
    ssd = ssd.replace('source="resources/BaseExcitation.fmu"', 'source="resources/BaseExcitationNative.fmu"')
    files = {"SystemStructure.ssd": ssd.encode(), **native_fmus,
             "resources/LADRCVendor.fmu": build_native_fmu("LADRCVendor", work / "fmus")}
    files.update({p.relative_to(SSP_SOURCE).as_posix(): p for p in SSP_SOURCE.rglob("*.ssv")})
    return pack_ssp(work / "vendor_native.ssp", files=files)


@pytest.mark.parametrize("case", ["jacobi", "linear-transformations"])
def test_other_schemes_and_wirings_give_our_masters_numbers(case, system, vendor_system, work):
    """Jacobi inside, and connections with a LinearTransformation (mN -> N): fmpy's run of the FMU equals our
    master's run of the same system, bit for bit."""
    import fmpy

    import cosim
    from cosim.master.container import export_fmu

    ssp, scheme = (system, "jacobi") if case == "jacobi" else (vendor_system, None)
    report = export_fmu(ssp, work / f"{case.replace('-', '_')}.fmu", scheme=scheme, build_dir=work / "build")
    ref = cosim.simulate_ssp(ssp, stop_time=STOP, step_size=H, scheme=scheme)
    _check_moves(ref)
    res = fmpy.simulate_fmu(str(report.path), stop_time=STOP, output_interval=H)
    assert report.scheme == (scheme or "gauss-seidel")
    _same(f"fmpy, {case}", ref, res, report.outputs)


# --------------------------------------------------------------------------- libcosim
OSP_SSD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0" name="Loop">
  <ssd:System name="Loop">
    <ssd:Elements>
      <ssd:Component name="loop" source="resources/StewartLoop.fmu"/>
    </ssd:Elements>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0.0" stopTime="0.2">
    <ssd:Annotations>
      <ssc:Annotation xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"
          type="com.opensimulationplatform">
        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.0005"/></osp:Algorithm>
      </ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""


def test_libcosim_gives_our_masters_numbers(exported, work, ours):
    """The container as the one component of an OSP SSP, stepped by libcosimpy (in a child process, as
    test_third_party_engines drives it) 400 times 500000 ns."""
    import importlib.util

    if importlib.util.find_spec("libcosimpy") is None:
        pytest.skip("libcosimpy is not installed (pip install -r benchmarks/requirements.txt)")
    from cosim.ssp import pack_ssp

    _, outputs = _outputs(exported)
    ssp = pack_ssp(work / "Loop.ssp", files={"SystemStructure.ssd": OSP_SSD.encode(),
                                              "resources/StewartLoop.fmu": exported.path})
    names = [v.name for v in outputs]
    out = work / "libcosimpy.csv"
    spec = {"ssp": str(ssp), "out": str(out), "step_ns": 500_000, "steps": STEPS, "read": [f"loop.{n}" for n in names]}
    proc = subprocess.run([sys.executable, str(HERE / "test_third_party_engines.py"), "--libcosimpy-child",
                           json.dumps(spec)], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"the libcosimpy child exited {proc.returncode}:\n{proc.stderr[-3000:]}"
    header, rows = read_output_csv(out)
    assert header == ["time"] + [f"loop.{n}" for n in names]
    assert np.array_equal(rows[:, 0], ours["time"][1:]), "libcosim's time is not our grid"
    _same("libcosim", ours, {n: rows[:, j + 1] for j, n in enumerate(names)}, names, rows=slice(1, None))


# --------------------------------------------------------------------------- refusals
def test_a_system_with_a_python_component_is_refused_naming_it(build, native_fmus, work):
    """native.ssd with the Python BaseExcitation in the place of its native twin (same variables)."""
    from cosim.master.container import ExportError, export_fmu

    fmus = dict(native_fmus)
    fmus["resources/BaseExcitationNative.fmu"] = build("BaseExcitation")
    mixed = _pack(work, "mixed.ssp", fmus)
    with pytest.raises(ExportError) as e:
        export_fmu(mixed, work / "mixed.fmu")
    message = str(e.value)
    assert "component 'excitation'" in message and "Python FMU" in message, message
    assert "'plant'" not in message and "'controller'" not in message, message
    assert not (work / "mixed.fmu").exists()


def test_an_error_of_a_component_reaches_the_importer_naming_it(system, work, run_host):
    """A bound value the controller refuses (u_max = -1) is exported as its start value; the controller's
    refusal reaches the host's logger as "component controller: ...", and the call fails with fmi2Error."""
    from fmpy import read_model_description

    from cosim.master.container import export_fmu

    report = export_fmu(system, work / "BadLoop.fmu", start_values={"controller.u_max": -1.0},
                        build_dir=work / "build")
    folder = work / "BadLoop"
    with zipfile.ZipFile(report.path) as z:
        z.extractall(folder)
    md = read_model_description(str(report.path))
    assert next(v for v in md.modelVariables if v.name == "controller.u_max").start == "-1.0"
    inputs = work / "bad_in.csv"
    inputs.write_text("time\n0.0\n")
    run = run_host("replay", folder, report.model_identifier, md.guid, repr(H), 1, inputs, work / "bad_out.csv", "0")
    assert run.returncode == 1, run.describe()
    assert "component controller: " in run.stderr and "u_max = -1.0 is invalid" in run.stderr, run.describe()
    assert "fmi2ExitInitializationMode(BadLoop) returned fmi2Error" in run.stderr, run.describe()


def test_the_cli_exports_the_native_system(system, work, capsys):
    from stewart_cosim.cli import main

    out = work / "cli" / "Loop.fmu"
    assert main(["export", str(system), "--fmu", str(out), "--build-dir", str(work / "cli"), "--check"]) == 0
    text = capsys.readouterr().out
    assert "12 inputs, 90 outputs" in text and "no problem" in text, text
    assert out.is_file()
