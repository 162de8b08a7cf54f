"""Base-motion excitation signals of the Stewart platform: plain numpy, no FMI.

Each signal is a frozen, validated dataclass with ``evaluate(t) -> (p, v, a)``: the
exact displacement, velocity and acceleration of one pose component, vectorised
over ``t``; ``derivatives(t) -> (p, v, a, j, s)`` adds the jerk and the snap, which
the plant's fourth-order Taylor hold takes. The FMU ``BaseExcitation`` puts one
signal on one axis of ``base.pose``; scripts build the same signals with
:func:`make_signal` to compare against (see ``fmus/excitation/README.md``).

Modules: :mod:`.base` (evaluation protocol, switching-time tolerance),
:mod:`.signals` (:class:`NoSignal`, :class:`Sine`, :class:`Pulse`, :class:`Sweep`),
:mod:`.multisine` (:class:`RandomMultisine`), :mod:`.factory` (:func:`make_signal`),
:mod:`.errors` (:class:`ParameterError`).
"""
from .base import TIME_TOL, Signal
from .errors import ParameterError
from .factory import SIGNALS, make_signal
from .multisine import RandomMultisine
from .signals import NoSignal, Pulse, Sine, Sweep, smoothstep

__all__ = [
    "TIME_TOL",
    "Signal",
    "ParameterError",
    "SIGNALS",
    "make_signal",
    "NoSignal",
    "Sine",
    "Pulse",
    "Sweep",
    "RandomMultisine",
    "smoothstep",
]
