"""A system as one FMI 2.0 co-simulation FMU: the master's flat system, compiled with its stepping kernel.

:func:`export_fmu` opens the system with :class:`~cosim.master.simulation.Simulation` as far as
its set-up goes (nothing is instantiated): the components and their FMUs, the checked
connections with their linear transformations, the stepping order and scheme, the step, the
values the master would set on every component (the SSD's bindings, parameter sets, start
values), the bus layout. It writes that as a C table (``container_plan.c``, the structures of
``kernel/fmu_container.h``), compiles it with ``kernel/fmu_container.c`` (the container's FMI
2.0 functions) and ``kernel/stepping_kernel.c`` (the master's compiled loop) into the
container's binary, and packs the FMU:

- ``modelDescription.xml``: the system's unconnected inputs, every output of every component
  and the components' parameters, named ``component.variable``, with the components' units,
  descriptions and start values (the resolved values where the system sets one); a
  ``ModelStructure`` whose output dependencies are the component's own, restricted to the
  container's inputs (an input that a connection feeds changes only at a communication
  point); a ``DefaultExperiment`` from the system; a GUID from the content;
- ``binaries/<platform>/<model identifier>.so``: the container;
- ``resources/<component>/``: each component's FMU, extracted;
- ``sources/``: the container's C, to compile it elsewhere.

The container steps the components at the system's step h with the master's arithmetic (the
kernel's loop over the same plan, the times (a + k b) / den rounded once), so an importer that
steps it by h, or by any whole multiple of h, gets the master's numbers bit for bit.

What is refused, with the reason (:class:`ExportError`): a component whose FMU is not
compiled C with a binary for this platform (a pythonfmu FMU, this project's Python FMUs), an
FMI 3.0 or model-exchange component, system input connectors, algebraic loops that the master
would iterate (the kernel does not iterate; ``algebraic_loops="delay"`` exports the one-step
delay), a time grid that is not exact in doubles.
"""
from __future__ import annotations

import hashlib
import logging
import math
import os
import re
import shutil
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Tuple, Union
from xml.sax.saxutils import quoteattr

from cosim.errors import CosimError
from cosim.master.coupling import variable_unit

__all__ = ["export_fmu", "ExportError", "ExportReport", "CONTAINER_SOURCES"]

_log = logging.getLogger(__name__)

_KERNEL_DIR = Path(__file__).with_name("kernel")
#: the container's C: its FMI functions, the table's structures, the master's loop
CONTAINER_SOURCES = (_KERNEL_DIR / "fmu_container.c", _KERNEL_DIR / "fmu_container.h",
                     _KERNEL_DIR / "stepping_kernel.c", _KERNEL_DIR / "stepping_kernel.h")
_TYPE_CODES = {"Real": "CT_REAL", "Integer": "CT_INTEGER", "Boolean": "CT_BOOLEAN", "String": "CT_STRING"}
_CAUSALITY_CODES = {"input": "CT_INPUT", "output": "CT_OUTPUT", "parameter": "CT_PARAMETER"}
_SUFFIXES = {"linux": ".so", "darwin": ".dylib"}
#: in a binary, the marks of a Python extension that needs an interpreter in the process
_PYTHON_MARKS = (b"_Py_NoneStruct", b"Py_InitializeEx", b"PyGILState_Ensure")


class ExportError(CosimError):
    """The system cannot be exported as one FMU; the message says why and names the component."""


@dataclass(frozen=True)
class ExportReport:
    """What :func:`export_fmu` wrote.

    Attributes
    ----------
    path : pathlib.Path
        The FMU.
    model_identifier, guid : str
    components : list of str
        The components inside, in the system's order.
    order : list of str
        Their stepping order; ``scheme`` the coupling scheme.
    step_size, start_time : float
        The inner step h [s] and t_0 [s]; ``stop_time`` the DefaultExperiment's, or None.
    inputs, outputs, parameters : list of str
        The container's variables by causality (``component.variable``).
    notes : list of str
        Variables left out and why; the master's warnings about the system.
    """

    path: Path
    model_identifier: str
    guid: str
    components: List[str]
    order: List[str]
    scheme: str
    step_size: float
    start_time: float
    stop_time: Optional[float]
    inputs: List[str]
    outputs: List[str]
    parameters: List[str]
    notes: List[str] = field(default_factory=list)


