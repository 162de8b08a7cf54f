"""The passive platform's moving-base transmissibility by MuJoCo, and ours beside it.

MuJoCo's model (:mod:`stewart_cosim.independent.mujoco_stewart`) is driven by a base
sine along one pose axis, ``p_b(t) = a sin(w t)`` (it starts at home with the rate
``a w``, so the motion has no drift), and the six payload pose outputs are sampled.
Nothing of our equations enters: the response is what MuJoCo's multibody algorithms
give, and its steady-state part is read by a least-squares fit of

    y(t) = Re(Y e^{j w t}) + sum_k e^{sigma_k t} (alpha_k cos w_k t + beta_k sin w_k t)
           [+ c + Re(Y2 e^{2 j w t})]

to each output after the loop closures' own transient (2 ms): the steady sine, and the
free transient as the sum of the platform's damped modes, ``lambda_k = sigma_k + j w_k``
taken from MuJoCo's own linearisation (:meth:`MujocoStewart.modes`, fixed base: a
prescribed base leaves the payload the fixed-base modes). Modes closer than 1e-3
relative (the x and y pair of the symmetric hexapod, 1.5e-5 apart) are one regressor:
a window of a second cannot tell them apart. Where the window holds a whole period,
a constant and the second harmonic take up the small quadratic terms of the geometry.
Fitting the transient instead of waiting for it is what makes the check fast: the x mode
decays as ``exp(-1.9 t)``, and waiting to 1e-4 would take 5 s of simulation (250,000
MuJoCo steps) per frequency. The base's actual pose (MuJoCo's, not the prescribed one)
is fitted the same way (sine, constant and ramp) and ``T = Y / B``.

Compared with the transmissibility of our linearised continuous plant
(:func:`stewart_model.linearize.base_frequency_response`), the whole column (all six
outputs) at once: ``max_k |T_mj[k] - T_ours[k]| / |T_ours[axis]|``.

Measured (calibrated platform, x and pitch, 1 to 3000 rad/s): at most 2.0e-4 (pitch at
60.6 rad/s, where the pitch response runs through the lightly damped x+theta coupling),
elsewhere 3e-7 to 3e-5; 16 points in 26 s on one core. Halving the MuJoCo step (5e-5 to
2.5e-5 s) changes the column by at most 2.5e-6 relative (x and pitch at 60.6 rad/s, x at
3000, pitch at 1000 rad/s).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, Optional, Sequence

import numpy as np

__all__ = ["FREQUENCIES", "AMPLITUDES", "TIMESTEP", "MujocoPoint", "window", "mujoco_transmissibility",
           "analytic_transmissibility", "compare", "mujoco_agreement", "available"]

#: where the check runs [rad/s]: quasi-static, below, on and between the resonances, and up the plateau
FREQUENCIES = (1.0, 10.0, 40.0, 60.6, 116.0, 300.0, 1000.0, 3000.0)
#: base sine amplitude per pose axis (0..5): small, so the geometry's quadratic terms stay small [m, rad]
AMPLITUDES = (1e-5, 1e-5, 1e-5, 1e-4, 1e-4, 1e-4)
#: MuJoCo step [s] (RK4; loop-closure time constant 1e-4 s >= 2 steps, as MuJoCo's refsafe needs)
TIMESTEP = 5e-5
_SETTLE = 2e-3  # the loop closures' transient (time constant 1e-4 s) is over
_MERGE = 1e-3


def available() -> bool:
    """Whether MuJoCo can be imported here."""
    import importlib

    try:
        importlib.import_module("mujoco")
    except ImportError:
        return False
    return True


@dataclass(frozen=True)
class MujocoPoint:
    """One frequency of one excitation axis, measured in MuJoCo."""

    axis: int  #: base pose axis 0..5 (x, y, z, phi, theta, psi)
    w: float  #: [rad/s]
    T: np.ndarray  #: (6,) complex payload pose per unit base motion
    fit_residual: float  #: max |residual| of the driven output over its max |response|
    base_tracking_error: float  #: the prescribed base acceleration, as MuJoCo tracked it (relative)
    duration: float  #: simulated [s]


def window(w: float, mode_frequencies: Sequence[float]) -> float:
    """Simulated time [s] at ``w``: 0.8 s within 10 % of a mode (the sine and the ringing of that
    mode must differ by their envelopes), else ``60 / w`` between 0.06 and 0.4 s."""
    if any(abs(w / f - 1.0) < 0.1 for f in mode_frequencies):
        return 0.8
    return float(min(0.4, max(0.06, 60.0 / w)))


def _eigenvalues(platform):
    from .mujoco_stewart import MujocoStewart

    modes, _ = MujocoStewart(platform).modes()
    lam = [complex(-m.damping_ratio * m.frequency, m.frequency * math.sqrt(1.0 - m.damping_ratio ** 2))
           for m in modes]
    out = []
    for l in lam:
        if all(abs(l - o) > _MERGE * abs(o) for o in out):
            out.append(l)
    return out, [m.frequency for m in modes]


def mujoco_transmissibility(platform, axis: int, w: float, *, amplitude: Optional[float] = None,
                            duration: Optional[float] = None, timestep: float = TIMESTEP,
                            _modes=None) -> MujocoPoint:
    """The passive platform's transmissibility from base ``axis`` to the payload pose at ``w``, by MuJoCo.

    Parameters
    ----------
    platform : stewart_model.Platform
    axis : int
        Excited base pose axis, 0..5 (x, y, z, phi, theta, psi).
    w : float
        Frequency [rad/s].
    amplitude : float, optional
        Base sine amplitude [m or rad]; default :data:`AMPLITUDES`.
    duration : float, optional
        Simulated time [s]; default :func:`window`.
    timestep : float
        MuJoCo's step [s].

    Returns
    -------
    MujocoPoint
    """
    from .mujoco_stewart import MujocoStewart

    lam, freqs = _modes or _eigenvalues(platform)
    a = AMPLITUDES[axis] if amplitude is None else float(amplitude)
    L = window(w, freqs) if duration is None else float(duration)
    # sampled at >= 20 points per period, a whole number of MuJoCo steps, at most 2e-4 s
    every = max(1, min(int(2e-4 / timestep + 1e-9), int(2 * math.pi / (20 * w) / timestep)))
    sample_dt = every * timestep
    ms = MujocoStewart(platform, moving_base=True, timestep=timestep)

    def base_acceleration(t):
        acc = np.zeros(6)
        acc[axis] = -a * w * w * math.sin(w * t)
        return acc

    v0 = np.zeros(6)
    v0[axis] = a * w
    r = ms.simulate(np.zeros(6), L, sample_dt, base_acceleration=base_acceleration, base_velocity0=v0,
                    track_every=50)
    t = r.t
    cols = [np.cos(w * t), np.sin(w * t)]
    for l in lam:
        e = np.exp(l.real * t)
        cols += [e * np.cos(l.imag * t), e * np.sin(l.imag * t)]
    if 2 * math.pi / w < L:
        cols += [np.ones_like(t), np.cos(2 * w * t), np.sin(2 * w * t)]
    X = np.column_stack(cols)
    keep = t >= _SETTLE
    c, *_ = np.linalg.lstsq(X[keep], r.pose[keep], rcond=None)
    Y = c[0] - 1j * c[1]  # Re(Y e^{jwt}) = Re Y cos - Im Y sin
    Xb = np.column_stack([np.cos(w * t), np.sin(w * t), np.ones_like(t), t])
    cb, *_ = np.linalg.lstsq(Xb, r.base_pose[:, axis], rcond=None)
    B = cb[0] - 1j * cb[1]
    res = r.pose[keep, axis] - X[keep] @ c[:, axis]
    return MujocoPoint(axis, float(w), Y / B, float(np.max(np.abs(res)) / np.max(np.abs(r.pose[:, axis]))),
                       float(r.base_tracking_error), L)


def analytic_transmissibility(platform, axis: int, w) -> np.ndarray:
    """Ours: the linearised continuous plant's payload pose per unit base motion, ``(6, len(w))``."""
    from stewart_model import Dynamics
    from stewart_model.linearize import base_frequency_response, linearize

    return base_frequency_response(linearize(Dynamics(platform)), w, axis)[:6]


