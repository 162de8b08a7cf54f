"""Build the affine test FMU (``affine.c`` over the native FMI layer compiled with
NATIVE_FEEDTHROUGH), ``y = a u + b + c u^3`` with direct feedthrough, with :mod:`cosim.fmi.compile`.

``dependencies`` chooses what its ModelStructure says of ``y``: ``"declared"`` (``y``
depends on ``u``, the truth), ``"absent"`` (no ``dependencies`` attribute: FMI 2.0
says the output then depends on every input) or ``"none"`` (``dependencies=""``, a
false claim of no feedthrough, which hides the loop from the master).
"""
from __future__ import annotations

import uuid
import zipfile
from pathlib import Path

from lxml import etree

from cosim.fmi.check import platform_dir
from cosim.fmi.compile import compile_shared, fmi_headers
from stewart_cosim.build import FMI2_BASE
from stewart_cosim.native_fmus import NATIVE_DIR, vars_header

HERE = Path(__file__).resolve().parent
IDENT = "Affine"

#: name, causality, variability, start, description (value reference = position)
VARIABLES = [
    ("u", "input", "continuous", "0.0", "input"),
    ("y", "output", "continuous", None, "a u + b + c u^3"),
    ("a", "parameter", "tunable", "0.5", "gain"),
    ("b", "parameter", "tunable", "0.0", "offset"),
    ("c", "parameter", "tunable", "0.0", "cubic coefficient"),
]


def model_description(guid: str, dependencies: str = "declared"):
    root = etree.Element("fmiModelDescription", fmiVersion="2.0", modelName=IDENT, guid=guid,
                         generationTool="stewart-cosim tests", variableNamingConvention="structured",
                         numberOfEventIndicators="0")
    etree.SubElement(root, "CoSimulation", modelIdentifier=IDENT, canHandleVariableCommunicationStepSize="true",
                     canNotUseMemoryManagementFunctions="true", canGetAndSetFMUstate="true",
                     canSerializeFMUstate="true")
    etree.SubElement(root, "DefaultExperiment", startTime="0", stopTime="1", stepSize="0.001")
    mv = etree.SubElement(root, "ModelVariables")
    for vr, (name, causality, variability, start, description) in enumerate(VARIABLES):
        attrs = dict(name=name, valueReference=str(vr), description=description, causality=causality,
                     variability=variability)
        if causality == "output":
            attrs["initial"] = "calculated"
        el = etree.SubElement(etree.SubElement(mv, "ScalarVariable", **attrs), "Real")
        if start is not None:
            el.set("start", start)
    ms = etree.SubElement(root, "ModelStructure")
    out = etree.SubElement(etree.SubElement(ms, "Outputs"), "Unknown", index="2")
    init = etree.SubElement(etree.SubElement(ms, "InitialUnknowns"), "Unknown", index="2")
    if dependencies == "declared":
        out.set("dependencies", "1")
        init.set("dependencies", "1 3 4 5")
    elif dependencies == "none":
        out.set("dependencies", "")
        init.set("dependencies", "3 4 5")
    elif dependencies != "absent":
        raise ValueError(f"dependencies must be declared, absent or none, not {dependencies!r}")
    return root


def build_affine(out_dir: Path, dependencies: str = "declared") -> Path:
    """``out_dir/Affine_<dependencies>.fmu``."""
    out_dir = Path(out_dir)
    work = out_dir / f"affine_{dependencies}"
    work.mkdir(parents=True, exist_ok=True)
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"stewart-cosim/tests/affine/{dependencies}")) + "}"
    root = model_description(guid, dependencies)
    (work / "native_vars.h").write_text(vars_header(root, IDENT, guid))
    lib = compile_shared([NATIVE_DIR / "fmi2_native.c", HERE / "affine.c", FMI2_BASE[0]], work / "lib", IDENT,
                         include_dirs=[work, NATIVE_DIR, FMI2_BASE[0].parent, fmi_headers("2")], libraries=["m"],
                         defines={"NATIVE_FEEDTHROUGH": "1"})
    fmu = out_dir / f"{IDENT}_{dependencies}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", etree.tostring(root, xml_declaration=True, encoding="UTF-8",
                                                          pretty_print=True))
        z.write(lib, f"binaries/{platform_dir()}/{IDENT}.so")
    return fmu
