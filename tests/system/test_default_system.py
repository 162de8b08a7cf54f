"""The default system through the API: the committed SSP, its schemas, its packing, a run.

``ssp/`` is generated (``ssp/generate.py``) from the FMUs' interfaces and the shipped
parameters; these tests check that what is committed is what the generator writes,
that it is valid SSP 1.0, and that the packed system runs as the closed loop of
plant, LADRC and excitation at 2 kHz.
"""
from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cosim import SSPError, simulate_ssp, validate_ssd, validate_ssv
from stewart_cosim.system import runnable_ssp

REPO = Path(__file__).resolve().parents[2]
SSP_DIR = REPO / "ssp"
SSV_FILES = sorted(SSP_DIR.rglob("*.ssv"))


@pytest.mark.fmu
def test_committed_ssp_folder_equals_a_fresh_generation(load_script):
    generate = load_script("ssp/generate.py")
    assert generate.check() == []


def test_default_ssd_validates_against_the_xsd():
    assert validate_ssd(SSP_DIR / "SystemStructure.ssd") == []


@pytest.mark.parametrize("path", SSV_FILES, ids=[p.relative_to(SSP_DIR).as_posix() for p in SSV_FILES])
def test_every_ssv_validates_against_the_xsd(path):
    assert validate_ssv(path) == []


def test_the_named_parameter_sets_are_shipped():
    names = {p.stem for p in (SSP_DIR / "resources" / "sets").glob("*.ssv")}
    assert names == {"passive", "ladrc_100_100", "ladrc_500_100", "ladrc_500_500", "model_x0.2", "model_x5",
                     "shock", "sine_60.6"}


@pytest.mark.fmu
class TestPackage:
    def test_layout_follows_the_ssp_packaging_rules(self, default_system):
        with zipfile.ZipFile(default_system.ssp) as z:
            names = set(z.namelist())
        assert "SystemStructure.ssd" in names
        assert {f"resources/{m}.fmu" for m in default_system.fmus} <= names
        assert {f"resources/{p.relative_to(SSP_DIR / 'resources').as_posix()}" for p in SSV_FILES} <= names

    def test_ssp_archive_is_used_as_it_is(self, default_system, tmp_path):
        r = runnable_ssp(default_system.ssp, tmp_path)
        assert r.path == default_system.ssp and r.packed_from is None
        assert not any(tmp_path.iterdir())

    def test_source_folder_packs_into_the_default_name(self, default_system, tmp_path):
        shutil.copytree(default_system.build_dir / "fmus", tmp_path / "fmus")
        r = runnable_ssp(SSP_DIR, tmp_path)
        assert r.path == tmp_path / "StewartIsolation.ssp" and r.packed_from == SSP_DIR
        assert {p.stem for p in r.built} == set(default_system.fmus)

    def test_a_folder_is_packed_once_per_content(self, default_system, tmp_path):
        """The second resolution of the same folder writes nothing and says so (``repacked``); a changed
        parameter set packs again."""
        folder = tmp_path / "system"
        shutil.copytree(SSP_DIR, folder)
        shutil.copytree(default_system.build_dir / "fmus", tmp_path / "build" / "fmus")
        first = runnable_ssp(folder, tmp_path / "build")
        stamp = first.path.stat().st_mtime_ns, first.path.stat().st_ino
        second = runnable_ssp(folder, tmp_path / "build")
        assert first.repacked and not second.repacked
        assert (second.path.stat().st_mtime_ns, second.path.stat().st_ino) == stamp
        ssv = folder / "resources" / "sets" / "passive.ssv"
        ssv.write_text(ssv.read_text() + "\n")
        third = runnable_ssp(folder, tmp_path / "build")
        assert third.repacked and third.path.stat().st_ino != stamp[1]

    def test_a_folder_with_foreign_absent_fmus_is_refused(self, tmp_path):
        folder = tmp_path / "vendor"
        shutil.copytree(SSP_DIR, folder)
        ssd = folder / "SystemStructure.ssd"
        ssd.write_text(ssd.read_text().replace("resources/StewartPlatform.fmu", "resources/VendorPlant.fmu"))
        with pytest.raises(SSPError, match="resources/VendorPlant.fmu"):
            runnable_ssp(folder, tmp_path / "build")


@pytest.fixture(scope="module")
def result(default_system):
    """The default system run for 1 s (Gauss-Seidel, 2 kHz, all outputs)."""
    return simulate_ssp(default_system.ssp, stop_time=1.0)


@pytest.mark.fmu
class TestRun:
    def test_closed_loop_at_2khz_on_an_exact_time_grid(self, result):
        assert len(result) == 2001
        assert np.array_equal(result["time"], np.arange(2001) / 2000)
        names = set(result.dtype.names)
        for needed in ("plant.payload.pose[1]", "controller.leg.force[1]", "controller.estimate.disturbance[1]",
                       "excitation.base.snap[1]"):
            assert needed in names

    def test_the_default_experiment_is_the_papers_fig_7_sine(self, result):
        t = result["time"]
        assert np.allclose(result["excitation.base.pose[1]"], 1e-4 * np.sin(60.6 * t), rtol=0, atol=1e-15)

    def test_ladrc_holds_the_payload_within_a_few_micrometres(self, result):
        # the passive platform would amplify the 0.1 mm base motion ~17x at this resonance
        assert np.abs(result["plant.payload.pose[1]"]).max() < 5e-6
        assert np.abs(result["controller.leg.force[1]"]).max() <= 50.0


def test_the_default_system_runs_strict(default_system):
    """Every unconnected input of the default system has its value set on purpose (in the bound
    parameter sets), so a strict run accepts it."""
    from cosim import Simulation

    with Simulation(default_system.ssp, strict=True) as sim:
        sim.step_until(0.01)
        assert set(sim.unconnected_inputs) == {f"plant.payload.wrench[{i}]" for i in range(1, 7)} | {
            f"controller.reference[{i}]" for i in range(1, 7)}