@dataclass
class _Exposed:
    name: str
    component: int
    variable: Any  # fmpy ModelVariable
    causality: str
    type: str
    start: Any  # None: no start attribute


# ---------------------------------------------------------------------- refusals
def _folder(index: int, component: str) -> str:
    """The component's folder under the container's ``resources/``: its name where that is a plain file name."""
    return component if re.fullmatch(r"[\w.-]+", component) and component.strip(".") else f"component{index}"


def _python_backed(unzipdir: Path, binary: Path) -> Optional[str]:
    """Why a component's FMU needs Python in the process, or None."""
    resources = unzipdir / "resources"
    for marker in ("slavemodule.txt", "pyfmu_env.py"):
        if (resources / marker).is_file():
            return f"it is a Python FMU (resources/{marker}: a pythonfmu slave)"
    try:
        data = binary.read_bytes()
    except OSError:
        return None
    for mark in _PYTHON_MARKS:
        if mark in data:
            return f"its binary calls the Python C API ({mark.decode()}): it needs an interpreter in the process"
    return None


def _check_components(sim, platform: str, suffix: str) -> None:
    from cosim.fmi.fmi3 import FlatModelDescription

    problems = []
    for comp in sim.structure.system.components:
        name, md = comp.name, sim.model_descriptions[comp.name]
        if isinstance(md, FlatModelDescription):
            problems.append(f"component {name!r} ({comp.source}) is an FMI 3.0 FMU; the container is FMI 2.0 and "
                            "holds FMI 2.0 co-simulation FMUs only")
            continue
        if name in sim.model_exchange or md.coSimulation is None:
            problems.append(f"component {name!r} ({comp.source}) runs as model exchange (the master integrates it); "
                            "the container holds FMI 2.0 co-simulation FMUs only")
            continue
        unzipdir = Path(sim._unzipdirs[comp.source])
        binary = unzipdir / "binaries" / platform / f"{md.coSimulation.modelIdentifier}{suffix}"
        why = _python_backed(unzipdir, binary)
        if why is not None:
            problems.append(f"component {name!r} ({comp.source}): {why}; the container runs compiled C FMUs "
                            "only (this project's native FMUs are the C twins of its Python ones)")
            continue
        if not binary.is_file():
            problems.append(f"component {name!r} ({comp.source}) has no binary for this platform "
                            f"(binaries/{platform}/{binary.name})")
    connectors = [c.name for c in sim.structure.system.connectors if c.kind == "input"]
    if connectors:
        problems.append(f"the system has input connectors ({', '.join(connectors)}); the container exposes "
                        "the components' unconnected inputs, not system connectors: connect them inside, or "
                        "leave the components' inputs unconnected")
    if sim.algebraic_loops_mode == "iterate" and (sim.loops or sim.initial_loops):
        loops = [str(loop) for loop in sim.loops + sim.initial_loops]
        problems.append(f"the system has algebraic loops that the master solves by iteration ({'; '.join(loops)}); "
                        "the container's loop does not iterate: export with algebraic_loops='delay' "
                        "(--loops delay) to export the one-step delay")
    if problems:
        raise ExportError("the system cannot be exported as one FMU: " + "; ".join(problems))


# ---------------------------------------------------------------------- C text
def _c_double(x: float) -> str:
    x = float(x)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return x.hex()  # C99 hexadecimal floating constant: exactly this double


def _c_string(text: str) -> str:
    out = []
    for b in str(text).encode("utf-8"):
        ch = chr(b)
        if ch in '"\\':
            out.append("\\" + ch)
        elif 32 <= b < 127 and ch != "?":  # '?' escaped: no trigraphs
            out.append(ch)
        else:
            out.append(f"\\{b:03o}")
    return '"' + "".join(out) + '"'


def _array(ctype: str, name: str, items: Sequence[str]) -> Tuple[str, str]:
    """(declaration, expression) of a static array, or ("", "NULL") when empty."""
    if not items:
        return "", "NULL"
    body = ",\n    ".join(", ".join(items[i:i + 8]) for i in range(0, len(items), 8))
    return f"static const {ctype} {name}[{len(items)}] = {{\n    {body}\n}};\n", name


