"""Packaging hook: the wheel carries the data tree the package needs at run time.

Everything else is configured in ``pyproject.toml``. ``stewart-cosim`` builds its
FMUs from the sources in ``fmus/``, packs the default system from ``ssp/`` and
compares with the references in ``tests/data/reference/``; a clone finds them at
the repository root (:mod:`stewart_cosim.tree`). For an installed wheel, :class:`BuildPyWithTree`
copies these folders, with everything under them (``__pycache__`` and ``*.pyc``
excepted), into the built package as ``stewart_cosim/_tree/``. ``MANIFEST.in`` grafts the same
folders into the sdist, so a wheel built from the sdist has them too. Editable
installs copy nothing: they read the clone itself.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterator, List, Tuple

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.errors import FileError

HERE = Path(__file__).resolve().parent
#: folders of the source tree copied into the wheel, relative to the project root
TREE = ("fmus", "ssp", "tests/data/reference")
#: where they go inside the built ``stewart_cosim`` package (``stewart_cosim.tree.PACKAGED_TREE``)
PACKAGED_TREE = Path("stewart_cosim") / "_tree"


def tree_files(root: Path = HERE) -> Iterator[Tuple[Path, Path]]:
    """Every file of :data:`TREE` under ``root`` as ``(source, path relative to root)``, sorted.

    Raises
    ------
    setuptools.errors.FileError
        If a folder of :data:`TREE` is missing (an sdist made without ``MANIFEST.in``).
    """
    for folder in TREE:
        top = root / folder
        if not top.is_dir():
            raise FileError(f"{top} does not exist: the wheel needs {', '.join(TREE)} from the source tree "
                            "(build from a clone, or from an sdist whose MANIFEST.in grafts them)")
        for f in sorted(top.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
                yield f, f.relative_to(root)


class BuildPyWithTree(build_py):
    """``build_py`` that also copies :data:`TREE` into ``build_lib/stewart_cosim/_tree`` (not for editable installs)."""

    def run(self) -> None:
        super().run()
        if self.editable_mode:
            return
        for src, rel in tree_files():
            dst = Path(self.build_lib) / PACKAGED_TREE / rel
            self.mkpath(str(dst.parent))
            self.copy_file(str(src), str(dst))

    def get_outputs(self, include_bytecode: bool = True) -> List[str]:
        outputs = super().get_outputs(include_bytecode)
        if self.editable_mode:
            return outputs
        return outputs + [str(Path(self.build_lib) / PACKAGED_TREE / rel) for _, rel in tree_files()]


setup(cmdclass={"build_py": BuildPyWithTree})
