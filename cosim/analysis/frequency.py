"""Frequency responses of any SSP system, measured by co-simulation.

Generic: the tools know variables and sources, not Stewart platforms. A *source*
component (by default ``excitation``) is configured through its parameters
``signal``, ``frequency``, ``amplitude`` (stepped sine) or ``random.*`` (broadband);
the response is the ratio of the fundamental (or cross-spectrum) of an output
variable to that of an input variable, both recorded from the co-simulation.

* :func:`stepped_sine`: one co-simulation per frequency, each run until its
  steady state (see :func:`measure_sine`: the fundamental is re-estimated over
  consecutive windows of whole periods, and the run stops when the estimate
  stops moving; how long that takes is set by the system's slowest decay, which
  the successive changes reveal). Independent frequencies run in parallel on
  Dask (a ``LocalCluster`` of process workers on this machine, or a scheduler
  address), with identical results to a serial run.
* :func:`cosim.analysis.metrics.h1_estimate`: the H1 estimate with coherence, for
  broadband runs (the platform's random-multisine run is
  :func:`stewart_cosim.broadband.broadband`).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence

import numpy as np

from cosim.analysis.metrics import fit_sine, h1_estimate
from cosim.analysis.progress import progress_bar

__all__ = ["FRFPoint", "FRF", "measure_sine", "stepped_sine", "h1_estimate", "parallel_map"]

log = logging.getLogger(__name__)


@dataclass
class FRFPoint:
    """The steady-state measurement at one frequency."""

    w: float  #: angular frequency [rad/s]
    H: complex  #: output phasor / input phasor
    input_amplitude: float
    output_amplitude: float
    settle_time: float  #: simulated time before the window used [s]
    simulated_time: float  #: total simulated time [s]
    converged: bool  #: the estimate stopped moving within the tolerance
    change: float  #: relative change of the estimate between the last two windows
    steps: int
    wall_time: float  #: seconds of wall time for this point
    stable: bool = True  #: False if the response grew instead of settling

    def to_dict(self) -> dict:
        d = asdict(self)
        d["H"] = [self.H.real, self.H.imag]
        return d


@dataclass
class FRF:
    """A measured frequency response ``output / input``."""

    input: str
    output: str
    method: str
    w: np.ndarray
    H: np.ndarray
    coherence: Optional[np.ndarray] = None
    points: List[FRFPoint] = field(default_factory=list)
    info: Dict[str, Any] = field(default_factory=dict)

    @property
    def mag_dB(self) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return 20.0 * np.log10(np.abs(self.H))

    @property
    def phase_deg(self) -> np.ndarray:
        return np.degrees(np.angle(self.H))

    def to_dict(self) -> dict:
        d = {
            "input": self.input,
            "output": self.output,
            "method": self.method,
            "w_rad_s": self.w.tolist(),
            "mag_dB": self.mag_dB.tolist(),
            "phase_deg": self.phase_deg.tolist(),
            "info": self.info,
        }
        if self.coherence is not None:
            d["coherence"] = self.coherence.tolist()
        if self.points:
            d["points"] = [p.to_dict() for p in self.points]
        return d


# --------------------------------------------------------------------------- one frequency
def measure_sine(sim, input: str, output: str, w: float, *, periods: int = 2, min_window: float = 0.05,
                 rtol: float = 2e-5, max_time: float = 60.0, min_settle: float = 0.0) -> FRFPoint:
    """Run an initialised :class:`cosim.master.simulation.Simulation` driven at ``w`` to its steady state.

    The run advances by windows of whole periods (at least ``periods`` periods and
    ``min_window`` seconds); after each window the fundamentals of ``input`` and
    ``output`` at ``w`` are fitted by least squares (:func:`cosim.analysis.metrics.fit_sine`)
    and their ratio compared with the previous window's. A transient that decays
    as ``exp(-sigma t)`` moves the estimate by about its own size times
    ``1 - exp(-sigma T_window)`` per window, so the run stops once the relative
    change has stayed below ``rtol`` for two windows: the settling time follows
    from the system's slowest decay without being given.

    Parameters
    ----------
    sim : Simulation
        Recording at least ``input`` and ``output``, at ``t_0`` (fresh or reset).
    input, output : str
        ``"component.variable"`` names.
    w : float
        Angular frequency of the excitation [rad/s].

    Returns
    -------
    FRFPoint
    """
    t_start = time.perf_counter()
    h = sim.step_size
    period = 2 * math.pi / w
    if period > 0.5:  # long periods: one per window is enough to see the estimate settle
        periods = 1
    n_win = max(int(round(periods * period / h)), int(math.ceil(min_window / h)))
    # round the window to whole periods where a period is longer than a step
    period_steps = 2 * math.pi / (w * h)
    if period_steps > 1:
        n_win = max(int(round(round(n_win / period_steps) * period_steps)), 1)
    n_max = int(math.ceil(max_time / h))
    k0 = sim.step_index
    prev = None
    quiet = 0
    change = math.inf
    H = complex("nan")
    fi = fo = None
    stable = True
    first_amp = None
    while sim.step_index - k0 + n_win <= n_max:
        sim.advance(n_win)
        res = sim.result
        t, u, y = res["time"][-n_win:], res[input][-n_win:], res[output][-n_win:]
        fi, fo = fit_sine(t, u, w), fit_sine(t, y, w)
        H = fo.phasor / fi.phasor
        if first_amp is None:
            first_amp = max(np.max(np.abs(y)), 1e-300)
        if not np.all(np.isfinite(y)) or np.max(np.abs(y)) > 1e6 * first_amp:
            stable = False
            break
        settled = (sim.step_index - k0) * h >= min_settle + n_win * h
        if prev is not None:
            change = abs(H - prev) / max(abs(H), 1e-300)
            quiet = quiet + 1 if change < rtol else 0
            # two quiet windows in a row; or one, when the change is already at rounding level
            # (long windows at low frequency, in which the transient has died out entirely)
            if settled and (quiet >= 2 or (quiet >= 1 and change < 1e-3 * rtol)):
                break
        prev = H
    n_steps = sim.step_index - k0
    return FRFPoint(
        w=float(w), H=complex(H), input_amplitude=fi.amplitude if fi else float("nan"),
        output_amplitude=fo.amplitude if fo else float("nan"), settle_time=(n_steps - n_win) * h,
        simulated_time=n_steps * h, converged=stable and (quiet >= 2 or (quiet >= 1 and change < 1e-3 * rtol)),
        change=float(change), steps=n_steps,
        wall_time=time.perf_counter() - t_start, stable=stable)


# --------------------------------------------------------------------------- parallel execution
def parallel_map(fn: Callable, items: Sequence, cluster=None, progress: bool = False, desc: str = "",
                 ssp=None, label: Optional[Callable[[Any], str]] = None) -> list:
    """``[fn(x) for x in items]``, serially or on Dask.

    Parameters
    ----------
    cluster : None, "local", int, str, or dask.distributed.Client
        ``None``: serial in this process. ``"local"`` or an int: a
        ``LocalCluster`` with that many process workers (``"local"``: one per
        core), started and closed here. Another string: the address of a
        running scheduler. A ``Client``: used as is.
    ssp : path, optional
        The package that ``fn`` or the items name in a dataclass field ``ssp``: on
        Dask its bytes are sent to the workers, which run it from their own copy
        (:mod:`cosim.analysis.cluster`), so that a relative path, or a worker on another
        machine, is no obstacle.
    label : callable, optional
        ``label(item)`` names a point in an error message about points that did not
        finish on the cluster.
    """
    items = list(items)
    if cluster is None:
        out = []
        bar = progress_bar(len(items), progress, desc)
        for x in items:
            out.append(fn(x))
            bar.update(1)
        bar.close()
        return out
    from cosim.analysis.cluster import dask_map

    return dask_map(fn, items, cluster, ssp=ssp, progress=progress, desc=desc, label=label)


# --------------------------------------------------------------------------- stepped sine
@dataclass(frozen=True)
class _SineJob:
    ssp: str
    input: str
    output: str
    source: str
    amplitude: float
    axis: Optional[int]
    parameter_set: Any
    start_values: Mapping[str, Any]
    step_size: Optional[float]
    scheme: Optional[str]
    periods: int
    rtol: float
    max_time: float

    def __call__(self, w: float) -> FRFPoint:
        from cosim.master.simulation import Simulation

        sv = dict(self.start_values)
        sv.update({f"{self.source}.signal": "sine", f"{self.source}.frequency": float(w),
                   f"{self.source}.amplitude": float(self.amplitude)})
        if self.axis is not None:
            sv[f"{self.source}.axis"] = int(self.axis)
        with Simulation(self.ssp, step_size=self.step_size, scheme=self.scheme, parameter_set=self.parameter_set,
                        start_values=sv, output=[self.input, self.output]) as sim:
            sim.initialize()
            return measure_sine(sim, self.input, self.output, w, periods=self.periods, rtol=self.rtol,
                                max_time=self.max_time)


def stepped_sine(ssp, input: str, output: str, w: Sequence[float], *, source: str = "excitation",
                 amplitude: float = 1e-5, axis: Optional[int] = None, parameter_set=None,
                 start_values: Optional[Mapping[str, Any]] = None, step_size: Optional[float] = None,
                 scheme: Optional[str] = None, periods: int = 2, rtol: float = 2e-5, max_time: float = 60.0,
                 cluster=None, progress: bool = False) -> FRF:
    """Stepped-sine frequency response ``output / input`` of an SSP system.

    Parameters
    ----------
    ssp : path
        The system (``.ssp`` or folder with its FMUs).
    input, output : str
        Recorded variables, ``"component.variable"``; ``input`` is normally an
        output of the source (e.g. ``excitation.base.pose[1]``).
    w : sequence of float
        Angular frequencies [rad/s].
    source : str
        The component whose ``signal``, ``frequency``, ``amplitude`` (and ``axis``)
        parameters are set per point.
    amplitude : float
        Excitation amplitude (small enough for a linear response, e.g. no force
        saturation).
    parameter_set, start_values, step_size, scheme
        As for :func:`cosim.simulate_ssp`.
    periods, rtol, max_time
        See :func:`measure_sine`.
    cluster
        See :func:`parallel_map` (``None``: serial).

    Returns
    -------
    FRF
        With one :class:`FRFPoint` per frequency. A point whose response grew
        without bound has ``stable=False`` and ``H = nan``.
    """
    job = _SineJob(str(ssp), input, output, source, amplitude, axis, parameter_set, dict(start_values or {}),
                   step_size, scheme, periods, rtol, max_time)
    t0 = time.perf_counter()
    points = parallel_map(job, [float(x) for x in w], cluster=cluster, progress=progress,
                          desc=f"stepped sine {output}", ssp=job.ssp, label=lambda x: f"w = {x:g} rad/s")
    H = np.array([p.H if p.stable else complex("nan") for p in points])
    return FRF(input, output, "stepped-sine", np.array([p.w for p in points]), H, points=points,
               info={"amplitude": amplitude, "source": source, "wall_time_s": time.perf_counter() - t0,
                     "cpu_time_s": float(sum(p.wall_time for p in points)),
                     "simulated_time_s": float(sum(p.simulated_time for p in points)),
                     "all_converged": all(p.converged for p in points)})
