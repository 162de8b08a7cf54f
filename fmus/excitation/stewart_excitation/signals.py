"""Deterministic excitation signals: no signal, sine, rectangular pulse, sweep.

Each signal is a frozen dataclass validated on construction; ``evaluate(t)``
returns the exact displacement ``p``, velocity ``v = dp/dt`` and acceleration
``a = d2p/dt2``, ``derivatives(t)`` also the jerk ``j`` and the snap ``s`` (see
:class:`~stewart_excitation.base.Signal`). All signals are zero before their
``start`` time and switch on right-continuously (at ``start`` they already have
their new value; see :data:`~stewart_excitation.base.TIME_TOL` for the 1 ns
tolerance at switching times).

References
----------
.. [1] The paper in ``shared/paper``: Fig. 7 (sine, 1e-4 m at 60.6 rad/s) and Fig. 8
   (pulse, 1e-3 m, 1 ms wide, at t = 0.1 s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Tuple

import numpy as np

from .base import TIME_TOL, Signal, choice, finite_coefficients, nonnegative, positive, real, setattrs
from .errors import ParameterError

__all__ = ["NoSignal", "Sine", "Pulse", "Sweep", "smoothstep", "SWEEP_LAWS"]

SWEEP_LAWS = ("log", "linear")
_ZERO5 = (0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class NoSignal(Signal):
    """No excitation: the signal and all its derivatives are 0 at all times.

    Examples
    --------
    >>> NoSignal().evaluate(1.0)
    (0.0, 0.0, 0.0)
    """

    def _scalar(self, t):
        return _ZERO5

    def _array(self, t):
        return tuple(np.zeros_like(t) for _ in range(5))


@dataclass(frozen=True)
class Sine(Signal):
    """A sine switched on at ``start``.

    ``p(t) = A sin(w (t - start) + phase)`` for ``t >= start``, 0 before; the
    derivatives are the sine's: ``v = A w cos(.)``, ``a = -A w^2 sin(.)``,
    ``j = -A w^3 cos(.)``, ``s = A w^4 sin(.)``.

    The start is **not smooth** in general. At ``t = start`` the outputs are the
    sine's own values (right-continuous): ``p = A sin(phase)``,
    ``v = A w cos(phase)``, ``a = -A w^2 sin(phase)``; before it they are 0. With
    ``phase = 0`` the displacement is continuous but the velocity jumps from 0 to
    ``A w`` (a velocity step: the base is set moving impulsively); with
    ``phase = pi/2`` (a cosine) the velocity is continuous and the displacement
    jumps by ``A``. No phase makes both continuous. The transient this starts in a
    plant decays with the plant's damping; a steady-state measurement discards it.

    Parameters
    ----------
    amplitude : float
        ``A`` [m or rad, the unit of the excited pose component]; any sign.
    frequency : float
        ``w`` [rad/s], >= 0.
    phase : float
        Phase at the start [rad]. Default 0.
    start : float
        Switch-on time [s]. Default 0.

    Examples
    --------
    >>> s = Sine(amplitude=1e-4, frequency=60.6)   # the paper's Fig. 7 excitation
    >>> p, v, a = s.evaluate(0.0)                  # phase 0: velocity jump at start
    >>> p, round(v, 9)
    (0.0, 0.00606)
    """

    amplitude: float
    frequency: float
    phase: float = 0.0
    start: float = 0.0
    _c: Tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        A = real("amplitude", self.amplitude)
        w = nonnegative("frequency", self.frequency)
        c = finite_coefficients("frequency", self.frequency, lambda: (A, A * w, -A * w**2, -A * w**3, A * w**4),
                                f"is too large for amplitude {A!r}: the snap A w^4 must be a finite double")
        setattrs(self, amplitude=A, frequency=w, phase=real("phase", self.phase), start=real("start", self.start),
                 _c=c)

    @property
    def breakpoints(self):
        return (self.start,)

    def _scalar(self, t):
        tau = t - self.start
        if tau < -TIME_TOL:
            return _ZERO5
        ph = self.frequency * tau + self.phase
        s, c = math.sin(ph), math.cos(ph)
        c0, c1, c2, c3, c4 = self._c
        return c0 * s, c1 * c, c2 * s, c3 * c, c4 * s

    def _array(self, t):
        tau = t - self.start
        on = tau >= -TIME_TOL
        ph = self.frequency * tau + self.phase
        s = np.where(on, np.sin(ph), 0.0)
        c = np.where(on, np.cos(ph), 0.0)
        c0, c1, c2, c3, c4 = self._c
        return c0 * s, c1 * c, c2 * s, c3 * c, c4 * s


def smoothstep(s):
    """Ninth-order smoothstep ``S(s)`` and its first four derivatives.

    ``S(s) = 126 s^5 - 420 s^6 + 540 s^7 - 315 s^8 + 70 s^9`` is the lowest-order
    polynomial with ``S(0) = 0``, ``S(1) = 1`` and its first four derivatives zero
    at both ends: a ramp built from it joins two constant levels with continuous
    displacement, velocity, acceleration, jerk and snap (C4); the fifth derivative
    jumps. With ``u = s (1 - s)`` and ``r = 1 - 2 s``::

        S'    = 630 u^4
        S''   = 2520 u^3 r
        S'''  = 2520 u^2 (3 - 14 u)
        S'''' = 15120 u r (1 - 7 u)

    ``S(1/2) = 1/2``; the peaks are ``max S' = 2.461`` (at 1/2),
    ``max |S''| = 9.372``, ``max |S'''| = 78.75``, ``max |S''''| = 622.5``.

    Parameters
    ----------
    s : float or ndarray
        Normalised time in ``[0, 1]``.

    Returns
    -------
    S, dS, d2S, d3S, d4S : float or ndarray
    """
    u = s * (1.0 - s)
    r = 1.0 - 2.0 * s
    u2 = u * u
    # S(s) = 1 - S(1 - s): evaluate the small end, for accuracy and exact symmetry
    if isinstance(s, float):
        S = _smoothstep0(s) if s <= 0.5 else 1.0 - _smoothstep0(1.0 - s)
    else:
        S = np.where(s <= 0.5, _smoothstep0(s), 1.0 - _smoothstep0(1.0 - s))
    return S, 630.0 * u2 * u2, 2520.0 * u2 * u * r, 2520.0 * u2 * (3.0 - 14.0 * u), 15120.0 * u * r * (1.0 - 7.0 * u)


def _smoothstep0(s):
    s2 = s * s
    return s2 * s2 * s * (126.0 + s * (-420.0 + s * (540.0 + s * (-315.0 + 70.0 * s))))


@dataclass(frozen=True)
class Pulse(Signal):
    """A rectangular displacement pulse, with ideal or smooth (C4) edges.

    **Ideal** (``edge = 0``): ``p = A`` for ``start <= t < start + width``, else 0,
    and every derivative reported as 0 at all times. An ideal step has an infinite
    velocity (a Dirac impulse of weight ``A``) and acceleration (a doublet), which
    no sampled signal can carry; the outputs report the derivatives *almost
    everywhere*, 0. The consequence for a plant fed by this signal: it sees the
    base jump in position between two communication points and no base velocity,
    so the impulse the jump would deliver through rate-dependent forces (leg
    dampers, ``c A`` per edge; leg inertia) is absent. Results then depend on this
    edge model and on the communication step; this is what the paper's Fig. 8
    pulse (1e-3 m, 1 ms wide at t = 0.1 s) leaves open.

    **Smooth** (``edge > 0``): each edge is a ramp of duration ``edge`` shaped by
    the ninth-order :func:`smoothstep`, with exact derivatives up to the snap, all
    continuous (C4; C2 would leave the jerk and snap outputs jumping at the four
    corners, which the plant's fourth-order hold would then integrate across):

    - rise on ``[start, start + edge]``: ``p = A S((t - start)/edge)``,
    - plateau ``p = A`` on ``[start + edge, start + width]``,
    - fall on ``[start + width, start + width + edge]``: ``p = A (1 - S(...))``.

    Nothing happens before ``start``. The half-amplitude points are at
    ``start + edge/2`` and ``start + width + edge/2``, so ``width`` is the full
    width at half maximum and the area ``A width`` is that of the ideal pulse, for
    any ``edge``; the pulse's centroid is ``edge/2`` later than the ideal one's.
    Peak velocity ``2.461 A/edge``, peak acceleration ``9.372 A/edge^2``.

    A smooth edge only reaches a sampled-data plant if it spans several
    communication steps ``h``: the plant sees the signal at ``t_k`` only, and an
    edge shorter than ``h`` is seen as a step (or missed in its derivatives).

    Parameters
    ----------
    amplitude : float
        Pulse height ``A`` [m or rad]; any sign.
    width : float
        Duration [s], > 0 (between the half-amplitude points when ``edge > 0``).
    start : float
        Time the pulse begins to rise [s].
    edge : float
        Duration of each edge ramp [s], ``0 <= edge <= width``. Default 0 (ideal).

    Examples
    --------
    >>> ideal = Pulse(amplitude=1e-3, width=1e-3, start=0.1)        # Fig. 8 as stated
    >>> ideal.evaluate(0.1005)
    (0.001, 0.0, 0.0)
    >>> smooth = Pulse(amplitude=1e-3, width=1e-3, start=0.1, edge=2e-4)
    >>> p, v, a = smooth.evaluate(0.1001)                             # mid-rise
    >>> round(p, 12), round(v, 6)
    (0.0005, 12.304688)
    """

    amplitude: float
    width: float
    start: float
    edge: float = 0.0
    _k: Tuple[float, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        A = real("amplitude", self.amplitude)
        w = positive("width", self.width)
        e = nonnegative("edge", self.edge)
        if e > w:
            raise ParameterError("edge", self.edge, f"must be <= the pulse width ({w!r} s)")
        k = (finite_coefficients("edge", self.edge, lambda: (A, A / e, A / e**2, A / e**3, A / e**4),
                                 f"is too short for amplitude {A!r}: the snap A / edge^4 must be a finite double "
                                 "(0 for an ideal pulse)")
             if e > 0.0 else (A, 0.0, 0.0, 0.0, 0.0))
        setattrs(self, amplitude=A, width=w, edge=e, start=real("start", self.start), _k=k)

    @property
    def area(self) -> float:
        """Integral of the displacement over time, ``A width`` [m.s or rad.s]."""
        return self.amplitude * self.width

    @property
    def breakpoints(self):
        s, w, e = self.start, self.width, self.edge
        return (s, s + w) if e == 0.0 else (s, s + e, s + w, s + w + e)

    def _scalar(self, t):
        tau = t - self.start
        A, w, e = self.amplitude, self.width, self.edge
        if e == 0.0:
            return ((A if -TIME_TOL <= tau < w - TIME_TOL else 0.0), 0.0, 0.0, 0.0, 0.0)
        if tau <= 0.0 or tau >= w + e:
            return _ZERO5
        if e <= tau <= w:
            return A, 0.0, 0.0, 0.0, 0.0
        k0, k1, k2, k3, k4 = self._k
        if tau < e:
            S, S1, S2, S3, S4 = smoothstep(tau / e)
            return k0 * S, k1 * S1, k2 * S2, k3 * S3, k4 * S4
        S, S1, S2, S3, S4 = smoothstep((tau - w) / e)
        return k0 * (1.0 - S), -k1 * S1, -k2 * S2, -k3 * S3, -k4 * S4

    def _array(self, t):
        tau = t - self.start
        A, w, e = self.amplitude, self.width, self.edge
        out = [np.zeros_like(tau) for _ in range(5)]
        if e == 0.0:
            out[0][(tau >= -TIME_TOL) & (tau < w - TIME_TOL)] = A
            return tuple(out)
        out[0][(tau >= e) & (tau <= w)] = A
        rise = (tau > 0.0) & (tau < e)
        fall = (tau > w) & (tau < w + e)
        for mask, offset, sign in ((rise, 0.0, 1.0), (fall, w, -1.0)):
            S = smoothstep((tau[mask] - offset) / e)
            out[0][mask] = self._k[0] * (S[0] if sign > 0 else 1.0 - S[0])
            for n in range(1, 5):
                out[n][mask] = sign * self._k[n] * S[n]
        return tuple(out)


@dataclass(frozen=True)
class Sweep(Signal):
    """A swept sine (chirp) from ``w_start`` to ``w_stop`` in ``duration`` seconds.

    ``p(t) = A sin(Phi(tau))``, ``tau = t - start``, for ``0 <= tau < duration``,
    else 0, with ``Phi(0) = 0`` and the instantaneous frequency ``Phi'(tau)``:

    - ``law="log"`` (exponential): ``Phi' = w1 exp(k tau)``, ``k = ln(w2/w1)/T``,
      ``Phi = w1 (exp(k tau) - 1)/k`` (``w1 tau`` if ``w1 = w2``), and
      ``Phi^(n) = k^(n-1) Phi'``; equal time per decade.
    - ``law="linear"``: ``Phi' = w1 + c tau``, ``c = (w2 - w1)/T``,
      ``Phi = w1 tau + c tau^2/2``, ``Phi'' = c``, higher derivatives 0.

    The derivatives are exact (chain rule, ``P_n`` the n-th derivative of ``Phi``,
    ``sin`` and ``cos`` of ``Phi``)::

        v = A P1 cos
        a = A (P2 cos - P1^2 sin)
        j = A ((P3 - P1^3) cos - 3 P1 P2 sin)
        s = A ((P4 - 6 P1^2 P2) cos + (P1^4 - 4 P1 P3 - 3 P2^2) sin)

    As for :class:`Sine`, the start is a velocity jump (``p = 0``, ``v = A w1``),
    and the sweep ends abruptly at ``start + duration`` (the outputs drop to 0
    there, right-continuously). Downward sweeps (``w_stop < w_start``) are allowed.

    Parameters
    ----------
    amplitude : float
        ``A`` [m or rad]; any sign.
    w_start, w_stop : float
        Instantaneous frequency at the start and at the end [rad/s]; > 0 for
        ``law="log"``, >= 0 for ``law="linear"``.
    duration : float
        ``T`` [s], > 0.
    law : {"log", "linear"}
        How the frequency moves. Default ``"log"``.
    start : float
        Start time [s]. Default 0.

    Examples
    --------
    >>> s = Sweep(amplitude=1e-4, w_start=10.0, w_stop=1000.0, duration=10.0)
    >>> round(float(s.instantaneous_frequency(5.0)), 9)   # log law: geometric mean at mid-time
    100.0
    """

    amplitude: float
    w_start: float
    w_stop: float
    duration: float
    law: str = "log"
    start: float = 0.0
    _k: float = field(init=False, repr=False, compare=False)
    _c: float = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        law = choice("law", self.law, SWEEP_LAWS)
        check = positive if law == "log" else nonnegative
        w1, w2 = check("w_start", self.w_start), check("w_stop", self.w_stop)
        T = positive("duration", self.duration)
        setattrs(self, amplitude=real("amplitude", self.amplitude), w_start=w1, w_stop=w2, duration=T,
                 start=real("start", self.start),
                 _k=math.log(w2 / w1) / T if law == "log" else 0.0,
                 _c=(w2 - w1) / T if law == "linear" else 0.0)

    @property
    def breakpoints(self):
        return (self.start, self.start + self.duration)

    def phase(self, t):
        """Phase ``Phi`` [rad] at time(s) ``t`` (the formula, also outside the sweep)."""
        return self._phase(np.asarray(t, dtype=float) - self.start)[0]

    def instantaneous_frequency(self, t):
        """``Phi'`` [rad/s] at time(s) ``t`` (the formula, also outside the sweep)."""
        return self._phase(np.asarray(t, dtype=float) - self.start)[1]

    def _phase(self, tau, exp=np.exp, expm1=np.expm1):
        """``Phi`` and its first four derivatives at ``tau``."""
        w1 = self.w_start
        if self.law == "linear":
            c = self._c
            return w1 * tau + 0.5 * c * tau * tau, w1 + c * tau, c, 0.0, 0.0
        k = self._k
        if k == 0.0:
            return w1 * tau, w1 + 0.0 * tau, 0.0, 0.0, 0.0
        P1 = w1 * exp(k * tau)
        return w1 * expm1(k * tau) / k, P1, k * P1, k * k * P1, k * k * k * P1

    @staticmethod
    def _chain(A, P, s, c):
        """``A sin(Phi)`` and its first four derivatives from ``P = (Phi, Phi', ...)``."""
        _, P1, P2, P3, P4 = P
        P1s = P1 * P1
        return (A * s,
                A * P1 * c,
                A * (P2 * c - P1s * s),
                A * ((P3 - P1s * P1) * c - 3.0 * P1 * P2 * s),
                A * ((P4 - 6.0 * P1s * P2) * c + (P1s * P1s - 4.0 * P1 * P3 - 3.0 * P2 * P2) * s))

    def _scalar(self, t):
        tau = t - self.start
        if tau < -TIME_TOL or tau >= self.duration - TIME_TOL:
            return _ZERO5
        P = self._phase(tau, math.exp, math.expm1)
        return self._chain(self.amplitude, P, math.sin(P[0]), math.cos(P[0]))

    def _array(self, t):
        tau = t - self.start
        on = (tau >= -TIME_TOL) & (tau < self.duration - TIME_TOL)
        tau = np.clip(tau, -TIME_TOL, self.duration)  # no overflow outside the sweep
        P = self._phase(tau)
        out = self._chain(self.amplitude, P, np.sin(P[0]), np.cos(P[0]))
        return tuple(np.where(on, x, 0.0) for x in out)
