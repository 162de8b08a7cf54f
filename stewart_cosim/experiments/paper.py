"""The paper's section-4 experiments (Figs. 6-9) as data, and what they measure.

Each experiment names the SSP parameter sets and start values it runs with
(``ssp/resources/sets/*.ssv``), so the same experiment runs on any system that
follows ``fmus/INTERFACE.md`` (a vendor plant or controller swapped into the SSP).
Variable names are those of the default system: components ``plant``,
``controller``, ``excitation``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, List, Mapping, Optional, Tuple

import numpy as np

from stewart_ladrc.law import LADRCParams

__all__ = [
    "BASE_X", "PAYLOAD_X", "FORCES", "Curve", "FIG6", "FIG9", "TimeRun", "FIG7", "FIG8", "FIG8_EDGES",
    "fig6_frequencies", "TUNINGS", "FIG8_FINE_STEP", "FIG8_FINE_STOP",
]

BASE_X = "excitation.base.pose[1]"
PAYLOAD_X = "plant.payload.pose[1]"
FORCES = [f"controller.leg.force[{i}]" for i in range(1, 7)]
COMMANDS = [f"controller.leg.force_command[{i}]" for i in range(1, 7)]

#: the three tunings of Fig. 6, (w_o, w_c) [rad/s]
TUNINGS = {"ladrc_100_100": (100.0, 100.0), "ladrc_500_100": (500.0, 100.0), "ladrc_500_500": (500.0, 500.0)}


@dataclass(frozen=True)
class Curve:
    """One frequency-response curve: base x to payload x."""

    name: str
    label: str
    parameter_sets: Tuple[str, ...]
    controller: Optional[LADRCParams]  #: the tuning, for the analytic loop (None: passive)
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    paper: str = ""  #: the curve in the paper


FIG6: List[Curve] = [
    Curve("passive", "passive (open loop)", ("passive",), None, paper="Fig. 6 blue"),
    Curve("ladrc_100_100", "LADRC w_o=100, w_c=100", ("ladrc_100_100",), LADRCParams(100.0, 100.0), paper="Fig. 6 red"),
    Curve("ladrc_500_100", "LADRC w_o=500, w_c=100", ("ladrc_500_100",), LADRCParams(500.0, 100.0),
          paper="Fig. 6 orange"),
    Curve("ladrc_500_500", "LADRC w_o=500, w_c=500", ("ladrc_500_500",), LADRCParams(500.0, 500.0),
          paper="Fig. 6 purple"),
]

FIG9: List[Curve] = [
    Curve("x1", "model exact", ("ladrc_500_500",), LADRCParams(500.0, 500.0), paper="Fig. 9"),
    Curve("x0.2", "model mass, inertia x0.2", ("ladrc_500_500", "model_x0.2"), LADRCParams(500.0, 500.0), 0.2, 0.2,
          paper="Fig. 9"),
    Curve("x5", "model mass, inertia x5", ("ladrc_500_500", "model_x5"), LADRCParams(500.0, 500.0), 5.0, 5.0,
          paper="Fig. 9"),
]


def fig6_frequencies(points: int = 31) -> np.ndarray:
    """Log-spaced 1 to 1000 rad/s (the paper's range)."""
    return np.geomspace(1.0, 1000.0, points)


@dataclass(frozen=True)
class TimeRun:
    """A time-domain run: parameter sets, start values, stop time, recorded variables."""

    name: str
    parameter_sets: Tuple[str, ...]
    stop_time: float
    start_values: Mapping[str, Any] = field(default_factory=dict)
    output: Tuple[str, ...] = (BASE_X, PAYLOAD_X) + tuple(FORCES) + tuple(COMMANDS)


#: Fig. 7: base x sine 1e-4 m at 60.6 rad/s, open vs closed loop (500, 500)
FIG7 = {
    "open": TimeRun("fig7_open", ("passive", "sine_60.6"), 8.0),
    "closed": TimeRun("fig7_closed", ("ladrc_500_500", "sine_60.6"), 2.0),
}

#: Fig. 8: base x rectangular pulse 1e-3 m, 1 ms wide, at t = 0.1 s (ideal edges), open vs closed (500, 500)
FIG8 = {
    "open": TimeRun("fig8_open", ("passive", "shock"), 5.0),
    "closed": TimeRun("fig8_closed", ("ladrc_500_500", "shock"), 1.0),
}

#: The pulse-edge study. At 2 kHz the 1 ms pulse spans two communication steps and an
#: edge shorter than a step is invisible to the plant's hold (its samples fall on the
#: flat parts), so the study runs the whole loop at 40 kHz (controller included, with
#: sample_period = step: the exact discrete ESO and pole-mapped gains keep the
#: closed-loop poles of the 2 kHz design) and compares edge models there.
FIG8_FINE_STEP = 2.5e-5
#: edge durations [s] of the pulse (0: ideal rectangle)
FIG8_EDGES = (0.0, 2.5e-4, 5e-4)
#: stop times of the fine runs [s]: long enough for the peaks and the closed-loop settling
FIG8_FINE_STOP = {"open": 0.3, "closed": 0.25}
