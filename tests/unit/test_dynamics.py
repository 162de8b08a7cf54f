"""Nonlinear dynamics: what they must obey (symmetry, definiteness, energy, equivalence)."""
from dataclasses import replace

import numpy as np
import pytest

from stewart_model import BaseMotion, Dynamics
from stewart_model.integrate import rk4_step
from stewart_model.kinematics import inverse_kinematics
from stewart_model.linearize import equilibrium

ZERO = np.zeros(6)


def undamped(platform):
    return replace(platform, legs=replace(platform.legs, damping=np.zeros(6)))


def random_state(rng, dx=5e-3, da=0.05, v=0.05, w=0.5):
    return np.concatenate([rng.uniform(-dx, dx, 3), rng.uniform(-da, da, 3), rng.normal(0, v, 3), rng.normal(0, w, 3)])


@pytest.mark.parametrize("seed", range(5), ids=lambda s: f"pose{s}")
def test_mass_matrix_symmetric_positive_definite(dyn, seed):
    rng = np.random.default_rng(seed)
    # payload and base poses anywhere in a +-10 mm, +-0.1 rad workspace
    pose = np.concatenate([rng.uniform(-0.01, 0.01, 3), rng.uniform(-0.1, 0.1, 3)])
    base = np.concatenate([rng.uniform(-0.01, 0.01, 3), rng.uniform(-0.1, 0.1, 3)])
    M = dyn.mass_matrix(pose, base)
    np.testing.assert_allclose(M, M.T, rtol=0, atol=1e-14 * np.abs(M).max())
    assert np.linalg.eigvalsh(M).min() > 0


@pytest.mark.parametrize("seed", range(3), ids=lambda s: f"state{s}")
def test_mass_matrix_is_the_hessian_of_the_body_by_body_kinetic_energy(dyn, seed):
    """energy() sums 1/2 m v^2 + 1/2 w.I.w over the 13 bodies without using M: its
    Hessian in the twist must be M (a check of eq. 13's corrected J_p)."""
    rng = np.random.default_rng(seed)
    pose = random_state(rng)[:6]

    def T(nu):
        return dyn.energy(np.concatenate([pose, nu]))[0]

    E = np.eye(6)
    H = np.array([[T(E[i] + E[j]) - T(E[i]) - T(E[j]) for j in range(6)] for i in range(6)])
    M = dyn.mass_matrix(pose)
    np.testing.assert_allclose(H, M, rtol=1e-10, atol=1e-12 * np.abs(M).max())


def test_mass_matrix_includes_the_legs(platform, dyn):
    """Leg inertia adds to the payload's: vertical effective mass = M_p + 6 m_u cos^2 + ..."""
    M = dyn.mass_matrix(ZERO)
    assert M[2, 2] > platform.payload.mass + 6 * platform.legs.upper_mass * 0.5
    no_legs = Dynamics(replace(platform, legs=replace(platform.legs, upper_mass=0.0, lower_mass=0.0,
                                                      upper_inertia=[0, 0], lower_inertia=[0, 0])))
    Mp = no_legs.mass_matrix(ZERO)
    r = platform.payload.com
    np.testing.assert_allclose(Mp[:3, :3], platform.payload.mass * np.eye(3), rtol=1e-14)
    # parallel-axis theorem about P's origin (eq. 12)
    I0 = platform.payload.inertia + platform.payload.mass * (r @ r * np.eye(3) - np.outer(r, r))
    np.testing.assert_allclose(Mp[3:, 3:], I0, rtol=1e-13)


@pytest.mark.parametrize("seed", range(3), ids=lambda s: f"free{s}")
def test_energy_conserved_without_damping(platform, seed):
    """c = 0, no input, large-amplitude free motion: total energy constant to 1e-10."""
    d = Dynamics(undamped(platform))
    rng = np.random.default_rng(seed)
    X = random_state(rng, dx=8e-3, da=0.08, v=0.1, w=1.0)
    E0 = sum(d.energy(X))
    rest = BaseMotion.at_rest()
    drift = 0.0
    for _ in range(400):  # 0.1 s
        X = rk4_step(d, X, 2.5e-4, 4, rest, ZERO, ZERO)
        drift = max(drift, abs(sum(d.energy(X)) / E0 - 1.0))
    assert drift < 1e-10, f"relative energy drift {drift:.3g}"
    assert np.max(np.abs(X[:3])) > 1e-3  # it really moved