def _typed(kind: str, value: Any) -> Any:
    if kind == "Real":
        return float(value)
    if kind == "Integer":
        return int(value)
    if kind == "Boolean":
        return 1 if value in (True, 1, "true", "1") or (isinstance(value, str) and value.lower() == "true") else 0
    return str(value)


def _plan_source(sim, model_identifier: str, guid: str, exposed: Sequence[_Exposed], platform: str,
                 suffix: str) -> str:
    """``container_plan.c``: the system's table."""
    layout = sim._layout
    names = sim.component_names
    decls: List[str] = []
    components: List[str] = []
    links_to: Dict[str, list] = {c: [] for c in names}
    for link in sim.links:
        if link.target.component is not None:
            links_to[link.target.component].append(link)
    values: Dict[str, list] = {c: [] for c in names}
    for (comp, _), rv in sim._values.items():
        if comp is not None:
            values[comp].append((rv.variable, rv.value))
    for i, comp in enumerate(names):
        md = sim.model_descriptions[comp]
        variables = {v.name: v for v in md.modelVariables}
        p = f"c{i}"
        # the values the master sets: one call per FMI type, types in the order they first appear
        groups: Dict[str, list] = {}
        for v, value in values[comp]:
            kind = "Integer" if v.type == "Enumeration" else v.type
            groups.setdefault(kind, []).append((v.valueReference, _typed(kind, value)))
        starts = []
        for j, (kind, pairs) in enumerate(groups.items()):
            d, vr = _array("unsigned int", f"{p}_start{j}_vr", [f"{r}u" for r, _ in pairs])
            decls.append(d)
            reals = ints = strings = "NULL"
            if kind == "Real":
                d, reals = _array("double", f"{p}_start{j}_values", [_c_double(x) for _, x in pairs])
            elif kind in ("Integer", "Boolean"):
                d, ints = _array("int", f"{p}_start{j}_values", [str(int(x)) for _, x in pairs])
            else:
                d, strings = _array("char *const", f"{p}_start{j}_values", [_c_string(x) for _, x in pairs])
            decls.append(d)
            starts.append(f"{{{_TYPE_CODES[kind]}, {len(pairs)}, {vr}, {reals}, {ints}, {strings}}}")
        d, start = (_array("ct_values", f"{p}_start", starts))
        decls.append(d)
        # Real inputs, sorted by their source slot (as the master's ports)
        real = sorted((l for l in links_to[comp] if l.type == "Real"), key=lambda l: layout.index(str(l.source)))
        in_vr = in_src = factor = offset = "NULL"
        in_offset = 0
        if real:
            src = [layout.index(str(l.source)) for l in real]
            d, in_vr = _array("unsigned int", f"{p}_in_vr", [f"{variables[l.target.name].valueReference}u"
                                                             for l in real])
            decls.append(d)
            identity = all(l.is_identity for l in real)
            if identity and src == list(range(src[0], src[0] + len(src))):
                in_offset = src[0]
            else:
                d, in_src = _array("intptr_t", f"{p}_in_src", [str(s) for s in src])
                decls.append(d)
                if not identity:
                    d, factor = _array("double", f"{p}_factor", [_c_double(l.factor) for l in real])
                    decls.append(d)
                    d, offset = _array("double", f"{p}_offset", [_c_double(l.offset) for l in real])
                    decls.append(d)
        fr = sim._fetch_real[comp]
        out_vr, out_offset = "NULL", 0
        if fr:
            d, out_vr = _array("unsigned int", f"{p}_out_vr", [f"{v.valueReference}u" for v in fr])
            decls.append(d)
            out_offset = layout.index(f"{comp}.{fr[0].name}")
        disc_in, disc_out = [], []
        for kind in ("Integer", "Boolean"):
            ls = [l for l in links_to[comp] if ("Integer" if l.type == "Enumeration" else l.type) == kind]
            if ls:
                t = len(disc_in)
                d, vr = _array("unsigned int", f"{p}_din{t}_vr", [f"{variables[l.target.name].valueReference}u"
                                                                  for l in ls])
                decls.append(d)
                d, src = _array("intptr_t", f"{p}_din{t}_src", [str(layout.index(str(l.source))) for l in ls])
                decls.append(d)
                disc_in.append(f"{{{int(kind == 'Boolean')}, {len(ls)}, {vr}, {src}, 0}}")
            vs = sim._fetch_disc[comp][kind]
            if vs:
                t = len(disc_out)
                d, vr = _array("unsigned int", f"{p}_dout{t}_vr", [f"{v.valueReference}u" for v in vs])
                decls.append(d)
                disc_out.append(f"{{{int(kind == 'Boolean')}, {len(vs)}, {vr}, NULL, "
                                f"{layout.index(f'{comp}.{vs[0].name}')}}}")
        d, din = _array("ct_discrete", f"{p}_disc_in", disc_in)
        decls.append(d)
        d, dout = _array("ct_discrete", f"{p}_disc_out", disc_out)
        decls.append(d)
        tol = sim.tolerance_of(comp)
        components.append(
            f"{{{_c_string(comp)}, {_c_string(_folder(i, comp))}, {_c_string(md.coSimulation.modelIdentifier)}, "
            f"{_c_string(md.guid)}, {int(tol is not None)}, {_c_double(tol or 0.0)}, {len(starts)}, {start}, "
            f"{len(real)}, {in_vr}, {in_src}, {in_offset}, {factor}, {offset}, {len(fr)}, {out_vr}, {out_offset}, "
            f"{len(disc_in)}, {len(disc_out)}, {din}, {dout}}}")
    d, comps = _array("ct_component", "components", components)
    decls.append(d)
    d, step_order = _array("size_t", "step_order", [str(names.index(c)) for c in sim.order])
    decls.append(d)
    d, init_order = _array("size_t", "init_order", [str(names.index(c)) for c in sim.init_order])
    decls.append(d)
    variables = [f"{{{_TYPE_CODES[e.type]}, {_CAUSALITY_CODES[e.causality]}, {e.component}, "
                 f"{e.variable.valueReference}u, {_c_string(e.name)}}}" for e in exposed]
    d, var = _array("ct_variable", "variables", variables)
    decls.append(d)
    head = ("/* The table of an exported system (fmu_container.h), written by cosim/master/container.py. */\n"
            "#include <math.h>\n#include <stddef.h>\n#include <stdint.h>\n\n#include \"fmu_container.h\"\n\n")
    system = (f"const ct_system CT_SYSTEM = {{\n    {_c_string(model_identifier)}, {_c_string(guid)}, "
              f"{_c_string(platform)}, {_c_string(suffix)},\n    {len(names)}, {comps}, {step_order}, {init_order}, "
              f"{int(sim.scheme == 'jacobi')},\n    {len(layout)}, {_c_double(sim.step_size)}, "
              f"INT64_C({sim._a}), INT64_C({sim._b}), INT64_C({sim._den}), {_c_double(sim.time_of(0))},\n"
              f"    {len(exposed)}, {var}\n}};\n")
    return head + "".join(x for x in decls if x) + "\n" + system


