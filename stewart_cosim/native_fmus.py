"""Build the native FMUs: the plant and the controller in C, with no Python inside.

A native FMU has the variables of its Python twin (same names, value references,
units, start values; ``fmus/INTERFACE.md``), taken from that FMU's model
description, so the two are interchangeable in an SSP by the component's
``source`` alone. Its binary is

- ``fmus/native/fmi2_native.c``: the FMI 2.0 co-simulation layer (state machine,
  value access rules, discard without a trace, FMU state as plain-data copies), or
  ``fmus/native/fmi3_native.c``, the FMI 3.0 one, whose array variables group the
  twin's vector elements (:mod:`stewart_cosim.native_fmi3` writes its model description);
- ``native_vars.h``: the variable table, written here from the model description;
- the model: ``plant_model.c`` (RK4 substeps over the dynamics generated from the
  numpy model by :mod:`stewart_model.codegen`) or ``ladrc_model.c`` (the LADRC law,
  ``ladrc_core.c``, with B from the generated mass matrix and H_p at home);

compiled with the machine's C compiler (:mod:`cosim.fmi.compile`). ``sources/`` in the
FMU holds all of it, so a receiver can compile for another platform.
"""
from __future__ import annotations

import hashlib
import logging
import re
import sys
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional, Sequence

from stewart_cosim.build import FMI2_BASE, SOURCE_ROOT, BuildError, _platform_dir, _xml, build_fmu, check_fmu

__all__ = ["NativeSource", "NATIVE_SOURCES", "build_native_fmu", "build_native_all", "vars_header"]

log = logging.getLogger(__name__)

NATIVE_DIR = SOURCE_ROOT / "fmus" / "native"


@dataclass(frozen=True)
class NativeSource:
    name: str  #: model identifier of the native FMU
    twin: str  #: the Python FMU whose variables it has
    sources: Sequence[str]  #: C files in fmus/native
    description: str
    generated: bool = True  #: needs the generated dynamics (stewart_model.codegen)
    defines: Dict[str, str] = field(default_factory=dict)  #: compile-time macros
    #: twin name -> (name, unit) in this FMU (a vendor's naming); the C keeps the twin's macros
    renames: Dict[str, tuple] = field(default_factory=dict)
    #: "co-simulation", or "model-exchange": the layer compiled with NATIVE_MODEL_EXCHANGE
    #: (fmi2_native_me.c), the model's model_me_* functions, state variables in the model description
    kind: str = "co-simulation"
    fmi: str = "2.0"  #: FMI version of the FMU: "2.0" (fmi2_native.c) or "3.0" (fmi3_native.c, array variables)


def _vendor_renames() -> Dict[str, tuple]:
    out = {}
    for i in range(1, 7):
        out[f"leg.force[{i}]"] = (f"u[{i}]", "mN")
        out[f"leg.force_command[{i}]"] = (f"u_cmd[{i}]", "mN")
        out[f"payload.pose[{i}]"] = (f"y[{i}]", None)
    return out


#: the plant refuses parameters as its Python twin does, before the layer's own checks
#: (plant_model.c's model_check_parameters, platform_check.h)
PLANT_DEFINES = {"NATIVE_PARAMETER_CHECK": "1"}

