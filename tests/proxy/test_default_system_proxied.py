"""The default system with its plant out of process equals the in-process run bit for bit.

The plant is a Python FMU (our pyfmu binary): out of process it brings up its own
interpreter in the child, so this also shows the proxy carrying a Python FMU, its log
and every value of the default system's outputs unchanged.
"""
from __future__ import annotations

import numpy as np
import pytest

import cosim

pytestmark = pytest.mark.fmu

STOP = 0.2  # 400 steps of 0.5 ms


def matrix(res):
    return np.column_stack([res[n].astype(np.float64) for n in res.dtype.names])


@pytest.mark.parametrize("proxied", [["plant"], ["plant", "controller", "excitation"]], ids=["plant", "all"])
def test_default_system_out_of_process_is_bit_identical(default_ssp, proxied):
    ref = cosim.simulate_ssp(default_ssp, stop_time=STOP, parameter_set="ladrc_500_500")
    res = cosim.simulate_ssp(default_ssp, stop_time=STOP, parameter_set="ladrc_500_500", out_of_process=proxied)
    assert res.dtype == ref.dtype and len(res) == round(STOP / 5e-4) + 1
    assert np.abs(ref["plant.payload.pose[1]"]).max() > 0  # the system moves
    np.testing.assert_array_equal(matrix(res), matrix(ref))
