"""The SSP data model: plain dataclasses of the system structure, parameter sets and values, and the namespaces."""
from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from typing import Any, Dict, List, Mapping, Optional, Tuple

from lxml import etree

from cosim.errors import SSPError
from cosim.ssp.names import (
    COSIM_ANNOTATION_TYPE, COSIM_NS, FMU_MIME_TYPE, OMS_ANNOTATION_TYPE, OMS_NS, OSP_ANNOTATION_TYPE, OSP_NS,
    PARAMETER_SET_MIME_TYPE, _BASE_UNITS
)
from cosim.ssp.xmlutil import _float




def _is_bool(v) -> bool:
    """True for Python and numpy booleans."""
    return isinstance(v, bool) or getattr(getattr(v, "dtype", None), "kind", None) == "b"


# --------------------------------------------------------------------------- data model
@dataclass
class Unit:
    """A unit as ``ssc:Unit``: SI base-unit exponents, factor and offset.

    A value ``v`` in this unit is ``factor * v + offset`` in the base units.
    """

    name: str
    kg: int = 0
    m: int = 0
    s: int = 0
    A: int = 0
    K: int = 0
    mol: int = 0
    cd: int = 0
    rad: int = 0
    factor: float = 1.0
    offset: float = 0.0

    @property
    def exponents(self) -> Tuple[int, ...]:
        """The eight base-unit exponents (kg, m, s, A, K, mol, cd, rad)."""
        return tuple(getattr(self, b) for b in _BASE_UNITS)

    def equivalent(self, other: "Unit") -> bool:
        """True if both units denote the same quantity with the same scale and offset."""
        return (self.exponents == other.exponents
                and math.isclose(self.factor, other.factor, rel_tol=1e-12)
                and math.isclose(self.offset, other.offset, rel_tol=1e-12, abs_tol=1e-15))


@dataclass
class Annotation:
    """An ``ssc:Annotation``: its ``type`` and its single child element as XML text."""

    type: str
    xml: str = ""

    def element(self) -> Optional[etree._Element]:
        """The annotation's content parsed back into an lxml element (or ``None``)."""
        return etree.fromstring(self.xml) if self.xml else None


@dataclass
class Connector:
    """An ``ssd:Connector``: name, kind, type and unit as declared in the SSD.

    ``type`` is ``None`` when the SSD declares no type (SSP allows it; the FMU's
    model description then decides).
    """

    name: str
    kind: str
    type: Optional[str] = None
    unit: Optional[str] = None
    enumeration: Optional[str] = None
    description: Optional[str] = None
    annotations: List[Annotation] = field(default_factory=list)


@dataclass
class LinearTransformation:
    """``ssc:LinearTransformation`` of a connection: ``end = factor * start + offset``."""

    factor: float = 1.0
    offset: float = 0.0


@dataclass
class Connection:
    """An ``ssd:Connection``. ``None`` as element means a connector of the system itself.

    ``start``/``end`` are names from the SSD; they do not imply the direction of the
    data flow, which the connectors' kinds (or the FMU causalities) decide.
    """

    start_element: Optional[str]
    start_connector: str
    end_element: Optional[str]
    end_connector: str
    transformation: Optional[LinearTransformation] = None
    suppress_unit_conversion: bool = False
    description: Optional[str] = None
    annotations: List[Annotation] = field(default_factory=list)

    @property
    def start(self) -> str:
        """``"element.connector"`` (or the bare connector name for the system)."""
        return self.start_connector if self.start_element is None else f"{self.start_element}.{self.start_connector}"

    @property
    def end(self) -> str:
        """``"element.connector"`` (or the bare connector name for the system)."""
        return self.end_connector if self.end_element is None else f"{self.end_element}.{self.end_connector}"


@dataclass
class Parameter:
    """One ``ssv:Parameter``: name, SSP type, Python value, optional unit."""

    name: str
    type: str
    value: Any
    unit: Optional[str] = None
    description: Optional[str] = None


