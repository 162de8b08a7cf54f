"""Build the project's FMUs: pythonfmu slaves with the project's own FMI binary.

Each FMU is a pythonfmu slave script plus the plain modules it imports, bundled
under ``resources/``. The model description is completed by the slaves
themselves (``stewart_slavekit.ArraySlave.to_xml``: units, min/max,
``InitialUnknowns``, output ``dependencies``, ``DefaultExperiment``).

The binary is not pythonfmu's: :func:`attach_pyfmu` compiles the project's FMI 2.0
layer (``fmus/pyfmu/pyfmu_fmi2.c``) with the machine's C compiler and puts it in
``binaries/<platform>/``, with its source under ``sources/``, a record of the
building interpreter in ``resources/pyfmu.cfg`` (what a host without Python
loads) and ``resources/requirements.txt`` (what that interpreter must have). The
FMU then runs in any FMI host, Python or not (``fmus/README.md``). Without a C
compiler the build warns and keeps pythonfmu's binary, which runs in Python hosts
only. :func:`check_fmu` verifies the result with ``fmpy.validation``.

Built files go to ``stewart-build/`` (or a folder of the caller's choice), never into the
source tree. A build is skipped when the sources' fingerprint is unchanged.

The pythonfmu builder runs in a child interpreter: an FMU loaded in this process
puts its ``resources/`` (which hold a copy of pythonfmu without its binaries) first
on ``sys.path``, and a builder imported after that packs FMUs with no binaries.
"""
from __future__ import annotations

import hashlib
import io
import json
import logging
import re
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Sequence

__all__ = ["FMUSource", "FMU_SOURCES", "SOURCE_ROOT", "build_fmu", "build_all", "check_fmu", "attach_pyfmu",
           "python_record", "retarget_fmu", "BuildError", "PYFMU_SOURCE", "RUNTIME_REQUIREMENTS",
           "compile_plant_core"]

log = logging.getLogger(__name__)

from cosim.fmi.check import check_fmu, platform_dir as _platform_dir
from stewart_cosim.tree import TREE_ROOT as SOURCE_ROOT  # the clone, or the tree installed with the package

#: the FMI layer compiled into every FMU, and the interpreter probe it runs
PYFMU_SOURCE = SOURCE_ROOT / "fmus" / "pyfmu" / "pyfmu_fmi2.c"
#: the part of the FMI layer that the Python and the native FMUs share
FMI2_BASE = (SOURCE_ROOT / "fmus" / "common" / "fmi2_base.c", SOURCE_ROOT / "fmus" / "common" / "fmi2_base.h")
PYFMU_PROBE = SOURCE_ROOT / "fmus" / "pyfmu" / "probe.py"
#: what the FMU runs in a Python host before it imports its slave (finds or names missing packages)
PYFMU_ENV = SOURCE_ROOT / "fmus" / "pyfmu" / "env.py"
#: units a native FMU may use beyond the slaves' (stewart_slavekit.UNIT_DEFINITIONS): base-unit exponents, factor
UNIT_EXPONENTS = {"mN": ({"kg": 1, "m": 1, "s": -2}, 1e-3)}
#: what the FMUs' Python needs on a target machine (the slaves import numpy and scipy)
RUNTIME_REQUIREMENTS = ("numpy>=1.24", "scipy>=1.10", "threadpoolctl>=3.1")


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


