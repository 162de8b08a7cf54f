"""The analytic discrete closed loop: linearised plant + exact discrete LADRC.

This is the independent prediction the co-simulation is checked against (the
issue's cross-check): the plant linearised about home and discretised exactly
with the same holds as the plant FMU (forces on a zero-order hold, the base on the
fourth-order Taylor hold), closed with the discrete six-channel LADRC of
:mod:`stewart_ladrc.analysis`, with the loop delay of the master's coupling scheme
(Gauss-Seidel, plant first: none; Jacobi: one step). It ignores saturation: it is
the small-signal truth.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from stewart_ladrc.analysis import close_loop, mimo_controller
from stewart_ladrc.decoupling import decoupling_matrix
from stewart_ladrc.law import LADRCParams
from stewart_model import Dynamics, Platform
from stewart_model.linearize import INPUT_SLICES, DiscreteLinearPlant, linearize

__all__ = ["DiscreteLoop", "AnalyticSystem", "discrete_loop", "SCHEME_DELAY"]

#: controller-to-plant delay in samples for each coupling scheme of the master
SCHEME_DELAY = {"gauss-seidel": 0, "jacobi": 1}
_CHAIN = ("base_pose", "base_velocity", "base_acceleration", "base_jerk", "base_snap")


@dataclass(frozen=True)
class DiscreteLoop:
    """``x_{k+1} = A x_k + B w_k``, ``[pose_k; u_k] = C x_k + D w_k``.

    ``w`` are the plant's 36 exogenous inputs (wrench 6, base pose/velocity/
    acceleration/jerk/snap 30) and, for a controlled loop, the 6 references after
    them; outputs are the payload pose (6) and, for a controlled loop, the leg
    forces (6).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    h: float
    controlled: bool

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(np.linalg.eigvals(self.A))))

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def base_response(self, w, axis: int = 0) -> np.ndarray:
        """Steady-state response to a base sine ``exp(j w t)`` along ``axis`` (0..5),
        sampled with its derivatives at every communication point.

        Returns the (n_out, len(w)) complex responses of ``[pose; u]`` at ``t_k``.
        """
        w = np.atleast_1d(np.asarray(w, dtype=float))
        nw = self.B.shape[1]
        out = np.empty((self.C.shape[0], w.size), dtype=complex)
        eye = np.eye(self.A.shape[0])
        for k, wk in enumerate(w):
            d = np.zeros(nw, dtype=complex)
            for order, name in enumerate(_CHAIN):
                d[INPUT_SLICES[name].start - 6 + axis] = (1j * wk) ** order
            z = np.exp(1j * wk * self.h)
            x = np.linalg.solve(z * eye - self.A, self.B @ d)
            out[:, k] = self.C @ x + self.D @ d
        return out

    def base_response_matrix(self, w) -> np.ndarray:
        """The 6 x 6 transmissibility: steady-state payload pose per unit base sine, every base axis.

        ``T[k, i, j]`` is payload pose ``i`` (x, y, z, phi, theta, psi [m, rad]) per unit
        ``exp(j w_k t)`` of base pose ``j``, at the communication points (column ``j`` is
        :meth:`base_response` ``(w, axis=j)[:6]``). Returns ``(len(w), 6, 6)`` complex.
        """
        w = np.atleast_1d(np.asarray(w, dtype=float))
        nw = self.B.shape[1]
        eye = np.eye(self.A.shape[0])
        out = np.empty((w.size, 6, 6), dtype=complex)
        for k, wk in enumerate(w):
            d = np.zeros((nw, 6), dtype=complex)
            for order, name in enumerate(_CHAIN):
                d[INPUT_SLICES[name].start - 6 + np.arange(6), np.arange(6)] = (1j * wk) ** order
            x = np.linalg.solve(np.exp(1j * wk * self.h) * eye - self.A, self.B @ d)
            out[k] = (self.C @ x + self.D @ d)[:6]
        return out


