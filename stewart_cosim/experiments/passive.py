"""What the passive platform's own model says: its high-frequency plateau, the same
platform with massless legs, and the x mode's damping. The report quotes these, so
they are computed here from the model it runs, never written as text.

All from the continuous plant linearised about its equilibrium
(:func:`stewart_model.linearize.linearize`):

- **plateau**: the base-x to payload-x transmissibility as the frequency goes to
  infinity. With the base motion entering as pose, velocity and acceleration
  (``u = [1, s, s^2] e^{st}``) and the pose not driven directly by the base
  acceleration (``C B_a = 0``), ``T(s) -> C A B_a + C B_v`` as ``s -> oo``: a real number,
  the base acceleration coupled into the payload through the legs' inertia. Zero for
  massless legs, whose transmissibility keeps falling: the isolator of springs and
  dampers alone, 20 dB per decade above ``k/c`` (where the dampers carry the base
  motion, ``T -> c / (M s)``).
- **x mode**: the lowest vibration mode whose dominant motion is x
  (:func:`stewart_model.linearize.modes`), its natural frequency, damping ratio and
  decay rate ``zeta * w_n`` (the envelope of the open loop's ringing decays as
  ``exp(-zeta w_n t)``).
"""
from __future__ import annotations

import math
from typing import Dict, Sequence

import numpy as np

__all__ = ["REPORT_FREQUENCIES", "passive_facts", "plateau", "x_mode"]

#: frequencies at which the report quotes the passive transmissibility [rad/s]
REPORT_FREQUENCIES = (300.0, 1000.0, 3000.0)


def _db(x) -> float:
    return float(20.0 * math.log10(abs(x))) if x != 0 else -math.inf


def plateau(lin, axis: int = 0) -> float:
    """The limit of the base-``axis`` to payload-``axis`` transmissibility at infinite frequency.

    Parameters
    ----------
    lin : stewart_model.linearize.LinearModel
    axis : int
        0..5 (x, y, z, phi, theta, psi).

    Returns
    -------
    float
        Signed (negative: antiphase), per unit base motion.
    """
    from stewart_model.linearize import INPUT_SLICES

    ja = INPUT_SLICES["base_acceleration"].start + axis
    jv = INPUT_SLICES["base_velocity"].start + axis
    Ba, Bv = lin.B[:, ja], lin.B[:, jv]
    direct = lin.C[axis] @ Ba
    if direct != 0.0 or lin.D[axis, ja] != 0.0 or lin.D[axis, jv] != 0.0:  # not this model's structure
        raise ValueError(f"the pose output {axis} is driven by the base acceleration or velocity directly: "
                         "the transmissibility has no finite limit")
    return float(lin.C[axis] @ (lin.A @ Ba) + lin.C[axis] @ Bv)


def x_mode(lin) -> Dict[str, float]:
    """The lowest mode dominated by x: ``{"w_rad_s", "zeta", "decay_1_per_s"}``."""
    from stewart_model.linearize import modes

    for m in modes(lin):
        if m.label.split("+")[0] == "x" or int(np.argmax(np.abs(m.shape))) == 0:
            return {"w_rad_s": m.frequency, "zeta": m.damping_ratio, "decay_1_per_s": m.damping_ratio * m.frequency}
    raise ValueError("the model has no mode dominated by x")


def _facts(platform, frequencies: Sequence[float]) -> dict:
    from stewart_model import Dynamics
    from stewart_model.linearize import base_frequency_response, linearize

    lin = linearize(Dynamics(platform))
    w = np.asarray(frequencies, dtype=float)
    T = base_frequency_response(lin, w, 0)[0]
    p = plateau(lin)
    return {"transmissibility_dB": {f"{x:g}": _db(t) for x, t in zip(w, T)},
            "transmissibility_phase_deg": {f"{x:g}": float(np.degrees(np.angle(t))) for x, t in zip(w, T)},
            "plateau": p, "plateau_dB": _db(p), "x_mode": x_mode(lin)}


def passive_facts(platform, frequencies: Sequence[float] = REPORT_FREQUENCIES) -> dict:
    """The passive platform's numbers the report states, and the same for massless legs.

    Parameters
    ----------
    platform : stewart_model.Platform
    frequencies : sequence of float
        Where to quote the continuous transmissibility base x to payload x [rad/s].

    Returns
    -------
    dict
        ``{"transmissibility_dB": {"300": ...}, "transmissibility_phase_deg": {...},
        "plateau": -0.29, "plateau_dB": ..., "x_mode": {"w_rad_s", "zeta", "decay_1_per_s"},
        "massless_legs": {the same keys}, "leg_mass_kg": {"upper", "lower"}, "payload_mass_kg": ..., "damper_corner_rad_s": k / c}``

    Examples
    --------
    >>> from stewart_model import Platform
    >>> f = passive_facts(Platform.from_calibration())
    >>> round(f["plateau_dB"], 1), f["massless_legs"]["plateau"]
    (-10.6, 0.0)
    """
    out = _facts(platform, frequencies)
    out["massless_legs"] = _facts(platform.with_massless_legs(), frequencies)
    out["leg_mass_kg"] = {"upper": float(platform.legs.upper_mass), "lower": float(platform.legs.lower_mass)}
    out["payload_mass_kg"] = float(platform.payload.mass)
    k, c = np.asarray(platform.legs.stiffness, float), np.asarray(platform.legs.damping, float)
    out["damper_corner_rad_s"] = float(np.mean(k / c)) if np.all(c > 0) else math.inf
    return out