def fingerprint(src: FMUSource, binary: str = "pyfmu") -> str:
    """SHA-256 over the FMU's sources (names and bytes), the FMI layer's, the versions of
    pythonfmu and stewart-cosim, the building interpreter and the C compiler."""
    import pythonfmu

    from cosim import __version__
    from cosim.fmi.compile import CompilerNotFound, find_compiler

    from cosim.fmi.compile import sanitize_flags

    try:
        # a sanitized layer (STEWART_COSIM_SANITIZE) is another binary: another fingerprint
        cc = " ".join([find_compiler().version, *sanitize_flags()]) if binary == "pyfmu" else "-"
    except CompilerNotFound:
        cc = "no compiler"
    h = hashlib.sha256(f"{pythonfmu.__version__} {__version__} {sys.prefix} {sys.version} {binary} {cc}".encode())
    extra = [PYFMU_SOURCE, PYFMU_PROBE, PYFMU_ENV, *FMI2_BASE]
    native = SOURCE_ROOT / "fmus" / "native"
    if src.name in ("StewartPlatform", "LADRC"):  # they step in compiled C (the plant core, the LADRC law)
        extra += [native / "plant_core.c", native / "plant_core.h"]
    if src.name == "LADRC":
        extra += [native / "ladrc_core.c", native / "ladrc_core.h"]
    for p in src.paths() + extra:
        if not p.exists():
            raise BuildError(
                f"FMU {src.name}: source {p} does not exist; the package's FMU sources are incomplete "
                "(reinstall stewart-cosim, or `pip install -e .` in a clone)"
            )
        for f in _iter_files(p):
            h.update(str(f.relative_to(SOURCE_ROOT)).encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def build_fmu(name: str, out_dir: Path | str = "stewart-build/fmus", force: bool = False, binary: str = "pyfmu") -> Path:
    """Build one FMU into ``out_dir`` and return its path.

    Parameters
    ----------
    name : str
        A key of :data:`FMU_SOURCES` (``StewartPlatform``, ``LADRC``, ``BaseExcitation``).
    out_dir : path
        Destination folder.
    force : bool
        Rebuild even if the sources are unchanged.
    binary : {"pyfmu", "pythonfmu"}
        ``pyfmu`` (default): the project's FMI layer (:func:`attach_pyfmu`);
        ``pythonfmu``: pythonfmu 0.7.0's own binary, for before/after comparisons only
        (Python hosts only, crashes now and then at process exit; ``fmus/README.md``).
    """
    if binary not in ("pyfmu", "pythonfmu"):
        raise BuildError(f"binary={binary!r}: choose 'pyfmu' (the project's FMI layer) or 'pythonfmu'")
    try:
        src = FMU_SOURCES[name]
    except KeyError:
        raise BuildError(f"unknown FMU {name!r}; known: {', '.join(FMU_SOURCES)}") from None
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fmu = out_dir / f"{name}.fmu"
    stamp = out_dir / f".{name}.sha256"
    fp = fingerprint(src, binary)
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
    if binary == "pyfmu":
        attach_pyfmu(fmu, cache_dir=out_dir / ".pyfmu")
    if name == "StewartPlatform":
        _attach_plant_core(fmu, out_dir / ".plant_core")
    if name == "LADRC":
        _attach_ladrc_core(fmu, out_dir / ".plant_core")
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


def build_all(out_dir: Path | str = "stewart-build", force: bool = False, names: Sequence[str] | None = None,
              binary: str = "pyfmu") -> Dict[str, Path]:
    """Build every FMU (or ``names``) into ``out_dir/fmus``; return ``{name: path}``."""
    out = Path(out_dir) / "fmus"
    return {n: build_fmu(n, out, force=force, binary=binary) for n in (names or FMU_SOURCES)}


def _attach_plant_core(fmu: Path, cache_dir: Path) -> bool:
    """Put the compiled plant (the dynamics generated from the numpy model, ``fmus/native/plant_core.c``)
    into the plant FMU as ``resources/stewart_plant_core.so``; both solver modes then run in C, the
    linear one's model built there too (no BLAS: the same doubles in every process). Without a
    compiler or CasADi the FMU keeps the numpy path (a warning says so)."""
    from cosim.fmi.compile import CompileError, CompilerNotFound

    try:
        lib = compile_plant_core(cache_dir)
    except (CompilerNotFound, CompileError, ImportError) as e:
        log.warning("FMU StewartPlatform: it steps in numpy (its nonlinear mode about 1 ms per step, and its "
                    "last bits follow the process's BLAS kernel): %s", e)
        return False
    ext = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    _rewrite(fmu, {f"resources/stewart_plant_core{ext}": lib.read_bytes()}, drop=lambda n: False)
    return True


def compile_ladrc_core(cache_dir: Path) -> Path:
    """The LADRC FMU's compiled law: ``fmus/native/ladrc_core.c`` with the plant core (for
    ``B = M^-1 H_p``, ``plant_core_home_decoupling``) and the generated dynamics, one shared
    library (cached by :func:`cosim.fmi.compile.compile_shared`)."""
    from stewart_model.codegen import generate

    from cosim.fmi.compile import compile_shared, find_compiler

    compiler = find_compiler()  # fail before generating when there is no compiler
    native = SOURCE_ROOT / "fmus" / "native"
    gen = generate(Path(cache_dir) / "generated")
    libs = [] if sys.platform == "win32" else ["m"]
    return compile_shared([gen.source, native / "plant_core.c", native / "ladrc_core.c"], cache_dir,
                          "stewart_ladrc_core", include_dirs=[gen.source.parent, native], libraries=libs,
                          compiler=compiler)


def _attach_ladrc_core(fmu: Path, cache_dir: Path) -> bool:
    """Put the compiled LADRC law into the controller FMU as ``resources/stewart_ladrc_core.so``
    (:func:`compile_ladrc_core`); without a compiler or CasADi it keeps the numpy law."""
    from cosim.fmi.compile import CompileError, CompilerNotFound

    try:
        lib = compile_ladrc_core(cache_dir)
    except (CompilerNotFound, CompileError, ImportError) as e:
        log.warning("FMU LADRC: its law runs in numpy (its last bits follow the process's BLAS kernel): %s", e)
        return False
    ext = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    _rewrite(fmu, {f"resources/stewart_ladrc_core{ext}": lib.read_bytes()}, drop=lambda n: False)
    return True


# --------------------------------------------------------------------------- the FMI layer
def python_record(executable: str | os.PathLike | None = None) -> Dict[str, str]:
    """What an FMU needs to find ``executable`` (default: this interpreter) from a host
    without Python: ``python.executable``, ``python.libpython``, ``python.version``.

    It runs ``fmus/pyfmu/probe.py`` in that interpreter, the same script the FMU runs
    for ``STEWART_COSIM_PYTHON``.
    """
    exe = str(executable or sys.executable)
    proc = subprocess.run([exe, "-I", str(PYFMU_PROBE)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"cannot describe the Python interpreter {exe}: {proc.stderr.strip()[-2000:]}")
    record = {}
    for line in proc.stdout.splitlines():
        key, sep, value = line.partition("=")
        if sep:
            record[key.strip()] = value.strip()
    return record


def _pyfmu_cfg(module: str, klass: str, guid: str, record: Dict[str, str]) -> str:
    from cosim import __version__

    lines = [
        f"# The FMI layer of this FMU (stewart-cosim {__version__}, sources/pyfmu_fmi2.c) reads this file.",
        "# The slave: a pythonfmu Fmi2Slave class in resources/.",
        f"module = {module}",
        f"class = {klass}",
        f"guid = {guid}",
        "# The Python it starts in a process without Python (recorded at build time; the",
        "# environment variable STEWART_COSIM_PYTHON, a Python executable, overrides it).",
        "# That Python needs the packages in requirements.txt; see fmus/README.md.",
    ]
    lines += [f"{k} = {record.get(k, '')}" for k in ("python.executable", "python.libpython", "python.version")]
    lines += ["# Its site-packages: a Python host of that version that lacks a package takes it from there",
              "# (resources/pyfmu_env.py).", f"python.site = {record.get('python.site', '')}"]
    return "\n".join(lines) + "\n"


_SOURCES_README = """The FMI 2.0 co-simulation layer of this FMU: pyfmu_fmi2.c and fmi2_base.c/.h, written for stewart-cosim.

It implements the FMI functions over the Python slave in resources/ and needs only the
FMI 2.0 headers (fmi2Functions.h, fmi2FunctionTypes.h, fmi2TypesPlatform.h of the
standard) to compile; it finds Python at run time (resources/pyfmu.cfg, or the
environment variable STEWART_COSIM_PYTHON naming a Python executable).

    cc -O2 -std=c99 -fPIC -shared -fvisibility=hidden -I. -I<FMI 2.0 headers> pyfmu_fmi2.c fmi2_base.c \\
       -o ../binaries/linux64/{model}.so -ldl -lpthread

POSIX only (dlopen, popen): Windows needs a port of the dynamic loading and is not provided.
"""


def attach_pyfmu(fmu: Path | str, cache_dir: Path | str | None = None, python: str | os.PathLike | None = None,
                 strict: bool = False) -> bool:
    """Give a pythonfmu FMU the project's FMI binary (in place).

    Compiles ``fmus/pyfmu/pyfmu_fmi2.c`` (cached) and rewrites the FMU: the binary for
    this platform, ``sources/``, ``resources/pyfmu.cfg`` (slave class, GUID and the
    ``python`` interpreter record), ``resources/pyfmu_probe.py``,
    ``resources/requirements.txt``, and ``generationTool``/``version`` in the model
    description. Works for any pythonfmu FMU, not only the project's.

    Parameters
    ----------
    fmu : path
        A pythonfmu-built FMU.
    cache_dir : path, optional
        Where the compiled layer is cached (default: a ``.pyfmu`` folder beside the FMU).
    python : path, optional
        The interpreter to record (default: the one running this build).
    strict : bool
        Raise :class:`BuildError` when no compiler is found, instead of keeping
        pythonfmu's binary with a warning.

    Returns
    -------
    bool
        True if the FMU now has the project's binary.
    """
    from lxml import etree

    from cosim import __version__
    from cosim.fmi.compile import CompileError, CompilerNotFound, compile_shared, fmi_headers

    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as z:
        md = z.read("modelDescription.xml")
        module = z.read("resources/slavemodule.txt").decode().strip()
    root = etree.fromstring(md)
    cs = root.find("CoSimulation")
    model = cs.get("modelIdentifier")
    tool = root.get("generationTool", "")
    try:
        lib = compile_shared([PYFMU_SOURCE, FMI2_BASE[0]], Path(cache_dir or fmu.parent / ".pyfmu"), "pyfmu_fmi2",
                             include_dirs=[fmi_headers("2"), FMI2_BASE[0].parent],
                             libraries=["dl", "pthread"] if sys.platform.startswith("linux") else [])
    except CompilerNotFound as e:
        if strict:
            raise BuildError(f"FMU {model}: {e}") from None
        log.warning("FMU %s keeps pythonfmu's binary, which runs in Python hosts only and can crash at process exit: "
                    "%s", model, e)
        root.set("generationTool", f"stewart-cosim {__version__} (pythonfmu {tool.split()[-1]} binary: "
                 "Python hosts only, no C compiler at build time)")
        root.set("version", __version__)
        _rewrite(fmu, {"modelDescription.xml": _xml(root)}, drop=lambda n: False)
        return False
    except CompileError as e:
        raise BuildError(f"FMU {model}: {e}") from None
    klass = _slave_class(fmu, module, model)
    record = python_record(python)
    if not record.get("python.libpython"):
        log.warning("FMU %s: the Python %s has no shared libpython; the FMU runs in Python hosts only unless "
                    "STEWART_COSIM_PYTHON names one that has", model, record.get("python.executable"))
    root.set("generationTool", f"stewart-cosim {__version__} (pythonfmu {tool.split()[-1]} slave, "
             "stewart-cosim FMI layer)")
    root.set("version", __version__)
    ext = {"linux": ".so", "win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")
    files = {
        "modelDescription.xml": _xml(root),
        f"binaries/{_platform_dir()}/{model}{ext}": lib.read_bytes(),
        "sources/pyfmu_fmi2.c": PYFMU_SOURCE.read_bytes(),
        "sources/fmi2_base.c": FMI2_BASE[0].read_bytes(),
        "sources/fmi2_base.h": FMI2_BASE[1].read_bytes(),
        "sources/README.txt": _SOURCES_README.format(model=model).encode(),
        "resources/pyfmu.cfg": _pyfmu_cfg(module, klass, root.get("guid"), record).encode(),
        "resources/pyfmu_probe.py": PYFMU_PROBE.read_bytes(),
        "resources/pyfmu_env.py": PYFMU_ENV.read_bytes(),
        "resources/requirements.txt": ("\n".join(RUNTIME_REQUIREMENTS) + "\n").encode(),
    }
    # pythonfmu's binaries (every platform) go: a host must not pick the one with the exit-time bug
    _rewrite(fmu, files, drop=lambda n: n.startswith("binaries/"))
    return True


def _slave_class(fmu: Path, module: str, model: str) -> str:
    """The Fmi2Slave class of the slave module (pythonfmu names the model after it)."""
    with zipfile.ZipFile(fmu) as z:
        src = z.read(f"resources/{module}.py").decode()
    if re.search(rf"^class {re.escape(model)}\b", src, re.M):
        return model
    raise BuildError(f"FMU {model}: no class {model} in resources/{module}.py (pythonfmu names the model after "
                     "the slave class)")


def _xml(root) -> bytes:
    from lxml import etree

    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _rewrite(fmu: Path, files: Dict[str, bytes], drop) -> None:
    """Rewrite the zip ``fmu`` with ``files`` replaced or added and members ``drop(name)`` removed."""
    buf = io.BytesIO()
    with zipfile.ZipFile(fmu) as zin, zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zout:
        for item in zin.infolist():
            if item.filename in files or drop(item.filename):
                continue
            zout.writestr(item, zin.read(item.filename))
        for name, data in files.items():
            info = zipfile.ZipInfo(name, date_time=(2026, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = (0o755 if name.startswith("binaries/") else 0o644) << 16
            zout.writestr(info, data)
    tmp = fmu.with_suffix(".fmu.tmp")
    tmp.write_bytes(buf.getvalue())
    os.replace(tmp, fmu)


def retarget_fmu(fmu: Path | str, python: str | os.PathLike) -> Dict[str, str]:
    """Point an FMU built here at another Python (in place): rewrite the interpreter
    record in its ``resources/pyfmu.cfg``. Returns the new record.

    For FMUs sent to another machine: record that machine's interpreter (a venv made
    by ``stewart-cosim target-env``), or leave the FMU and set ``STEWART_COSIM_PYTHON``.
    """
    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as z:
        if "resources/pyfmu.cfg" not in z.namelist():
            raise BuildError(f"{fmu}: no resources/pyfmu.cfg; only FMUs built by stewart-cosim with a C compiler "
                             "can be retargeted")
        cfg = z.read("resources/pyfmu.cfg").decode()
    record = python_record(python)
    lines = [ln for ln in cfg.splitlines() if not ln.split("=")[0].strip().startswith("python.")]
    lines += [f"{k} = {record.get(k, '')}" for k in ("python.executable", "python.libpython", "python.version",
                                                       "python.site")]
    _rewrite(fmu, {"resources/pyfmu.cfg": ("\n".join(lines) + "\n").encode()}, drop=lambda n: False)
    return record


def compile_plant_core(build_dir, native_dir=None, compiler=None, **generate_options) -> Path:
    """Generate the C and compile it with ``fmus/native/plant_core.c`` into a shared library.

    Parameters
    ----------
    build_dir : path
        The generated C goes to ``build_dir/generated``, the library to ``build_dir``
        (``stewart_plant_core-<hash>.so``, cached by :func:`cosim.fmi.compile.compile_shared`
        on the sources' contents: an unchanged model costs one generation, ~0.3 s).
    native_dir : path, optional
        Folder of ``plant_core.c`` and ``plant_core.h``; default ``fmus/native`` of the
        project's tree (:data:`stewart_cosim.tree.TREE_ROOT`).
    compiler : cosim.fmi.compile.Compiler, optional
        Default: :func:`cosim.fmi.compile.find_compiler`.
    **generate_options
        Passed to :func:`stewart_model.codegen.generate` (``solver``, ``cse``).

    Returns
    -------
    Path
        The library.

    Raises
    ------
    cosim.fmi.compile.CompilerNotFound
        Without a C compiler (the numpy plant works without the library).
    cosim.fmi.compile.CompileError
        If the compiler fails.
    """
    from cosim.fmi.compile import compile_shared, find_compiler
    from stewart_model import codegen

    compiler = compiler or find_compiler()  # fail before generating when there is no compiler
    if native_dir is None:
        native_dir = SOURCE_ROOT / "fmus" / "native"
    native_dir = Path(native_dir)
    build_dir = Path(build_dir)
    gen = codegen.generate(build_dir / "generated", **generate_options)
    libs = [] if sys.platform == "win32" else ["m"]
    return compile_shared([gen.source, native_dir / "plant_core.c"], build_dir, codegen.LIBRARY_STEM,
                          include_dirs=[gen.source.parent, native_dir], libraries=libs, compiler=compiler)
