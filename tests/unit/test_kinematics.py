"""Inverse kinematics, attitude convention and H_p / H_b (paper eqs. 1-5)."""
import numpy as np
import pytest

from stewart_model.kinematics import inverse_kinematics, leg_velocities, twist_from_rates
from stewart_model.rotations import omega_matrix, omega_matrix_dot, rotation, skew


def random_pose(rng, dx=5e-3, da=0.05):
    return np.concatenate([rng.uniform(-dx, dx, 3), rng.uniform(-da, da, 3)])


def test_rotation_is_proper_and_composed_z_y_x(rng):
    th = rng.uniform(-0.5, 0.5, 3)
    R = rotation(th)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)

    def axis(k, a):
        c, s = np.cos(a), np.sin(a)
        m = {0: [[1, 0, 0], [0, c, -s], [0, s, c]], 1: [[c, 0, s], [0, 1, 0], [-s, 0, c]], 2: [[c, -s, 0], [s, c, 0], [0, 0, 1]]}
        return np.array(m[k])

    np.testing.assert_allclose(R, axis(2, th[2]) @ axis(1, th[1]) @ axis(0, th[0]), atol=1e-15)


def test_omega_matrix_matches_finite_difference_of_R(rng):
    th = rng.uniform(-0.5, 0.5, 3)
    thd = rng.normal(size=3)
    h = 1e-6
    Rd = (rotation(th + h * thd) - rotation(th - h * thd)) / (2 * h)
    W = Rd @ rotation(th).T  # skew(omega) in O
    omega = np.array([W[2, 1], W[0, 2], W[1, 0]])
    np.testing.assert_allclose(omega_matrix(th) @ thd, omega, atol=1e-9)
    Ed = (omega_matrix(th + h * thd) - omega_matrix(th - h * thd)) / (2 * h)
    np.testing.assert_allclose(omega_matrix_dot(th, thd), Ed, atol=1e-9)


def test_skew_is_cross_product(rng):
    a, b = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b), atol=1e-15)


def test_home_pose_lengths_are_free_lengths(platform):
    k = inverse_kinematics(platform.geometry, np.zeros(6))
    np.testing.assert_allclose(k.lengths, platform.legs.free_length, rtol=1e-15)
    np.testing.assert_allclose(k.lengths, 0.40, rtol=1e-12)  # calibration's fixed leg length


def test_vertical_translation_lengths(platform):
    g = platform.geometry
    dz = 2e-3
    k = inverse_kinematics(g, [0, 0, dz, 0, 0, 0])
    d = g.payload_joints + g.home_position - g.base_joints
    expected = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2 + (d[:, 2] + dz) ** 2)
    np.testing.assert_allclose(k.lengths, expected, rtol=1e-14)


def test_yaw_symmetry_of_the_layout(platform):
    """A 120 deg yaw maps the three-fold symmetric layout onto itself: same leg lengths up to a permutation."""
    g = platform.geometry
    pose = np.array([1e-3, 0, 0, 0, 0, 0])
    l0 = inverse_kinematics(g, pose).lengths
    R = rotation([0, 0, 2 * np.pi / 3])
    pose_r = np.concatenate([R @ pose[:3], pose[3:]])
    l1 = inverse_kinematics(g, pose_r).lengths
    np.testing.assert_allclose(np.sort(l0), np.sort(l1), rtol=1e-13)


@pytest.mark.parametrize("seed", [0, 1, 2], ids=lambda s: f"pose{s}")
def test_Hp_is_the_jacobian_of_leg_lengths(platform, seed):
    rng = np.random.default_rng(seed)
    pose = random_pose(rng)
    rates = rng.normal(size=6)
    h = 1e-7
    lp = inverse_kinematics(platform.geometry, pose + h * rates).lengths
    lm = inverse_kinematics(platform.geometry, pose - h * rates).lengths
    ld_fd = (lp - lm) / (2 * h)
    k = inverse_kinematics(platform.geometry, pose)
    ld = leg_velocities(k, twist_from_rates(pose, rates))
    np.testing.assert_allclose(ld, ld_fd, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("seed", [3, 4], ids=lambda s: f"pose{s}")
def test_Hb_is_minus_the_jacobian_wrt_base_pose(platform, seed):
    """Eq. 5 with the base sign corrected: l_dot = Hp^T nu_p - Hb^T nu_b."""
    rng = np.random.default_rng(seed)
    pose, base = random_pose(rng), random_pose(rng)
    rates = rng.normal(size=6)
    h = 1e-7
    lp = inverse_kinematics(platform.geometry, pose, base + h * rates).lengths
    lm = inverse_kinematics(platform.geometry, pose, base - h * rates).lengths
    k = inverse_kinematics(platform.geometry, pose, base)
    ld = leg_velocities(k, np.zeros(6), twist_from_rates(base, rates))
    np.testing.assert_allclose(ld, (lp - lm) / (2 * h), rtol=1e-6, atol=1e-9)


def test_rigid_motion_of_base_and_payload_keeps_leg_lengths(platform, rng):
    """Base and payload moving as one rigid body: no leg stretches (checks Hp and Hb together)."""
    g = platform.geometry
    th = rng.uniform(-0.05, 0.05, 3)
    t = rng.uniform(-5e-3, 5e-3, 3)
    R = rotation(th)
    payload_pose = np.concatenate([t + R @ g.home_position - g.home_position, th])
    k = inverse_kinematics(g, payload_pose, np.concatenate([t, th]))
    np.testing.assert_allclose(k.lengths, g.home_lengths(), rtol=1e-13)
    # the same rigid twist for both frames: payload origin moves with v + w x (R home)
    v, w = rng.normal(size=3), rng.normal(size=3)
    nu_b = np.concatenate([v, w])
    nu_p = np.concatenate([v + np.cross(w, R @ g.home_position), w])
    np.testing.assert_allclose(leg_velocities(k, nu_p, nu_b), 0.0, atol=1e-13)


def test_Hp_full_rank_at_home(platform):
    k = inverse_kinematics(platform.geometry, np.zeros(6))
    assert np.linalg.cond(k.Hp) < 100
