"""The default system: the SSP in ``ssp/`` packed with freshly built FMUs.

``ssp/`` holds the system description and parameter sets (the source of truth a
user edits); the FMUs are build products. :func:`default_ssp` builds the FMUs when
their sources changed and packs ``stewart-build/StewartIsolation.ssp``: ``SystemStructure.ssd``
at the root, FMUs and parameter sets under ``resources/``. :func:`runnable_ssp`
turns whatever a user names (nothing, an ``.ssp``, an SSP folder, an ``.ssd``) into
a package the master can run, packing folders whose FMUs are build products.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Optional, Tuple, Union

from stewart_cosim.build import FMU_SOURCES, build_all
from cosim.errors import SSPError
from cosim.ssp import DEFAULT_SSD, SSPPackage, pack_folder, read_ssd
from cosim.ssp.pack import packed_digest
from stewart_cosim.tree import TREE_ROOT

__all__ = ["SSP_SOURCE", "DEFAULT_BUILD", "PACKAGE_NAME", "RunnableSSP", "default_ssp", "pack_folder",
           "runnable_ssp", "is_buildable_source"]

#: the default system's SSP folder (the clone's ``ssp/``, or the installed package's copy; see :mod:`stewart_cosim.tree`)
SSP_SOURCE = TREE_ROOT / "ssp"
#: where built files go by default
DEFAULT_BUILD = Path("stewart-build")
PACKAGE_NAME = "StewartIsolation.ssp"


def default_ssp(build_dir: Path | str = DEFAULT_BUILD, force: bool = False) -> Path:
    """Build the FMUs (if their sources changed) and pack the default system; return the ``.ssp``."""
    build_dir = Path(build_dir)
    fmus = build_all(build_dir, force=force)
    return pack_folder(SSP_SOURCE, build_dir / PACKAGE_NAME, fmus)


@dataclass(frozen=True)
class RunnableSSP:
    """A package the master can run, and how it was obtained.

    Attributes
    ----------
    path : pathlib.Path
        The ``.ssp`` archive or SSP folder to open.
    ssd_name : str or None
        The SSD to read when it is not ``SystemStructure.ssd``: a variant ``.ssd`` named in a
        folder that holds all its FMUs, used as it is. (A variant that had to be packed is the
        package's ``SystemStructure.ssd``, and this is ``None``.)
    packed_from : pathlib.Path or None
        The folder that was packed with built FMUs into :attr:`path`, if any.
    built : tuple of pathlib.Path
        The built FMUs packed into :attr:`path` (empty when nothing was packed).
    repacked : bool
        Whether :attr:`path` was written now; ``False`` when it was packed already from the same
        contents (the archive records their digest) or nothing was packed.
    """

    path: Path
    ssd_name: Optional[str] = None
    packed_from: Optional[Path] = None
    built: Tuple[Path, ...] = ()
    repacked: bool = False


def _pack(folder: Path, out: Path, fmus, ssd_name: Optional[str] = None) -> Tuple[Path, bool]:
    """:func:`cosim.ssp.pack_folder`, and whether it wrote the archive (it does not when the
    archive holds the same contents already)."""
    before = packed_digest(out)
    out = pack_folder(folder, out, fmus, ssd_name)
    return out, before is None or packed_digest(out) != before


def is_buildable_source(source: str) -> bool:
    """True for a component source ``resources/<ModelIdentifier>.fmu`` naming one of this project's FMUs
    (Python or native)."""
    from stewart_cosim.native_fmus import NATIVE_SOURCES

    p = Path(source)
    return p.parent.as_posix() == "resources" and p.suffix == ".fmu" and (p.stem in FMU_SOURCES
                                                                          or p.stem in NATIVE_SOURCES)


def runnable_ssp(path: Union[str, Path, None] = None, build_dir: Union[str, Path] = DEFAULT_BUILD,
                 force: bool = False, variant: Optional[str] = None) -> RunnableSSP:
    """Resolve what a user names into a package the master can run.

    Parameters
    ----------
    path : path, optional
        ``None``: the default system (built and packed into ``build_dir``). An
        ``.ssp`` archive: used as it is. An SSP folder or an ``.ssd`` file: used as
        it is when every FMU its components name is present; if some are absent and
        each of them is one of this project's FMUs named
        ``resources/<ModelIdentifier>.fmu``, the folder is packed with the FMUs
        built into ``build_dir/fmus`` (:func:`pack_folder`) into
        ``build_dir/<folder name>.ssp`` (the source folder ``ssp/`` gives
        ``build_dir/StewartIsolation.ssp``, as :func:`default_ssp`).
    build_dir : path, optional
        Where FMUs are built and packages written (default ``build``).
    force : bool, optional
        Rebuild the FMUs even if their sources are unchanged.
    variant : str, optional
        One of the package's system structures (``native`` or ``native.ssd``: an ``.ssd``
        at the root of the archive or folder; with no ``path``, of ``ssp/``); default
        ``SystemStructure.ssd``.

    Returns
    -------
    RunnableSSP

    Raises
    ------
    SSPError
        The path does not exist, is not an SSP, or names FMUs that are neither
        present nor buildable here.
    stewart_cosim.build.BuildError
        Building an FMU failed.
    """
    build_dir = Path(build_dir)
    if path is None and variant is None:
        out, repacked = _pack(SSP_SOURCE, build_dir / PACKAGE_NAME, build_all(build_dir, force=force))
        return RunnableSSP(out, None, SSP_SOURCE, tuple(sorted((build_dir / "fmus").glob("*.fmu"))), repacked)
    p = Path(path) if path is not None else SSP_SOURCE
    if not p.exists():
        raise SSPError("no such file or folder; give an .ssp archive, an SSP folder or an .ssd file "
                       "(or nothing, for the default system)", file=str(p))
    if variant is not None:
        if p.is_file() and p.suffix.lower() == ".ssd":
            raise SSPError(f"both an .ssd file and a variant ({variant!r}) are given; give the package (its "
                           "folder or .ssp) with the variant, or the .ssd alone", file=str(p))
        if p.is_file() and p.suffix.lower() == ".fmu":
            raise SSPError("this is an FMU, not an SSP", file=str(p))
        member = SSPPackage(p).variant(variant)
        if p.is_file():  # an archive: open it at that SSD
            return RunnableSSP(p, member if member != DEFAULT_SSD else None)
        p = p / member  # a folder: as its .ssd file
    suffix = p.suffix.lower()
    if p.is_file() and suffix == ".fmu":
        raise SSPError("this is an FMU, not an SSP; `stewart-cosim validate` checks FMUs, `run` needs a "
                       "system (.ssp, SSP folder or .ssd)", file=str(p))
    if p.is_file() and suffix != ".ssd":
        return RunnableSSP(p)  # an archive; SSPPackage refuses what is not a zip
    folder, ssd_name = (p.parent, p.name) if p.is_file() else (p, None)
    if not (folder / (ssd_name or DEFAULT_SSD)).is_file():
        raise SSPError(f"the folder has no {ssd_name or DEFAULT_SSD}; an SSP folder holds it at its root",
                       file=str(folder))
    structure = read_ssd(p)
    missing = [c.source for c in structure.system.components if not (folder / c.source).is_file()]
    if not missing:
        return RunnableSSP(p if p.is_file() else folder, ssd_name if ssd_name != DEFAULT_SSD else None)
    foreign = sorted({m for m in missing if not is_buildable_source(m)})
    if foreign:
        raise SSPError("components name FMUs that are not in the folder and are not built by this project: "
                       + ", ".join(foreign) + "; put them there (paths relative to the folder), or pack "
                       "the folder into an .ssp", file=str(folder))
    fmus = build_all(build_dir, force=force)
    from stewart_cosim.native_fmus import NATIVE_SOURCES, build_native_fmu

    for stem in sorted({Path(m).stem for m in missing} & set(NATIVE_SOURCES)):
        fmus[stem] = build_native_fmu(stem, build_dir / "fmus", force=force)
    base = PACKAGE_NAME[:-4] if folder.resolve() == SSP_SOURCE.resolve() else folder.resolve().name
    variant = Path(ssd_name).stem if ssd_name and ssd_name != DEFAULT_SSD else ""
    name = f"{base}{'_' + variant if variant else ''}.ssp"
    out, repacked = _pack(folder, build_dir / name, fmus, ssd_name)  # the variant is the package's SystemStructure.ssd
    return RunnableSSP(out, None, folder, tuple(fmus[Path(m).stem] for m in sorted(set(missing))), repacked)
