"""Writing the data model back as ``.ssd`` and ``.ssv``, and the master's own annotation."""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

from lxml import etree

from cosim.ssp.model import Annotation, Connector, ParameterBinding, ParameterSet, System, SystemStructure, Unit
from cosim.ssp.names import (
    COSIM_ANNOTATION_TYPE, COSIM_NS, FMU_MIME_TYPE, NS, OMS_ANNOTATION_TYPE, OMS_NS, OSP_ANNOTATION_TYPE, OSP_NS,
    PARAMETER_SET_MIME_TYPE, _BASE_UNITS, _q
)


# --------------------------------------------------------------------------- writing
def _fmt_real(v: float) -> str:
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "INF" if v > 0 else "-INF"
    return repr(float(v))


def _fmt_value(type_: str, v: Any) -> str:
    if type_ == "Real":
        return _fmt_real(v)
    if type_ == "Integer":
        return str(int(v))
    if type_ == "Boolean":
        return "true" if v else "false"
    return str(v)


def _set_opt(el: etree._Element, attr: str, value) -> None:
    if value is not None:
        el.set(attr, value if isinstance(value, str) else _fmt_real(value))


def _write_annotations(parent: etree._Element, prefix: str, annotations: Sequence[Annotation]) -> None:
    if not annotations:
        return
    ae = etree.SubElement(parent, _q(prefix, "Annotations"))
    for a in annotations:
        content = etree.fromstring(a.xml) if a.xml else None
        # declare the content's namespaces on the ssc:Annotation element itself: libcosim's
        # parser does not read an xmlns declaration on the element that uses it
        nsmap = {k: v for k, v in (content.nsmap.items() if content is not None else ()) if k}
        e = etree.SubElement(ae, _q("ssc", "Annotation"), type=a.type, nsmap=nsmap)
        if content is not None:
            e.append(content)


def _write_units(parent: etree._Element, prefix: str, units: Sequence[Unit]) -> None:
    if not units:
        return
    ue = etree.SubElement(parent, _q(prefix, "Units"))
    for u in units:
        e = etree.SubElement(ue, _q("ssc", "Unit"), name=u.name)
        bu = etree.SubElement(e, _q("ssc", "BaseUnit"))
        for b in _BASE_UNITS:
            if getattr(u, b):
                bu.set(b, str(getattr(u, b)))
        if u.factor != 1.0:
            bu.set("factor", _fmt_real(u.factor))
        if u.offset != 0.0:
            bu.set("offset", _fmt_real(u.offset))


def _parameter_set_element(ps: ParameterSet) -> etree._Element:
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]})
    root.set("version", ps.version or "1.0")
    root.set("name", ps.name)
    _set_opt(root, "description", ps.description)
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    for p in ps.parameters:
        pe = etree.SubElement(params, _q("ssv", "Parameter"), name=p.name)
        _set_opt(pe, "description", p.description)
        ve = etree.SubElement(pe, _q("ssv", p.type), value=_fmt_value(p.type, p.value))
        if p.type == "Real" and p.unit:
            ve.set("unit", p.unit)
    _write_units(root, "ssv", ps.units)
    _write_annotations(root, "ssv", ps.annotations)
    return root


def ssv_to_bytes(parameter_set: ParameterSet) -> bytes:
    """Serialise a parameter set as ``.ssv`` XML (UTF-8, with declaration)."""
    return etree.tostring(_parameter_set_element(parameter_set), xml_declaration=True, encoding="UTF-8",
                          pretty_print=True)


