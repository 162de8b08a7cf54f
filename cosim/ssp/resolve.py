"""Parameter values as SSP resolves them: binding order, prefixes, run-time parameter sets."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, List, Mapping, Optional, Sequence, Tuple, Union


from cosim.errors import SSPError, UnknownParameterSetError
from cosim.ssp.model import ParameterAssignment, ParameterBinding, ParameterSet, SystemStructure
from cosim.ssp.package import SSPPackage
from cosim.ssp.read import _parameter_set_from_element, read_ssv
from cosim.ssp.xmlutil import _parse_xml


# --------------------------------------------------------------------------- parameter resolution
def split_hierarchical_name(name: str, component_names: Iterable[str]) -> Tuple[Optional[str], str]:
    """Split ``"component.variable"`` at the longest component name that prefixes it.

    Variable names may contain dots themselves (``plant.leg.force[1]`` ->
    ``("plant", "leg.force[1]")``).

    Returns
    -------
    (component or None, rest)
        ``(None, name)`` when no component name prefixes ``name``.
    """
    best = None
    for c in component_names:
        if name.startswith(c + ".") and (best is None or len(c) > len(best)):
            best = c
    if best is None:
        return None, name
    return best, name[len(best) + 1:]


def binding_assignments(structure: SystemStructure) -> List[ParameterAssignment]:
    """All values of the SSD's parameter bindings, in the order they are to be applied.

    SSP 1.0 precedence: within one level, later bindings override earlier ones;
    system-level bindings override component-level ones. So the component-level
    bindings come first (each component's in document order), then the system
    level's. A binding's ``prefix`` is prepended to each name of its set. A value
    for a system's parameter connector (``k``, ``Sub.K``) stays an assignment to
    that connector (``component=None``); what it feeds through connections is the
    master's to resolve (:func:`cosim.master.parameters.resolve_values`).

    Returns
    -------
    list of ParameterAssignment
        With ``from_ssd=True``; apply in list order (later wins).

    Raises
    ------
    SSPError
        If a binding with a ``source`` was read without its package (its values
        are unknown).
    """
    names = [c.name for c in structure.system.components]
    out: List[ParameterAssignment] = []

    def unit_of(ps, p):
        return next((u for u in ps.units if u.name == p.unit), None) if p.unit else None

    for comp in structure.system.components:
        for b in comp.parameter_bindings:
            ps = _binding_set(b, structure)
            for p in ps.parameters:
                out.append(ParameterAssignment(comp.name, b.prefix + p.name, p.type, p.value, p.unit,
                                               f"{ps.origin or structure.origin}: binding of component {comp.name!r}",
                                               unit_definition=unit_of(ps, p)))
    aliases = structure.system.aliases
    for b in structure.system.parameter_bindings:
        ps = _binding_set(b, structure)
        level = b.prefix.rsplit(".", 1)[0] if "." in b.prefix else ""
        what = f"binding of system {level!r}" if level else "system binding"
        for p in ps.parameters:
            name = b.prefix + p.name
            # a system's parameter connector (any level) keeps its name: the master passes its value on
            # through the connections to the parameters it feeds (cosim.master.parameters)
            comp, var = (None, name) if name in aliases else split_hierarchical_name(name, names)
            out.append(ParameterAssignment(comp, var, p.type, p.value, p.unit, f"{ps.origin or structure.origin}: {what}",
                                           unit_definition=unit_of(ps, p)))
    return out


def _binding_set(b: ParameterBinding, structure: SystemStructure) -> ParameterSet:
    if b.parameter_set is None:
        raise SSPError(f"parameter binding {b.source!r} was not loaded (read the SSD from its package)",
                       file=structure.origin, element="ssd:ParameterBinding")
    return b.parameter_set


def find_parameter_set(package: Union[SSPPackage, str, os.PathLike], name: str) -> ParameterSet:
    """Find the ``.ssv`` in a package whose ``ParameterSet/@name`` is ``name``.

    Raises
    ------
    UnknownParameterSetError
        If none matches (an :class:`SSPError`; the message lists the package's sets, each once, and the
        close matches).
    SSPError
        If several do.
    """
    package = package if isinstance(package, SSPPackage) else SSPPackage(package)
    found, available = [], []
    for m in package.members():
        if not m.endswith(".ssv"):
            continue
        try:
            root = _parse_xml(package.read_bytes(m), package.describe(m))
        except SSPError:
            continue
        available.append(root.get("name"))
        if root.get("name") == name:
            found.append((m, root))
    if not found:
        raise UnknownParameterSetError(name, sorted(set(filter(None, available))), file=str(package.path))
    if len(found) > 1:
        raise SSPError(f"parameter set name {name!r} is ambiguous: {[m for m, _ in found]}", file=str(package.path))
    m, root = found[0]
    return _parameter_set_from_element(root, package.describe(m))


def load_parameter_sets(spec, package: Optional[SSPPackage] = None) -> List[ParameterSet]:
    """Turn a run-time ``parameter_set`` argument into parameter sets.

    Parameters
    ----------
    spec : None, str, path, ParameterSet, mapping, or a sequence of these
        A set name (looked up among the package's ``.ssv`` files), a path to an
        ``.ssv`` (on disk, or a member of the package), a :class:`ParameterSet`,
        or a ``{"component.variable": value}`` dict. Sequences are applied in order.
    package : SSPPackage, optional
        The package to look names and members up in.

    Returns
    -------
    list of ParameterSet
    """
    if spec is None:
        return []
    if isinstance(spec, ParameterSet):
        return [spec]
    if isinstance(spec, Mapping):
        return [ParameterSet.from_dict("<dict>", spec, origin="parameter_set={...}")]
    if isinstance(spec, (str, os.PathLike)):
        s = os.fspath(spec)
        if s.endswith(".ssv"):
            if Path(s).is_file():
                return [read_ssv(s)]
            if package is not None and package.exists(s):
                return [read_ssv(package.read_bytes(s), origin=package.describe(s))]
            raise SSPError("parameter set file not found (neither on disk nor in the package)", file=s)
        if package is None:
            raise SSPError(f"parameter set {s!r}: a name needs a package to look it up in")
        return [find_parameter_set(package, s)]
    if isinstance(spec, Sequence):
        out: List[ParameterSet] = []
        for item in spec:
            out += load_parameter_sets(item, package)
        return out
    raise TypeError(f"parameter_set must be a name, a path, a ParameterSet or a dict, not {type(spec).__name__}")
