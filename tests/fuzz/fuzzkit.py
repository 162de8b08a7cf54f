"""Shared pieces of the fuzz tests: hypothesis settings, hostile values, fake FMUs and packages.

Every property runs seeded (``derandomize=True``: the same examples on every run and
machine) with a bounded number of examples; :data:`FAST` is the default suite's
budget, :data:`SLOW` the ``-m slow`` variant's. A fake FMU here is an ``.fmu`` zip
with a ``modelDescription.xml`` and nothing else: enough for the master's set-up
(model descriptions, connection checks, parameter resolution, stepping order),
which instantiates nothing.
"""
from __future__ import annotations

import math
import zipfile
from pathlib import Path
from typing import Mapping, Optional, Sequence

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from lxml import etree

_COMMON = dict(derandomize=True, deadline=None, database=None, print_blob=False,
               suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                      HealthCheck.function_scoped_fixture])


def budget(n: int) -> settings:
    """Seeded settings with at most ``n`` examples."""
    return settings(max_examples=n, **_COMMON)


#: default-suite budgets (examples per property)
FAST = budget(60)
FAST_FEW = budget(25)
#: the ``slow`` variants
SLOW = budget(600)
SLOW_FEW = budget(150)

# ----------------------------------------------------------------------------- values
HOSTILE_FLOATS = [math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308, -1e308, 1e-308, 5e-324, 2.0 ** 53, -1.0, 1e30]
HOSTILE_INTS = [0, -1, 1, 2 ** 31 - 1, -2 ** 31, 2 ** 31, -2 ** 31 - 1, 2 ** 63, 10 ** 30]
HOSTILE_TEXT = ["", " ", "nan", "NaN", "inf", "-inf", "infinity", "1e400", "-1e400", "0x10", "1_000", "1,5",
                "true", "false", "TRUE", "yes", "2", "1.5", "1e3", "٣", "\x00", "a=b", "[1]", "plant.x", "None",
                "\u2028", "9" * 400, "-0", "+1", " 7 ", "1e-400", "1.0e+00"]


def hostile_floats():
    """Any float (NaN and infinities included), weighted towards the extremes."""
    return st.one_of(st.sampled_from(HOSTILE_FLOATS), st.floats(allow_nan=True, allow_infinity=True),
                     st.floats(min_value=-1e3, max_value=1e3))


def hostile_ints():
    return st.one_of(st.sampled_from(HOSTILE_INTS), st.integers(), st.integers(-10, 10))


def hostile_text(max_size: int = 40):
    return st.one_of(st.sampled_from(HOSTILE_TEXT), st.text(max_size=max_size),
                     st.from_regex(r"-?[0-9]{0,6}(\.[0-9]{0,4})?([eE][-+]?[0-9]{1,4})?", fullmatch=True))


def hostile_values():
    """What a Python caller or a command line may hand over as a value."""
    return st.one_of(hostile_floats(), hostile_ints(), hostile_text(), st.booleans(), st.none(),
                     st.lists(st.integers(), max_size=3), st.complex_numbers(allow_nan=True))


#: variable names in the project's style and beyond: dots, brackets, commas, odd characters
NAME_ALPHABET = "abcxyz_.[]0123456789,: -+/\u00e9\u03c9"


def variable_names():
    return st.one_of(
        st.from_regex(r"[a-z][a-z_]{0,6}(\.[a-z_]{1,6}){0,2}(\[[0-9]{1,2}(,[0-9]{1,2})?\])?", fullmatch=True),
        st.text(alphabet=NAME_ALPHABET, min_size=1, max_size=16),
    )


# ----------------------------------------------------------------------------- fake FMUs
CAUSALITIES = ["input", "output", "parameter", "calculatedParameter", "local", "independent", "structuralParameter"]
VARIABILITIES = ["constant", "fixed", "tunable", "discrete", "continuous"]
TYPES = ["Real", "Integer", "Boolean", "String", "Enumeration"]


