"""Parameter mappings (``ssm:ParameterMapping``, an ``.ssm`` or inline): read, and applied to a parameter set."""
from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Dict, List, Optional, Union

from lxml import etree

from cosim.errors import SSPError
from cosim.ssp.model import LinearTransformation, MappingEntry, ParameterBinding, ParameterMapping, ParameterSet
from cosim.ssp.names import NS, _q
from cosim.ssp.package import SSPPackage, _binding_member
from cosim.ssp.xmlutil import _float, _name, _parse_xml, _pretty_tag


# --------------------------------------------------------------------------- parameter mapping (.ssm)
def _read_mapping_element(el: etree._Element, origin: str, package: Optional[SSPPackage],
                          component_source: Optional[str]) -> ParameterMapping:
    """``ssd:ParameterMapping``: its ``source`` (a ``.ssm`` of the package) or its inline ``ssm:ParameterMapping``."""
    mime = el.get("type", "application/x-ssp-parameter-mapping")
    if mime != "application/x-ssp-parameter-mapping":
        raise SSPError(f"parameter mapping of type {mime!r} is not supported (only "
                       "application/x-ssp-parameter-mapping)", file=origin, element="ssd:ParameterMapping",
                       line=el.sourceline)
    src = el.get("source")
    inline = el.find("ssm:ParameterMapping", NS)
    if src is not None and inline is not None:
        raise SSPError("a ParameterMapping with a source must not hold an inline ssm:ParameterMapping", file=origin,
                       element="ssd:ParameterMapping", line=el.sourceline)
    if inline is not None:
        return _mapping_from_element(inline, f"{origin} (inline mapping, line {inline.sourceline})")
    if src is None:
        raise SSPError("a ParameterMapping needs a source or an inline ssm:ParameterMapping", file=origin,
                       element="ssd:ParameterMapping", line=el.sourceline)
    base = ParameterBinding(source=src, source_base=el.get("sourceBase", "SSD"))
    member = _binding_member(base, component_source)
    if package is None:  # read without its package (as packing lists the members): only where it is
        return ParameterMapping([], origin=member, source=member, loaded=False)
    try:
        data = package.read_bytes(member)
    except SSPError as e:
        raise SSPError(f"parameter mapping source {src!r}: {e}", file=origin, element="ssd:ParameterMapping",
                       line=el.sourceline) from None
    return dataclasses.replace(read_ssm(data, origin=package.describe(member)), source=member)


def read_ssm(source: Union[str, os.PathLike, bytes], origin: Optional[str] = None) -> ParameterMapping:
    """Read an ``.ssm`` parameter mapping (SSP 1.0, or 2.0 as tools write it)."""
    if isinstance(source, (bytes, bytearray)):
        data, origin = bytes(source), origin or "<ssm>"
    else:
        data, origin = Path(source).read_bytes(), origin or str(source)
    root = _parse_xml(data, origin)
    if root.tag != _q("ssm", "ParameterMapping"):
        raise SSPError(f"expected ssm:ParameterMapping, found {_pretty_tag(root.tag)}", file=origin,
                       line=root.sourceline)
    return _mapping_from_element(root, origin)


def _mapping_from_element(root: etree._Element, origin: str) -> ParameterMapping:
    entries = []
    for e in root.findall("ssm:MappingEntry", NS):
        if not e.get("source"):
            continue  # source="" (OMSimulator lists every target so): no parameter of the set maps to it
        entry = MappingEntry(source=_name(e, origin, "a mapping entry", "source"),
                             target=_name(e, origin, "a mapping entry", "target"),
                             suppress_unit_conversion=e.get("suppressUnitConversion", "false").lower() in ("true", "1"))
        lt = e.find("ssc:LinearTransformation", NS)
        if lt is not None:
            entry.transformation = LinearTransformation(factor=_float(lt, "factor", origin, 1.0),
                                                        offset=_float(lt, "offset", origin, 0.0))
        for kind in ("Boolean", "Integer", "Enumeration"):
            m = e.find(f"ssc:{kind}MappingTransformation", NS)
            if m is not None:
                table = {}
                for me in m.findall("ssc:MapEntry", NS):
                    a, b = me.get("source"), me.get("target")
                    if a is None or b is None:
                        raise SSPError(f"{kind}MappingTransformation: a MapEntry needs source and target",
                                       file=origin, element="ssc:MapEntry", line=me.sourceline)
                    if kind == "Boolean":
                        a, b = a.strip().lower() in ("true", "1"), b.strip().lower() in ("true", "1")
                    elif kind == "Integer":
                        try:
                            a, b = int(a), int(b)
                        except ValueError:
                            raise SSPError(f"IntegerMappingTransformation: {a!r} -> {b!r} are not integers",
                                           file=origin, element="ssc:MapEntry", line=me.sourceline) from None
                    table[a] = b
                entry.transformation = table
        entries.append(entry)
    return ParameterMapping(entries, origin)


def apply_mapping(ps: ParameterSet, mapping: ParameterMapping) -> ParameterSet:
    """The parameter set as its binding applies it: each mapped parameter under its target
    name(s), transformed; the others under their own names (SSP 1.0, section 5.3.3)."""
    by_source: Dict[str, List[MappingEntry]] = {}
    for e in mapping.entries:
        by_source.setdefault(e.source, []).append(e)
    out = []
    for p in ps.parameters:
        entries = by_source.get(p.name)
        if not entries:
            out.append(p)
            continue
        for e in entries:
            value, t = p.value, e.transformation
            if isinstance(t, LinearTransformation):
                if p.type != "Real":
                    raise SSPError(f"mapping {p.name} -> {e.target}: a LinearTransformation needs a Real "
                                   f"parameter, not {p.type}", file=mapping.origin, element="ssm:MappingEntry")
                value = t.factor * float(value) + t.offset
            elif isinstance(t, dict):
                value = t.get(value, value)
            out.append(dataclasses.replace(p, name=e.target, value=value))
    return dataclasses.replace(ps, parameters=out,
                               origin=f"{ps.origin or ps.name} mapped by {mapping.origin or 'a parameter mapping'}")


