"""Nonlinear task-space dynamics of the payload with two-body legs (paper eqs. 6-15).

The derivation (Kane's method, equivalent to Lagrange's equations for this
system) is written out in ``fmus/plant/README.md``. In short, with the payload
twist ``nu = [v, omega]`` (velocity of P's origin and angular velocity, in O) as
generalised speeds,

    M(q) nu_dot = H_p F + Q_grav + Q_ext - h(q, nu, base motion)        (cf. eq. 13)

where ``F = -K (l - l0) - C l_dot + F_a`` (eq. 6) are the leg forces, ``M`` is the
mass matrix of the payload plus the twelve leg bodies (eq. 13's J_p, corrected) and
``h`` collects the gyroscopic and velocity-product terms and the inertial coupling
to the base motion (eq. 13's J_b x_b_ddot and G, corrected).

State vector ``X`` (12): payload pose (displacement from home: position [m],
Cardan angles [rad]), then the twist ``[v, omega]`` [m/s, rad/s].

Every function is complex-step safe (no ``abs``, ``norm`` or ``conj``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import Platform
from .rotations import omega_matrix, omega_matrix_dot, omega_to_rates, rotation, skew

__all__ = ["Dynamics", "BaseMotion", "N_STATE", "N_OUTPUT"]

N_STATE = 12
#: outputs: pose(6), velocity(6), acceleration(6), leg length(6), leg velocity(6)
N_OUTPUT = 30


# Levi-Civita symbol as a (9, 3) matrix: cross(a, b)_i = sum_jk eps_ijk a_j b_k
_EPS = np.zeros((9, 3))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _EPS[3 * _j + _k, _i] = 1.0
    _EPS[3 * _k + _j, _i] = -1.0
_ONES3 = np.ones(3)


def _cross(a, b):
    """Row-wise cross product of (..., 3) arrays (broadcasting), complex-safe.

    One outer product and one matrix product: much cheaper than ``np.cross`` for
    the six-leg arrays here.
    """
    o = a[..., :, None] * b[..., None, :]
    return o.reshape(o.shape[:-2] + (9,)) @ _EPS


def _dot(a, b):
    return (a * b) @ _ONES3


@dataclass(frozen=True)
class BaseMotion:
    """Base pose and its time derivatives in the INTERFACE.md form.

    ``pose`` is the base displacement from home [m, rad]; ``velocity``,
    ``acceleration``, ``jerk`` and ``snap`` are its first to fourth time derivatives
    (Cardan rates). Jerk and snap only shape the hold within a step
    (:meth:`taylor`); the dynamics use pose, velocity and acceleration.
    """

    pose: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray | None = None
    snap: np.ndarray | None = None

    @classmethod
    def at_rest(cls) -> "BaseMotion":
        z = np.zeros(6)
        return cls(z, z, z, z, z)

    def taylor(self, s: float) -> "BaseMotion":
        """The motion ``s`` seconds later by the fourth-order Taylor polynomial of the pose
        (the hold within a communication step, INTERFACE.md "Time and holds")."""
        p, v, a = self.pose, self.velocity, self.acceleration
        j = np.zeros(6) if self.jerk is None else self.jerk
        q = np.zeros(6) if self.snap is None else self.snap
        s2, s3, s4 = s * s, s * s * s, s * s * s * s
        return BaseMotion(
            p + v * s + a * (s2 / 2) + j * (s3 / 6) + q * (s4 / 24),
            v + a * s + j * (s2 / 2) + q * (s3 / 6),
            a + j * s + q * (s2 / 2),
            j + q * s,
            q,
        )


class Dynamics:
    """Equations of motion of one platform; constants are precomputed once.

    Parameters
    ----------
    platform : Platform

    Examples
    --------
    >>> from stewart_model import Platform
    >>> dyn = Dynamics(Platform.from_calibration())
    >>> xdot = dyn.derivative(np.zeros(12), BaseMotion.at_rest(), np.zeros(6), np.zeros(6))
    >>> bool(np.allclose(xdot, 0.0))
    True
    """

    def __init__(self, platform: Platform):
        self.platform = platform
        g, pl, lg = platform.geometry, platform.payload, platform.legs
        self.b = np.array(g.base_joints)
        self.p = np.array(g.payload_joints)
        self.home = np.array(g.home_position)
        self.m = pl.mass
        self.r0 = np.array(pl.com)
        self.I_P = np.array(pl.inertia)
        self.k = np.array(lg.stiffness)
        self.c = np.array(lg.damping)
        self.l0 = np.array(lg.free_length)
        self.mu = lg.upper_mass
        self.md = lg.lower_mass
        self.du = lg.upper_com_distance
        self.dd = lg.lower_com_distance
        # Only the transverse inertia enters: the legs' angular velocity is normal to
        # their axis (README, "Leg spin"), and for an axisymmetric body I w = I_t w then.
        self.It = float(lg.upper_inertia[1] + lg.lower_inertia[1])
        self.g = np.array(platform.gravity)
        self.has_gravity = bool(np.any(self.g != 0.0))

    # ------------------------------------------------------------------ kinematics
    def _base(self, base: BaseMotion):
        bp, bv, ba = base.pose, base.velocity, base.acceleration
        Rb = rotation(bp[3:])
        Eb = omega_matrix(bp[3:])
        wb = Eb @ bv[3:]
        alb = Eb @ ba[3:] + omega_matrix_dot(bp[3:], bv[3:]) @ bv[3:]
        s = self.b @ Rb.T
        a_pos = bp[:3] + s
        va = bv[:3] + _cross(wb, s)
        aa = ba[:3] + _cross(alb, s) + _cross(wb, _cross(wb, s))
        return a_pos, va, aa

    def _legs(self, X, base: BaseMotion):
        theta = X[3:6]
        v, w = X[6:9], X[9:12]
        R = rotation(theta)
        r = self.p @ R.T
        a_pos, va, aa = self._base(base)
        L = self.home + X[:3] + r - a_pos
        l = np.sqrt(_dot(L, L))
        n = L / l[:, None]
        wxr = _cross(w, r)
        Ld = v + wxr - va
        ld = _dot(n, Ld)
        nd = (Ld - n * ld[:, None]) / l[:, None]
        return R, r, a_pos, va, aa, L, l, n, wxr, Ld, ld, nd

    # ------------------------------------------------------------------ dynamics
    def _evaluate(self, X, base: BaseMotion, Fa, wrench):
        """Return (M, rhs, l, ld) with ``M nu_dot = rhs``."""
        R, r, a_pos, va, aa, L, l, n, wxr, Ld, ld, nd = self._legs(X, base)
        w = X[9:12]
        il = 1.0 / l
        ilc = il[:, None]

        def proj(x):  # (E - n n^T) x, row-wise
            return x - n * _dot(n, x)[:, None]

        wwr = _cross(w, wxr)
        Lddb = wwr - aa  # part of l_ddot not involving nu_dot
        nddb = proj(Lddb) * ilc - n * _dot(nd, nd)[:, None] - 2.0 * nd * (ld * il)[:, None]
        adb = aa + self.dd * nddb  # lower-body centre-of-mass acceleration bias
        aub = wwr - self.du * nddb  # upper-body centre-of-mass acceleration bias
        alb = _cross(n, nddb)  # leg angular acceleration bias
        ddl = (self.dd * il)[:, None]
        dul = (self.du * il)[:, None]
        # generalised inertia bias of each leg, as a vector at the payload joint (J_c^T g_i)
        gi = self.md * ddl * proj(adb) + self.mu * (aub - dul * proj(aub)) + self.It * _cross(alb, n) * ilc
        F = -self.k * (l - self.l0) - self.c * ld + Fa
        wi = n * F[:, None] - gi
        rho = R @ self.r0
        Io = R @ self.I_P @ R.T
        wwrho = _cross(w, _cross(w, rho))
        fe = wrench[:3]
        f_lin = np.sum(wi, axis=0) - self.m * wwrho + fe
        f_ang = np.sum(_cross(r, wi), axis=0) - self.m * _cross(rho, wwrho) - _cross(w, Io @ w) + _cross(rho, fe) + wrench[3:]
        if self.has_gravity:
            gl = self.md * ddl * proj(self.g[None, :]) + self.mu * (self.g[None, :] - dul * proj(self.g[None, :]))
            f_lin = f_lin + np.sum(gl, axis=0) + self.m * self.g
            f_ang = f_ang + np.sum(_cross(r, gl), axis=0) + self.m * _cross(rho, self.g)
        rhs = np.concatenate([f_lin, f_ang])
        M = self._mass(R, r, l, n, rho, Io)
        return M, rhs, l, ld

    def _mass(self, R, r, l, n, rho, Io):
        il = 1.0 / l
        mu_i = self.md * (self.dd * il) ** 2 + self.mu * (1.0 - self.du * il) ** 2 + self.It * il * il
        nn = n[:, :, None] * n[:, None, :]
        Q = self.mu * nn + mu_i[:, None, None] * (np.eye(3)[None] - nn)
        rt = skew(r)
        QR = Q @ rt
        rhot = skew(rho)
        M11 = self.m * np.eye(3) + np.sum(Q, axis=0)
        M12 = -self.m * rhot - np.sum(QR, axis=0)
        M22 = Io - self.m * rhot @ rhot - np.sum(rt @ QR, axis=0)
        M = np.empty((6, 6), dtype=M11.dtype)
        M[:3, :3] = M11
        M[:3, 3:] = M12
        M[3:, :3] = M12.T
        M[3:, 3:] = M22
        return M

    def mass_matrix(self, payload_pose, base_pose=None):
        """Mass matrix M(q) of eq. 13 (J_p, corrected) for the twist ``[v, omega]``."""
        payload_pose = np.asarray(payload_pose, dtype=float)
        X = np.concatenate([payload_pose, np.zeros(6)])
        base = BaseMotion(np.zeros(6) if base_pose is None else np.asarray(base_pose, float), np.zeros(6), np.zeros(6))
        R, r, a_pos, va, aa, L, l, n, *_ = self._legs(X, base)
        rho = R @ self.r0
        return self._mass(R, r, l, n, rho, R @ self.I_P @ R.T)

    def twist_rates(self, X, base: BaseMotion, Fa, wrench):
        """Generalised accelerations ``nu_dot = [v_dot, omega_dot]``."""
        M, rhs, _, _ = self._evaluate(X, base, Fa, wrench)
        return np.linalg.solve(M, rhs)

    def derivative(self, X, base: BaseMotion, Fa, wrench):
        """State derivative ``X_dot = [v, theta_dot, v_dot, omega_dot]``."""
        M, rhs, _, _ = self._evaluate(X, base, Fa, wrench)
        nud = np.linalg.solve(M, rhs)
        return np.concatenate([X[6:9], omega_to_rates(X[3:6], X[9:12]), nud])

    def outputs(self, X, base: BaseMotion, Fa, wrench):
        """INTERFACE.md outputs: pose, velocity, acceleration (pose derivatives),
        leg lengths and leg extension rates; shape (30,)."""
        M, rhs, l, ld = self._evaluate(X, base, Fa, wrench)
        nud = np.linalg.solve(M, rhs)
        theta = X[3:6]
        thd = omega_to_rates(theta, X[9:12])
        thdd = omega_to_rates(theta, nud[3:] - omega_matrix_dot(theta, thd) @ thd)
        return np.concatenate([X[:6], X[6:9], thd, nud[:3], thdd, l, ld])

    # ------------------------------------------------------------------ energy
    def energy(self, X, base: BaseMotion | None = None):
        """Kinetic and potential energy [J], computed body by body (independent of M).

        The potential is that of the leg springs and of gravity.
        """
        base = BaseMotion.at_rest() if base is None else base
        R, r, a_pos, va, aa, L, l, n, wxr, Ld, ld, nd = self._legs(X, base)
        v, w = X[6:9], X[9:12]
        rho = R @ self.r0
        Io = R @ self.I_P @ R.T
        vcm = v + _cross(w, rho)
        vc = v + wxr
        vd = va + self.dd * nd
        vu = vc - self.du * nd
        wl = _cross(n, nd)
        T = 0.5 * self.m * _dot(vcm, vcm) + 0.5 * w @ Io @ w
        T += np.sum(0.5 * self.md * _dot(vd, vd) + 0.5 * self.mu * _dot(vu, vu) + 0.5 * self.It * _dot(wl, wl))
        V = np.sum(0.5 * self.k * (l - self.l0) ** 2)
        if self.has_gravity:
            c_pos = self.home + X[:3]
            xd = a_pos + self.dd * n
            xu = c_pos + r - self.du * n
            V -= self.m * self.g @ (c_pos + rho) + np.sum(self.md * (xd @ self.g) + self.mu * (xu @ self.g))
        return float(np.real(T)), float(np.real(V))
