"""Inverse kinematics of the 6-6 Stewart platform (paper eqs. 1-5).

Poses are the INTERFACE.md pose vectors: ``[x, y, z, phi, theta, psi]``, the
displacement of a frame from its home pose, position in O [m] and Cardan angles
[rad] (:mod:`stewart_model.rotations`). Twists are ``[v, omega]``: velocity of the
frame's origin and angular velocity, both in O.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import Geometry
from .rotations import omega_matrix, rotation

__all__ = ["LegKinematics", "inverse_kinematics", "leg_velocities", "twist_from_rates"]


@dataclass(frozen=True)
class LegKinematics:
    """Leg vectors at one pose (all in O).

    Attributes
    ----------
    vectors : (6, 3) ndarray   l_i = t_pi - t_bi (eq. 2) [m]
    lengths : (6,) ndarray     |l_i| [m]
    units : (6, 3) ndarray     tau_i = l_i / |l_i|
    r_p : (6, 3) ndarray       payload joints relative to P's origin, R_p p_i [m]
    r_b : (6, 3) ndarray       base joints relative to B's origin, R_b b_i [m]
    Hp, Hb : (6, 6) ndarray    columns [tau_i; r_i x tau_i] (eq. 5)
    """

    vectors: np.ndarray
    lengths: np.ndarray
    units: np.ndarray
    r_p: np.ndarray
    r_b: np.ndarray
    Hp: np.ndarray
    Hb: np.ndarray


def inverse_kinematics(geometry: Geometry, payload_pose, base_pose=None) -> LegKinematics:
    """Leg vectors, lengths, unit vectors and H_p, H_b at a pose.

    Parameters
    ----------
    geometry : Geometry
    payload_pose : (6,) array_like
        Payload displacement from home [m, rad].
    base_pose : (6,) array_like, optional
        Base displacement from home [m, rad]; default zero.

    Examples
    --------
    >>> from stewart_model import Platform
    >>> g = Platform.from_calibration().geometry
    >>> k = inverse_kinematics(g, np.zeros(6))
    >>> bool(np.allclose(k.lengths, g.home_lengths()))
    True
    """
    payload_pose = np.asarray(payload_pose)
    base_pose = np.zeros(6) if base_pose is None else np.asarray(base_pose)
    Rp = rotation(payload_pose[3:])
    Rb = rotation(base_pose[3:])
    r_p = geometry.payload_joints @ Rp.T
    r_b = geometry.base_joints @ Rb.T
    vec = (geometry.home_position + payload_pose[:3] + r_p) - (base_pose[:3] + r_b)
    lengths = np.sqrt(np.sum(vec * vec, axis=1))
    units = vec / lengths[:, None]
    Hp = np.vstack([units.T, np.cross(r_p, units).T])
    Hb = np.vstack([units.T, np.cross(r_b, units).T])
    return LegKinematics(vec, lengths, units, r_p, r_b, Hp, Hb)


def twist_from_rates(pose, pose_rate):
    """Twist ``[v, omega]`` from a pose and its time derivative (Cardan rates)."""
    pose = np.asarray(pose)
    pose_rate = np.asarray(pose_rate)
    return np.concatenate([pose_rate[:3], omega_matrix(pose[3:]) @ pose_rate[3:]])


def leg_velocities(kin: LegKinematics, payload_twist, base_twist=None):
    """Leg extension rates ``Hp^T nu_p - Hb^T nu_b`` (eq. 5, with eq. 4's base sign corrected)."""
    ld = kin.Hp.T @ np.asarray(payload_twist)
    if base_twist is not None:
        ld = ld - kin.Hb.T @ np.asarray(base_twist)
    return ld
