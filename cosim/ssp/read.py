"""Reading ``.ssd`` and ``.ssv`` files into the data model, and the master settings an SSD carries."""
from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any, Dict, List, Optional, Union

from lxml import etree

from cosim.errors import SSPError
from cosim.ssp.flatten import flatten_system
from cosim.ssp.mapping import _read_mapping_element, apply_mapping
from cosim.ssp.model import (
    DictionaryEntry, SignalDictionary, SignalDictionaryReference,
    Annotation, Unit, Component, Connection, Connector, DefaultExperiment, LinearTransformation, Parameter,
    ParameterBinding, ParameterSet, System, SystemStructure
)
from cosim.ssp.names import _BASE_UNITS, CONNECTOR_KINDS, FMU_MIME_TYPE, NS, PARAMETER_SET_MIME_TYPE, VALUE_TYPES, _q
from cosim.ssp.package import SSPPackage, _binding_member
from cosim.ssp.xmlutil import _float, _int, _name, _parse_xml, _pretty_tag


def _read_annotations(parent: etree._Element, prefix: str) -> List[Annotation]:
    out = []
    for a in parent.findall(f"{prefix}:Annotations/ssc:Annotation", NS):
        children = [c for c in a if isinstance(c.tag, str)]
        xml = ""
        if children:
            content = copy.deepcopy(children[0])
            etree.cleanup_namespaces(content)  # drop the SSD's own declarations inherited from the root
            xml = etree.tostring(content, encoding="unicode")
        out.append(Annotation(type=a.get("type", ""), xml=xml))
    return out


def _read_units(parent: etree._Element, prefix: str, origin: str) -> List[Unit]:
    units = []
    for u in parent.findall(f"{prefix}:Units/ssc:Unit", NS):
        name = _name(u, origin, "a unit")
        bu = u.find("ssc:BaseUnit", NS)
        kw: Dict[str, Any] = {}
        if bu is not None:
            for b in _BASE_UNITS:
                if bu.get(b) is not None:
                    kw[b] = _int(bu, b, origin)
            for b in ("factor", "offset"):
                if bu.get(b) is not None:
                    kw[b] = _float(bu, b, origin, finite=True)
        units.append(Unit(name=name, **kw))
    return units


def _parse_value(type_: str, text: Optional[str], origin: str, el: etree._Element) -> Any:
    if text is None:
        raise SSPError("value attribute missing", file=origin, element=_pretty_tag(el.tag), line=el.sourceline)
    try:
        if type_ == "Real":
            return float(text)
        if type_ == "Integer":
            value = int(text)
            if not -2 ** 31 <= value < 2 ** 31:
                raise OverflowError(text)
            return value
        if type_ == "Boolean":
            t = text.strip().lower()
            if t in ("true", "1"):
                return True
            if t in ("false", "0"):
                return False
            raise ValueError(text)
        return text
    except OverflowError:
        raise SSPError(f"value {text!r} is outside the 32-bit range of an Integer (-2147483648 .. 2147483647)",
                       file=origin, element=_pretty_tag(el.tag), line=el.sourceline) from None
    except ValueError:
        raise SSPError(f"value {text!r} is not a valid {type_}", file=origin, element=_pretty_tag(el.tag),
                       line=el.sourceline) from None


def _parameter_set_from_element(root: etree._Element, origin: str) -> ParameterSet:
    if root.tag != _q("ssv", "ParameterSet"):
        raise SSPError(f"expected an ssv:ParameterSet, found {_pretty_tag(root.tag)}", file=origin,
                       line=root.sourceline)
    ps = ParameterSet(name=root.get("name", ""), version=root.get("version", "1.0"),
                      description=root.get("description"), origin=origin)
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        name = _name(p, origin, "a parameter")
        for t in VALUE_TYPES:
            v = p.find(f"ssv:{t}", NS)
            if v is not None:
                ps.parameters.append(Parameter(
                    name=name, type=t, value=_parse_value(t, v.get("value"), origin, v),
                    unit=v.get("unit") if t == "Real" else None, description=p.get("description")))
                break
        else:
            raise SSPError(f"parameter {name!r} has no value element", file=origin, element="ssv:Parameter",
                           line=p.sourceline)
    ps.units = _read_units(root, "ssv", origin)
    ps.annotations = _read_annotations(root, "ssv")
    return ps


