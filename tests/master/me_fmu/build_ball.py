"""Build the bouncing-ball test FMU (``bouncing_ball.c`` over the native FMI layer compiled with
model exchange) as model exchange, co-simulation, or both, with :mod:`cosim.fmi.compile`."""
from __future__ import annotations

import uuid
import zipfile
from pathlib import Path

from lxml import etree

from stewart_cosim.build import FMI2_BASE, _platform_dir
from cosim.fmi.compile import compile_shared, fmi_headers
from stewart_cosim.native_fmus import NATIVE_DIR, vars_header

HERE = Path(__file__).resolve().parent
IDENT = "BouncingBall"

#: name, causality, variability, type, start, unit, description (value reference = position)
VARIABLES = [
    ("h", "output", "continuous", "Real", None, "m", "height above the floor"),
    ("v", "output", "continuous", "Real", None, "m/s", "vertical velocity"),
    ("g", "parameter", "fixed", "Real", "9.81", "m/s2", "gravity"),
    ("e", "parameter", "fixed", "Real", "0.8", None, "coefficient of restitution"),
    ("h0", "parameter", "fixed", "Real", "1.0", "m", "initial height"),
    ("v0", "parameter", "fixed", "Real", "0.0", "m/s", "initial velocity"),
    ("kick.time", "parameter", "fixed", "Real", "0.3", "s", "time of the kick (a time event)"),
    ("kick.dv", "parameter", "fixed", "Real", "2.0", "m/s", "velocity added by the kick"),
    ("h_mark", "parameter", "fixed", "Real", "0.5", "m", "height below which `below` is set (a step event)"),
    ("v_min", "parameter", "fixed", "Real", "0.1", "m/s", "rebound speed below which the ball rests"),
    ("discard_after", "parameter", "fixed", "Real", "1e300", "s", "fmi2GetDerivatives discards after this time"),
    ("terminate_after", "parameter", "fixed", "Integer", "0", None, "terminateSimulation at this bounce (0: never)"),
    ("bounces", "output", "discrete", "Integer", None, None, "bounces so far"),
    ("below", "output", "discrete", "Boolean", None, None, "h went below h_mark (set at a step event)"),
    ("push", "input", "continuous", "Real", "0.0", "m/s2", "extra upward acceleration"),
    ("der(h)", "local", "continuous", "Real", None, "m/s", "der(h)"),
    ("der(v)", "local", "continuous", "Real", None, "m/s2", "der(v)"),
    ("hold", "input", "discrete", "Boolean", "false", None, "hold the ball where it is (set in event mode)"),
]
UNITS = {"m": {"m": "1"}, "m/s": {"m": "1", "s": "-1"}, "m/s2": {"m": "1", "s": "-2"}, "s": {"s": "1"}}


def model_description(kinds, guid: str):
    root = etree.Element("fmiModelDescription", fmiVersion="2.0", modelName=IDENT, guid=guid,
                         generationTool="stewart-cosim tests", variableNamingConvention="structured",
                         numberOfEventIndicators="1" if "me" in kinds else "0")
    if "me" in kinds:
        etree.SubElement(root, "ModelExchange", modelIdentifier=IDENT, canNotUseMemoryManagementFunctions="true",
                         canGetAndSetFMUstate="true", canSerializeFMUstate="true")
    if "cs" in kinds:
        etree.SubElement(root, "CoSimulation", modelIdentifier=IDENT, canHandleVariableCommunicationStepSize="true",
                         canNotUseMemoryManagementFunctions="true", canGetAndSetFMUstate="true",
                         canSerializeFMUstate="true")
    ud = etree.SubElement(root, "UnitDefinitions")
    for name, exps in UNITS.items():
        etree.SubElement(etree.SubElement(ud, "Unit", name=name), "BaseUnit", **exps)
    mv = etree.SubElement(root, "ModelVariables")
    for vr, (name, causality, variability, typ, start, unit, description) in enumerate(VARIABLES):
        attrs = dict(name=name, valueReference=str(vr), description=description, causality=causality,
                     variability=variability)
        if causality == "output" or causality == "local":
            attrs["initial"] = "calculated"
        sv = etree.SubElement(mv, "ScalarVariable", **attrs)
        el = etree.SubElement(sv, typ)
        if start is not None:
            el.set("start", start)
        if unit:
            el.set("unit", unit)
        if name.startswith("der("):
            el.set("derivative", str([v[0] for v in VARIABLES].index(name[4:-1]) + 1))
    ms = etree.SubElement(root, "ModelStructure")
    outs = etree.SubElement(ms, "Outputs")
    for i in (1, 2, 13, 14):
        etree.SubElement(outs, "Unknown", index=str(i))
    if "me" in kinds:
        der = etree.SubElement(ms, "Derivatives")
        etree.SubElement(der, "Unknown", index="16")
        etree.SubElement(der, "Unknown", index="17")
    init = etree.SubElement(ms, "InitialUnknowns")
    for i in (1, 2, 13, 14) + ((16, 17) if "me" in kinds else ()):
        etree.SubElement(init, "Unknown", index=str(i))
    return root


def build_ball(out_dir: Path, kinds=("me",)) -> Path:
    """``out_dir/BouncingBall_<kinds>.fmu``."""
    out_dir = Path(out_dir)
    work = out_dir / f"ball_{'_'.join(kinds)}"
    work.mkdir(parents=True, exist_ok=True)
    guid = "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"stewart-cosim/tests/ball/{'+'.join(kinds)}")) + "}"
    root = model_description(kinds, guid)
    (work / "native_vars.h").write_text(vars_header(root, IDENT, guid))
    lib = compile_shared([NATIVE_DIR / "fmi2_native.c", HERE / "bouncing_ball.c", FMI2_BASE[0]], work / "lib", IDENT,
                         include_dirs=[work, NATIVE_DIR, FMI2_BASE[0].parent, fmi_headers("2")], libraries=["m"],
                         defines={"NATIVE_MODEL_EXCHANGE": "1"})
    fmu = out_dir / f"{IDENT}_{'_'.join(kinds)}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", etree.tostring(root, xml_declaration=True, encoding="UTF-8",
                                                          pretty_print=True))
        z.write(lib, f"binaries/{_platform_dir()}/{IDENT}.so")
    return fmu
