"""Deterministic excitation signals: no signal, sine, rectangular pulse, sweep.

Each signal is a frozen dataclass validated on construction; ``evaluate(t)``
returns the exact displacement ``p``, velocity ``v = dp/dt`` and acceleration
``a = d2p/dt2`` (see :class:`~stewart_excitation.base.Signal`). All signals are zero
before their ``start`` time and switch on right-continuously (at ``start`` they
already have their new value; see :data:`~stewart_excitation.base.TIME_TOL` for
the 1 ns tolerance at switching times).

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

from .base import TIME_TOL, Signal, choice, nonnegative, positive, real, setattrs
from .errors import ParameterError

__all__ = ["NoSignal", "Sine", "Pulse", "Sweep", "smoothstep"]

SWEEP_LAWS = ("log", "linear")


@dataclass(frozen=True)
class NoSignal(Signal):
    """No excitation: ``p = v = a = 0`` at all times.

    Examples
    --------
    >>> NoSignal().evaluate(1.0)
    (0.0, 0.0, 0.0)
    """

    def _scalar(self, t):
        return 0.0, 0.0, 0.0

    def _array(self, t):
        z = np.zeros_like(t)
        return z, z.copy(), z.copy()


@dataclass(frozen=True)
class Sine(Signal):
    """A sine switched on at ``start``.

    ``p(t) = A sin(w (t - start) + phase)`` for ``t >= start``, 0 before.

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
    _Aw: float = field(init=False, repr=False, compare=False)
    _Aw2: float = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        A = real("amplitude", self.amplitude)
        w = nonnegative("frequency", self.frequency)
        setattrs(self, amplitude=A, frequency=w, phase=real("phase", self.phase), start=real("start", self.start),
                 _Aw=A * w, _Aw2=A * w * w)

    @property
    def breakpoints(self):
        return (self.start,)

    def _scalar(self, t):
        tau = t - self.start
        if tau < -TIME_TOL:
            return 0.0, 0.0, 0.0
        ph = self.frequency * tau + self.phase
        s = math.sin(ph)
        return self.amplitude * s, self._Aw * math.cos(ph), -self._Aw2 * s

    def _array(self, t):
        tau = t - self.start
        on = tau >= -TIME_TOL
        ph = self.frequency * tau + self.phase
        s = np.sin(ph)
        c = np.cos(ph)
        return (np.where(on, self.amplitude * s, 0.0), np.where(on, self._Aw * c, 0.0), np.where(on, -self._Aw2 * s, 0.0))


def smoothstep(s):
    """Quintic smoothstep ``S(s) = 10 s^3 - 15 s^4 + 6 s^5`` and its derivatives.

    ``S(0) = 0``, ``S(1) = 1``, and ``S'`` and ``S''`` vanish at both ends, so a
    ramp built from it joins constant levels with continuous displacement, velocity
    and acceleration (C2); the third derivative (jerk) jumps by ``60`` at the ends.

    Parameters
    ----------
    s : float or ndarray
        Normalised time in ``[0, 1]``.

    Returns
    -------
    S, dS, d2S : float or ndarray
        ``S(s)``, ``S'(s) = 30 s^2 (1 - s)^2``, ``S''(s) = 60 s (1 - s)(1 - 2 s)``.
    """
    s2 = s * s
    u = 1.0 - s
    return s2 * s * (10.0 - 15.0 * s + 6.0 * s2), 30.0 * s2 * u * u, 60.0 * s * u * (1.0 - 2.0 * s)


