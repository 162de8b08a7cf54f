"""The decoupling matrix B = J_p^-1 H_p (eq. 36) from a model of the platform.

The controller's model is its own :class:`stewart_model.Platform`, separate from
the plant's: the paper's Fig. 9 experiment (payload mass and inertia x0.2, x5) is
a change of this model, not of the plant.
"""
from __future__ import annotations

import numpy as np

from stewart_model import Dynamics, Platform
from stewart_model.kinematics import inverse_kinematics

__all__ = ["decoupling_matrix"]


def decoupling_matrix(platform: Platform, mass_scale: float = 1.0, inertia_scale: float = 1.0) -> np.ndarray:
    """``B = J_p^-1 H_p`` at the home pose, with the payload's mass and inertia scaled.

    ``J_p`` is the full mass matrix (payload and the twelve leg bodies, eq. 13
    corrected, see ``fmus/plant/README.md``), ``H_p`` the leg-force map (eq. 5). At
    home the pose rates equal the twist, so ``B`` maps leg forces [N] to the six
    channel accelerations [m/s^2, rad/s^2].

    Examples
    --------
    >>> B = decoupling_matrix(Platform.from_calibration())
    >>> B.shape
    (6, 6)
    """
    model = platform.with_payload_scale(mass_scale, inertia_scale)
    M = Dynamics(model).mass_matrix(np.zeros(6))
    Hp = inverse_kinematics(model.geometry, np.zeros(6)).Hp
    return np.linalg.solve(M, Hp)