def write_ssv(parameter_set: ParameterSet, path: Union[str, os.PathLike]) -> Path:
    """Write a parameter set to a ``.ssv`` file; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(ssv_to_bytes(parameter_set))
    return p


def _write_connectors(parent: etree._Element, connectors: Sequence[Connector]) -> None:
    if not connectors:
        return
    ce = etree.SubElement(parent, _q("ssd", "Connectors"))
    for c in connectors:
        e = etree.SubElement(ce, _q("ssd", "Connector"), name=c.name, kind=c.kind)
        _set_opt(e, "description", c.description)
        if c.type:
            te = etree.SubElement(e, _q("ssc", c.type))
            if c.type == "Real" and c.unit:
                te.set("unit", c.unit)
            if c.type == "Enumeration":
                te.set("name", c.enumeration or "")
        _write_annotations(e, "ssd", c.annotations)


def _write_bindings(parent: etree._Element, bindings: Sequence[ParameterBinding]) -> None:
    if not bindings:
        return
    be = etree.SubElement(parent, _q("ssd", "ParameterBindings"))
    for b in bindings:
        e = etree.SubElement(be, _q("ssd", "ParameterBinding"))
        _set_opt(e, "description", b.description)
        if b.type != PARAMETER_SET_MIME_TYPE:
            e.set("type", b.type)
        if b.source is not None:
            e.set("source", b.source)
            if b.source_base != "SSD":
                e.set("sourceBase", b.source_base)
        if b.prefix:
            e.set("prefix", b.prefix)
        if b.source is None and b.parameter_set is not None:
            pv = etree.SubElement(e, _q("ssd", "ParameterValues"))
            pv.append(_parameter_set_element(b.parameter_set))
        _write_annotations(e, "ssd", b.annotations)


def _system_element(parent: etree._Element, s: System) -> etree._Element:
    """Write one ``ssd:System`` (its nested systems inside its Elements)."""
    se = etree.SubElement(parent, _q("ssd", "System"), name=s.name)
    _set_opt(se, "description", s.description)
    _write_connectors(se, s.connectors)
    _write_bindings(se, s.parameter_bindings)
    if s.components or s.systems or s.references:
        ee = etree.SubElement(se, _q("ssd", "Elements"))
        for sub in s.systems:
            _system_element(ee, sub)
        for c in s.components:
            ce = etree.SubElement(ee, _q("ssd", "Component"), name=c.name)
            if c.type != FMU_MIME_TYPE:
                ce.set("type", c.type)
            ce.set("source", c.source)
            if c.implementation != "any":
                ce.set("implementation", c.implementation)
            _set_opt(ce, "description", c.description)
            _write_connectors(ce, c.connectors)
            _write_bindings(ce, c.parameter_bindings)
            _write_annotations(ce, "ssd", c.annotations)
        for r in s.references:
            re_ = etree.SubElement(ee, _q("ssd", "SignalDictionaryReference"), name=r.name, dictionary=r.dictionary)
            _set_opt(re_, "description", r.description)
            _write_connectors(re_, r.connectors)
            _write_annotations(re_, "ssd", r.annotations)
    if s.connections:
        cse = etree.SubElement(se, _q("ssd", "Connections"))
        for c in s.connections:
            e = etree.SubElement(cse, _q("ssd", "Connection"))
            _set_opt(e, "description", c.description)
            if c.start_element is not None:
                e.set("startElement", c.start_element)
            e.set("startConnector", c.start_connector)
            if c.end_element is not None:
                e.set("endElement", c.end_element)
            e.set("endConnector", c.end_connector)
            if c.suppress_unit_conversion:
                e.set("suppressUnitConversion", "true")
            if c.transformation is not None:
                etree.SubElement(e, _q("ssc", "LinearTransformation"),
                                 factor=_fmt_real(c.transformation.factor), offset=_fmt_real(c.transformation.offset))
            _write_annotations(e, "ssd", c.annotations)
    if s.signal_dictionaries:
        de = etree.SubElement(se, _q("ssd", "SignalDictionaries"))
        for d in s.signal_dictionaries:
            if d.xml:  # as read
                de.append(etree.fromstring(d.xml))
                continue
            el = etree.SubElement(de, _q("ssd", "SignalDictionary"), name=d.name)
            if d.source is not None:
                el.set("source", d.source)
                continue
            inline = etree.SubElement(el, _q("ssb", "SignalDictionary"), version="1.0")
            for entry in d.entries:
                ee_ = etree.SubElement(inline, _q("ssb", "DictionaryEntry"), name=entry.name)
                te = etree.SubElement(ee_, _q("ssc", entry.type))
                if entry.unit:
                    te.set("unit", entry.unit)
    _write_annotations(se, "ssd", s.annotations)
    return se


def _has_dictionaries(s: System) -> bool:
    return bool(s.signal_dictionaries) or any(_has_dictionaries(sub) for sub in s.systems)


def _structure_element(structure: SystemStructure) -> etree._Element:
    top = structure.nested_system or structure.system
    nsmap = {"ssd": NS["ssd"], "ssc": NS["ssc"], "ssv": NS["ssv"]}
    if _has_dictionaries(top):
        nsmap["ssb"] = NS["ssb"]
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=nsmap)
    root.set("version", structure.version or "1.0")
    root.set("name", structure.name)
    _set_opt(root, "description", structure.description)
    _set_opt(root, "generationTool", structure.generation_tool)
    _system_element(root, top)
    _write_units(root, "ssd", structure.units)
    de = structure.default_experiment
    if de is not None:
        dee = etree.SubElement(root, _q("ssd", "DefaultExperiment"))
        _set_opt(dee, "startTime", de.start_time)
        _set_opt(dee, "stopTime", de.stop_time)
        _write_annotations(dee, "ssd", de.annotations)
    _write_annotations(root, "ssd", structure.annotations)
    return root


def ssd_to_bytes(structure: SystemStructure) -> bytes:
    """Serialise a system structure as ``.ssd`` XML (UTF-8, with declaration)."""
    return etree.tostring(_structure_element(structure), xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_ssd(structure: SystemStructure, path: Union[str, os.PathLike]) -> Path:
    """Write a system structure to an ``.ssd`` file; returns the path.

    Parameter sets of bindings with a ``source`` are *not* written here (they are
    separate files: use :func:`write_ssv`); inline sets are written inline.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(ssd_to_bytes(structure))
    return p


