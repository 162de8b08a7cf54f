"""Unit tests of the LADRC law (``fmus/controller/stewart_ladrc``), no FMI.

Everything is checked against what it must obey: closed-loop poles where the
bandwidth parameterisation puts them (paper eq. 34; exp(-w h) for the discrete
ESO of Miklosovic, Radke & Gao 2006), closed-form step responses, the steady
state of disturbance rejection, convergence orders as h -> 0, Ackermann's
formula, and decoupling. Reference models are built here from the paper's
equations, not taken from the package.

Tolerances for eigenvalues: a root of multiplicity m moves by about
(coefficient perturbation)^(1/m), and a backward-stable eigensolver perturbs
the (balanced) matrix by ~eps times its size, so we allow 10 eps^(1/m) relative
to the spectral radius (6e-5 for a triple root, 1.5e-7 for a double one, 1e-12
for simple roots).
Characteristic-polynomial coefficients are well conditioned and are compared
at 1e-12.
"""
from __future__ import annotations

import math

import control
import numpy as np
import pytest
from scipy.linalg import expm

from stewart_model.params import ParameterError
from stewart_ladrc.analysis import (
    channel_closed_loop,
    channel_closed_loop_continuous,
    channel_controller,
    close_loop,
    double_integrator_zoh,
    mimo_controller,
)
from stewart_ladrc.law import (
    LADRCParams,
    MimoLADRC,
    design,
    eso_gains_continuous,
    eso_gains_current,
    eso_gains_predictive,
    extended_plant_zoh,
    pd_gains_continuous,
    pd_gains_pole_mapped,
)

EPS = np.finfo(float).eps
TOL_ROOT = {1: 1e-12, 2: 10 * EPS ** 0.5, 3: 10 * EPS ** (1 / 3)}
TOL_COEF = 1e-12
H = 5e-4  # the project's communication step [s]
EXACT = ("current", "predictive")


# ----------------------------------------------------------------------------- helpers
def assert_roots(found, expected, scale=None):
    """Every (value, multiplicity) in ``expected`` is matched by that many of ``found``.

    Tolerance TOL_ROOT[m] relative to ``scale``, default the largest |value|.
    """
    found = list(np.asarray(found, dtype=complex))
    scale = max(abs(v) for v, _ in expected) if scale is None else scale
    assert len(found) == sum(m for _, m in expected)
    for value, m in expected:
        found.sort(key=lambda p: abs(p - value))
        near, found = found[:m], found[m:]
        tol = TOL_ROOT[m] * scale
        err = max(abs(p - value) for p in near)
        assert err <= tol, f"root {value} (x{m}): error {err:.3g} > {tol:.3g}; found {near}"


def assert_poly(A, roots):
    """Characteristic polynomial of ``A`` equals prod (z - root), coefficient-wise."""
    ref = np.real(np.poly(np.asarray(roots, dtype=complex)))
    got = np.real(np.poly(A))
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(got - ref)) <= TOL_COEF * scale, (got, ref)


def s_roots(omega, xi):
    """Roots of s^2 + 2 xi w s + w^2 (paper eq. 27), exact for xi = 1."""
    if xi == 1.0:
        return [complex(-omega)] * 2
    return list(np.roots([1.0, 2.0 * xi * omega, omega * omega]).astype(complex))


def paper_closed_loop(omega_o, omega_c, xi=1.0, b0=1.0, b=None):
    """Continuous loop of eqs. 18-28 built from the equations: states [x1, x2, z1, z2, z3].

    Inputs [r, f], plant ydd = b u + f. (The paper's eq. 32 prints A - LC + BK/b0
    for the observer block; with u = (kp r - K z)/b0 it is A - LC - BK/b0.)
    """
    b = b0 if b is None else b
    b1, b2, b3 = 3 * omega_o, 3 * omega_o**2, omega_o**3  # eq. 22
    kp, kd = omega_c**2, 2 * xi * omega_c  # eq. 27
    uz = np.array([0.0, 0.0, -kp, -kd, -1.0]) / b0  # eq. 28: u = uz . X + ur r
    ur = kp / b0
    A = np.zeros((5, 5))
    B = np.zeros((5, 2))
    A[0, 1] = 1.0
    A[1] = b * uz
    B[1] = [b * ur, 1.0]
    A[2, [0, 2, 3]] = [b1, -b1, 1.0]  # eq. 21
    A[3] = b0 * uz
    A[3, [0, 2, 4]] += [b2, -b2, 1.0]
    B[3, 0] = b0 * ur
    A[4, [0, 2]] = [b3, -b3]
    return A, B


def zoh_plant(x, v, a, h):
    """Exact step of xdd = a (a held over the step), in place."""
    x += h * v + 0.5 * h * h * a
    v += h * a


def simulate(ctrl, n, r, f=0.0, B_plant=None, y0=None, delay=0):
    """Run ``ctrl`` against the exact ZOH plant xdd = f + B_plant u for ``n`` steps.

    Gauss-Seidel timing (delay 0): the force returned by step k is held over
    [t_k, t_k+1]; with delay 1 it is held over [t_k+1, t_k+2] (zero before).
    Returns y (n+1, 6), z (n+1, 3, 6), u (n+1, 6), u_cmd (n+1, 6).
    """
    B_plant = np.eye(6) if B_plant is None else B_plant
    x = np.zeros(6) if y0 is None else np.array(y0, dtype=float)
    v = np.zeros(6)
    r = np.broadcast_to(np.asarray(r, float), (6,)).copy()
    f = np.broadcast_to(np.asarray(f, float), (6,)).copy()
    Y, Z, U, UC = [x.copy()], [], [], []
    u = ctrl.initialize(x.copy(), r).copy()
    queue = [np.zeros(6)] * delay + [u]
    Z.append(ctrl.z.copy()), U.append(u), UC.append(ctrl.u_cmd.copy())
    for _ in range(n):
        zoh_plant(x, v, f + B_plant @ queue.pop(0), ctrl.params.h)
        u = ctrl.step(x.copy(), r).copy()
        queue.append(u)
        Y.append(x.copy()), Z.append(ctrl.z.copy()), U.append(u), UC.append(ctrl.u_cmd.copy())
    return np.array(Y), np.array(Z), np.array(U), np.array(UC)


