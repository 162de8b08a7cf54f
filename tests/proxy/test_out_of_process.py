"""Components run out of process (cosim.fmi.proxy): crashes end the run with an error, results kept.

The system is ``conftest.py``'s: source -> vendor (CrashTest) -> sink (CrashTest), step 1 ms;
the vendor misbehaves in the step that starts at t = 0.05 s (k = 50), so the last completed
communication point is k = 50 and 51 rows (t = 0 .. 0.05) must be kept, equal to the first
51 rows of a healthy run.
"""
from __future__ import annotations

import csv
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.errors import FMICallError
from cosim.fmi.proxy import OutOfProcessError
from cosim.master.recording import CSVRecorder, HDF5Recorder

from crashkit import CRASH_TIME, STEP, STOP_TIME, child_processes, crash

K_CRASH = round(CRASH_TIME / STEP)  # the step that misbehaves starts at t_50


def read_csv(path: Path):
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]]).reshape(-1, len(rows[0]))


def as_matrix(result: np.ndarray) -> np.ndarray:
    return np.column_stack([result[n].astype(np.float64) for n in result.dtype.names])


@pytest.fixture(scope="module")
def healthy(crash_system) -> np.ndarray:
    """The in-process run without a crash, to t = 0.1 s."""
    return cosim.simulate_ssp(crash_system, stop_time=STOP_TIME)


def test_the_reference_run_is_what_the_fixture_says(healthy):
    assert len(healthy) == round(STOP_TIME / STEP) + 1
    # y(t_k) = t_k at the source (computed there as t_k-1 + h, so within an ulp); Gauss-Seidel in
    # the order source, vendor, sink hands each CrashTest its input of t_k before it steps to t_k
    np.testing.assert_allclose(healthy["source.y"], healthy["time"], rtol=0, atol=1e-16)
    np.testing.assert_array_equal(healthy["vendor.y"], healthy["source.y"])
    np.testing.assert_array_equal(healthy["sink.y"], healthy["vendor.y"])
    np.testing.assert_array_equal(healthy["vendor.steps"], np.arange(len(healthy)))
    np.testing.assert_array_equal(healthy["source.count"], np.arange(len(healthy)))


def test_a_proxied_healthy_component_gives_the_same_bits(crash_system, healthy):
    with cosim.Simulation(crash_system, out_of_process=["vendor", "sink"]) as sim:
        sim.step_until(STOP_TIME)
        first = sim.result
        assert first.dtype == healthy.dtype
        np.testing.assert_array_equal(as_matrix(first), as_matrix(healthy))
        sim.reset()  # fmi2Reset through the proxy
        sim.step_until(STOP_TIME)
        np.testing.assert_array_equal(as_matrix(sim.result), as_matrix(healthy))
        inst = sim._instances[sim.component_names.index("vendor")]
        assert inst.out_of_process and Path(inst.unzipdir).name == "vendor"
    assert not [c for c in child_processes() if "cosim_proxy_server" in c]


@pytest.mark.parametrize("mode, ended", [("segfault", f"died of signal {int(signal.SIGSEGV)}"),
                                         ("exit", "exited with code 3"),
                                         ("abort", f"died of signal {int(signal.SIGABRT)}")],
                         ids=["segfault", "exit", "abort"])
def test_a_crash_out_of_process_ends_the_run_with_an_error_and_keeps_the_results(
        crash_system, healthy, tmp_path, mode, ended):
    csv_path, h5_path = tmp_path / "run.csv", tmp_path / "run.h5"
    sim = cosim.Simulation(crash_system, out_of_process=["vendor"], start_values=crash(mode),
                           recorders=[CSVRecorder(csv_path), HDF5Recorder(h5_path)])
    with pytest.raises(FMICallError) as info:
        sim.step_until(STOP_TIME)
    e = info.value
    assert (e.component, e.function, e.status_name, e.time, e.step_index) == (
        "vendor", "fmi2DoStep", "fmi2Fatal", CRASH_TIME, K_CRASH)
    text = str(e)
    assert "component 'vendor'" in text and "at t = 0.05 s" in text
    assert ended in text, text
    assert "fmi2DoStep(currentCommunicationPoint = 0.05, communicationStepSize = 0.001)" in text
    assert "The FMU's own process ended or hung" in text
    # every row up to the last completed step, in memory and in both files, and nothing after
    expected = as_matrix(healthy[:K_CRASH + 1])
    assert e.result["time"][-1] == CRASH_TIME
    np.testing.assert_array_equal(as_matrix(e.result), expected)
    header, rows = read_csv(csv_path)
    assert header == list(healthy.dtype.names)
    np.testing.assert_array_equal(rows, expected)
    import h5py

    with h5py.File(h5_path, "r") as f:
        np.testing.assert_array_equal(as_matrix(f["results"][()]), expected)
    # the other instances were ended legally, the proxied one freed (its process is gone)
    by_name = {i.name: i for i in sim._instances}
    for name in ("source", "sink"):
        assert by_name[name].lifecycle[-2:] == ["fmi2Terminate", "fmi2FreeInstance"], name
        assert by_name[name].state == "freed"
    assert by_name["vendor"].lifecycle[-1] == "fmi2FreeInstance" and by_name["vendor"].state == "freed"
    assert "fmi2Terminate" not in by_name["vendor"].lifecycle
    sim.close()
    assert not [c for c in child_processes() if "cosim_proxy_server" in c]


