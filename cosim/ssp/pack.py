"""Packing an ``.ssp`` archive by the SSP packaging rules."""
from __future__ import annotations

import hashlib
import os
import zipfile
from pathlib import Path
from typing import Dict, List, Mapping, Optional, Tuple, Union


from cosim.errors import SSPError
from cosim.ssp.model import SystemStructure
from cosim.ssp.names import DEFAULT_SSD
from cosim.ssp.package import _binding_member, _normalize_member
from cosim.ssp.read import _structure_from_element, read_ssd
from cosim.ssp.xmlutil import _parse_xml


# --------------------------------------------------------------------------- packing
#: the archive comment that records what a package was packed from (see :func:`packed_digest`)
_DIGEST_PREFIX = b"packed content sha256 "


def packed_digest(path: Union[str, os.PathLike]) -> Optional[str]:
    """The content digest :func:`pack_ssp` wrote into an archive's comment, or ``None`` (no such
    file, not a zip, or packed by another tool)."""
    try:
        with zipfile.ZipFile(path) as zf:
            comment = zf.comment
    except (OSError, zipfile.BadZipFile):
        return None
    return comment[len(_DIGEST_PREFIX):].decode("ascii") if comment.startswith(_DIGEST_PREFIX) else None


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

    Notes
    -----
    The archive's comment holds a SHA-256 digest of its members' names and contents
    (:func:`packed_digest`). An archive that already holds the same members is left as
    it is: packing the same system again writes nothing (the archive would be the same
    bytes: members in a fixed order with a fixed date).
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
    # the SSDs first, then everything else in sorted order (reproducible archives)
    order = sorted(members, key=lambda n: (not (n.endswith(".ssd") and "/" not in n), n))
    data = {name: (members[name] if isinstance(members[name], (bytes, bytearray)) else Path(members[name]).read_bytes())
            for name in order}
    h = hashlib.sha256()
    for name in order:
        h.update(name.encode() + b"\0" + hashlib.sha256(data[name]).digest())
    digest = h.hexdigest()
    if out.is_file() and packed_digest(out) == digest:
        return out  # packed from the same contents already
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(out.suffix + ".tmp")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in order:
            info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, data[name])
        zf.comment = _DIGEST_PREFIX + digest.encode("ascii")
    os.replace(tmp, out)
    return out


def pack_folder(folder: Path, out: Path, fmus: Dict[str, Path], ssd_name: Optional[str] = None) -> Path:
    """Pack an SSD of ``folder`` as the package's ``SystemStructure.ssd``, the ``.ssv`` files
    and the FMUs its components name.

    ``ssd_name`` picks a variant (``native.ssd``); default ``SystemStructure.ssd``. The
    variant becomes the package's ``SystemStructure.ssd``, so that every tool that opens
    the package (our master, its Dask workers, libcosim, ecos) runs that system. ``fmus``
    maps model identifiers (``StewartPlatform``) to built FMU files; a component whose
    ``source`` is ``resources/<identifier>.fmu`` gets that file.
    """
    folder = Path(folder)
    files = {p.relative_to(folder).as_posix(): p for p in folder.rglob("*") if p.suffix == ".ssv"}
    source = folder / (ssd_name or DEFAULT_SSD)
    files[DEFAULT_SSD] = source
    components = read_ssd(source).system.components
    for comp in components:
        member = comp.source
        if (folder / member).exists():
            files[member] = folder / member
            continue
        ident = Path(member).stem
        if ident in fmus:
            files[member] = fmus[ident]
    return pack_ssp(out, files=files)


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

    def dictionaries(system, path=""):
        for d in system.signal_dictionaries:
            if d.source is not None:
                add(lambda: _normalize_member(d.source), f"signal dictionary {path + d.name!r}")
        for sub in system.systems:
            dictionaries(sub, path + sub.name + ".")

    dictionaries(structure.nested_system or structure.system)
    return refs


