"""Subcommand ``init`` of ``stewart-cosim``: the default system as a folder of one's own.

A clone has ``ssp/`` to edit; a wheel install has it only inside the package
(:data:`stewart_cosim.tree.TREE_ROOT`). ``stewart-cosim init DIR`` writes the system's
structures (``SystemStructure.ssd`` and its variants), their parameter sets and the FMUs
they name into ``DIR``: an SSP folder that any SSP tool opens as it is, and in which the
README's swap (a vendor FMU in ``resources/``, a changed ``source``) is an edit.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import textwrap
from pathlib import Path
from typing import Dict, List, Tuple

__all__ = ["add_parser", "init_folder"]

#: files of ``ssp/`` that generate it and are not part of the system
_NOT_SYSTEM = {"generate.py"}


def init_folder(folder: Path, build_dir: Path, force: bool = False, fmus: bool = True) -> Tuple[List[Path], List[str]]:
    """Write the default system's folder into ``folder``.

    Parameters
    ----------
    folder : pathlib.Path
        Where to write; created if absent. A folder that holds anything is refused unless ``force``.
    build_dir : pathlib.Path
        Where the FMUs are built (``BUILD_DIR/fmus``) before they are copied.
    force : bool
        Write into a non-empty folder (files of the same names are replaced).
    fmus : bool
        Build and copy the FMUs the structures name (``False``: the SSDs and parameter sets only;
        ``stewart-cosim run`` then builds and packs them, as it does for ``ssp/``).

    Returns
    -------
    written : list of pathlib.Path
        The files written.
    notes : list of str
        What was left out and why (a variant whose FMUs need a C compiler that is not there).
    """
    from cosim.errors import SSPError
    from cosim.ssp import read_ssd
    from stewart_cosim.build import FMU_SOURCES, build_all
    from stewart_cosim.system import SSP_SOURCE

    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise SSPError("exists and is not a folder; name a new or an empty folder", file=str(folder))
    if folder.is_dir() and any(folder.iterdir()) and not force:
        raise SSPError("the folder is not empty; name a new or an empty one, or give --force to write into it "
                       "(files of the same names are replaced)", file=str(folder))
    written: List[Path] = []
    for src in sorted(SSP_SOURCE.rglob("*")):
        rel = src.relative_to(SSP_SOURCE)
        if src.is_dir() or rel.name in _NOT_SYSTEM or "__pycache__" in rel.parts or src.suffix == ".fmu":
            continue
        out = folder / rel
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, out)
        written.append(out)
    notes: List[str] = []
    if not fmus:
        return written, notes
    # the FMUs every structure names: the Python ones from one build, the native ones each on its own
    needed: Dict[str, List[str]] = {}
    for ssd in sorted(folder.glob("*.ssd")):
        for comp in read_ssd(ssd).system.components:
            needed.setdefault(comp.source, []).append(ssd.name)
    python_fmus = [n for n in FMU_SOURCES if f"resources/{n}.fmu" in needed]
    built = build_all(build_dir, names=python_fmus) if python_fmus else {}
    from cosim.fmi.compile import CompilerNotFound
    from stewart_cosim.build import BuildError
    from stewart_cosim.native_fmus import NATIVE_SOURCES, build_native_fmu

    for source, users in sorted(needed.items()):
        stem = Path(source).stem
        if stem not in built and stem in NATIVE_SOURCES:
            try:
                built[stem] = build_native_fmu(stem, Path(build_dir) / "fmus")
            except (CompilerNotFound, BuildError) as e:
                notes.append(f"{source} (named by {', '.join(users)}) was not built: {e}; "
                             f"`stewart-cosim run {folder / users[0]}` builds it where a C compiler is found")
                continue
        if stem in built:
            out = folder / source
            out.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(built[stem], out)
            written.append(out)
    return written, notes


def _cmd_init(args) -> int:
    from stewart_cosim.cli import _rel, _say

    written, notes = init_folder(args.folder, Path(args.build_dir), force=args.force, fmus=not args.no_fmus)
    structures = sorted(p.name for p in written if p.suffix == ".ssd" and p.parent == Path(args.folder))
    n_fmus = sum(p.suffix == ".fmu" for p in written)
    _say(f"wrote {_rel(Path(args.folder))}: {len(structures)} system structures ({', '.join(structures)}), "
         f"{sum(p.suffix == '.ssv' for p in written)} parameter sets, {n_fmus} FMUs")
    for note in notes:
        print(f"note: {note}", file=sys.stderr)
    _say(f"  run it:      stewart-cosim run {_rel(Path(args.folder))} --stop-time 1")
    _say(f"  a variant:   stewart-cosim run {_rel(Path(args.folder))} --variant native --stop-time 1")
    _say("  swap an FMU: put it in resources/ and change the component's source in SystemStructure.ssd")
    return 0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Add ``init`` to the ``stewart-cosim`` subcommands."""
    from stewart_cosim.cli import EXIT_CODE_HELP, _Formatter
    from stewart_cosim.system import DEFAULT_BUILD

    p = subparsers.add_parser(
        "init", help="write the default system as an editable SSP folder (SSDs, parameter sets, FMUs)",
        formatter_class=_Formatter,
        description=textwrap.dedent("""\
            Write the default system into FOLDER as an SSP folder of your own: SystemStructure.ssd
            and its variants (native.ssd, vendor_controller.ssd, ...), the parameter sets under
            resources/, and the FMUs they name, built here (BUILD_DIR/fmus) and copied to
            resources/. The folder runs as it is in stewart-cosim and in other SSP tools; swapping
            a component is an edit of its source (see the README's "Swap in a vendor FMU").

            A variant whose FMUs need a C compiler that is not found is noted and left to be built
            when it is run.

            examples:
              stewart-cosim init my_isolator
              stewart-cosim run my_isolator --stop-time 1
              stewart-cosim init my_isolator --no-fmus --force   # the SSDs and sets only"""),
        epilog=EXIT_CODE_HELP)
    p.add_argument("folder", type=Path, metavar="FOLDER", help="the folder to write (new or empty)")
    p.add_argument("--force", action="store_true", help="write into a folder that is not empty")
    p.add_argument("--no-fmus", action="store_true",
                   help="write the SSDs and parameter sets only (run builds the FMUs on first use)")
    p.add_argument("--build-dir", default=str(DEFAULT_BUILD), metavar="DIR",
                   help="where the FMUs are built before they are copied (default: %(default)s)")
    p.set_defaults(func=_cmd_init)
    return p
