"""Fixed-step integration of the nonlinear plant over one communication step.

Within a step the base motion is the fourth-order Taylor polynomial of the pose,
from the pose and its first four derivatives given at the step's start
(INTERFACE.md "Time and holds"); actuator forces and the external wrench are held
constant (zero-order hold).
"""
from __future__ import annotations


from .dynamics import BaseMotion, Dynamics

__all__ = ["rk4_step"]


def rk4_step(dyn: Dynamics, X, h: float, substeps: int, base: BaseMotion, Fa, wrench):
    """Advance the state ``X`` by ``h`` with ``substeps`` classical Runge-Kutta steps.

    Parameters
    ----------
    dyn : Dynamics
    X : (12,) ndarray
        State at the start of the step.
    h : float
        Communication step [s].
    substeps : int
        Number of RK4 steps within ``h`` (>= 1).
    base : BaseMotion
        Base pose and its derivatives at the start of the step.
    Fa, wrench : (6,) ndarray
        Actuator forces [N] and external wrench [N, N m], held over the step.

    Returns
    -------
    (12,) ndarray
        State at the end of the step.
    """
    dt = h / substeps
    f = dyn.derivative
    s = 0.0
    for _ in range(substeps):
        b0, bm, b1 = base.taylor(s), base.taylor(s + 0.5 * dt), base.taylor(s + dt)
        k1 = f(X, b0, Fa, wrench)
        k2 = f(X + 0.5 * dt * k1, bm, Fa, wrench)
        k3 = f(X + 0.5 * dt * k2, bm, Fa, wrench)
        k4 = f(X + dt * k3, b1, Fa, wrench)
        X = X + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        s += dt
    return X