def test_energy_balance_with_damping_and_force(platform):
    """dE/dt = -sum c_i l_dot_i^2 + F_a . l_dot + wrench power (work-energy theorem)."""
    d = Dynamics(platform)
    rng = np.random.default_rng(7)
    X = random_state(rng)
    Fa = rng.normal(0, 5, 6)
    wrench = rng.normal(0, 1, 6)
    rest = BaseMotion.at_rest()
    h = 1e-6
    Xd = d.derivative(X, rest, Fa, wrench)
    dE = (sum(d.energy(X + h * Xd)) - sum(d.energy(X - h * Xd))) / (2 * h)
    y = d.outputs(X, rest, Fa, wrench)
    ld = y[24:30]
    R = __import__("stewart_model").rotations.rotation(X[3:6])
    rho = R @ platform.payload.com
    v_cm = X[6:9] + np.cross(X[9:12], rho)
    power = -np.sum(platform.legs.damping * ld ** 2) + Fa @ ld + wrench[:3] @ v_cm + wrench[3:] @ X[9:12]
    assert dE == pytest.approx(power, rel=1e-6, abs=1e-9)


def test_positive_leg_force_extends_the_legs(dyn):
    """Equal positive forces in all legs push the payload up (+z) and lengthen every leg."""
    Xd = dyn.derivative(np.zeros(12), BaseMotion.at_rest(), np.full(6, 1.0), ZERO)
    assert Xd[8] > 0  # vertical acceleration
    np.testing.assert_allclose(Xd[6:8], 0.0, atol=1e-12)


def test_uniform_base_acceleration_is_equivalent_to_gravity(platform):
    """Equivalence principle: a base translating with constant acceleration a gives, relative to
    the base, the motion of a fixed-base platform under gravity -a. Checks the base-coupling terms."""
    a = np.array([0.3, -0.2, 0.5])
    moving = Dynamics(platform)
    gravity = Dynamics(replace(platform, gravity=-a))
    h, n = 2.5e-4, 200
    X1 = np.zeros(12)
    X2 = np.zeros(12)
    for k in range(n):
        t = k * h
        base = BaseMotion(np.r_[0.5 * a * t * t, 0, 0, 0], np.r_[a * t, 0, 0, 0], np.r_[a, 0, 0, 0])
        X1 = rk4_step(moving, X1, h, 2, base, ZERO, ZERO)
        X2 = rk4_step(gravity, X2, h, 2, BaseMotion.at_rest(), ZERO, ZERO)
    t = n * h
    rel = X1[:3] - 0.5 * a * t * t
    np.testing.assert_allclose(rel, X2[:3], rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(X1[3:6], X2[3:6], rtol=1e-7, atol=1e-12)
    assert np.max(np.abs(X2[:3])) > 1e-6


def test_rigid_rotation_of_the_whole_platform_needs_no_leg_force(platform):
    """Base and payload spinning together at constant rate about the payload CoM's vertical with
    the legs at free length: the only force needed is centripetal, supplied by... nothing if the
    CoM is on the spin axis and the legs are massless. Here: compare the payload acceleration with
    the rigid-body kinematic one when legs are massless and the spin axis passes through the CoM."""
    light = replace(platform, legs=replace(platform.legs, upper_mass=0.0, lower_mass=0.0,
                                           upper_inertia=[0, 0], lower_inertia=[0, 0]))
    d = Dynamics(light)
    wz = 2.0
    home = platform.geometry.home_position
    # base spins about z through O; the payload CoM lies on the z axis, so the rigid motion is free
    X = np.concatenate([np.zeros(6), np.cross([0, 0, wz], home), [0, 0, wz]])
    base = BaseMotion(np.zeros(6), np.r_[0, 0, 0, 0, 0, wz], np.zeros(6))
    Xd = d.derivative(X, base, ZERO, ZERO)
    # rigid spin: P's origin on the axis has zero acceleration, no angular acceleration
    np.testing.assert_allclose(Xd[6:12], 0.0, atol=1e-10)


def test_equilibrium_under_gravity_balances_weight(platform):
    g = np.array([0, 0, -9.81])
    d = Dynamics(replace(platform, gravity=g))
    x = equilibrium(d)
    k = inverse_kinematics(platform.geometry, x[:6])
    F = -platform.legs.stiffness * (k.lengths - platform.legs.free_length)
    # static balance of the payload: leg forces + weight of payload and the share of the legs
    assert x[2] < 0  # it sags
    Xd = d.derivative(x, BaseMotion.at_rest(), ZERO, ZERO)
    np.testing.assert_allclose(Xd, 0.0, atol=1e-10)
    total_up = (k.Hp @ F)[2]
    m_legs_share = 6 * platform.legs.upper_mass  # upper bodies hang on the payload (plus part of the lower)
    assert platform.payload.mass * 9.81 < total_up < (platform.payload.mass + m_legs_share + 6 * platform.legs.lower_mass) * 9.81