def model_B():
    """B = J_p^-1 H_p (eq. 36) of the shipped platform at home.

    No fallback: a plant model that cannot give its mass matrix or H_p fails these
    tests at collection, rather than letting them pass on a stand-in matrix.
    """
    from stewart_model import Dynamics, Platform
    from stewart_model.kinematics import inverse_kinematics

    P = Platform.from_calibration()
    M = Dynamics(P).mass_matrix(np.zeros(6))
    Hp = inverse_kinematics(P.geometry, np.zeros(6)).Hp
    B = np.linalg.solve(M, Hp)
    assert np.all(np.isfinite(B)) and np.linalg.cond(B) < 1e6, "the calibrated platform's B = M^-1 H_p is unusable"
    return B


B_MODEL = model_B()


# ----------------------------------------------------------------------------- continuous
CONT_CASES = [
    pytest.param(500.0, 100.0, 1.0, id="wo500-wc100-xi1"),
    pytest.param(2000.0, 100.0, 0.7, id="wo2000-wc100-xi0.7"),
    pytest.param(500.0, 100.0, 1.5, id="wo500-wc100-xi1.5"),
    pytest.param(100.0, 500.0, 1.0, id="wo100-wc500-xi1"),
]


@pytest.mark.parametrize("omega_o, omega_c, xi", CONT_CASES)
def test_continuous_closed_loop_poles(omega_o, omega_c, xi):
    """Eq. 34: observer + law on ydd = b0 u has poles at -w_o (x3) and the roots of
    s^2 + 2 xi w_c s + w_c^2 (python-control for the poles)."""
    A, B = paper_closed_loop(omega_o, omega_c, xi)
    poles = control.ss(A, B, np.eye(5), np.zeros((5, 2))).poles()
    expected = [(complex(-omega_o), 3)]
    sc = s_roots(omega_c, xi)
    expected += [(sc[0], 2)] if xi == 1.0 else [(sc[0], 1), (sc[1], 1)]
    assert_roots(poles, expected)
    assert_poly(A, [-omega_o] * 3 + sc)


@pytest.mark.parametrize("omega_o, omega_c, xi", CONT_CASES)
def test_continuous_model_is_eq_32(omega_o, omega_c, xi):
    """The package's continuous loop is the loop of eqs. 18-28 (same states)."""
    A, B = paper_closed_loop(omega_o, omega_c, xi, b0=2.0, b=3.0)
    Ap, Bp, Cp, Dp = channel_closed_loop_continuous(LADRCParams(omega_o, omega_c, xi=xi, b0=2.0), b=3.0)
    np.testing.assert_allclose(Ap, A, rtol=1e-14, atol=0)
    np.testing.assert_allclose(Bp, B, rtol=1e-14, atol=0)


def test_paper_gains():
    """Eqs. 22 and 27."""
    np.testing.assert_allclose(eso_gains_continuous(500.0), [1500.0, 750000.0, 1.25e8], rtol=1e-15)
    assert pd_gains_continuous(100.0, 0.7) == pytest.approx((1e4, 140.0), rel=1e-15)


# ----------------------------------------------------------------------------- discrete poles
WH = [pytest.param(0.05, id="wh0.05"), pytest.param(0.25, id="wh0.25")]
FORMS = [pytest.param(f, id=f) for f in EXACT]


@pytest.mark.parametrize("woh", WH)
def test_eso_gains_match_ackermann(woh):
    """Closed forms vs Ackermann's formula: Phi - Lp H and Phi - Lc (H Phi) (which
    is similar to (I - Lc H) Phi) with a triple pole at exp(-w_o h)."""
    Phi, _, Hrow = extended_plant_zoh(H)
    beta = math.exp(-woh)
    Lp = control.acker(Phi.T, Hrow[:, None], [beta] * 3).ravel()
    Lc = control.acker(Phi.T, (Hrow @ Phi)[:, None], [beta] * 3).ravel()
    np.testing.assert_allclose(eso_gains_predictive(woh / H, H), Lp, rtol=1e-10)
    np.testing.assert_allclose(eso_gains_current(woh / H, H), Lc, rtol=1e-10)


@pytest.mark.parametrize("woh", WH)
@pytest.mark.parametrize("form", FORMS)
def test_discrete_eso_poles_exact(form, woh):
    """The observer's error dynamics have a triple pole at exactly exp(-w_o h)."""
    d = design(LADRCParams(omega_o=woh / H, omega_c=100.0, h=H, observer=form))
    Phi, Gamma, Hrow = extended_plant_zoh(H)  # the observer must use the exact ZOH model
    np.testing.assert_array_equal(d.Phi, Phi)
    np.testing.assert_array_equal(d.Gamma, Gamma)
    if form == "current":
        Ae = (np.eye(3) - np.outer(d.L, Hrow)) @ Phi
    else:
        Ae = Phi - np.outer(d.L, Hrow)
    beta = math.exp(-woh)
    assert_poly(Ae, [beta] * 3)
    assert_roots(np.linalg.eigvals(Ae), [(beta, 3)])