def read_ssv(source: Union[str, os.PathLike, bytes], origin: Optional[str] = None) -> ParameterSet:
    """Read an SSP parameter set (``.ssv``).

    Parameters
    ----------
    source : path or bytes
        The file, or its content.
    origin : str, optional
        Name used in messages (defaults to the path).

    Returns
    -------
    ParameterSet

    Raises
    ------
    SSPError
        If the file is not well-formed or not an ``ssv:ParameterSet``.
    """
    if isinstance(source, (bytes, bytearray)):
        data, origin = bytes(source), origin or "<bytes>"
    else:
        data, origin = Path(source).read_bytes(), origin or str(source)
    return _parameter_set_from_element(_parse_xml(data, origin), origin)


def _read_connectors(parent: etree._Element, origin: str) -> List[Connector]:
    out = []
    for c in parent.findall("ssd:Connectors/ssd:Connector", NS):
        kind = c.get("kind")
        if kind not in CONNECTOR_KINDS:
            raise SSPError(f"connector {c.get('name')!r} has kind {kind!r}; expected one of {CONNECTOR_KINDS}",
                           file=origin, element="ssd:Connector", line=c.sourceline)
        conn = Connector(name=_name(c, origin, "a connector"), kind=kind, description=c.get("description"))
        for t in VALUE_TYPES:
            te = c.find(f"ssc:{t}", NS)
            if te is not None:
                conn.type = t
                conn.unit = (te.get("unit") or None) if t == "Real" else None  # unit="" declares none
                conn.enumeration = te.get("name") if t == "Enumeration" else None
                break
        conn.annotations = _read_annotations(c, "ssd")
        out.append(conn)
    return out


def _read_bindings(parent: etree._Element, origin: str, package: Optional[SSPPackage],
                   component_source: Optional[str]) -> List[ParameterBinding]:
    out = []
    for b in parent.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        pb = ParameterBinding(source=b.get("source"), prefix=b.get("prefix", ""),
                              type=b.get("type", PARAMETER_SET_MIME_TYPE), source_base=b.get("sourceBase", "SSD"),
                              description=b.get("description"))
        if pb.type != PARAMETER_SET_MIME_TYPE:
            raise SSPError(f"parameter binding of type {pb.type!r} is not supported (only {PARAMETER_SET_MIME_TYPE})",
                           file=origin, element="ssd:ParameterBinding", line=b.sourceline)
        mapping_el = b.find("ssd:ParameterMapping", NS)
        values = b.find("ssd:ParameterValues", NS)
        if values is not None:
            if pb.source is not None:
                raise SSPError("a ParameterBinding with a source must not have inline ParameterValues",
                               file=origin, element="ssd:ParameterBinding", line=b.sourceline)
            sets = [e for e in values if isinstance(e.tag, str)]
            if len(sets) != 1:
                raise SSPError("ParameterValues must hold exactly one ssv:ParameterSet", file=origin,
                               element="ssd:ParameterValues", line=values.sourceline)
            pb.parameter_set = _parameter_set_from_element(sets[0], f"{origin} (inline, line {values.sourceline})")
        elif pb.source is not None and package is not None:
            try:
                member = _binding_member(pb, component_source)
                data = package.read_bytes(member)
            except SSPError as e:
                raise SSPError(f"parameter binding source {pb.source!r}: {e}", file=origin,
                               element="ssd:ParameterBinding", line=b.sourceline) from None
            pb.parameter_set = read_ssv(data, origin=package.describe(member))
        if mapping_el is not None:
            pb.mapping = _read_mapping_element(mapping_el, origin, package, component_source)
            if pb.parameter_set is not None and pb.mapping.loaded:
                pb.parameter_set = apply_mapping(pb.parameter_set, pb.mapping)
        pb.annotations = _read_annotations(b, "ssd")
        out.append(pb)
    return out


