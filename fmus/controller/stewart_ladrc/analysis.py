"""Linear state-space models of the LADRC law, for analytic cross-checks.

Every function returns a tuple ``(A, B, C, D)`` of 2-D ndarrays, in the same
shapes as :func:`scipy.signal.StateSpace` and :func:`control.ss` expect, so that
``control.ss(*sys, dt)`` or ``scipy.signal.dlsim((*sys, dt), ...)`` work directly.
The discrete models are the law as implemented by :class:`~.law.MimoLADRC`
without saturation (``|u_cmd| <= u_max``), at the sample period ``params.h``.

Conventions
-----------
* Controller inputs are ``[y, r]`` (measurement, reference), output the virtual
  control ``U`` (one channel) or the leg forces ``u = B^-1 U`` (six channels).
* Discrete controller state: for ``observer="current"`` it is the *predicted*
  estimate ``x_c(k) = z(k|k-1) = Phi z(k-1|k-1) + Gamma U(k-1)``, so the output
  ``U(k)`` has direct feedthrough from ``y(k)``; for ``predictive`` and ``euler`` it
  is ``z(k)`` itself and ``U(k)`` has no feedthrough from ``y(k)``. In both cases
  :meth:`~.law.MimoLADRC.initialize` with measurement ``y0`` corresponds to
  ``x_c(0) = [y0, 0, 0]`` per channel, and ``step`` number ``k`` to time index ``k``.
* Six-channel state ordering is that of ``MimoLADRC.z.ravel()``: z1 of channels
  1-6, then z2 of channels 1-6, then z3.
* Plants take inputs ``[u, w]`` (control first, then exogenous) and must have no
  direct feedthrough from ``u``.

References
----------
.. [1] The paper in ``shared/paper``, eqs. 19-34 (continuous closed loop, eq. 32),
   35-38 (MIMO decoupling).
.. [2] R. Miklosovic, A. Radke, Z. Gao, "Discrete implementation and generalization
   of the extended state observer", ACC 2006.
"""
from __future__ import annotations

import numpy as np

from .law import N_CHANNELS, LADRCParams, design, eso_gains_continuous, pd_gains_continuous, validate_B

__all__ = [
    "channel_controller",
    "channel_controller_continuous",
    "mimo_controller",
    "mimo_controller_continuous",
    "double_integrator_zoh",
    "double_integrator_continuous",
    "close_loop",
    "channel_closed_loop",
    "channel_closed_loop_continuous",
]

_A3 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
_E2 = np.array([0.0, 1.0, 0.0])


def channel_controller(params: LADRCParams):
    """Discrete state-space model of one channel's controller, ``[y, r] -> U``.

    Parameters
    ----------
    params : LADRCParams
        ``h`` is the sample period; ``observer`` and ``gains`` select the form.

    Returns
    -------
    A : (3, 3), B : (3, 2), C : (1, 3), D : (1, 2) ndarray

    Notes
    -----
    With ``K = [kp, kd, 1]``, ``G1 = Gamma / b0`` and the observer of
    :class:`~.law.Design`:

    current (state ``x_c = z(k|k-1)``, ``I_L = I - L H``)::

        z(k|k)   = I_L x_c + L y
        U        = (kp r - K z(k|k)) / b0
        x_c(k+1) = Phi z(k|k) + Gamma U
        A = (Phi - G1 K) I_L,  B = [(Phi - G1 K) L,  kp G1]
        C = -K I_L / b0,       D = [-K L / b0,  kp / b0]

    predictive and euler (state ``z(k)``)::

        A = Phi - L H - G1 K,  B = [L,  kp G1],  C = -K / b0,  D = [0,  kp / b0]

    References
    ----------
    .. [1] The paper, eqs. 23, 26, 28; Miklosovic, Radke & Gao (2006).

    Examples
    --------
    >>> from stewart_ladrc.law import LADRCParams
    >>> A, B, C, D = channel_controller(LADRCParams(omega_o=500.0, omega_c=100.0))
    >>> A.shape, B.shape, C.shape, D.shape
    ((3, 3), (3, 2), (1, 3), (1, 2))
    """
    d = design(params)
    K, b0 = d.K, d.b0
    G1 = d.Gamma / b0
    PG = d.Phi - np.outer(G1, K)
    if d.current:
        IL = np.eye(3) - np.outer(d.L, d.H)
        A = PG @ IL
        B = np.column_stack([PG @ d.L, d.kp * G1])
        C = (-(K @ IL) / b0)[None, :]
        D = np.array([[-(K @ d.L) / b0, d.kp / b0]])
    else:
        A = PG - np.outer(d.L, d.H)
        B = np.column_stack([d.L, d.kp * G1])
        C = (-K / b0)[None, :]
        D = np.array([[0.0, d.kp / b0]])
    return A, B, C, D