@dataclass
class ParameterSet:
    """An ``ssv:ParameterSet`` (a ``.ssv`` file, or inline ``ssd:ParameterValues``)."""

    name: str
    parameters: List[Parameter] = field(default_factory=list)
    units: List[Unit] = field(default_factory=list)
    version: str = "1.0"
    description: Optional[str] = None
    annotations: List[Annotation] = field(default_factory=list)
    #: where it was read from (file or archive member), for messages
    origin: Optional[str] = None

    def as_dict(self) -> Dict[str, Any]:
        """``{name: value}`` in file order (later duplicates win)."""
        return {p.name: p.value for p in self.parameters}

    def get(self, name: str) -> Optional[Parameter]:
        """The last parameter of that name, or ``None``."""
        for p in reversed(self.parameters):
            if p.name == name:
                return p
        return None

    @classmethod
    def from_dict(cls, name: str, values: Mapping[str, Any], units: Optional[Mapping[str, str]] = None,
                  **kwargs) -> "ParameterSet":
        """Build a set from ``{name: value}``; the SSP type follows the Python type.

        Parameters
        ----------
        name : str
            Name of the set.
        values : mapping
            ``bool`` -> Boolean, ``int`` -> Integer, ``float`` -> Real, ``str`` -> String.
        units : mapping, optional
            Unit per Real parameter name.
        **kwargs
            Further :class:`ParameterSet` fields.
        """
        units = units or {}
        params = []
        for key, v in values.items():
            if _is_bool(v):
                t, v = "Boolean", bool(v)
            elif isinstance(v, numbers.Integral):
                t, v = "Integer", int(v)
            elif isinstance(v, str):
                t = "String"
            else:
                t, v = "Real", float(v)
            params.append(Parameter(key, t, v, units.get(key) if t == "Real" else None))
        return cls(name=name, parameters=params, **kwargs)


@dataclass
class ParameterBinding:
    """An ``ssd:ParameterBinding``: a ``.ssv`` source or an inline set, and a prefix.

    ``parameter_set`` holds the values: parsed from the inline ``ParameterValues``,
    or loaded from ``source`` by :func:`read_ssd` (``None`` if not loaded).
    """

    source: Optional[str] = None
    prefix: str = ""
    type: str = PARAMETER_SET_MIME_TYPE
    source_base: str = "SSD"
    parameter_set: Optional[ParameterSet] = None
    description: Optional[str] = None
    annotations: List[Annotation] = field(default_factory=list)
    #: its ``ssd:ParameterMapping`` (already applied to ``parameter_set``), if any
    mapping: Optional["ParameterMapping"] = None

    @property
    def inline(self) -> bool:
        """True if the values are given inline (no ``source``)."""
        return self.source is None


@dataclass
class Component:
    """An ``ssd:Component`` (an FMU instance in the system)."""

    name: str
    source: str
    type: str = FMU_MIME_TYPE
    implementation: str = "any"
    connectors: List[Connector] = field(default_factory=list)
    parameter_bindings: List[ParameterBinding] = field(default_factory=list)
    description: Optional[str] = None
    annotations: List[Annotation] = field(default_factory=list)

    def connector(self, name: str) -> Optional[Connector]:
        """The connector of that name, or ``None``."""
        return next((c for c in self.connectors if c.name == name), None)


@dataclass
class DictionaryEntry:
    """One ``ssb:DictionaryEntry``: a named signal of a signal dictionary, its type and unit."""

    name: str
    type: str = "Real"
    unit: Optional[str] = None


@dataclass
class SignalDictionary:
    """An ``ssd:SignalDictionary`` of a system: a ``.ssb`` of the package (``source``) or inline.

    ``xml`` is the element as read, written back unchanged."""

    name: str
    source: Optional[str] = None
    entries: List[DictionaryEntry] = field(default_factory=list)
    #: False when the SSD was read without its package (the entries of a ``.ssb`` are unknown)
    loaded: bool = True
    xml: Optional[str] = None

    def entry(self, name: str) -> Optional[DictionaryEntry]:
        return next((e for e in self.entries if e.name == name), None)


@dataclass
class SignalDictionaryReference:
    """An ``ssd:SignalDictionaryReference``: an element whose connectors are entries of a dictionary.

    Connecting an output to one of its connectors writes that entry; connecting one of its
    connectors to an input reads it. Every reference to the same dictionary (found by name
    in this system, else in the enclosing ones) shares the entries: flattening joins them
    into connections from the entry's one writer to each of its readers."""

    name: str
    dictionary: str
    connectors: List[Connector] = field(default_factory=list)
    description: Optional[str] = None
    annotations: List[Annotation] = field(default_factory=list)
    line: Optional[int] = None


