"""The default system: the SSP in ``ssp/`` packed with freshly built FMUs.

``ssp/`` holds the system description and parameter sets (the source of truth a
user edits); the FMUs are build products. :func:`default_ssp` builds the FMUs when
their sources changed and packs ``build/StewartIsolation.ssp``: ``SystemStructure.ssd``
at the root, FMUs and parameter sets under ``resources/``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Dict

from .build import SOURCE_ROOT, build_all
from .ssp import pack_ssp, read_ssd

__all__ = ["SSP_SOURCE", "DEFAULT_BUILD", "default_ssp", "pack_folder"]

#: the default system's SSP folder in the source tree
SSP_SOURCE = SOURCE_ROOT / "ssp"
#: where built files go by default
DEFAULT_BUILD = Path("build")
PACKAGE_NAME = "StewartIsolation.ssp"


def pack_folder(folder: Path, out: Path, fmus: Dict[str, Path]) -> Path:
    """Pack the ``.ssd``/``.ssv`` files of ``folder`` and the FMUs its components name.

    ``fmus`` maps model identifiers (``StewartPlatform``) to built FMU files; a
    component whose ``source`` is ``resources/<identifier>.fmu`` gets that file.
    """
    folder = Path(folder)
    files = {p.relative_to(folder).as_posix(): p for p in folder.rglob("*") if p.suffix in (".ssd", ".ssv")}
    structure = read_ssd(folder)
    for comp in structure.system.components:
        member = comp.source
        if (folder / member).exists():
            files[member] = folder / member
            continue
        ident = Path(member).stem
        if ident in fmus:
            files[member] = fmus[ident]
    return pack_ssp(out, files=files)


def default_ssp(build_dir: Path | str = DEFAULT_BUILD, force: bool = False) -> Path:
    """Build the FMUs (if their sources changed) and pack the default system; return the ``.ssp``."""
    build_dir = Path(build_dir)
    fmus = build_all(build_dir, force=force)
    return pack_folder(SSP_SOURCE, build_dir / PACKAGE_NAME, fmus)