def read_ssd(path: Union[str, os.PathLike, SSPPackage], ssd_name: Optional[str] = None) -> SystemStructure:
    """Read a system structure from an ``.ssp`` archive, an SSP folder or an ``.ssd`` file.

    Parameter sets referenced by ``ParameterBinding/@source`` are loaded into
    :attr:`ParameterBinding.parameter_set`.

    Parameters
    ----------
    path : path or SSPPackage
        The package (or ``.ssd`` file).
    ssd_name : str, optional
        Which SSD of the package (default ``SystemStructure.ssd``).

    Returns
    -------
    SystemStructure

    Raises
    ------
    SSPError
        Malformed XML, missing files, or an unsupported SSP feature (the message
        names the file, the element and its line).

    Examples
    --------
    >>> ssd = read_ssd("stewart-build/stewart.ssp")                    # doctest: +SKIP
    >>> [c.name for c in ssd.system.components]                # doctest: +SKIP
    ['plant', 'controller', 'excitation']
    """
    package = path if isinstance(path, SSPPackage) else SSPPackage(path)
    name = ssd_name or package.ssd_name
    origin = package.describe(name)
    root = _parse_xml(package.read_bytes(name), origin)
    return _structure_from_element(root, origin, package)


def _structure_from_element(root: etree._Element, origin: str, package: Optional[SSPPackage]) -> SystemStructure:
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise SSPError(f"expected ssd:SystemStructureDescription, found {_pretty_tag(root.tag)} "
                       "(is this an SSP 1.0 file?)", file=origin, line=root.sourceline)
    sys_el = root.find("ssd:System", NS)
    if sys_el is None:
        raise SSPError("no ssd:System element", file=origin)
    system = _read_system(sys_el, origin, package)
    nested = system if system.systems or system.references or system.signal_dictionaries else None
    if nested is not None or any(c.kind == "parameter" for c in system.connectors):
        system = flatten_system(system, origin)  # also resolves system parameter connectors into aliases

    structure = SystemStructure(name=root.get("name", ""), system=system, version=root.get("version", "1.0"),
                                description=root.get("description"), generation_tool=root.get("generationTool"),
                                origin=origin, nested_system=nested)
    structure.units = _read_units(root, "ssd", origin)
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        structure.default_experiment = DefaultExperiment(start_time=_float(de, "startTime", origin, finite=True),
                                                         stop_time=_float(de, "stopTime", origin, finite=True),
                                                         annotations=_read_annotations(de, "ssd"))
    structure.annotations = _read_annotations(root, "ssd")
    return structure


def _read_system(sys_el: etree._Element, origin: str, package: Optional[SSPPackage]) -> System:
    """One ``ssd:System`` element, its nested systems read into :attr:`System.systems`."""
    system = System(name=_name(sys_el, origin, "a system"), description=sys_el.get("description"))
    system.connectors = _read_connectors(sys_el, origin)
    system.parameter_bindings = _read_bindings(sys_el, origin, package, None)
    elements = sys_el.find("ssd:Elements", NS)
    if elements is not None:
        for e in elements:
            if not isinstance(e.tag, str):
                continue
            if e.tag == _q("ssd", "System"):
                system.systems.append(_read_system(e, origin, package))
                continue
            if e.tag == _q("ssd", "SignalDictionaryReference"):
                name = _name(e, origin, "a signal dictionary reference")
                dictionary = e.get("dictionary")
                if not dictionary:
                    raise SSPError(f"signal dictionary reference {name!r} names no dictionary", file=origin,
                                   element="ssd:SignalDictionaryReference", line=e.sourceline)
                system.references.append(SignalDictionaryReference(
                    name, dictionary, _read_connectors(e, origin), e.get("description"),
                    _read_annotations(e, "ssd"), e.sourceline))
                continue
            if e.tag != _q("ssd", "Component"):
                continue
            comp = Component(name=_name(e, origin, "a component"), source=e.get("source"),
                             type=e.get("type", FMU_MIME_TYPE),
                             implementation=e.get("implementation", "any"), description=e.get("description"))
            if comp.source is None:
                raise SSPError(f"component {comp.name!r} has no source", file=origin, element="ssd:Component",
                               line=e.sourceline)
            comp.connectors = _read_connectors(e, origin)
            comp.parameter_bindings = _read_bindings(e, origin, package, comp.source)
            comp.annotations = _read_annotations(e, "ssd")
            system.components.append(comp)
    names = [c.name for c in system.components] + [s.name for s in system.systems] + \
        [r.name for r in system.references]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise SSPError(f"element names must be unique within a system; duplicated in {system.name!r}: {dupes}",
                       file=origin, element="ssd:Elements")
    for c in sys_el.findall("ssd:Connections/ssd:Connection", NS):
        conn = Connection(start_element=c.get("startElement") or None,  # "" (as OMSimulator writes): the system
                          start_connector=_name(c, origin, "a connection", "startConnector"),
                          end_element=c.get("endElement") or None,
                          end_connector=_name(c, origin, "a connection", "endConnector"),
                          suppress_unit_conversion=c.get("suppressUnitConversion", "false").lower() in ("true", "1"),
                          description=c.get("description"))
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is None:
            lt = c.find("ssd:LinearTransformation", NS)  # tolerated: FMPy looks for it there
        if lt is not None:
            conn.transformation = LinearTransformation(factor=_float(lt, "factor", origin, 1.0),
                                                       offset=_float(lt, "offset", origin, 0.0))
        for other in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                      "EnumerationMappingTransformation"):
            if c.find(f"ssc:{other}", NS) is not None:
                raise SSPError(f"{other} is not supported (only LinearTransformation)", file=origin,
                               element="ssd:Connection", line=c.sourceline)
        conn.annotations = _read_annotations(c, "ssd")
        system.connections.append(conn)
    for d in sys_el.findall("ssd:SignalDictionaries/ssd:SignalDictionary", NS):
        system.signal_dictionaries.append(_read_signal_dictionary(d, origin, package))
    dnames = [d.name for d in system.signal_dictionaries]
    if len(set(dnames)) != len(dnames):
        raise SSPError(f"signal dictionary names must be unique within a system; duplicated in {system.name!r}: "
                       f"{sorted({n for n in dnames if dnames.count(n) > 1})}", file=origin,
                       element="ssd:SignalDictionaries")
    system.annotations = _read_annotations(sys_el, "ssd")
    return system


