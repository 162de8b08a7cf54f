"""The full 6 x 6 transmissibility: base motion in six axes to payload motion in six axes.

The paper shows one element, base x to payload x (Fig. 6), and notes that "the
resonance frequencies vary between the different inputs and outputs". Six-axis
isolators are compared by the singular values of the whole matrix ``T(jw)``
(Preumont et al., "A six-axis single-stage active vibration isolator based on
Stewart platform", J. Sound Vib. 300, 2007; Hauge & Campbell, "Sensors and control of
a space-based six-axis vibration isolation system", J. Sound Vib. 269, 2004): the
largest one bounds the payload's response to a base motion of any direction.

Co-simulation: one run per base axis, the excitation's random multisine on that axis
(``excitation.axis``, ``random.*``: one period of ``2 pi / w0`` per segment, lines on
harmonics of ``w0``), all six payload pose outputs read, the H1 estimate at the lines
(:func:`stewart_cosim.broadband.broadband_outputs`): a column of ``T`` at every line.
Six runs per tuning, the fewest the physics allows (one input direction per run).

Units: the matrix mixes translations [m] and rotations [rad]; its singular values
depend on how the two are weighed. Rotations are measured in arc length at the
payload joints' radius ``L`` (``T_s = S T S^-1``, ``S = diag(1, 1, 1, L, L, L)``), so a
rotation of the base by ``theta`` counts as a translation ``L theta`` at the joints.
"""
from __future__ import annotations

import math
from typing import Any, Dict, Mapping, Optional, Sequence

import numpy as np

__all__ = ["AXES", "PAYLOAD_POSE", "BASE_POSE", "MULTISINE", "rotation_length", "scaled", "singular_values",
           "cosim_column", "findings", "agreement"]

AXES = ("x", "y", "z", "phi", "theta", "psi")
PAYLOAD_POSE = tuple(f"plant.payload.pose[{i}]" for i in range(1, 7))
BASE_POSE = tuple(f"excitation.base.pose[{i}]" for i in range(1, 7))
#: the multisine of each run: 1 to 1000 rad/s (the paper's range), harmonics of w0 = 1 rad/s;
#: rms 1e-5 (m or rad) keeps the closed loops' forces far below the 50 N limit
MULTISINE = {"w_min": 1.0, "w_max": 1000.0, "lines": 200, "rms": 1e-5, "seed": 1, "periods": 1,
             "settle_periods": 1}


def rotation_length(platform) -> float:
    """``L`` [m]: the mean distance of the payload joints from P's z axis."""
    p = np.asarray(platform.geometry.payload_joints, dtype=float)
    return float(np.mean(np.hypot(p[:, 0], p[:, 1])))


def scaled(T, L: float) -> np.ndarray:
    """``S T S^-1`` with ``S = diag(1, 1, 1, L, L, L)``: rotations as arc lengths at ``L``. ``T``: (..., 6, 6)."""
    s = np.array([1.0, 1.0, 1.0, L, L, L])
    return np.asarray(T) * s[:, None] / s[None, :]


def singular_values(T, L: float) -> np.ndarray:
    """Singular values of the scaled matrix at each frequency, largest first: (n, 6)."""
    return np.linalg.svd(scaled(T, L), compute_uv=False)


def cosim_column(ssp: str, axis: int, parameter_sets: Sequence[str], start_values: Mapping[str, Any],
                 multisine: Optional[Mapping[str, Any]] = None):
    """One co-simulation with the base multisine on ``axis`` (0..5): ``(w, column)``, ``column`` (6, n).

    Also returns the smallest coherence over the lines and outputs (``1`` for a linear,
    noise-free system run in periodic steady state; outputs that stay exactly 0 have none)
    in a third element.
    """
    from stewart_cosim.broadband import broadband_outputs

    ms = {**MULTISINE, **(multisine or {})}
    with np.errstate(invalid="ignore", divide="ignore"):  # an output the symmetry keeps at 0 has no coherence
        frfs = broadband_outputs(ssp, BASE_POSE[axis], list(PAYLOAD_POSE), axis=axis + 1,
                                 parameter_set=list(parameter_sets), start_values=dict(start_values), **ms)
    col = np.array([f.H for f in frfs])
    coh = [np.nanmin(f.coherence) for f in frfs if np.any(np.isfinite(f.coherence))]
    coh = float(min(coh)) if coh else float("nan")
    return np.asarray(frfs[0].w), col, coh


