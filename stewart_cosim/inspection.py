"""Look at a system without running it: validation reports and parameter tables.

These are the library halves of ``stewart-cosim validate`` and ``stewart-cosim
params``; they return data and print nothing.

- :func:`check_fmu_file`: FMPy's validation of one FMU, plus a binary for this platform.
- :func:`check_system`: an SSP (``.ssp``, folder or ``.ssd``) checked against the
  SSP 1.0 XSDs and for its references (:func:`cosim.ssp.validate_ssp`), then set up
  by the master (:class:`cosim.Simulation`: model descriptions, connection checks,
  parameter bindings; optionally instantiated and initialized, which makes the
  FMUs check their parameters), and every FMU inside checked as by
  :func:`check_fmu_file`.
- :func:`parameter_table`: every parameter of every component with its value, unit
  and where the value comes from (FMU start value, a bound ``.ssv``, a run-time
  parameter set, an override), read from the model descriptions and the SSD's
  bindings; nothing is instantiated.
"""
from __future__ import annotations

import dataclasses
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Sequence, Union

from stewart_cosim.build import check_fmu
from cosim.master.coupling import variable_unit
from cosim.errors import ConnectionCheckError, CosimError, SSPError
from cosim.master.parameters import assignments_from_mapping, assignments_from_sets, convert_value, resolve_values
from cosim.ssp import DEFAULT_SSD, SSPPackage, binding_assignments, load_parameter_sets, read_ssd, validate_ssp
from stewart_cosim.system import DEFAULT_BUILD, is_buildable_source, runnable_ssp

__all__ = ["CheckReport", "check_fmu_file", "check_system", "check_path", "parameter_table", "PARAMETER_CAUSALITIES"]

#: validate_ssp's message for a component source absent from the package
_ABSENT_FMU = re.compile(r"source of component '[^']*' '([^']+)' is not in the package")

#: causalities listed by :func:`parameter_table`
PARAMETER_CAUSALITIES = ("parameter", "calculatedParameter", "structuralParameter")


