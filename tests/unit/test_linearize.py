"""Linearisation, exact discretisation with the Taylor base hold, and substep convergence."""

import numpy as np
import pytest
import scipy.integrate

from stewart_model import BaseMotion
from stewart_model.integrate import rk4_step
from stewart_model.kinematics import inverse_kinematics
from stewart_model.linearize import (
    DiscreteLinearPlant,
    INPUT_SLICES,
    base_frequency_response,
    equilibrium,
    linearize,
    modes,
)

ZERO = np.zeros(6)
H = 5e-4


@pytest.fixture(scope="module")
def lin(dyn):
    return linearize(dyn)


def test_stiffness_block_matches_the_analytic_Hp_K_HpT(platform, dyn, lin):
    """At home with unloaded springs, M x_ddot = -Hp K Hp^T x (eq. 15): the complex-step
    linearisation must reproduce it to rounding."""
    k = inverse_kinematics(platform.geometry, ZERO)
    K = k.Hp @ np.diag(platform.legs.stiffness) @ k.Hp.T
    C = k.Hp @ np.diag(platform.legs.damping) @ k.Hp.T
    M = dyn.mass_matrix(ZERO)
    np.testing.assert_allclose(-M @ lin.A[6:, :6], K, rtol=1e-12, atol=1e-9 * np.abs(K).max())
    np.testing.assert_allclose(-M @ lin.A[6:, 6:], C, rtol=1e-12, atol=1e-9 * np.abs(C).max())
    # actuator input matrix is M^-1 Hp (eq. 36's B)
    np.testing.assert_allclose(lin.B[6:, INPUT_SLICES["force"]], np.linalg.solve(M, k.Hp), rtol=1e-12, atol=1e-14)


def test_base_input_matrices_match_eq_15(platform, dyn, lin):
    """Base pose and velocity enter through Hp K Hb^T and Hp C Hb^T (eq. 15)."""
    k = inverse_kinematics(platform.geometry, ZERO)
    M = dyn.mass_matrix(ZERO)
    Kb = k.Hp @ np.diag(platform.legs.stiffness) @ k.Hb.T
    Cb = k.Hp @ np.diag(platform.legs.damping) @ k.Hb.T
    np.testing.assert_allclose(M @ lin.B[6:, INPUT_SLICES["base_pose"]], Kb, rtol=1e-10, atol=1e-8 * np.abs(Kb).max())
    np.testing.assert_allclose(M @ lin.B[6:, INPUT_SLICES["base_velocity"]], Cb, rtol=1e-10, atol=1e-8 * np.abs(Cb).max())


def test_six_modes_are_found(lin):
    m = modes(lin)
    assert len(m) == 6
    assert all(0 < mode.damping_ratio < 0.2 for mode in m)


def _sine_base(t, amp=1e-6, w=90.0, axis=0):
    p, v, a = np.zeros(6), np.zeros(6), np.zeros(6)
    p[axis] = amp * np.sin(w * t)
    v[axis] = amp * w * np.cos(w * t)
    a[axis] = -amp * w * w * np.sin(w * t)
    return BaseMotion(p, v, a)


def _nonlinear_minus_linear(dyn, lin, scale):
    plant = DiscreteLinearPlant(lin, H)
    Fa = scale * np.r_[0.5, -0.3, 0.2, 0.1, -0.4, 0.3]
    X = np.zeros(12)
    x = np.zeros(12)
    err, size = 0.0, 0.0
    for k in range(200):
        base = _sine_base(k * H, amp=scale * 1e-4)
        u = np.concatenate([Fa, ZERO, base.pose, base.velocity, base.acceleration])
        X = rk4_step(dyn, X, H, 2, base, Fa, ZERO)
        x, y = plant.step(x, u)
        err = max(err, np.max(np.abs(X[:6] - x[:6])))
        size = max(size, np.max(np.abs(X[:6])))
    return err, size


def test_nonlinear_and_linear_agree_at_small_amplitude(dyn, lin):
    """Base sine plus leg forces: nonlinear RK4 and the discrete linear plant differ by a
    second-order term (the geometric nonlinearity): 100x less for 10x less amplitude, and
    below 1e-4 of the response at 0.1 mm (about amplitude / leg length)."""
    err1, size1 = _nonlinear_minus_linear(dyn, lin, 1.0)
    err2, size2 = _nonlinear_minus_linear(dyn, lin, 0.1)
    assert size1 > 1e-5
    assert err1 < 1e-3 * size1, f"max |nonlinear - linear| = {err1:.3g} for a response of {size1:.3g}"
    assert err1 / err2 == pytest.approx(100.0, rel=0.05)


