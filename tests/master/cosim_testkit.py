"""Helpers of the master tests: build fake-slave FMUs, post-process units, write test SSPs.

The fake slaves in ``slaves/`` are tiny pythonfmu slaves with the project's FMI binary (a time source, a gain, an
integrator, a faulty slave, one with Integer/Boolean/String variables). They are
built in one subprocess (so the test process does not import the slave modules
before the FMUs do). :func:`add_units` post-processes a model description to
declare units (pythonfmu 0.7.0 cannot write them).

:func:`make_system` writes a test system with :mod:`cosim.ssp` itself: connectors
are generated from each FMU's model description, so only connections, bindings
and settings need to be given.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Iterable, List, Mapping, Optional, Sequence, Tuple, Union

from lxml import etree

from cosim import ssp as S

SLAVES = Path(__file__).parent / "slaves"
SLAVE_SCRIPTS = {
    "source": "cosimtest_source.py",
    "gain": "cosimtest_gain.py",
    "integrator": "cosimtest_integrator.py",
    "faulty": "cosimtest_faulty.py",
    "discrete": "cosimtest_discrete.py",
}
_BUILD = (
    "import sys\n"
    "from pythonfmu.builder import FmuBuilder\n"
    "for script in sys.argv[2:]:\n"
    "    FmuBuilder.build_FMU(script, dest=sys.argv[1], needsExecutionTool=False)\n"
)


def build_fmus(scripts: Iterable[Path], dest: Path) -> None:
    """Build pythonfmu FMUs from slave scripts in one subprocess, then give them the project's
    FMI binary (:func:`stewart_cosim.build.attach_pyfmu`), as ``stewart-cosim build`` does."""
    from stewart_cosim.build import attach_pyfmu

    dest.mkdir(parents=True, exist_ok=True)
    proc = subprocess.run([sys.executable, "-c", _BUILD, str(dest), *map(str, scripts)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"building the fake FMUs failed:\n{proc.stdout}\n{proc.stderr}")
    for fmu in sorted(dest.glob("*.fmu")):
        assert attach_pyfmu(fmu, strict=True), fmu
        declare_no_feedthrough(fmu)


def declare_no_feedthrough(fmu: Path) -> None:
    """Give every output ``dependencies=""`` in the FMU's ModelStructure, in place.

    The fake slaves compute their outputs in ``do_step`` (the gain's getter follows its
    inputs in initialization mode only), so no output depends directly on an input
    between steps; pythonfmu writes no ``dependencies``, which FMI 2.0 reads as "depends
    on every input" and the master as an algebraic loop wherever they are wired in a ring.
    """
    with zipfile.ZipFile(fmu) as zin:
        items = [(item, zin.read(item.filename)) for item in zin.infolist()]
    out = []
    for item, data in items:
        if item.filename == "modelDescription.xml":
            root = etree.fromstring(data)
            for u in root.iterfind("ModelStructure/Outputs/Unknown"):
                u.set("dependencies", "")
            data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
        out.append((item, data))
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as zout:
        for item, data in out:
            zout.writestr(item, data)


def add_units(fmu: Path, out: Path, units: Mapping[str, str], definitions: Mapping[str, dict]) -> Path:
    """Copy an FMU, adding ``unit`` attributes and ``UnitDefinitions`` to its model description."""
    with zipfile.ZipFile(fmu) as zin:
        root = etree.fromstring(zin.read("modelDescription.xml"))
        ud = etree.Element("UnitDefinitions")
        for name, base in definitions.items():
            u = etree.SubElement(ud, "Unit", name=name)
            etree.SubElement(u, "BaseUnit", {k: repr(v) if isinstance(v, float) else str(v) for k, v in base.items()})
        root.insert(list(root).index(root.find("CoSimulation")) + 1, ud)
        for sv in root.iter("ScalarVariable"):
            if sv.get("name") in units:
                sv.find("Real").set("unit", units[sv.get("name")])
        with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
                zout.writestr(item, data)
    return out


def connectors_from_fmu(fmu: Path, units: Optional[Mapping[str, str]] = None,
                        skip: Sequence[str] = ()) -> List[S.Connector]:
    """SSD connectors for every input, output and parameter of an FMU."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu), validate=False)
    out = []
    for v in md.modelVariables:
        if v.causality in ("input", "output", "parameter") and v.name not in skip:
            t = "Integer" if v.type == "Enumeration" else v.type
            out.append(S.Connector(v.name, v.causality, t, (units or {}).get(v.name) if t == "Real" else None))
    return out


ConnSpec = Union[Tuple[str, str], S.Connection]


def _connection(spec: ConnSpec) -> S.Connection:
    if isinstance(spec, S.Connection):
        return spec
    a, b = spec
    ea, ca = a.split(".", 1) if "." in a else (None, a)
    eb, cb = b.split(".", 1) if "." in b else (None, b)
    return S.Connection(ea, ca, eb, cb)


def make_system(fmus_by_component: Mapping[str, Path], connections: Sequence[ConnSpec] = (),
                units: Optional[Mapping[str, Mapping[str, str]]] = None,
                bindings: Optional[Mapping[str, List[S.ParameterBinding]]] = None,
                system_bindings: Sequence[S.ParameterBinding] = (), system_connectors: Sequence[S.Connector] = (),
                unit_definitions: Sequence[S.Unit] = (), step_size: Optional[float] = None,
                scheme: Optional[str] = None, order: Optional[Sequence[str]] = None,
                start_time: Optional[float] = None, stop_time: Optional[float] = None,
                name: str = "test") -> S.SystemStructure:
    """A SystemStructure whose components reference ``resources/<component>.fmu``."""
    comps = []
    for cname, fmu in fmus_by_component.items():
        comps.append(S.Component(cname, f"resources/{cname}.fmu",
                                 connectors=connectors_from_fmu(fmu, (units or {}).get(cname)),
                                 parameter_bindings=list((bindings or {}).get(cname, []))))
    system = S.System(name, components=comps, connectors=list(system_connectors),
                      connections=[_connection(c) for c in connections],
                      parameter_bindings=list(system_bindings))
    de = S.DefaultExperiment(start_time=start_time, stop_time=stop_time)
    if step_size is not None or scheme is not None or order is not None:
        de.annotations.append(S.master_annotation(step_size, scheme, order))
    return S.SystemStructure(name=name, system=system, units=list(unit_definitions), default_experiment=de,
                             generation_tool="stewart-cosim tests")


def write_package(folder: Path, structure: S.SystemStructure, fmus_by_component: Mapping[str, Path],
                  ssv: Optional[Mapping[str, S.ParameterSet]] = None, pack: bool = True) -> Path:
    """Write the SSD, the FMUs and the parameter sets into ``folder``; pack it into ``folder.ssp``."""
    folder.mkdir(parents=True, exist_ok=True)
    S.write_ssd(structure, folder / "SystemStructure.ssd")
    res = folder / "resources"
    res.mkdir(exist_ok=True)
    for cname, fmu in fmus_by_component.items():
        shutil.copy(fmu, res / f"{cname}.fmu")
    for member, ps in (ssv or {}).items():
        S.write_ssv(ps, folder / member)
    if not pack:
        return folder
    return S.pack_ssp(folder.with_suffix(".ssp"), folder)
