"""The package as a user installs it: a wheel in a fresh virtual environment, run in an empty folder.

Once per module: the work tree's files (tracked and untracked, not ignored) are
copied to a temporary folder and ``python -m build`` makes an sdist there and a
wheel from that sdist (so the sdist round trip is checked too); a fresh virtual
environment outside the clone gets the wheel and its dependencies with pip. Then
the same commands run twice, each in an empty folder: with the fresh
environment's ``stewart-cosim`` (the wheel: :data:`stewart_cosim.tree.TREE_ROOT` is the
installed ``stewart_cosim/_tree``) and with this environment's (the editable install:
the repository root)::

    stewart-cosim --version
    stewart-cosim build
    stewart-cosim run --stop-time 0.5 --csv out.csv
    stewart-cosim params --json
    stewart-cosim regress --serial
    stewart-cosim reproduce --points 5 --no-mujoco --no-6x6 --out R

and the results must agree: the CSVs byte for byte, ``params --json`` equal,
``regress`` passing in both, every number of ``R/results.json`` equal (its
provenance and wall times aside). ``regress`` runs in-process (``--serial``, the
shorter way); ``reproduce`` on its default Dask cluster, so the installed package
is also imported by worker processes. Nothing may be written into the installed
package: FMUs, packages and results go to the working folder.

About two minutes on 2 cores: 5 s for the sdist and the wheel, 30 s for the
environment (pip installs the dependencies from its cache or index), 45 s per side
for the commands (one side after the other: at the same time is slower on 2 cores).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tarfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Tuple

import pytest

import cosim

pytestmark = [pytest.mark.packaging, pytest.mark.fmu]

REPO = Path(__file__).resolve().parents[2]
#: the folders the wheel carries as stewart_cosim/_tree (setup.py's TREE)
TREE = ("fmus", "ssp", "tests/data/reference")
#: the commands run on both sides, in this order (name -> arguments)
COMMANDS: Dict[str, List[str]] = {
    "version": ["--version"],
    "build": ["build"],
    "run": ["run", "--stop-time", "0.5", "--csv", "out.csv"],
    "params": ["params", "--json"],
    "regress": ["regress", "--serial"],
    "reproduce": ["reproduce", "--points", "5", "--no-mujoco", "--no-6x6", "--out", "R"],
}
TIMEOUT = 900  # s, per command


def _env(bin_dir: Path | None = None) -> Dict[str, str]:
    """This process's environment without what would leak this virtual environment into another."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    if bin_dir is not None:
        env["PATH"] = os.pathsep.join([str(bin_dir), env.get("PATH", "")])
        env["VIRTUAL_ENV"] = str(bin_dir.parent)
    return env


def _check(cmd: List[str], cwd: Path, env: Dict[str, str] | None = None) -> subprocess.CompletedProcess:
    proc = subprocess.run(cmd, cwd=cwd, env=env or _env(), capture_output=True, text=True, timeout=TIMEOUT)
    assert proc.returncode == 0, f"{' '.join(map(str, cmd))} (in {cwd}) exited {proc.returncode}:\n" \
                                 f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


def _work_tree_files() -> List[str]:
    """The repository's files as a fresh clone plus the work tree's changes would have them."""
    try:
        out = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=REPO,
                             capture_output=True, check=True).stdout
        return sorted(f for f in out.decode().split("\0") if f and (REPO / f).is_file())
    except (OSError, subprocess.CalledProcessError):  # not a git checkout: everything but build products
        skip = {".git", ".venv", "build", "stewart-build", "dist", "results", "__pycache__", ".pytest_cache"}
        return sorted(p.relative_to(REPO).as_posix() for p in REPO.rglob("*")
                      if p.is_file() and not skip & set(p.relative_to(REPO).parts) and p.suffix != ".pyc"
                      and not any(part.endswith(".egg-info") for part in p.parts))


def _tree_files(root: Path) -> List[str]:
    """The files of :data:`TREE` under ``root`` (relative, ``__pycache__`` and ``*.pyc`` excepted)."""
    return sorted(p.relative_to(root).as_posix() for top in TREE for p in (root / top).rglob("*")
                  if p.is_file() and "__pycache__" not in p.parts and p.suffix != ".pyc")


def _snapshot(folders: List[Path]) -> Dict[str, Tuple[int, int]]:
    """Every file under ``folders`` with its size and modification time."""
    return {str(p): (p.stat().st_size, p.stat().st_mtime_ns) for f in folders for p in f.rglob("*") if p.is_file()}


# --------------------------------------------------------------------------- fixtures (once per module)
@dataclass
class Dists:
    source: Path  #: the copy of the work tree the dists were built from
    sdist: Path
    wheel: Path


