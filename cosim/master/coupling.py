"""How the components of a system are coupled: connection checks and the stepping order.

:func:`resolve_connections` turns the SSD's connections into directed
source -> target links between FMU variables (and system connectors) and collects
*every* problem it finds before anything is instantiated: causality, type, unit,
an input with two sources, names that do not exist. :func:`unconnected_inputs`
lists the FMU inputs no connection feeds. :func:`stepping_order` and
:func:`dataflow_order` derive the order in which a Gauss-Seidel master steps the
components and in which the initial values are exchanged.

Nothing here calls an FMU; the functions work on model descriptions only.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Sequence, Set, Tuple

from cosim.errors import close_matches  # re-exported: it lived here before 0.3
from cosim.fmi.components import why_not_carried
from cosim.ssp import Connection, SystemStructure, Unit

__all__ = [
    "Endpoint",
    "Link",
    "resolve_connections",
    "unconnected_inputs",
    "stepping_order",
    "dataflow_order",
    "variable_unit",
    "close_matches",
]

_KIND_OF_CAUSALITY = {
    "input": "input",
    "output": "output",
    "parameter": "parameter",
    "calculatedParameter": "calculatedParameter",
}


@dataclass(frozen=True)
class Endpoint:
    """One end of a link: a component variable, or a system connector (``component=None``)."""

    component: Optional[str]
    name: str

    def __str__(self) -> str:
        return self.name if self.component is None else f"{self.component}.{self.name}"


@dataclass(frozen=True)
class Link:
    """A checked, directed connection: ``target = factor * source + offset``.

    Attributes
    ----------
    source, target : Endpoint
        Data flows from ``source`` (an FMU output or a system input) to ``target``
        (an FMU input or a system output).
    type : str
        FMI type of both ends (``Real``, ``Integer``, ``Boolean``, ...).
    factor, offset : float
        The connection's ``LinearTransformation`` (1 and 0 when none is declared).
    connection : Connection
        The SSD element it came from.
    """

    source: Endpoint
    target: Endpoint
    type: str
    factor: float
    offset: float
    connection: Connection

    @property
    def is_identity(self) -> bool:
        """True if the link passes values through unchanged."""
        return self.factor == 1.0 and self.offset == 0.0


def variable_unit(variable) -> Optional[str]:
    """The unit of an FMI model variable (its own, else its declared type's)."""
    unit = getattr(variable, "unit", None)
    if unit is None and getattr(variable, "declaredType", None) is not None:
        unit = variable.declaredType.unit
    return unit or None


def _fmu_unit(md, name: Optional[str]) -> Optional[Unit]:
    if name is None:
        return None
    for u in getattr(md, "unitDefinitions", None) or []:
        if u.name == name and u.baseUnit is not None:
            b = u.baseUnit
            return Unit(name=name, kg=b.kg, m=b.m, s=b.s, A=b.A, K=b.K, mol=b.mol, cd=b.cd, rad=b.rad,
                        factor=float(b.factor), offset=float(b.offset))
    return None


@dataclass
class _End:
    endpoint: Endpoint
    kind: str  # input/output/parameter/calculatedParameter
    type: Optional[str]
    unit: Optional[str]
    unit_def: Optional[Unit]


def resolve_connections(structure: SystemStructure, model_descriptions: Mapping[str, object],
                        warnings: Optional[List[str]] = None) -> Tuple[List[Link], List[str]]:
    """Check and orient every connection of the system.

    Rules: a connection joins one output to one input (SSP's start/end naming
    does not fix the direction; the kinds do), or a system input to a component
    input, or a component output to a system output. Both ends have the same
    type. The SSD connector's kind and type agree with the FMU variable's
    causality and type. Units are equal, or equivalent by their definitions
    (``ssd:Units`` or the FMU's ``UnitDefinitions``); different units need a
    ``LinearTransformation`` (checked against the unit definitions when both are
    known) or ``suppressUnitConversion="true"``. The master converts no units
    implicitly. No input has two sources. An Integer connects to an Enumeration
    (FMI 2.0 enumerations are integers). A unit declared on one end only is
    accepted with a warning (tools write such connections).

    Parameters
    ----------
    structure : SystemStructure
        The system.
    model_descriptions : mapping
        ``{component name: fmpy ModelDescription}``.
    warnings : list, optional
        Where to append warnings (a connection whose unit only one end declares).

    Returns
    -------
    links : list of Link
        The valid connections, oriented source -> target.
    problems : list of str
        One readable sentence per problem, naming components and variables.
    """
    system = structure.system
    problems: List[str] = []
    links: List[Link] = []
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in model_descriptions.items()}

    def end(element: Optional[str], connector: str, where: str) -> Optional[_End]:
        if element is None:
            c = system.connector(connector)
            if c is None:
                problems.append(f"{where}: the system has no connector {connector!r}")
                return None
            return _End(Endpoint(None, connector), c.kind, c.type, c.unit, structure.unit(c.unit))
        comp = system.component(element)
        if comp is None:
            problems.append(f"{where}: there is no component {element!r} "
                            f"(components: {[c.name for c in system.components]})")
            return None
        v = variables[element].get(connector)
        if v is None and why_not_carried(model_descriptions[element], connector):
            problems.append(f"{where}: component {element!r}: variable {connector!r} "
                            f"{why_not_carried(model_descriptions[element], connector)}")
            return None
        if v is None:
            hint = close_matches(connector, variables[element])
            problems.append(f"{where}: component {element!r} has no variable {connector!r}"
                            + (f" (did you mean {', '.join(map(repr, hint))}?)" if hint else ""))
            return None
        c = comp.connector(connector)
        kind = _KIND_OF_CAUSALITY.get(v.causality, v.causality)
        vtype = v.type
        unit = variable_unit(v)
        if c is None:
            problems.append(f"{where}: component {element!r} declares no SSD connector {connector!r} "
                            f"(SSP requires one for every connected variable)")
        else:
            if c.kind != kind:
                problems.append(f"{where}: connector {element}.{connector} is declared kind={c.kind!r} in the SSD "
                                f"but the FMU variable has causality={v.causality!r}")
            if c.type is not None and c.type != vtype:
                problems.append(f"{where}: connector {element}.{connector} is declared {c.type} in the SSD "
                                f"but the FMU variable is {vtype}")
            if c.unit is not None:
                if unit is not None and c.unit != unit:
                    problems.append(f"{where}: connector {element}.{connector} declares unit {c.unit!r} "
                                    f"but the FMU variable's unit is {unit!r}")
                unit = c.unit
        unit_def = structure.unit(unit) or _fmu_unit(model_descriptions[element], unit)
        return _End(Endpoint(element, connector), kind, vtype, unit, unit_def)

    sources_of: Dict[Endpoint, List[Endpoint]] = {}
    for conn in system.connections:
        where = f"connection {conn.start} -> {conn.end}"
        a = end(conn.start_element, conn.start_connector, where)
        b = end(conn.end_element, conn.end_connector, where)
        if a is None or b is None:
            continue
        oriented = _orient(a, b)
        if oriented is None:
            problems.append(f"{where}: joins {a.endpoint} (kind {a.kind}) and {b.endpoint} (kind {b.kind}); "
                            "a connection must run from an output to an input "
                            "(or system input -> component input, component output -> system output)")
            continue
        src, dst = oriented
        if src.type is not None and dst.type is not None and src.type != dst.type \
                and {src.type, dst.type} != {"Integer", "Enumeration"}:
            problems.append(f"{where}: type mismatch, {src.endpoint} is {src.type} but {dst.endpoint} is {dst.type}")
            continue
        ctype = src.type or dst.type or "Real"
        if ctype == "Enumeration":
            ctype = "Integer"  # carried as its integer value
        if ctype == "String":
            problems.append(f"{where}: String connections are not supported")
            continue
        t = conn.transformation
        if t is not None and ctype != "Real":
            problems.append(f"{where}: a LinearTransformation needs Real connectors, not {ctype}")
            continue
        unit_problem = _check_units(src, dst, conn)
        if unit_problem:
            problems.append(f"{where}: {unit_problem}")
            continue
        if warnings is not None and ctype == "Real" and (src.unit is None) != (dst.unit is None) \
                and not conn.suppress_unit_conversion:
            known, other = (src, dst) if src.unit is not None else (dst, src)
            warnings.append(f"{where}: {known.endpoint} is in {known.unit!r} but {other.endpoint} declares no unit; "
                            "the value is passed on unconverted")
        links.append(Link(src.endpoint, dst.endpoint, ctype, float(t.factor) if t else 1.0,
                          float(t.offset) if t else 0.0, conn))
        sources_of.setdefault(dst.endpoint, []).append(src.endpoint)
    for target, srcs in sources_of.items():
        if len(srcs) > 1:
            problems.append(f"input {target} has {len(srcs)} sources ({', '.join(map(str, srcs))}); "
                            "an input takes exactly one")
    return links, problems


