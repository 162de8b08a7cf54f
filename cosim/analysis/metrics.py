"""Signal metrics and spectral estimates (generic: they know signals, not platforms).

All functions take sampled signals as numpy arrays; times in seconds, angular
frequencies in rad/s.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

__all__ = [
    "SineFit",
    "fit_sine",
    "whole_periods",
    "settling_time",
    "peak",
    "rms",
    "h1_estimate",
]


@dataclass(frozen=True)
class SineFit:
    """Least-squares fit ``y ~ a sin(w t) + b cos(w t) + c``.

    ``phasor = a + j b`` is the complex amplitude of ``exp(j w t)`` convention
    ``y = Im(phasor* ...)``: for ``y = A sin(w t + phi)`` the phasor is ``A exp(j phi)``.
    """

    w: float
    phasor: complex
    offset: float
    residual_rms: float

    @property
    def amplitude(self) -> float:
        return abs(self.phasor)

    @property
    def phase(self) -> float:
        return math.atan2(self.phasor.imag, self.phasor.real)


def fit_sine(t, y, w: float) -> SineFit:
    """Fundamental of ``y`` at the known angular frequency ``w`` by least squares.

    Unbiased for a periodic steady state whatever the window length; over whole
    periods it equals demodulation. Returns the fit and the RMS of what it leaves.

    Examples
    --------
    >>> t = np.arange(0, 1, 1e-3)
    >>> f = fit_sine(t, 2 * np.sin(10 * t + 0.3) + 1, 10.0)
    >>> round(f.amplitude, 12), round(f.phase, 12), round(f.offset, 12)
    (2.0, 0.3, 1.0)
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    M = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    coef, *_ = np.linalg.lstsq(M, y, rcond=None)
    res = y - M @ coef
    return SineFit(float(w), complex(coef[0], coef[1]), float(coef[2]), float(np.sqrt(np.mean(res * res))))


def whole_periods(w: float, h: float, n_periods: int) -> int:
    """Number of samples at step ``h`` closest to ``n_periods`` whole periods of ``w``."""
    return max(1, int(round(n_periods * 2 * math.pi / (w * h))))


def settling_time(t, y, band: float = 0.02, final: float | None = None, reference: float | None = None,
                  start: float | None = None) -> float:
    """Time after which ``y`` stays within ``band`` of its final value, measured from ``start``.

    Parameters
    ----------
    t, y : array_like
    band : float
        Relative band (0.02 for the 2 % settling time), as a fraction of
        ``reference`` (default: the peak deviation from the final value after ``start``).
    final : float, optional
        Final value (default: the last sample).
    start : float, optional
        Time of the disturbance (default ``t[0]``).

    Returns
    -------
    float
        Settling time [s]; ``inf`` if the signal is still outside the band at the end.
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    start = t[0] if start is None else start
    sel = t >= start
    t, y = t[sel], y[sel]
    final = y[-1] if final is None else final
    dev = np.abs(y - final)
    reference = dev.max() if reference is None else reference
    if reference == 0:
        return 0.0
    outside = np.flatnonzero(dev > band * reference)
    if outside.size == 0:
        return 0.0
    k = outside[-1]
    if k == len(t) - 1:
        return math.inf
    return float(t[k + 1] - start)


def peak(y) -> float:
    """Largest absolute value."""
    return float(np.max(np.abs(y)))


def rms(y) -> float:
    """Root mean square."""
    y = np.asarray(y, dtype=float)
    return float(np.sqrt(np.mean(y * y)))


def h1_estimate(u, y, h: float, nperseg: int | None = None, window: str = "hann"):
    """H1 transfer-function estimate ``S_uy / S_uu`` with coherence (Welch averaging).

    Returns
    -------
    w : ndarray
        Angular frequencies [rad/s].
    H : ndarray (complex)
        Estimate of the response of ``y`` to ``u``.
    coherence : ndarray
        Magnitude-squared coherence in [0, 1].
    """
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    fs = 1.0 / h
    nperseg = nperseg or min(len(u), 2 ** int(math.log2(max(len(u) // 8, 16))))
    f, Suy = scipy.signal.csd(u, y, fs=fs, nperseg=nperseg, window=window)
    _, Suu = scipy.signal.welch(u, fs=fs, nperseg=nperseg, window=window)
    _, Cuy = scipy.signal.coherence(u, y, fs=fs, nperseg=nperseg, window=window)
    with np.errstate(divide="ignore", invalid="ignore"):
        H = Suy / Suu
    return 2 * np.pi * f, H, Cuy
