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
* :func:`broadband`: one long co-simulation with a periodic random multisine,
  H1 estimate (``scipy.signal.csd / welch``) with coherence.
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence

import numpy as np

from .metrics import fit_sine, h1_estimate

__all__ = ["FRFPoint", "FRF", "measure_sine", "stepped_sine", "broadband", "parallel_map"]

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
    """Run an initialised :class:`cosim.master.Simulation` driven at ``w`` to its steady state.

    The run advances by windows of whole periods (at least ``periods`` periods and
    ``min_window`` seconds); after each window the fundamentals of ``input`` and
    ``output`` at ``w`` are fitted by least squares (:func:`cosim.metrics.fit_sine`)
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
        (:mod:`cosim.cluster`), so that a relative path, or a worker on another
        machine, is no obstacle.
    label : callable, optional
        ``label(item)`` names a point in an error message about points that did not
        finish on the cluster.
    """
    items = list(items)
    if cluster is None:
        out = []
        bar = _bar(len(items), progress, desc)
        for x in items:
            out.append(fn(x))
            bar.update(1)
        bar.close()
        return out
    from .cluster import dask_map

    return dask_map(fn, items, cluster, ssp=ssp, progress=progress, desc=desc, label=label)


class _NoBar:
    def update(self, n):
        pass

    def close(self):
        pass


def _bar(total, progress, desc):
    if not progress:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="pt", leave=False)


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
        from .master import Simulation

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


# --------------------------------------------------------------------------- broadband
def broadband(ssp, input: str, output: str, *, w_min: float = 2.0, w_max: float = 1000.0, rms: float = 1e-5,
              lines: int = 200, seed: int = 1, periods: int = 4, settle_periods: int = 1, source: str = "excitation",
              axis: Optional[int] = None, parameter_set=None, start_values: Optional[Mapping[str, Any]] = None,
              step_size: Optional[float] = None, scheme: Optional[str] = None) -> FRF:
    """Broadband frequency response by a periodic random multisine and the H1 estimate.

    The source plays a multisine of ``lines`` lines between ``w_min`` and ``w_max``
    (seeded, periodic with period ``P = 2 pi / w0``). After ``settle_periods``
    periods the run goes on for ``periods`` more; Welch averaging with one period
    per segment and a rectangular window puts the frequency bins exactly on the
    multisine's lines, so there is no leakage. Returned are the excited lines:
    ``H = S_uy / S_uu`` and the coherence.
    """
    from .master import Simulation

    sv = dict(start_values or {})
    sv.update({f"{source}.signal": "random", f"{source}.random.rms": float(rms),
               f"{source}.random.w_min": float(w_min), f"{source}.random.w_max": float(w_max),
               f"{source}.random.lines": int(lines), f"{source}.random.seed": int(seed)})
    if axis is not None:
        sv[f"{source}.axis"] = int(axis)
    from stewart_excitation.multisine import RandomMultisine

    from .master import DEFAULT_STEP_SIZE
    from .ssp import read_ssd

    h = float(step_size or read_ssd(ssp).settings.step_size or DEFAULT_STEP_SIZE)
    # the period: a whole number of steps, with its fundamental at or below w_min
    n_per = int(math.ceil(2 * math.pi / (w_min * h)))
    P = n_per * h
    ms = RandomMultisine(rms=rms, w_min=w_min, w_max=w_max, n_lines=lines, seed=seed, period=P)
    sv[f"{source}.random.period"] = P
    t0 = time.perf_counter()
    with Simulation(ssp, step_size=h, scheme=scheme, parameter_set=parameter_set, start_values=sv,
                    output=[input, output]) as sim:
        sim.initialize()
        sim.advance(n_per * (settle_periods + periods))
        res = sim.result
    u = res[input][1 + n_per * settle_periods:]
    y = res[output][1 + n_per * settle_periods:]
    w, H, coh = h1_estimate(u, y, h, nperseg=n_per, window="boxcar")
    lines_w = np.asarray(ms.frequencies)
    idx = np.array([int(np.argmin(np.abs(w - wl))) for wl in lines_w])
    return FRF(input, output, "broadband-H1", w[idx], H[idx], coherence=coh[idx],
               info={"rms": rms, "lines": lines, "seed": seed, "period_s": P, "periods_averaged": periods,
                     "wall_time_s": time.perf_counter() - t0})