def _orient(a: _End, b: _End) -> Optional[Tuple[_End, _End]]:
    sys_a, sys_b = a.endpoint.component is None, b.endpoint.component is None
    if not sys_a and not sys_b:
        if a.kind == "output" and b.kind == "input":
            return a, b
        if a.kind == "input" and b.kind == "output":
            return b, a
        return None
    if sys_a and sys_b:
        return None  # system-to-system pass-through: not supported
    sysend, comp = (a, b) if sys_a else (b, a)
    if sysend.kind == "input" and comp.kind == "input":
        return sysend, comp
    if sysend.kind == "output" and comp.kind == "output":
        return comp, sysend
    return None


def _check_units(src: _End, dst: _End, conn: Connection) -> Optional[str]:
    if src.unit is None or dst.unit is None or conn.suppress_unit_conversion:
        return None  # unknown on one side: nothing to check
    t = conn.transformation
    same = src.unit == dst.unit or (src.unit_def is not None and dst.unit_def is not None
                                    and src.unit_def.equivalent(dst.unit_def))
    if t is None:
        if same:
            return None
        return (f"unit mismatch, {src.endpoint} is in {src.unit!r} but {dst.endpoint} is in {dst.unit!r}; "
                "declare the conversion with an ssc:LinearTransformation (factor, offset) on the connection "
                "(the master converts no units implicitly)")
    if src.unit_def is not None and dst.unit_def is not None and src.unit_def.exponents == dst.unit_def.exponents:
        factor = src.unit_def.factor / dst.unit_def.factor
        offset = (src.unit_def.offset - dst.unit_def.offset) / dst.unit_def.factor
        if not (math.isclose(t.factor, factor, rel_tol=1e-9) and math.isclose(t.offset, offset, rel_tol=1e-9,
                                                                                abs_tol=1e-12)):
            return (f"the LinearTransformation (factor={t.factor!r}, offset={t.offset!r}) does not convert "
                    f"{src.unit!r} to {dst.unit!r}; the unit definitions need factor={factor!r}, offset={offset!r}")
    return None


