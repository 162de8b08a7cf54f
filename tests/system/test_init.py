"""``stewart-cosim init DIR``: the default system as an SSP folder of one's own, which runs as it is."""
from __future__ import annotations

import shutil
import zipfile

import pytest

from stewart_cosim.cli import main

pytestmark = pytest.mark.fmu


@pytest.fixture
def build_copy(default_system, tmp_path):
    """A build folder holding the session's Python FMUs (the native ones are built into it as needed)."""
    shutil.copytree(default_system.build_dir / "fmus", tmp_path / "build" / "fmus")
    return tmp_path / "build"


@pytest.mark.slow  # builds every native FMU the variants name (about 25 s)
def test_init_writes_a_folder_that_runs_and_validates(build_copy, tmp_path, capsys):
    folder = tmp_path / "mine"
    assert main(["init", str(folder), "--build-dir", str(build_copy)]) == 0
    out = capsys.readouterr().out
    assert "SystemStructure.ssd" in out and "native.ssd" in out
    for name in ("StewartPlatform", "LADRC", "BaseExcitation"):  # the default system's FMUs, as files
        with zipfile.ZipFile(folder / "resources" / f"{name}.fmu") as z:
            assert "modelDescription.xml" in z.namelist()
    assert not (folder / "generate.py").exists()
    assert (folder / "resources" / "sets" / "passive.ssv").is_file()
    assert main(["run", str(folder), "--stop-time", "0.01", "--no-csv", "--build-dir", str(tmp_path / "other")]) == 0
    assert not (tmp_path / "other").exists() or not any((tmp_path / "other").rglob("*.fmu"))  # nothing built
    assert main(["run", str(folder), "--variant", "native", "--stop-time", "0.01", "--no-csv",
                 "--build-dir", str(tmp_path / "other")]) == 0


def test_init_refuses_a_folder_that_is_not_empty(build_copy, tmp_path, capsys):
    folder = tmp_path / "busy"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    assert main(["init", str(folder), "--no-fmus", "--build-dir", str(build_copy)]) == 5
    assert "not empty" in capsys.readouterr().err and (folder / "notes.txt").read_text() == "mine"
    assert main(["init", str(folder), "--no-fmus", "--force", "--build-dir", str(build_copy)]) == 0
    assert (folder / "SystemStructure.ssd").is_file() and (folder / "notes.txt").read_text() == "mine"


def test_init_without_fmus_writes_the_structures_and_run_builds_them(build_copy, tmp_path):
    folder = tmp_path / "light"
    assert main(["init", str(folder), "--no-fmus", "--build-dir", str(build_copy)]) == 0
    assert not list(folder.rglob("*.fmu"))
    assert main(["run", str(folder), "--stop-time", "0.01", "--no-csv", "--build-dir", str(build_copy)]) == 0
