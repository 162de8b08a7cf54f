"""What every excitation signal shares: the evaluation protocol, time tolerance, checks.

A signal is a scalar function of time ``p(t)`` with its exact time derivatives.
:meth:`Signal.evaluate` returns ``(p, v, a)`` (displacement, velocity,
acceleration); :meth:`Signal.derivatives` returns ``(p, v, a, j, s)`` with the jerk
``j = d3p/dt3`` and the snap ``s = d4p/dt4`` as well, which the plant's
fourth-order Taylor hold takes (``fmus/INTERFACE.md``, "Time and holds"). Both give
plain floats for a scalar ``t`` (a fast path with :mod:`math`, used by the FMU once
per communication step) and arrays of ``t``'s shape for an array.

Discontinuities and the time tolerance
--------------------------------------
Signals that switch (a sine's start, a rectangular pulse's edges, the ends of a
sweep) are right-continuous: at the switching time the signal already has its new
value. A time within :data:`TIME_TOL` (1 ns) *before* a switching time also counts
as at it. Communication points computed as ``t_k + h`` or accumulated as
``t += h`` by a master carry rounding errors of a few ulp (summing 0.5 ms two
hundred times gives 0.10000000000000007, and other sums fall short); without the
tolerance a pulse meant to start on a communication point could start one step
late, depending on how the master adds. 1 ns is far below any useful
communication step and far above the rounding of times below 1e5 s.
"""
from __future__ import annotations

import math
import numbers
from typing import Tuple, Union

import numpy as np

from .errors import ParameterError

__all__ = ["Signal", "TIME_TOL"]

#: a time this close before a switching time counts as at it [s]
TIME_TOL = 1e-9

Values = Tuple[Union[float, np.ndarray], Union[float, np.ndarray], Union[float, np.ndarray]]


class Signal:
    """Base of the excitation signals: ``evaluate(t) -> (p, v, a)``.

    Subclasses are frozen dataclasses that validate their fields in
    ``__post_init__`` and implement ``_scalar(t: float)`` and ``_array(t: ndarray)``,
    both returning the five values ``(p, v, a, j, s)``.
    """

    def evaluate(self, t) -> Values:
        """Displacement, velocity and acceleration at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        p, v, a : float or ndarray
            The signal [m or rad], its first [/s] and second [/s2] time derivative,
            exact (closed form); floats for a scalar ``t``, else arrays of ``t``'s
            shape.
        """
        return self.derivatives(t)[:3]

    def derivatives(self, t) -> Tuple:
        """The signal and its first four time derivatives at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like
            Time [s].

        Returns
        -------
        p, v, a, j, s : float or ndarray
            Displacement [m or rad], velocity [/s], acceleration [/s2], jerk [/s3]
            and snap [/s4], exact; floats for a scalar ``t``, else arrays of ``t``'s
            shape. Where a derivative jumps, its right-hand value.
        """
        if isinstance(t, float):  # includes numpy.float64
            return self._scalar(t)
        if isinstance(t, numbers.Real) and not isinstance(t, (bool, np.bool_)):
            return self._scalar(float(t))
        ta = np.asarray(t, dtype=float)
        if ta.ndim == 0:
            return self._scalar(float(ta))
        return self._array(ta)

    @property
    def breakpoints(self) -> Tuple[float, ...]:
        """Times at which the signal or one of its first five derivatives jumps [s]."""
        return ()

    def _scalar(self, t: float) -> Tuple[float, ...]:  # pragma: no cover - abstract
        raise NotImplementedError

    def _array(self, t: np.ndarray) -> Tuple[np.ndarray, ...]:  # pragma: no cover
        raise NotImplementedError


# ---------------------------------------------------------------------- validation
def real(name: str, value) -> float:
    """``value`` as a finite float, or :class:`ParameterError`."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ParameterError(name, value, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(name, value, "must be finite")
    return v


def positive(name: str, value) -> float:
    v = real(name, value)
    if not v > 0.0:
        raise ParameterError(name, value, "must be finite and > 0")
    return v


def nonnegative(name: str, value) -> float:
    v = real(name, value)
    if not v >= 0.0:
        raise ParameterError(name, value, "must be finite and >= 0")
    return v


def integer(name: str, value, lo: int, hi: int | None = None) -> int:
    """``value`` as an int in ``[lo, hi]``, or :class:`ParameterError`."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ParameterError(name, value, "must be an integer")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in {lo}..{hi}"
        raise ParameterError(name, value, f"must be an integer {rng}")
    return v


def finite_coefficients(name: str, value, compute, valid: str):
    """``compute()`` (the coefficients a signal evaluates with), refused unless all are finite.

    Large frequencies or short edges make the derivative coefficients (``A w^4``,
    ``A / e^4``) overflow or divide by an underflowed zero; the parameter that does
    it is named, with ``valid`` saying what keeps them finite.
    """
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            c = compute()
    except (OverflowError, ZeroDivisionError):
        c = None
    if c is None or not np.all(np.isfinite(np.asarray(c, dtype=float))):
        raise ParameterError(name, value, valid)
    return c


def choice(name: str, value, options) -> str:
    if value not in options:
        raise ParameterError(name, value, "must be one of " + ", ".join(repr(o) for o in options))
    return value


def setattrs(obj, **kw):
    """Assign (normalised or derived) attributes of a frozen dataclass in ``__post_init__``."""
    for k, v in kw.items():
        object.__setattr__(obj, k, v)