def _peak(f, w_lo, w_hi, tol=1e-7):
    """The maximum of ``f`` on ``[w_lo, w_hi]`` (bounded scalar search on log w)."""
    from scipy.optimize import minimize_scalar

    r = minimize_scalar(lambda lw: -f(math.exp(lw)), bounds=(math.log(w_lo), math.log(w_hi)), method="bounded",
                        options={"xatol": tol})
    return math.exp(r.x), -r.fun


def _dominant(v, share: float = 0.2) -> str:
    """The axes holding at least ``share`` of a unit direction's energy, largest first: ``"x+theta"``."""
    e = np.abs(v) ** 2 / np.sum(np.abs(v) ** 2)
    order = [i for i in np.argsort(-e) if e[i] >= share]
    return "+".join(AXES[i] for i in order)


def findings(loop, w_dense, L: float) -> Dict[str, Any]:
    """Where the analytic loop's largest singular value peaks, and the x-axis element beside it.

    Returns ``{"sigma_max_peak": {"w_rad_s", "dB", "input_direction", "output_direction",
    "input_axes", "output_axes"}, "x_peak": {"w_rad_s", "dB"}, "sigma_over_x_dB", "sigma_max_dB_at_1000"}``:
    the global maxima over ``w_dense`` refined by a bounded search between its neighbours; the
    directions are the right (base motion) and left (payload motion) singular vectors of the
    scaled matrix, phase-normalised so their largest entry is real and positive.
    """
    w = np.asarray(w_dense, dtype=float)

    def smax(x):
        return float(singular_values(loop.base_response_matrix([x]), L)[0, 0])

    def txx(x):
        return float(abs(loop.base_response_matrix([x])[0, 0, 0]))

    out = {}
    for name, f in (("sigma_max_peak", smax), ("x_peak", txx)):
        vals = np.array([f(x) for x in w])
        i = int(np.argmax(vals))
        wp, vp = _peak(f, w[max(i - 1, 0)], w[min(i + 1, len(w) - 1)])
        out[name] = {"w_rad_s": wp, "dB": 20 * math.log10(vp)}
    U, S, Vh = np.linalg.svd(scaled(loop.base_response_matrix([out["sigma_max_peak"]["w_rad_s"]])[0], L))
    for key, v in (("input", Vh[0].conj()), ("output", U[:, 0])):
        k = int(np.argmax(np.abs(v)))
        v = v * np.exp(-1j * np.angle(v[k]))
        out["sigma_max_peak"][f"{key}_direction"] = {"real": v.real.tolist(), "imag": v.imag.tolist()}
        out["sigma_max_peak"][f"{key}_axes"] = _dominant(v)
    out["sigma_over_x_dB"] = out["sigma_max_peak"]["dB"] - out["x_peak"]["dB"]
    return out


def agreement(T_cosim, T_analytic, L: float) -> Dict[str, float]:
    """Co-simulated against analytic at the lines: the largest element difference relative to the
    analytic matrix's largest singular value at that line, and the largest relative difference of
    the singular values (both of the scaled matrices)."""
    Tc, Ta = scaled(T_cosim, L), scaled(T_analytic, L)
    sa = np.linalg.svd(Ta, compute_uv=False)
    sc = np.linalg.svd(Tc, compute_uv=False)
    elem = np.max(np.abs(Tc - Ta), axis=(1, 2)) / sa[:, 0]
    return {"max_element_rel_error": float(elem.max()), "max_sigma_rel_error": float(np.max(np.abs(sc / sa - 1.0))),
            "lines": int(len(sa))}
