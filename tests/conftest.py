"""Shared fixtures: the calibrated platform, and FMUs built once per test session."""
from __future__ import annotations

import numpy as np
import pytest

from stewart_model import Dynamics, Platform


@pytest.fixture(scope="session")
def platform() -> Platform:
    return Platform.from_calibration()


@pytest.fixture(scope="session")
def dyn(platform) -> Dynamics:
    return Dynamics(platform)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """A session folder the project's FMUs are built into (each at most once)."""
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def build(fmu_dir):
    """``build(name)`` returns the path of that FMU, built once per test session."""
    from cosim.build import build_fmu

    def _build(name):
        return build_fmu(name, fmu_dir)

    return _build


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


@pytest.fixture(scope="session")
def default_ssp(tmp_path_factory):
    """The default system packed with freshly built FMUs, once per session."""
    from cosim.system import default_ssp as pack

    return pack(tmp_path_factory.mktemp("system"))


# --------------------------------------------------------------------------- process exit
# pythonfmu 0.7.0's shared library can corrupt the heap in its destructor at interpreter
# exit, after every test has run (valgrind: reads of freed memory in the library
# destructor; seen as "corrupted double-linked list", exit status 134, in a few
# percent of processes that loaded pythonfmu FMUs). The test outcome is decided by
# then; so that a crash in that teardown cannot turn a green run red (or hide a red
# one), the process leaves with pytest's own exit status as soon as pytest is done.
# The `stewart-cosim` CLI does the same (cosim.cli.main).
import os as _os
import sys as _sys


def pytest_sessionfinish(session, exitstatus):
    session.config._stewart_exit_status = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    status = getattr(config, "_stewart_exit_status", None)
    if status is not None:
        _sys.stdout.flush()
        _sys.stderr.flush()
        _os._exit(status)
