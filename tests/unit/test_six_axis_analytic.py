"""The analytic 6 x 6 transmissibility: its x -> x element is Fig. 6's, and it has the platform's symmetries.

The hexapod's joints are symmetric under the mirror y -> -y (legs 1-6, 2-5, 3-4 swap), its
payload centre of mass lies on z and its inertia is diagonal: the mirror is an exact
symmetry, so the "even" pose set {x, z, theta} and the "odd" set {y, phi, psi} do not couple.
The joints also have the 3-fold rotation about z, but the payload's inertia (Table 1:
I_xx = 0.041, I_yy = 0.044 kg m^2) does not: only with I_xx = I_yy is T invariant under
the 120 degree rotation (then x -> x equals y -> y); with the paper's inertia the two
differ (measured below, not assumed).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from stewart_cosim.experiments.analytic import AnalyticSystem
from stewart_cosim.experiments.six_axis import rotation_length, scaled, singular_values
from stewart_ladrc.law import LADRCParams

W = np.geomspace(1.0, 1000.0, 37)
TUNINGS = {"passive": None, "ladrc_100_100": LADRCParams(100.0, 100.0), "ladrc_500_500": LADRCParams(500.0, 500.0)}
EVEN, ODD = [0, 2, 4], [1, 3, 5]


@pytest.fixture(scope="module")
def analytic(platform):
    return AnalyticSystem(platform)


@pytest.mark.parametrize("name", list(TUNINGS), ids=list(TUNINGS))
def test_x_to_x_is_the_fig6_element(analytic, name):
    loop = analytic.loop(TUNINGS[name])
    T = loop.base_response_matrix(W)
    for j in range(6):
        np.testing.assert_allclose(T[:, :, j], loop.base_response(W, axis=j)[:6].T, rtol=1e-12, atol=0)
    np.testing.assert_allclose(T[:, 0, 0], loop.base_response(W)[0], rtol=1e-12, atol=0)


@pytest.mark.parametrize("name", list(TUNINGS), ids=list(TUNINGS))
def test_mirror_symmetry_decouples_even_and_odd_axes(analytic, name):
    """T couples {x, z, theta} with {y, phi, psi} only to rounding, open and closed loop."""
    T = analytic.loop(TUNINGS[name]).base_response_matrix(W)
    scale = np.max(np.abs(T), axis=(1, 2))[:, None, None]
    cross = np.abs(T[:, EVEN][:, :, ODD]) / scale
    cross2 = np.abs(T[:, ODD][:, :, EVEN]) / scale
    assert max(cross.max(), cross2.max()) < 1e-12


def _c3(platform):
    """The 120 degree rotation about z acting on a pose (translation and rotation alike)."""
    c, s = np.cos(2 * np.pi / 3), np.sin(2 * np.pi / 3)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    Q = np.zeros((6, 6))
    Q[:3, :3] = Q[3:, 3:] = R
    return R, Q


def test_joints_have_the_three_fold_symmetry(platform):
    R, _ = _c3(platform)
    for joints in (platform.geometry.base_joints, platform.geometry.payload_joints):
        p = np.asarray(joints)
        q = p @ R.T
        assert max(np.min(np.linalg.norm(p - x, axis=1)) for x in q) < 1e-12


@pytest.mark.parametrize("name", list(TUNINGS), ids=list(TUNINGS))
def test_three_fold_symmetry_with_an_isotropic_payload(platform, name):
    """With I_xx = I_yy the 6 x 6 is invariant under the 120 degree rotation: T = Q T Q^T,
    so x -> x equals y -> y and the singular values do not depend on the azimuth."""
    I = np.array(platform.payload.inertia, dtype=float)
    I[0, 0] = I[1, 1] = 0.5 * (I[0, 0] + I[1, 1])
    p = replace(platform, payload=replace(platform.payload, inertia=I))
    T = AnalyticSystem(p).loop(TUNINGS[name]).base_response_matrix(W)
    _, Q = _c3(p)
    scale = np.max(np.abs(T))
    np.testing.assert_allclose(Q @ T @ Q.T, T, rtol=0, atol=1e-10 * scale)
    np.testing.assert_allclose(T[:, 1, 1], T[:, 0, 0], rtol=1e-9)
    np.testing.assert_allclose(T[:, 3, 3], T[:, 4, 4], rtol=1e-9)


def test_the_papers_inertia_breaks_x_y_equality(platform, analytic):
    """I_xx != I_yy: y -> y is not x -> x. The difference is small away from the x+theta and y+phi
    modes (114 and 116 rad/s) and largest between them."""
    T = analytic.loop(None).base_response_matrix(W)
    d = np.abs(np.abs(T[:, 1, 1]) / np.abs(T[:, 0, 0]) - 1.0)
    print(f"\n| |T_yy| / |T_xx| - 1 | max {d.max():.3g} at {W[np.argmax(d)]:.1f} rad/s; below 30 rad/s "
          f"{d[W < 30].max():.2g}")
    assert d.max() > 1e-3
    assert W[np.argmax(d)] > 80.0


def test_scaling_keeps_the_diagonal_and_weighs_rotations(platform, analytic):
    L = rotation_length(platform)
    T = analytic.loop(None).base_response_matrix(W)
    Ts = scaled(T, L)
    np.testing.assert_allclose(np.diagonal(Ts, axis1=1, axis2=2), np.diagonal(T, axis1=1, axis2=2), rtol=1e-15)
    np.testing.assert_allclose(Ts[:, 0, 4], T[:, 0, 4] / L)
    s = singular_values(T, L)
    assert s.shape == (W.size, 6) and np.all(np.diff(s, axis=1) <= 0)
    assert np.all(s[:, 0] >= np.abs(T[:, 0, 0]) * (1 - 1e-12))  # sigma_1 bounds every element
