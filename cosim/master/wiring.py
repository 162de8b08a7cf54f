"""The Simulation's wiring: the bus, the ports of each FMU, the exchange of values, and the checks of
what is connected and in what order the FMUs step.

A mixin of :class:`cosim.master.simulation.Simulation`; it holds no state of its own.
"""
from __future__ import annotations

import logging
from typing import Any, Dict, List, Sequence

import numpy as np

from cosim.errors import close_matches
from cosim.master.coupling import Endpoint, Link, variable_unit
from cosim.errors import ConnectionCheckError, SSPError, UnknownVariableError
from cosim.fmi.components import why_not_carried
from cosim.fmi.fmi2 import double_pointer, int_pointer, vr_array
from cosim.master.recording import BusLayout


__all__ = ["Wiring"]

_log = logging.getLogger(__name__)


class _Port:
    """Preallocated exchange buffers of one FMU (built once, used every step)."""

    __slots__ = ("index", "instance", "real_in_src", "real_in_buf", "real_in_vr", "real_in_n", "real_in_ptr",
                 "transform", "disc_in", "real_out_vr", "real_out_n", "real_out_ptr", "disc_out",
                 "set_args", "get_args", "comp")


class _Failed(Exception):
    """Internal: a raw FMI call in the loop returned > fmi2Warning."""

    def __init__(self, index: int, function: str, status: int, k: int):
        self.index, self.function, self.status, self.k = index, function, status, k


