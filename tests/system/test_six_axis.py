"""The co-simulated 6 x 6 transmissibility against the analytic discrete loop's, column by column.

Each column is one co-simulation: the base multisine on one axis, all six payload pose
outputs read, the H1 estimate at the lines. In periodic steady state the co-simulation
and the analytic loop compute the same discrete system, so they differ only by what is
left of the start-up transient after the settling period: measured 9e-13 for the
closed loop w_o = w_c = 500 (fast test, short multisine), 1.2e-6 for the passive
platform with the reproduction's multisine (its x mode decays as exp(-1.9 t): after the
6.3 s settling period 7e-6 of the start is left).
"""
import numpy as np
import pytest

from stewart_cosim.experiments.analytic import AnalyticSystem
from stewart_cosim.experiments.paper import FIG6
from stewart_cosim.experiments.six_axis import AXES, cosim_column

pytestmark = pytest.mark.fmu

#: relative to the analytic column's largest element; 100x the measured 9e-13
SHORT_BAND = 1e-10
#: the full passive columns: ~8x the measured 1.2e-6
FULL_BAND = 1e-5
SHORT = {"w_min": 10.0, "w_max": 500.0, "lines": 8}


@pytest.fixture(scope="module")
def analytic(platform):
    return AnalyticSystem(platform)


def _check(default_ssp, analytic, curve, axis, multisine, band):
    w, col, coh = cosim_column(str(default_ssp), axis, curve.parameter_sets, {}, multisine)
    Ta = analytic.loop(curve.controller).base_response_matrix(w)[:, :, axis].T
    err = np.max(np.abs(col - Ta)) / np.max(np.abs(Ta))
    print(f"\n{curve.name}, base {AXES[axis]}: {len(w)} lines {w[0]:g} to {w[-1]:g} rad/s, largest difference "
          f"{err:.3g} of the column's largest element (band {band:g}); coherence >= {coh:.9f}")
    assert err < band


@pytest.mark.parametrize("axis", range(6), ids=list(AXES))
def test_a_closed_loop_column_agrees_at_a_few_lines(default_ssp, analytic, axis):
    _check(default_ssp, analytic, FIG6[3], axis, SHORT, SHORT_BAND)


@pytest.mark.slow
@pytest.mark.parametrize("axis", range(6), ids=list(AXES))
def test_a_passive_column_agrees_at_every_line(default_ssp, analytic, axis):
    _check(default_ssp, analytic, FIG6[0], axis, None, FULL_BAND)
