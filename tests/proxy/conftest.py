"""Fixtures of the out-of-process tests: CrashTest, a time source, and a small system around them.

The system (step 1 ms): ``source`` (the master tests' CosimTestSource, y = t) ->
``vendor`` (CrashTest, the component that misbehaves) -> ``sink`` (CrashTest, healthy).
Gauss-Seidel in that order: each CrashTest gets its input of t_k before it steps to
t_k, so every y is t_k, and the step counters (``source.count``, ``*.steps``) are k:
every recorded row says which step it comes from. The crash is chosen with start
values (``vendor.crash_mode``, ``vendor.crash_time``).
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "master"))

from cosim_testkit import SLAVES, build_fmus, make_system, write_package  # noqa: E402
from crashkit import STEP, build_crash_fmu  # noqa: E402


@pytest.fixture(scope="session")
def crash_fmu(tmp_path_factory) -> Path:
    return build_crash_fmu(tmp_path_factory.mktemp("crash_fmu"))


@pytest.fixture(scope="session")
def source_fmu(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("source_fmu")
    build_fmus([SLAVES / "cosimtest_source.py"], out)
    return out / "CosimTestSource.fmu"


@pytest.fixture(scope="session")
def crash_system(tmp_path_factory, crash_fmu, source_fmu) -> Path:
    fmus = {"source": source_fmu, "vendor": crash_fmu, "sink": crash_fmu}
    structure = make_system(fmus, [("source.y", "vendor.u"), ("vendor.y", "sink.u")], step_size=STEP,
                            order=["source", "vendor", "sink"])
    return write_package(tmp_path_factory.mktemp("crash_system") / "system", structure, fmus)