@pytest.fixture(scope="module")
def dists(tmp_path_factory) -> Dists:
    """``python -m build``: the sdist from a copy of the work tree, the wheel from that sdist."""
    root = tmp_path_factory.mktemp("dists")
    source = root / "source"
    for rel in _work_tree_files():
        (source / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(REPO / rel, source / rel)
    _check([sys.executable, "-m", "build", "--outdir", str(root / "dist"), str(source)], cwd=root)
    sdist, = (root / "dist").glob("*.tar.gz")
    wheel, = (root / "dist").glob("*.whl")
    return Dists(source, sdist, wheel)


@dataclass
class Venv:
    root: Path
    bin: Path
    package: Path  #: the installed stewart_cosim package folder (the application, with the tree)
    tree_root: Path  #: stewart_cosim.tree.TREE_ROOT there
    from_clone: bool


@pytest.fixture(scope="module")
def venv(dists, tmp_path_factory) -> Venv:
    """A fresh virtual environment outside the clone with the wheel and its dependencies installed."""
    root = tmp_path_factory.mktemp("venv") / "env"
    assert REPO.resolve() not in root.resolve().parents
    _check([sys.executable, "-m", "venv", str(root)], cwd=root.parent)
    bin_dir = root / ("Scripts" if os.name == "nt" else "bin")
    _check([str(bin_dir / "python"), "-m", "pip", "install", "--disable-pip-version-check", "--quiet",
            str(dists.wheel)], cwd=root.parent, env=_env(bin_dir))
    probe = _check([str(bin_dir / "python"), "-c",
                    "import json, stewart_cosim, stewart_cosim.tree as t; print(json.dumps([stewart_cosim.__file__, "
                    "str(t.TREE_ROOT), "
                    "t.FROM_CLONE]))"], cwd=root.parent, env=_env(bin_dir))
    init, tree_root, from_clone = json.loads(probe.stdout)
    return Venv(root, bin_dir, Path(init).parent, Path(tree_root), from_clone)


@dataclass
class Side:
    """One side's runs: the folder they ran in and each command's output."""

    cwd: Path
    out: Dict[str, subprocess.CompletedProcess] = field(default_factory=dict)


def _run_all(exe: Path, cwd: Path, env: Dict[str, str]) -> Side:
    side = Side(cwd)
    for name, args in COMMANDS.items():
        side.out[name] = subprocess.run([str(exe)] + args, cwd=cwd, env=env, capture_output=True, text=True,
                                        timeout=TIMEOUT)
        if side.out[name].returncode != 0:
            break
    return side


@pytest.fixture(scope="module")
def sides(venv, tmp_path_factory):
    """The commands run by the wheel (``"wheel"``) and by the editable install (``"editable"``), each in
    an empty folder; and the installed package's files before and after."""
    installed = [venv.package] + [venv.package.parent / n for n in ("cosim", "stewart_model", "stewart_ladrc",
                                                                     "stewart_excitation")]
    before = _snapshot(installed)
    editable = shutil.which("stewart-cosim", path=os.path.dirname(sys.executable))
    assert editable, f"no stewart-cosim beside {sys.executable}"
    # one after the other: on 2 cores, at the same time is slower (each reproduce has its Dask workers)
    out = {"wheel": _run_all(venv.bin / "stewart-cosim", tmp_path_factory.mktemp("work_wheel"), _env(venv.bin)),
           "editable": _run_all(Path(editable), tmp_path_factory.mktemp("work_editable"), _env())}
    return out, before, _snapshot(installed)


def _ok(side: Side, name: str) -> subprocess.CompletedProcess:
    proc = side.out.get(name)
    assert proc is not None, f"`stewart-cosim {name}` did not run: an earlier command failed"
    assert proc.returncode == 0, f"`stewart-cosim {' '.join(COMMANDS[name])}` in {side.cwd} exited " \
                                 f"{proc.returncode}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


# --------------------------------------------------------------------------- the distributions
def test_wheel_is_pure_python_and_carries_the_tree(dists):
    assert dists.wheel.name == f"stewart_cosim-{cosim.__version__}-py3-none-any.whl"
    names = set(zipfile.ZipFile(dists.wheel).namelist())
    for required in ("stewart_cosim/tree.py", "stewart_cosim/_tree/fmus/plant/StewartPlatform.py",
                     "stewart_cosim/_tree/fmus/INTERFACE.md", "stewart_cosim/_tree/ssp/SystemStructure.ssd",
                     "stewart_cosim/_tree/tests/data/reference/sine.csv", "stewart_model/data/calibrated.json",
                     "cosim/master/kernel/__init__.py", "cosim/master/kernel/stepping_kernel.c",
                     "cosim/master/kernel/csv_text.c", "cosim/fmi/proxy_src/proxy_shim.c", "cosim/fmi/proxy_src/proxy_server.c",
                     "cosim/fmi/proxy_src/proxy_protocol.h", "cosim/ssp/__init__.py"):
        assert required in names
    assert not [n for n in names if n.startswith("cosim/_tree/")]  # the tree is the application's
    tree = sorted(n[len("stewart_cosim/_tree/"):] for n in names if n.startswith("stewart_cosim/_tree/"))
    assert tree == _tree_files(dists.source)  # all of fmus/ (C sources too), ssp/, tests/data/reference/
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]
    assert not [n for n in names if n.endswith((".so", ".pyd", ".dylib"))]


