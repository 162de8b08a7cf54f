"""Fixtures for the master tests: fake-slave FMUs built once per session, and an SSP builder.

See :mod:`cosim_testkit` for the helpers. ``CosimTestGainMM`` is the gain with its
model description post-processed to declare u, bias and y in mm.
"""
from __future__ import annotations

from typing import Dict
from pathlib import Path

import pytest

from cosim_testkit import SLAVE_SCRIPTS, SLAVES, add_units, build_fmus, make_system, write_package


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> Dict[str, Path]:
    """``{"source"|"gain"|"integrator"|"faulty"|"discrete"|"gain_mm": path to .fmu}``."""
    out = tmp_path_factory.mktemp("fake_fmus")
    build_fmus([SLAVES / s for s in SLAVE_SCRIPTS.values()], out)
    paths = {key: out / f"CosimTest{key.capitalize()}.fmu" for key in SLAVE_SCRIPTS}
    for p in paths.values():
        assert p.is_file(), p
    paths["gain_mm"] = add_units(paths["gain"], out / "CosimTestGainMM.fmu", {"u": "mm", "bias": "mm", "y": "mm"},
                                 {"m": {"m": 1}, "mm": {"m": 1, "factor": 0.001}})
    return paths


@pytest.fixture
def make_ssp(tmp_path):
    """``make_ssp({"a": fmu, ...}, connections=[("a.y", "b.u")], ...) -> path to a packed .ssp``.

    Keyword arguments go to :func:`make_system`, except ``ssv`` (``{member: ParameterSet}``
    written into the package) and ``pack`` (False: return the unpacked folder).
    """
    counter = [0]

    def make(fmus_by_component, connections=(), ssv=None, pack=True, **kw):
        counter[0] += 1
        structure = make_system(fmus_by_component, connections, **kw)
        return write_package(tmp_path / f"system{counter[0]}", structure, fmus_by_component, ssv, pack)

    return make
