"""The platform's parameters as a flat table of named arrays (FMI/SSP names).

One table serves every boundary that lists parameters: the plant FMU's
parameters, the controller FMU's model parameters (``model.`` prefix), the SSP
parameter sets and ``stewart-cosim params --json``. No FMI imports here.

Names follow ``fmus/INTERFACE.md``: ``geometry.base_joint[i,j]``,
``payload.mass``, ``leg.upper.com_distance``, ...
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, Iterator, List, Mapping, Tuple

import numpy as np

from .params import ParameterError, Platform

__all__ = ["ParamSpec", "PLATFORM_PARAMETERS", "B_PARAMETERS", "platform_values", "platform_from_values",
           "scalar_names", "scalars", "INERTIA_PARAMETERS"]


@dataclass(frozen=True)
class ParamSpec:
    """One named parameter array."""

    name: str
    shape: Tuple[int, ...]
    unit: str
    description: str
    path: Tuple[str, ...]  #: where it sits in :meth:`Platform.to_dict`
    min: float | None = None

    def scalar_names(self) -> List[str]:
        """FMI structured names of the elements, row-major (``name``, ``name[i]``, ``name[i,j]``)."""
        if self.shape == ():
            return [self.name]
        if len(self.shape) == 1:
            return [f"{self.name}[{i + 1}]" for i in range(self.shape[0])]
        return [f"{self.name}[{i + 1},{j + 1}]" for i in range(self.shape[0]) for j in range(self.shape[1])]


PLATFORM_PARAMETERS: List[ParamSpec] = [
    ParamSpec("geometry.base_joint", (6, 3), "m", "Base joint centre in frame B", ("geometry", "base_joint")),
    ParamSpec("geometry.payload_joint", (6, 3), "m", "Payload joint centre in frame P", ("geometry", "payload_joint")),
    ParamSpec("geometry.home_position", (3,), "m", "Position of P's origin in O at the home pose",
              ("geometry", "home_position")),
    ParamSpec("payload.mass", (), "kg", "Payload mass", ("payload", "mass"), 0.0),
    ParamSpec("payload.com", (3,), "m", "Payload centre of mass in P", ("payload", "com")),
    ParamSpec("payload.inertia", (3, 3), "kg.m2", "Payload inertia tensor about its centre of mass, P axes",
              ("payload", "inertia")),
    ParamSpec("leg.stiffness", (6,), "N/m", "Leg spring stiffness", ("leg", "stiffness"), 0.0),
    ParamSpec("leg.damping", (6,), "N.s/m", "Leg damping", ("leg", "damping"), 0.0),
    ParamSpec("leg.free_length", (6,), "m", "Leg spring free length", ("leg", "free_length"), 0.0),
    ParamSpec("leg.upper.mass", (), "kg", "Mass of each mover (upper leg)", ("leg", "upper", "mass"), 0.0),
    ParamSpec("leg.upper.com_distance", (), "m", "Distance from the payload joint to the mover's centre of mass",
              ("leg", "upper", "com_distance"), 0.0),
    ParamSpec("leg.upper.inertia_axial", (), "kg.m2", "Axial moment of inertia of the mover about its centre of mass",
              ("leg", "upper", "inertia_axial"), 0.0),
    ParamSpec("leg.upper.inertia_transverse", (), "kg.m2",
              "Transverse moment of inertia of the mover about its centre of mass",
              ("leg", "upper", "inertia_transverse"), 0.0),
    ParamSpec("leg.lower.mass", (), "kg", "Mass of each stator (lower leg)", ("leg", "lower", "mass"), 0.0),
    ParamSpec("leg.lower.com_distance", (), "m", "Distance from the base joint to the stator's centre of mass",
              ("leg", "lower", "com_distance"), 0.0),
    ParamSpec("leg.lower.inertia_axial", (), "kg.m2", "Axial moment of inertia of the stator about its centre of mass",
              ("leg", "lower", "inertia_axial"), 0.0),
    ParamSpec("leg.lower.inertia_transverse", (), "kg.m2",
              "Transverse moment of inertia of the stator about its centre of mass",
              ("leg", "lower", "inertia_transverse"), 0.0),
    ParamSpec("gravity", (3,), "m/s2", "Gravitational acceleration in O", ("gravity",)),
]

#: the parameters that determine the mass matrix and H_p (what B = J_p^-1 H_p needs)
INERTIA_PARAMETERS: List[ParamSpec] = [
    p for p in PLATFORM_PARAMETERS if p.name.startswith(("geometry.", "payload.", "leg.upper.", "leg.lower."))
]

#: rows 1-3 of B map leg forces to translational, rows 4-6 to angular accelerations
B_PARAMETERS: List[Tuple[str, str]] = [
    (f"B[{i + 1},{j + 1}]", "1/kg" if i < 3 else "1/(kg.m)") for i in range(6) for j in range(6)
]


def _get(d: Mapping, path):
    for k in path:
        d = d[k]
    return d


def _set(d: Dict, path, value):
    for k in path[:-1]:
        d = d.setdefault(k, {})
    d[path[-1]] = value


def platform_values(platform: Platform, specs=PLATFORM_PARAMETERS) -> Dict[str, np.ndarray]:
    """``{name: array}`` of a platform's parameters."""
    d = platform.to_dict()
    return {p.name: np.asarray(_get(d, p.path), dtype=float).reshape(p.shape) for p in specs}


def platform_from_values(values: Mapping[str, np.ndarray], defaults: Platform | None = None) -> Platform:
    """Build a :class:`Platform` from ``{name: array}``; names missing are taken from ``defaults``."""
    d = (defaults or Platform.from_calibration()).to_dict()
    for p in PLATFORM_PARAMETERS:
        if p.name in values:
            v = np.asarray(values[p.name], dtype=float).reshape(p.shape)
            _set(d, p.path, v.item() if p.shape == () else v.tolist())
    try:
        return Platform.from_dict(d)
    except ParameterError as e:
        # Platform checks some table parameters as one (leg.lower.inertia = [axial, transverse]): name the
        # table parameter that is out of range, as the FMUs' users know it
        parts = [p for p in PLATFORM_PARAMETERS if p.name.startswith(e.name + "_")]
        if any(p.name == e.name for p in PLATFORM_PARAMETERS) or not parts:
            raise
        def bad(p):
            v = np.asarray(values.get(p.name, np.nan), dtype=float)
            return not (np.all(np.isfinite(v)) and np.all(v >= 0.0))
        culprit = next((p for p in parts if p.name in values and bad(p)), parts[0])
        value = np.asarray(values.get(culprit.name, np.nan), dtype=float)
        raise ParameterError(culprit.name, value.item() if value.size == 1 else value.tolist(), e.valid) from None


def scalar_names(specs=PLATFORM_PARAMETERS, prefix: str = "") -> List[str]:
    """Every scalar FMI name of the table (with an optional prefix such as ``model.``)."""
    return [prefix + n for p in specs for n in p.scalar_names()]


def scalars(platform: Platform, specs=PLATFORM_PARAMETERS, prefix: str = "") -> Iterator[Tuple[str, float, str]]:
    """``(name, value, unit)`` for every scalar parameter of a platform."""
    vals = platform_values(platform, specs)
    for p in specs:
        for n, v in zip(p.scalar_names(), np.ravel(vals[p.name])):
            yield prefix + n, float(v), p.unit