def channel_controller_continuous(params: LADRCParams):
    """Continuous LESO (eq. 21-22) with the law of eq. 28, ``[y, r] -> U``.

    ``zd = (A - L C - e2 K) z + L y + kp e2 r``, ``U = (kp r - K z) / b0`` with
    ``K = [kp, kd, 1]`` from eq. 27 (``params.gains`` and ``h`` are not used).

    Returns
    -------
    A : (3, 3), B : (3, 2), C : (1, 3), D : (1, 2) ndarray

    References
    ----------
    .. [1] The paper, eqs. 20-28.
    """
    L = eso_gains_continuous(params.omega_o)
    kp, kd = pd_gains_continuous(params.omega_c, params.xi)
    K = np.array([kp, kd, 1.0])
    b0 = params.b0
    A = _A3 - np.outer(L, [1.0, 0.0, 0.0]) - np.outer(_E2, K)
    B = np.column_stack([L, kp * _E2])
    C = (-K / b0)[None, :]
    D = np.array([[0.0, kp / b0]])
    return A, B, C, D


def _mimo(channel, B_model):
    A1, B1, C1, D1 = channel
    Binv = np.linalg.inv(validate_B(B_model))
    I6 = np.eye(N_CHANNELS)
    A = np.kron(A1, I6)
    B = np.hstack([np.kron(B1[:, :1], I6), np.kron(B1[:, 1:], I6)])
    C = Binv @ np.kron(C1, I6)
    D = np.hstack([D1[0, 0] * Binv, D1[0, 1] * Binv])
    return A, B, C, D


def mimo_controller(params: LADRCParams, B):
    """Discrete six-channel controller ``[y (6), r (6)] -> u (6)`` leg forces [N].

    Six copies of :func:`channel_controller` in parallel, followed by ``u = B^-1 U``
    (eq. 38). State ordering as ``MimoLADRC.z.ravel()`` (18 states).

    Parameters
    ----------
    params : LADRCParams
    B : (6, 6) array_like
        The controller's decoupling matrix (eq. 36).

    Returns
    -------
    A : (18, 18), B : (18, 12), C : (6, 18), D : (6, 12) ndarray

    References
    ----------
    .. [1] The paper, eqs. 35-38.
    """
    return _mimo(channel_controller(params), B)


def mimo_controller_continuous(params: LADRCParams, B):
    """Continuous six-channel controller ``[y, r] -> u`` (eqs. 21-28, 38).

    Returns
    -------
    A : (18, 18), B : (18, 12), C : (6, 18), D : (6, 12) ndarray
    """
    return _mimo(channel_controller_continuous(params), B)


def double_integrator_zoh(h: float, b: float = 1.0):
    """Exact ZOH model of ``yd d = b U + f`` over a step ``h``, inputs ``[U, f]``.

    States ``[y, yd]``; ``U`` and ``f`` are held constant over each step.

    Returns
    -------
    A : (2, 2), B : (2, 2), C : (1, 2), D : (1, 2) ndarray
    """
    A = np.array([[1.0, h], [0.0, 1.0]])
    g = np.array([0.5 * h * h, h])
    B = np.column_stack([b * g, g])
    return A, B, np.array([[1.0, 0.0]]), np.zeros((1, 2))