NATIVE_SOURCES: Dict[str, NativeSource] = {
    "StewartPlatformNative": NativeSource(
        "StewartPlatformNative", "StewartPlatform", ("fmi2_native.c", "plant_model.c", "plant_core.c"),
        "Hybrid six-axis Stewart isolation platform, native C: nonlinear dynamics generated from the Python model, "
        "RK4 substeps, fourth-order Taylor base hold", defines=PLANT_DEFINES),
    "LADRCNative": NativeSource(
        "LADRCNative", "LADRC", ("fmi2_native.c", "ladrc_model.c", "ladrc_core.c", "plant_core.c"),
        "Six-channel LADRC with decoupling u = B^-1 U, native C (B from the generated mass matrix and H_p at home)"),
    # A stand-in for a vendor's controller (a generated Simulink FMU, say): the native LADRC with
    # other variable names (y[i] in, u[i] out) and its forces in mN, wired by the SSP alone.
    "LADRCVendor": NativeSource(
        "LADRCVendor", "LADRC", ("fmi2_native.c", "ladrc_model.c", "ladrc_core.c", "plant_core.c"),
        "LADRC as a vendor might export it: measurement y[1..6], leg forces u[1..6] and u_cmd[1..6] in mN "
        "(u_max stays in N); otherwise LADRCNative", defines={"LADRC_FORCE_SCALE": "1000.0"},
        renames=_vendor_renames()),
    "BaseExcitationNative": NativeSource(
        "BaseExcitationNative", "BaseExcitation", ("fmi2_native.c", "excitation_model.c"),
        "Base-motion source for the Stewart platform, native C: sine, pulse or sweep on one axis of the base pose, "
        "with its exact first four time derivatives (the random multisine is in the Python BaseExcitation only)",
        generated=False),
    # The plant for an importer that integrates it (FMI 2.0 model exchange): the same variables and
    # holds, the state X and its derivative from the generated dynamics (fmus/README.md, "Model exchange").
    "StewartPlatformNativeME": NativeSource(
        "StewartPlatformNativeME", "StewartPlatform", ("fmi2_native.c", "plant_model.c", "plant_core.c"),
        "Hybrid six-axis Stewart isolation platform, native C, FMI 2.0 model exchange: the state derivative from "
        "the nonlinear dynamics generated from the Python model; inputs held as in the co-simulation FMU "
        "(forces constant, fourth-order Taylor base hold from the time the base motion is set)",
        defines={**PLANT_DEFINES, "NATIVE_MODEL_EXCHANGE": "1"}, kind="model-exchange"),
    # FMI 3.0 co-simulation twins of the two (fmus/native/fmi3_native.c): the same model code, the
    # vectors of one unit as array variables (leg.force of dimension 6, payload.inertia of 3 x 3, ...)
    "StewartPlatformNative3": NativeSource(
        "StewartPlatformNative3", "StewartPlatform", ("fmi3_native.c", "plant_model.c", "plant_core.c"),
        "StewartPlatformNative as FMI 3.0 co-simulation (array variables): nonlinear dynamics generated from the "
        "Python model, RK4 substeps, fourth-order Taylor base hold", defines=PLANT_DEFINES, fmi="3.0"),
    "LADRCNative3": NativeSource(
        "LADRCNative3", "LADRC", ("fmi3_native.c", "ladrc_model.c", "ladrc_core.c", "plant_core.c"),
        "LADRCNative as FMI 3.0 co-simulation (array variables): six-channel LADRC with decoupling u = B^-1 U",
        fmi="3.0"),
}

#: C files a layer includes rather than compiles (shipped in sources/, part of the fingerprint)
INCLUDED_SOURCES = ("fmi2_native_me.c",)

#: the model-exchange plant's state (plant_core.h's X) and its nominal magnitudes (plant_model.c's ME_NOMINAL_*)
PLANT_STATES = ([(f"state[{i + 1}]", ["m", "m", "m", "rad", "rad", "rad"][i], 1e-6,
                  f"payload pose displacement from home, component {i + 1} (x, y, z, phi, theta, psi) [model exchange "
                  "state]") for i in range(6)]
                + [(f"state[{i + 7}]", ["m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s"][i], 1e-4,
                    f"payload twist in O, component {i + 1} (velocity of P's origin, then angular velocity) [model "
                    "exchange state]") for i in range(6)])

_TYPES = {"Real": "T_REAL", "Integer": "T_INTEGER", "Boolean": "T_BOOLEAN", "String": "T_STRING"}
_CAUSALITY = {"parameter": "C_PARAMETER", "calculatedParameter": "C_CALCULATED", "input": "C_INPUT",
              "output": "C_OUTPUT", "local": "C_LOCAL"}
_VARIABILITY = {"constant": "V_CONSTANT", "fixed": "V_FIXED", "tunable": "V_TUNABLE", "discrete": "V_DISCRETE",
                "continuous": "V_CONTINUOUS"}


