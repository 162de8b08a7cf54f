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
