"""The compiled stepping kernel on the project's systems: the Python loop's numbers, bit for bit.

The default system (Python FMUs), the native one (``ssp/native.ssd``) and the vendor
controller variant (renamed connectors, a LinearTransformation of 0.001 on each force),
both schemes, the paper's shock scenario: every recorded output of
``Simulation(kernel=True)`` equals ``Simulation(kernel=False)``'s.
"""
from __future__ import annotations

import numpy as np
import pytest

import cosim
from stewart_cosim.system import SSP_SOURCE, runnable_ssp

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("kernel_systems")


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
@pytest.mark.parametrize("ssd", [None, "native.ssd", "vendor_controller.ssd"])
def test_kernel_equals_the_python_loop(build_dir, ssd, scheme):
    r = runnable_ssp(None if ssd is None else SSP_SOURCE / ssd, build_dir=build_dir)
    results = []
    for kernel in (True, False):
        with cosim.Simulation(r.path, ssd_name=r.ssd_name, parameter_set="shock", scheme=scheme,
                              kernel=kernel) as sim:
            sim.step_until(0.25)
            assert (sim._plan is not None) == kernel
            results.append(sim.result)
    a, b = results
    assert a.dtype == b.dtype and len(a) == len(b) == 501
    assert np.abs(a["plant.payload.pose[1]"]).max() > 1e-7  # the shock moves the payload
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name], equal_nan=True), name
