"""Linearisation of the plant about any state, and its exact discretisation.

The linearisation is taken by the complex-step method (Squire & Trapp 1998), which
is exact to rounding: ``df/dx_j = Im f(x + i h e_j) / h`` with ``h = 1e-30``.

Input vector ``u`` (30) of the continuous model, in the INTERFACE.md order:
actuator forces (6) [N], external wrench (6) [N, N m], base pose (6), base
velocity (6), base acceleration (6). The discrete plant takes the base jerk (6)
and snap (6) as well (42 inputs): they shape the hold within a step. Output vector
``y`` (30): payload pose, velocity, acceleration (6 each), leg lengths (6), leg
velocities (6).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .dynamics import N_OUTPUT, N_STATE, BaseMotion, Dynamics

__all__ = [
    "LinearModel",
    "linearize",
    "equilibrium",
    "DiscreteLinearPlant",
    "base_frequency_response",
    "Mode",
    "modes",
    "N_INPUT",
    "N_HOLD_INPUT",
    "INPUT_SLICES",
    "OUTPUT_SLICES",
]

N_INPUT = 30
#: inputs of the discrete plant: the continuous model's, then the base jerk and snap
N_HOLD_INPUT = 42
INPUT_SLICES = {
    "force": slice(0, 6),
    "wrench": slice(6, 12),
    "base_pose": slice(12, 18),
    "base_velocity": slice(18, 24),
    "base_acceleration": slice(24, 30),
    "base_jerk": slice(30, 36),
    "base_snap": slice(36, 42),
}
OUTPUT_SLICES = {
    "pose": slice(0, 6),
    "velocity": slice(6, 12),
    "acceleration": slice(12, 18),
    "leg_length": slice(18, 24),
    "leg_velocity": slice(24, 30),
}


def _split(u):
    return (
        u[0:6],
        u[6:12],
        BaseMotion(u[12:18], u[18:24], u[24:30]),
    )


@dataclass(frozen=True)
class LinearModel:
    """``x_dot = f0 + A dx + B du``, ``y = y0 + C dx + D du`` about ``(x0, u0)``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    x0: np.ndarray
    u0: np.ndarray
    f0: np.ndarray
    y0: np.ndarray


def linearize(dyn: Dynamics, x0=None, u0=None, step: float = 1e-30) -> LinearModel:
    """A, B, C, D of the nonlinear plant about ``(x0, u0)`` (default: home, at rest).

    Examples
    --------
    >>> from stewart_model import Platform, Dynamics
    >>> lin = linearize(Dynamics(Platform.from_calibration()))
    >>> lin.A.shape, lin.B.shape, lin.C.shape, lin.D.shape
    ((12, 12), (12, 30), (30, 12), (30, 30))
    """
    x0 = np.zeros(N_STATE) if x0 is None else np.asarray(x0, dtype=float)
    u0 = np.zeros(N_INPUT) if u0 is None else np.asarray(u0, dtype=float)

    def f(x, u):
        F, w, b = _split(u)
        return dyn.derivative(x, b, F, w)

    def g(x, u):
        F, w, b = _split(u)
        return dyn.outputs(x, b, F, w)

    A = np.empty((N_STATE, N_STATE))
    B = np.empty((N_STATE, N_INPUT))
    C = np.empty((N_OUTPUT, N_STATE))
    D = np.empty((N_OUTPUT, N_INPUT))
    xc = x0.astype(complex)
    uc = u0.astype(complex)
    for j in range(N_STATE):
        xj = xc.copy()
        xj[j] += 1j * step
        A[:, j] = np.imag(f(xj, uc)) / step
        C[:, j] = np.imag(g(xj, uc)) / step
    for j in range(N_INPUT):
        uj = uc.copy()
        uj[j] += 1j * step
        B[:, j] = np.imag(f(xc, uj)) / step
        D[:, j] = np.imag(g(xc, uj)) / step
    return LinearModel(A, B, C, D, x0, u0, np.real(f(xc, uc)), np.real(g(xc, uc)))


def equilibrium(dyn: Dynamics, tol: float = 1e-13, max_iter: int = 50) -> np.ndarray:
    """Static equilibrium state (payload pose, zero twist) with the base at home.

    Newton's method on the six static equations, stopped when the residual
    acceleration is below ``tol`` (relative to gravity, if any) or the update has
    reached rounding; returns the 12-state.
    """
    x = np.zeros(N_STATE)
    zero = np.zeros(6)
    rest = BaseMotion.at_rest()
    scale = max(1.0, float(np.max(np.abs(dyn.g))))
    step = np.inf
    for _ in range(max_iter):
        r = dyn.twist_rates(x, rest, zero, zero)
        if np.max(np.abs(r)) < tol * scale or step < 1e-15:
            return x
        J = np.empty((6, 6))
        for j in range(6):
            xj = x.astype(complex)
            xj[j] += 1e-30j
            J[:, j] = np.imag(dyn.twist_rates(xj, rest, zero, zero)) / 1e-30
        dx = np.linalg.solve(J, r)
        x[:6] -= dx
        step = float(np.max(np.abs(dx)))
    raise RuntimeError(f"no static equilibrium found (residual {np.max(np.abs(r)):.3g})")