def unconnected_inputs(model_descriptions: Mapping[str, object], links: Sequence[Link],
                       component_order: Sequence[str]) -> List[str]:
    """Every FMU input (``"component.variable"``) that no link feeds, in component order."""
    fed = {l.target for l in links}
    out = []
    for comp in component_order:
        for v in model_descriptions[comp].modelVariables:
            if v.causality == "input" and Endpoint(comp, v.name) not in fed:
                out.append(f"{comp}.{v.name}")
    return out


def _edges(components: Sequence[str], links: Sequence[Link]) -> Dict[str, Set[str]]:
    succ: Dict[str, Set[str]] = {c: set() for c in components}
    for l in links:
        a, b = l.source.component, l.target.component
        if a is not None and b is not None and a != b:
            succ[a].add(b)
    return succ


def _sccs(nodes: Sequence[str], succ: Mapping[str, Set[str]]) -> List[List[str]]:
    """Strongly connected components (Tarjan), each sorted by position in ``nodes``."""
    index: Dict[str, int] = {}
    low: Dict[str, int] = {}
    stack: List[str] = []
    on_stack: Set[str] = set()
    out: List[List[str]] = []
    counter = [0]
    pos = {n: i for i, n in enumerate(nodes)}
    node_set = set(nodes)

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(succ[v] & node_set, key=pos.__getitem__):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            scc = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                scc.append(w)
                if w == v:
                    break
            out.append(sorted(scc, key=pos.__getitem__))

    for n in nodes:
        if n not in index:
            visit(n)
    return out