# ---------------------------------------------------------------------- the model description
def _xml_value(kind: str, value: Any) -> str:
    if kind == "Real":
        return repr(float(value))
    if kind == "Integer":
        return str(int(value))
    if kind == "Boolean":
        return "true" if _typed("Boolean", value) else "false"
    return str(value)


def _exposed_variables(sim, notes: List[str]) -> List[_Exposed]:
    loose = set(sim.unconnected_inputs)
    out: List[_Exposed] = []
    for i, comp in enumerate(sim.component_names):
        for v in sim.model_descriptions[comp].modelVariables:
            name = f"{comp}.{v.name}"
            if v.causality == "input":
                if name not in loose:
                    continue
            elif v.causality == "parameter":
                if v.variability not in ("fixed", "tunable"):
                    continue
            elif v.causality != "output":
                continue
            if v.type not in _TYPE_CODES:
                notes.append(f"{name} is not exported: its type is {v.type} (the container declares no type "
                             "definitions)")
                continue
            rv = sim._values.get((comp, v.name))
            start = rv.value if rv is not None else v.start
            if v.causality in ("input", "parameter") and start is None:
                notes.append(f"{name} is not exported: it has no start value")
                continue
            if v.causality == "output":
                start = v.start if v.initial in ("exact", "approx") else None
            out.append(_Exposed(name, i, v, v.causality, v.type, start))
    return out


