"""Read, write, pack and validate SSP 1.0 system structures (``.ssp``, ``.ssd``, ``.ssv``).

The data model is a set of plain dataclasses (:class:`SystemStructure`,
:class:`System`, :class:`Component`, :class:`Connector`, :class:`Connection`,
:class:`ParameterBinding`, :class:`ParameterSet`, ...) that knows SSP and nothing
of the models behind it. :func:`read_ssd` reads an ``.ssp`` archive, an unpacked SSP
folder or a bare ``.ssd``; :func:`write_ssd` / :func:`write_ssv` write them back
(a read-write round trip keeps every element the data model holds, including
foreign annotations, verbatim); :func:`pack_ssp` builds an archive by the SSP
packaging rules; :func:`validate_ssd`, :func:`validate_ssv` and :func:`validate_ssp`
check files against the normative SSP 1.0 XSDs that FMPy ships under
``fmpy/ssp/schema`` and return readable problems instead of raising.

Parameter values are resolved here as SSP defines them
(:func:`binding_assignments`): bindings later in document order override earlier
ones at the same level, and system-level bindings override component-level ones; a
binding's ``prefix`` is prepended to every name of its source. Run-time parameter
sets (:func:`load_parameter_sets`) come after all of the SSD's own bindings; their
names are hierarchical, ``component.variable``.

Annotations
-----------
The master reads its own annotation, ``type="org.stewart-cosim"``, from the
``DefaultExperiment``, the top-level ``System`` or the SSD root (first found)::

    <ssc:Annotation type="org.stewart-cosim">
      <sc:MasterAlgorithm xmlns:sc="urn:stewart-cosim:ssp:1"
                          stepSize="0.0005" scheme="gauss-seidel">
        <sc:Step component="plant"/>        <!-- optional Gauss-Seidel order -->
        <sc:Step component="controller"/>
        <sc:Step component="excitation"/>
        <sc:OutOfProcess component="controller" timeout="60"/>  <!-- optional, see cosim.proxy -->
      </sc:MasterAlgorithm>
    </ssc:Annotation>

A component's own ``org.stewart-cosim`` annotation, ``<sc:ModelExchange solver="cvode"/>``,
asks for that component to be integrated by the master as FMI 2.0 model exchange
(:mod:`cosim.model_exchange`).

When it is absent, the step size is taken from OSP's
``com.opensimulationplatform`` (``osp:FixedStepAlgorithm/@baseStepSize``) or
OMSimulator's ``org.openmodelica`` (``oms:FixedStepMaster/@stepSize``) annotation
if present. Every other annotation is kept as XML text and written back unchanged.

Nested systems (``ssd:System`` in ``ssd:Elements``, to any depth) are read and
flattened (:func:`flatten_system`): the master steps one system whose components
carry their paths as names (``SuT.edrive_mass``), so nesting costs nothing per step;
the nested form is kept (:attr:`SystemStructure.nested_system`) and written back.
A connection element ``startElement=""`` (as OMSimulator writes it) names the
system itself.

Parameter mappings (``ssd:ParameterMapping``: an ``.ssm`` of the package or inline)
rename and transform the values of their binding (LinearTransformation, Boolean,
Integer and Enumeration mapping transformations) before the binding applies them.

Limitations (refused with :class:`~cosim.errors.SSPError`, never silently
ignored): signal dictionaries, parameter bindings of other MIME types. A
parameter mapping is read, not written back. Geometry elements are not kept.
"""
from __future__ import annotations

import contextlib
import copy
import dataclasses
import math
import numbers
import os
import posixpath
import struct
import zipfile
import zlib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple, Union
from urllib.parse import unquote

from lxml import etree

from .errors import SSPError

__all__ = [
    "NS",
    "COSIM_ANNOTATION_TYPE",
    "COSIM_NS",
    "Unit",
    "Annotation",
    "Connector",
    "LinearTransformation",
    "Connection",
    "Parameter",
    "ParameterSet",
    "ParameterBinding",
    "Component",
    "System",
    "DefaultExperiment",
    "MasterSettings",
    "SystemStructure",
    "ParameterAssignment",
    "SSPPackage",
    "read_ssd",
    "read_ssv",
    "ssd_to_bytes",
    "ssv_to_bytes",
    "write_ssd",
    "write_ssv",
    "pack_ssp",
    "validate_ssd",
    "validate_ssv",
    "validate_ssp",
    "binding_assignments",
    "load_parameter_sets",
    "find_parameter_set",
    "split_hierarchical_name",
    "step_size_annotations",
    "master_annotation",
    "FMU_MIME_TYPE",
]

NS = {
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "ssm": "http://ssp-standard.org/SSP1/SystemStructureParameterMapping",
    "ssb": "http://ssp-standard.org/SSP1/SystemStructureSignalDictionary",
}
#: annotation type of this project's master settings
COSIM_ANNOTATION_TYPE = "org.stewart-cosim"
#: XML namespace of the elements inside that annotation
COSIM_NS = "urn:stewart-cosim:ssp:1"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OMS_ANNOTATION_TYPE = "org.openmodelica"
OMS_NS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"

