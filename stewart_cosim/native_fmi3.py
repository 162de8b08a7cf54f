"""The FMI 3.0 model description of a native FMU, from its FMI 2.0 one.

The native FMUs' C (``fmus/native/fmi3_native.c``) keeps every value at the FMI 2.0
twin's value reference; FMI 3.0 sees them grouped into variables:
:func:`fmi3_variables` groups consecutive scalars ``name[1]`` .. ``name[n]`` (or a
full row-major grid ``name[1,1]`` .. ``name[n,m]``) into one array variable ``name``
of dimension n (n x m) when they agree in everything FMI 3.0 gives an array once:
type, causality, variability, initial, unit and min/max. Vectors whose elements
differ in unit (a pose: m, m, m, rad, rad, rad) cannot be one FMI 3.0 array and stay
scalars, with their FMI 2.0 names. A variable's FMI 3.0 value reference is its first
element's FMI 2.0 one; ``time`` (the independent variable FMI 3.0 requires) takes
the next free one.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import List, Optional, Tuple

from stewart_cosim.build import BuildError

__all__ = ["Fmi3Variable", "fmi3_variables", "vars3_header", "fmi3_model_description"]

_INDEXED = re.compile(r"^(?P<base>.+)\[(?P<idx>\d+(?:,\d+)*)\]$")
#: the element part of an FMI 2.0 element's description (stewart_slavekit writes these)
_ELEMENT = re.compile(r", (?:element \d+(?:,\d+)*|row \d+ column \d+)")
_TYPE3 = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


@dataclass
class Fmi3Variable:
    name: str
    first_vr: int  #: the FMI 2.0 value reference of its first element (= its FMI 3.0 value reference)
    shape: Tuple[int, ...]  #: () for a scalar
    elements: list  #: the FMI 2.0 ScalarVariable elements, row-major

    @property
    def count(self) -> int:
        return len(self.elements)


def _signature(sv):
    el = sv[0]
    return (el.tag, sv.get("causality", "local"), sv.get("variability", "continuous"), sv.get("initial"),
            el.get("unit"), el.get("min"), el.get("max"), el.get("declaredType"))


def _grid(indices: List[Tuple[int, ...]]) -> Optional[Tuple[int, ...]]:
    """The shape if ``indices`` are exactly 1..n (x 1..m ...) in row-major order, else None."""
    import itertools

    dims = len(indices[0])
    if any(len(i) != dims for i in indices):
        return None
    shape = tuple(max(i[d] for i in indices) for d in range(dims))
    expected = [tuple(x + 1 for x in t) for t in itertools.product(*[range(n) for n in shape])]
    return shape if indices == expected else None


def fmi3_variables(root, model_identifier: str) -> List[Fmi3Variable]:
    """The FMI 3.0 variables of an FMI 2.0 model description (lxml root), in value reference order."""
    svs = sorted(root.find("ModelVariables"), key=lambda sv: int(sv.get("valueReference")))
    out: List[Fmi3Variable] = []
    i = 0
    while i < len(svs):
        sv = svs[i]
        m = _INDEXED.match(sv.get("name"))
        if m is None or sv[0].tag == "String":
            out.append(Fmi3Variable(sv.get("name"), int(sv.get("valueReference")), (), [sv]))
            i += 1
            continue
        base, sig = m.group("base"), _signature(sv)
        j = i
        run = []
        while j < len(svs):
            mj = _INDEXED.match(svs[j].get("name"))
            if mj is None or mj.group("base") != base:
                break
            run.append(svs[j])
            j += 1
        indices = [tuple(int(x) for x in _INDEXED.match(s.get("name")).group("idx").split(",")) for s in run]
        shape = _grid(indices)
        if shape is not None and all(_signature(s) == sig for s in run) and len(run) > 1:
            out.append(Fmi3Variable(base, int(sv.get("valueReference")), shape, run))
        else:  # elements that FMI 3.0 cannot give one array (e.g. different units): scalars as in FMI 2.0
            out += [Fmi3Variable(s.get("name"), int(s.get("valueReference")), (), [s]) for s in run]
        i = j
    names = [v.name for v in out]
    clash = sorted({n for n in names if names.count(n) > 1} | ({v.name for v in out if not v.shape}
                                                              & {v.name for v in out if v.shape}))
    if clash:
        raise BuildError(f"{model_identifier}: FMI 3.0 variable names would not be unique: {', '.join(clash)}")
    return out


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def vars3_header(groups: List[Fmi3Variable], n_vars: int, model_identifier: str) -> str:
    """``native_vars3.h``: per FMI 2.0 value reference, the element count and name of the FMI 3.0 variable
    that starts there (0 and NULL where none does)."""
    count = ["0"] * n_vars
    names = ["0"] * n_vars
    for g in groups:
        count[g.first_vr] = str(g.count)
        names[g.first_vr] = _c_string(g.name)
    lines = [
        f"/* native_vars3.h - the FMI 3.0 variables of {model_identifier} over its FMI 2.0 table (native_vars.h), */",
        "/* written by stewart-cosim build: an FMI 3.0 value reference is its first element's FMI 2.0 one. */",
        "#ifndef NATIVE_VARS3_H", "#define NATIVE_VARS3_H",
        "#define VR3_TIME N_VARS",
        "static const int V3_COUNT[N_VARS] = {" + ", ".join(count) + "};",
        "static const char *const V3_NAMES[N_VARS] = {" + ", ".join(names) + "};",
        "#endif", "",
    ]
    return "\n".join(lines)


def _fmi3_description(g: Fmi3Variable) -> Optional[str]:
    descs = [s.get("description") for s in g.elements]
    if not g.shape:
        return descs[0]
    stripped = [_ELEMENT.sub("", d) if d else d for d in descs]
    d = stripped[0]
    return (d + f" (an array of {' x '.join(map(str, g.shape))})") if d else None


def fmi3_model_description(root, groups: List[Fmi3Variable]):
    """An FMI 3.0 co-simulation ``fmiModelDescription`` (lxml element) for the FMI 2.0 ``root``."""
    from lxml import etree

    md = etree.Element("fmiModelDescription")
    md.set("fmiVersion", "3.0")
    for a in ("modelName", "description", "author", "version", "generationTool", "generationDateAndTime"):
        if root.get(a) is not None:
            md.set(a, root.get(a))
    md.set("instantiationToken", root.get("guid"))
    md.set("variableNamingConvention", "structured")
    cs2 = root.find("CoSimulation")
    cs = etree.SubElement(md, "CoSimulation")
    cs.set("modelIdentifier", cs2.get("modelIdentifier"))
    cs.set("needsExecutionTool", "false")
    cs.set("canBeInstantiatedOnlyOncePerProcess", "false")
    cs.set("canGetAndSetFMUState", "true")
    cs.set("canSerializeFMUState", "true")
    cs.set("canHandleVariableCommunicationStepSize", cs2.get("canHandleVariableCommunicationStepSize", "false"))
    cs.set("hasEventMode", "false")
    units = root.find("UnitDefinitions")
    if units is not None and len(units):
        md.append(etree.fromstring(etree.tostring(units)))
    cats = etree.SubElement(md, "LogCategories")
    for name, text in (("logStatusWarning", "fmi3Warning"), ("logStatusDiscard", "fmi3Discard"),
                       ("logStatusError", "fmi3Error"), ("logAll", "every status")):
        etree.SubElement(cats, "Category", name=name, description=f"Log messages with {text}.")
    de = root.find("DefaultExperiment")
    if de is not None:
        md.append(etree.fromstring(etree.tostring(de)))
    mv = etree.SubElement(md, "ModelVariables")
    n_vars = len(root.find("ModelVariables"))
    etree.SubElement(mv, "Float64", name="time", valueReference=str(n_vars), causality="independent",
                     variability="continuous", description="Simulation time [s]")
    for g in groups:
        sv = g.elements[0]
        el2 = sv[0]
        tag = _TYPE3[el2.tag]
        v = etree.SubElement(mv, tag)
        v.set("name", g.name)
        v.set("valueReference", str(g.first_vr))
        d = _fmi3_description(g)
        if d:
            v.set("description", d)
        for a in ("causality", "variability", "initial"):
            if sv.get(a) is not None:
                v.set(a, sv.get(a))
        if tag == "Boolean" and sv.get("variability") is None:
            v.set("variability", "discrete")
        for a in ("declaredType", "quantity", "unit", "displayUnit", "min", "max", "nominal"):
            if el2.get(a) is not None:
                v.set(a, el2.get(a))
        starts = [s[0].get("start") for s in g.elements]
        if tag == "String":
            if starts[0] is not None:
                etree.SubElement(v, "Start", value=starts[0])
        elif all(x is not None for x in starts):
            v.set("start", " ".join(starts))
        elif any(x is not None for x in starts):
            raise BuildError(f"{g.name}: some elements have a start value and some do not")
        for n in g.shape:
            etree.SubElement(v, "Dimension", start=str(n))
    # model structure: the FMI 2.0 unknowns and dependencies, per FMI 3.0 variable
    svs = list(root.find("ModelVariables"))
    owner = {}
    for g in groups:
        for s in g.elements:
            owner[int(s.get("valueReference"))] = g.first_vr
    structure = etree.SubElement(md, "ModelStructure")
    ms2 = root.find("ModelStructure")
    for tag2, tag3 in (("Outputs", "Output"), ("InitialUnknowns", "InitialUnknown")):
        seen = {}
        for u in (ms2.find(tag2) if ms2 is not None and ms2.find(tag2) is not None else []):
            vr = owner[int(svs[int(u.get("index")) - 1].get("valueReference"))]
            deps = seen.setdefault(vr, None if u.get("dependencies") is None else [])
            if u.get("dependencies") is not None:
                for idx in u.get("dependencies").split():
                    d = owner[int(svs[int(idx) - 1].get("valueReference"))]
                    if deps is not None and d not in deps:
                        deps.append(d)
        for vr, deps in seen.items():
            e = etree.SubElement(structure, tag3, valueReference=str(vr))
            if deps is not None:
                e.set("dependencies", " ".join(map(str, deps)))
    return md
