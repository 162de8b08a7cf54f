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
def built_fmus(tmp_path_factory):
    """Every FMU of the project, built once into a session temp folder: {name: path}."""
    from cosim.build import build_all

    return build_all(tmp_path_factory.mktemp("build"))


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)