FMU_MIME_TYPE = "application/x-fmu-sharedlibrary"
PARAMETER_SET_MIME_TYPE = "application/x-ssp-parameter-set"
DEFAULT_SSD = "SystemStructure.ssd"
VALUE_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
CONNECTOR_KINDS = ("input", "output", "parameter", "calculatedParameter", "inout")
_BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _is_bool(v) -> bool:
    """True for Python and numpy booleans."""
    return isinstance(v, bool) or getattr(getattr(v, "dtype", None), "kind", None) == "b"


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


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
    #: after flattening: ``{"Sub.connector": [(component, variable, transformation)]}``, the component
    #: parameters a nested system's parameter connector feeds (a binding of it sets them)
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
        (``sc:OutOfProcess`` elements; :mod:`cosim.proxy`).
    """

    step_size: Optional[float] = None
    scheme: Optional[str] = None
    order: Optional[List[str]] = None
    step_size_source: Optional[str] = None
    out_of_process: Optional[Dict[str, Optional[float]]] = None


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
_ZIP_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, ValueError, struct.error)


# --------------------------------------------------------------------------- package access
class SSPPackage:
    """An SSP package: an ``.ssp`` (zip) archive or an unpacked folder.

    Parameters
    ----------
    path : str or os.PathLike
        ``.ssp`` file, folder holding ``SystemStructure.ssd``, or a ``.ssd`` file
        (its folder is then the package and its name the SSD to read).

    Attributes
    ----------
    path : pathlib.Path
        The archive or folder.
    is_archive : bool
        True for a zip archive.
    ssd_name : str
        The SSD to read by default (``SystemStructure.ssd`` unless a ``.ssd`` file was given).
    """

    def __init__(self, path: Union[str, os.PathLike]):
        p = Path(path)
        self.ssd_name = DEFAULT_SSD
        if p.is_file() and p.suffix.lower() == ".ssd":
            self.ssd_name = p.name
            p = p.parent
        if not p.exists():
            raise SSPError("no such SSP file or folder", file=str(p))
        self.path = p
        self.is_archive = p.is_file()
        if self.is_archive and not zipfile.is_zipfile(p):
            raise SSPError("not a zip archive (an .ssp must be a zip file)", file=str(p))

    def __repr__(self) -> str:
        return f"SSPPackage({str(self.path)!r})"

    def describe(self, member: str) -> str:
        """``"archive.ssp!member"`` or the file path, for messages."""
        return f"{self.path}!{member}" if self.is_archive else str(self.path / member)

    def _member(self, member: str) -> str:
        try:
            return _normalize_member(member)
        except SSPError as e:
            raise SSPError(str(e), file=str(self.path)) from None

    def members(self) -> List[str]:
        """Every file in the package, as posix paths relative to its root."""
        if self.is_archive:
            with self._zip() as zf:
                return [n for n in zf.namelist() if not n.endswith("/")]
        return sorted(f.relative_to(self.path).as_posix() for f in self.path.rglob("*") if f.is_file())

    def exists(self, member: str) -> bool:
        """True if the package holds that file."""
        member = self._member(member)
        if self.is_archive:
            with self._zip() as zf:
                try:
                    return not zf.getinfo(member).is_dir()
                except KeyError:
                    return False
        return (self.path / member).is_file()

    def read_bytes(self, member: str) -> bytes:
        """The content of a file of the package."""
        member = self._member(member)
        try:
            if self.is_archive:
                with self._zip() as zf:
                    return zf.read(member)
            return (self.path / member).read_bytes()
        except (KeyError, FileNotFoundError, IsADirectoryError):
            raise SSPError(f"the package has no file {member!r}", file=str(self.path)) from None
        except _ZIP_ERRORS as e:  # damaged or exotic archive
            raise SSPError(f"cannot read {member!r} from the archive ({type(e).__name__}: {e}); the .ssp is damaged "
                           "or uses a feature zipfile cannot read: pack it again", file=str(self.path)) from None

    @contextlib.contextmanager
    def _zip(self):
        """The archive opened, a damaged one refused with an SSPError naming it."""
        try:
            zf = zipfile.ZipFile(self.path)
        except _ZIP_ERRORS as e:
            raise SSPError(f"not a readable zip archive ({type(e).__name__}: {e}); pack it again",
                           file=str(self.path)) from None
        with zf:
            yield zf

    def local_path(self, member: str, scratch_dir: Union[str, os.PathLike]) -> Path:
        """A filesystem path to a member: the file itself for folders, else extracted into ``scratch_dir``."""
        member = self._member(member)
        if not self.is_archive:
            p = self.path / member
            if not p.is_file():
                raise SSPError(f"the package has no file {member!r}", file=str(self.path))
            return p
        target = Path(scratch_dir) / member
        if not target.is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(self.read_bytes(member))
        return target


def _normalize_member(member: str) -> str:
    """Resolve a relative URI/path inside the package to a posix member name."""
    if member.startswith("file:"):
        raise SSPError(f"absolute URI {member!r} is not a member of the package")
    m = posixpath.normpath(unquote(member).replace("\\", "/"))
    if m.startswith("../") or m == ".." or m.startswith("/"):
        raise SSPError(f"{member!r} points outside the package (SSP allows relative URIs inside it only)")
    return m[2:] if m.startswith("./") else m


# --------------------------------------------------------------------------- reading
def _parse_xml(data: bytes, origin: str) -> etree._Element:
    try:
        return etree.fromstring(data, parser=etree.XMLParser(remove_blank_text=True, resolve_entities=False))
    except etree.XMLSyntaxError as e:
        raise SSPError(f"not well-formed XML: {e.msg}", file=origin, line=e.lineno) from None


def _float(el: etree._Element, attr: str, origin: str, default=None, finite: bool = False,
           positive: bool = False) -> Optional[float]:
    v = el.get(attr)
    if v is None:
        return default
    try:
        x = float(v)
    except ValueError:
        raise SSPError(f"attribute {attr}={v!r} is not a number", file=origin, element=_pretty_tag(el.tag),
                       line=el.sourceline) from None
    if (finite or positive) and not math.isfinite(x):
        raise SSPError(f"attribute {attr}={v!r} must be a finite number", file=origin, element=_pretty_tag(el.tag),
                       line=el.sourceline)
    if positive and not x > 0:
        raise SSPError(f"attribute {attr}={v!r} must be > 0", file=origin, element=_pretty_tag(el.tag),
                       line=el.sourceline)
    return x


def _int(el: etree._Element, attr: str, origin: str) -> int:
    v = el.get(attr)
    try:
        return int(v)
    except ValueError:
        raise SSPError(f"attribute {attr}={v!r} is not an integer", file=origin, element=_pretty_tag(el.tag),
                       line=el.sourceline) from None


def _name(el: etree._Element, origin: str, what: str, attr: str = "name") -> str:
    """A required, non-empty name attribute."""
    v = el.get(attr)
    if not v:
        raise SSPError(f"{what} has {'an empty' if v == '' else 'no'} {attr} attribute; SSP requires one",
                       file=origin, element=_pretty_tag(el.tag), line=el.sourceline)
    return v


def _pretty_tag(tag: str) -> str:
    if tag.startswith("{"):
        uri, local = tag[1:].split("}", 1)
        for p, u in NS.items():
            if u == uri:
                return f"{p}:{local}"
        return local
    return tag


def _read_annotations(parent: etree._Element, prefix: str) -> List[Annotation]:
    out = []
    for a in parent.findall(f"{prefix}:Annotations/ssc:Annotation", NS):
        children = [c for c in a if isinstance(c.tag, str)]
        xml = ""
        if children:
            content = copy.deepcopy(children[0])
            etree.cleanup_namespaces(content)  # drop the SSD's own declarations inherited from the root
            xml = etree.tostring(content, encoding="unicode")
        out.append(Annotation(type=a.get("type", ""), xml=xml))
    return out


def _read_units(parent: etree._Element, prefix: str, origin: str) -> List[Unit]:
    units = []
    for u in parent.findall(f"{prefix}:Units/ssc:Unit", NS):
        name = _name(u, origin, "a unit")
        bu = u.find("ssc:BaseUnit", NS)
        kw: Dict[str, Any] = {}
        if bu is not None:
            for b in _BASE_UNITS:
                if bu.get(b) is not None:
                    kw[b] = _int(bu, b, origin)
            for b in ("factor", "offset"):
                if bu.get(b) is not None:
                    kw[b] = _float(bu, b, origin, finite=True)
        units.append(Unit(name=name, **kw))
    return units


def _parse_value(type_: str, text: Optional[str], origin: str, el: etree._Element) -> Any:
    if text is None:
        raise SSPError("value attribute missing", file=origin, element=_pretty_tag(el.tag), line=el.sourceline)
    try:
        if type_ == "Real":
            return float(text)
        if type_ == "Integer":
            value = int(text)
            if not -2 ** 31 <= value < 2 ** 31:
                raise OverflowError(text)
            return value
        if type_ == "Boolean":
            t = text.strip().lower()
            if t in ("true", "1"):
                return True
            if t in ("false", "0"):
                return False
            raise ValueError(text)
        return text
    except OverflowError:
        raise SSPError(f"value {text!r} is outside the 32-bit range of an Integer (-2147483648 .. 2147483647)",
                       file=origin, element=_pretty_tag(el.tag), line=el.sourceline) from None
    except ValueError:
        raise SSPError(f"value {text!r} is not a valid {type_}", file=origin, element=_pretty_tag(el.tag),
                       line=el.sourceline) from None


def _parameter_set_from_element(root: etree._Element, origin: str) -> ParameterSet:
    if root.tag != _q("ssv", "ParameterSet"):
        raise SSPError(f"expected an ssv:ParameterSet, found {_pretty_tag(root.tag)}", file=origin,
                       line=root.sourceline)
    ps = ParameterSet(name=root.get("name", ""), version=root.get("version", "1.0"),
                      description=root.get("description"), origin=origin)
    for p in root.findall("ssv:Parameters/ssv:Parameter", NS):
        name = _name(p, origin, "a parameter")
        for t in VALUE_TYPES:
            v = p.find(f"ssv:{t}", NS)
            if v is not None:
                ps.parameters.append(Parameter(
                    name=name, type=t, value=_parse_value(t, v.get("value"), origin, v),
                    unit=v.get("unit") if t == "Real" else None, description=p.get("description")))
                break
        else:
            raise SSPError(f"parameter {name!r} has no value element", file=origin, element="ssv:Parameter",
                           line=p.sourceline)
    ps.units = _read_units(root, "ssv", origin)
    ps.annotations = _read_annotations(root, "ssv")
    return ps


def read_ssv(source: Union[str, os.PathLike, bytes], origin: Optional[str] = None) -> ParameterSet:
    """Read an SSP parameter set (``.ssv``).

    Parameters
    ----------
    source : path or bytes
        The file, or its content.
    origin : str, optional
        Name used in messages (defaults to the path).

    Returns
    -------
    ParameterSet

    Raises
    ------
    SSPError
        If the file is not well-formed or not an ``ssv:ParameterSet``.
    """
    if isinstance(source, (bytes, bytearray)):
        data, origin = bytes(source), origin or "<bytes>"
    else:
        data, origin = Path(source).read_bytes(), origin or str(source)
    return _parameter_set_from_element(_parse_xml(data, origin), origin)


def _read_connectors(parent: etree._Element, origin: str) -> List[Connector]:
    out = []
    for c in parent.findall("ssd:Connectors/ssd:Connector", NS):
        kind = c.get("kind")
        if kind not in CONNECTOR_KINDS:
            raise SSPError(f"connector {c.get('name')!r} has kind {kind!r}; expected one of {CONNECTOR_KINDS}",
                           file=origin, element="ssd:Connector", line=c.sourceline)
        conn = Connector(name=_name(c, origin, "a connector"), kind=kind, description=c.get("description"))
        for t in VALUE_TYPES:
            te = c.find(f"ssc:{t}", NS)
            if te is not None:
                conn.type = t
                conn.unit = (te.get("unit") or None) if t == "Real" else None  # unit="" declares none
                conn.enumeration = te.get("name") if t == "Enumeration" else None
                break
        conn.annotations = _read_annotations(c, "ssd")
        out.append(conn)
    return out


def _read_bindings(parent: etree._Element, origin: str, package: Optional[SSPPackage],
                   component_source: Optional[str]) -> List[ParameterBinding]:
    out = []
    for b in parent.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        pb = ParameterBinding(source=b.get("source"), prefix=b.get("prefix", ""),
                              type=b.get("type", PARAMETER_SET_MIME_TYPE), source_base=b.get("sourceBase", "SSD"),
                              description=b.get("description"))
        if pb.type != PARAMETER_SET_MIME_TYPE:
            raise SSPError(f"parameter binding of type {pb.type!r} is not supported (only {PARAMETER_SET_MIME_TYPE})",
                           file=origin, element="ssd:ParameterBinding", line=b.sourceline)
        mapping_el = b.find("ssd:ParameterMapping", NS)
        values = b.find("ssd:ParameterValues", NS)
        if values is not None:
            if pb.source is not None:
                raise SSPError("a ParameterBinding with a source must not have inline ParameterValues",
                               file=origin, element="ssd:ParameterBinding", line=b.sourceline)
            sets = [e for e in values if isinstance(e.tag, str)]
            if len(sets) != 1:
                raise SSPError("ParameterValues must hold exactly one ssv:ParameterSet", file=origin,
                               element="ssd:ParameterValues", line=values.sourceline)
            pb.parameter_set = _parameter_set_from_element(sets[0], f"{origin} (inline, line {values.sourceline})")
        elif pb.source is not None and package is not None:
            try:
                member = _binding_member(pb, component_source)
                data = package.read_bytes(member)
            except SSPError as e:
                raise SSPError(f"parameter binding source {pb.source!r}: {e}", file=origin,
                               element="ssd:ParameterBinding", line=b.sourceline) from None
            pb.parameter_set = read_ssv(data, origin=package.describe(member))
        if mapping_el is not None:
            pb.mapping = _read_mapping_element(mapping_el, origin, package, component_source)
            if pb.parameter_set is not None and pb.mapping.loaded:
                pb.parameter_set = apply_mapping(pb.parameter_set, pb.mapping)
        pb.annotations = _read_annotations(b, "ssd")
        out.append(pb)
    return out


# --------------------------------------------------------------------------- parameter mapping (.ssm)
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


def _read_mapping_element(el: etree._Element, origin: str, package: Optional[SSPPackage],
                          component_source: Optional[str]) -> ParameterMapping:
    """``ssd:ParameterMapping``: its ``source`` (a ``.ssm`` of the package) or its inline ``ssm:ParameterMapping``."""
    mime = el.get("type", "application/x-ssp-parameter-mapping")
    if mime != "application/x-ssp-parameter-mapping":
        raise SSPError(f"parameter mapping of type {mime!r} is not supported (only "
                       "application/x-ssp-parameter-mapping)", file=origin, element="ssd:ParameterMapping",
                       line=el.sourceline)
    src = el.get("source")
    inline = el.find("ssm:ParameterMapping", NS)
    if src is not None and inline is not None:
        raise SSPError("a ParameterMapping with a source must not hold an inline ssm:ParameterMapping", file=origin,
                       element="ssd:ParameterMapping", line=el.sourceline)
    if inline is not None:
        return _mapping_from_element(inline, f"{origin} (inline mapping, line {inline.sourceline})")
    if src is None:
        raise SSPError("a ParameterMapping needs a source or an inline ssm:ParameterMapping", file=origin,
                       element="ssd:ParameterMapping", line=el.sourceline)
    base = ParameterBinding(source=src, source_base=el.get("sourceBase", "SSD"))
    member = _binding_member(base, component_source)
    if package is None:  # read without its package (as packing lists the members): only where it is
        return ParameterMapping([], origin=member, source=member, loaded=False)
    try:
        data = package.read_bytes(member)
    except SSPError as e:
        raise SSPError(f"parameter mapping source {src!r}: {e}", file=origin, element="ssd:ParameterMapping",
                       line=el.sourceline) from None
    return dataclasses.replace(read_ssm(data, origin=package.describe(member)), source=member)


def read_ssm(source: Union[str, os.PathLike, bytes], origin: Optional[str] = None) -> ParameterMapping:
    """Read an ``.ssm`` parameter mapping (SSP 1.0, or 2.0 as tools write it)."""
    if isinstance(source, (bytes, bytearray)):
        data, origin = bytes(source), origin or "<ssm>"
    else:
        data, origin = Path(source).read_bytes(), origin or str(source)
    root = _parse_xml(data, origin)
    if root.tag != _q("ssm", "ParameterMapping"):
        raise SSPError(f"expected ssm:ParameterMapping, found {_pretty_tag(root.tag)}", file=origin,
                       line=root.sourceline)
    return _mapping_from_element(root, origin)


def _mapping_from_element(root: etree._Element, origin: str) -> ParameterMapping:
    entries = []
    for e in root.findall("ssm:MappingEntry", NS):
        if not e.get("source"):
            continue  # source="" (OMSimulator lists every target so): no parameter of the set maps to it
        entry = MappingEntry(source=_name(e, origin, "a mapping entry", "source"),
                             target=_name(e, origin, "a mapping entry", "target"),
                             suppress_unit_conversion=e.get("suppressUnitConversion", "false").lower() in ("true", "1"))
        lt = e.find("ssc:LinearTransformation", NS)
        if lt is not None:
            entry.transformation = LinearTransformation(factor=_float(lt, "factor", origin, 1.0),
                                                        offset=_float(lt, "offset", origin, 0.0))
        for kind in ("Boolean", "Integer", "Enumeration"):
            m = e.find(f"ssc:{kind}MappingTransformation", NS)
            if m is not None:
                table = {}
                for me in m.findall("ssc:MapEntry", NS):
                    a, b = me.get("source"), me.get("target")
                    if a is None or b is None:
                        raise SSPError(f"{kind}MappingTransformation: a MapEntry needs source and target",
                                       file=origin, element="ssc:MapEntry", line=me.sourceline)
                    if kind == "Boolean":
                        a, b = a.strip().lower() in ("true", "1"), b.strip().lower() in ("true", "1")
                    elif kind == "Integer":
                        try:
                            a, b = int(a), int(b)
                        except ValueError:
                            raise SSPError(f"IntegerMappingTransformation: {a!r} -> {b!r} are not integers",
                                           file=origin, element="ssc:MapEntry", line=me.sourceline) from None
                    table[a] = b
                entry.transformation = table
        entries.append(entry)
    return ParameterMapping(entries, origin)


def apply_mapping(ps: ParameterSet, mapping: ParameterMapping) -> ParameterSet:
    """The parameter set as its binding applies it: each mapped parameter under its target
    name(s), transformed; the others under their own names (SSP 1.0, section 5.3.3)."""
    by_source: Dict[str, List[MappingEntry]] = {}
    for e in mapping.entries:
        by_source.setdefault(e.source, []).append(e)
    out = []
    for p in ps.parameters:
        entries = by_source.get(p.name)
        if not entries:
            out.append(p)
            continue
        for e in entries:
            value, t = p.value, e.transformation
            if isinstance(t, LinearTransformation):
                if p.type != "Real":
                    raise SSPError(f"mapping {p.name} -> {e.target}: a LinearTransformation needs a Real "
                                   f"parameter, not {p.type}", file=mapping.origin, element="ssm:MappingEntry")
                value = t.factor * float(value) + t.offset
            elif isinstance(t, dict):
                value = t.get(value, value)
            out.append(dataclasses.replace(p, name=e.target, value=value))
    return dataclasses.replace(ps, parameters=out,
                               origin=f"{ps.origin or ps.name} mapped by {mapping.origin or 'a parameter mapping'}")


def _binding_member(binding: ParameterBinding, component_source: Optional[str]) -> str:
    """The package member a binding's ``source`` refers to (honouring ``sourceBase``)."""
    if binding.source_base == "component" and component_source is not None:
        return _normalize_member(posixpath.join(posixpath.dirname(component_source), binding.source))
    return _normalize_member(binding.source)


