"""Reading helpers shared by the SSD, SSV and SSM readers: typed attributes, names, units, annotations, values."""
from __future__ import annotations

import math
from typing import Optional

from lxml import etree

from cosim.errors import SSPError
from cosim.ssp.names import NS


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