def compare(platform, point: MujocoPoint) -> Dict[str, float]:
    """A MuJoCo point beside ours: magnitudes [dB] and phases [deg] of the driven output, and the
    column's largest difference relative to the driven output's magnitude."""
    ours = analytic_transmissibility(platform, point.axis, [point.w])[:, 0]
    k = point.axis
    return {"axis": k, "w_rad_s": point.w, "mujoco_dB": float(20 * np.log10(abs(point.T[k]))),
            "ours_dB": float(20 * np.log10(abs(ours[k]))),
            "mujoco_phase_deg": float(np.degrees(np.angle(point.T[k]))),
            "ours_phase_deg": float(np.degrees(np.angle(ours[k]))),
            "column_rel_error": float(np.max(np.abs(point.T - ours)) / abs(ours[k])),
            "fit_residual": point.fit_residual, "base_tracking_error": point.base_tracking_error,
            "simulated_s": point.duration}


def mujoco_agreement(platform, axes: Sequence[int] = (0, 4), frequencies: Sequence[float] = FREQUENCIES) -> dict:
    """Every point of :data:`FREQUENCIES` on each axis, serially: ``{"points": [...], "max_column_rel_error"}``."""
    modes = _eigenvalues(platform)
    pts = [compare(platform, mujoco_transmissibility(platform, a, w, _modes=modes)) for a in axes for w in frequencies]
    return {"points": pts, "max_column_rel_error": max(p["column_rel_error"] for p in pts)}