def read_ssd(path: Union[str, os.PathLike, SSPPackage], ssd_name: Optional[str] = None) -> SystemStructure:
    """Read a system structure from an ``.ssp`` archive, an SSP folder or an ``.ssd`` file.

    Parameter sets referenced by ``ParameterBinding/@source`` are loaded into
    :attr:`ParameterBinding.parameter_set`.

    Parameters
    ----------
    path : path or SSPPackage
        The package (or ``.ssd`` file).
    ssd_name : str, optional
        Which SSD of the package (default ``SystemStructure.ssd``).

    Returns
    -------
    SystemStructure

    Raises
    ------
    SSPError
        Malformed XML, missing files, or an unsupported SSP feature (the message
        names the file, the element and its line).

    Examples
    --------
    >>> ssd = read_ssd("build/stewart.ssp")                    # doctest: +SKIP
    >>> [c.name for c in ssd.system.components]                # doctest: +SKIP
    ['plant', 'controller', 'excitation']
    """
    package = path if isinstance(path, SSPPackage) else SSPPackage(path)
    name = ssd_name or package.ssd_name
    origin = package.describe(name)
    root = _parse_xml(package.read_bytes(name), origin)
    return _structure_from_element(root, origin, package)


def _structure_from_element(root: etree._Element, origin: str, package: Optional[SSPPackage]) -> SystemStructure:
    if root.tag != _q("ssd", "SystemStructureDescription"):
        raise SSPError(f"expected ssd:SystemStructureDescription, found {_pretty_tag(root.tag)} "
                       "(is this an SSP 1.0 file?)", file=origin, line=root.sourceline)
    sys_el = root.find("ssd:System", NS)
    if sys_el is None:
        raise SSPError("no ssd:System element", file=origin)
    system = _read_system(sys_el, origin, package)
    nested = system if system.systems else None
    if nested is not None or any(c.kind == "parameter" for c in system.connectors):
        system = flatten_system(system, origin)  # also resolves system parameter connectors into aliases

    structure = SystemStructure(name=root.get("name", ""), system=system, version=root.get("version", "1.0"),
                                description=root.get("description"), generation_tool=root.get("generationTool"),
                                origin=origin, nested_system=nested)
    structure.units = _read_units(root, "ssd", origin)
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        structure.default_experiment = DefaultExperiment(start_time=_float(de, "startTime", origin, finite=True),
                                                         stop_time=_float(de, "stopTime", origin, finite=True),
                                                         annotations=_read_annotations(de, "ssd"))
    structure.annotations = _read_annotations(root, "ssd")
    return structure