def test_a_hanging_component_is_killed_after_its_timeout(crash_system):
    sim = cosim.Simulation(crash_system, out_of_process={"vendor": 0.5}, start_values=crash("hang"))
    t0 = time.perf_counter()
    with pytest.raises(FMICallError) as info:
        sim.step_until(STOP_TIME)
    waited = time.perf_counter() - t0
    sim.close()
    assert info.value.component == "vendor" and info.value.time == CRASH_TIME
    assert "did not answer within 0.5 s and was killed" in str(info.value)
    assert 0.5 <= waited < 10.0
    assert len(info.value.result) == K_CRASH + 1


def test_a_failing_child_is_not_called_again(crash_system):
    """After the crash, the proxy answers fmi2Fatal at once and says why (here: a later get)."""
    sim = cosim.Simulation(crash_system, out_of_process=["vendor"], start_values=crash("exit"))
    with pytest.raises(FMICallError):
        sim.step_until(STOP_TIME)
    inst = next(i for i in sim._instances if i.name == "vendor")
    assert any("exited with code 3" in line for line in inst.log_lines())
    sim.close()


@pytest.mark.parametrize("spec, match", [(["vendr"], "did you mean 'vendor'"),
                                         ({"vendor": 0}, "positive number of seconds")],
                         ids=["unknown-name", "bad-timeout"])
def test_bad_out_of_process_arguments_are_refused_with_the_name(crash_system, spec, match):
    with pytest.raises(OutOfProcessError, match=match):
        cosim.Simulation(crash_system, out_of_process=spec)


def test_without_a_compiler_the_error_says_what_is_needed(crash_system, monkeypatch):
    import cosim.fmi.compile
    from cosim.errors import CosimError

    def no_compiler():
        raise cosim.fmi.compile.CompilerNotFound("no C compiler found (tried cc, gcc, clang on PATH)")

    monkeypatch.setattr(cosim.fmi.compile, "find_compiler", no_compiler)
    with pytest.raises(CosimError, match="running a component out of process needs a C compiler"):
        cosim.Simulation(crash_system, out_of_process=["vendor"])


# --------------------------------------------------------------------------- in process, with durable files
IN_PROCESS_RUN = textwrap.dedent("""\
    import sys
    import cosim
    from cosim.master.recording import CSVRecorder, HDF5Recorder
    ssp, folder, durable, mode, t_crash, stop = sys.argv[1:]
    durable = durable == "1"
    recorders = [CSVRecorder(folder + "/run.csv", durable=durable), HDF5Recorder(folder + "/run.h5", durable=durable)]
    cosim.simulate_ssp(ssp, stop_time=float(stop), recorders=recorders,
                       start_values={"vendor.crash_mode": int(mode), "vendor.crash_time": float(t_crash)})
    """)