def _units(sim) -> Dict[str, Any]:
    """Unit name -> the first component's definition of it (None: declared by no component)."""
    units: Dict[str, Any] = {}
    for comp in sim.component_names:
        for u in getattr(sim.model_descriptions[comp], "unitDefinitions", None) or []:
            units.setdefault(u.name, u)
    return units


def _model_description(sim, model_identifier: str, guid: str, exposed: Sequence[_Exposed],
                       description: str) -> str:
    units = _units(sim)
    used = {variable_unit(e.variable) for e in exposed if e.type == "Real"} - {None}
    index = {id(e): k + 1 for k, e in enumerate(exposed)}  # ModelVariables are indexed from 1
    by_component_input = {}
    for e in exposed:
        if e.causality == "input":
            by_component_input[(e.component, e.variable.name)] = index[id(e)]
    structured = all(getattr(sim.model_descriptions[c], "variableNamingConvention", "flat") == "structured"
                     for c in sim.component_names)
    de = (f'\t<DefaultExperiment startTime="{sim.start_time!r}"'
          + (f' stopTime="{float(sim.stop_time)!r}"' if sim.stop_time is not None else "")
          + f' stepSize="{sim.step_size!r}"/>\n')
    lines = ['<?xml version="1.0" encoding="UTF-8"?>\n',
             f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(model_identifier)} guid="{guid}" '
             f'description={quoteattr(description)} generationTool="stewart-cosim export" '
             f'variableNamingConvention="{"structured" if structured else "flat"}" '
             f'numberOfEventIndicators="0">\n',
             f'\t<CoSimulation modelIdentifier={quoteattr(model_identifier)} needsExecutionTool="false" '
             'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
             'maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess='
             f'"{"true" if _any_once_per_process(sim) else "false"}" canNotUseMemoryManagementFunctions="true" '
             'canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false"/>\n']
    if used:
        lines.append("\t<UnitDefinitions>\n")
        for name in sorted(used):
            u = units.get(name)
            b = getattr(u, "baseUnit", None)
            if b is None:
                lines.append(f"\t\t<Unit name={quoteattr(name)}/>\n")
                continue
            attrs = "".join(f' {k}="{int(getattr(b, k))}"' for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                            if int(getattr(b, k) or 0) != 0)
            if float(b.factor) != 1.0:
                attrs += f' factor="{float(b.factor)!r}"'
            if float(b.offset) != 0.0:
                attrs += f' offset="{float(b.offset)!r}"'
            lines.append(f"\t\t<Unit name={quoteattr(name)}>\n\t\t\t<BaseUnit{attrs}/>\n\t\t</Unit>\n")
        lines.append("\t</UnitDefinitions>\n")
    lines.append(de)
    lines.append("\t<ModelVariables>\n")
    for vr, e in enumerate(exposed):
        v = e.variable
        attrs = f"name={quoteattr(e.name)} valueReference=\"{vr}\""
        if v.description:
            attrs += f" description={quoteattr(v.description)}"
        attrs += f' causality="{e.causality}" variability="{v.variability}"'
        if e.causality == "output" and v.initial:
            attrs += f' initial="{v.initial}"'
        inner = ""
        if e.start is not None:
            inner += f" start={quoteattr(_xml_value(e.type, e.start))}"
        if e.type == "Real":
            unit = variable_unit(v)
            if unit:
                inner += f" unit={quoteattr(unit)}"
            for a in ("min", "max", "nominal"):
                x = getattr(v, a, None)
                if x is not None:
                    inner += f' {a}="{float(x)!r}"'
        elif e.type == "Integer":
            for a in ("min", "max"):
                x = getattr(v, a, None)
                if x is not None:
                    inner += f' {a}="{int(x)}"'
        lines.append(f"\t\t<!-- {vr + 1} -->\n\t\t<ScalarVariable {attrs}>\n\t\t\t<{e.type}{inner}/>\n"
                     "\t\t</ScalarVariable>\n")
    lines.append("\t</ModelVariables>\n\t<ModelStructure>\n")
    outputs = [e for e in exposed if e.causality == "output"]
    if outputs:
        lines.append("\t\t<Outputs>\n")
        for e in outputs:
            deps = _output_dependencies(sim, e, by_component_input)
            lines.append(f'\t\t\t<Unknown index="{index[id(e)]}" dependencies="{" ".join(map(str, deps))}"/>\n')
        lines.append("\t\t</Outputs>\n")
    initial = [e for e in outputs if e.variable.initial in (None, "approx", "calculated")]
    if initial:
        lines.append("\t\t<InitialUnknowns>\n")
        lines += [f'\t\t\t<Unknown index="{index[id(e)]}"/>\n' for e in initial]  # no dependencies: on all knowns
        lines.append("\t\t</InitialUnknowns>\n")
    lines.append("\t</ModelStructure>\n</fmiModelDescription>\n")
    return "".join(lines)