def model_description_xml(variables: Sequence[Mapping], units: Sequence[Mapping] = (),
                          model_identifier: str = "Fake", guid: str = "{fake}") -> bytes:
    """An FMI 2.0 co-simulation ``modelDescription.xml`` with these variables.

    Each variable is a mapping with ``name``, ``type`` and optionally ``causality``,
    ``variability``, ``initial``, ``start`` and ``unit``; ``units`` are
    ``{"name": ..., **base unit exponents}``. Attributes are written as given (the
    point is to hand the reader odd ones).
    """
    root = etree.Element("fmiModelDescription", fmiVersion="2.0", modelName=model_identifier, guid=guid,
                         variableNamingConvention="structured")
    etree.SubElement(root, "CoSimulation", modelIdentifier=model_identifier, canHandleVariableCommunicationStepSize="true")
    if units:
        ud = etree.SubElement(root, "UnitDefinitions")
        for u in units:
            ue = etree.SubElement(ud, "Unit", name=str(u["name"]))
            base = {k: str(v) for k, v in u.items() if k != "name"}
            if base:
                etree.SubElement(ue, "BaseUnit", base)
    if any(v["type"] == "Enumeration" for v in variables):
        tds = etree.SubElement(root, "TypeDefinitions")
        st_ = etree.SubElement(tds, "SimpleType", name="E")
        en = etree.SubElement(st_, "Enumeration")
        etree.SubElement(en, "Item", name="one", value="1")
        etree.SubElement(en, "Item", name="two", value="2")
    mv = etree.SubElement(root, "ModelVariables")
    outputs = []
    for i, v in enumerate(variables):
        attrs = {"name": str(v["name"]), "valueReference": str(v.get("vr", i))}
        for key in ("causality", "variability", "initial"):
            if v.get(key) is not None:
                attrs[key] = str(v[key])
        sv = etree.SubElement(mv, "ScalarVariable", attrs)
        t = {}
        if v.get("start") is not None:
            t["start"] = str(v["start"])
        if v.get("unit") is not None and v["type"] == "Real":
            t["unit"] = str(v["unit"])
        if v["type"] == "Enumeration":
            t["declaredType"] = "E"
        etree.SubElement(sv, v["type"], t)
        if v.get("causality") == "output":
            outputs.append(i + 1)
    ms = etree.SubElement(root, "ModelStructure")
    if outputs:
        o = etree.SubElement(ms, "Outputs")
        for i in outputs:
            etree.SubElement(o, "Unknown", index=str(i))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


def write_fake_fmu(path: Path, variables: Sequence[Mapping], units: Sequence[Mapping] = (),
                   model_description: Optional[bytes] = None) -> Path:
    """An ``.fmu`` that holds only a model description (no binary: never instantiated)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("modelDescription.xml", model_description if model_description is not None
                    else model_description_xml(variables, units))
    return path


#: a small, valid system of two fake FMUs: a source (output y) feeding a sink (input u)
SOURCE_VARS = [
    {"name": "y[1]", "type": "Real", "causality": "output", "variability": "continuous", "initial": "exact",
     "start": 0.0, "unit": "m"},
    {"name": "gain", "type": "Real", "causality": "parameter", "variability": "fixed", "start": 1.0, "unit": "1"},
    {"name": "n", "type": "Integer", "causality": "parameter", "variability": "fixed", "start": 3},
    {"name": "on", "type": "Boolean", "causality": "parameter", "variability": "fixed", "start": "true"},
    {"name": "mode", "type": "String", "causality": "parameter", "variability": "fixed", "start": "a"},
]
SINK_VARS = [
    {"name": "u[1]", "type": "Real", "causality": "input", "variability": "continuous", "start": 0.0, "unit": "m"},
    {"name": "k", "type": "Real", "causality": "parameter", "variability": "tunable", "start": 2.0},
    {"name": "c", "type": "Real", "causality": "local", "variability": "constant", "start": 2.0},
]


def write_fake_system(folder: Path, source_vars=SOURCE_VARS, sink_vars=SINK_VARS, connections=None,
                      units=()) -> Path:
    """A packed ``.ssp`` of the two fake FMUs, ``src.y[1] -> dst.u[1]`` unless ``connections`` says otherwise."""
    from cosim import ssp as S

    folder.mkdir(parents=True, exist_ok=True)
    res = folder / "resources"
    write_fake_fmu(res / "Src.fmu", source_vars, units)
    write_fake_fmu(res / "Dst.fmu", sink_vars, units)

    def connectors(vs):
        out = []
        for v in vs:
            if v.get("causality") in ("input", "output", "parameter", "calculatedParameter"):
                t = "Integer" if v["type"] == "Enumeration" else v["type"]
                out.append(S.Connector(str(v["name"]), v["causality"], t, v.get("unit") if t == "Real" else None))
        return out

    system = S.System("fake", components=[
        S.Component("src", "resources/Src.fmu", connectors=connectors(source_vars)),
        S.Component("dst", "resources/Dst.fmu", connectors=connectors(sink_vars)),
    ], connections=list(connections) if connections is not None else [S.Connection("src", "y[1]", "dst", "u[1]")])
    structure = S.SystemStructure("fake", system, generation_tool="stewart-cosim fuzz tests")
    S.write_ssd(structure, folder / "SystemStructure.ssd")
    return S.pack_ssp(folder.with_suffix(".ssp"), folder)
