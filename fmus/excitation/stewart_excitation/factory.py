"""Build a signal from its kind and parameters: :func:`make_signal`."""
from __future__ import annotations

from dataclasses import MISSING, fields
from typing import Dict, Type

from .base import Signal
from .errors import ParameterError
from .multisine import RandomMultisine
from .signals import NoSignal, Pulse, Sine, Sweep

__all__ = ["SIGNALS", "make_signal"]

#: signal kind (the FMU's ``signal`` parameter) -> class
SIGNALS: Dict[str, Type[Signal]] = {
    "none": NoSignal,
    "sine": Sine,
    "pulse": Pulse,
    "sweep": Sweep,
    "random": RandomMultisine,
}


def make_signal(kind: str, **params) -> Signal:
    """The signal of kind ``kind`` with the given parameters.

    Parameters
    ----------
    kind : {"none", "sine", "pulse", "sweep", "random"}
        Which signal (:data:`SIGNALS`).
    **params
        The constructor arguments of that class, by name.

    Raises
    ------
    ParameterError
        ``kind`` is unknown (named ``signal``), or a parameter is out of range.
    TypeError
        A parameter the class does not take, or a required one missing; the message
        lists the parameters the class takes.

    Examples
    --------
    >>> make_signal("pulse", amplitude=1e-3, width=1e-3, start=0.1)
    Pulse(amplitude=0.001, width=0.001, start=0.1, edge=0.0)
    """
    try:
        cls = SIGNALS[kind]
    except (KeyError, TypeError):
        raise ParameterError("signal", kind, "must be one of " + ", ".join(repr(k) for k in SIGNALS)) from None
    fs = [f for f in fields(cls) if f.init]
    names = [f.name for f in fs]
    unknown = sorted(set(params) - set(names))
    missing = [f.name for f in fs if f.name not in params and _required(f)]
    if unknown or missing:
        what = (f"unexpected {', '.join(unknown)}" if unknown else "") + \
               ("; " if unknown and missing else "") + (f"missing {', '.join(missing)}" if missing else "")
        raise TypeError(f"make_signal({kind!r}): {what}; {cls.__name__} takes {', '.join(names) or 'no parameters'}")
    return cls(**params)


def _required(f) -> bool:
    return f.default is MISSING and f.default_factory is MISSING
