"""Seeded random-phase multisine: a broadband, periodic excitation for H1 estimation.

The signal is a sum of ``n`` sinusoids of equal amplitude and random phases at
frequencies that are integer multiples (harmonics) of one fundamental ``w0``:

    p(t) = a sum_j sin(w_j tau + phi_j),   w_j = m_j w0,   tau = t - start,

with ``a = rms sqrt(2/n)``, ``m_j`` distinct integers, ``phi_j`` uniform on
``[0, 2 pi)`` drawn from ``numpy.random.default_rng(seed)``. Its derivatives are
the exact sums ``v = a sum w_j cos(.)``, ``a = -a sum w_j^2 sin(.)``,
``j = -a sum w_j^3 cos(.)``, ``s = a sum w_j^4 sin(.)``.

Why this shape (see Pintelon & Schoukens [1] on periodic excitations):

- **Periodic** with period ``T = 2 pi / w0``: over any whole number of periods
  every line falls exactly on a DFT bin of the record, so an H1 estimate
  ``Syx/Sxx`` from whole periods (after the transient) has no leakage and no
  window is needed; the RMS is exact over one period.
- **Deterministic amplitude spectrum**: the energy is only at the ``n`` lines, all
  of equal amplitude, inside ``[w_min, w_max]``; no frequency in the band is left
  with a random near-zero excitation (as it is for filtered noise), so ``Sxx``
  is never small at a line and H1 is well conditioned there. Between lines
  there is no excitation: estimate the response at the lines only.
- **Random phases** keep the crest factor moderate (about 4 for 100 lines,
  against ``sqrt(2 n)`` for equal cosine phases) and make different seeds independent
  realisations, for averaging over realisations or checking nonlinearity.
- ``spacing="log"``: lines about equally spaced on a log axis (equal number per
  decade, power per decade constant), as suits a Bode or transmissibility plot
  over decades; ``spacing="linear"``: equally spaced (flat power per rad/s).

References
----------
.. [1] R. Pintelon and J. Schoukens, *System Identification: A Frequency Domain
   Approach*, 2nd ed., Wiley-IEEE Press, 2012.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .base import TIME_TOL, Signal, choice, finite_coefficients, integer, nonnegative, positive, real, setattrs
from .errors import ParameterError

__all__ = ["RandomMultisine", "SPACINGS"]

SPACINGS = ("log", "linear")
_SLACK = 1e-9  # relative slack when placing band edges on the harmonic grid
#: most lines a multisine may have: every evaluation costs two sines per line (at 2 kHz, 1e5 lines
#: take about a millisecond per step), and the tables hold 7 doubles per line
MAX_LINES = 100_000
#: highest harmonic index: above 2**53 consecutive harmonics are no longer distinct doubles
MAX_HARMONIC = 2.0 ** 53


@dataclass(frozen=True)
class RandomMultisine(Signal):
    """Seeded random-phase multisine over ``[w_min, w_max]`` (see the module docstring).

    Parameters
    ----------
    rms : float
        Root-mean-square value of ``p`` over a period [m or rad], >= 0.
    w_min, w_max : float
        Band [rad/s], ``0 < w_min <= w_max``. Every line lies inside it.
    n_lines : int
        Number of sinusoids ``n``, ``1 <= n <= MAX_LINES`` (100,000; ``w_min = w_max``
        needs ``n = 1``).
    seed : int
        Seed of the phases, ``0 <= seed <= 2**31 - 1``; the same seed gives the same
        signal (with the same numpy random stream, ``PCG64``).
    spacing : {"log", "linear"}
        Target placement of the lines (then rounded to harmonics of ``w0``).
        Default ``"log"``.
    period : float or None
        Period ``T`` [s], which fixes ``w0 = 2 pi / T`` and hence the frequency
        resolution; there must be at least ``n`` harmonics of ``w0`` in the band.
        ``None`` (default): the longest fundamental that still keeps the ``n``
        target lines on distinct harmonics, ``w0 = w_min / m`` with ``m`` the
        smallest integer >= ``1/(r - 1)`` for log spacing with ratio
        ``r = (w_max/w_min)^(1/(n-1))``, or >= ``w_min / dw`` for linear spacing
        ``dw = (w_max - w_min)/(n - 1)``; ``w_min`` is then a line.
    start : float
        Switch-on time [s]; 0 before, the periodic signal from then on (not
        smooth: ``p(start) = a sum sin(phi_j)``). Default 0.

    Attributes
    ----------
    fundamental : float
        ``w0`` [rad/s].
    fundamental_period : float
        ``T = 2 pi / w0`` [s]: the given ``period``, or the automatic one.
    harmonics : ndarray of int
        ``m_j``, increasing.
    frequencies : ndarray
        Line frequencies ``w_j = m_j w0`` [rad/s].
    phases : ndarray
        ``phi_j`` [rad].
    line_amplitude : float
        ``a = rms sqrt(2/n)``.

    Examples
    --------
    >>> x = RandomMultisine(rms=1e-4, w_min=10.0, w_max=1000.0, n_lines=50, seed=1)
    >>> x.harmonics[:3], round(x.fundamental_period, 3)
    (array([11, 12, 13]), 6.912)
    >>> bool(x.frequencies[0] == 10.0) and bool(x.frequencies[-1] <= 1000.0)
    True
    """

    rms: float
    w_min: float
    w_max: float
    n_lines: int
    seed: int
    spacing: str = "log"
    period: Optional[float] = None
    start: float = 0.0
    fundamental: float = field(init=False, compare=False)
    fundamental_period: float = field(init=False, compare=False)
    harmonics: np.ndarray = field(init=False, repr=False, compare=False)
    frequencies: np.ndarray = field(init=False, repr=False, compare=False)
    phases: np.ndarray = field(init=False, repr=False, compare=False)
    line_amplitude: float = field(init=False, repr=False, compare=False)
    _K: np.ndarray = field(init=False, repr=False, compare=False)
    _w2: np.ndarray = field(init=False, repr=False, compare=False)
    _phi2: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        rms = nonnegative("rms", self.rms)
        w_min = positive("w_min", self.w_min)
        w_max = real("w_max", self.w_max)
        if not w_max >= w_min:
            raise ParameterError("w_max", self.w_max, f"must be finite and >= w_min ({w_min!r} rad/s)")
        n = integer("n_lines", self.n_lines, 1, MAX_LINES)
        if w_max == w_min and n != 1:
            raise ParameterError("n_lines", self.n_lines, "must be 1 when w_min = w_max")
        seed = integer("seed", self.seed, 0, 2**31 - 1)
        spacing = choice("spacing", self.spacing, SPACINGS)
        period = None if self.period is None else positive("period", self.period)
        start = real("start", self.start)

        targets = np.geomspace(w_min, w_max, n) if spacing == "log" else np.linspace(w_min, w_max, n)
        if period is None:
            if n == 1:
                m = 1
            else:
                # the largest w0 = w_min / m whose harmonics keep the n targets apart
                gap = ((w_max / w_min) ** (1.0 / (n - 1)) - 1.0 if spacing == "log"
                       else (w_max - w_min) / (n - 1) / w_min)
                if not gap * MAX_HARMONIC > 1.0:
                    raise ParameterError("n_lines", self.n_lines,
                                         f"{n} lines in [{w_min!r}, {w_max!r}] rad/s are closer than a double "
                                         "resolves; widen the band or lower n_lines")
                m = max(1, math.ceil(1.0 / gap - _SLACK))
            w0 = w_min / m
        else:
            w0 = 2.0 * math.pi / period
        if not w_max / w0 <= MAX_HARMONIC:  # also catches w0 so small that the ratio overflows
            raise ParameterError("period", self.period,
                                 f"must be <= {2.0 * math.pi / w_max * MAX_HARMONIC:.6g} s for w_max = {w_max!r} "
                                 "rad/s: the lines are harmonics of 2 pi/period, and their indices must stay "
                                 "below 2**53")
        m_lo = max(1, math.ceil(w_min / w0 * (1.0 - _SLACK)))
        m_hi = math.floor(w_max / w0 * (1.0 + _SLACK))
        available = m_hi - m_lo + 1
        if available < n:
            raise ParameterError(
                "n_lines", self.n_lines,
                f"must be <= {max(available, 0)}, the number of harmonics of 2 pi/period = {w0!r} rad/s "
                f"in [{w_min!r}, {w_max!r}] rad/s (lengthen the period or lower n_lines)")
        harmonics = _distinct_harmonics(targets / w0, m_lo, m_hi)
        w = w0 * harmonics
        phases = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, n)
        a = rms * math.sqrt(2.0 / n)
        for arr in (harmonics, w, phases):
            arr.setflags(write=False)
        K = np.zeros((5, 2 * n))  # rows p, v, a, j, s; columns sin | cos of the lines

        def fill():
            K[0, :n], K[1, n:], K[2, :n], K[3, n:], K[4, :n] = a, a * w, -a * w**2, -a * w**3, a * w**4
            return K

        finite_coefficients("w_max", self.w_max, fill,
                            f"is too large for rms {rms!r}: the snap of the top line, a w^4, must be a finite double")
        w2 = np.concatenate([w, w])
        phi2 = np.concatenate([phases, phases + 0.5 * math.pi])
        for arr in (K, w2, phi2):
            arr.setflags(write=False)
        setattrs(self, rms=rms, w_min=w_min, w_max=w_max, n_lines=n, seed=seed, spacing=spacing,
                 period=period, start=start, fundamental=w0, fundamental_period=2.0 * math.pi / w0,
                 harmonics=harmonics, frequencies=w, phases=phases, line_amplitude=a, _K=K, _w2=w2, _phi2=phi2)

    @property
    def breakpoints(self):
        return (self.start,)

    @property
    def crest_factor(self) -> float:
        """Peak |p| over one period (sampled at 16 points per period of the top line) / rms."""
        if self.rms == 0.0:
            return 0.0
        n = 16 * int(self.harmonics[-1]) + 1
        tau = np.linspace(0.0, self.fundamental_period, n, endpoint=False)
        p = self.line_amplitude * np.sin(np.outer(tau, self.frequencies) + self.phases).sum(axis=1)
        return float(np.abs(p).max() / self.rms)

    # Evaluation: with w2 = [w, w] and phi2 = [phi, phi + pi/2], sin(w2 tau + phi2)
    # holds the sines and the cosines of all lines, and K (5 x 2n) maps them to
    # (p, v, a, j, s): one sin per line and time point. The sums over the lines are
    # elementwise products reduced by numpy's add (a fixed order), not a matrix product:
    # BLAS would give other last bits under another kernel (OPENBLAS_CORETYPE, CPU).
    def _scalar(self, t):
        tau = t - self.start
        if tau < -TIME_TOL:
            return 0.0, 0.0, 0.0, 0.0, 0.0
        return tuple(np.add.reduce(self._K * np.sin(self._w2 * tau + self._phi2), axis=1).tolist())

    def _array(self, t):
        tau = t - self.start
        shape = tau.shape
        tau = tau.reshape(-1)
        out = np.zeros((tau.size, 5))
        idx = np.flatnonzero(tau >= -TIME_TOL)
        block = max(1, 2**19 // self._w2.size)  # bound the (block, 2n) temporaries
        for k in range(0, idx.size, block):
            i = idx[k:k + block]
            S = np.sin(np.outer(tau[i], self._w2) + self._phi2)
            for j in range(5):
                out[i, j] = np.add.reduce(S * self._K[j], axis=1)
        return tuple(out[:, j].reshape(shape) for j in range(5))


def _distinct_harmonics(x: np.ndarray, m_lo: int, m_hi: int) -> np.ndarray:
    """Integers nearest to the increasing targets ``x``, made distinct within ``[m_lo, m_hi]``.

    Requires ``len(x) <= m_hi - m_lo + 1``. Rounds, clips, then pushes collisions up
    (forward pass) and, where that overran ``m_hi``, back down (backward pass).
    """
    m = np.clip(np.rint(x).astype(np.int64), m_lo, m_hi)
    for j in range(1, m.size):
        if m[j] <= m[j - 1]:
            m[j] = m[j - 1] + 1
    if m.size and m[-1] > m_hi:
        m[-1] = m_hi
        for j in range(m.size - 2, -1, -1):
            if m[j] >= m[j + 1]:
                m[j] = m[j + 1] - 1
    assert m.size == 0 or (m[0] >= m_lo and m[-1] <= m_hi and np.all(np.diff(m) > 0))
    return m