def _read_system(sys_el: etree._Element, origin: str, package: Optional[SSPPackage]) -> System:
    """One ``ssd:System`` element, its nested systems read into :attr:`System.systems`."""
    system = System(name=_name(sys_el, origin, "a system"), description=sys_el.get("description"))
    system.connectors = _read_connectors(sys_el, origin)
    system.parameter_bindings = _read_bindings(sys_el, origin, package, None)
    elements = sys_el.find("ssd:Elements", NS)
    if elements is not None:
        for e in elements:
            if not isinstance(e.tag, str):
                continue
            if e.tag == _q("ssd", "System"):
                system.systems.append(_read_system(e, origin, package))
                continue
            if e.tag == _q("ssd", "SignalDictionaryReference"):
                raise SSPError("signal dictionaries are not supported", file=origin,
                               element="ssd:SignalDictionaryReference", line=e.sourceline)
            if e.tag != _q("ssd", "Component"):
                continue
            comp = Component(name=_name(e, origin, "a component"), source=e.get("source"),
                             type=e.get("type", FMU_MIME_TYPE),
                             implementation=e.get("implementation", "any"), description=e.get("description"))
            if comp.source is None:
                raise SSPError(f"component {comp.name!r} has no source", file=origin, element="ssd:Component",
                               line=e.sourceline)
            comp.connectors = _read_connectors(e, origin)
            comp.parameter_bindings = _read_bindings(e, origin, package, comp.source)
            comp.annotations = _read_annotations(e, "ssd")
            system.components.append(comp)
    names = [c.name for c in system.components] + [s.name for s in system.systems]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise SSPError(f"element names must be unique within a system; duplicated in {system.name!r}: {dupes}",
                       file=origin, element="ssd:Elements")
    for c in sys_el.findall("ssd:Connections/ssd:Connection", NS):
        conn = Connection(start_element=c.get("startElement") or None,  # "" (as OMSimulator writes): the system
                          start_connector=_name(c, origin, "a connection", "startConnector"),
                          end_element=c.get("endElement") or None,
                          end_connector=_name(c, origin, "a connection", "endConnector"),
                          suppress_unit_conversion=c.get("suppressUnitConversion", "false").lower() in ("true", "1"),
                          description=c.get("description"))
        lt = c.find("ssc:LinearTransformation", NS)
        if lt is None:
            lt = c.find("ssd:LinearTransformation", NS)  # tolerated: FMPy looks for it there
        if lt is not None:
            conn.transformation = LinearTransformation(factor=_float(lt, "factor", origin, 1.0),
                                                       offset=_float(lt, "offset", origin, 0.0))
        for other in ("BooleanMappingTransformation", "IntegerMappingTransformation",
                      "EnumerationMappingTransformation"):
            if c.find(f"ssc:{other}", NS) is not None:
                raise SSPError(f"{other} is not supported (only LinearTransformation)", file=origin,
                               element="ssd:Connection", line=c.sourceline)
        conn.annotations = _read_annotations(c, "ssd")
        system.connections.append(conn)
    if sys_el.find("ssd:SignalDictionaries", NS) is not None:
        raise SSPError("signal dictionaries are not supported", file=origin, element="ssd:SignalDictionaries")
    system.annotations = _read_annotations(sys_el, "ssd")
    return system