@pytest.mark.parametrize("woh", WH)
def test_euler_observer_poles(woh):
    """Forward Euler of eq. 21 with the gains of eq. 22: the observer matrix is
    I + h (A - L C), a triple pole at 1 - w_o h (not exp(-w_o h))."""
    d = design(LADRCParams(omega_o=woh / H, omega_c=100.0, h=H, observer="euler"))
    A3 = np.array([[0.0, 1, 0], [0, 0, 1], [0, 0, 0]])
    np.testing.assert_array_equal(d.Phi, np.eye(3) + H * A3)
    np.testing.assert_allclose(d.Gamma, [0.0, H, 0.0], rtol=1e-15)
    Ae = d.Phi - np.outer(d.L, d.H)
    assert_poly(Ae, [1.0 - woh] * 3)
    assert abs((1.0 - woh) - math.exp(-woh)) > woh**2 / 3  # Euler's pole error, O((w_o h)^2)


XI = [pytest.param(x, id=f"xi{x}") for x in (0.7, 1.0, 1.5)]


@pytest.mark.parametrize("wch", WH)
@pytest.mark.parametrize("xi", XI)
def test_pole_mapped_control_poles(xi, wch):
    """ZOH double integrator with U = kp (r - x1) - kd x2: poles at exp(s h), s the
    roots of s^2 + 2 xi w_c s + w_c^2; kp, kd agree with Ackermann."""
    wc = wch / H
    kp, kd = pd_gains_pole_mapped(wc, xi, H)
    Ad = np.array([[1.0, H], [0.0, 1.0]])
    Bd = np.array([0.5 * H * H, H])
    Acl = Ad - np.outer(Bd, [kp, kd])
    p = [np.exp(s * H) for s in s_roots(wc, xi)]
    assert_poly(Acl, p)
    expected = [(p[0], 2)] if xi == 1.0 else [(p[0], 1), (p[1], 1)]
    assert_roots(np.linalg.eigvals(Acl), expected)
    K = control.acker(Ad, Bd[:, None], p).ravel()
    np.testing.assert_allclose([kp, kd], K.real, rtol=1e-10)
    # and the polynomial quoted in the README / brief
    poly = [1.0, -(2 - kd * H - kp * H * H / 2), 1 - kd * H + kp * H * H / 2]
    np.testing.assert_allclose(poly, np.real(np.poly(p)), rtol=0, atol=TOL_COEF)


SEP_CASES = [
    pytest.param(0.25, 0.05, id="woh0.25-wch0.05"),
    pytest.param(0.05, 0.25, id="woh0.05-wch0.25"),
    pytest.param(0.05, 0.05, id="woh0.05-wch0.05"),
    pytest.param(0.25, 0.25, id="woh0.25-wch0.25"),
]


@pytest.mark.parametrize("woh, wch", SEP_CASES)
@pytest.mark.parametrize("form", FORMS)
def test_discrete_closed_loop_separation(form, woh, wch):
    """Exact ESO + pole-mapped gains + exact ZOH plant: the 5 closed-loop poles are
    exp(-w_o h) (x3) and exp(-w_c h) (x2): the discrete separation principle."""
    p = LADRCParams(omega_o=woh / H, omega_c=wch / H, h=H, observer=form)
    A = channel_closed_loop(p)[0]
    bo, bc = math.exp(-woh), math.exp(-wch)
    assert_poly(A, [bo] * 3 + [bc] * 2)
    if woh != wch:  # a five-fold root is too ill-conditioned for its eigenvalues to say much
        assert_roots(np.linalg.eigvals(A), [(bo, 3), (bc, 2)])


@pytest.mark.parametrize("wch", WH)
@pytest.mark.parametrize("form", FORMS)
def test_continuous_gains_poles_are_zoh_polynomial_roots(form, wch):
    """With gains="continuous" the control poles are the roots of
    z^2 - (2 - kd h - kp h^2/2) z + (1 - kd h + kp h^2/2), kp = w_c^2, kd = 2 w_c."""
    wc = wch / H
    p = LADRCParams(omega_o=0.25 / H, omega_c=wc, h=H, observer=form, gains="continuous")
    kp, kd = wc * wc, 2 * wc
    quad = np.roots([1.0, -(2 - kd * H - kp * H * H / 2), 1 - kd * H + kp * H * H / 2])
    A = channel_closed_loop(p)[0]
    assert_poly(A, [math.exp(-0.25)] * 3 + list(quad))


def test_continuous_gains_miss_exp_poles_at_wch_0_25():
    """At w_c h = 0.25 the paper's gains give z^2 - 1.46875 z + 0.53125 (exact in
    binary), roots (1.46875 +- sqrt(0.0322265625))/2 = 0.8241, 0.6446, not the
    double pole exp(-0.25) = 0.7788: s = ln(z)/h = -0.774 w_c and -1.756 w_c."""
    wc = 0.25 / H
    p = LADRCParams(omega_o=0.05 / H, omega_c=wc, h=H, gains="continuous")
    A = channel_closed_loop(p)[0]
    ev = np.linalg.eigvals(A)
    ev = ev[np.argsort(np.abs(ev - math.exp(-0.05)))][3:]  # drop the three observer poles
    zq = sorted([(1.46875 + math.sqrt(0.0322265625)) / 2, (1.46875 - math.sqrt(0.0322265625)) / 2])
    np.testing.assert_allclose(np.sort(ev.real), zq, rtol=1e-12)
    assert np.min(np.abs(ev - math.exp(-0.25))) > 0.04  # visibly not at exp(-w_c h)
    np.testing.assert_allclose(np.sort(np.log(zq)) / (H * wc), [-1.7564, -0.7737], atol=1e-4)


