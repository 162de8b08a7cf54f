"""Attitude convention: Cardan angles (roll, pitch, yaw) about the fixed x, y, z axes.

``R(theta) = Rz(psi) @ Ry(th) @ Rx(phi)`` with ``theta = (phi, th, psi)``; ``R``
maps components in the rotated frame into components in the reference frame.
The angular velocity in the reference frame is ``omega = E(theta) @ theta_dot``
(singular at pitch = +-90 deg, far outside the workspace of an isolator).

Every function accepts complex input, so that derivatives can be taken by the
complex-step method (:mod:`stewart_model.linearize`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["rotation", "omega_matrix", "omega_matrix_dot", "rates_to_omega", "omega_to_rates", "skew"]


# skew(v).reshape(9) == v @ _SKEW
_SKEW = np.zeros((3, 9))
for _r, _c, _k, _sgn in ((0, 1, 2, -1), (0, 2, 1, 1), (1, 0, 2, 1), (1, 2, 0, -1), (2, 0, 1, -1), (2, 1, 0, 1)):
    _SKEW[_k, 3 * _r + _c] = _sgn


def skew(v):
    """Cross-product matrix, ``skew(a) @ b == cross(a, b)`` (paper eq. 14); (..., 3) -> (..., 3, 3)."""
    v = np.asarray(v)
    return (v @ _SKEW).reshape(v.shape[:-1] + (3, 3))


def rotation(theta):
    """Rotation matrix ``Rz(psi) Ry(th) Rx(phi)`` for ``theta = (phi, th, psi)``."""
    cf, sf = np.cos(theta[0]), np.sin(theta[0])
    ct, st = np.cos(theta[1]), np.sin(theta[1])
    cp, sp = np.cos(theta[2]), np.sin(theta[2])
    return np.array(
        [
            [cp * ct, cp * st * sf - sp * cf, cp * st * cf + sp * sf],
            [sp * ct, sp * st * sf + cp * cf, sp * st * cf - cp * sf],
            [-st, ct * sf, ct * cf],
        ]
    )


def omega_matrix(theta):
    """``E(theta)`` with ``omega = E @ theta_dot`` (columns Rz Ry e_x, Rz e_y, e_z)."""
    ct, st = np.cos(theta[1]), np.sin(theta[1])
    cp, sp = np.cos(theta[2]), np.sin(theta[2])
    z = 0.0 * ct
    return np.array([[cp * ct, -sp, z], [sp * ct, cp, z], [-st, z, z + 1.0]])


def omega_matrix_dot(theta, theta_dot):
    """Time derivative of :func:`omega_matrix` along ``theta_dot``."""
    ct, st = np.cos(theta[1]), np.sin(theta[1])
    cp, sp = np.cos(theta[2]), np.sin(theta[2])
    td, pd = theta_dot[1], theta_dot[2]
    z = 0.0 * ct
    return np.array(
        [
            [-sp * ct * pd - cp * st * td, -cp * pd, z],
            [cp * ct * pd - sp * st * td, -sp * pd, z],
            [-ct * td, z, z],
        ]
    )


def rates_to_omega(theta, theta_dot, theta_ddot):
    """Angular velocity and acceleration from Cardan angles and their rates.

    Returns
    -------
    omega, alpha : ndarray
        ``omega = E theta_dot``; ``alpha = E theta_ddot + E_dot theta_dot``.
    """
    E = omega_matrix(theta)
    return E @ theta_dot, E @ theta_ddot + omega_matrix_dot(theta, theta_dot) @ theta_dot


def omega_to_rates(theta, omega):
    """Cardan rates from the angular velocity, ``E(theta)^-1 @ omega`` in closed form."""
    ct, st = np.cos(theta[1]), np.sin(theta[1])
    cp, sp = np.cos(theta[2]), np.sin(theta[2])
    phid = (cp * omega[0] + sp * omega[1]) / ct
    return np.array([phid, -sp * omega[0] + cp * omega[1], omega[2] + st * phid])
