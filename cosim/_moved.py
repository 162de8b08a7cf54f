"""Old import paths of modules and names that moved in 0.3, kept for one release with a DeprecationWarning.

In 0.3 the flat ``cosim`` package was split: the general master into
``cosim.ssp``, ``cosim.fmi``, ``cosim.master`` and ``cosim.analysis``, and this
project's own FMU building, default system, experiments and CLI into the
application package ``stewart_cosim`` (``ARCHITECTURE.md``). ``import cosim.build``
and the like keep working until 0.4: the old name becomes an alias of the module
at its new place, and a DeprecationWarning names that place.

This table is the one place in ``cosim`` that names the application: the aliases
import it only when an old name is used, never on ``import cosim``
(``tests/unit/test_layering.py`` holds both).
"""
from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

__all__ = ["MOVED_MODULES", "MOVED_NAMES", "install"]

#: old module -> new module (a module under an old package moves with it)
MOVED_MODULES = {
    "cosim.instance": "cosim.fmi.fmi2",
    "cosim.model_exchange": "cosim.fmi.fmi2_me",
    "cosim.fmi3": "cosim.fmi.fmi3",
    "cosim.model_exchange3": "cosim.fmi.fmi3_me",
    "cosim.components": "cosim.fmi.components",
    "cosim.proxy": "cosim.fmi.proxy",
    "cosim.native": "cosim.fmi.compile",
    "cosim.coupling": "cosim.master.coupling",
    "cosim.parameters": "cosim.master.parameters",
    "cosim.recording": "cosim.master.recording",
    "cosim.kernel": "cosim.master.kernel",
    "cosim.metrics": "cosim.analysis.metrics",
    "cosim.cluster": "cosim.analysis.cluster",
    "cosim.build": "stewart_cosim.build",
    "cosim.native_fmus": "stewart_cosim.native_fmus",
    "cosim.native_fmi3": "stewart_cosim.native_fmi3",
    "cosim.system": "stewart_cosim.system",
    "cosim.tree": "stewart_cosim.tree",
    "cosim.cli": "stewart_cosim.cli",
    "cosim.inspection": "stewart_cosim.inspection",
    "cosim.experiments": "stewart_cosim.experiments",
}

#: (old module, name) -> new module, for names that left a module that stayed
MOVED_NAMES = {
    ("cosim.analysis", "broadband"): "stewart_cosim.broadband",
}


def _new_name(fullname: str):
    parts = fullname.split(".")
    for i in range(len(parts), 1, -1):
        head = ".".join(parts[:i])
        if head in MOVED_MODULES:
            return ".".join([MOVED_MODULES[head]] + parts[i:])
    return None


def _warn(old: str, new: str) -> None:
    warnings.warn(f"{old} moved to {new} in stewart-cosim 0.3; the old name goes in 0.4", DeprecationWarning,
                  stacklevel=3)


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, new: str):
        self.new = new

    def create_module(self, spec):
        _warn(spec.name, self.new)
        return importlib.import_module(self.new)

    def exec_module(self, module) -> None:
        pass


class _AliasFinder(importlib.abc.MetaPathFinder):
    """Finds the old module names and hands out the modules at their new places."""

    def find_spec(self, fullname, path=None, target=None):
        if not fullname.startswith("cosim."):
            return None
        new = _new_name(fullname)
        if new is None:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(new))


def moved_name(module: str, name: str):
    """The value of ``module.name`` for a name in :data:`MOVED_NAMES` (with the warning); AttributeError else."""
    new = MOVED_NAMES.get((module, name))
    if new is None:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    _warn(f"{module}.{name}", f"{new}.{name}")
    return getattr(importlib.import_module(new), name)


def install() -> None:
    """Put the finder of old names on ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _AliasFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _AliasFinder())