@dataclass
class CheckReport:
    """What a validation looked at and what it found.

    Attributes
    ----------
    target : str
        The file or folder as given.
    checked : list of str
        One line per check that ran, e.g. ``"XSD and references: 1 SSD, 12 SSVs"``.
    problems : list of str
        Everything that is wrong, one readable sentence each (empty: valid).
    notes : list of str
        Things worth knowing that are not errors (unconnected inputs that keep
        their start values, a folder validated as packed with built FMUs).
    """

    target: str
    checked: List[str] = field(default_factory=list)
    problems: List[str] = field(default_factory=list)
    notes: List[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        """True when no problem was found."""
        return not self.problems


def check_fmu_file(path: Union[str, os.PathLike], label: Optional[str] = None) -> CheckReport:
    """Validate one FMU: :func:`fmpy.validation.validate_fmu` and a binary for this platform.

    Parameters
    ----------
    path : path
        The ``.fmu`` file.
    label : str, optional
        Name used in the messages instead of the path (e.g. ``"system.ssp!resources/X.fmu"``).

    Returns
    -------
    CheckReport
    """
    label = label or str(path)
    report = CheckReport(label)
    if not Path(path).is_file():
        report.problems.append(f"{label}: no such file")
        return report
    problems = check_fmu(path)
    report.problems += [p.replace(str(path), label) if label != str(path) else p for p in problems]
    report.checked.append(f"FMU {label}: FMPy validation and binary for this platform")
    return report


def check_system(path: Union[str, os.PathLike], build_dir: Union[str, os.PathLike] = DEFAULT_BUILD,
                 strict: bool = False, initialize: bool = True, variant: Optional[str] = None) -> CheckReport:
    """Validate an SSP without stepping it.

    Parameters
    ----------
    path : path
        ``.ssp`` archive, SSP folder or ``.ssd`` file. A folder whose FMUs are this
        project's build products (``resources/<ModelIdentifier>.fmu``, absent) is
        validated as packed with the FMUs built into ``build_dir``
        (:func:`stewart_cosim.system.runnable_ssp`), the way ``stewart-cosim run`` runs it.
    build_dir : path, optional
        Where such FMUs are built and the package is written.
    strict : bool, optional
        Treat unconnected inputs without a set value and SSD binding names that
        match no variable as problems (:class:`cosim.Simulation`'s ``strict``).
    initialize : bool, optional
        Also instantiate every FMU, set the bound parameters and go through
        initialization mode (no step is taken): the FMUs refuse parameters out of
        their valid range there. Default True.
    variant : str, optional
        The package's system structure to check (``native`` for ``native.ssd``); default
        ``SystemStructure.ssd``. The report notes every variant the package holds.

    Returns
    -------
    CheckReport
    """
    from cosim.master.simulation import Simulation

    report = CheckReport(str(path))
    try:
        runnable = runnable_ssp(path, build_dir, variant=variant)
    except SSPError as e:
        report.problems.append(str(e))
        if Path(path).exists() and Path(path).suffix.lower() != ".fmu":
            # the folder could not be packed: check it as it is, without the absent FMUs that
            # packing would have supplied
            for p in validate_ssp(path):
                m = _ABSENT_FMU.search(p)
                if p not in report.problems and not (m and is_buildable_source(m.group(1))):
                    report.problems.append(p)
        return report
    target = runnable.path
    if runnable.packed_from is not None:
        report.notes.append(f"{runnable.packed_from} lacks the FMUs its components name; validated as packed "
                            f"with the FMUs built from fmus/ into {target}")

    # 1. the XSDs and the package's internal references
    problems = validate_ssp(target)
    report.problems += problems
    package = SSPPackage(target)
    members = package.members()
    source_variants = SSPPackage(path).variants() if Path(path).is_dir() or Path(path).suffix.lower() == ".ssp" \
        else []
    if len(source_variants) > 1:
        chosen = runnable.ssd_name or (f"{variant}.ssd" if variant and not variant.endswith(".ssd") else variant) \
            or DEFAULT_SSD
        report.notes.append(f"variants: {len(source_variants)} system structures in {path}: "
                            + ", ".join(f"{m}{' (checked)' if m == chosen else ''}" for m in source_variants)
                            + " (--variant NAME checks another)")
    n_ssd = sum(1 for m in members if m.endswith(".ssd") and "/" not in m)
    n_ssv = sum(1 for m in members if m.endswith(".ssv"))
    report.checked.append(f"XSD and references: {n_ssd} SSD, {n_ssv} SSV (SSP 1.0 schemas; a version=\"2.0\" "
                          "document is checked against them with its version read as 1.0)")
    if any("not well-formed" in p for p in problems):
        return report

    # 2. the master's set-up (model descriptions, connections, bindings), then optionally its
    #    initialization; no step is taken
    sim = None
    try:
        sim = Simulation(target, ssd_name=runnable.ssd_name, strict=strict)
        report.checked.append(f"connections: {len(sim.links)} checked (causality, type, unit, one source per "
                              "input); parameter bindings resolved against the model descriptions")
        report.notes += sim.warnings
        report.checked.append(f"algebraic loops: {len(sim.loops)} found from the FMUs' output dependencies"
                              + "".join(f"; {loop}" for loop in sim.loops))
        if initialize:
            sim.initialize()
            report.checked.append("initialization: every FMU instantiated and initialized with its parameters "
                                  "(no step taken)"
                                  + (f"; {len(sim.loops)} algebraic loop(s) solved in initialization mode"
                                     if sim.loops else ""))
    except ConnectionCheckError as e:
        report.problems += e.problems
    except CosimError as e:  # SSPError, ParameterBindingError, FMICallError (initialization), ...
        report.problems.append(str(e))
    finally:
        if sim is not None:
            sim.close()

    # 3. every FMU inside, with FMPy's validation
    try:
        structure = read_ssd(package, runnable.ssd_name)
    except SSPError:
        return report  # reported by validate_ssp already
    with tempfile.TemporaryDirectory(prefix="cosim-validate-") as scratch:
        for source in sorted({c.source for c in structure.system.components}):
            if not package.exists(source):
                continue  # reported by validate_ssp already
            local = package.local_path(source, scratch)
            sub = check_fmu_file(local, package.describe(source))
            report.checked += sub.checked
            report.problems += sub.problems
    return report


def check_path(path: Union[str, os.PathLike], build_dir: Union[str, os.PathLike] = DEFAULT_BUILD,
               strict: bool = False, initialize: bool = True, variant: Optional[str] = None) -> CheckReport:
    """:func:`check_fmu_file` for an ``.fmu``, else :func:`check_system`."""
    if Path(path).suffix.lower() == ".fmu":
        return check_fmu_file(path)
    return check_system(path, build_dir, strict=strict, initialize=initialize, variant=variant)


# --------------------------------------------------------------------------- parameters
def _member(origin: str, package: SSPPackage) -> str:
    """The package member an origin string (``archive.ssp!member`` or a file path) names."""
    if package.is_archive and "!" in origin:
        return origin.split("!", 1)[1]
    try:
        return Path(origin).resolve().relative_to(package.path.resolve()).as_posix()
    except ValueError:
        return origin


def _plain(value: Any) -> Any:
    """A value as a JSON-friendly Python scalar."""
    if hasattr(value, "item"):
        return value.item()
    return value


def parameter_table(ssp: Union[str, os.PathLike], parameter_set=None,
                    start_values: Optional[Mapping[str, Any]] = None, ssd_name: Optional[str] = None,
                    causalities: Sequence[str] = PARAMETER_CAUSALITIES) -> Dict[str, Any]:
    """Every parameter of every component, with value, unit and source.

    The values are resolved as the master resolves them (:mod:`cosim.master.parameters`):
    the FMU's start value, overridden by the SSD's parameter bindings in SSP order,
    then by the run-time parameter sets, then by ``start_values``; a parameter that a
    system's parameter connector feeds takes the connector's value through the
    connection, whatever was given for it directly.

    Parameters
    ----------
    ssp : path
        ``.ssp`` archive, SSP folder or ``.ssd`` whose FMUs are present.
    parameter_set : str, path, dict or sequence, optional
        Run-time parameter set(s), as for :func:`cosim.simulate_ssp`.
    start_values : dict, optional
        ``{"component.variable": value}`` overrides (the CLI's ``--set``).
    ssd_name : str, optional
        A non-default SSD of the package.
    causalities : sequence of str, optional
        Which variables to list (default: parameters).

    Returns
    -------
    dict
        ``{"system": {...}, "components": {component: {variable: entry}}}`` where
        ``entry`` is ``{"value", "unit", "type", "causality", "variability",
        "source", "origin", "description"}``: ``source`` names the file or set
        the value comes from (``"resources/plant.ssv"``,
        ``"parameter set 'passive' (resources/sets/passive.ssv)"``, ``"--set"``,
        ``"start value in resources/StewartPlatform.fmu"``, or, for a parameter fed
        by a system's parameter connector, ``"connection k_cref -> addP.k1 (k_cref =
        30.0 from resources/parameters.ssv)"``), ``origin`` is one of ``"fmu"``,
        ``"binding"``, ``"parameter-set"``, ``"override"``, ``"connection"``.

    Raises
    ------
    SSPError
        The package cannot be read.
    ParameterBindingError
        A run-time name matches no variable, or a value does not fit its variable.

    Examples
    --------
    >>> t = parameter_table("stewart-build/StewartIsolation.ssp")             # doctest: +SKIP
    >>> t["components"]["plant"]["geometry.base_joint[1,1]"]["unit"]   # doctest: +SKIP
    'm'
    """
    from fmpy import read_model_description

    from cosim.fmi.components import master_view

    package = SSPPackage(ssp)
    structure = read_ssd(package, ssd_name)
    comps = structure.system.components
    names = [c.name for c in comps]
    mds = {}
    with tempfile.TemporaryDirectory(prefix="cosim-params-") as scratch:
        for c in comps:
            try:
                md = read_model_description(str(package.local_path(c.source, scratch)), validate=False)
            except SSPError:
                raise
            except Exception as e:
                raise SSPError(f"component {c.name!r}: {c.source} is not a readable FMU: {e}",
                               file=structure.origin) from e
            mds[c.name] = master_view(c.name, c.source, md)  # FMI 3.0: the master's view, names name[i]

    # the SSD's bindings, with their origin shortened to the .ssv member they come from
    prefixes = {}
    for c in comps:
        for b in c.parameter_bindings:
            ps = b.parameter_set
            if ps is not None and ps.origin:
                prefixes[ps.origin] = b.source or f"inline binding of {c.name!r}"
    for b in structure.system.parameter_bindings:
        ps = b.parameter_set
        if ps is not None and ps.origin:
            prefixes[ps.origin] = b.source or "inline system binding"

    def binding_source(origin: str) -> str:
        for prefix, member in sorted(prefixes.items(), key=lambda kv: -len(kv[0])):
            if origin.startswith(prefix):
                return member
        return origin

    kinds: Dict[str, str] = {}  # readable origin -> "binding" | "parameter-set" | "override"
    assignments = []
    for a in binding_assignments(structure):
        source = binding_source(a.origin)
        kinds[source] = "binding"
        assignments.append(dataclasses.replace(a, origin=source))
    for ps in load_parameter_sets(parameter_set, package):
        source = f"parameter set {ps.name!r} ({_member(ps.origin, package) if ps.origin else 'given'})"
        kinds[source] = "parameter-set"
        assignments += [dataclasses.replace(a, origin=source) for a in assignments_from_sets([ps], names)]
    kinds["--set"] = "override"
    assignments += assignments_from_mapping(start_values, names, origin="--set")
    values, _ = resolve_values(structure, mds, assignments, strict=False)

    de = structure.default_experiment
    settings = structure.settings
    table: Dict[str, Any] = {
        "system": {
            "name": structure.system.name,
            "ssp": str(package.path),
            "ssd": structure.origin,
            "components": {c.name: c.source for c in comps},
            "start_time": de.start_time if de is not None else None,
            "stop_time": de.stop_time if de is not None else None,
            "step_size": settings.step_size,
            "scheme": settings.scheme,
            "order": settings.order,
        },
        "components": {},
    }
    for c in comps:
        entries: Dict[str, Any] = {}
        for v in mds[c.name].modelVariables:
            if v.causality not in causalities:
                continue
            rv = values.get((c.name, v.name))
            if rv is not None:
                origin = "connection" if rv.connection is not None else kinds.get(rv.origin, "binding")
                source = rv.origin
                value = rv.value
            else:
                origin, source = "fmu", f"start value in {c.source}"
                try:
                    value = convert_value(v.start, v.type) if v.start is not None else None
                except ValueError:
                    value = v.start
            entries[v.name] = {
                "value": _plain(value),
                "unit": variable_unit(v),
                "type": v.type,
                "causality": v.causality,
                "variability": v.variability,
                "source": source,
                "origin": origin,
                "description": v.description,
            }
        table["components"][c.name] = entries
    return table