def _topological(nodes: Sequence[str], succ: Mapping[str, Set[str]]) -> List[str]:
    """Topological order of ``nodes``; cycles broken at their first node in ``nodes`` order."""
    if len(nodes) <= 1:
        return list(nodes)
    pos = {n: i for i, n in enumerate(nodes)}
    sccs = _sccs(nodes, succ)
    scc_of = {n: i for i, scc in enumerate(sccs) for n in scc}
    preds: Dict[int, Set[int]] = {i: set() for i in range(len(sccs))}
    for a in nodes:
        for b in succ[a]:
            if b in scc_of and scc_of[a] != scc_of[b]:
                preds[scc_of[b]].add(scc_of[a])
    done: Set[int] = set()
    out: List[str] = []
    while len(done) < len(sccs):
        ready = [i for i in range(len(sccs)) if i not in done and preds[i] <= done]
        i = min(ready, key=lambda j: pos[sccs[j][0]])
        done.add(i)
        scc = sccs[i]
        if len(scc) == 1:
            out.append(scc[0])
        else:
            first, rest = scc[0], scc[1:]
            # break the cycle at its first component: drop the edges into it and order the rest
            sub = {n: {m for m in succ[n] if m in rest} for n in rest}
            out.append(first)
            out += _topological(rest, sub)
    return out


def stepping_order(components: Sequence[str], links: Sequence[Link]) -> List[str]:
    """The Gauss-Seidel stepping order derived from the connection graph.

    Components with no input fed by another component (pure sources, such as a
    base-excitation FMU) step *last*, so that their consumers see the sources'
    outputs at t_k, the start of the step: a consumer that integrates the source
    signal over [t_k, t_k+1] as a Taylor polynomial from its start (the plant's
    second-order hold of the base motion) would lead by one step if fed the
    t_k+1 values. The other components step in topological order of the
    connection graph, each after the components it takes inputs from; a
    feedback loop is broken at the component listed first in the SSD, which
    steps first (plant listed before controller gives "plant, then controller":
    the controller sees y(t_k+1), the plant sees the controller's u(t_k)).

    Parameters
    ----------
    components : sequence of str
        Component names in SSD order (the tie-breaker).
    links : sequence of Link
        The checked connections.

    Returns
    -------
    list of str
        Every component exactly once.
    """
    succ = _edges(components, links)
    has_component_input = {b for a in components for b in succ[a]}
    sources = [c for c in components if c not in has_component_input]
    others = [c for c in components if c in has_component_input]
    sub = {c: succ[c] & set(others) for c in others}
    return _topological(others, sub) + sources


def dataflow_order(components: Sequence[str], links: Sequence[Link]) -> List[str]:
    """Order for the initial exchange: sources first, then topological (cycles by SSD order).

    In initialization mode every FMU's outputs may depend on its inputs, so
    values are passed downstream from the sources; this is the stepping order
    without the sources-last rule.
    """
    return _topological(list(components), _edges(components, links))
