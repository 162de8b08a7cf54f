"""Several system structures in one package (SSP 1.0: any ``.ssd`` at the root of an ``.ssp``):
listed, chosen by name (``--variant``), refused by name when absent."""
from __future__ import annotations

import pytest

from cosim import Simulation
from cosim import ssp as S
from cosim.errors import SSPError
from cosim_testkit import make_system, write_package


@pytest.fixture
def two_variants(tmp_path, fmus):
    """A package whose default system feeds the source into a gain, and whose variant ``alt.ssd``
    feeds it into an integrator instead."""
    comps = {"src": fmus["source"], "gain": fmus["gain"], "integ": fmus["integrator"]}
    default = make_system(comps, [("src.y", "gain.u")], step_size=0.01, name="default")
    folder = tmp_path / "pkg"
    write_package(folder, default, comps, pack=False)
    alt = make_system(comps, [("src.y", "integ.u")], step_size=0.01, name="alt")
    S.write_ssd(alt, folder / "alt.ssd")
    return folder, S.pack_ssp(tmp_path / "pkg.ssp", folder)


def test_the_package_lists_its_variants_default_first(two_variants):
    folder, archive = two_variants
    for where in (folder, archive):
        assert S.SSPPackage(where).variants() == ["SystemStructure.ssd", "alt.ssd"]
        assert S.SSPPackage(where).variant("alt") == S.SSPPackage(where).variant("alt.ssd") == "alt.ssd"


def test_a_variant_is_run_by_name_from_the_archive_and_the_folder(two_variants):
    from stewart_cosim.system import runnable_ssp

    for where in two_variants:
        r = runnable_ssp(where, variant="alt")
        with Simulation(r.path, ssd_name=r.ssd_name, start_values={"integ.x0": 0.0}) as sim:
            assert sim.structure.system.name == "alt"
            sim.step_until(0.1)
            x = sim.result["integ.x"]
        assert x[-1] == pytest.approx(0.1 ** 2 / 2, rel=0.2)  # the integral of the time source, not the gain
        with Simulation(runnable_ssp(where).path) as sim:
            assert sim.structure.system.name == "default"


def test_an_unknown_variant_is_refused_with_the_ones_there_are(two_variants):
    from stewart_cosim.system import runnable_ssp

    _, archive = two_variants
    with pytest.raises(SSPError, match=r"no variant 'nope'; it has SystemStructure \(SystemStructure.ssd\), "
                                       r"alt \(alt.ssd\)"):
        runnable_ssp(archive, variant="nope")
    with pytest.raises(SSPError, match="both an .ssd file and a variant"):
        runnable_ssp(two_variants[0] / "alt.ssd", variant="alt")


def test_the_command_line_runs_and_validates_a_variant(two_variants, capsys):
    from stewart_cosim.cli import main

    _, archive = two_variants
    assert main(["run", str(archive), "--variant", "alt", "--stop-time", "0.05", "--no-csv"]) == 0
    out = capsys.readouterr().out
    assert "pkg.ssp  [alt.ssd]:" in out
    assert "integ.x     1.000000e-03" in out  # fed by the source (in the default system it is not: 0)
    # 1: FMPy's validation finds no InitialUnknowns in the fake slaves (pythonfmu writes none); the rest is clean
    assert main(["validate", str(archive)]) == 1
    out = capsys.readouterr().out
    assert "variants: 2 system structures" in out and "SystemStructure.ssd (checked), alt.ssd" in out
    assert main(["validate", str(archive), "--variant", "alt"]) == 1
    assert "SystemStructure.ssd, alt.ssd (checked)" in capsys.readouterr().out