class Wiring:
    """The bus and the ports (built once at set-up, used every step)."""

    # ------------------------------------------------------------------ bus layout and ports
    def _variable(self, comp: str, name: str):
        return next((v for v in self.model_descriptions[comp].modelVariables if v.name == name), None)

    def _requested(self) -> List[str]:
        names: List[str] = []
        for o in self._observers:
            names += list(o.requested_variables())
        return names

    def _build_layout(self) -> None:
        layout = BusLayout()
        self._fetch_real: Dict[str, List[Any]] = {c: [] for c in self.component_names}
        self._fetch_disc: Dict[str, Dict[str, List[Any]]] = {c: {"Integer": [], "Boolean": []}
                                                             for c in self.component_names}
        extra: Dict[str, List[Any]] = {c: [] for c in self.component_names}
        system_connectors = {c.name: c for c in self.structure.system.connectors}
        for name in self._requested():
            comp = next((c for c in sorted(self.component_names, key=len, reverse=True)
                         if name.startswith(c + ".")), None)
            if comp is None:
                if name in system_connectors:
                    continue
                raise UnknownVariableError(name, close_matches(name, self._all_names()))
            v = self._variable(comp, name[len(comp) + 1:])
            why = None if v is not None else why_not_carried(self.model_descriptions[comp], name[len(comp) + 1:])
            if why:
                raise UnknownVariableError(name, reason=f"component {comp!r}: variable {name[len(comp) + 1:]!r} "
                                                        f"{why}; it cannot be recorded.")
            if v is None:
                raise UnknownVariableError(name, close_matches(name, self._all_names()),
                                           reason=f"component {comp!r} has no variable {name[len(comp) + 1:]!r}.")
            if v.type == "String":
                raise UnknownVariableError(name, reason=f"{name} is a String; only numbers can be recorded.")
            if v.causality != "output" and v not in extra[comp]:
                extra[comp].append(v)
        for comp in self.component_names:
            md = self.model_descriptions[comp]
            chosen = [v for v in md.modelVariables if v.causality == "output" and v.type != "String"]
            chosen += [v for v in extra[comp] if v not in chosen]
            for t in ("Real", "Integer", "Boolean"):
                for v in chosen:
                    vt = "Integer" if v.type == "Enumeration" else v.type
                    if vt != t:
                        continue
                    layout.add(f"{comp}.{v.name}", vt, variable_unit(v))
                    (self._fetch_real[comp] if t == "Real" else self._fetch_disc[comp][t]).append(v)
                    if v.causality == "output":
                        layout.default.append(f"{comp}.{v.name}")
        self._system_slots: Dict[str, int] = {}
        for c in self.structure.system.connectors:
            if c.kind == "input":
                self._system_slots[c.name] = layout.add(c.name, c.type or "Real", c.unit)
        for l in self.links:
            if l.target.component is None:
                layout.aliases[l.target.name] = layout.index(str(l.source))
        self._layout = layout

    def _all_names(self) -> List[str]:
        names = [f"{c}.{v.name}" for c in self.component_names for v in self.model_descriptions[c].modelVariables]
        return names + [c.name for c in self.structure.system.connectors]

    def _build_ports(self) -> None:
        layout = self._layout
        self._bus = np.zeros(len(layout), dtype=np.float64)
        self._ports: Dict[str, _Port] = {}
        links_to: Dict[str, List[Link]] = {c: [] for c in self.component_names}
        for l in self.links:
            if l.target.component is not None:
                links_to[l.target.component].append(l)
        for i, inst in enumerate(self._instances):
            comp = inst.name
            p = _Port()
            p.index, p.instance, p.comp = i, inst, inst.component
            # inputs (Real)
            # inputs sorted by their source slot: the value-reference array may be in any order,
            # and sources that come out consecutive are passed to fmi2SetReal straight from the bus
            real = sorted((l for l in links_to[comp] if l.type == "Real"), key=lambda l: layout.index(str(l.source)))
            p.real_in_n = len(real)
            if real:
                src = np.array([layout.index(str(l.source)) for l in real], dtype=np.intp)
                p.real_in_vr = vr_array([inst.variables[l.target.name].valueReference for l in real])
                identity = all(l.is_identity for l in real)
                p.transform = None if identity else (np.array([l.factor for l in real]),
                                                     np.array([l.offset for l in real]))
                if identity and np.array_equal(src, np.arange(src[0], src[0] + len(src))):
                    p.real_in_src = p.real_in_buf = None  # zero copy
                    p.real_in_ptr = double_pointer(self._bus, int(src[0]))
                else:
                    p.real_in_src = src
                    p.real_in_buf = np.zeros(len(real))
                    p.real_in_ptr = double_pointer(p.real_in_buf)
                p.set_args = (inst.component, p.real_in_vr, len(real), p.real_in_ptr)
            else:
                p.real_in_src = p.real_in_buf = p.real_in_vr = p.real_in_ptr = p.set_args = p.transform = None
            # inputs (Integer, Boolean)
            disc_in = []
            for t in ("Integer", "Boolean"):
                ls = [l for l in links_to[comp] if ("Integer" if l.type == "Enumeration" else l.type) == t]
                if ls:
                    ibuf = np.zeros(len(ls), dtype=np.int32)
                    disc_in.append((t, np.array([layout.index(str(l.source)) for l in ls], dtype=np.intp),
                                    np.zeros(len(ls)), ibuf,
                                    (inst.component, vr_array([inst.variables[l.target.name].valueReference
                                                               for l in ls]), len(ls), int_pointer(ibuf))))
            p.disc_in = disc_in or None
            # outputs (Real): one fmi2GetReal into the bus slice
            fr = self._fetch_real[comp]
            p.real_out_n = len(fr)
            if fr:
                offset = layout.index(f"{comp}.{fr[0].name}")
                p.real_out_vr = vr_array([v.valueReference for v in fr])
                p.real_out_ptr = double_pointer(self._bus, offset)
                p.get_args = (inst.component, p.real_out_vr, len(fr), p.real_out_ptr)
            else:
                p.real_out_vr = p.real_out_ptr = p.get_args = None
            disc_out = []
            for t in ("Integer", "Boolean"):
                vs = self._fetch_disc[comp][t]
                if vs:
                    offset = layout.index(f"{comp}.{vs[0].name}")
                    ibuf = np.zeros(len(vs), dtype=np.int32)
                    disc_out.append((t, ibuf, self._bus[offset:offset + len(vs)],
                                     (inst.component, vr_array([v.valueReference for v in vs]), len(vs),
                                      int_pointer(ibuf))))
            p.disc_out = disc_out or None
            self._ports[comp] = p
        by_name = {p.instance.name: p for p in self._ports.values()}
        self._step_ports = [by_name[c] for c in self.order]
        self._init_ports = [by_name[c] for c in self.init_order]

    # ------------------------------------------------------------------ exchange helpers (slow path)
    def _push(self, p: _Port, k: int) -> None:
        """Gather a component's connected inputs from the bus and set them."""
        bus = self._bus
        if p.real_in_n:
            if p.real_in_src is not None:
                bus.take(p.real_in_src, out=p.real_in_buf, mode="clip")
            if p.transform is not None:
                np.multiply(p.real_in_buf, p.transform[0], out=p.real_in_buf)
                np.add(p.real_in_buf, p.transform[1], out=p.real_in_buf)
            status = p.instance.functions["fmi2SetReal"](*p.set_args)
            if status > 1:
                raise _Failed(p.index, "fmi2SetReal", status, k)
        if p.disc_in is not None:
            self._push_discrete(p, k)

    def _push_discrete(self, p: _Port, k: int) -> None:
        for t, src, fbuf, ibuf, args in p.disc_in:
            self._bus.take(src, out=fbuf, mode="clip")
            if t == "Boolean":
                np.not_equal(fbuf, 0.0, out=fbuf)
            np.copyto(ibuf, fbuf, casting="unsafe")
            status = p.instance.functions[f"fmi2Set{t}"](*args)
            if status > 1:
                raise _Failed(p.index, f"fmi2Set{t}", status, k)

    def _fetch(self, p: _Port, k: int) -> None:
        """Read a component's outputs (and recorded variables) into the bus."""
        if p.get_args is not None:
            status = p.instance.functions["fmi2GetReal"](*p.get_args)
            if status > 1:
                raise _Failed(p.index, "fmi2GetReal", status, k)
        if p.disc_out is not None:
            self._fetch_discrete(p, k)

    def _fetch_discrete(self, p: _Port, k: int) -> None:
        for t, ibuf, view, args in p.disc_out:
            status = p.instance.functions[f"fmi2Get{t}"](*args)
            if status > 1:
                raise _Failed(p.index, f"fmi2Get{t}", status, k)
            np.copyto(view, ibuf)

    def _check_unconnected(self) -> None:
        fed = {l.target for l in self.links}
        loose = []
        for comp in self.component_names:
            for v in self.model_descriptions[comp].modelVariables:
                if v.causality == "input" and Endpoint(comp, v.name) not in fed and (comp, v.name) not in self._values:
                    loose.append((f"{comp}.{v.name}", v.start))
        self.warnings = list(self._connection_warnings) + list(self._binding_warnings) + [
            f"input {n} is not connected and no value is set for it; it keeps its start value {s}"
            for n, s in loose]
        for n, s in loose:
            _log.info("input %s is not connected; it keeps its start value %s", n, s)
        if self.strict and loose:
            raise ConnectionCheckError([
                f"input {n} is not connected and no value is set for it (start value {s}); connect it, or set "
                f"it deliberately with start_values={{{n!r}: ...}} or a parameter binding" for n, s in loose])

    def _check_order(self, order: Sequence[str], from_ssd: bool = False) -> None:
        names = set(self.component_names)
        unknown = [n for n in order if n not in names]
        missing = [n for n in self.component_names if n not in order]
        dupes = sorted({n for n in order if list(order).count(n) > 1})
        if unknown or missing or dupes:
            parts = []
            if unknown:
                parts.append("unknown components " + ", ".join(
                    f"{n!r}" + (f" (did you mean {close_matches(n, names)[0]!r}?)" if close_matches(n, names) else "")
                    for n in unknown))
            if missing:
                parts.append(f"missing {missing}")
            if dupes:
                parts.append(f"repeated {dupes}")
            message = "the stepping order must name every component exactly once: " + "; ".join(parts)
            if from_ssd:  # a hand edit of the SSD, typically: say where, and what to do
                raise SSPError(message + ". Fix the stepping-order annotation (its step elements) to list the "
                               "system's components, or delete it to let the master derive the order from the "
                               "connections", file=self.structure.origin,
                               element="ssc:Annotation")
            raise ValueError(message)

    def _initial_exchange(self) -> None:
        for p in self._init_ports:
            self._fetch(p, 0)
        max_passes = len(self._init_ports) + 1
        for _ in range(max_passes):
            before = self._bus.copy()
            for p in self._init_ports:
                self._push(p, 0)
                self._fetch(p, 0)
            if np.array_equal(before, self._bus, equal_nan=True):
                return
        if not self._init_loop_solvers:  # else the loops are solved next, by iteration
            _log.warning("initial values did not settle after %d exchanges (an algebraic loop in initialization "
                         "mode?); continuing with the last values", max_passes)