def _compose(first: Optional[LinearTransformation], then: Optional[LinearTransformation]) -> Optional[LinearTransformation]:
    """``then(first(x))`` as one transformation (``None``: the identity)."""
    if first is None:
        return then
    if then is None:
        return first
    return LinearTransformation(factor=then.factor * first.factor, offset=then.factor * first.offset + then.offset)


#: connector kinds whose value flows out of a component (or into a system from outside)
_SOURCE_KINDS = ("output", "calculatedParameter")


def flatten_system(system: System, origin: Optional[str] = None) -> System:
    """The system with its nested systems dissolved: what the master steps.

    Components get their path as name (``SuT.edrive_mass``); the connections of every
    level are joined through the nested systems' connectors into one connection per
    input, from the output that feeds it (their LinearTransformations composed along
    the way, ``suppressUnitConversion`` kept where any link has it); the top level's
    own connectors stay. Parameter bindings of a nested system move to the top with
    its path before their prefix, deepest first, so that (SSP 1.0) a higher level's
    binding wins over a lower one's. A value bound to a nested system's parameter
    connector reaches the component parameters it is connected to
    (:attr:`System.aliases`).

    Raises
    ------
    SSPError
        A connection naming an element or connector that does not exist, or an input
        fed from two sources.
    """
    components: List[Component] = []
    edges = []  # (port a, port b, Connection); a port is ("C" or "S", element path, connector)
    kinds: Dict[Tuple[str, str, str], str] = {}

    def walk(sys: System, path: str):
        here = path[:-1] if path else ""
        for c in sys.connectors:
            kinds[("S", here, c.name)] = c.kind
        for sub in sys.systems:
            walk(sub, path + sub.name + ".")
        for comp in sys.components:
            components.append(dataclasses.replace(comp, name=path + comp.name))
            for c in comp.connectors:
                kinds[("C", path + comp.name, c.name)] = c.kind

        def port(elem: Optional[str], conn: str, c: Connection):
            if elem is None:
                key = ("S", here, conn)
            elif sys.component(elem) is not None:
                key = ("C", path + elem, conn)
            elif any(x.name == elem for x in sys.systems):
                key = ("S", path + elem, conn)
            else:
                raise SSPError(f"connection {c.start} -> {c.end} in system {sys.name!r}: no element named {elem!r}",
                               file=origin, element="ssd:Connection")
            if key not in kinds:
                owner = f"component {path + elem!r}" if key[0] == "C" else \
                    f"system {(here if elem is None else path + elem) or sys.name!r}"
                raise SSPError(f"connection {c.start} -> {c.end} in system {sys.name!r}: {owner} declares no "
                               f"connector {conn!r}", file=origin, element="ssd:Connection")
            return key

        for c in sys.connections:
            edges.append((port(c.start_element, c.start_connector, c), port(c.end_element, c.end_connector, c), c))

    walk(system, "")
    adjacent: Dict[Tuple[str, str, str], list] = {}
    for a, b, c in edges:
        adjacent.setdefault(a, []).append((b, c, True))
        adjacent.setdefault(b, []).append((a, c, False))

    def is_source(p) -> bool:
        kind = kinds[p]
        if p[0] == "C":
            return kind in _SOURCE_KINDS
        return p[1] == "" and kind == "input"  # the top level's inputs come from outside

    def is_sink(p) -> bool:
        kind = kinds[p]
        if p[0] == "C":
            return kind in ("input", "parameter")
        return p[1] == "" and kind == "output"

    def element(p):
        return None if p[0] == "S" and p[1] == "" else p[1]

    flat: List[Connection] = []
    aliases: Dict[str, List[Tuple[str, str, Optional[LinearTransformation]]]] = {}
    seen = set()
    for start in adjacent:
        if start in seen:
            continue
        # the connected ports, each with the transformation from the first source found
        group, stack = {}, [start]
        while stack:
            p = stack.pop()
            if p in group:
                continue
            group[p] = None
            stack.extend(q for q, _, _ in adjacent[p] if q not in group)
        seen.update(group)
        sources = [p for p in group if is_source(p)]
        if len(sources) > 1:
            names = ", ".join(sorted((p[1] + "." if p[1] else "") + p[2] for p in sources))
            raise SSPError(f"connected connectors with more than one source: {names}", file=origin,
                           element="ssd:Connection")
        # from the source (or, for a group fed by a nested system's parameter connector, from that)
        roots = sources or [p for p in group if p[0] == "S" and kinds[p] == "parameter"]
        for root in roots[:1]:
            reach = {root: (None, False)}
            order = [root]
            while order:
                p = order.pop()
                lt, suppress = reach[p]
                for q, c, forward in adjacent[p]:
                    if q in reach:
                        continue
                    reach[q] = (_compose(lt, c.transformation), suppress or c.suppress_unit_conversion)
                    order.append(q)
            sinks = [q for q in reach if q != root and is_sink(q)]
            if sources:
                for q in sinks:
                    lt, suppress = reach[q]
                    flat.append(Connection(element(root), root[2], element(q), q[2], transformation=lt,
                                           suppress_unit_conversion=suppress))
            for alias in [q for q in reach if q[0] == "S" and kinds[q] == "parameter"]:
                base_lt = reach[alias][0]
                targets = []
                for q in sinks:
                    if q[0] != "C":
                        continue
                    # alias -> q: the root's path to q without the part up to the alias (a tree: exact where the
                    # alias lies on the way, else the whole path, which is what a value set there also meets)
                    lt = reach[q][0]
                    if base_lt is not None and lt is not None and base_lt.factor != 0:
                        lt = LinearTransformation(lt.factor / base_lt.factor,
                                                  lt.offset - lt.factor / base_lt.factor * base_lt.offset)
                    targets.append((q[1], q[2], lt))
                aliases[f"{alias[1]}.{alias[2]}" if alias[1] else alias[2]] = targets
    for p, kind in kinds.items():  # a parameter connector connected to nothing: a value bound to it sets nothing
        if p[0] == "S" and kind == "parameter":
            aliases.setdefault(f"{p[1]}.{p[2]}" if p[1] else p[2], [])
    out = System(name=system.name, components=components, connectors=list(system.connectors), connections=flat,
                 parameter_bindings=_deepest_first(system) + list(system.parameter_bindings),
                 description=system.description, annotations=list(system.annotations))
    out.aliases = aliases
    return out