def _macro(name: str) -> str:
    return "VR_" + re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9]", "_", name)).strip("_").upper()


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def vars_header(root, model_identifier: str, guid: str, macro_names: Optional[Dict[int, str]] = None) -> str:
    """``native_vars.h`` for a model description (lxml root): the variable table indexed by
    value reference, a ``VR_<NAME>`` macro per variable (named after ``macro_names[vr]``
    when given: the twin's names, which the model's C uses), and the ``Values`` struct."""
    svs = list(root.find("ModelVariables"))
    vrs = [int(sv.get("valueReference")) for sv in svs]
    if sorted(vrs) != list(range(len(vrs))):
        raise BuildError(f"{model_identifier}: value references are not 0..{len(vrs) - 1}; the native layer indexes "
                         "its variables by value reference")
    by_vr = dict(zip(vrs, svs))
    rows, macros, n_str = [], [], 0
    for vr in range(len(svs)):
        sv = by_vr[vr]
        typ = next(iter(sv)).tag
        el = sv.find(typ)
        causality = sv.get("causality", "local")
        variability = sv.get("variability", "continuous")
        start = el.get("start")
        lo = el.get("min") if typ == "Real" else None
        hi = el.get("max") if typ == "Real" else None
        bounds = f"{repr(float(lo)) if lo is not None else '-INFINITY'}, {repr(float(hi)) if hi is not None else 'INFINITY'}"
        if typ == "String":
            rows.append(f'    {{{_c_string(sv.get("name"))}, T_STRING, {_CAUSALITY[causality]}, '
                        f'{_VARIABILITY[variability]}, {n_str}, 0.0, {_c_string(start or "")}, {bounds}}},')
            n_str += 1
        else:
            value = {"true": "1.0", "false": "0.0"}.get(start, start) if start is not None else "0.0"
            rows.append(f'    {{{_c_string(sv.get("name"))}, {_TYPES[typ]}, {_CAUSALITY[causality]}, '
                        f'{_VARIABILITY[variability]}, -1, {float(value)!r}, 0, {bounds}}},')
        macros.append(f"#define {_macro((macro_names or {}).get(vr, sv.get('name')))} {vr}")
    lines = [
        f"/* native_vars.h - variables of {model_identifier}, written by stewart-cosim build from the model */",
        "/* description (the same names, value references and start values as its Python twin). */",
        "#ifndef NATIVE_VARS_H", "#define NATIVE_VARS_H", "#include <math.h>", '#include "native_model.h"',
        f"#define MODEL_IDENTIFIER_STR {_c_string(model_identifier)}",
        f"#define MODEL_GUID {_c_string(guid)}",
        f"#define N_VARS {len(svs)}",
        f"#define N_STRINGS {max(n_str, 1)}",
        *macros,
        "typedef struct { double r[N_VARS]; int i[N_VARS]; char s[N_STRINGS][NATIVE_STRING_MAX]; } Values;",
        "static const NativeVariable VARIABLES[N_VARS] = {", *rows, "};",
        "#endif", "",
    ]
    return "\n".join(lines)


def _platform_offsets() -> str:
    """``platform_params.h``: where each platform parameter sits in the generated functions' ``params``."""
    from stewart_model.parameter_table import PLATFORM_PARAMETERS
    lines = ["/* platform_params.h - offsets in the params vector of the generated dynamics", " * (the order of "
             "stewart_model.parameter_table.PLATFORM_PARAMETERS, row-major), written by stewart-cosim build. */",
             "#ifndef PLATFORM_PARAMS_H", "#define PLATFORM_PARAMS_H"]
    off = 0
    for p in PLATFORM_PARAMETERS:
        n = 1
        for d in p.shape:
            n *= d
        lines.append(f"#define PP_{re.sub(r'[^A-Za-z0-9]', '_', p.name).upper()} {off}  /* {n} value(s) [{p.unit}] */")
        off += n
    lines += [f"#define PP_COUNT {off}", "#endif", ""]
    return "\n".join(lines)