@dataclass(frozen=True)
class Pulse(Signal):
    """A rectangular displacement pulse, with ideal or smooth (C2) edges.

    **Ideal** (``edge = 0``): ``p = A`` for ``start <= t < start + width``, else 0,
    and ``v = a = 0`` at all times. An ideal step has an infinite velocity (a Dirac
    impulse of weight ``A``) and acceleration (a doublet), which no sampled signal
    can carry; the outputs report the derivative *almost everywhere*, 0. The
    consequence for a plant fed by this signal: it sees the base jump in position
    between two communication points and no base velocity, so the impulse the
    jump would deliver through rate-dependent forces (leg dampers ``c A`` per edge,
    leg inertia) is absent. Results then depend on this edge model and on the
    communication step; this is what the paper's Fig. 8 pulse (1e-3 m, 1 ms wide at
    t = 0.1 s) leaves open.

    **Smooth** (``edge > 0``): each edge is a quintic smoothstep ramp of duration
    ``edge`` (:func:`smoothstep`), with exact velocity and acceleration:

    - rise on ``[start, start + edge]``: ``p = A S((t - start)/edge)``,
    - plateau ``p = A`` on ``[start + edge, start + width]``,
    - fall on ``[start + width, start + width + edge]``: ``p = A (1 - S(...))``.

    Nothing happens before ``start``. The half-amplitude points are at
    ``start + edge/2`` and ``start + width + edge/2``, so ``width`` is the full
    width at half maximum and the area ``A width`` is that of the ideal pulse, for
    any ``edge``; the pulse's centroid is ``edge/2`` later than the ideal one's.
    Peak velocity ``1.875 A/edge``, peak acceleration ``5.774 A/edge^2``.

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
    >>> round(p, 12), round(v, 9)
    (0.0005, 9.375)
    """

    amplitude: float
    width: float
    start: float
    edge: float = 0.0

    def __post_init__(self):
        A = real("amplitude", self.amplitude)
        w = positive("width", self.width)
        e = nonnegative("edge", self.edge)
        if e > w:
            raise ParameterError("edge", self.edge, f"must be <= the pulse width ({w!r} s)")
        setattrs(self, amplitude=A, width=w, edge=e, start=real("start", self.start))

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
            return (A if -TIME_TOL <= tau < w - TIME_TOL else 0.0), 0.0, 0.0
        if tau <= 0.0 or tau >= w + e:
            return 0.0, 0.0, 0.0
        if tau < e:
            S, dS, d2S = smoothstep(tau / e)
            return A * S, A * dS / e, A * d2S / (e * e)
        if tau <= w:
            return A, 0.0, 0.0
        S, dS, d2S = smoothstep((tau - w) / e)
        return A * (1.0 - S), -A * dS / e, -A * d2S / (e * e)

    def _array(self, t):
        tau = t - self.start
        A, w, e = self.amplitude, self.width, self.edge
        p = np.zeros_like(tau)
        v = np.zeros_like(tau)
        a = np.zeros_like(tau)
        if e == 0.0:
            p[(tau >= -TIME_TOL) & (tau < w - TIME_TOL)] = A
            return p, v, a
        rise = (tau > 0.0) & (tau < e)
        flat = (tau >= e) & (tau <= w)
        fall = (tau > w) & (tau < w + e)
        S, dS, d2S = smoothstep(tau[rise] / e)
        p[rise], v[rise], a[rise] = A * S, A * dS / e, A * d2S / (e * e)
        p[flat] = A
        S, dS, d2S = smoothstep((tau[fall] - w) / e)
        p[fall], v[fall], a[fall] = A * (1.0 - S), -A * dS / e, -A * d2S / (e * e)
        return p, v, a


@dataclass(frozen=True)
class Sweep(Signal):
    """A swept sine (chirp) from ``w_start`` to ``w_stop`` in ``duration`` seconds.

    ``p(t) = A sin(Phi(tau))``, ``tau = t - start``, for ``0 <= tau < duration``,
    else 0, with ``Phi(0) = 0`` and the instantaneous frequency ``Phi'(tau)``:

    - ``law="log"`` (exponential): ``Phi' = w1 exp(k tau)``, ``k = ln(w2/w1)/T``,
      ``Phi = w1 (exp(k tau) - 1)/k`` (``w1 tau`` if ``w1 = w2``); equal time per
      decade.
    - ``law="linear"``: ``Phi' = w1 + c tau``, ``c = (w2 - w1)/T``,
      ``Phi = w1 tau + c tau^2/2``.

    The derivatives are exact: ``v = A Phi' cos(Phi)``,
    ``a = A (Phi'' cos(Phi) - Phi'^2 sin(Phi))``. As for :class:`Sine`, the start
    is a velocity jump (``p = 0``, ``v = A w1``), and the sweep ends abruptly at
    ``start + duration`` (the outputs drop to 0 there, right-continuously).
    Downward sweeps (``w_stop < w_start``) are allowed.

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
        return self._phase(np.asarray(t, dtype=float) - self.start)

    def instantaneous_frequency(self, t):
        """``Phi'`` [rad/s] at time(s) ``t`` (the formula, also outside the sweep)."""
        return self._frequency(np.asarray(t, dtype=float) - self.start)

    def _phase(self, tau):
        if self.law == "linear":
            return self.w_start * tau + 0.5 * self._c * tau * tau
        if self._k == 0.0:
            return self.w_start * tau
        return self.w_start * np.expm1(self._k * tau) / self._k

    def _frequency(self, tau):
        if self.law == "linear":
            return self.w_start + self._c * tau
        return self.w_start * np.exp(self._k * tau)

    def _scalar(self, t):
        tau = t - self.start
        if tau < -TIME_TOL or tau >= self.duration - TIME_TOL:
            return 0.0, 0.0, 0.0
        w1, k = self.w_start, self._k
        if self.law == "linear":
            c = self._c
            ph, dph, d2ph = w1 * tau + 0.5 * c * tau * tau, w1 + c * tau, c
        elif k == 0.0:
            ph, dph, d2ph = w1 * tau, w1, 0.0
        else:
            ekt = math.exp(k * tau)
            ph, dph = w1 * math.expm1(k * tau) / k, w1 * ekt
            d2ph = k * dph
        s, c_ = math.sin(ph), math.cos(ph)
        A = self.amplitude
        return A * s, A * dph * c_, A * (d2ph * c_ - dph * dph * s)

    def _array(self, t):
        tau = t - self.start
        on = (tau >= -TIME_TOL) & (tau < self.duration - TIME_TOL)
        tau = np.clip(tau, -TIME_TOL, self.duration)  # no overflow outside the sweep
        ph = self._phase(tau)
        dph = self._frequency(tau)
        d2ph = self._c if self.law == "linear" else self._k * dph
        s, c = np.sin(ph), np.cos(ph)
        A = self.amplitude
        return (np.where(on, A * s, 0.0), np.where(on, A * dph * c, 0.0),
                np.where(on, A * (d2ph * c - dph * dph * s), 0.0))