def _deepest_first(system: System, path: str = "") -> List[ParameterBinding]:
    """The nested systems' bindings, prefixed with their paths, deepest level first."""
    levels: Dict[int, List[ParameterBinding]] = {}

    def walk(sys: System, p: str, depth: int):
        for sub in sys.systems:
            walk(sub, p + sub.name + ".", depth + 1)
        if depth:
            levels.setdefault(depth, []).extend(dataclasses.replace(b, prefix=p + b.prefix)
                                                for b in sys.parameter_bindings)

    walk(system, path, 0)
    return [b for d in sorted(levels, reverse=True) for b in levels[d]]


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


# --------------------------------------------------------------------------- writing
def _fmt_real(v: float) -> str:
    if math.isnan(v):
        return "NaN"
    if math.isinf(v):
        return "INF" if v > 0 else "-INF"
    return repr(float(v))


def _fmt_value(type_: str, v: Any) -> str:
    if type_ == "Real":
        return _fmt_real(v)
    if type_ == "Integer":
        return str(int(v))
    if type_ == "Boolean":
        return "true" if v else "false"
    return str(v)


def _set_opt(el: etree._Element, attr: str, value) -> None:
    if value is not None:
        el.set(attr, value if isinstance(value, str) else _fmt_real(value))


def _write_annotations(parent: etree._Element, prefix: str, annotations: Sequence[Annotation]) -> None:
    if not annotations:
        return
    ae = etree.SubElement(parent, _q(prefix, "Annotations"))
    for a in annotations:
        content = etree.fromstring(a.xml) if a.xml else None
        # declare the content's namespaces on the ssc:Annotation element itself: libcosim's
        # parser does not read an xmlns declaration on the element that uses it
        nsmap = {k: v for k, v in (content.nsmap.items() if content is not None else ()) if k}
        e = etree.SubElement(ae, _q("ssc", "Annotation"), type=a.type, nsmap=nsmap)
        if content is not None:
            e.append(content)


def _write_units(parent: etree._Element, prefix: str, units: Sequence[Unit]) -> None:
    if not units:
        return
    ue = etree.SubElement(parent, _q(prefix, "Units"))
    for u in units:
        e = etree.SubElement(ue, _q("ssc", "Unit"), name=u.name)
        bu = etree.SubElement(e, _q("ssc", "BaseUnit"))
        for b in _BASE_UNITS:
            if getattr(u, b):
                bu.set(b, str(getattr(u, b)))
        if u.factor != 1.0:
            bu.set("factor", _fmt_real(u.factor))
        if u.offset != 0.0:
            bu.set("offset", _fmt_real(u.offset))


def _parameter_set_element(ps: ParameterSet) -> etree._Element:
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={"ssv": NS["ssv"], "ssc": NS["ssc"]})
    root.set("version", ps.version or "1.0")
    root.set("name", ps.name)
    _set_opt(root, "description", ps.description)
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    for p in ps.parameters:
        pe = etree.SubElement(params, _q("ssv", "Parameter"), name=p.name)
        _set_opt(pe, "description", p.description)
        ve = etree.SubElement(pe, _q("ssv", p.type), value=_fmt_value(p.type, p.value))
        if p.type == "Real" and p.unit:
            ve.set("unit", p.unit)
    _write_units(root, "ssv", ps.units)
    _write_annotations(root, "ssv", ps.annotations)
    return root


def ssv_to_bytes(parameter_set: ParameterSet) -> bytes:
    """Serialise a parameter set as ``.ssv`` XML (UTF-8, with declaration)."""
    return etree.tostring(_parameter_set_element(parameter_set), xml_declaration=True, encoding="UTF-8",
                          pretty_print=True)


def write_ssv(parameter_set: ParameterSet, path: Union[str, os.PathLike]) -> Path:
    """Write a parameter set to a ``.ssv`` file; returns the path."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(ssv_to_bytes(parameter_set))
    return p


def _write_connectors(parent: etree._Element, connectors: Sequence[Connector]) -> None:
    if not connectors:
        return
    ce = etree.SubElement(parent, _q("ssd", "Connectors"))
    for c in connectors:
        e = etree.SubElement(ce, _q("ssd", "Connector"), name=c.name, kind=c.kind)
        _set_opt(e, "description", c.description)
        if c.type:
            te = etree.SubElement(e, _q("ssc", c.type))
            if c.type == "Real" and c.unit:
                te.set("unit", c.unit)
            if c.type == "Enumeration":
                te.set("name", c.enumeration or "")
        _write_annotations(e, "ssd", c.annotations)


def _write_bindings(parent: etree._Element, bindings: Sequence[ParameterBinding]) -> None:
    if not bindings:
        return
    be = etree.SubElement(parent, _q("ssd", "ParameterBindings"))
    for b in bindings:
        e = etree.SubElement(be, _q("ssd", "ParameterBinding"))
        _set_opt(e, "description", b.description)
        if b.type != PARAMETER_SET_MIME_TYPE:
            e.set("type", b.type)
        if b.source is not None:
            e.set("source", b.source)
            if b.source_base != "SSD":
                e.set("sourceBase", b.source_base)
        if b.prefix:
            e.set("prefix", b.prefix)
        if b.source is None and b.parameter_set is not None:
            pv = etree.SubElement(e, _q("ssd", "ParameterValues"))
            pv.append(_parameter_set_element(b.parameter_set))
        _write_annotations(e, "ssd", b.annotations)


def _system_element(parent: etree._Element, s: System) -> etree._Element:
    """Write one ``ssd:System`` (its nested systems inside its Elements)."""
    se = etree.SubElement(parent, _q("ssd", "System"), name=s.name)
    _set_opt(se, "description", s.description)
    _write_connectors(se, s.connectors)
    _write_bindings(se, s.parameter_bindings)
    if s.components or s.systems:
        ee = etree.SubElement(se, _q("ssd", "Elements"))
        for sub in s.systems:
            _system_element(ee, sub)
        for c in s.components:
            ce = etree.SubElement(ee, _q("ssd", "Component"), name=c.name)
            if c.type != FMU_MIME_TYPE:
                ce.set("type", c.type)
            ce.set("source", c.source)
            if c.implementation != "any":
                ce.set("implementation", c.implementation)
            _set_opt(ce, "description", c.description)
            _write_connectors(ce, c.connectors)
            _write_bindings(ce, c.parameter_bindings)
            _write_annotations(ce, "ssd", c.annotations)
    if s.connections:
        cse = etree.SubElement(se, _q("ssd", "Connections"))
        for c in s.connections:
            e = etree.SubElement(cse, _q("ssd", "Connection"))
            _set_opt(e, "description", c.description)
            if c.start_element is not None:
                e.set("startElement", c.start_element)
            e.set("startConnector", c.start_connector)
            if c.end_element is not None:
                e.set("endElement", c.end_element)
            e.set("endConnector", c.end_connector)
            if c.suppress_unit_conversion:
                e.set("suppressUnitConversion", "true")
            if c.transformation is not None:
                etree.SubElement(e, _q("ssc", "LinearTransformation"),
                                 factor=_fmt_real(c.transformation.factor), offset=_fmt_real(c.transformation.offset))
            _write_annotations(e, "ssd", c.annotations)
    _write_annotations(se, "ssd", s.annotations)
    return se


def _structure_element(structure: SystemStructure) -> etree._Element:
    root = etree.Element(_q("ssd", "SystemStructureDescription"),
                         nsmap={"ssd": NS["ssd"], "ssc": NS["ssc"], "ssv": NS["ssv"]})
    root.set("version", structure.version or "1.0")
    root.set("name", structure.name)
    _set_opt(root, "description", structure.description)
    _set_opt(root, "generationTool", structure.generation_tool)
    _system_element(root, structure.nested_system or structure.system)
    _write_units(root, "ssd", structure.units)
    de = structure.default_experiment
    if de is not None:
        dee = etree.SubElement(root, _q("ssd", "DefaultExperiment"))
        _set_opt(dee, "startTime", de.start_time)
        _set_opt(dee, "stopTime", de.stop_time)
        _write_annotations(dee, "ssd", de.annotations)
    _write_annotations(root, "ssd", structure.annotations)
    return root


def ssd_to_bytes(structure: SystemStructure) -> bytes:
    """Serialise a system structure as ``.ssd`` XML (UTF-8, with declaration)."""
    return etree.tostring(_structure_element(structure), xml_declaration=True, encoding="UTF-8", pretty_print=True)


def write_ssd(structure: SystemStructure, path: Union[str, os.PathLike]) -> Path:
    """Write a system structure to an ``.ssd`` file; returns the path.

    Parameter sets of bindings with a ``source`` are *not* written here (they are
    separate files: use :func:`write_ssv`); inline sets are written inline.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_bytes(ssd_to_bytes(structure))
    return p