def _output_dependencies(sim, e: _Exposed, inputs: Mapping[Tuple[int, str], int]) -> List[int]:
    """The container's inputs an output depends on directly: its component's declared dependencies (all its
    inputs where it declares none) that are inputs of the container."""
    md = sim.model_descriptions[sim.component_names[e.component]]
    listed = next((u for u in getattr(md, "outputs", None) or [] if u.variable is e.variable), None)
    if listed is None or listed.dependencies is None:
        names = [v.name for v in md.modelVariables if v.causality == "input"]
    else:
        names = [d.name for d in listed.dependencies]
    return sorted(inputs[(e.component, n)] for n in names if (e.component, n) in inputs)


def _any_once_per_process(sim) -> bool:
    return any(getattr(sim.model_descriptions[c].coSimulation, "canBeInstantiatedOnlyOncePerProcess", False)
               for c in sim.component_names)


# ---------------------------------------------------------------------- export
def _identifier(text: str) -> str:
    ident = re.sub(r"\W", "_", text)
    return ident if ident and not ident[0].isdigit() else "_" + ident


def export_fmu(ssp: Union[str, os.PathLike], out: Union[str, os.PathLike], *, ssd_name: Optional[str] = None,
               parameter_set=None, start_values: Optional[Mapping[str, Any]] = None,
               step_size: Optional[float] = None, scheme: Optional[str] = None,
               order: Optional[Sequence[str]] = None, start_time: Optional[float] = None,
               stop_time: Optional[float] = None, algebraic_loops: str = "iterate",
               model_identifier: Optional[str] = None, build_dir: Optional[os.PathLike] = None) -> ExportReport:
    """Write the system of an SSP as one FMI 2.0 co-simulation FMU.

    Parameters
    ----------
    ssp : path
        ``.ssp`` archive, unpacked SSP folder or ``.ssd`` (as :class:`~cosim.master.simulation.Simulation`).
    out : path
        The FMU to write (``.fmu``).
    ssd_name, parameter_set, start_values, step_size, scheme, order, start_time, stop_time, algebraic_loops
        As for :class:`~cosim.master.simulation.Simulation`: what the container runs is that simulation.
        ``stop_time`` goes into the ``DefaultExperiment`` only (the container runs as long as it is stepped).
    model_identifier : str, optional
        Default: the file name of ``out`` (without ``.fmu``), made a C identifier.
    build_dir : path, optional
        Where the container's binary is compiled (cached by content); default a temporary folder.

    Returns
    -------
    ExportReport

    Raises
    ------
    ExportError
        The system holds what the container cannot run (the message names the component and why).
    cosim.fmi.compile.CompilerNotFound, cosim.fmi.compile.CompileError
        No C compiler, or the container's C did not compile.
    CosimError, SSPError, ConnectionCheckError, ParameterBindingError
        As the master's set-up raises them.

    Examples
    --------
    >>> report = export_fmu("stewart-build/StewartIsolation_native.ssp", "stewart-build/loop.fmu")   # doctest: +SKIP
    >>> report.outputs[:1]                                                            # doctest: +SKIP
    ['plant.payload.pose[1]']
    """
    from cosim.fmi.check import platform_dir
    from cosim.fmi.compile import compile_shared, fmi_headers
    from cosim.master.simulation import Simulation

    if sys.platform not in _SUFFIXES:
        raise ExportError(f"the container loads its components with dlopen; {sys.platform} is not supported")
    platform, suffix = platform_dir(), _SUFFIXES[sys.platform]
    out = Path(out)
    if out.suffix.lower() != ".fmu":
        raise ExportError(f"{out}: the output must be an .fmu file")
    model_identifier = model_identifier or _identifier(out.stem)
    if not re.fullmatch(r"[A-Za-z_]\w*", model_identifier):
        raise ExportError(f"the model identifier {model_identifier!r} is not a C identifier")
    sim = Simulation(ssp, ssd_name=ssd_name, parameter_set=parameter_set, start_values=start_values,
                     step_size=step_size, scheme=scheme, order=order, start_time=start_time, stop_time=stop_time,
                     record=False, algebraic_loops=algebraic_loops, out_of_process=[])
    try:
        _check_components(sim, platform, suffix)
        if not (sim._den < 2 ** 53 and abs(sim._a) < 2 ** 53 and abs(sim._b) < 2 ** 53):
            raise ExportError(f"the time grid t_0 + k h (t_0 = {sim.start_time!r} s, h = {sim.step_size!r} s) is "
                              "not exact in doubles: choose a step and start time with fewer decimals")
        notes: List[str] = list(sim.warnings)
        exposed = _exposed_variables(sim, notes)
        description = (sim.structure.system.description or sim.structure.name or "system") + \
            f" (exported by stewart-cosim: components {', '.join(sim.component_names)}, {sim.scheme}, " \
            f"step {sim.step_size!r} s)"
        # the GUID is the content's: the table and model description without it, the components' FMUs, the C
        digest = hashlib.sha256()
        digest.update(_plan_source(sim, model_identifier, "", exposed, platform, suffix).encode())
        digest.update(_model_description(sim, model_identifier, "", exposed, description).encode())
        for comp in sim.structure.system.components:
            digest.update(sim.model_descriptions[comp.name].guid.encode() + b"\0")
        for src in CONTAINER_SOURCES:
            digest.update(src.read_bytes())
        guid = "{" + str(uuid.UUID(bytes=digest.digest()[:16], version=5)) + "}"
        plan = _plan_source(sim, model_identifier, guid, exposed, platform, suffix)
        md_text = _model_description(sim, model_identifier, guid, exposed, description)
        with tempfile.TemporaryDirectory(prefix="cosim-export-") as tmp:
            tmp = Path(tmp)
            (tmp / "src").mkdir()
            plan_c = tmp / "src" / "container_plan.c"
            plan_c.write_text(plan)
            for src in CONTAINER_SOURCES:
                shutil.copy(src, tmp / "src" / src.name)
            lib = compile_shared([tmp / "src" / "fmu_container.c", tmp / "src" / "stepping_kernel.c", plan_c],
                                 Path(build_dir) if build_dir is not None else tmp / "build", model_identifier,
                                 include_dirs=[tmp / "src", fmi_headers("2")], libraries=["dl", "m"],
                                 defines={"SK_EXPORT": ""})
            out.parent.mkdir(parents=True, exist_ok=True)
            partial = out.with_name(out.name + ".part")
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as z:
                z.writestr("modelDescription.xml", md_text)
                z.write(lib, f"binaries/{platform}/{model_identifier}{suffix}")
                for f in sorted((tmp / "src").iterdir()):
                    z.write(f, f"sources/{f.name}")
                for i, comp in enumerate(sim.structure.system.components):
                    root = Path(sim._unzipdirs[comp.source])
                    for f in sorted(root.rglob("*")):
                        if f.is_file():
                            z.write(f, f"resources/{_folder(i, comp.name)}/{f.relative_to(root).as_posix()}")
            os.replace(partial, out)
        report = ExportReport(
            out, model_identifier, guid, list(sim.component_names), list(sim.order), sim.scheme, sim.step_size,
            sim.time_of(0), None if sim.stop_time is None else float(sim.stop_time),
            [e.name for e in exposed if e.causality == "input"], [e.name for e in exposed if e.causality == "output"],
            [e.name for e in exposed if e.causality == "parameter"], notes)
        _log.info("exported %s: %d components, %d inputs, %d outputs, %d parameters", out, len(report.components),
                  len(report.inputs), len(report.outputs), len(report.parameters))
        return report
    finally:
        sim.close()