class DiscreteLinearPlant:
    """Exact discretisation of a :class:`LinearModel` over the communication step.

    Forces and wrench are held constant over the step (zero-order hold); the base
    motion follows the fourth-order Taylor polynomial of its pose, built from the
    pose, velocity, acceleration, jerk and snap at the step's start, exactly as the
    nonlinear plant integrates it. One step is a single matrix-vector product::

        [x_{k+1}; y_{k+1}] = W @ [x_k; u_k; 1]

    with ``u`` the 42 inputs of :data:`INPUT_SLICES` and ``y_{k+1}`` the outputs at the
    end of the step (inputs still held).

    Parameters
    ----------
    lin : LinearModel
    h : float
        Communication step [s].

    Notes
    -----
    Why the fourth order: the legs' inertia makes the base *acceleration* a direct
    path to the payload (eq. 13's J_b term), which dominates the passive
    transmissibility at high frequency. With pose, velocity and acceleration only,
    the acceleration is held constant over the step and that path lags by half a
    step (14 deg at 1000 rad/s); with jerk and snap the phase error there is 0.3 deg.
    """

    def __init__(self, lin: LinearModel, h: float):
        nx, nu = N_STATE, N_HOLD_INPUT
        ib = INPUT_SLICES
        # augmented generator: x, then the held inputs, the base derivative chain
        # p' = v, v' = a, a' = j, j' = s, and a constant 1 for the affine term f0.
        n = nx + nu + 1
        G = np.zeros((n, n))
        G[:nx, :nx] = lin.A
        G[:nx, nx:nx + N_INPUT] = lin.B
        G[:nx, -1] = lin.f0
        chain = ["base_pose", "base_velocity", "base_acceleration", "base_jerk", "base_snap"]
        for lo, hi in zip(chain[:-1], chain[1:]):
            G[nx + ib[lo].start:nx + ib[lo].stop, nx + ib[hi].start:nx + ib[hi].stop] = np.eye(6)
        Phi = scipy.linalg.expm(G * h)
        step = Phi[:nx, :]  # x_{k+1} from [x_k, u_k, 1]
        u_end = Phi[nx:nx + N_INPUT, :]  # continuous-model inputs at the end of the step
        out = lin.C @ step + lin.D @ u_end
        out[:, -1] += lin.y0
        self.W = np.vstack([step, out])
        self.h = h
        self.lin = lin
        self.nx, self.nu = nx, nu

    def step(self, x, u):
        """Return ``(x_next, y_next)`` for deviations ``x`` and absolute inputs ``u``
        (30 or 42 entries; missing jerk and snap are zero)."""
        u = np.asarray(u, dtype=float)
        uu = np.zeros(N_HOLD_INPUT)
        uu[: u.size] = u
        uu[:N_INPUT] -= self.lin.u0
        xin = np.concatenate([x, uu, [1.0]])
        r = self.W @ xin
        return r[: self.nx], r[self.nx:]


def base_frequency_response(lin: LinearModel, w, axis: int) -> np.ndarray:
    """Continuous frequency response from a sinusoidal base motion along one axis.

    The base pose axis ``axis`` (0..5) moves as ``exp(j w t)``; its velocity and
    acceleration are the consistent ``j w`` and ``-w^2`` multiples.

    Parameters
    ----------
    lin : LinearModel
    w : array_like
        Angular frequencies [rad/s].
    axis : int
        Base pose component, 0..5 (x, y, z, phi, theta, psi).

    Returns
    -------
    (30, len(w)) complex ndarray
        Every output (INTERFACE.md order) per unit base motion.
    """
    w = np.atleast_1d(np.asarray(w, dtype=float))
    ib = INPUT_SLICES
    jp, jv, ja = ib["base_pose"].start + axis, ib["base_velocity"].start + axis, ib["base_acceleration"].start + axis
    s = 1j * w
    bu = lin.B[:, jp][None, :] + s[:, None] * lin.B[:, jv][None, :] + (s * s)[:, None] * lin.B[:, ja][None, :]
    du = lin.D[:, jp][None, :] + s[:, None] * lin.D[:, jv][None, :] + (s * s)[:, None] * lin.D[:, ja][None, :]
    sys = s[:, None, None] * np.eye(N_STATE)[None] - lin.A[None]
    x = np.linalg.solve(sys, bu[:, :, None])[:, :, 0]
    out = (x @ lin.C.T + du).T
    return out


@dataclass(frozen=True)
class Mode:
    """One vibration mode of the linearised plant."""

    frequency: float  #: undamped natural frequency |lambda| [rad/s]
    damping_ratio: float  #: -Re(lambda) / |lambda|
    shape: np.ndarray  #: normalised pose participation (6,), largest entry +1
    label: str  #: dominant pose coordinate(s)


_POSE_LABELS = ("x", "y", "z", "phi", "theta", "psi")


def modes(lin: LinearModel, length_scale: float = 0.1) -> list[Mode]:
    """Vibration modes from the eigenvalues of A, sorted by frequency.

    Each complex-conjugate pair gives one mode. Shapes are pose participations with
    the rotations multiplied by ``length_scale`` [m] (so that metres and radians
    compare), normalised to a largest entry of +1; the label lists the coordinates
    above 0.2.
    """
    ev, vec = np.linalg.eig(lin.A)
    out = []
    for lam, v in zip(ev, vec.T):
        if lam.imag < 0:
            continue
        if abs(lam.imag) < 1e-9 * max(abs(lam), 1.0) and any(
            abs(m.frequency - abs(lam)) < 1e-9 * abs(lam) for m in out
        ):
            continue
        shape = v[:6] * np.array([1, 1, 1, length_scale, length_scale, length_scale])
        k = int(np.argmax(np.abs(shape)))
        shape = np.real(shape / shape[k])
        big = [i for i in range(6) if abs(shape[i]) > 0.2]
        label = "+".join(_POSE_LABELS[i] for i in big)
        out.append(Mode(float(abs(lam)), float(-lam.real / abs(lam)), shape, label))
    return sorted(out, key=lambda m: m.frequency)