def master_annotation(step_size: Optional[float] = None, scheme: Optional[str] = None,
                      order: Optional[Sequence[str]] = None,
                      out_of_process: Optional[Mapping[str, Optional[float]]] = None) -> Annotation:
    """Our ``org.stewart-cosim`` annotation holding step size, scheme, order and out-of-process components."""
    el = etree.Element(f"{{{COSIM_NS}}}MasterAlgorithm", nsmap={"sc": COSIM_NS})
    if step_size is not None:
        el.set("stepSize", _fmt_real(step_size))
    if scheme is not None:
        el.set("scheme", scheme)
    for name in order or ():
        etree.SubElement(el, f"{{{COSIM_NS}}}Step", component=name)
    for name, timeout in (out_of_process or {}).items():
        o = etree.SubElement(el, f"{{{COSIM_NS}}}OutOfProcess", component=name)
        if timeout is not None:
            o.set("timeout", _fmt_real(timeout))
    return Annotation(type=COSIM_ANNOTATION_TYPE, xml=etree.tostring(el, encoding="unicode"))


def step_size_annotations(step_size: float, scheme: Optional[str] = None,
                          order: Optional[Sequence[str]] = None) -> Dict[str, List[Annotation]]:
    """Annotations carrying the step size for this master, libcosim/OSP and OMSimulator.

    Returns
    -------
    dict
        ``{"default_experiment": [ours, OSP], "system": [OMSimulator]}``: put the
        first into :attr:`DefaultExperiment.annotations`, the second into
        :attr:`System.annotations` (where each tool looks for them).
    """
    osp = etree.Element(f"{{{OSP_NS}}}Algorithm", nsmap={"osp": OSP_NS})
    etree.SubElement(osp, f"{{{OSP_NS}}}FixedStepAlgorithm", baseStepSize=_fmt_real(step_size))
    oms = etree.Element(f"{{{OMS_NS}}}Annotations", nsmap={"oms": OMS_NS})
    si = etree.SubElement(oms, f"{{{OMS_NS}}}SimulationInformation")
    etree.SubElement(si, f"{{{OMS_NS}}}FixedStepMaster", description="oms-ma", stepSize=_fmt_real(step_size))
    return {
        "default_experiment": [master_annotation(step_size, scheme, order),
                               Annotation(OSP_ANNOTATION_TYPE, etree.tostring(osp, encoding="unicode"))],
        "system": [Annotation(OMS_ANNOTATION_TYPE, etree.tostring(oms, encoding="unicode"))],
    }


# --------------------------------------------------------------------------- packing
def pack_ssp(output: Union[str, os.PathLike], folder: Optional[Union[str, os.PathLike]] = None,
             files: Optional[Mapping[str, Union[str, os.PathLike, bytes]]] = None) -> Path:
    """Pack an SSP archive by the SSP packaging rules.

    ``SystemStructure.ssd`` (and any variant ``.ssd``) sit at the archive root;
    FMUs and parameter sets go under ``resources/``; member names are relative,
    forward-slashed and may not leave the archive.

    Parameters
    ----------
    output : path
        The ``.ssp`` file to write (its folder is created).
    folder : path, optional
        An unpacked SSP folder; all of its files are packed at their relative paths.
    files : mapping, optional
        Further members, ``{"resources/plant.fmu": path_or_bytes}``; they override
        files of ``folder`` with the same name.

    Returns
    -------
    pathlib.Path
        The archive.

    Raises
    ------
    SSPError
        If there is no ``SystemStructure.ssd`` at the root, or a component source or
        a binding source of any SSD is missing from the archive.
    """
    members: Dict[str, Union[Path, bytes]] = {}
    if folder is not None:
        folder = Path(folder)
        for f in sorted(folder.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts:
                members[f.relative_to(folder).as_posix()] = f
    for name, src in (files or {}).items():
        members[_normalize_member(name)] = src if isinstance(src, (bytes, bytearray)) else Path(src)
    if DEFAULT_SSD not in members:
        raise SSPError(f"an SSP must hold {DEFAULT_SSD} at its root", file=str(output))
    problems = []
    for name, src in members.items():
        if name.endswith(".ssd") and "/" not in name:
            data = src if isinstance(src, (bytes, bytearray)) else Path(src).read_bytes()
            s = _structure_from_element(_parse_xml(data, name), name, None)
            for needed, what in _referenced_members(s):
                if needed is None:
                    problems.append(f"{name}: {what}")
                elif needed not in members:
                    problems.append(f"{name}: {what} {needed!r} is not in the archive")
    if problems:
        raise SSPError("; ".join(problems), file=str(output))
    out = Path(output)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        # the SSDs first, then everything else in sorted order (reproducible archives)
        for name in sorted(members, key=lambda n: (not (n.endswith(".ssd") and "/" not in n), n)):
            src = members[name]
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, src if isinstance(src, (bytes, bytearray)) else Path(src).read_bytes())
    os.replace(tmp, out)
    return out


def _referenced_members(structure: SystemStructure) -> List[Tuple[Optional[str], str]]:
    """``(member, what refers to it)`` for every file the SSD names; ``member`` is ``None`` when the
    reference cannot name a member (it points outside the package), and ``what`` then says why."""
    refs: List[Tuple[Optional[str], str]] = []

    def add(resolve, what):
        try:
            refs.append((resolve(), what))
        except SSPError as e:
            refs.append((None, f"{what}: {e}"))

    for c in structure.system.components:
        add(lambda: _normalize_member(c.source), f"source of component {c.name!r}")
        for b in c.parameter_bindings:
            if b.source is not None:
                add(lambda: _binding_member(b, c.source), f"parameter set of component {c.name!r}")
            if b.mapping is not None and b.mapping.source is not None:
                refs.append((b.mapping.source, f"parameter mapping of component {c.name!r}"))
    for b in structure.system.parameter_bindings:
        if b.source is not None:
            add(lambda: _binding_member(b, None), "system parameter set")
        if b.mapping is not None and b.mapping.source is not None:
            refs.append((b.mapping.source, "system parameter mapping"))
    return refs