def _native_md(twin_fmu: Path, src: NativeSource, sources_hash: str):
    from lxml import etree

    from cosim import __version__

    with zipfile.ZipFile(twin_fmu) as z:
        root = etree.fromstring(z.read("modelDescription.xml"))
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"stewart-cosim/{src.name}/{sources_hash}"))
    root.set("modelName", src.name)
    root.set("guid", "{" + guid + "}")
    root.set("description", src.description)
    root.set("generationTool", f"stewart-cosim {__version__} (native C)")
    root.set("version", __version__)
    cs = root.find("CoSimulation")
    cs.set("modelIdentifier", src.name)
    cs.set("needsExecutionTool", "false")
    cs.set("canNotUseMemoryManagementFunctions", "true")
    cs.set("canGetAndSetFMUstate", "true")
    cs.set("canSerializeFMUstate", "true")
    if src.renames:
        _rename(root, src.renames)
    if src.twin == "BaseExcitation":  # the seeded multisine needs numpy's random generator
        for sv in root.find("ModelVariables"):
            if sv.get("name") == "signal":
                sv.set("description", "Signal kind: none, sine, pulse or sweep ('random', the seeded multisine, is "
                                      "refused: use the Python BaseExcitation for it)")
    if src.kind == "model-exchange":
        _as_model_exchange(root, src.name)
    if src.twin == "StewartPlatform":  # the native plant integrates the nonlinear dynamics only
        for sv in root.find("ModelVariables"):
            if sv.get("name") == "solver.mode":
                sv.find("String").set("start", "nonlinear")
                sv.set("description", "nonlinear: the full nonlinear dynamics with RK4 substeps (the native plant's "
                                      "only mode; 'linear' is refused: use the Python StewartPlatform for it)")
    return root, "{" + guid + "}"


def _as_model_exchange(root, model_identifier: str) -> None:
    """Turn the plant's co-simulation model description into a model-exchange one: the
    ``ModelExchange`` element in place of ``CoSimulation``, the state ``state[1..12]`` and its
    derivative ``der(state[i])`` (appended, value references after the twin's), and a
    ``ModelStructure`` with the outputs' and derivatives' dependencies on states and inputs."""
    from lxml import etree

    cs = root.find("CoSimulation")
    me = etree.Element("ModelExchange", modelIdentifier=model_identifier, needsExecutionTool="false",
                       completedIntegratorStepNotNeeded="true", canBeInstantiatedOnlyOncePerProcess="false",
                       canNotUseMemoryManagementFunctions="true", canGetAndSetFMUstate="true",
                       canSerializeFMUstate="true", providesDirectionalDerivative="false")
    cs.addprevious(me)
    root.remove(cs)
    mv = root.find("ModelVariables")
    svs = list(mv)
    index = {sv.get("name"): i + 1 for i, sv in enumerate(svs)}  # FMI indices are 1-based list positions
    n = len(svs)
    for sv in svs:
        if sv.get("name") == "solver.substeps":
            sv.set("description", "RK4 steps per communication step of the co-simulation FMU; not used in model "
                                  "exchange, where the importer integrates")
        if sv.get("name") == "solver.mode":
            sv.set("description", "nonlinear: the full nonlinear dynamics (the only mode; 'linear' is refused)")
    der_units = {"m": "m/s", "rad": "rad/s", "m/s": "m/s2", "rad/s": "rad/s2"}
    for i, (name, unit, nominal, description) in enumerate(PLANT_STATES):
        sv = etree.SubElement(mv, "ScalarVariable", name=name, valueReference=str(n + i), description=description,
                              causality="local", variability="continuous", initial="calculated")
        etree.SubElement(sv, "Real", unit=unit, nominal=repr(nominal))
    for i, (name, unit, _, _) in enumerate(PLANT_STATES):
        sv = etree.SubElement(mv, "ScalarVariable", name=f"der({name})", valueReference=str(n + 12 + i),
                              description=f"time derivative of {name} [{der_units[unit]}]", causality="local",
                              variability="continuous", initial="calculated")
        etree.SubElement(sv, "Real", unit=der_units[unit], derivative=str(n + 1 + i))
    states = [str(n + 1 + i) for i in range(12)]
    inputs = [str(index[f"{g}[{i}]"]) for g in ("leg.force", "payload.wrench", "base.pose", "base.velocity",
                                               "base.acceleration", "base.jerk", "base.snap") for i in range(1, 7)]
    base = inputs[12:]

    def deps(group: str) -> str:
        if group in ("payload.pose", "payload.velocity"):
            return " ".join(states)
        if group in ("leg.length", "leg.velocity"):
            return " ".join(base + states)
        return " ".join(inputs + states)  # payload.acceleration: the dynamics, every input

    ms = root.find("ModelStructure")
    for u in ms.find("Outputs"):
        group = svs[int(u.get("index")) - 1].get("name").split("[")[0]
        u.set("dependencies", deps(group))
    derivatives = etree.Element("Derivatives")
    for i in range(12):
        etree.SubElement(derivatives, "Unknown", index=str(n + 13 + i),
                         dependencies=" ".join(states + (inputs if i >= 6 else [])))
    ms.find("Outputs").addnext(derivatives)
    init = ms.find("InitialUnknowns")
    initial = [str(index[f"initial.{q}[{i}]"]) for q in ("pose", "velocity") for i in range(1, 7)]
    for i in range(12):
        etree.SubElement(init, "Unknown", index=str(n + 1 + i), dependencies=" ".join(initial))
    for i in range(12):
        etree.SubElement(init, "Unknown", index=str(n + 13 + i))


