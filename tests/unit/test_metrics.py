"""Signal metrics against signals whose answers are known in closed form."""
import math

import numpy as np
import pytest

from cosim.analysis.metrics import fit_sine, h1_estimate, peak, rms, settling_time, whole_periods


@pytest.mark.parametrize("n_periods", [0.7, 1.0, 3.3], ids=["partial", "one", "several"])
def test_fit_sine_recovers_amplitude_phase_offset(n_periods):
    w = 37.0
    t = np.arange(0, n_periods * 2 * np.pi / w, 1e-4)
    f = fit_sine(t, 0.3 * np.sin(w * t - 1.1) + 0.05, w)
    assert f.amplitude == pytest.approx(0.3, rel=1e-12)
    assert f.phase == pytest.approx(-1.1, abs=1e-12)
    assert f.offset == pytest.approx(0.05, abs=1e-12)
    assert f.residual_rms < 1e-13


def test_whole_periods():
    assert whole_periods(2 * np.pi, 1e-3, 3) == 3000


def test_settling_time_of_a_decaying_exponential():
    t = np.arange(0, 5, 1e-4)
    y = np.where(t >= 1.0, np.exp(-2.0 * (t - 1.0)), 0.0)
    # 2 % of the peak: exp(-2 tau) = 0.02 -> tau = ln(50)/2
    assert settling_time(t, y, band=0.02, final=0.0, start=1.0) == pytest.approx(math.log(50) / 2, abs=2e-4)
    assert settling_time(t[t < 1.5], y[t < 1.5], band=0.02, final=0.0, start=1.0) == math.inf


def test_peak_and_rms():
    t = np.linspace(0, 1, 100001)
    y = 2 * np.sin(2 * np.pi * 5 * t)
    assert peak(y) == pytest.approx(2.0, rel=1e-9)
    assert rms(y) == pytest.approx(math.sqrt(2), rel=1e-4)


def test_h1_estimate_of_a_known_filter():
    """y = x filtered by a known discrete system: H1 equals its frequency response, coherence 1."""
    import scipy.signal

    h = 1e-3
    rng = np.random.default_rng(1)
    u = rng.normal(size=2**15)
    b, a = scipy.signal.butter(2, 0.2)
    y = scipy.signal.lfilter(b, a, u)
    w, H, coh = h1_estimate(u, y, h, nperseg=1024)
    _, Htrue = scipy.signal.freqz(b, a, worN=w * h)
    sel = (w > 2 * np.pi * 5) & (w < 2 * np.pi * 150)
    assert np.max(np.abs(H[sel] / Htrue[sel] - 1)) < 0.05
    assert coh[sel].min() > 0.98
