"""Fixtures for the system tests: the default system built and packed once per session.

``default_system`` is ``tests/conftest.py``'s ``default_ssp`` (the three FMUs built
into a session folder and ``StewartIsolation.ssp`` packed there by
:func:`stewart_cosim.system.default_ssp`, as ``stewart-cosim build`` and ``stewart-cosim run``
without an SSP do) with the paths of its FMUs. Every test that needs it is marked
``fmu``.
"""
from __future__ import annotations

import importlib.util
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Dict

import pytest

REPO = Path(__file__).resolve().parents[2]


@dataclass(frozen=True)
class DefaultSystem:
    """Where the session's build of the default system lives."""

    build_dir: Path  #: the build folder (``fmus/`` and the package)
    ssp: Path  #: ``build_dir/StewartIsolation.ssp``
    fmus: Dict[str, Path]  #: model identifier -> FMU

    @property
    def fmu_paths(self):
        return sorted(self.fmus.values())


@pytest.fixture(scope="session")
def default_system(default_ssp) -> DefaultSystem:
    """The session's build of the default system (``tests/conftest.py``'s ``default_ssp``), with its FMUs."""
    build_dir = Path(default_ssp).parent
    fmus = {p.stem: p for p in (build_dir / "fmus").glob("*.fmu")}
    assert set(fmus) == {"StewartPlatform", "LADRC", "BaseExcitation"}
    return DefaultSystem(build_dir, Path(default_ssp), fmus)


@pytest.fixture(scope="session")
def load_script():
    """``load_script("examples/fmpy_master.py")``: import a script that is in no package, as a module."""
    def load(relative: str):
        path = REPO / relative
        name = "script_" + path.stem.replace(".", "_")
        if name not in sys.modules:
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules[name] = module
            spec.loader.exec_module(module)
        return sys.modules[name]

    return load


@pytest.fixture
def cli(capsys):
    """``cli("run", "...", ...) -> (exit code, stdout, stderr)``: the command line, in this process."""
    from stewart_cosim.cli import main

    def run(*argv):
        code = main([str(a) for a in argv])
        out, err = capsys.readouterr()
        return code, out, err

    return run
