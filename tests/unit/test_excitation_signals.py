"""The excitation signals of stewart_excitation: exact derivatives, levels, spectra, refusals.

Truths come from outside the code under test: finite differences for the derivatives,
numerical quadrature for areas, zero-crossing counts and the closed-form phase for
sweeps, the DFT of one sampled period for the multisine's lines and RMS.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

# submodules, not the package root: they import the same way whether or not the
# editable install predates stewart_excitation/__init__.py
from stewart_excitation.base import TIME_TOL
from stewart_excitation.errors import ParameterError
from stewart_excitation.factory import SIGNALS, make_signal
from stewart_excitation.multisine import RandomMultisine
from stewart_excitation.signals import NoSignal, Pulse, Sine, Sweep, smoothstep

# ---------------------------------------------------------------------------- cases
# (signal, time span to test over, finite-difference step)
CASES = {
    "sine": (Sine(2e-3, 60.6, phase=0.3, start=0.05), (0.0, 1.0), 1e-3 / 60.6),
    "sine-cosine-start": (Sine(1e-4, 1000.0, phase=math.pi / 2, start=0.01), (0.0, 0.05), 1e-6),
    "pulse-smooth": (Pulse(1e-3, 2e-3, start=0.1, edge=1e-3), (0.099, 0.1035), 1e-6),
    "pulse-edge-equals-width": (Pulse(-2e-3, 1e-3, start=0.0, edge=1e-3), (-1e-3, 3e-3), 1e-6),
    "sweep-log-up": (Sweep(1e-4, 10.0, 1000.0, 2.0, "log", start=0.1), (0.0, 2.2), 1e-6),
    "sweep-log-down": (Sweep(1e-4, 500.0, 20.0, 1.0, "log"), (0.0, 1.1), 2e-6),
    "sweep-log-constant": (Sweep(1e-4, 50.0, 50.0, 1.0, "log"), (0.0, 1.1), 2e-5),
    "sweep-linear": (Sweep(1e-4, 5.0, 300.0, 1.0, "linear"), (0.0, 1.1), 3e-6),
    "random-log": (RandomMultisine(1e-5, 10.0, 1000.0, 40, seed=3), (0.0, 2.0), 1e-6),
    "random-linear": (RandomMultisine(1e-5, 5.0, 200.0, 20, seed=4, spacing="linear", start=0.2), (0.0, 1.0), 5e-6),
}


def _times(sig, span, delta, n=400, seed=0):
    """Random times in ``span``, at least 3 finite-difference steps from any breakpoint."""
    t = np.random.default_rng(seed).uniform(*span, size=4 * n)
    for b in sig.breakpoints:
        t = t[np.abs(t - b) > 3 * delta]
    assert t.size >= n // 2
    return np.sort(t[:n])


def _fd(f, t, d):
    """Fourth-order central difference of f at t with step d."""
    return (f(t - 2 * d) - 8 * f(t - d) + 8 * f(t + d) - f(t + 2 * d)) / (12 * d)


# ---------------------------------------------------------------------------- exact derivatives
@pytest.mark.parametrize("order", [1, 2, 3, 4], ids=["v=dp", "a=dv", "jerk=da", "snap=djerk"])
@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_derivative_is_exact(case, order):
    sig, span, d = CASES[case]
    t = _times(sig, span, d)
    lower = _fd(lambda x: sig.derivatives(x)[order - 1], t, d)
    exact = sig.derivatives(t)[order]
    scale = np.max(np.abs(exact))
    assert scale > 0
    np.testing.assert_allclose(lower, exact, rtol=0, atol=1e-8 * scale)


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_scalar_path_equals_array_path(case):
    sig, span, d = CASES[case]
    t = np.linspace(*span, 257)
    arr = np.array(sig.derivatives(t))
    one = np.array([sig.derivatives(float(x)) for x in t]).T
    scale = np.max(np.abs(arr), axis=1, keepdims=True) + 1e-300
    np.testing.assert_allclose(one / scale, arr / scale, rtol=0, atol=1e-12)


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_evaluate_is_the_first_three_derivatives(case):
    sig, span, _ = CASES[case]
    t = np.linspace(*span, 33)
    for a, b in zip(sig.evaluate(t), sig.derivatives(t)[:3]):
        np.testing.assert_array_equal(a, b)
    assert len(sig.evaluate(0.5)) == 3


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_zero_before_start(case):
    sig, _, _ = CASES[case]
    start = sig.breakpoints[0]
    t = start - np.array([1.0, 1e-3, 1e-6, 2 * TIME_TOL])
    assert all(np.all(x == 0.0) for x in sig.derivatives(t))
    assert sig.derivatives(float(t[-1])) == (0.0,) * 5


@pytest.mark.parametrize(
    "t", [0.25, np.float64(0.25), 1, np.array(0.25)], ids=["float", "numpy-float", "int", "0-d-array"])
def test_scalar_time_gives_floats(t):
    out = Sine(1e-3, 10.0).derivatives(t)
    assert len(out) == 5 and all(type(x) is float for x in out)


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_array_time_keeps_its_shape(case):
    sig, span, _ = CASES[case]
    t = np.linspace(*span, 12).reshape(3, 4)
    assert all(x.shape == (3, 4) for x in sig.derivatives(t))


def test_no_signal_is_zero():
    t = np.linspace(-1, 1, 11)
    assert all(np.all(x == 0) and x.shape == t.shape for x in NoSignal().derivatives(t))
    assert NoSignal().derivatives(0.3) == (0.0,) * 5


def test_signals_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        Sine(1.0, 1.0).amplitude = 2.0


# ---------------------------------------------------------------------------- sine
def test_sine_start_is_right_continuous_with_velocity_jump():
    A, w, t0 = 1e-4, 60.6, 0.05
    s = Sine(A, w, start=t0)
    assert s.derivatives(t0) == pytest.approx((0.0, A * w, 0.0, -A * w**3, 0.0), abs=1e-15)
    assert s.derivatives(t0 - 0.5 * TIME_TOL)[1] == pytest.approx(A * w)  # within tolerance: started
    assert s.derivatives(t0 - 2 * TIME_TOL) == (0.0,) * 5


def test_cosine_start_jumps_in_displacement():
    A, w = 1e-4, 60.6
    p, v, a = Sine(A, w, phase=math.pi / 2).evaluate(0.0)
    assert (p, v, a) == pytest.approx((A, 0.0, -A * w**2), abs=1e-18)


# ---------------------------------------------------------------------------- pulse
PULSE_LEVELS = [  # (time, expected displacement) of Pulse(1e-3, 1e-3, start=0.1)
    (0.0, 0.0), (0.1 - 1e-6, 0.0), (0.1, 1e-3), (0.1005, 1e-3), (0.101 - 1e-6, 1e-3), (0.101, 0.0), (0.2, 0.0),
]


@pytest.mark.parametrize("t,p", PULSE_LEVELS, ids=[f"t={t!r}" for t, _ in PULSE_LEVELS])
def test_ideal_pulse_levels_and_zero_derivatives(t, p):
    out = Pulse(1e-3, 1e-3, start=0.1).derivatives(t)
    assert out == (p, 0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("how", ["k*h", "t_k+h", "accumulated"])
def test_ideal_pulse_on_the_grid_despite_rounding(how):
    """The Fig. 8 pulse is on for exactly the two communication points 0.1 and 0.1005."""
    h, pulse = 5e-4, Pulse(1e-3, 1e-3, start=0.1)
    ks = np.arange(1, 400)
    if how == "k*h":
        t = ks * h
    elif how == "t_k+h":
        t = (ks - 1) * h + ((ks * h) - (ks - 1) * h)
    else:
        t = np.cumsum(np.full(ks.size, h))
    on = [k for k, tk in zip(ks, t) if pulse.evaluate(float(tk))[0] != 0.0]
    assert on == [200, 201]


@pytest.mark.parametrize("edge", [0.0, 1e-4, 5e-4, 1e-3], ids=["ideal", "0.1ms", "0.5ms", "edge=width"])
def test_pulse_area_is_amplitude_times_width(edge):
    A, W, t0 = 1e-3, 1e-3, 0.1
    pulse = Pulse(A, W, start=t0, edge=edge)
    area, _ = quad(lambda t: pulse.evaluate(t)[0], t0 - 1e-3, t0 + 3e-3, points=pulse.breakpoints, limit=200,
                   epsabs=1e-16, epsrel=1e-12)
    assert area == pytest.approx(A * W, rel=1e-9)
    assert pulse.area == A * W


def test_smooth_pulse_shape():
    A, W, E, t0 = 1e-3, 2e-3, 5e-4, 0.1
    pulse = Pulse(A, W, start=t0, edge=E)
    assert pulse.evaluate(t0 + E / 2)[0] == pytest.approx(A / 2, rel=1e-12)  # half-amplitude points
    assert pulse.evaluate(t0 + W + E / 2)[0] == pytest.approx(A / 2, rel=1e-12)
    plateau = np.linspace(t0 + E + 1e-9, t0 + W - 1e-9, 50)
    assert np.all(np.array(pulse.derivatives(plateau)) == np.array([[A], [0], [0], [0], [0]]))
    t = np.linspace(t0, t0 + E, 200001)
    p, v, a = pulse.evaluate(t)
    assert v.max() == pytest.approx(2.4609375 * A / E, rel=1e-9)  # 630/256 at mid-edge
    assert np.abs(a).max() == pytest.approx(9.372 * A / E**2, rel=1e-3)
    assert np.all(v >= 0) and np.all(np.diff(p) >= 0)  # monotonic rise
    rise, _ = quad(lambda x: pulse.evaluate(x)[1], t0, t0 + E, epsabs=1e-14)
    assert rise == pytest.approx(A, rel=1e-10)


@pytest.mark.parametrize("edge", [1e-4, 1e-3], ids=["short-edge", "edge=width"])
def test_smooth_pulse_is_c4_at_its_corners(edge):
    pulse = Pulse(1e-3, 1e-3, start=0.1, edge=edge)
    eps = 1e-9 * edge
    t = np.linspace(0.1, 0.1 + 1e-3 + edge, 10001)
    scale = np.max(np.abs(np.array(pulse.derivatives(t))), axis=1)
    for b in pulse.breakpoints:
        left = np.array(pulse.derivatives(b - eps))
        right = np.array(pulse.derivatives(b + eps))
        assert np.all(np.abs(right - left) <= 1e-6 * scale), b


def test_smoothstep_derivatives_match_the_polynomial():
    c = [0, 0, 0, 0, 0, 126, -420, 540, -315, 70]
    s = np.linspace(0, 1, 101)
    got = smoothstep(s)
    for n in range(5):
        np.testing.assert_allclose(got[n], np.polynomial.polynomial.polyval(s, np.polynomial.polynomial.polyder(c, n)),
                                   rtol=0, atol=1e-9 * 10 ** n)
    ends = np.array(smoothstep(np.array([0.0, 1.0])))
    np.testing.assert_allclose(ends, [[0, 1], [0, 0], [0, 0], [0, 0], [0, 0]], atol=1e-12)


# ---------------------------------------------------------------------------- sweep
@pytest.mark.parametrize("law,mid", [("log", math.sqrt(10.0 * 1000.0)), ("linear", 505.0)], ids=["log", "linear"])
def test_sweep_instantaneous_frequency(law, mid):
    s = Sweep(1e-4, 10.0, 1000.0, 4.0, law, start=1.0)
    assert float(s.instantaneous_frequency(1.0)) == pytest.approx(10.0, rel=1e-14)
    assert float(s.instantaneous_frequency(5.0)) == pytest.approx(1000.0, rel=1e-12)
    assert float(s.instantaneous_frequency(3.0)) == pytest.approx(mid, rel=1e-12)
    tau = np.linspace(0.1, 3.9, 39)
    fd = _fd(lambda x: _closed_form_phase(law, 10.0, 1000.0, 4.0, x), tau, 1e-4)
    np.testing.assert_allclose(s.instantaneous_frequency(1.0 + tau), fd, rtol=1e-9)
    np.testing.assert_allclose(s.phase(1.0 + tau), _closed_form_phase(law, 10.0, 1000.0, 4.0, tau), rtol=1e-12)


def _closed_form_phase(law, w1, w2, T, tau):
    if law == "linear":
        return w1 * tau + (w2 - w1) * tau**2 / (2 * T)
    return w1 * T / math.log(w2 / w1) * ((w2 / w1) ** (tau / T) - 1.0)


@pytest.mark.parametrize("law", ["log", "linear"])
def test_sweep_zero_crossings_follow_the_phase(law):
    w1, w2, T = 10.0, 1000.0, 2.0
    s = Sweep(1.0, w1, w2, T, law)
    t = np.linspace(0.0, T - 1e-6, 2_000_001)
    p = s.evaluate(t)[0]
    i = np.flatnonzero(np.signbit(p[1:]) != np.signbit(p[:-1]))
    tz = t[i] - p[i] * (t[i + 1] - t[i]) / (p[i + 1] - p[i])  # linear interpolation
    tz = tz[tz > 1e-6]  # the zero at the start is not a crossing
    assert tz.size == math.floor(_closed_form_phase(law, w1, w2, T, T) / math.pi)
    # the n-th crossing is where the closed-form phase reaches n pi
    n = np.arange(1, tz.size + 1)
    np.testing.assert_allclose(_closed_form_phase(law, w1, w2, T, tz), n * math.pi, rtol=0, atol=1e-6)


def test_sweep_is_zero_after_it_ends():
    s = Sweep(1e-4, 10.0, 100.0, 1.0, start=0.5)
    assert s.derivatives(1.5) == (0.0,) * 5
    assert s.derivatives(1.5 - 2 * TIME_TOL)[1] != 0.0
    assert all(np.all(x == 0) for x in s.derivatives(np.array([1.5, 2.0, 1e6])))  # no overflow far out


# ---------------------------------------------------------------------------- multisine
def _one_period(x: RandomMultisine, per_top_line=4):
    N = per_top_line * int(x.harmonics[-1]) + 16
    t = x.start + x.fundamental_period * np.arange(N) / N
    return t, x.evaluate(t)[0]


MULTISINES = {
    "log-auto": RandomMultisine(1e-5, 10.0, 1000.0, 100, seed=1),
    "linear-auto": RandomMultisine(2e-4, 10.0, 1000.0, 100, seed=2, spacing="linear"),
    "log-period": RandomMultisine(1e-3, 5.0, 500.0, 60, seed=3, period=20.0),
    "one-line": RandomMultisine(1e-3, 50.0, 50.0, 1, seed=4),
    "started": RandomMultisine(1e-4, 1.0, 100.0, 30, seed=5, start=0.3),
}


@pytest.mark.parametrize("name", list(MULTISINES), ids=list(MULTISINES))
def test_multisine_rms_over_a_period(name):
    x = MULTISINES[name]
    _, p = _one_period(x)
    assert math.sqrt(np.mean(p**2)) == pytest.approx(x.rms, rel=1e-10)


@pytest.mark.parametrize("name", list(MULTISINES), ids=list(MULTISINES))
def test_multisine_spectrum_is_the_lines_in_the_band(name):
    x = MULTISINES[name]
    _, p = _one_period(x)
    amp = np.abs(np.fft.rfft(p)) * 2 / p.size  # one-sided amplitude per DFT bin (bin m = m w0)
    lines = np.asarray(x.harmonics)
    np.testing.assert_allclose(amp[lines], x.line_amplitude, rtol=1e-9)
    rest = np.delete(amp, lines)
    assert rest.max() < 1e-9 * x.line_amplitude
    assert lines.size == x.n_lines and np.all(np.diff(lines) > 0)
    w = np.asarray(x.frequencies)
    assert np.all(w >= x.w_min * (1 - 1e-12)) and np.all(w <= x.w_max * (1 + 1e-12))
    np.testing.assert_allclose(w, lines * x.fundamental, rtol=1e-15)


def test_multisine_log_lines_follow_the_log_grid():
    x = MULTISINES["log-auto"]
    target = np.geomspace(10.0, 1000.0, 100)
    assert np.max(np.abs(x.frequencies - target)) <= x.fundamental  # rounded to the harmonic grid
    assert x.frequencies[0] == pytest.approx(10.0, rel=1e-14)  # automatic grid: w_min is a line


def test_multisine_automatic_period():
    """w0 = w_min/m, m the smallest integer >= 1/(r - 1), r the log ratio (module docstring)."""
    x = MULTISINES["log-auto"]
    r = 100.0 ** (1 / 99)
    assert x.fundamental == pytest.approx(10.0 / math.ceil(1 / (r - 1)), rel=1e-14)
    assert x.fundamental_period == pytest.approx(13.82, abs=0.01)  # the figure quoted in the README
    np.testing.assert_array_equal(MULTISINES["linear-auto"].frequencies, 10.0 * np.arange(1, 101))


def test_multisine_given_period_sets_the_grid():
    x = MULTISINES["log-period"]
    assert x.fundamental == pytest.approx(2 * math.pi / 20.0, rel=1e-15)
    assert x.fundamental_period == pytest.approx(20.0, rel=1e-15)


def test_multisine_is_periodic():
    x = MULTISINES["started"]
    t = x.start + np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(x.evaluate(t + x.fundamental_period)[0], x.evaluate(t)[0], rtol=0,
                               atol=1e-9 * x.rms)


def test_multisine_seed_reproducibility():
    a = RandomMultisine(1e-5, 10.0, 1000.0, 50, seed=7)
    b = RandomMultisine(1e-5, 10.0, 1000.0, 50, seed=7)
    c = RandomMultisine(1e-5, 10.0, 1000.0, 50, seed=8)
    t = np.linspace(0.0, 1.0, 1001)
    np.testing.assert_array_equal(a.phases, b.phases)
    np.testing.assert_array_equal(a.evaluate(t)[0], b.evaluate(t)[0])
    assert a == b and a != c
    assert np.max(np.abs(a.phases - c.phases)) > 0.1
    # pinned with numpy 2.4 (PCG64, Generator.uniform): if this changes, results that
    # quote a seed are no longer reproducible with this numpy
    assert a.phases[0] == pytest.approx(np.random.default_rng(7).uniform(0.0, 2 * math.pi), rel=0)
    assert RandomMultisine(1.0, 1.0, 2.0, 1, seed=1).phases[0] == pytest.approx(3.2158701122134374, rel=1e-12)


def test_multisine_crest_factor_is_moderate():
    assert 3.0 < MULTISINES["log-auto"].crest_factor < 5.0


# ---------------------------------------------------------------------------- refusals
REFUSALS = {
    "sine-amplitude-nan": ("sine", dict(amplitude=math.nan, frequency=1.0), "amplitude"),
    "sine-amplitude-text": ("sine", dict(amplitude="1e-3", frequency=1.0), "amplitude"),
    "sine-frequency-negative": ("sine", dict(amplitude=1.0, frequency=-1.0), "frequency"),
    "sine-phase-inf": ("sine", dict(amplitude=1.0, frequency=1.0, phase=math.inf), "phase"),
    "sine-start-nan": ("sine", dict(amplitude=1.0, frequency=1.0, start=math.nan), "start"),
    "pulse-width-zero": ("pulse", dict(amplitude=1.0, width=0.0, start=0.0), "width"),
    "pulse-width-negative": ("pulse", dict(amplitude=1.0, width=-1e-3, start=0.0), "width"),
    "pulse-edge-negative": ("pulse", dict(amplitude=1.0, width=1e-3, start=0.0, edge=-1e-4), "edge"),
    "pulse-edge-beyond-width": ("pulse", dict(amplitude=1.0, width=1e-3, start=0.0, edge=2e-3), "edge"),
    "pulse-amplitude-inf": ("pulse", dict(amplitude=math.inf, width=1e-3, start=0.0), "amplitude"),
    "sweep-duration-zero": ("sweep", dict(amplitude=1.0, w_start=1.0, w_stop=10.0, duration=0.0), "duration"),
    "sweep-law-unknown": ("sweep", dict(amplitude=1.0, w_start=1.0, w_stop=10.0, duration=1.0, law="cubic"), "law"),
    "sweep-log-from-zero": ("sweep", dict(amplitude=1.0, w_start=0.0, w_stop=10.0, duration=1.0), "w_start"),
    "sweep-linear-negative": ("sweep", dict(amplitude=1.0, w_start=-1.0, w_stop=10.0, duration=1.0, law="linear"),
                              "w_start"),
    "sweep-stop-nan": ("sweep", dict(amplitude=1.0, w_start=1.0, w_stop=math.nan, duration=1.0), "w_stop"),
    "random-rms-negative": ("random", dict(rms=-1.0, w_min=1.0, w_max=10.0, n_lines=5, seed=0), "rms"),
    "random-w_min-zero": ("random", dict(rms=1.0, w_min=0.0, w_max=10.0, n_lines=5, seed=0), "w_min"),
    "random-band-inverted": ("random", dict(rms=1.0, w_min=10.0, w_max=5.0, n_lines=5, seed=0), "w_max"),
    "random-no-lines": ("random", dict(rms=1.0, w_min=1.0, w_max=10.0, n_lines=0, seed=0), "n_lines"),
    "random-fractional-lines": ("random", dict(rms=1.0, w_min=1.0, w_max=10.0, n_lines=2.5, seed=0), "n_lines"),
    "random-lines-in-a-point-band": ("random", dict(rms=1.0, w_min=5.0, w_max=5.0, n_lines=2, seed=0), "n_lines"),
    "random-seed-negative": ("random", dict(rms=1.0, w_min=1.0, w_max=10.0, n_lines=5, seed=-1), "seed"),
    "random-seed-beyond-int32": ("random", dict(rms=1.0, w_min=1.0, w_max=10.0, n_lines=5, seed=2**31), "seed"),
    "random-spacing-unknown": ("random", dict(rms=1.0, w_min=1.0, w_max=10.0, n_lines=5, seed=0, spacing="cubic"),
                               "spacing"),
    "random-period-negative": ("random", dict(rms=1.0, w_min=1.0, w_max=10.0, n_lines=5, seed=0, period=-1.0),
                               "period"),
    "random-period-too-short": ("random", dict(rms=1.0, w_min=10.0, w_max=100.0, n_lines=50, seed=0, period=1.0),
                                "n_lines"),
}


@pytest.mark.parametrize("case", list(REFUSALS), ids=list(REFUSALS))
def test_bad_parameter_is_refused_by_name(case):
    kind, params, name = REFUSALS[case]
    with pytest.raises(ParameterError) as info:
        make_signal(kind, **params)
    e = info.value
    assert isinstance(e, ValueError)
    assert e.name == name
    assert name in str(e) and repr(params.get(name, e.value)) in str(e)
    assert e.valid and e.valid in str(e)


def test_unknown_kind_is_refused():
    with pytest.raises(ParameterError, match="signal") as info:
        make_signal("square", amplitude=1.0)
    assert info.value.name == "signal" and "'sine'" in info.value.valid


@pytest.mark.parametrize("kind,params,word", [
    ("sine", dict(amplitude=1.0, frequency=1.0, width=1.0), "unexpected width"),
    ("pulse", dict(amplitude=1.0, width=1e-3), "missing start"),
], ids=["unexpected", "missing"])
def test_wrong_keywords_are_a_type_error_listing_the_parameters(kind, params, word):
    with pytest.raises(TypeError, match=word) as info:
        make_signal(kind, **params)
    for f in dataclasses.fields(SIGNALS[kind]):
        if f.init:
            assert f.name in str(info.value)


@pytest.mark.parametrize("kind", list(SIGNALS), ids=list(SIGNALS))
def test_make_signal_builds_each_kind(kind):
    params = {
        "none": {},
        "sine": dict(amplitude=1.0, frequency=2.0),
        "pulse": dict(amplitude=1.0, width=1e-3, start=0.0),
        "sweep": dict(amplitude=1.0, w_start=1.0, w_stop=2.0, duration=1.0),
        "random": dict(rms=1.0, w_min=1.0, w_max=2.0, n_lines=3, seed=0),
    }[kind]
    assert type(make_signal(kind, **params)) is SIGNALS[kind]


# ---------------------------------------------------------------------------- docs
@pytest.mark.parametrize("module", ["base", "signals", "multisine", "factory"])
def test_docstring_examples_run(module):
    import doctest
    import importlib

    mod = importlib.import_module(f"stewart_excitation.{module}")
    result = doctest.testmod(mod, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