@pytest.mark.parametrize("woh", WH)
def test_zoh_discretised_observer_does_not_place_poles(woh):
    """expm-discretising the continuous LESO (inputs U, y held over the step) gives a
    matrix whose own eigenvalues are exp(-w_o h), but it is not the observer of the
    sampled plant: the loop's poles are not exp(-w_o h) (x3), exp(-w_c h) (x2)."""
    wo, wc = woh / H, 0.05 / H
    L = eso_gains_continuous(wo)
    A3 = np.array([[0.0, 1, 0], [0, 0, 1], [0, 0, 0]])
    M = np.zeros((5, 5))
    M[:3, :3] = A3 - np.outer(L, [1.0, 0, 0])
    M[:3, 3:] = np.column_stack([[0.0, 1.0, 0.0], L])  # inputs [U (b0 = 1), y]
    E = expm(M * H)
    Ao, Bu, By = E[:3, :3], E[:3, 3], E[:3, 4]
    assert_roots(np.linalg.eigvals(Ao), [(math.exp(-woh), 3)])  # its own matrix: yes
    kp, kd = pd_gains_pole_mapped(wc, 1.0, H)
    K = np.array([kp, kd, 1.0])
    ctrl = (Ao - np.outer(Bu, K), np.column_stack([By, kp * Bu]), -K[None], np.array([[0.0, kp]]))
    A = close_loop(double_integrator_zoh(H), ctrl)[0]
    ref = np.real(np.poly([math.exp(-woh)] * 3 + [math.exp(-0.05)] * 2))
    assert np.max(np.abs(np.real(np.poly(A)) - ref)) > 1e-4  # the loop: no
    # while the exact ESO in the same loop is right to rounding
    exact = channel_closed_loop(LADRCParams(omega_o=wo, omega_c=wc, h=H, observer="predictive"))[0]
    assert np.max(np.abs(np.real(np.poly(exact)) - ref)) < TOL_COEF


# ----------------------------------------------------------------------------- time domain
@pytest.mark.parametrize("b0", [pytest.param(1.0, id="b0-1"), pytest.param(2.5, id="b0-2.5")])
@pytest.mark.parametrize("wch", WH)
@pytest.mark.parametrize("form", FORMS)
def test_reference_step_is_analytic_second_order(form, wch, b0):
    """Exact ESO started at the true state, pole-mapped gains, xi = 1, b0 = the plant's
    gain: a step in r gives y(k) = r (1 - p^k - k p^(k-1) (1 - p^2) / 2), p = exp(-w_c h)
    (the inverse z-transform of kp h^2/2 (z + 1) / (z - p)^2 times z/(z - 1)), in
    every channel."""
    wc = wch / H
    p = LADRCParams(omega_o=0.25 / H, omega_c=wc, h=H, observer=form, u_max=1e6, b0=b0)
    r = np.array([1.0, -2.0, 0.5, 3.0, -1.0, 0.25]) * 1e-4
    n = 400
    Y, _, U, UC = simulate(MimoLADRC(p, np.eye(6)), n, r, B_plant=b0 * np.eye(6))
    pc = math.exp(-wch)
    k = np.arange(n + 1)[:, None]
    y_ref = r * (1 - pc**k - k * pc ** (k - 1) * (1 - pc * pc) / 2)
    np.testing.assert_allclose(Y, y_ref, rtol=0, atol=1e-12 * np.max(np.abs(r)))
    np.testing.assert_array_equal(U, UC)  # never saturated


DIST_CASES = [
    pytest.param(obs, gains, ratio, id=f"{obs}-{gains}-b{ratio}")
    for obs in ("current", "predictive", "euler")
    for gains in ("pole-mapped", "continuous")
    for ratio in (1.0, 1.5)
]