def double_integrator_continuous(b: float = 1.0):
    """``ydd = b U + f``, states ``[y, yd]``, inputs ``[U, f]``, output ``y``."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0, 0.0], [b, 1.0]])
    return A, B, np.array([[1.0, 0.0]]), np.zeros((1, 2))


def close_loop(plant, controller, delay: int = 0):
    """Feedback interconnection of a plant and a controller.

    Parameters
    ----------
    plant : (A, B, C, D)
        Inputs ``[u (n_u), w (n_w)]``, outputs ``y (n_y)``; the columns of ``D``
        for ``u`` must be zero (no direct feedthrough of the force, as the plant
        FMU declares).
    controller : (A, B, C, D)
        Inputs ``[y (n_y), r (n_r)]``, outputs ``u (n_u)``; direct feedthrough
        allowed (the current-form ESO has it).
    delay : int, default 0
        Discrete only: whole sample periods between the controller's output and
        the plant's input. 0 is the Gauss-Seidel master (plant first, the
        controller sees y(t_k+1)); 1 is Jacobi (the force computed from y(t_k) is
        applied over [t_k+1, t_k+2]). Must be 0 for continuous models.

    Returns
    -------
    A, B, C, D : ndarray
        Inputs ``[r, w]``, outputs ``[y, u]`` (``u`` is the controller's output,
        before the delay line); states ``[x_plant, x_delay (delay * n_u), x_controller]``.

    Examples
    --------
    >>> from stewart_ladrc.law import LADRCParams
    >>> p = LADRCParams(omega_o=500.0, omega_c=100.0)
    >>> A, B, C, D = close_loop(double_integrator_zoh(p.h), channel_controller(p))
    >>> bool(np.max(np.abs(np.linalg.eigvals(A))) < 1)
    True
    """
    Ap, Bp, Cp, Dp = (np.atleast_2d(np.asarray(m, dtype=float)) for m in plant)
    Ac, Bc, Cc, Dc = (np.atleast_2d(np.asarray(m, dtype=float)) for m in controller)
    nu, ny = Cc.shape[0], Cp.shape[0]
    nw = Bp.shape[1] - nu
    nr = Bc.shape[1] - ny
    if nw < 0 or nr < 0:
        raise ValueError(f"plant has {Bp.shape[1]} inputs and controller {Cc.shape[0]} outputs; "
                         f"controller has {Bc.shape[1]} inputs and plant {ny} outputs")
    if np.any(Dp[:, :nu] != 0.0):
        raise ValueError("the plant must have no direct feedthrough from u (algebraic loop)")
    delay = int(delay)
    if delay < 0:
        raise ValueError(f"delay must be >= 0, not {delay}")
    Bpu, Bpw, Dpw = Bp[:, :nu], Bp[:, nu:], Dp[:, nu:]
    if delay:
        # Delay line q1..qd: q1(k+1) = u(k), q_i+1(k+1) = q_i(k), plant input = q_d.
        nx, nq = Ap.shape[0], delay * nu
        A2 = np.zeros((nx + nq, nx + nq))
        A2[:nx, :nx] = Ap
        A2[:nx, nx + nq - nu:] = Bpu
        for i in range(1, delay):
            A2[nx + i * nu: nx + (i + 1) * nu, nx + (i - 1) * nu: nx + i * nu] = np.eye(nu)
        Bu2 = np.zeros((nx + nq, nu))
        Bu2[nx: nx + nu] = np.eye(nu)
        Bw2 = np.vstack([Bpw, np.zeros((nq, nw))])
        Ap, Bpu, Bpw, Cp = A2, Bu2, Bw2, np.hstack([Cp, np.zeros((ny, nq))])
    Bcy, Bcr = Bc[:, :ny], Bc[:, ny:]
    Dcy, Dcr = Dc[:, :ny], Dc[:, ny:]
    nc = Ac.shape[0]
    A = np.block([[Ap + Bpu @ Dcy @ Cp, Bpu @ Cc], [Bcy @ Cp, Ac]])
    B = np.block([[Bpu @ Dcr, Bpu @ Dcy @ Dpw + Bpw], [Bcr, Bcy @ Dpw]])
    C = np.block([[Cp, np.zeros((ny, nc))], [Dcy @ Cp, Cc]])
    D = np.block([[np.zeros((ny, nr)), Dpw], [Dcr, Dcy @ Dpw]])
    return A, B, C, D


def channel_closed_loop(params: LADRCParams, b: float | None = None, delay: int = 0):
    """Discrete loop of one channel: controller and the ZOH plant ``ydd = b U + f``.

    Parameters
    ----------
    params : LADRCParams
    b : float, optional
        True input gain; default ``params.b0`` (perfect model).
    delay : int
        0 (Gauss-Seidel) or 1 (Jacobi); see :func:`close_loop`.

    Returns
    -------
    A, B, C, D : ndarray
        States ``[y, yd, (delay), x_c (3)]``, inputs ``[r, f]``, outputs ``[y, U]``.

    Notes
    -----
    With ``b = b0`` and ``delay = 0`` the characteristic polynomial is
    ``(z - exp(-w_o h))^3 (z^2 - (2 - kd h - kp h^2/2) z + (1 - kd h + kp h^2/2))``
    for the exact ESO (both forms): separation holds because the ESO's model is
    the exact discretisation of the extended plant.

    References
    ----------
    .. [1] The paper, eqs. 32-34 (continuous separation).
    """
    b = params.b0 if b is None else float(b)
    return close_loop(double_integrator_zoh(params.h, b), channel_controller(params), delay)


def channel_closed_loop_continuous(params: LADRCParams, b: float | None = None):
    """Continuous loop of eq. 32 with ``f`` as an input: states ``[y, yd, z1, z2, z3]``.

    Inputs ``[r, f]``, outputs ``[y, U]``. With ``b = b0`` the poles are ``-w_c``
    (double for xi = 1, roots of ``s^2 + 2 xi w_c s + w_c^2`` in general) and
    ``-w_o`` (triple), eq. 34.
    """
    b = params.b0 if b is None else float(b)
    return close_loop(double_integrator_continuous(b), channel_controller_continuous(params))
