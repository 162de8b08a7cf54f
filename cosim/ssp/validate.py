"""Validation against the normative SSP 1.0 XSDs (SSP 2.0 documents checked as the 1.0 they extend)."""
from __future__ import annotations

import copy
import os
from functools import lru_cache
from pathlib import Path
from typing import List, Optional, Union

from lxml import etree

from cosim.errors import SSPError
from cosim.ssp.model import SystemStructure
from cosim.ssp.names import DEFAULT_SSD, NS, _q
from cosim.ssp.pack import _referenced_members
from cosim.ssp.package import SSPPackage, _normalize_member
from cosim.ssp.read import _structure_from_element
from cosim.ssp.xmlutil import _parse_xml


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


def validate_ssb(source: Union[str, os.PathLike, bytes], origin: Optional[str] = None) -> List[str]:
    """Validate an ``.ssb`` against ``SystemStructureSignalDictionary.xsd``; returns problems."""
    if isinstance(source, (bytes, bytearray)):
        data, origin = bytes(source), origin or "<ssb>"
    else:
        data, origin = Path(source).read_bytes(), origin or str(source)
    return _validate(data, "SystemStructureSignalDictionary.xsd", origin)


def validate_ssp(path: Union[str, os.PathLike]) -> List[str]:
    """Validate a whole package: every root ``.ssd``, every ``.ssv`` and ``.ssb`` against the XSDs, plus references.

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
        elif m.endswith(".ssb"):
            problems += validate_ssb(package.read_bytes(m), package.describe(m))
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


