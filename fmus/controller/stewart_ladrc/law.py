"""MIMO linear active disturbance rejection control (LADRC) as a sampled-data law.

Plain numpy, no FMI. Six task-space channels (payload pose ``[x, y, z, phi, theta,
psi]``), each modelled as a perturbed double integrator (paper eqs. 17-18, 37)

    xdd_i = f_i + b0 U_i,        U = B u,        B = J_p^-1 H_p    (eqs. 35-36)

with ``u`` the six leg forces [N] and ``U`` the virtual control [m/s^2, rad/s^2 per
unit b0]. Each channel has an extended state observer (ESO) for ``z = [y, yd, f]``
and the disturbance-cancelling PD law (eqs. 23, 26, 28)

    U_i = (kp (r_i - z1_i) - kd z2_i - z3_i) / b0,       u = B^-1 U   (eq. 38),

saturated element-wise to ``+-u_max``; the observer is fed the force actually
applied, ``B clip(u)``, which is the anti-windup.

The observer is the discrete ESO of Miklosovic, Radke & Gao (2006) on the
zero-order-hold model of the extended plant,

    Phi = [[1, h, h^2/2], [0, 1, h], [0, 0, 1]],   Gamma = b0 [h^2/2, h, 0],
    H = [1, 0, 0],

in its *current* form (default; the force computed at ``t_k`` uses ``y(t_k)``) or its
*predictive* form (uses ``y(t_k-1)``), or forward Euler of the continuous LESO
(eq. 21). The control gains are either the paper's continuous ``kp = w_c^2, kd = 2 xi
w_c`` (eq. 27) or pole-mapped so that the sampled double-integrator loop has its
poles at ``exp(s h)`` for ``s`` the roots of ``s^2 + 2 xi w_c s + w_c^2`` (default).
The equations, the timing convention and measured numbers are in
``fmus/controller/README.md``.

References
----------
.. [1] The paper in ``shared/paper`` (hybrid MDOF LADRC isolation), eqs. 16-38.
.. [2] R. Miklosovic, A. Radke, Z. Gao, "Discrete implementation and generalization
   of the extended state observer", Proc. American Control Conference, 2006.
.. [3] Z. Gao, "Scaling and bandwidth-parameterization based controller tuning",
   Proc. American Control Conference, 2003.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from stewart_model.params import ParameterError

__all__ = [
    "OBSERVERS",
    "GAINS",
    "N_CHANNELS",
    "LADRCParams",
    "Design",
    "design",
    "extended_plant_zoh",
    "eso_gains_continuous",
    "eso_gains_current",
    "eso_gains_predictive",
    "pd_gains_continuous",
    "pd_gains_pole_mapped",
    "validate_B",
    "MimoLADRC",
]

#: observer forms: discrete ESO current / predictive estimator, forward Euler
OBSERVERS = ("current", "predictive", "euler")
#: control gain designs
GAINS = ("pole-mapped", "continuous")
#: task-space channels
N_CHANNELS = 6


def _finite(name: str, value, valid: str, positive: bool = True, nonzero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(name, value, valid) from None
    if not math.isfinite(v) or (positive and v <= 0.0) or (nonzero and v == 0.0):
        raise ParameterError(name, value, valid)
    return v


@dataclass(frozen=True)
class LADRCParams:
    """Tuning of the MIMO LADRC (the same for the six channels).

    Parameters
    ----------
    omega_o : float
        Observer bandwidth w_o [rad/s] (eq. 22); finite, > 0.
    omega_c : float
        Controller bandwidth w_c [rad/s] (eq. 27); finite, > 0.
    xi : float, default 1.0
        Damping ratio of the control poles (eq. 27) [1]; finite, > 0.
    b0 : float, default 1.0
        Nominal input gain of each channel, ``xdd = f + b0 U`` with ``U = B u``
        (eqs. 17, 37) [1]; 1 when ``B`` is the plant's own decoupling matrix.
        Finite, != 0.
    u_max : float, default 50.0
        Force limit of each leg [N]; the applied force is clipped to ``+-u_max``.
        Finite, > 0 (the paper's value, Sec. 4.1).
    h : float, default 5e-4
        Sample period [s] (the communication step; FMU parameter
        ``sample_period``); finite, > 0.
    observer : {"current", "predictive", "euler"}, default "current"
        ``current``: discrete ESO, current estimator (force at t_k uses y(t_k));
        ``predictive``: discrete ESO, predictive estimator (force at t_k uses
        y(t_k-1)); ``euler``: forward Euler of the continuous LESO (eq. 21) with
        the continuous gains (eq. 22), predictive timing.
    gains : {"pole-mapped", "continuous"}, default "pole-mapped"
        ``pole-mapped``: kp, kd place the sampled loop's control poles at
        ``exp(s h)``; ``continuous``: the paper's kp = w_c^2, kd = 2 xi w_c.
        Pole-mapped is the default because the nominal sampled loop then has
        exactly the poles the bandwidth parameterisation asks for; the continuous
        gains move them (at w_c h = 0.25, xi = 1, from a double pole at
        -w_c to -0.77 w_c and -1.76 w_c), see ``fmus/controller/README.md``.

    Raises
    ------
    ParameterError
        Naming the parameter, its value and the valid range.

    Notes
    -----
    No stability check is made beyond the ranges above. The exact discrete ESO
    and the pole-mapped gains are stable for every positive bandwidth; forward
    Euler needs ``w_o h < 2`` and the continuous gains (xi = 1) need ``w_c h < 1``
    (README, "Stability limits").

    References
    ----------
    .. [1] The paper, eqs. 22 and 27; Miklosovic, Radke & Gao (2006).

    Examples
    --------
    >>> p = LADRCParams(omega_o=500.0, omega_c=100.0)
    >>> p.observer, p.gains
    ('current', 'pole-mapped')
    >>> LADRCParams(omega_o=-1.0, omega_c=100.0)
    Traceback (most recent call last):
    ...
    stewart_model.params.ParameterError: parameter omega_o = -1.0 is invalid: observer bandwidth [rad/s]: must be finite and > 0
    """

    omega_o: float
    omega_c: float
    xi: float = 1.0
    b0: float = 1.0
    u_max: float = 50.0
    h: float = 5e-4
    observer: str = "current"
    gains: str = "pole-mapped"

    def __post_init__(self):
        s = object.__setattr__
        s(self, "omega_o", _finite("omega_o", self.omega_o, "observer bandwidth [rad/s]: must be finite and > 0"))
        s(self, "omega_c", _finite("omega_c", self.omega_c, "controller bandwidth [rad/s]: must be finite and > 0"))
        s(self, "xi", _finite("xi", self.xi, "damping ratio [1]: must be finite and > 0"))
        s(self, "b0", _finite("b0", self.b0, "input gain [1]: must be finite and != 0", positive=False, nonzero=True))
        s(self, "u_max", _finite("u_max", self.u_max, "force limit [N]: must be finite and > 0"))
        s(self, "h", _finite("h", self.h, "sample period [s]: must be finite and > 0"))
        if self.observer not in OBSERVERS:
            raise ParameterError("observer", self.observer, "must be one of " + ", ".join(map(repr, OBSERVERS)))
        if self.gains not in GAINS:
            raise ParameterError("gains", self.gains, "must be one of " + ", ".join(map(repr, GAINS)))

    @classmethod
    def from_paper(cls, omega_o: float = 500.0, omega_c: float = 500.0, **changes) -> "LADRCParams":
        """The paper's Sec. 4 setting: 2000 Hz sampling, +-50 N, xi = 1, b0 = 1.

        Figs. 7 and 8 use w_o = w_c = 500 rad/s (the defaults); Fig. 6 also shows
        (100, 100) and (500, 100). Other fields can be changed by keyword.
        """
        return cls(omega_o=omega_o, omega_c=omega_c, **{"xi": 1.0, "b0": 1.0, "u_max": 50.0, "h": 5e-4, **changes})

    def replace(self, **changes) -> "LADRCParams":
        """Copy with some fields changed (validated again)."""
        return replace(self, **changes)


# --------------------------------------------------------------------------- gains
def extended_plant_zoh(h: float, b0: float = 1.0):
    """Zero-order-hold model of the extended plant (eqs. 18-20) over one step.

    With ``f`` held constant over the step (the ESO's model) the exact
    discretisation of ``x = [y, yd, f]``, ``xd = A x + B u`` is

        x(k+1) = Phi x(k) + Gamma u(k),   y(k) = H x(k).

    Parameters
    ----------
    h : float
        Sample period [s].
    b0 : float
        Nominal input gain.

    Returns
    -------
    Phi : (3, 3) ndarray
    Gamma : (3,) ndarray
    H : (3,) ndarray

    References
    ----------
    .. [1] The paper, eqs. 18-20; Miklosovic, Radke & Gao (2006), eq. for the ZOH model.
    """
    Phi = np.array([[1.0, h, 0.5 * h * h], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
    Gamma = b0 * np.array([0.5 * h * h, h, 0.0])
    return Phi, Gamma, np.array([1.0, 0.0, 0.0])


def eso_gains_continuous(omega_o: float) -> np.ndarray:
    """Continuous LESO gains ``L = [3 w_o, 3 w_o^2, w_o^3]`` (eq. 22).

    They place the three eigenvalues of ``A - L C`` (eq. 31) at ``-w_o``.

    References
    ----------
    .. [1] The paper, eqs. 21-22, 31.

    Examples
    --------
    >>> eso_gains_continuous(10.0).tolist()
    [30.0, 300.0, 1000.0]
    """
    w = float(omega_o)
    return np.array([3.0 * w, 3.0 * w * w, w * w * w])


def eso_gains_predictive(omega_o: float, h: float) -> np.ndarray:
    """Predictive discrete ESO gains: ``Phi - Lp H`` has a triple pole at beta.

    With ``beta = exp(-w_o h)`` and ``a = 1 - beta``,

        Lp = [3 a,  a^2 (5 + beta) / (2 h),  a^3 / h^2].

    Derivation: with ``w = z - 1``, ``det(z I - Phi + Lp H) = w^3 + l1 w^2 +
    (h l2 + h^2 l3 / 2) w + h^2 l3``; matching ``(w + a)^3`` gives the gains.
    ``a`` is computed as ``-expm1(-w_o h)`` (no cancellation for small ``w_o h``).

    References
    ----------
    .. [1] Miklosovic, Radke & Gao (2006), predictive ESO.
    """
    a = -math.expm1(-float(omega_o) * h)
    beta = 1.0 - a
    return np.array([3.0 * a, a * a * (5.0 + beta) / (2.0 * h), a ** 3 / (h * h)])


def eso_gains_current(omega_o: float, h: float) -> np.ndarray:
    """Current discrete ESO gains: ``(I - Lc H) Phi`` has a triple pole at beta.

    With ``beta = exp(-w_o h)``,

        Lc = [1 - beta^3,  3 (1 - beta)^2 (1 + beta) / (2 h),  (1 - beta)^3 / h^2],

    which is ``Phi^-1 Lp`` (``(I - Lc H) Phi`` is similar to ``Phi - Phi Lc H``).

    References
    ----------
    .. [1] Miklosovic, Radke & Gao (2006), current ESO.

    Examples
    --------
    >>> Lc = eso_gains_current(500.0, 5e-4)
    >>> Phi, _, H = extended_plant_zoh(5e-4)
    >>> z = np.linalg.eigvals((np.eye(3) - np.outer(Lc, H)) @ Phi)
    >>> bool(np.allclose(z, np.exp(-0.25), atol=1e-4))
    True
    """
    a = -math.expm1(-float(omega_o) * h)
    beta = 1.0 - a
    return np.array([a * (3.0 - 3.0 * a + a * a), 1.5 * a * a * (1.0 + beta) / h, a ** 3 / (h * h)])


def pd_gains_continuous(omega_c: float, xi: float = 1.0):
    """The paper's PD gains ``kp = w_c^2, kd = 2 xi w_c`` (eq. 27).

    Returns
    -------
    kp, kd : float
        [1/s^2], [1/s].

    References
    ----------
    .. [1] The paper, eqs. 26-27 (its text says the poles go to -w_o; it means -w_c).
    """
    w = float(omega_c)
    return w * w, 2.0 * float(xi) * w


def pd_gains_pole_mapped(omega_c: float, xi: float, h: float):
    """PD gains that put the sampled double-integrator loop's poles at ``exp(s h)``.

    For the ZOH double integrator ``x+ = [[1, h], [0, 1]] x + [h^2/2, h] U`` with
    ``U = kp (r - x1) - kd x2`` the characteristic polynomial is

        z^2 - (2 - kd h - kp h^2 / 2) z + (1 - kd h + kp h^2 / 2).

    Matching it to ``(z - p1)(z - p2)``, ``p_i = exp(s_i h)``, ``s_i`` the roots of
    ``s^2 + 2 xi w_c s + w_c^2``, and writing ``e_i = p_i - 1 = expm1(s_i h)``:

        kp = e1 e2 / h^2,        kd = -(e1 + e2) / h - kp h / 2.

    For xi < 1, ``e1 e2 = |e1|^2`` and ``e1 + e2 = 2 Re e1``, with ``s = -xi w_c +-
    i w_c sqrt(1 - xi^2)``; for xi >= 1 both are real. As h -> 0,
    ``kp = w_c^2 (1 - xi w_c h + O(h^2))`` and ``kd = 2 xi w_c (1 - (4 xi^2 - 1)
    w_c h / (4 xi) + O(h^2))``.

    Parameters
    ----------
    omega_c : float
        Controller bandwidth [rad/s].
    xi : float
        Damping ratio.
    h : float
        Sample period [s].

    Returns
    -------
    kp, kd : float

    References
    ----------
    .. [1] The paper, eq. 27 (the continuous pole locations being mapped).

    Examples
    --------
    >>> kp, kd = pd_gains_pole_mapped(100.0, 1.0, 5e-4)
    >>> c = [1.0, -(2 - kd * 5e-4 - kp * 5e-4**2 / 2), 1 - kd * 5e-4 + kp * 5e-4**2 / 2]
    >>> bool(np.allclose(np.roots(c), np.exp(-100.0 * 5e-4), atol=1e-7))
    True
    """
    w, xi = float(omega_c), float(xi)
    sigma = xi * w * h
    if xi < 1.0:
        theta = w * h * math.sqrt(1.0 - xi * xi)
        re_e = math.expm1(-sigma) * math.cos(theta) - 2.0 * math.sin(0.5 * theta) ** 2  # Re(exp(s h) - 1)
        im_e = math.exp(-sigma) * math.sin(theta)
        prod = re_e * re_e + im_e * im_e
        total = 2.0 * re_e
    else:
        d = w * h * math.sqrt(xi * xi - 1.0)
        e1, e2 = math.expm1(-sigma + d), math.expm1(-sigma - d)
        prod, total = e1 * e2, e1 + e2
    kp = prod / (h * h)
    kd = -total / h - 0.5 * kp * h
    return kp, kd


@dataclass(frozen=True)
class Design:
    """Everything one channel's discrete law needs, derived from :class:`LADRCParams`.

    The observer update is, for ``current`` (``current=True``),

        z(k|k) = (I - L H) (Phi z(k-1|k-1) + Gamma U(k-1)) + L y(k),

    and for ``predictive`` and ``euler``,

        z(k+1) = Phi z(k) + Gamma U(k) + L (y(k) - H z(k));

    the law is ``U = (kp r - K z) / b0`` with ``K = [kp, kd, 1]``.

    Attributes
    ----------
    Phi : (3, 3) ndarray    observer transition (ZOH model, or ``I + A h`` for Euler)
    Gamma : (3,) ndarray    observer input vector (``b0 [h^2/2, h, 0]``, or ``[0, b0 h, 0]``)
    H : (3,) ndarray        ``[1, 0, 0]``
    L : (3,) ndarray        observer gain (``Lc``, ``Lp`` or ``h L`` of eq. 22)
    current : bool          current-estimator form
    kp, kd, b0, h : float
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    H: np.ndarray
    L: np.ndarray
    current: bool
    kp: float
    kd: float
    b0: float
    h: float

    @property
    def K(self) -> np.ndarray:
        """State feedback row ``[kp, kd, 1]`` of eq. 28 (times 1/b0)."""
        return np.array([self.kp, self.kd, 1.0])


def design(params: LADRCParams) -> Design:
    """Observer matrices and gains of one channel for ``params``.

    References
    ----------
    .. [1] The paper, eqs. 21-28; Miklosovic, Radke & Gao (2006).
    """
    h, b0 = params.h, params.b0
    try:  # extreme (valid, finite) values can overflow, or underflow h*h to 0
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            if params.observer == "euler":
                Phi = np.array([[1.0, h, 0.0], [0.0, 1.0, h], [0.0, 0.0, 1.0]])
                Gamma = np.array([0.0, b0 * h, 0.0])
                H = np.array([1.0, 0.0, 0.0])
                L = h * eso_gains_continuous(params.omega_o)
            else:
                Phi, Gamma, H = extended_plant_zoh(h, b0)
                if params.observer == "current":
                    L = eso_gains_current(params.omega_o, h)
                else:
                    L = eso_gains_predictive(params.omega_o, h)
        observer_ok = all(np.isfinite(x).all() for x in (Phi, Gamma, L))
    except (ZeroDivisionError, OverflowError):
        observer_ok = False
    if not observer_ok:
        raise ParameterError("h", h, f"sample period [s]: with omega_o = {params.omega_o!r} rad/s and b0 = {b0!r} the "
                             f"discrete observer's gains are not finite doubles; use a sample period near the "
                             f"communication step (the default is 5e-4 s)")
    try:
        if params.gains == "pole-mapped":
            kp, kd = pd_gains_pole_mapped(params.omega_c, params.xi, h)
        else:
            kp, kd = pd_gains_continuous(params.omega_c, params.xi)
        gains_ok = math.isfinite(kp) and math.isfinite(kd)
    except (ZeroDivisionError, OverflowError):
        gains_ok = False
    if not gains_ok:
        raise ParameterError("omega_c", params.omega_c, f"controller bandwidth [rad/s]: with xi = {params.xi!r} and "
                             f"h = {h!r} s the control gains are not finite doubles")
    return Design(Phi, Gamma, H, L, params.observer == "current", kp, kd, b0, h)


def validate_B(B, name: str = "B", max_condition: float = 1e12) -> np.ndarray:
    """Check a 6x6 decoupling matrix ``B = J_p^-1 H_p`` (eq. 36) and return a copy.

    Parameters
    ----------
    B : (6, 6) array_like
        Leg forces [N] to channel accelerations [m/s^2, rad/s^2].
    name : str
        Parameter name used in the error.
    max_condition : float
        Largest accepted 2-norm condition number.

    Returns
    -------
    (6, 6) ndarray

    Raises
    ------
    ParameterError
        If ``B`` is not 6x6, has a NaN or infinite entry, or is singular
        (condition number above ``max_condition``).
    """
    try:
        a = np.array(B, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(name, B, "must be a 6x6 array of numbers [1/kg, 1/(kg m)]") from None
    if a.shape != (N_CHANNELS, N_CHANNELS):
        raise ParameterError(name, a.tolist(), f"must have shape (6, 6), not {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(name, a.tolist(), "every entry must be finite")
    sv = np.linalg.svd(a, compute_uv=False)
    if not sv[-1] > sv[0] / max_condition:
        cond = sv[0] / sv[-1] if sv[-1] > 0 else math.inf
        raise ParameterError(
            name, a.tolist(), f"must be invertible (condition number < {max_condition:.0e}); here it is {cond:.3g}"
        )
    return a


# --------------------------------------------------------------------------- the law
class MimoLADRC:
    """Six-channel sampled-data LADRC with decoupling ``u = B^-1 U`` (eqs. 21-38).

    Parameters
    ----------
    params : LADRCParams
    B : (6, 6) array_like
        The controller's model of ``B = J_p^-1 H_p`` (eq. 36) at the home pose,
        mapping leg forces [N] to channel accelerations [m/s^2, rad/s^2]; it must be
        invertible. It is stored with its inverse.

    Attributes
    ----------
    params : LADRCParams
    design : Design
        Matrices and gains derived from ``params`` (:func:`design`).
    B, B_inv : (6, 6) ndarray
    u : (6,) ndarray, read-only view
        Leg forces applied (clipped to +-u_max) from the last ``initialize``/``step``,
        to be held over the next sample period [N].
    u_cmd : (6,) ndarray, read-only view
        The unsaturated command ``B^-1 U`` [N].
    U : (6,) ndarray, read-only view
        Virtual control actually applied, ``B u`` (what the observer is fed).
    z : (3, 6) ndarray, read-only view
        Observer state: rows z1 (pose [m, rad]), z2 (velocity), z3 (generalised
        disturbance [m/s^2, rad/s^2]); columns are channels. For ``current`` it is
        z(k|k), for ``predictive``/``euler`` z(k|k-1): the estimate ``u`` was
        computed from.

    Notes
    -----
    Timing (``fmus/INTERFACE.md``, "Time and holds"): ``initialize(y0, r)`` sets
    ``z = [y0, 0, 0]`` per channel and computes the first force. Each
    ``step(y, r)`` folds the new measurement and the force it last applied into the
    observer, then computes and returns the next force. For ``current`` the fold
    is predict (``Phi z + Gamma U_last``) then correct with ``y``; for
    ``predictive`` and ``euler`` it is the predictor update with the previous
    measurement (stored), so the force returned by ``step(y_k)`` depends on
    measurements up to ``y_k-1`` only: one sample more delay than ``current``.

    The returned arrays are views into buffers overwritten by the next call; copy
    them to keep them. ``step`` does not validate its inputs (it runs at the
    communication rate): the caller checks for NaN and shape.

    References
    ----------
    .. [1] The paper, eqs. 21-28 (SISO law), 35-38 (MIMO decoupling).
    .. [2] Miklosovic, Radke & Gao (2006), discrete ESO.

    Examples
    --------
    >>> ctrl = MimoLADRC(LADRCParams(omega_o=500.0, omega_c=100.0), np.eye(6) / 8.0)
    >>> u0 = ctrl.initialize(np.zeros(6), np.zeros(6))
    >>> u1 = ctrl.step(np.full(6, 1e-4), np.zeros(6))
    >>> bool(np.all(u1 < 0))
    True
    """

    #: length of the list returned by :meth:`get_state`
    STATE_SIZE = 5 * N_CHANNELS + 2 * N_CHANNELS

    def __init__(self, params: LADRCParams, B):
        self._bufs = [np.zeros((6, N_CHANNELS)), np.zeros((6, N_CHANNELS))]
        # Buffer rows: 0-2 z, 3 U applied, 4 y (current: this sample; others: last), 5 r.
        self._views = [
            dict(S=S, top=S[:4], U=S[3], y=S[4], r=S[5], z_ro=S[:3].view(), U_ro=S[3].view()) for S in self._bufs
        ]
        for v in self._views:
            v["z_ro"].flags.writeable = False
            v["U_ro"].flags.writeable = False
        self._i = 0
        self._u = np.zeros(N_CHANNELS)
        self._u_cmd = np.zeros(N_CHANNELS)
        self._u_ro = self._u.view()
        self._u_ro.flags.writeable = False
        self._u_cmd_ro = self._u_cmd.view()
        self._u_cmd_ro.flags.writeable = False
        self._hi = np.empty(N_CHANNELS)
        self._lo = np.empty(N_CHANNELS)
        self._initialized = False
        self.set_B(B)
        self.set_params(params)

    # ----------------------------------------------------------------- configuration
    def set_params(self, params: LADRCParams) -> None:
        """Change the tuning; the observer state and the last outputs are kept.

        Takes effect at the next :meth:`step`. Switching between ``current`` and
        the predictor forms reinterprets ``z`` (z(k|k) versus z(k|k-1)), which is
        harmless for a bumpless change but not an exact equivalence.
        """
        if not isinstance(params, LADRCParams):
            raise TypeError(f"params must be LADRCParams, not {type(params).__name__}")
        d = design(params)
        I3 = np.eye(3)
        if d.current:
            IL = I3 - np.outer(d.L, d.H)
            Mz = np.hstack([IL @ d.Phi, (IL @ d.Gamma)[:, None], d.L[:, None]])
        else:
            Mz = np.hstack([d.Phi - np.outer(d.L, d.H), d.Gamma[:, None], d.L[:, None]])
        Kz = -d.K / d.b0
        # One product gives the new z and U_cmd: rows 0-2 act on [z; U_last; y; r]
        # (the r column is zero), row 3 is U_cmd = Kz z_new + (kp/b0) r.
        M = np.zeros((4, 6))
        M[:3, :5] = Mz
        M[3, :5] = Kz @ Mz
        M[3, 5] = d.kp / d.b0
        self._M = M
        self._current = d.current
        self._hi.fill(params.u_max)
        self._lo.fill(-params.u_max)
        self.design = d
        self.params = params

    def set_B(self, B) -> None:
        """Change the decoupling matrix (eq. 36); the observer state is kept."""
        B = validate_B(B)
        self.B = B
        self.B_inv = np.linalg.inv(B)

    # ----------------------------------------------------------------- running
    def initialize(self, y0, r):
        """Start from the measurement ``y0``: ``z = [y0, 0, 0]`` per channel.

        Parameters
        ----------
        y0 : (6,) array_like
            Initial measured pose [m, rad].
        r : (6,) array_like
            Reference pose [m, rad].

        Returns
        -------
        u : (6,) ndarray, read-only view
            The first applied force [N] (held over the first sample period).

        Raises
        ------
        ParameterError
            If ``y0`` or ``r`` is not six finite numbers.
        """
        y0 = self._vector("y0", y0)
        r = self._vector("r", r)
        self._i = 0
        v = self._views[0]
        v["S"].fill(0.0)
        v["S"][0] = y0
        v["y"][:] = y0
        v["r"][:] = r
        d = self.design
        Ucmd = (d.kp * (r - y0)) / d.b0  # z2 = z3 = 0
        self._apply(Ucmd, v)
        self._initialized = True
        return self._u_ro

    def step(self, y, r):
        """Fold ``y`` and the last applied force into the observer; return the next force.

        Parameters
        ----------
        y : (6,) array_like
            Measured pose at this sample [m, rad].
        r : (6,) array_like
            Reference pose [m, rad].

        Returns
        -------
        u : (6,) ndarray, read-only view
            Leg forces to hold over the next sample period [N], clipped to +-u_max.
        """
        if not self._initialized:
            raise RuntimeError("MimoLADRC.step called before initialize (or set_state)")
        a = self._views[self._i]
        self._i ^= 1
        b = self._views[self._i]
        a["r"][:] = r
        if self._current:  # correct with this sample; the predictor forms use the stored one
            a["y"][:] = y
        np.dot(self._M, a["S"], out=b["top"])  # new z and U_cmd in one product
        b["y"][:] = y
        self._apply(b["U"], b)  # row 3 holds U_cmd; it is overwritten with the applied U
        return self._u_ro

    def _apply(self, Ucmd, v):
        """u_cmd = B^-1 U_cmd, u = clip(u_cmd), and the applied U = B u into ``v``."""
        np.dot(self.B_inv, Ucmd, out=self._u_cmd)
        np.minimum(self._u_cmd, self._hi, out=self._u)
        np.maximum(self._u, self._lo, out=self._u)
        np.dot(self.B, self._u, out=v["U"])

    @staticmethod
    def _vector(name, x) -> np.ndarray:
        try:
            a = np.array(x, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(name, x, "must be six finite numbers") from None
        if a.shape != (N_CHANNELS,) or not np.all(np.isfinite(a)):
            raise ParameterError(name, a.tolist() if a.ndim else x, "must be six finite numbers")
        return a

    # ----------------------------------------------------------------- outputs
    @property
    def u(self) -> np.ndarray:
        """Applied leg forces, clipped to +-u_max [N] (read-only view)."""
        return self._u_ro

    @property
    def u_cmd(self) -> np.ndarray:
        """Unsaturated leg-force command ``B^-1 U_cmd`` [N] (read-only view)."""
        return self._u_cmd_ro

    @property
    def U(self) -> np.ndarray:
        """Virtual control of the applied force, ``B u``: the observer's input (read-only view)."""
        return self._views[self._i]["U_ro"]

    @property
    def z(self) -> np.ndarray:
        """Observer state (3, 6): rows z1, z2, z3, columns channels (read-only view)."""
        return self._views[self._i]["z_ro"]

    # ----------------------------------------------------------------- state
    def get_state(self) -> list:
        """The dynamic state as a flat list of :data:`STATE_SIZE` floats.

        Layout: z (3 x 6, row-major: z1 of channels 1-6, then z2, z3), the applied
        virtual control U (6), the last measurement y (6), the unsaturated command
        u_cmd (6), the applied force u (6). Parameters and B are not included.
        Python floats are IEEE doubles, so :meth:`set_state` restores bit-exactly.
        """
        S = self._views[self._i]["S"]
        return S[:5].ravel().tolist() + self._u_cmd.tolist() + self._u.tolist()

    def set_state(self, state) -> None:
        """Restore a state from :meth:`get_state` (bit-exact).

        Raises
        ------
        ParameterError
            If ``state`` is not :data:`STATE_SIZE` numbers.
        """
        a = np.array(state, dtype=float)
        if a.shape != (self.STATE_SIZE,):
            raise ParameterError("state", f"<{a.size} values>", f"must be a list of {self.STATE_SIZE} floats from get_state()")
        S = self._views[self._i]["S"]
        S[:5] = a[:30].reshape(5, N_CHANNELS)
        self._u_cmd[:] = a[30:36]
        self._u[:] = a[36:42]
        self._initialized = True