@dataclass
class System:
    """An ``ssd:System``: components, nested systems, system connectors, connections, bindings.

    The system a :class:`SystemStructure` holds is flat (:func:`flatten_system`): its
    components carry their paths as names and ``systems`` is empty; the nested one as
    read is :attr:`SystemStructure.nested_system`.
    """

    name: str
    components: List[Component] = field(default_factory=list)
    connectors: List[Connector] = field(default_factory=list)
    connections: List[Connection] = field(default_factory=list)
    parameter_bindings: List[ParameterBinding] = field(default_factory=list)
    description: Optional[str] = None
    annotations: List[Annotation] = field(default_factory=list)
    #: nested ``ssd:System`` elements (before flattening)
    systems: List["System"] = field(default_factory=list)
    #: ``ssd:SignalDictionaries`` of this system (before flattening)
    signal_dictionaries: List[SignalDictionary] = field(default_factory=list)
    #: ``ssd:SignalDictionaryReference`` elements (before flattening)
    references: List[SignalDictionaryReference] = field(default_factory=list)
    #: after flattening: ``{"Sub.connector": [(component, variable, transformation)]}``, the component
    #: parameters a system's parameter connector (top level or nested) feeds: a value given to it sets them
    aliases: Dict[str, List[Tuple[str, str, Optional["LinearTransformation"]]]] = field(default_factory=dict)

    def component(self, name: str) -> Optional[Component]:
        """The component of that name, or ``None``."""
        return next((c for c in self.components if c.name == name), None)

    def connector(self, name: str) -> Optional[Connector]:
        """The system-level connector of that name, or ``None``."""
        return next((c for c in self.connectors if c.name == name), None)


@dataclass
class DefaultExperiment:
    """``ssd:DefaultExperiment``: start and stop time [s] and annotations."""

    start_time: Optional[float] = None
    stop_time: Optional[float] = None
    annotations: List[Annotation] = field(default_factory=list)


@dataclass
class MasterSettings:
    """The master's settings read from annotations (all optional).

    Attributes
    ----------
    step_size : float or None
        Communication step [s].
    scheme : str or None
        ``"gauss-seidel"`` or ``"jacobi"``.
    order : list of str or None
        Explicit Gauss-Seidel stepping order (component names).
    step_size_source : str or None
        Annotation type the step size came from.
    out_of_process : dict or None
        ``{component: timeout [s] or None}``: components to run in a child process
        (``sc:OutOfProcess`` elements; :mod:`cosim.fmi.proxy`).
    """

    step_size: Optional[float] = None
    scheme: Optional[str] = None
    order: Optional[List[str]] = None
    step_size_source: Optional[str] = None
    out_of_process: Optional[Dict[str, Optional[float]]] = None


@dataclass
class MappingEntry:
    """One ``ssm:MappingEntry``: the parameter ``source`` of the set sets ``target``, transformed.

    ``transformation`` is a :class:`LinearTransformation` (Real), or a ``{source: target}``
    dict of a Boolean, Integer or Enumeration mapping transformation, or ``None``.
    """

    source: str
    target: str
    transformation: Any = None
    suppress_unit_conversion: bool = False


@dataclass
class ParameterMapping:
    """An ``ssm:ParameterMapping`` (a ``.ssm`` file, or inline in ``ssd:ParameterMapping``)."""

    entries: List[MappingEntry] = field(default_factory=list)
    origin: Optional[str] = None
    #: the package member it was read from (``None``: inline)
    source: Optional[str] = None
    #: False when the SSD was read without its package (the entries are unknown)
    loaded: bool = True


