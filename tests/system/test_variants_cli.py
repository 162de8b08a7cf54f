"""``--variant`` of an ``.ssp`` archive reaches the experiments (frf, regress, reproduce): they open a
package by its path alone, so the variant is repacked as the package's ``SystemStructure.ssd``."""
from __future__ import annotations

import shutil

import pytest

from cosim.ssp import pack_ssp, read_ssd
from stewart_cosim.cli import build_parser
from stewart_cosim.experiments.cli import _system
from stewart_cosim.system import SSP_SOURCE

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def archive(default_system, tmp_path_factory):
    """An .ssp with the default structure and one variant (vendor_controller.ssd) and their FMUs."""
    from cosim.fmi.compile import CompilerNotFound
    from stewart_cosim.native_fmus import build_native_fmu

    tmp = tmp_path_factory.mktemp("variant_archive")
    try:
        vendor = build_native_fmu("LADRCVendor", tmp / "fmus")
    except CompilerNotFound as e:
        pytest.skip(str(e))
    folder = tmp / "system"
    shutil.copytree(SSP_SOURCE / "resources", folder / "resources")
    for ssd in ("SystemStructure.ssd", "vendor_controller.ssd"):
        shutil.copyfile(SSP_SOURCE / ssd, folder / ssd)
    for fmu in [*default_system.fmus.values(), vendor]:
        shutil.copyfile(fmu, folder / "resources" / fmu.name)
    return pack_ssp(tmp / "both.ssp", folder=folder)


@pytest.mark.parametrize("command", [["frf", "--in", "excitation.base.pose[1]", "--out", "plant.payload.pose[1]"],
                                     ["regress"], ["reproduce"]], ids=["frf", "regress", "reproduce"])
def test_the_variant_of_an_archive_is_what_the_experiment_opens(archive, tmp_path, command):
    args = build_parser().parse_args([command[0], str(archive), "--variant", "vendor_controller",
                                      "--build-dir", str(tmp_path / "build"), *command[1:]])
    runnable, _ = _system(args)
    assert runnable.ssd_name is None and runnable.path != archive
    sources = {c.name: c.source for c in read_ssd(runnable.path).system.components}
    assert sources["controller"] == "resources/LADRCVendor.fmu", sources
