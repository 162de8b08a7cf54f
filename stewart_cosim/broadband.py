"""Broadband frequency response of the platform by a periodic random multisine.

The excitation FMU plays the multisine of :class:`stewart_excitation.multisine.RandomMultisine`
(its ``random.*`` parameters); the response is the H1 estimate
(:func:`cosim.analysis.metrics.h1_estimate`) read at the multisine's lines.
"""
from __future__ import annotations

import math
import time
from typing import Any, List, Mapping, Optional, Sequence

import numpy as np

from cosim.analysis.frequency import FRF
from cosim.analysis.metrics import h1_estimate

__all__ = ["broadband", "broadband_outputs"]


def broadband(ssp, input: str, output: str, **kwargs) -> FRF:
    """Broadband frequency response by a periodic random multisine and the H1 estimate.

    The source plays a multisine of ``lines`` lines between ``w_min`` and ``w_max``
    (seeded, periodic with period ``P = 2 pi / w0``). After ``settle_periods``
    periods the run goes on for ``periods`` more; Welch averaging with one period
    per segment and a rectangular window puts the frequency bins exactly on the
    multisine's lines, so there is no leakage. Returned are the excited lines:
    ``H = S_uy / S_uu`` and the coherence. The keywords are those of :func:`broadband_outputs`.
    """
    return broadband_outputs(ssp, input, [output], **kwargs)[0]


def broadband_outputs(ssp, input: str, outputs: Sequence[str], *, w_min: float = 2.0, w_max: float = 1000.0,
                      rms: float = 1e-5, lines: int = 200, seed: int = 1, periods: int = 4, settle_periods: int = 1,
                      source: str = "excitation", axis: Optional[int] = None, parameter_set=None,
                      start_values: Optional[Mapping[str, Any]] = None, step_size: Optional[float] = None,
                      scheme: Optional[str] = None) -> List[FRF]:
    """:func:`broadband` for several outputs of one run: one :class:`FRF` per output, in their order.

    One run excites every line at once, so a column of a MIMO frequency response
    (one input, all outputs read) costs one run.
    """
    from cosim.master.simulation import Simulation

    sv = dict(start_values or {})
    sv.update({f"{source}.signal": "random", f"{source}.random.rms": float(rms),
               f"{source}.random.w_min": float(w_min), f"{source}.random.w_max": float(w_max),
               f"{source}.random.lines": int(lines), f"{source}.random.seed": int(seed)})
    if axis is not None:
        sv[f"{source}.axis"] = int(axis)
    from stewart_excitation.multisine import RandomMultisine

    from cosim.master.simulation import DEFAULT_STEP_SIZE
    from cosim.ssp import read_ssd

    h = float(step_size or read_ssd(ssp).settings.step_size or DEFAULT_STEP_SIZE)
    # the period: a whole number of steps, with its fundamental at or below w_min
    n_per = int(math.ceil(2 * math.pi / (w_min * h)))
    P = n_per * h
    ms = RandomMultisine(rms=rms, w_min=w_min, w_max=w_max, n_lines=lines, seed=seed, period=P)
    sv[f"{source}.random.period"] = P
    t0 = time.perf_counter()
    with Simulation(ssp, step_size=h, scheme=scheme, parameter_set=parameter_set, start_values=sv,
                    output=[input, *outputs]) as sim:
        sim.initialize()
        sim.advance(n_per * (settle_periods + periods))
        res = sim.result
    u = res[input][1 + n_per * settle_periods:]
    lines_w = np.asarray(ms.frequencies)
    out = []
    wall = time.perf_counter() - t0
    for output in outputs:
        y = res[output][1 + n_per * settle_periods:]
        w, H, coh = h1_estimate(u, y, h, nperseg=n_per, window="boxcar")
        idx = np.array([int(np.argmin(np.abs(w - wl))) for wl in lines_w])
        out.append(FRF(input, output, "broadband-H1", w[idx], H[idx], coherence=coh[idx],
                       info={"rms": rms, "lines": lines, "seed": seed, "period_s": P, "periods_averaged": periods,
                             "wall_time_s": wall}))
    return out
