"""The plant FMU alone under ``fmpy.simulate_fmu``: the passive platform shaken by a base sine.

No master, no controller: FMPy's own driver steps ``StewartPlatform.fmu`` and feeds
its inputs from a table. The base moves along x as a 0.1 mm sine at 60.6 rad/s,
the first resonance of the passive platform (the calibration puts the x-axis
transmissibility peak there, at 24.6 dB: the paper's Fig. 6). The payload's
steady amplitude, fitted from the simulated response, is compared with the
transmissibility of the plant's linearised model at the same frequency.

    python examples/plant_open_loop.py                     # stewart-build/fmus/StewartPlatform.fmu
    python examples/plant_open_loop.py path/to/StewartPlatform.fmu --stop-time 8

What the table holds, and why: the plant integrates the base motion over each
communication step as a Taylor polynomial from the step's start (pose, velocity,
acceleration, jerk, snap; ``fmus/INTERFACE.md``), so the table gives the sine
*and its exact derivatives* at every communication point. ``simulate_fmu``
applies the inputs at t_k before stepping from t_k, which is what the hold
expects. With pose alone (and zero derivatives) the plant would see a staircase.
The leg forces and the external wrench stay at their start value, 0.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu

AMPLITUDE = 1e-4  #: base x amplitude [m]
OMEGA = 60.6  #: [rad/s], the first resonance
STEP = 5e-4  #: communication step and output interval [s]
TARGET_DB = 24.6  #: the calibration's peak transmissibility (fmus/plant/README.md, Fig. 6)


def base_table(stop_time: float, inputs, amplitude: float = AMPLITUDE, omega: float = OMEGA,
               h: float = STEP) -> np.ndarray:
    """Input table for ``simulate_fmu``: base x sine and its first four derivatives at t_k = k h.

    Parameters
    ----------
    stop_time : float
        Last time of the table [s].
    inputs : sequence of str
        Every input of the FMU: each gets a column (zero unless driven), so FMPy
        does not warn about missing inputs and the zeros are explicit.
    amplitude, omega, h : float
        Sine amplitude [m], frequency [rad/s], time step [s].

    Notes
    -----
    The times are computed as FMPy computes its communication points
    (``start + k * output_interval``), so every value is used as given, not
    interpolated between two rows.
    """
    n = int(round(stop_time / h))
    t = np.arange(n + 1) * h
    s, c = np.sin(omega * t), np.cos(omega * t)
    table = np.zeros(n + 1, dtype=[("time", "f8")] + [(name, "f8") for name in inputs])
    table["time"] = t
    table["base.pose[1]"] = amplitude * s
    table["base.velocity[1]"] = amplitude * omega * c
    table["base.acceleration[1]"] = -amplitude * omega ** 2 * s
    table["base.jerk[1]"] = -amplitude * omega ** 3 * c
    table["base.snap[1]"] = amplitude * omega ** 4 * s
    return table


def steady_amplitude(t: np.ndarray, x: np.ndarray, omega: float, window: float) -> float:
    """Amplitude of the ``omega`` component of ``x`` over the last ``window`` seconds (least squares)."""
    keep = t >= t[-1] - window
    A = np.column_stack([np.sin(omega * t[keep]), np.cos(omega * t[keep]), np.ones(keep.sum())])
    a, b, _ = np.linalg.lstsq(A, x[keep], rcond=None)[0]
    return float(np.hypot(a, b))


def analytic_transmissibility(omega: float = OMEGA) -> float:
    """|payload x / base x| of the plant's linearised model at ``omega`` (continuous time).

    Uses the project's physics package (``stewart_model``), the same model the
    plant FMU discretises; ``fmus/plant/calibrate.py`` computes Fig. 6 this way.
    """
    from stewart_model import Dynamics, Platform
    from stewart_model.linearize import base_frequency_response, linearize

    lin = linearize(Dynamics(Platform.from_calibration()))
    return float(np.abs(base_frequency_response(lin, [omega], 0)[0, 0]))


def main(fmu: str | Path = "stewart-build/fmus/StewartPlatform.fmu", stop_time: float = 6.0, window: float = 1.0) -> dict:
    """Simulate the plant open loop and compare its steady amplitude with the analytic one.

    Parameters
    ----------
    fmu : path
        The plant FMU (``stewart-cosim build`` writes it to ``stewart-build/fmus``).
    stop_time : float
        End time [s]. The response starts from rest; its transient decays with the
        first mode's damping (time constant about 0.6 s), so the default 6 s leaves
        it at 1e-4 of the steady amplitude.
    window : float
        The last ``window`` seconds are fitted for the amplitude [s].

    Returns
    -------
    dict
        ``amplitude`` [m], ``transmissibility_db`` (simulated), ``analytic_db``,
        ``difference_db``, ``target_db`` and the ``result`` array of ``simulate_fmu``.
    """
    md = read_model_description(str(fmu))
    inputs = [v.name for v in md.modelVariables if v.causality == "input"]
    result = simulate_fmu(str(fmu), fmi_type="CoSimulation", start_time=0.0, stop_time=stop_time,
                          output_interval=STEP, input=base_table(stop_time, inputs),
                          output=["payload.pose[1]", "payload.pose[5]", "leg.length[1]"])
    amplitude = steady_amplitude(result["time"], result["payload.pose[1]"], OMEGA, window)
    simulated_db = 20 * np.log10(amplitude / AMPLITUDE)
    analytic_db = 20 * np.log10(analytic_transmissibility(OMEGA))
    return {"amplitude": amplitude, "transmissibility_db": simulated_db, "analytic_db": analytic_db,
            "difference_db": simulated_db - analytic_db, "target_db": TARGET_DB, "result": result}


def cli(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("fmu", nargs="?", default="stewart-build/fmus/StewartPlatform.fmu",
                    help="the plant FMU (default: %(default)s)")
    ap.add_argument("--stop-time", type=float, default=6.0, help="end time [s] (default: %(default)s)")
    args = ap.parse_args(argv)
    r = main(args.fmu, args.stop_time)
    print(f"base x sine {AMPLITUDE * 1e3:g} mm at {OMEGA} rad/s; payload x steady amplitude "
          f"{r['amplitude'] * 1e3:.4f} mm")
    print(f"transmissibility: simulated {r['transmissibility_db']:.3f} dB, analytic (linearised model) "
          f"{r['analytic_db']:.3f} dB, difference {r['difference_db']:+.4f} dB; calibration target "
          f"{r['target_db']} dB")
    return 0


if __name__ == "__main__":
    sys.exit(cli())