def master_annotation(step_size: Optional[float] = None, scheme: Optional[str] = None,
                      order: Optional[Sequence[str]] = None,
                      out_of_process: Optional[Mapping[str, Optional[float]]] = None) -> Annotation:
    """Our ``org.stewart-cosim`` annotation holding step size, scheme, order and out-of-process components."""
    el = etree.Element(f"{{{COSIM_NS}}}MasterAlgorithm", nsmap={"sc": COSIM_NS})
    if step_size is not None:
        el.set("stepSize", _fmt_real(step_size))
    if scheme is not None:
        el.set("scheme", scheme)
    for name in order or ():
        etree.SubElement(el, f"{{{COSIM_NS}}}Step", component=name)
    for name, timeout in (out_of_process or {}).items():
        o = etree.SubElement(el, f"{{{COSIM_NS}}}OutOfProcess", component=name)
        if timeout is not None:
            o.set("timeout", _fmt_real(timeout))
    return Annotation(type=COSIM_ANNOTATION_TYPE, xml=etree.tostring(el, encoding="unicode"))


def step_size_annotations(step_size: float, scheme: Optional[str] = None,
                          order: Optional[Sequence[str]] = None) -> Dict[str, List[Annotation]]:
    """Annotations carrying the step size for this master, libcosim/OSP and OMSimulator.

    Returns
    -------
    dict
        ``{"default_experiment": [ours, OSP], "system": [OMSimulator]}``: put the
        first into :attr:`DefaultExperiment.annotations`, the second into
        :attr:`System.annotations` (where each tool looks for them).
    """
    osp = etree.Element(f"{{{OSP_NS}}}Algorithm", nsmap={"osp": OSP_NS})
    etree.SubElement(osp, f"{{{OSP_NS}}}FixedStepAlgorithm", baseStepSize=_fmt_real(step_size))
    oms = etree.Element(f"{{{OMS_NS}}}Annotations", nsmap={"oms": OMS_NS})
    si = etree.SubElement(oms, f"{{{OMS_NS}}}SimulationInformation")
    etree.SubElement(si, f"{{{OMS_NS}}}FixedStepMaster", description="oms-ma", stepSize=_fmt_real(step_size))
    return {
        "default_experiment": [master_annotation(step_size, scheme, order),
                               Annotation(OSP_ANNOTATION_TYPE, etree.tostring(osp, encoding="unicode"))],
        "system": [Annotation(OMS_ANNOTATION_TYPE, etree.tostring(oms, encoding="unicode"))],
    }


