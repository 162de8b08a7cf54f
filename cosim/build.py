"""Build the project's FMUs with pythonfmu and pack the default SSP.

Each FMU is a pythonfmu slave script plus the plain modules it imports, bundled
under ``resources/``. The model description is completed by the slaves
themselves (``stewart_slavekit.ArraySlave.to_xml``: units, min/max,
``InitialUnknowns``, output ``dependencies``, ``DefaultExperiment``), so no
post-processing of the zip is needed; :func:`check_fmu` verifies the result with
``fmpy.validation``.

Built files go to ``build/`` (or a folder of the caller's choice), never into the
source tree. A build is skipped when the sources' fingerprint is unchanged.

The pythonfmu builder runs in a child interpreter: an FMU loaded in this process
puts its ``resources/`` (which hold a copy of pythonfmu without its binaries) first
on ``sys.path``, and a builder imported after that packs FMUs with no binaries.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Sequence

__all__ = ["FMUSource", "FMU_SOURCES", "SOURCE_ROOT", "build_fmu", "build_all", "check_fmu", "BuildError"]

log = logging.getLogger(__name__)

#: the repository root (the build needs the source tree: an editable install or a clone)
SOURCE_ROOT = Path(__file__).resolve().parents[1]


class BuildError(RuntimeError):
    """An FMU could not be built; the message names the FMU and the cause."""


@dataclass(frozen=True)
class FMUSource:
    """Where an FMU's slave script and bundled modules live (relative to SOURCE_ROOT)."""

    name: str  #: model identifier (= slave class name = script stem)
    script: str
    files: Sequence[str]  #: modules/packages bundled into resources/
    options: Dict[str, bool]

    def paths(self) -> List[Path]:
        return [SOURCE_ROOT / self.script] + [SOURCE_ROOT / f for f in self.files]


_STATE = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True, "needsExecutionTool": False}

FMU_SOURCES: Dict[str, FMUSource] = {
    "StewartPlatform": FMUSource(
        "StewartPlatform",
        "fmus/plant/StewartPlatform.py",
        ("fmus/common/stewart_slavekit.py", "fmus/plant/stewart_model"),
        dict(_STATE),
    ),
    "LADRC": FMUSource(
        "LADRC",
        "fmus/controller/LADRC.py",
        ("fmus/common/stewart_slavekit.py", "fmus/plant/stewart_model", "fmus/controller/stewart_ladrc"),
        dict(_STATE, canHandleVariableCommunicationStepSize=False),
    ),
    "BaseExcitation": FMUSource(
        "BaseExcitation",
        "fmus/excitation/BaseExcitation.py",
        ("fmus/common/stewart_slavekit.py", "fmus/excitation/stewart_excitation"),
        dict(_STATE),
    ),
}


def _iter_files(p: Path):
    if p.is_dir():
        for f in sorted(p.rglob("*")):
            if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
                yield f
    else:
        yield p


def fingerprint(src: FMUSource) -> str:
    """SHA-256 over the FMU's sources (names and bytes) and the pythonfmu version."""
    import pythonfmu

    h = hashlib.sha256(pythonfmu.__version__.encode())
    for p in src.paths():
        if not p.exists():
            raise BuildError(
                f"FMU {src.name}: source {p} does not exist; the build needs the source tree "
                "(clone the repository and `pip install -e .`)"
            )
        for f in _iter_files(p):
            h.update(str(f.relative_to(SOURCE_ROOT)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def build_fmu(name: str, out_dir: Path | str = "build/fmus", force: bool = False) -> Path:
    """Build one FMU into ``out_dir`` and return its path.

    Parameters
    ----------
    name : str
        A key of :data:`FMU_SOURCES` (``StewartPlatform``, ``LADRC``, ``BaseExcitation``).
    out_dir : path
        Destination folder.
    force : bool
        Rebuild even if the sources are unchanged.
    """
    try:
        src = FMU_SOURCES[name]
    except KeyError:
        raise BuildError(f"unknown FMU {name!r}; known: {', '.join(FMU_SOURCES)}") from None
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{name}.fmu"
    stamp = out_dir / f".{name}.sha256"
    fp = fingerprint(src)
    if not force and fmu.exists() and stamp.exists() and stamp.read_text().strip() == fp:
        log.info("%s is up to date", fmu)
        return fmu
    with tempfile.TemporaryDirectory(prefix=f"stewart_build_{name}_") as tmp:
        stage = Path(tmp)
        script = stage / Path(src.script).name
        shutil.copy2(SOURCE_ROOT / src.script, script)
        project = []
        for rel in src.files:
            p = SOURCE_ROOT / rel
            dst = stage / "files" / p.name
            dst.parent.mkdir(exist_ok=True)
            if p.is_dir():
                shutil.copytree(p, dst, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
            else:
                shutil.copy2(p, dst)
            project.append(str(dst))
        # the child runs in the staging folder: give it an absolute destination
        job = {"script": str(script), "dest": str(fmu.resolve()), "files": project, "options": src.options}
        env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(stage / "files"), os.environ.get("PYTHONPATH", "")]))
        proc = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(job)], cwd=stage, env=env,
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise BuildError(f"FMU {name}: pythonfmu build failed:\n{proc.stderr.strip()[-4000:]}")
    problems = check_fmu(fmu)
    if problems:
        raise BuildError(f"FMU {name} built but fails validation:\n  " + "\n  ".join(problems))
    stamp.write_text(fp + "\n")
    log.info("built %s", fmu)
    return fmu


_CHILD = """
import json, sys
from pythonfmu.builder import FmuBuilder
job = json.loads(sys.argv[1])
FmuBuilder.build_FMU(job["script"], dest=job["dest"], project_files=job["files"], **job["options"])
"""


def _platform_dir() -> str:
    bits = "64" if sys.maxsize > 2**32 else "32"
    return {"linux": "linux", "win32": "win", "darwin": "darwin"}.get(sys.platform, sys.platform) + bits


def check_fmu(path: Path | str) -> List[str]:
    """Problems with an FMU: what ``fmpy.validation.validate_fmu`` reports, and a missing
    binary for this platform (empty list if clean)."""
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    problems = list(validate_fmu(str(path)))
    try:
        md = read_model_description(str(path))
        ext = {"linux": ".so", "win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
        binary = f"binaries/{_platform_dir()}/{md.coSimulation.modelIdentifier}{ext}"
        with zipfile.ZipFile(path) as z:
            if binary not in z.namelist():
                problems.append(f"{path}: no binary {binary} for this platform ({platform.platform()})")
    except Exception as e:  # an unreadable FMU is reported by validate_fmu already
        problems.append(f"{path}: {e}")
    return problems


def build_all(out_dir: Path | str = "build", force: bool = False, names: Sequence[str] | None = None) -> Dict[str, Path]:
    """Build every FMU (or ``names``) into ``out_dir/fmus``; return ``{name: path}``."""
    out = Path(out_dir) / "fmus"
    return {n: build_fmu(n, out, force=force) for n in (names or FMU_SOURCES)}