def _rename(root, renames: Dict[str, tuple]) -> None:
    """Give the variables in ``renames`` their new names and units (adding the units' definitions)."""
    from lxml import etree

    from stewart_cosim.build import UNIT_EXPONENTS

    used = set()
    for sv in root.find("ModelVariables"):
        if sv.get("name") in renames:
            new, unit = renames[sv.get("name")]
            sv.set("name", new)
            if unit:
                sv.find("Real").set("unit", unit)
                used.add(unit)
            sv.set("description", (sv.get("description") or "").replace("[N]", f"[{unit}]") if unit else
                   sv.get("description") or "")
    units = root.find("UnitDefinitions")
    have = {u.get("name") for u in units}
    for unit in sorted(used - have):
        exps, factor = UNIT_EXPONENTS[unit]
        u = etree.SubElement(units, "Unit", name=unit)
        etree.SubElement(u, "BaseUnit", {**{k: str(v) for k, v in exps.items()}, "factor": repr(factor)})


def build_native_fmu(name: str, out_dir: Path | str = "stewart-build/fmus", force: bool = False) -> Path:
    """Build one native FMU (``StewartPlatformNative`` or ``LADRCNative``) into ``out_dir``.

    Needs a C compiler (:class:`cosim.fmi.compile.CompilerNotFound` otherwise) and, for the
    generated dynamics, CasADi.
    """
    from cosim.fmi.compile import compile_shared, fmi_headers

    try:
        src = NATIVE_SOURCES[name]
    except KeyError:
        raise BuildError(f"unknown native FMU {name!r}; known: {', '.join(NATIVE_SOURCES)}") from None
    out_dir = Path(out_dir)
    twin = build_fmu(src.twin, out_dir, force=force)
    work = out_dir / ".native" / name
    work.mkdir(parents=True, exist_ok=True)
    generated: List[Path] = []
    if src.generated:
        try:
            from stewart_model import codegen

            gen = codegen.generate(work / "generated")
        except ImportError as e:
            raise BuildError(f"native FMU {name}: the dynamics generator needs CasADi ({e}); pip install casadi") from e
        generated = list(gen.paths)
    fmi3 = src.fmi.startswith("3")
    base = [] if fmi3 else [FMI2_BASE[0]]
    base_h = [] if fmi3 else [FMI2_BASE[1]]
    c_sources = [NATIVE_DIR / f for f in src.sources] + base
    included = [] if fmi3 else [NATIVE_DIR / f for f in INCLUDED_SOURCES]
    h = hashlib.sha256()
    if fmi3:  # the FMI 3.0 variables (and so the binary's table) follow from cosim/native_fmi3.py
        h.update(src.fmi.encode() + Path(__file__).with_name("native_fmi3.py").read_bytes())
    for f in c_sources + included + sorted(NATIVE_DIR.glob("*.h")) + base_h + generated:
        h.update(f.name.encode() + f.read_bytes())
    with zipfile.ZipFile(twin) as z:
        h.update(z.read("modelDescription.xml"))
    h.update(repr(sorted(src.defines.items())).encode() + repr(sorted(src.renames.items())).encode())
    root, guid = _native_md(twin, src, h.hexdigest())
    twin_names = {}
    with zipfile.ZipFile(twin) as z:
        from lxml import etree

        for sv in etree.fromstring(z.read("modelDescription.xml")).find("ModelVariables"):
            twin_names[int(sv.get("valueReference"))] = sv.get("name")
    (work / "native_vars.h").write_text(vars_header(root, name, guid, twin_names))
    (work / "platform_params.h").write_text(_platform_offsets())
    headers = [work / "native_vars.h", work / "platform_params.h"]
    if fmi3:
        from stewart_cosim.native_fmi3 import fmi3_model_description, fmi3_variables, vars3_header

        groups = fmi3_variables(root, name)
        (work / "native_vars3.h").write_text(vars3_header(groups, len(root.find("ModelVariables")), name))
        headers.append(work / "native_vars3.h")
        md_xml = _xml(fmi3_model_description(root, groups))
    else:
        md_xml = _xml(root)
    gen_c = [p for p in generated if p.suffix == ".c"]
    lib = compile_shared(c_sources + gen_c, work / "lib", name,
                         include_dirs=[work, NATIVE_DIR, FMI2_BASE[0].parent, fmi_headers("3" if fmi3 else "2")]
                         + sorted({p.parent for p in generated}),
                         libraries=["m"], defines=src.defines)
    fmu = out_dir / f"{name}.fmu"
    arch = _fmi3_platform() if fmi3 else _platform_dir()
    files = {"modelDescription.xml": md_xml,
             f"binaries/{arch}/{name}{'.dylib' if sys.platform == 'darwin' else '.so'}": lib.read_bytes()}
    for f in c_sources + included + sorted(NATIVE_DIR.glob("*.h")) + base_h + generated + headers:
        files[f"sources/{f.name}"] = f.read_bytes()
    files["sources/README.txt"] = _native_readme(name, [f.name for f in c_sources + gen_c], src.defines,
                                                 src.fmi).encode()
    tmp = fmu.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for arc, data in files.items():
            info = zipfile.ZipInfo(arc, date_time=(2026, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if arc.startswith("binaries/") else 0o644) << 16
            z.writestr(info, data)
    tmp.replace(fmu)
    problems = check_fmu(fmu)
    if problems:
        raise BuildError(f"native FMU {name} built but fails validation:\n  " + "\n  ".join(problems))
    log.info("built %s", fmu)
    return fmu


def _fmi3_platform() -> str:
    """FMI 3.0's platform tuple for binaries/ (``x86_64-linux``, ``aarch64-darwin`` ...), as fmpy looks it up."""
    from fmpy import platform_tuple

    return platform_tuple


def _native_readme(name: str, c_files: List[str], defines: Optional[Dict[str, str]] = None, fmi: str = "2.0") -> str:
    d = "".join(f"-D{k}={v} " for k, v in sorted((defines or {}).items()))
    return (f"{name}: C sources of this FMU (stewart-cosim). Compile for another platform with the FMI {fmi} "
            "headers:\n\n"
            f"    cc -O2 -std=c99 -fPIC -shared -fvisibility=hidden {d}-I. -I<FMI {fmi} headers> "
            f"{' '.join(c_files)} \\\n"
            f"       -o ../binaries/<platform>/{name}.so -lm\n\n"
            "stewart_dynamics*.c are generated from the Python model (stewart_model.codegen, CasADi); the rest is "
            "written for stewart-cosim. libc and libm only.\n")


def build_native_all(out_dir: Path | str = "stewart-build", force: bool = False) -> Dict[str, Path]:
    """Build every native FMU into ``out_dir/fmus``."""
    out = Path(out_dir) / "fmus"
    return {n: build_native_fmu(n, out, force=force) for n in NATIVE_SOURCES}