# --------------------------------------------------------------------------- validation
def _schema_dir() -> Path:
    import fmpy

    return Path(fmpy.__file__).parent / "ssp" / "schema"


@lru_cache(maxsize=None)
def _schema(name: str) -> etree.XMLSchema:
    return etree.XMLSchema(etree.parse(str(_schema_dir() / name)))


def _readable(message: str) -> str:
    for p, uri in NS.items():
        message = message.replace("{" + uri + "}", p + ":")
    return message


#: the elements whose ``version`` attribute names the SSP version of their document
_VERSIONED = ("SystemStructureDescription", "ParameterSet", "ParameterMapping", "SignalDictionary")


def ssp2_as_ssp1(root: etree._Element) -> etree._Element:
    """A copy of ``root`` with ``version="2.x"`` read as ``"1.0"``, or ``root`` itself.

    SSP 2.0 documents as tools write them today (OMSimulator: ``version="2.0"`` on the
    SSD and on its parameter sets) keep the SSP 1.0 namespaces and elements; only the
    version attribute fails the 1.0 schemas' pattern. So they are checked against those
    schemas with it read as 1.0; anything else that is not SSP 1.0 is still reported.
    """
    hits = [e for e in root.iter() if isinstance(e.tag, str) and etree.QName(e).localname in _VERSIONED
            and (e.get("version") or "").startswith("2.")]
    if not hits:
        return root
    copy_ = copy.deepcopy(root)
    for e in copy_.iter():
        if isinstance(e.tag, str) and etree.QName(e).localname in _VERSIONED and (e.get("version") or "").startswith("2."):
            e.set("version", "1.0")
    return copy_


def _validate(data: Union[bytes, etree._Element], schema_name: str, origin: str) -> List[str]:
    if isinstance(data, (bytes, bytearray)):
        try:
            root = etree.fromstring(bytes(data))
        except etree.XMLSyntaxError as e:
            return [f"{origin}, line {e.lineno}: not well-formed XML: {e.msg}"]
    else:
        root = data
    root = ssp2_as_ssp1(root)
    schema = _schema(schema_name)
    if schema.validate(root):
        return []
    return [f"{origin}, line {e.line}: {_readable(e.message)}" for e in schema.error_log]


def validate_ssd(source: Union[str, os.PathLike, bytes], origin: Optional[str] = None) -> List[str]:
    """Validate an ``.ssd`` against ``SystemStructureDescription.xsd`` (SSP 1.0).

    Inline ``ssv:ParameterSet`` elements (which the SSD schema skips, ``lax``) are
    validated against ``SystemStructureParameterValues.xsd`` too.

    Parameters
    ----------
    source : path or bytes
        The file or its content.
    origin : str, optional
        Name used in the messages.

    Returns
    -------
    list of str
        Readable problems (``"file, line N: ..."``); empty if valid.
    """
    if isinstance(source, (bytes, bytearray)):
        data, origin = bytes(source), origin or "<ssd>"
    else:
        data, origin = Path(source).read_bytes(), origin or str(source)
    problems = _validate(data, "SystemStructureDescription.xsd", origin)
    try:
        root = etree.fromstring(data)
    except etree.XMLSyntaxError:
        return problems
    for ps in root.iter(_q("ssv", "ParameterSet")):
        problems += _validate(ps, "SystemStructureParameterValues.xsd", f"{origin} (inline parameter set)")
    return problems


def validate_ssv(source: Union[str, os.PathLike, bytes], origin: Optional[str] = None) -> List[str]:
    """Validate an ``.ssv`` against ``SystemStructureParameterValues.xsd``; returns problems."""
    if isinstance(source, (bytes, bytearray)):
        data, origin = bytes(source), origin or "<ssv>"
    else:
        data, origin = Path(source).read_bytes(), origin or str(source)
    return _validate(data, "SystemStructureParameterValues.xsd", origin)


def validate_ssp(path: Union[str, os.PathLike]) -> List[str]:
    """Validate a whole package: every root ``.ssd`` and ``.ssv`` against the XSDs, plus references.

    Beyond the schemas it checks that component and binding sources exist in the
    package and that connections name existing elements and declared connectors.

    Parameters
    ----------
    path : path
        ``.ssp`` archive, SSP folder or ``.ssd`` file.

    Returns
    -------
    list of str
        Readable problems; empty if the package is valid.
    """
    package = SSPPackage(path)
    problems: List[str] = []
    members = package.members()
    ssds = [m for m in members if m.endswith(".ssd") and "/" not in m]
    if package.ssd_name not in ssds:
        problems.append(f"{package.describe(package.ssd_name)}: missing (an SSP needs {DEFAULT_SSD} at its root)")
    outside = []
    for m in members:
        try:
            _normalize_member(m)
        except SSPError as e:
            outside.append(m)
            problems.append(f"{package.describe(m)}: {e}")
    members = [m for m in members if m not in outside]
    ssds = [m for m in ssds if m not in outside]
    for m in ssds:
        data = package.read_bytes(m)
        problems += validate_ssd(data, package.describe(m))
        try:
            structure = _structure_from_element(_parse_xml(data, package.describe(m)), package.describe(m), None)
        except SSPError as e:
            problems.append(str(e))
            continue
        for needed, what in _referenced_members(structure):
            if needed is None:
                problems.append(f"{package.describe(m)}: {what}")
            elif not package.exists(needed):
                problems.append(f"{package.describe(m)}: {what} {needed!r} is not in the package")
        problems += [f"{package.describe(m)}: {p}" for p in _check_connection_references(structure)]
    for m in members:
        if m.endswith(".ssv"):
            problems += validate_ssv(package.read_bytes(m), package.describe(m))
    return problems


def _check_connection_references(structure: SystemStructure) -> List[str]:
    s = structure.system
    problems = []
    for c in s.connections:
        for elem, conn in ((c.start_element, c.start_connector), (c.end_element, c.end_connector)):
            if elem is None:
                if s.connector(conn) is None:
                    problems.append(f"connection {c.start} -> {c.end}: the system has no connector {conn!r}")
                continue
            comp = s.component(elem)
            if comp is None:
                problems.append(f"connection {c.start} -> {c.end}: no element named {elem!r}")
            elif comp.connector(conn) is None:
                problems.append(f"connection {c.start} -> {c.end}: component {elem!r} declares no connector {conn!r}")
    return problems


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
    level's. A binding's ``prefix`` is prepended to each name of its set.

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
            if name in aliases:  # a nested system's parameter connector: the parameters it feeds
                for comp, var, lt in aliases[name]:
                    value = p.value
                    if lt is not None and p.type == "Real":
                        value = lt.factor * float(value) + lt.offset
                    out.append(ParameterAssignment(comp, var, p.type, value, p.unit,
                                                   f"{ps.origin or structure.origin}: {what}, through {name}",
                                                   unit_definition=unit_of(ps, p)))
                continue
            comp, var = split_hierarchical_name(name, names)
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
    SSPError
        If none matches (the message lists the sets the package holds), or several do.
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
        raise SSPError(f"no parameter set named {name!r}; the package holds: {sorted(filter(None, available))}",
                       file=str(package.path))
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