SIGNAL_DICTIONARY_MIME_TYPE = "application/x-ssp-signal-dictionary"


def _read_signal_dictionary(el: etree._Element, origin: str, package: Optional[SSPPackage]) -> SignalDictionary:
    """``ssd:SignalDictionary``: its entries from the ``.ssb`` it names, or from its inline ``ssb:SignalDictionary``."""
    name = _name(el, origin, "a signal dictionary")
    mime = el.get("type", SIGNAL_DICTIONARY_MIME_TYPE)
    if mime != SIGNAL_DICTIONARY_MIME_TYPE:
        raise SSPError(f"signal dictionary {name!r} has type {mime!r}; only {SIGNAL_DICTIONARY_MIME_TYPE} is "
                       "supported", file=origin, element="ssd:SignalDictionary", line=el.sourceline)
    d = SignalDictionary(name=name, source=el.get("source") or None,
                         xml=etree.tostring(el, encoding="unicode", with_tail=False))
    inline = el.find("ssb:SignalDictionary", NS)
    if d.source is not None and inline is not None:
        raise SSPError(f"signal dictionary {name!r} has both a source and inline content", file=origin,
                       element="ssd:SignalDictionary", line=el.sourceline)
    if inline is not None:
        root, where = inline, f"{origin} (inline signal dictionary {name!r})"
    elif d.source is not None:
        if package is None:
            d.loaded = False
            return d
        try:
            data = package.read_bytes(d.source)
        except SSPError as e:
            raise SSPError(f"signal dictionary {name!r}: {e}", file=origin, element="ssd:SignalDictionary",
                           line=el.sourceline) from None
        where = package.describe(d.source)
        root = _parse_xml(data, where)
        if root.tag != _q("ssb", "SignalDictionary"):
            raise SSPError(f"not a signal dictionary (root element {_pretty_tag(root.tag)})", file=where)
    else:
        raise SSPError(f"signal dictionary {name!r} has neither a source nor inline content", file=origin,
                       element="ssd:SignalDictionary", line=el.sourceline)
    for e in root.findall("ssb:DictionaryEntry", NS):
        entry = DictionaryEntry(_name(e, where, "a dictionary entry"))
        for t in VALUE_TYPES:
            te = e.find(f"ssc:{t}", NS)
            if te is not None:
                entry.type = t
                entry.unit = (te.get("unit") or None) if t == "Real" else None
                break
        d.entries.append(entry)
    return d