@pytest.mark.parametrize("observer, gains, b_ratio", DIST_CASES)
def test_constant_disturbance_rejected(observer, gains, b_ratio):
    """A constant f is estimated and rejected, zero steady-state error (eq. 17:
    z3 -> f + (b - b0) U, U -> -f / b, so z3 -> f b0 / b; with b = b0, z3 -> f)."""
    p = LADRCParams(omega_o=500.0, omega_c=100.0, h=H, observer=observer, gains=gains, u_max=1e6)
    f = np.array([3.0, -1.0, 0.5, 2.0, -4.0, 1.0])
    r = np.array([1.0, 0.0, -2.0, 0.0, 0.5, 0.0]) * 1e-4
    Y, Z, U, _ = simulate(MimoLADRC(p, np.eye(6)), 1000, r, f=f, B_plant=b_ratio * np.eye(6))
    scale = np.max(np.abs(f)) / 100.0**2  # size of the transient [m]
    np.testing.assert_allclose(Y[-1], r, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(Z[-1, 2], f / b_ratio, rtol=1e-9)
    np.testing.assert_allclose(U[-1], -f / b_ratio, rtol=1e-9)
    assert np.max(np.abs(Y[:, 0] - r[0])) > 1e3 * 1e-9 * scale  # there was a transient to reject


@pytest.mark.parametrize("channel", [pytest.param(j, id=f"ch{j + 1}") for j in range(6)])
def test_decoupling(channel):
    """With B = the calibrated platform's own B and xdd = B u, a reference step in
    one channel moves only that channel (eqs. 36-38), with the SISO response."""
    p = LADRCParams(omega_o=500.0, omega_c=100.0, h=H)
    r = np.zeros(6)
    r[channel] = 1e-4
    n = 300
    Y, _, U, UC = simulate(MimoLADRC(p, B_MODEL), n, r, B_plant=B_MODEL)
    np.testing.assert_array_equal(U, UC)  # linear: no leg saturated
    others = np.delete(Y, channel, axis=1)
    assert np.max(np.abs(others)) <= 1e-9 * np.max(np.abs(Y[:, channel]))
    pc = math.exp(-100.0 * H)
    k = np.arange(n + 1)
    y_ref = 1e-4 * (1 - pc**k - k * pc ** (k - 1) * (1 - pc * pc) / 2)
    np.testing.assert_allclose(Y[:, channel], y_ref, rtol=0, atol=1e-9 * 1e-4)


def command_fed_run(p, n, r, f_of_k):
    """The same current ESO and law, but the observer is fed the unsaturated command
    (no anti-windup): plant ydd = f + u (B = I, b0 = 1). Returns y, z."""
    Phi, Gamma, Hrow = extended_plant_zoh(p.h, p.b0)
    Lc = eso_gains_current(p.omega_o, p.h)
    kp, kd = pd_gains_pole_mapped(p.omega_c, p.xi, p.h)
    x, v = np.zeros(6), np.zeros(6)
    z = np.zeros((3, 6))
    Uc = (kp * (r - z[0]) - kd * z[1] - z[2]) / p.b0
    Y, Z = [x.copy()], [z.copy()]
    for k in range(n):
        zoh_plant(x, v, f_of_k(k) + np.clip(Uc, -p.u_max, p.u_max), p.h)
        zp = Phi @ z + np.outer(Gamma, Uc)
        z = zp + np.outer(Lc, x - zp[0])
        Uc = (kp * (r - z[0]) - kd * z[1] - z[2]) / p.b0
        Y.append(x.copy()), Z.append(z.copy())
    return np.array(Y), np.array(Z)


def run_with_truth(p, n, r, f_of_k):
    """MimoLADRC on ydd = f + u (B = I) with the true extended state [y, yd, f]."""
    ctrl = MimoLADRC(p, np.eye(6))
    x, v = np.zeros(6), np.zeros(6)
    u = ctrl.initialize(x, r).copy()
    Y, Z, X, SAT = [x.copy()], [ctrl.z.copy()], [np.zeros((3, 6))], [np.any(u != ctrl.u_cmd)]
    for k in range(n):
        f = f_of_k(k)
        zoh_plant(x, v, f + u, p.h)
        u = ctrl.step(x.copy(), r).copy()
        Y.append(x.copy()), Z.append(ctrl.z.copy()), SAT.append(np.any(u != ctrl.u_cmd))
        X.append(np.array([x, v, np.broadcast_to(f_of_k(k + 1), (6,))]))
    return np.array(Y), np.array(Z), np.array(X), np.array(SAT)


@pytest.mark.parametrize("form", FORMS)
def test_saturated_reference_step_observer_consistent(form):
    """A 0.05 m step with w_c = 100 rad/s asks for 500 N: the force sits at the limit for
    tens of ms; the observer, fed the applied force, stays on the true state (f = 0
    here, so exactly), there is no overshoot, and the loop settles."""
    p = LADRCParams(omega_o=500.0, omega_c=100.0, h=H, u_max=50.0, observer=form)
    r = np.full(6, 0.05)
    n = 800
    Y, Z, X, SAT = run_with_truth(p, n, r, lambda k: 0.0)
    assert SAT.sum() * H > 0.02  # at the limit for more than 20 ms
    assert not SAT[-200:].any()  # and off it at the end
    np.testing.assert_allclose(Z[1:, 0], X[1:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(Z[1:, 2], X[1:, 2], rtol=0, atol=1e-8)  # z3 ~ f = 0 throughout
    assert np.max(Y) <= 0.05 * (1 + 1e-3)  # no overshoot
    np.testing.assert_allclose(Y[-1], r, rtol=1e-9)


def test_command_fed_observer_winds_up():
    """Contrast: the same step with the observer fed the unsaturated command: z3 absorbs
    the clipped part, the command winds up, and the overshoot is > 100 %."""
    p = LADRCParams(omega_o=500.0, omega_c=100.0, h=H, u_max=50.0)
    r = np.full(6, 0.05)
    Y, Z = command_fed_run(p, 800, r, lambda k: 0.0)
    assert np.max(Y) > 2 * 0.05
    assert np.max(np.abs(Z[:, 2])) > 1e3  # z3 far from the true f = 0 [m/s^2]
    Yg, *_ = run_with_truth(p, 800, r, lambda k: 0.0)
    assert np.max(Yg) < np.max(Y)


def test_saturating_disturbance_pulse_recovers():
    """f = 100 m/s^2 for 30 ms exceeds the 50 N limit (B = I: 50 m/s^2): the payload is
    pushed away; once f has been constant for 20 ms (~10 / w_o) the observer is on
    the true extended state [y, yd, f] again, saturated or not; the loop returns to
    r. Fed the command instead, z3 is off by more than the pulse itself and the
    payload does not come back within 0.4 s."""
    p = LADRCParams(omega_o=500.0, omega_c=100.0, h=H, u_max=50.0)
    k_on, k_off, n, f0 = 100, 160, 800, 100.0  # pulse over 50 ms .. 80 ms

    def f_of_k(k):
        return f0 if k_on <= k < k_off else 0.0

    r = np.zeros(6)
    Y, Z, X, SAT = run_with_truth(p, n, r, f_of_k)
    sat = np.flatnonzero(SAT)
    assert k_on < sat.min() <= k_on + 20 and sat.size * H > 0.03  # hit within 10 ms of onset, for > 30 ms
    peak = np.max(np.abs(Y))
    assert peak > 0.01  # pushed well away [m]
    settled = [slice(k_on + 40, k_off), slice(k_off + 40, n + 1)]
    assert SAT[settled[0]].all()  # the first window is entirely at the limit
    Yw, Zw = command_fed_run(p, n, r, f_of_k)
    for w in settled:
        np.testing.assert_allclose(Z[w, 0], X[w, 0], rtol=0, atol=1e-4 * peak)
        np.testing.assert_allclose(Z[w, 2], X[w, 2], rtol=0, atol=1e-2 * f0)
        assert np.max(np.abs(Zw[w, 2] - X[w, 2])) > f0
    assert np.max(np.abs(Y[-100:])) < 1e-6 * peak  # back at r
    assert np.max(np.abs(Yw[-100:])) > 0.1 * peak


# ----------------------------------------------------------------------------- h -> 0
def continuous_samples(omega_o, omega_c, inp, times):
    """Exact response of the eq. 18-28 loop (zero initial state) to constant inputs [r, f]."""
    A, B = paper_closed_loop(omega_o, omega_c)
    M = np.zeros((6, 6))
    M[:5, :5] = A
    M[:5, 5] = B @ inp
    return np.array([expm(M * t)[0, 5] for t in times])


CONV_CASES = [
    pytest.param("euler", "continuous", "f", 1, id="euler-continuous-disturbance"),
    pytest.param("euler", "continuous", "r", 1, id="euler-continuous-reference"),
    pytest.param("current", "pole-mapped", "f", 2, id="current-polemapped-disturbance"),
    pytest.param("current", "pole-mapped", "r", 2, id="current-polemapped-reference"),
    pytest.param("predictive", "pole-mapped", "f", 1, id="predictive-polemapped-disturbance"),
    pytest.param("current", "continuous", "r", 1, id="current-continuous-reference"),
]


@pytest.mark.parametrize("observer, gains, which, order", CONV_CASES)
def test_discrete_converges_to_continuous(observer, gains, which, order):
    """Step responses (r = 1 or f = 1) converge to the continuous loop's as h -> 0:
    first order for Euler, for the predictive form (one sample of delay) and for the
    unmapped gains; second order for the current ESO with pole-mapped gains."""
    wo, wc, T = 500.0, 100.0, 0.04
    inp = np.array([1.0, 0.0]) if which == "r" else np.array([0.0, 1.0])
    times = np.linspace(0.0, T, 41)
    ref = continuous_samples(wo, wc, inp, times)
    errs = []
    for N in (160, 320, 640):
        p = LADRCParams(omega_o=wo, omega_c=wc, h=T / N, observer=observer, gains=gains, u_max=1e9)
        Y = simulate(MimoLADRC(p, np.eye(6)), N, inp[0], f=inp[1])[0][:, 0]
        errs.append(np.max(np.abs(Y[:: N // 40] - ref)) / np.max(np.abs(ref)))
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    np.testing.assert_allclose(ratios, 2.0**order, rtol=0.1)
    assert errs[-1] < 0.02


@pytest.mark.parametrize("xi", XI)
def test_pole_mapped_gains_converge_to_paper_gains(xi):
    """kp = w^2 (1 - xi w h + O(h^2)), kd = 2 xi w (1 - (4 xi^2 - 1) w h / (4 xi) + O(h^2))
    (series of exp(s h)): the pole-mapped gains tend to eq. 27 at first order."""
    w = 100.0
    for wh in (1e-2, 1e-3, 1e-4):
        kp, kd = pd_gains_pole_mapped(w, xi, wh / w)
        assert (kp / w**2 - 1) / wh == pytest.approx(-xi, abs=2 * wh)
        assert (kd / (2 * xi * w) - 1) / wh == pytest.approx(-(4 * xi**2 - 1) / (4 * xi), abs=2 * wh)


@pytest.mark.parametrize("form", FORMS)
def test_discrete_eso_gains_converge_to_euler(form):
    """L_discrete / h -> [3 w_o, 3 w_o^2, w_o^3] (eq. 22) at first order in w_o h."""
    wo = 500.0
    for woh in (1e-2, 1e-3):
        h = woh / wo
        L = (eso_gains_current if form == "current" else eso_gains_predictive)(wo, h)
        rel = L / (h * eso_gains_continuous(wo)) - 1
        assert np.max(np.abs(rel)) < 2 * woh


# ----------------------------------------------------------------------------- analysis = law
@pytest.mark.parametrize(
    "delay", [pytest.param(0, id="gauss-seidel"), pytest.param(1, id="jacobi"), pytest.param(2, id="delay2")]
)
@pytest.mark.parametrize("observer", [pytest.param(o, id=o) for o in ("current", "predictive", "euler")])
def test_state_space_model_is_the_law(observer, delay):
    """The MIMO state-space model (mimo_controller + close_loop), started from
    x_c(0) = [y0, 0, 0], reproduces MimoLADRC against xdd = f + B_plant u
    (unsaturated, b0 != 1, B_plant != the controller's B)."""
    p = LADRCParams(omega_o=500.0, omega_c=100.0, h=H, observer=observer, u_max=1e9, b0=1.7)
    Bm = 1.3 * B_MODEL  # the plant; the controller's model is B_MODEL (and b0 = 1.7)
    I6, Z6 = np.eye(6), np.zeros((6, 6))
    Ap = np.block([[I6, H * I6], [Z6, I6]])
    Bp = np.block([[0.5 * H * H * Bm, 0.5 * H * H * I6], [H * Bm, H * I6]])
    plant = (Ap, Bp, np.hstack([I6, Z6]), np.zeros((6, 12)))
    A, B, C, D = close_loop(plant, mimo_controller(p, B_MODEL), delay=delay)
    y0 = np.array([1.0, -0.5, 0.2, 0.0, 0.3, -0.1]) * 1e-4
    r = np.array([0.0, 1.0, 0.0, -1.0, 0.0, 2.0]) * 1e-4
    f = np.array([0.1, 0.0, -0.2, 0.3, 0.0, 0.05])
    n = 200
    Y, _, U, _ = simulate(MimoLADRC(p, B_MODEL), n, r, f=f, B_plant=Bm, y0=y0, delay=delay)
    x = np.zeros(A.shape[0])
    x[:6] = y0
    x[12 + 6 * delay: 18 + 6 * delay] = y0  # controller z1 = y0, z2 = z3 = 0
    w = np.concatenate([r, f])
    for k in range(n + 1):
        out = C @ x + D @ w
        np.testing.assert_allclose(out[:6], Y[k], rtol=0, atol=1e-12 * 1e-4, err_msg=f"y at k={k}")
        np.testing.assert_allclose(out[6:], U[k], rtol=1e-9, atol=1e-9 * np.max(np.abs(U)), err_msg=f"u at k={k}")
        x = A @ x + B @ w


def test_channel_controller_shapes_and_feedthrough():
    """Current form: direct feedthrough from y(k) (D[0, 0] = -K Lc / b0 < 0);
    predictive: none."""
    cur = channel_controller(LADRCParams(500.0, 100.0))
    pre = channel_controller(LADRCParams(500.0, 100.0, observer="predictive"))
    assert cur[3][0, 0] < 0 and pre[3][0, 0] == 0.0
    assert [m.shape for m in cur] == [(3, 3), (3, 2), (1, 3), (1, 2)]


# ----------------------------------------------------------------------------- parameters
BAD_PARAMS = [
    pytest.param("omega_o", 0.0, id="omega_o-zero"),
    pytest.param("omega_o", -5.0, id="omega_o-negative"),
    pytest.param("omega_o", math.nan, id="omega_o-nan"),
    pytest.param("omega_c", 0.0, id="omega_c-zero"),
    pytest.param("omega_c", math.inf, id="omega_c-inf"),
    pytest.param("xi", 0.0, id="xi-zero"),
    pytest.param("xi", -0.5, id="xi-negative"),
    pytest.param("b0", 0.0, id="b0-zero"),
    pytest.param("b0", math.nan, id="b0-nan"),
    pytest.param("u_max", 0.0, id="u_max-zero"),
    pytest.param("u_max", -1.0, id="u_max-negative"),
    pytest.param("u_max", math.inf, id="u_max-inf"),
    pytest.param("h", 0.0, id="h-zero"),
    pytest.param("h", -5e-4, id="h-negative"),
    pytest.param("h", math.nan, id="h-nan"),
    pytest.param("omega_o", "fast", id="omega_o-text"),
    pytest.param("observer", "kalman", id="observer-unknown"),
    pytest.param("gains", "lqr", id="gains-unknown"),
]


@pytest.mark.parametrize("name, value", BAD_PARAMS)
def test_bad_parameter_refused(name, value):
    kw = dict(omega_o=500.0, omega_c=100.0)
    kw[name] = value
    with pytest.raises(ParameterError) as e:
        LADRCParams(**kw)
    assert e.value.name == name
    msg = str(e.value)
    assert name in msg and repr(value) in msg
    assert ("must be" in msg) and (">" in msg or "!=" in msg or "one of" in msg)


def test_negative_b0_is_allowed():
    assert LADRCParams(500.0, 100.0, b0=-2.0).b0 == -2.0


BAD_B = [
    pytest.param(np.diag([1.0, 1, 1, 1, 1, 0]), "invertible", id="singular"),
    pytest.param(np.ones((6, 6)), "invertible", id="rank-one"),
    pytest.param(np.diag([1.0, 1, 1, 1, 1, 1e-14]), "invertible", id="near-singular"),
    pytest.param(np.where(np.eye(6) > 0, np.nan, 0.0), "finite", id="nan"),
    pytest.param(np.where(np.eye(6) > 0, np.inf, 0.0), "finite", id="inf"),
    pytest.param(np.eye(5), "shape", id="wrong-shape"),
]


@pytest.mark.parametrize("B, word", BAD_B)
def test_bad_B_refused(B, word):
    with pytest.raises(ParameterError) as e:
        MimoLADRC(LADRCParams(500.0, 100.0), B)
    assert e.value.name == "B" and word in str(e.value)


def test_bad_measurement_refused_in_initialize():
    ctrl = MimoLADRC(LADRCParams(500.0, 100.0), np.eye(6))
    with pytest.raises(ParameterError) as e:
        ctrl.initialize([0.0, 0, 0, math.nan, 0, 0], np.zeros(6))
    assert e.value.name == "y0"
    with pytest.raises(ParameterError) as e:
        ctrl.initialize(np.zeros(6), np.zeros(5))
    assert e.value.name == "r"


def test_step_before_initialize_raises():
    with pytest.raises(RuntimeError, match="initialize"):
        MimoLADRC(LADRCParams(500.0, 100.0), np.eye(6)).step(np.zeros(6), np.zeros(6))


def test_from_paper():
    p = LADRCParams.from_paper()
    assert (p.omega_o, p.omega_c, p.xi, p.b0, p.u_max, p.h) == (500.0, 500.0, 1.0, 1.0, 50.0, 5e-4)


# ----------------------------------------------------------------------------- law details
def test_initialize_timing_and_saturation():
    """initialize: z = [y0, 0, 0]; U_cmd = kp (r - y0) / b0; u = clip(B^-1 U_cmd); the
    observer's input is B u (the applied force)."""
    p = LADRCParams(500.0, 100.0, b0=2.0, u_max=5.0)
    ctrl = MimoLADRC(p, B_MODEL)
    y0 = np.array([1.0, 0.0, -1.0, 2.0, 0.0, 0.5]) * 1e-3
    r = np.zeros(6)
    u = ctrl.initialize(y0, r).copy()
    kp, _ = pd_gains_pole_mapped(100.0, 1.0, H)
    np.testing.assert_array_equal(ctrl.z, np.vstack([y0, np.zeros(6), np.zeros(6)]))
    np.testing.assert_allclose(ctrl.u_cmd, np.linalg.solve(B_MODEL, kp * (r - y0) / 2.0), rtol=1e-12)
    np.testing.assert_array_equal(u, np.clip(ctrl.u_cmd, -5.0, 5.0))
    assert np.any(np.abs(ctrl.u_cmd) > 5.0)  # the clip was exercised
    np.testing.assert_allclose(ctrl.U, B_MODEL @ u, rtol=1e-14, atol=1e-300)


def test_step_folds_measurement_then_computes():
    """One current-form step by hand: predict with the applied U, correct with y, law."""
    p = LADRCParams(500.0, 100.0, u_max=0.5)
    ctrl = MimoLADRC(p, np.eye(6))
    y0, y1, r = np.full(6, 1e-3), np.full(6, 2e-3), np.zeros(6)
    u0 = ctrl.initialize(y0, r).copy()
    ctrl.step(y1, r)
    Phi, Gamma, _ = extended_plant_zoh(H)
    Lc = eso_gains_current(500.0, H)
    kp, kd = pd_gains_pole_mapped(100.0, 1.0, H)
    zp = Phi @ np.vstack([y0, np.zeros(6), np.zeros(6)]) + np.outer(Gamma, u0)
    z = zp + np.outer(Lc, y1 - zp[0])
    np.testing.assert_allclose(ctrl.z, z, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(ctrl.u_cmd, kp * (r - z[0]) - kd * z[1] - z[2], rtol=1e-12)


def test_outputs_are_read_only():
    ctrl = MimoLADRC(LADRCParams(500.0, 100.0), np.eye(6))
    u = ctrl.initialize(np.zeros(6), np.zeros(6))
    for a in (u, ctrl.u, ctrl.u_cmd, ctrl.z, ctrl.U):
        with pytest.raises(ValueError):
            a[0] = 1.0


STATE_FORMS = [pytest.param(o, id=o) for o in ("current", "predictive", "euler")]


def _drive(ctrl, n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        ctrl.step(1e-3 * rng.standard_normal(6), 1e-3 * rng.standard_normal(6))
        out.append(np.concatenate([ctrl.u, ctrl.u_cmd, ctrl.z.ravel(), ctrl.U]))
    return np.array(out)


@pytest.mark.parametrize("observer", STATE_FORMS)
def test_get_set_state_rollback_bit_exact(observer):
    """Roll back to a saved state and replay: identical bits, in place and in a fresh
    instance; the state is a plain list of Python floats."""
    p = LADRCParams(500.0, 100.0, observer=observer, u_max=1.0)  # saturates now and then
    ctrl = MimoLADRC(p, B_MODEL)
    ctrl.initialize(np.zeros(6), np.zeros(6))
    _drive(ctrl, 37, seed=1)
    s = ctrl.get_state()
    assert isinstance(s, list) and len(s) == MimoLADRC.STATE_SIZE and all(type(v) is float for v in s)
    outputs = np.concatenate([ctrl.u, ctrl.u_cmd, ctrl.z.ravel(), ctrl.U])
    first = _drive(ctrl, 50, seed=2)
    ctrl.set_state(s)
    assert np.concatenate([ctrl.u, ctrl.u_cmd, ctrl.z.ravel(), ctrl.U]).tobytes() == outputs.tobytes()
    again = _drive(ctrl, 50, seed=2)
    assert first.tobytes() == again.tobytes()
    other = MimoLADRC(p, B_MODEL)
    other.set_state(list(s))
    assert _drive(other, 50, seed=2).tobytes() == first.tobytes()
    assert ctrl.get_state() == other.get_state()


def test_set_state_refuses_wrong_length():
    ctrl = MimoLADRC(LADRCParams(500.0, 100.0), np.eye(6))
    with pytest.raises(ParameterError) as e:
        ctrl.set_state([0.0] * 41)
    assert e.value.name == "state"


def test_set_params_keeps_state():
    """Retuning keeps z and the outputs; the next step is the new law's step from the
    same state (bit-exact with a fresh controller restored to that state)."""
    p1 = LADRCParams(500.0, 100.0)
    p2 = LADRCParams(800.0, 150.0, u_max=20.0)
    ctrl = MimoLADRC(p1, B_MODEL)
    ctrl.initialize(np.full(6, 1e-4), np.zeros(6))
    _drive(ctrl, 20, seed=3)
    s = ctrl.get_state()
    ctrl.set_params(p2)
    assert ctrl.get_state() == s
    fresh = MimoLADRC(p2, B_MODEL)
    fresh.set_state(s)
    assert _drive(ctrl, 10, seed=4).tobytes() == _drive(fresh, 10, seed=4).tobytes()
    assert ctrl.params is p2
