"""The co-simulation against the analytic discrete loop (issue: "a cross-check that the co-simulation is right").

The analytic loop is the linearised plant, discretised exactly with the plant FMU's holds
(zero-order on the forces, fourth-order Taylor on the base motion), closed with the exact
discrete LADRC, with the master's loop delay (Gauss-Seidel: none; Jacobi: one step). The
co-simulated stepped sine must agree within 0.5 dB and 3 deg wherever |T| > -60 dB (the issue's
band); we also assert a band 50x tighter, because the measured agreement is about 1e-4 dB.
"""
import numpy as np
import pytest

from cosim.analysis.frequency import stepped_sine
from stewart_cosim.broadband import broadband
from stewart_cosim.experiments.analytic import AnalyticSystem
from stewart_cosim.experiments.paper import BASE_X, FIG6, PAYLOAD_X

pytestmark = pytest.mark.fmu

W = np.array([1.0, 8.0, 40.0, 60.6, 90.0, 116.0, 250.0, 600.0, 1000.0])


@pytest.fixture(scope="module")
def analytic(platform):
    return AnalyticSystem(platform)


def _db(x):
    return 20 * np.log10(np.abs(x))


@pytest.mark.parametrize("curve", FIG6, ids=lambda c: c.name)
def test_stepped_sine_matches_the_analytic_loop(default_ssp, analytic, curve):
    frf = stepped_sine(default_ssp, BASE_X, PAYLOAD_X, W, parameter_set=list(curve.parameter_sets), amplitude=1e-5)
    Ta = analytic.loop(curve.controller).base_response(W)[0]
    sel = _db(Ta) > -60.0
    assert sel.sum() >= 6
    ddb = np.abs(frf.mag_dB - _db(Ta))[sel]
    dph = np.abs(np.degrees(np.angle(frf.H / Ta)))[sel]
    assert all(p.converged for p in frf.points)
    assert ddb.max() < 0.5 and dph.max() < 3.0, (ddb, dph)
    assert ddb.max() < 0.01 and dph.max() < 0.06, (ddb, dph)


def test_jacobi_matches_its_own_analytic_loop_and_differs_from_gauss_seidel(default_ssp, analytic):
    curve = FIG6[3]  # 500/500: the one-step delay matters most at high bandwidth
    w = np.array([60.6, 300.0])
    frf = stepped_sine(default_ssp, BASE_X, PAYLOAD_X, w, parameter_set=list(curve.parameter_sets), scheme="jacobi")
    Tj = analytic.loop(curve.controller, scheme="jacobi").base_response(w)[0]
    Tg = analytic.loop(curve.controller, scheme="gauss-seidel").base_response(w)[0]
    np.testing.assert_allclose(frf.mag_dB, _db(Tj), atol=0.01)
    np.testing.assert_allclose(np.degrees(np.angle(frf.H / Tj)), 0.0, atol=0.06)
    assert np.max(np.abs(_db(Tj) - _db(Tg))) > 0.5  # the delay is visible, so the test can tell them apart


def test_parallel_run_on_dask_is_identical_to_serial(default_ssp):
    w = [30.0, 116.0, 500.0]
    serial = stepped_sine(default_ssp, BASE_X, PAYLOAD_X, w, parameter_set="ladrc_500_100")
    parallel = stepped_sine(default_ssp, BASE_X, PAYLOAD_X, w, parameter_set="ladrc_500_100", cluster=2)
    assert np.array_equal(serial.H, parallel.H)


def test_broadband_agrees_with_stepped_sine_where_coherent(default_ssp, analytic):
    """H1 from one periodic multisine run equals the analytic loop at its lines (coherence ~1)."""
    curve = FIG6[2]
    bb = broadband(default_ssp, BASE_X, PAYLOAD_X, parameter_set=list(curve.parameter_sets), w_min=5.0, lines=40,
                   periods=2)
    good = bb.coherence > 0.99
    assert good.mean() > 0.9
    Ta = analytic.loop(curve.controller).base_response(bb.w[good])[0]
    np.testing.assert_allclose(_db(bb.H[good]), _db(Ta), atol=0.01)
    ss = stepped_sine(default_ssp, BASE_X, PAYLOAD_X, bb.w[good][::10], parameter_set=list(curve.parameter_sets))
    np.testing.assert_allclose(ss.mag_dB, _db(bb.H[good][::10]), atol=0.01)