class AnalyticSystem:
    """The plant linearised and discretised once; loops with any controller built from it.

    Parameters
    ----------
    plant : Platform
    h : float
        Communication step [s].
    model : Platform, optional
        The controllers' model of the plant (their decoupling matrix ``B``) where a loop
        is not given one; default ``plant`` (the controller knows the plant exactly).
    """

    def __init__(self, plant: Platform, h: float = 5e-4, model: Optional[Platform] = None):
        self.plant = plant
        self.model = plant if model is None else model
        self.h = h
        self.lin = linearize(Dynamics(plant))
        W = DiscreteLinearPlant(self.lin, h).W
        self.Ap = W[:12, :12]
        self.Bp = W[:12, 12:12 + 42]  # [force 6, wrench 6, base 30]
        self.Cp = np.hstack([np.eye(6), np.zeros((6, 6))])  # the pose is the state's first half

    def loop(self, controller: Optional[LADRCParams], model: Optional[Platform] = None, mass_scale: float = 1.0,
             inertia_scale: float = 1.0, scheme: str = "gauss-seidel") -> DiscreteLoop:
        """The discrete loop with this controller (``None``: the passive plant)."""
        try:
            delay = SCHEME_DELAY[scheme]
        except KeyError:
            raise ValueError(f"scheme must be one of {', '.join(SCHEME_DELAY)}, not {scheme!r}") from None
        if controller is None:
            return DiscreteLoop(self.Ap, self.Bp[:, 6:], self.Cp, np.zeros((6, 36)), self.h, False)
        B = decoupling_matrix(model or self.model, mass_scale, inertia_scale)
        ctrl = mimo_controller(controller.replace(h=self.h), B)
        A, Bcl, C, D = close_loop((self.Ap, self.Bp, self.Cp, np.zeros((6, 42))), ctrl, delay=delay)
        # close_loop orders the inputs [r, w]; put the exogenous plant inputs first
        Bcl = np.hstack([Bcl[:, 6:], Bcl[:, :6]])
        D = np.hstack([D[:, 6:], D[:, :6]])
        return DiscreteLoop(A, Bcl, C, D, self.h, True)

    def continuous_base_response(self, controller: Optional[LADRCParams], w, axis: int = 0) -> np.ndarray:
        """Payload pose response to a base sine along ``axis`` for the continuous-time loop
        (the paper's design model: no sampling, no hold): ``(6, len(w))`` complex."""
        from stewart_ladrc.analysis import mimo_controller_continuous

        from stewart_model.linearize import base_frequency_response

        w = np.atleast_1d(np.asarray(w, dtype=float))
        if controller is None:
            return base_frequency_response(self.lin, w, axis)[:6]
        lin = self.lin
        cols = [INPUT_SLICES[n].start + axis for n in ("base_pose", "base_velocity", "base_acceleration")]
        Bp = np.hstack([lin.B[:, :6], lin.B[:, cols]])
        ctrl = mimo_controller_continuous(controller, decoupling_matrix(self.model))
        A, B, C, D = close_loop((lin.A, Bp, lin.C[:6], np.zeros((6, 9))), ctrl, delay=0)
        out = np.empty((6, w.size), dtype=complex)
        eye = np.eye(A.shape[0])
        for k, wk in enumerate(w):
            sk = 1j * wk
            d = np.zeros(B.shape[1], dtype=complex)
            d[6:9] = [1.0, sk, sk * sk]  # inputs [r (6), base p, v, a]
            out[:, k] = (C @ np.linalg.solve(sk * eye - A, B @ d) + D @ d)[:6]
        return out

    def continuous_poles(self, controller: LADRCParams, model: Optional[Platform] = None, mass_scale: float = 1.0,
                         inertia_scale: float = 1.0) -> np.ndarray:
        """Poles of the continuous-time loop (the paper's design model, no sampling) [1/s]."""
        from stewart_ladrc.analysis import mimo_controller_continuous

        B = decoupling_matrix(model or self.model, mass_scale, inertia_scale)
        ctrl = mimo_controller_continuous(controller, B)
        lin = self.lin
        plant = (lin.A, lin.B[:, :12], lin.C[:6], np.zeros((6, 12)))  # inputs [force, wrench], output pose
        A, _, _, _ = close_loop(plant, ctrl, delay=0)
        return np.linalg.eigvals(A)


def discrete_loop(
    plant: Platform,
    controller: Optional[LADRCParams],
    model: Optional[Platform] = None,
    mass_scale: float = 1.0,
    inertia_scale: float = 1.0,
    scheme: str = "gauss-seidel",
    h: float = 5e-4,
) -> DiscreteLoop:
    """Build the analytic discrete loop (see :class:`AnalyticSystem` to build many).

    Parameters
    ----------
    plant : Platform
        The plant's parameters.
    controller : LADRCParams or None
        The controller's tuning; ``None`` for the passive platform.
    model : Platform, optional
        The controller's model of the plant for ``B = J_p^-1 H_p`` (default: the plant).
    mass_scale, inertia_scale : float
        Factors on the model's payload mass and inertia (Fig. 9).
    scheme : {"gauss-seidel", "jacobi"}
        The master's coupling scheme, which fixes the loop delay.
    h : float
        Communication step [s].
    """
    return AnalyticSystem(plant, h).loop(controller, model, mass_scale, inertia_scale, scheme)
