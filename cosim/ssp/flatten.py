"""Flattening nested systems into one system whose components carry their paths as names."""
from __future__ import annotations

import dataclasses
from typing import Dict, List, Optional, Tuple


from cosim.errors import SSPError
from cosim.ssp.model import Component, Connection, LinearTransformation, ParameterBinding, SignalDictionary, System


def _compose(first: Optional[LinearTransformation], then: Optional[LinearTransformation]) -> Optional[LinearTransformation]:
    """``then(first(x))`` as one transformation (``None``: the identity)."""
    if first is None:
        return then
    if then is None:
        return first
    return LinearTransformation(factor=then.factor * first.factor, offset=then.factor * first.offset + then.offset)


#: connector kinds whose value flows out of a component (or into a system from outside)
_SOURCE_KINDS = ("output", "calculatedParameter")


def flatten_system(system: System, origin: Optional[str] = None) -> System:
    """The system with its nested systems dissolved: what the master steps.

    Components get their path as name (``SuT.edrive_mass``); the connections of every
    level are joined through the nested systems' connectors into one connection per
    input, from the output that feeds it (their LinearTransformations composed along
    the way, ``suppressUnitConversion`` kept where any link has it); the top level's
    own connectors stay. Parameter bindings of a nested system move to the top with
    its path before their prefix, deepest first, so that (SSP 1.0) a higher level's
    binding wins over a lower one's. Every system parameter connector (top level
    or nested) keeps the component parameters its connections feed, each with the
    transformation from it (:attr:`System.aliases`): the master passes a value given
    to the connector on to them (:func:`cosim.master.parameters.resolve_values`).

    Raises
    ------
    SSPError
        A connection naming an element or connector that does not exist, or an input
        fed from two sources.
    """
    components: List[Component] = []
    edges = []  # (port a, port b, Connection); a port is ("C", "S" or "D", element path, connector)
    kinds: Dict[Tuple[str, str, str], str] = {}

    def walk(sys: System, path: str, scope: Dict[str, Tuple[str, SignalDictionary]]):
        here = path[:-1] if path else ""
        # signal dictionaries: a name is looked up in this system first, then in the enclosing ones
        scope = dict(scope)
        for d in sys.signal_dictionaries:
            scope[d.name] = (f"{here}:{d.name}", d)
        dict_of: Dict[str, str] = {}  # reference name -> the dictionary's key
        for r in sys.references:
            if r.dictionary not in scope:
                raise SSPError(f"signal dictionary reference {path + r.name!r} names the dictionary "
                               f"{r.dictionary!r}, which neither system {sys.name!r} nor an enclosing one defines"
                               + (f" (there are {', '.join(sorted(scope))})" if scope else ""), file=origin,
                               element="ssd:SignalDictionaryReference", line=r.line)
            key, d = scope[r.dictionary]
            dict_of[r.name] = key
            for c in r.connectors:
                if d.loaded and d.entry(c.name) is None:
                    raise SSPError(f"signal dictionary reference {path + r.name!r}: the dictionary {d.name!r} has "
                                   f"no entry {c.name!r} (it has {', '.join(e.name for e in d.entries) or 'none'})",
                                   file=origin, element="ssd:SignalDictionaryReference", line=r.line)
                kinds[("D", key, c.name)] = "entry"
        for c in sys.connectors:
            kinds[("S", here, c.name)] = c.kind
        for sub in sys.systems:
            walk(sub, path + sub.name + ".", scope)
        for comp in sys.components:
            components.append(dataclasses.replace(comp, name=path + comp.name))
            for c in comp.connectors:
                kinds[("C", path + comp.name, c.name)] = c.kind

        def port(elem: Optional[str], conn: str, c: Connection):
            if elem is None:
                key = ("S", here, conn)
            elif sys.component(elem) is not None:
                key = ("C", path + elem, conn)
            elif any(x.name == elem for x in sys.systems):
                key = ("S", path + elem, conn)
            elif elem in dict_of:  # every reference to the dictionary shares its entries
                key = ("D", dict_of[elem], conn)
                if key not in kinds:
                    raise SSPError(f"connection {c.start} -> {c.end} in system {sys.name!r}: the signal dictionary "
                                   f"reference {path + elem!r} declares no connector {conn!r}", file=origin,
                                   element="ssd:Connection")
            else:
                raise SSPError(f"connection {c.start} -> {c.end} in system {sys.name!r}: no element named {elem!r}",
                               file=origin, element="ssd:Connection")
            if key not in kinds:
                owner = f"component {path + elem!r}" if key[0] == "C" else \
                    f"system {(here if elem is None else path + elem) or sys.name!r}"
                raise SSPError(f"connection {c.start} -> {c.end} in system {sys.name!r}: {owner} declares no "
                               f"connector {conn!r}", file=origin, element="ssd:Connection")
            return key

        for c in sys.connections:
            edges.append((port(c.start_element, c.start_connector, c), port(c.end_element, c.end_connector, c), c))

    walk(system, "", {})
    adjacent: Dict[Tuple[str, str, str], list] = {}
    for a, b, c in edges:
        adjacent.setdefault(a, []).append((b, c, True))
        adjacent.setdefault(b, []).append((a, c, False))

    def is_source(p) -> bool:
        kind = kinds[p]
        if p[0] == "C":
            return kind in _SOURCE_KINDS
        return p[1] == "" and kind == "input"  # the top level's inputs come from outside

    def is_sink(p) -> bool:
        kind = kinds[p]
        if p[0] == "C":
            return kind in ("input", "parameter")
        return p[1] == "" and kind == "output"

    def element(p):
        return None if p[0] == "S" and p[1] == "" else p[1]

    flat: List[Connection] = []
    aliases: Dict[str, List[Tuple[str, str, Optional[LinearTransformation]]]] = {}
    seen = set()
    for start in adjacent:
        if start in seen:
            continue
        # the connected ports, each with the transformation from the first source found
        group, stack = {}, [start]
        while stack:
            p = stack.pop()
            if p in group:
                continue
            group[p] = None
            stack.extend(q for q, _, _ in adjacent[p] if q not in group)
        seen.update(group)
        sources = [p for p in group if is_source(p)]
        if len(sources) > 1:
            names = ", ".join(sorted((p[1] + "." if p[1] else "") + p[2] for p in sources))
            raise SSPError(f"connected connectors with more than one source: {names}", file=origin,
                           element="ssd:Connection")
        # from the source (or, for a group fed by a nested system's parameter connector, from that)
        roots = sources or [p for p in group if p[0] == "S" and kinds[p] == "parameter"]
        for root in roots[:1]:
            reach = {root: (None, False)}
            order = [root]
            while order:
                p = order.pop()
                lt, suppress = reach[p]
                for q, c, forward in adjacent[p]:
                    if q in reach:
                        continue
                    reach[q] = (_compose(lt, c.transformation), suppress or c.suppress_unit_conversion)
                    order.append(q)
            sinks = [q for q in reach if q != root and is_sink(q)]
            if sources:
                for q in sinks:
                    lt, suppress = reach[q]
                    flat.append(Connection(element(root), root[2], element(q), q[2], transformation=lt,
                                           suppress_unit_conversion=suppress))
            for alias in [q for q in reach if q[0] == "S" and kinds[q] == "parameter"]:
                base_lt = reach[alias][0]
                targets = []
                for q in sinks:
                    if q[0] != "C":
                        continue
                    # alias -> q: the root's path to q without the part up to the alias (a tree: exact where the
                    # alias lies on the way, else the whole path, which is what a value set there also meets)
                    lt = reach[q][0]
                    if base_lt is not None and lt is not None and base_lt.factor != 0:
                        lt = LinearTransformation(lt.factor / base_lt.factor,
                                                  lt.offset - lt.factor / base_lt.factor * base_lt.offset)
                    targets.append((q[1], q[2], lt))
                aliases[f"{alias[1]}.{alias[2]}" if alias[1] else alias[2]] = targets
    for p, kind in kinds.items():  # a parameter connector connected to nothing: a value bound to it sets nothing
        if p[0] == "S" and kind == "parameter":
            aliases.setdefault(f"{p[1]}.{p[2]}" if p[1] else p[2], [])
    out = System(name=system.name, components=components, connectors=list(system.connectors), connections=flat,
                 parameter_bindings=_deepest_first(system) + list(system.parameter_bindings),
                 description=system.description, annotations=list(system.annotations))
    out.aliases = aliases
    return out


def _deepest_first(system: System, path: str = "") -> List[ParameterBinding]:
    """The nested systems' bindings, prefixed with their paths, deepest level first."""
    levels: Dict[int, List[ParameterBinding]] = {}

    def walk(sys: System, p: str, depth: int):
        for sub in sys.systems:
            walk(sub, p + sub.name + ".", depth + 1)
        if depth:
            levels.setdefault(depth, []).extend(dataclasses.replace(b, prefix=p + b.prefix)
                                                for b in sys.parameter_bindings)

    walk(system, path, 0)
    return [b for d in sorted(levels, reverse=True) for b in levels[d]]


