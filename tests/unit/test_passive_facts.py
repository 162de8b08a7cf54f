"""The passive platform's numbers the report states (``stewart_cosim.experiments.passive``), each
against a computation that does not share its shortcut.

- the plateau ``C A B_a`` against the frequency response solved at 1e6 rad/s;
- massless legs: no plateau, and the 20 dB/decade roll-off of a spring-damper
  isolator above k/c, measured between 1e4 and 1e5 rad/s;
- the x mode's decay rate ``zeta w_n`` against the envelope of a free response
  (the linear model integrated by its matrix exponential, x released from 1 mm);
- every number moves with the leg masses (and the massless variant does not).
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from stewart_cosim.experiments.passive import passive_facts, plateau, x_mode
from stewart_model import Dynamics, Platform
from stewart_model.linearize import base_frequency_response, linearize
from stewart_model.params import Legs


@pytest.fixture(scope="module")
def lin(platform):
    return linearize(Dynamics(platform))


def _db(x):
    return 20.0 * np.log10(np.abs(x))


def test_the_plateau_is_the_response_at_very_high_frequency(lin):
    T = base_frequency_response(lin, np.array([1e6]), 0)[0, 0]
    p = plateau(lin)
    assert p < 0 and abs(T.imag) < 1e-3 * abs(T)  # real, in antiphase
    assert abs(_db(T) - _db(p)) < 1e-4
    assert abs(T.real - p) < 1e-5 * abs(p)


def test_massless_legs_have_no_plateau_and_roll_off_at_20_db_per_decade_above_k_over_c(platform):
    """A spring-damper isolator: above k/c the dampers carry the base motion, T -> c / (m s)."""
    light = platform.with_massless_legs()
    assert light.legs.upper_mass == light.legs.lower_mass == 0.0
    assert not light.legs.upper_inertia.any() and not light.legs.lower_inertia.any()
    assert light.payload == platform.payload and np.array_equal(light.legs.stiffness, platform.legs.stiffness)
    lin0 = linearize(Dynamics(light))
    assert plateau(lin0) == 0.0
    T = base_frequency_response(lin0, np.array([1e4, 1e5]), 0)[0]
    slope = _db(T[1]) - _db(T[0])  # dB per decade
    assert -20.1 < slope < -19.9, slope
    f = passive_facts(platform)
    assert f["damper_corner_rad_s"] == pytest.approx(platform.legs.stiffness[0] / platform.legs.damping[0])
    assert f"{f['damper_corner_rad_s']:.0f}" == "977"  # fmus/plant/README.md


def test_the_x_modes_decay_rate_is_the_free_responses_envelope(lin):
    m = x_mode(lin)
    assert m["decay_1_per_s"] == pytest.approx(m["zeta"] * m["w_rad_s"], rel=1e-15)
    # free response of x from 1 mm, 3 s at 0.1 ms, by the exact exponential of the linear model
    h, n = 1e-4, 30000
    Phi = expm(lin.A * h)
    X = np.zeros(12)
    X[0] = 1e-3
    x = np.empty(n)
    for k in range(n):
        x[k] = X[0]
        X = Phi @ X
    t = np.arange(n) * h
    # the positive peaks after 1 s (the faster modes have died out), log-linear fit of their heights
    k = np.nonzero((x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:]) & (t[1:-1] > 1.0))[0] + 1
    assert len(k) > 15
    slope = np.polyfit(t[k], np.log(x[k]), 1)[0]
    assert -slope == pytest.approx(m["decay_1_per_s"], rel=0.01), (-slope, m)
    period = np.mean(np.diff(t[k]))
    assert 2 * math.pi / period == pytest.approx(m["w_rad_s"] * math.sqrt(1 - m["zeta"] ** 2), rel=0.01)


def test_the_numbers_move_with_the_leg_masses(platform):
    from dataclasses import replace

    base = passive_facts(platform)
    lighter = passive_facts(replace(platform, legs=replace(platform.legs, lower_mass=platform.legs.lower_mass / 2)))
    assert lighter["leg_mass_kg"]["lower"] == pytest.approx(base["leg_mass_kg"]["lower"] / 2)
    assert lighter["plateau_dB"] < base["plateau_dB"] - 1.0  # less stator inertia, less coupling
    for f in ("300", "1000", "3000"):
        assert lighter["transmissibility_dB"][f] != base["transmissibility_dB"][f]
    assert lighter["x_mode"]["w_rad_s"] != base["x_mode"]["w_rad_s"]
    assert lighter["massless_legs"] == base["massless_legs"]  # no leg mass either way


def test_the_calibrated_platforms_numbers_as_the_readmes_state_them(platform):
    """README.md and fmus/plant/README.md quote these, at these precisions."""
    f = passive_facts(platform)
    assert f"{f['plateau_dB']:.1f}" == "-10.6"
    assert [f"{f['transmissibility_dB'][w]:.1f}" for w in ("300", "1000", "3000")] == ["-8.4", "-10.4", "-10.6"]
    assert [f"{f['massless_legs']['transmissibility_dB'][w]:.1f}" for w in ("300", "1000", "3000")] == \
        ["-13.7", "-35.0", "-47.3"]
    m = f["x_mode"]
    assert (f"{m['zeta']:.3f}", f"{m['w_rad_s']:.1f}", f"{m['decay_1_per_s']:.2f}") == ("0.031", "60.7", "1.88")