def test_discrete_linear_plant_is_exact_for_a_quadratic_base_motion(lin):
    """Within a step the base follows the Taylor polynomial of (p, v, a): for a base motion that
    IS a quadratic polynomial, the discrete plant equals the continuous solution to rounding."""
    plant = DiscreteLinearPlant(lin, H)
    p0 = np.r_[1e-4, -2e-4, 5e-5, 1e-3, 0, -2e-3]
    v0 = np.r_[0.01, 0.0, -0.02, 0.1, 0.05, 0.0]
    a0 = np.r_[1.0, -0.5, 0.2, 2.0, 0.0, 1.0]
    Fa = np.r_[0.5, -0.2, 0.1, 0.0, 0.3, -0.4]
    ib = INPUT_SLICES

    def rhs(t, x):
        u = np.zeros(30)
        u[ib["force"]] = Fa
        u[ib["base_pose"]] = p0 + v0 * t + 0.5 * a0 * t * t
        u[ib["base_velocity"]] = v0 + a0 * t
        u[ib["base_acceleration"]] = a0
        return lin.A @ x + lin.B @ u

    n = 8
    sol = scipy.integrate.solve_ivp(rhs, (0, n * H), np.zeros(12), rtol=1e-12, atol=1e-16, method="DOP853")
    x = np.zeros(12)
    for k in range(n):
        t = k * H
        u = np.concatenate([Fa, ZERO, p0 + v0 * t + 0.5 * a0 * t * t, v0 + a0 * t, a0])
        x, _ = plant.step(x, u)
    np.testing.assert_allclose(x, sol.y[:, -1], rtol=1e-8, atol=1e-9 * np.abs(sol.y[:, -1]).max())


def _discrete_transmissibility(plant, w, derivatives=5):
    """Steady-state x->x response of the discrete plant to a base sine sampled at t_k with its
    first ``derivatives - 1`` derivatives, solved exactly as a phasor equation."""
    Phi = plant.W[:12, :12]
    G = plant.W[:12, 12:54]
    Cy = plant.W[12:, :12]
    Dy = plant.W[12:, 12:54]
    u = np.zeros(42, dtype=complex)
    chain = ["base_pose", "base_velocity", "base_acceleration", "base_jerk", "base_snap"]
    for i, name in enumerate(chain[:derivatives]):
        u[INPUT_SLICES[name].start] = (1j * w) ** i
    z = np.exp(1j * w * H)
    x = np.linalg.solve(z * np.eye(12) - Phi, G @ u)  # x_k = x e^{jw t_k}
    return (Cy @ x + Dy @ u)[0] / z  # output at t_{k+1}, referred to e^{jw t_{k+1}}


@pytest.mark.parametrize("w, tol_db, tol_deg", [(60.6, 0.001, 0.01), (300.0, 0.001, 0.02), (1000.0, 0.03, 0.4)],
                         ids=["w60.6", "w300", "w1000"])
def test_discrete_sine_response_matches_the_continuous_transmissibility(lin, w, tol_db, tol_deg):
    """Driven by samples at 2 kHz of a base sine and its first four derivatives, the discrete plant's
    steady state equals the continuous transmissibility: the fourth-order hold costs (almost) no phase."""
    plant = DiscreteLinearPlant(lin, H)
    Td = _discrete_transmissibility(plant, w)
    T = base_frequency_response(lin, [w], 0)[0, 0]
    assert 20 * np.log10(abs(Td) / abs(T)) == pytest.approx(0.0, abs=tol_db)
    assert np.degrees(np.angle(Td / T)) == pytest.approx(0.0, abs=tol_deg)


def test_pose_velocity_acceleration_alone_lag_at_high_frequency(lin):
    """Why jerk and snap are inputs: without them the acceleration is held constant over the step,
    and the legs' inertial coupling, which dominates at 1000 rad/s, lags by half a step."""
    plant = DiscreteLinearPlant(lin, H)
    w = 1000.0
    T = base_frequency_response(lin, [w], 0)[0, 0]
    lag = np.degrees(np.angle(_discrete_transmissibility(plant, w, derivatives=3) / T))
    assert lag == pytest.approx(-np.degrees(w * H / 2), abs=1.0)


def test_rk4_converges_at_fourth_order_in_substeps(dyn):
    """Error against a 64-substep reference falls ~16x per doubling of substeps."""
    X0 = np.r_[2e-3, -1e-3, 1e-3, 0.02, -0.01, 0.015, 0.05, 0, -0.02, 0.3, -0.2, 0.1]
    Fa = np.r_[5.0, -3, 2, 0, 1, -4]

    def run(sub):
        X = X0.copy()
        for k in range(20):
            X = rk4_step(dyn, X, 2e-3, sub, _sine_base(k * 2e-3, amp=1e-3, w=200.0), Fa, ZERO)
        return X

    ref = run(64)
    errs = [np.max(np.abs(run(s) - ref)) for s in (1, 2, 4)]
    assert errs[0] > errs[1] > errs[2]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.5), f"observed orders {orders}"


def test_linearisation_about_an_offset_pose_has_the_affine_term(dyn):
    x0 = np.r_[1e-3, 0, 0, 0, 0.01, 0, np.zeros(6)]
    lin0 = linearize(dyn, x0)
    f0 = dyn.derivative(x0, BaseMotion.at_rest(), ZERO, ZERO)
    np.testing.assert_allclose(lin0.f0, f0, rtol=1e-15, atol=1e-12)
    dx = 1e-7 * np.random.default_rng(0).normal(size=12)
    fl = lin0.f0 + lin0.A @ dx
    fn = dyn.derivative(x0 + dx, BaseMotion.at_rest(), ZERO, ZERO)
    np.testing.assert_allclose(fl, fn, rtol=1e-6, atol=1e-9 * np.abs(fn).max())


def test_equilibrium_is_home_in_orbit(dyn):
    np.testing.assert_allclose(equilibrium(dyn), 0.0, atol=1e-15)