def run_in_process(crash_system, folder: Path, durable: bool, mode: str = "segfault"):
    from crashkit import MODES

    return subprocess.run([sys.executable, "-c", IN_PROCESS_RUN, str(crash_system), str(folder),
                           "1" if durable else "0", str(MODES[mode]), repr(CRASH_TIME), repr(STOP_TIME)],
                          capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("mode, returncode", [("segfault", -signal.SIGSEGV), ("exit", 3)],
                         ids=["segfault", "exit"])
def test_durable_files_survive_a_crash_of_the_master_process(crash_system, healthy, tmp_path, mode, returncode):
    proc = run_in_process(crash_system, tmp_path, durable=True, mode=mode)
    assert proc.returncode == returncode, proc.stderr
    expected = as_matrix(healthy[:K_CRASH + 1])
    header, rows = read_csv(tmp_path / "run.csv")
    assert header == list(healthy.dtype.names)
    np.testing.assert_array_equal(rows, expected)
    import h5py

    with h5py.File(tmp_path / "run.h5", "r") as f:
        np.testing.assert_array_equal(as_matrix(f["results"][()]), expected)


def test_buffered_files_lose_the_rows_of_a_crashed_process(crash_system, tmp_path):
    """The contrast: without durable=True the rows of the crashed process sit in its buffers."""
    proc = run_in_process(crash_system, tmp_path, durable=False)
    assert proc.returncode == -signal.SIGSEGV, proc.stderr
    lines = (tmp_path / "run.csv").read_text().splitlines()
    assert len(lines) <= 1  # at most the header: all 51 completed rows were still in the buffer


# --------------------------------------------------------------------------- command line
def test_cli_run_out_of_process_names_the_component_and_keeps_the_csv(crash_system, healthy, tmp_path):
    out = tmp_path / "cli.csv"
    proc = subprocess.run([sys.executable, "-m", "stewart_cosim.cli", "run", str(crash_system), "--stop-time",
                           repr(STOP_TIME), "--out-of-process", "vendor", "--set", "vendor.crash_mode=1",
                           "--set", f"vendor.crash_time={CRASH_TIME!r}", "--csv", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    assert "component 'vendor'" in proc.stderr and "t = 0.05 s" in proc.stderr, proc.stderr
    assert "died of signal 11" in proc.stderr
    partial = tmp_path / "cli.partial.csv"  # a failed run's rows; cli.csv stays the last complete run's
    assert f"written to {partial}" in proc.stderr and not out.exists(), proc.stderr
    header, rows = read_csv(partial)
    np.testing.assert_array_equal(rows, as_matrix(healthy[:K_CRASH + 1]))


# --------------------------------------------------------------------------- SSD annotation
@pytest.fixture(scope="module")
def annotated_system(tmp_path_factory, crash_fmu, source_fmu) -> Path:
    """The crash system whose SSD asks for the vendor out of process (timeout 2 s)."""
    from cosim import ssp as S
    from cosim_testkit import make_system, write_package

    fmus = {"source": source_fmu, "vendor": crash_fmu, "sink": crash_fmu}
    structure = make_system(fmus, [("source.y", "vendor.u"), ("vendor.y", "sink.u")])
    structure.default_experiment.annotations = [
        S.master_annotation(STEP, None, ["source", "vendor", "sink"], out_of_process={"vendor": 2.0})]
    return write_package(tmp_path_factory.mktemp("annotated") / "system", structure, fmus)


def test_the_ssd_annotation_runs_a_component_out_of_process(annotated_system):
    from cosim.ssp import SSPPackage, read_ssd

    assert read_ssd(SSPPackage(annotated_system)).settings.out_of_process == {"vendor": 2.0}
    sim = cosim.Simulation(annotated_system, start_values=crash("segfault"))
    assert sim.out_of_process == ["vendor"]
    with pytest.raises(FMICallError, match="died of signal 11") as info:
        sim.step_until(STOP_TIME)
    sim.close()
    assert info.value.component == "vendor" and len(info.value.result) == K_CRASH + 1


def test_an_explicit_empty_list_overrides_the_ssd(annotated_system, healthy):
    with cosim.Simulation(annotated_system, out_of_process=[]) as sim:
        sim.step_until(STOP_TIME)
        assert sim.out_of_process == [] and not any(i.out_of_process for i in sim._instances)
        np.testing.assert_array_equal(as_matrix(sim.result), as_matrix(healthy))


def test_cli_run_durable_keeps_the_rows_when_the_master_itself_crashes(crash_system, healthy, tmp_path):
    out = tmp_path / "durable.csv"
    proc = subprocess.run([sys.executable, "-m", "stewart_cosim.cli", "run", str(crash_system), "--stop-time",
                           repr(STOP_TIME), "--durable", "--set", "vendor.crash_mode=1",
                           "--set", f"vendor.crash_time={CRASH_TIME!r}", "--csv", str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGSEGV, proc.stderr  # in process: the crash takes the master with it
    header, rows = read_csv(tmp_path / "durable.partial.csv")  # renamed to durable.csv only when a run ends
    np.testing.assert_array_equal(rows, as_matrix(healthy[:K_CRASH + 1]))
