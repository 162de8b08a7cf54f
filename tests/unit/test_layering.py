"""The layers hold: the master (``cosim``) knows FMI and SSP and nothing of the platform.

``ARCHITECTURE.md`` draws the layers. Inside ``cosim`` each package may import only
the packages below it (``errors`` < ``ssp`` < ``fmi`` < ``master`` < ``analysis``);
nothing under ``cosim`` imports the application (``stewart_cosim``) or the
platform's packages under ``fmus/``; those packages import neither ``cosim`` nor
the application. Imports are read from the source (every ``import`` statement,
at module level or inside a function), so a lazy import is caught as well.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: the packages of the platform itself (physics, control, excitation, the slaves' kit)
PLATFORM = ("stewart_model", "stewart_ladrc", "stewart_excitation", "stewart_slavekit")
APPLICATION = ("stewart_cosim",)
#: cosim's layers, lowest first
LAYERS = ("cosim.errors", "cosim.ssp", "cosim.fmi", "cosim.master", "cosim.analysis")


def _module_name(path: Path, root: Path = ROOT) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _imports(path: Path, root: Path = ROOT):
    """``(line, module)`` of every import in ``path``, relative ones resolved."""
    tree = ast.parse(path.read_text(), str(path))
    me = _module_name(path, root)
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield node.lineno, a.name
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[:len(package.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            yield node.lineno, mod
            for a in node.names:  # from cosim import master: the module cosim.master
                yield node.lineno, f"{mod}.{a.name}"


def _top(name: str) -> str:
    return name.split(".")[0]


def _layer(name: str):
    for i, layer in enumerate(LAYERS):
        if name == layer or name.startswith(layer + "."):
            return i
    return None


def _cosim_files():
    return sorted((ROOT / "cosim").rglob("*.py"))


def _platform_files():
    return sorted(p for p in (ROOT / "fmus").rglob("*.py"))


def test_nothing_under_cosim_imports_the_application_or_the_platform():
    bad = [f"{p.relative_to(ROOT)}:{line}: imports {mod}" for p in _cosim_files() for line, mod in _imports(p)
           if _top(mod) in PLATFORM + APPLICATION]
    assert bad == [], "\n".join(bad)


def test_each_cosim_package_imports_only_the_layers_below_it():
    bad = []
    for p in _cosim_files():
        mine = _layer(_module_name(p))
        if mine is None:  # cosim/__init__.py and cosim/_moved.py stand above the layers
            continue
        for line, mod in _imports(p):
            theirs = _layer(mod)
            if theirs is not None and theirs > mine:
                bad.append(f"{p.relative_to(ROOT)}:{line}: {LAYERS[mine]} imports {mod} ({LAYERS[theirs]})")
    assert bad == [], "\n".join(bad)


def test_the_platform_packages_import_neither_the_master_nor_the_application():
    bad = [f"{p.relative_to(ROOT)}:{line}: imports {mod}" for p in _platform_files() for line, mod in _imports(p)
           if _top(mod) in ("cosim",) + APPLICATION]
    assert bad == [], "\n".join(bad)


def test_importing_every_cosim_module_loads_nothing_of_the_application():
    """At run time too: every module of ``cosim`` imported, then neither the application
    nor the platform's packages are in ``sys.modules``."""
    modules = [_module_name(p) for p in _cosim_files()]
    code = ("import importlib, sys\n"
            f"for m in {modules!r}:\n    importlib.import_module(m)\n"
            f"print(sorted(n for n in sys.modules if n.split('.')[0] in {PLATFORM + APPLICATION!r}))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("old, new", [("cosim.build", "stewart_cosim.build"), ("cosim.system", "stewart_cosim.system"),
                                      ("cosim.recording", "cosim.master.recording"),
                                      ("cosim.experiments.reproduce", "stewart_cosim.experiments.reproduce")])
def test_an_old_module_name_is_the_new_module_with_a_deprecation_warning(old, new):
    code = ("import importlib, warnings\n"
            "with warnings.catch_warnings(record=True) as w:\n"
            "    warnings.simplefilter('always')\n"
            f"    old = importlib.import_module({old!r})\n"
            f"new = importlib.import_module({new!r})\n"
            "print(old is new, [str(x.message) for x in w if x.category is DeprecationWarning])\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("True ")
    assert f"{old} moved to {new}" in out.stdout


def test_the_walker_sees_lazy_and_relative_imports(tmp_path):
    """A control: imports inside a function, relative ones and ``from package import module``
    are all seen, so the tests above can fail."""
    pkg = tmp_path / "cosim" / "fmi"
    pkg.mkdir(parents=True)
    probe = pkg / "probe.py"
    probe.write_text("def f():\n    from stewart_cosim.build import build_fmu\n"
                     "from ..master import simulation\nfrom . import fmi2\n")
    found = {m for _, m in _imports(probe, tmp_path)}
    assert {"stewart_cosim.build", "cosim.master", "cosim.master.simulation", "cosim.fmi.fmi2"} <= found
    assert _layer("cosim.master.simulation") > _layer(_module_name(probe, tmp_path))
