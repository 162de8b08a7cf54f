"""The examples in ``examples/``: they run, and they show what they claim.

- ``fmpy_master.py`` (FMPy's FMU2Slave only) gives, bit for bit, what
  ``cosim.simulate_ssp`` gives on the default system with Gauss-Seidel.
- ``plant_open_loop.py`` (the plant under ``fmpy.simulate_fmu``) reaches the
  analytic steady amplitude at the first resonance, 24.6 dB.
"""
from __future__ import annotations

import ast
import csv
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.fmu

STOP = 0.5  # [s], 1000 steps: long enough for the loop to be in its steady regime


@pytest.fixture(scope="module")
def fmpy_master(load_script):
    return load_script("examples/fmpy_master.py")


class TestFmpyMaster:
    def test_imports_only_fmpy_numpy_and_the_standard_library(self):
        tree = ast.parse((REPO / "examples" / "fmpy_master.py").read_text())
        roots = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                roots |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                roots.add(node.module.split(".")[0])
        third_party = roots - set(sys.stdlib_module_names) - {"__future__"}
        assert third_party == {"fmpy", "numpy"}

    @pytest.mark.parametrize("start_values, parameter_set", [
        pytest.param(None, None, id="default-system"),
        pytest.param({"controller.active": "false"}, "passive", id="passive"),
        pytest.param({"controller.omega_c": 100.0, "controller.omega_o": 100.0}, "ladrc_100_100",
                     id="ladrc-100-100"),
    ])
    def test_bit_for_bit_equal_to_cosim_gauss_seidel(self, fmpy_master, default_system, start_values,
                                                     parameter_set):
        from cosim import simulate_ssp

        ours = fmpy_master.main(default_system.fmu_paths, stop_time=STOP, start_values=start_values)
        theirs = simulate_ssp(default_system.ssp, stop_time=STOP, scheme="gauss-seidel",
                              parameter_set=parameter_set)
        assert ours.dtype.names == theirs.dtype.names
        assert len(ours) == len(theirs) == round(STOP / 5e-4) + 1
        differing = [n for n in ours.dtype.names if not np.array_equal(ours[n], theirs[n])]
        assert differing == []
        assert np.abs(ours["controller.leg.force[1]"]).max() > 0 or parameter_set == "passive"

    def test_writes_csv_as_a_script(self, default_system, tmp_path):
        out = tmp_path / "fmpy.csv"
        proc = subprocess.run([sys.executable, str(REPO / "examples" / "fmpy_master.py"),
                               *map(str, default_system.fmu_paths), "--stop-time", "0.05", "--csv", str(out)],
                              capture_output=True, text=True, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert "100 steps" in proc.stdout
        with open(out) as f:
            rows = list(csv.reader(f))
        assert rows[0][:2] == ["time", "plant.payload.pose[1]"]
        assert len(rows) == 1 + 101
        assert float(rows[-1][0]) == 0.05

    def test_runs_in_the_documented_order_beside_the_native_fmus(self, default_system, tmp_path):
        """README's order: `stewart-cosim build` (which writes the native variants into stewart-build/fmus too),
        then the script without arguments. It took stewart-build/fmus/*.fmu and stopped with a traceback at the
        first FMU it is not written for; it takes its three by name now."""
        import shutil

        from cosim.fmi.compile import CompilerNotFound
        from stewart_cosim.native_fmus import build_native_fmu

        fmu_dir = tmp_path / "stewart-build" / "fmus"
        fmu_dir.mkdir(parents=True)
        for path in default_system.fmu_paths:
            shutil.copy(path, fmu_dir)
        try:
            build_native_fmu("BaseExcitationNative", fmu_dir)  # the smallest of the native FMUs
        except CompilerNotFound as e:
            pytest.skip(f"no C compiler for a native FMU: {e}")
        proc = subprocess.run([sys.executable, str(REPO / "examples" / "fmpy_master.py"), "--stop-time", "0.05"],
                              capture_output=True, text=True, cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr
        assert "100 steps" in proc.stdout
        assert (tmp_path / "stewart-build" / "results" / "fmpy_master.csv").is_file()

    def test_a_foreign_fmu_is_refused_in_one_line(self, default_system, tmp_path):
        proc = subprocess.run([sys.executable, str(REPO / "examples" / "fmpy_master.py"),
                               str(default_system.fmus["StewartPlatform"]), str(tmp_path / "LADRC.fmu")],
                              capture_output=True, text=True, cwd=tmp_path)
        assert proc.returncode == 2
        assert "Traceback" not in proc.stderr
        assert "LADRC.fmu: no such FMU" in proc.stderr

    def test_a_refused_parameter_raises_fmpys_error(self, fmpy_master, default_system, capfd, caplog):
        from fmpy.fmi1 import FMICallException

        with pytest.raises(FMICallException) as info:
            fmpy_master.main(default_system.fmu_paths, stop_time=0.01, start_values={"controller.omega_o": -1.0})
        assert info.value.status == 3  # fmi2Error: the FMI layer reports the slave's exception
        # the FMU's log message: printed by FMPy's default logger, or, once cosim has run in
        # this process, routed by FMPy's process-wide logger proxy to cosim's "cosim.fmu" logger
        assert "omega_o = -1.0 is invalid" in capfd.readouterr().out + caplog.text

    def test_refuses_a_missing_fmu(self, fmpy_master, default_system):
        with pytest.raises(ValueError, match="no FMU given for"):
            fmpy_master.main([default_system.fmus["StewartPlatform"]], stop_time=0.01)


class TestPlantOpenLoop:
    def test_steady_amplitude_matches_the_analytic_transmissibility(self, load_script, default_system):
        example = load_script("examples/plant_open_loop.py")
        r = example.main(default_system.fmus["StewartPlatform"], stop_time=6.0)
        assert len(r["result"]) == 12001
        # the linearised model and the FMU's exact discretisation with the Taylor hold
        assert abs(r["difference_db"]) < 0.01
        # the calibration target (fmus/plant/README.md: peak 24.600 dB at 60.6 rad/s)
        assert r["transmissibility_db"] == pytest.approx(24.6, abs=0.02)
        assert r["amplitude"] == pytest.approx(1e-4 * 10 ** (24.6 / 20), rel=3e-3)