def test_sdist_carries_the_tree_and_no_other_tests(dists):
    top = f"stewart_cosim-{cosim.__version__}/"
    with tarfile.open(dists.sdist) as tar:
        names = {m.name[len(top):] for m in tar.getmembers() if m.isfile() and m.name.startswith(top)}
    assert {"pyproject.toml", "setup.py", "MANIFEST.in", "README.md", "stewart_cosim/tree.py",
            "cosim/master/kernel/stepping_kernel.c", "cosim/master/kernel/csv_text.c",
            "cosim/fmi/proxy_src/proxy_shim.c"} <= names
    assert set(_tree_files(dists.source)) <= names
    assert not [n for n in names if n.startswith("tests/") and not n.startswith("tests/data/reference")]
    assert not [n for n in names if "__pycache__" in n or n.endswith(".pyc")]


def test_installed_package_reads_its_own_copy_of_the_tree(venv):
    assert venv.from_clone is False
    assert venv.tree_root == venv.package / "_tree"
    assert venv.root.resolve() in venv.package.resolve().parents
    from stewart_cosim.tree import FROM_CLONE, TREE_ROOT

    assert FROM_CLONE is True and TREE_ROOT == REPO  # these tests run from the editable install


# --------------------------------------------------------------------------- the same commands on both sides
def test_version(sides):
    out, _, _ = sides
    for side in out.values():
        assert _ok(side, "version").stdout.strip() == f"stewart-cosim {cosim.__version__}"


def test_build_writes_into_the_working_folder(sides):
    """The Python FMUs with their compiled FMI layer, and the native FMUs (generated dynamics, C), are built
    from what the package installed, into ./build."""
    out, _, _ = sides
    for side in out.values():
        _ok(side, "build")
        assert sorted(p.name for p in (side.cwd / "stewart-build" / "fmus").glob("*.fmu")) == \
            ["BaseExcitation.fmu", "BaseExcitationNative.fmu", "LADRC.fmu", "LADRCNative.fmu", "LADRCNative3.fmu",
             "LADRCVendor.fmu", "StewartPlatform.fmu", "StewartPlatformNative.fmu", "StewartPlatformNative3.fmu",
             "StewartPlatformNativeME.fmu"]
        assert (side.cwd / "stewart-build" / "StewartIsolation.ssp").is_file()
        with zipfile.ZipFile(side.cwd / "stewart-build" / "fmus" / "StewartPlatform.fmu") as z:
            names = z.namelist()
        assert "binaries/linux64/StewartPlatform.so" in names and "resources/stewart_plant_core.so" in names
        assert "kernel      " in _ok(side, "build").stdout  # the stepping kernel, compiled from the installed source


def test_run_csvs_are_identical(sides):
    out, _, _ = sides
    csvs = []
    for side in out.values():
        _ok(side, "run")
        csvs.append((side.cwd / "out.csv").read_bytes())
    assert len(csvs[0].splitlines()) == 1 + 1001  # the header, t = 0 .. 0.5 s at 2 kHz
    assert csvs[0] == csvs[1]


def test_params_are_equal(sides):
    out, _, _ = sides
    wheel, editable = (json.loads(_ok(out[k], "params").stdout) for k in ("wheel", "editable"))
    assert wheel == editable and wheel["components"].keys() == {"plant", "controller", "excitation"}


def test_regress_passes_on_both(sides):
    out, _, _ = sides
    for side in out.values():
        assert "all scenarios pass" in _ok(side, "regress").stdout


def test_reproduce_numbers_are_equal(sides):
    out, _, _ = sides
    res = {}
    for k, side in out.items():
        _ok(side, "reproduce")
        res[k] = json.loads((side.cwd / "R" / "results.json").read_text())
        assert (side.cwd / "R" / "report.md").is_file()
    wheel, editable = res["wheel"], res["editable"]
    assert wheel["provenance"]["version"] == editable["provenance"]["version"] == cosim.__version__
    assert wheel["provenance"]["commit"] is None  # no git outside a clone
    assert editable["provenance"]["commit"] not in (None, "unknown")
    for r in res.values():
        del r["provenance"], r["timing_s"]
    assert wheel == editable


def test_nothing_is_written_into_the_installed_package(sides):
    out, before, after = sides
    for side in out.values():
        _ok(side, "reproduce")  # every command ran
    assert sorted(set(after) - set(before)) == []
    assert [f for f in before if after.get(f) != before[f]] == []