@dataclass
class SystemStructure:
    """A complete ``SystemStructureDescription`` (one ``.ssd``)."""

    name: str
    system: System
    version: str = "1.0"
    units: List[Unit] = field(default_factory=list)
    default_experiment: Optional[DefaultExperiment] = None
    annotations: List[Annotation] = field(default_factory=list)
    description: Optional[str] = None
    generation_tool: Optional[str] = None
    #: where it was read from (file or archive member), for messages
    origin: Optional[str] = None
    #: the system as read, with its nested systems, when it had any (``system`` is then its flattening)
    nested_system: Optional[System] = None

    @property
    def settings(self) -> MasterSettings:
        """The master settings from our annotation (falling back to OSP/OMS step sizes)."""
        return _read_master_settings(self)

    def unit(self, name: Optional[str]) -> Optional[Unit]:
        """The unit definition of that name from ``ssd:Units``, or ``None``."""
        if name is None:
            return None
        return next((u for u in self.units if u.name == name), None)


@dataclass(frozen=True)
class ParameterAssignment:
    """One value to apply, after SSP name resolution.

    Attributes
    ----------
    component : str or None
        Target component; ``None`` when the name did not start with a component
        name (a system connector, or no match at all).
    variable : str
        Variable name inside the component (or the full name if ``component`` is None).
    type : str
        SSP type of the value (``Real``, ``Integer``, ``Boolean``, ``String``, ...).
    value : object
        The value.
    unit : str or None
        Unit of a Real value, if the source declares one.
    origin : str
        Where the value came from, for messages.
    from_ssd : bool
        True for the SSD's own bindings (SSP says unmatched names are ignored);
        False for values the user asked for at run time (unmatched names are errors).
    """

    component: Optional[str]
    variable: str
    type: str
    value: Any
    unit: Optional[str]
    origin: str
    from_ssd: bool = True
    #: the definition of ``unit`` its parameter set gives (``ssv:Units``), if any
    unit_definition: Optional[Unit] = None


#: what zipfile raises on a damaged archive or one it cannot read (beyond BadZipFile: a bad deflate
#: stream, an archive cut short, a member of a zip version or compression it does not implement)


# --------------------------------------------------------------------------- master settings
def _read_master_settings(structure: SystemStructure) -> MasterSettings:
    places = []
    if structure.default_experiment is not None:
        places.append(structure.default_experiment.annotations)
    places += [structure.system.annotations, structure.annotations]
    settings = MasterSettings()
    for group in places:
        for a in group:
            if a.type != COSIM_ANNOTATION_TYPE or not a.xml:
                continue
            el = a.element()
            origin = structure.origin or "SSD"
            if el.tag != f"{{{COSIM_NS}}}MasterAlgorithm":
                raise SSPError(f"annotation {COSIM_ANNOTATION_TYPE} must hold a MasterAlgorithm element "
                               f"in namespace {COSIM_NS}", file=origin, element="ssc:Annotation")
            settings.step_size = _float(el, "stepSize", origin, positive=True)
            settings.step_size_source = COSIM_ANNOTATION_TYPE if settings.step_size is not None else None
            settings.scheme = el.get("scheme")
            steps = el.findall(f"{{{COSIM_NS}}}Step")
            settings.order = [s.get("component") for s in steps] if steps else None
            oop = el.findall(f"{{{COSIM_NS}}}OutOfProcess")
            settings.out_of_process = {o.get("component"): _float(o, "timeout", origin, positive=True)
                                       for o in oop} or None
            return _with_foreign_step(settings, places, origin)
    return _with_foreign_step(settings, places, structure.origin or "SSD")


def _with_foreign_step(settings: MasterSettings, places, origin: str) -> MasterSettings:
    if settings.step_size is not None:
        return settings
    for group in places:
        for a in group:
            if a.type == OSP_ANNOTATION_TYPE and a.xml:
                fs = a.element().find(f".//{{{OSP_NS}}}FixedStepAlgorithm")
                if fs is not None and fs.get("baseStepSize"):
                    return dataclasses.replace(settings, step_size=_float(fs, "baseStepSize", origin, positive=True),
                                               step_size_source=OSP_ANNOTATION_TYPE)
            if a.type == OMS_ANNOTATION_TYPE and a.xml:
                fs = a.element().find(f".//{{{OMS_NS}}}FixedStepMaster")
                if fs is not None and fs.get("stepSize"):
                    return dataclasses.replace(settings, step_size=_float(fs, "stepSize", origin, positive=True),
                                               step_size_source=OMS_ANNOTATION_TYPE)
    return settings
