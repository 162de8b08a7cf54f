"""Where the project's data tree lives: the FMU sources, the default SSP, the regression references.

The FMUs are built from their sources (``fmus/``), the default system is packed
from ``ssp/`` and ``stewart-cosim regress`` compares with ``tests/data/reference/``.
These files are found under :data:`TREE_ROOT`:

* in a clone, or an editable install of one (``pip install -e .``), it is the
  repository root: the folder above ``stewart_cosim/`` that holds ``pyproject.toml`` and
  ``fmus/INTERFACE.md`` (:data:`FROM_CLONE` is ``True``);
* in an installed wheel, it is ``stewart_cosim/_tree/`` inside the installed package, which
  holds copies of ``fmus/``, ``ssp/`` and ``tests/data/reference/`` made when the
  wheel was built (``setup.py``'s ``build_py``; :data:`FROM_CLONE` is ``False``).

The tree is read-only input: built FMUs, packed SSPs and results go to folders of
the caller's choice (``./stewart-build`` by default), never under :data:`TREE_ROOT`.
"""
from __future__ import annotations

from pathlib import Path
from typing import Tuple

__all__ = ["TREE_ROOT", "FROM_CLONE", "TREE_MARKER", "PACKAGED_TREE", "SourceTreeError", "find_tree"]

#: a file every tree holds (its presence identifies one)
TREE_MARKER = Path("fmus") / "INTERFACE.md"
#: where a wheel keeps its copy of the tree, relative to the ``stewart_cosim`` package folder
PACKAGED_TREE = "_tree"

_PACKAGE_DIR = Path(__file__).resolve().parent


class SourceTreeError(RuntimeError):
    """Neither a clone's tree nor a wheel's copy of it was found; the message names both places."""


def find_tree(package_dir: Path = _PACKAGE_DIR) -> Tuple[Path, bool]:
    """Locate the data tree of the ``stewart_cosim`` package installed at ``package_dir``.

    Parameters
    ----------
    package_dir : pathlib.Path, optional
        The folder of the ``stewart_cosim`` package (default: this module's).

    Returns
    -------
    root : pathlib.Path
        The folder that holds ``fmus/``, ``ssp/`` and ``tests/data/reference/``.
    from_clone : bool
        ``True`` when ``root`` is a repository checkout (the parent of ``package_dir``
        holds ``pyproject.toml`` and ``fmus/INTERFACE.md``), ``False`` for the copy
        a wheel installs as ``package_dir/_tree``.

    Raises
    ------
    SourceTreeError
        If neither exists.
    """
    package_dir = Path(package_dir)
    clone = package_dir.parent
    if (clone / "pyproject.toml").is_file() and (clone / TREE_MARKER).is_file():
        return clone, True
    packaged = package_dir / PACKAGED_TREE
    if (packaged / TREE_MARKER).is_file():
        return packaged, False
    raise SourceTreeError(
        f"stewart-cosim's data tree (fmus/, ssp/, tests/data/reference/) was not found: neither a clone at "
        f"{clone} (pyproject.toml and {TREE_MARKER.as_posix()}) nor the installed copy at "
        f"{packaged} ({TREE_MARKER.as_posix()}). Reinstall the package from a wheel or sdist built with its "
        "setup.py (`pip install stewart-cosim`, `pip install .`), or install a clone with `pip install -e .`."
    )


_root, _from_clone = find_tree()
#: the folder that holds ``fmus/``, ``ssp/`` and ``tests/data/reference/`` (found once, at import)
TREE_ROOT: Path = _root
#: ``True`` in a clone or an editable install, ``False`` in an installed wheel
FROM_CLONE: bool = _from_clone
