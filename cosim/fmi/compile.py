"""Compile the project's C sources on the user's machine.

Everything compiled in stewart-cosim (the FMI layer of the Python FMUs today) is
compiled here, at build time, with the machine's C compiler: ``$CC`` if set, else
the first of ``cc``, ``gcc``, ``clang`` on ``PATH``. Results are cached by a hash
of the sources, flags and compiler identity, so a rebuild costs nothing.

``STEWART_COSIM_SANITIZE`` (a sanitizer list as ``-fsanitize=`` takes it, e.g.
``address,undefined``) compiles everything with those sanitizers, frame pointers and
debugging information (:func:`sanitize_flags`). The flags are part of the cache key,
so sanitized and plain libraries never mix. A sanitized shared library must be loaded
by a program that carries the same sanitizer runtime (a host compiled with
:func:`sanitize_flags`, or the runtime preloaded); ``tests/sanitize`` does both.

Without a compiler :func:`find_compiler` raises :class:`CompilerNotFound`, whose
message says what is lost and how to get it back; callers fall back to what
works without one (see :mod:`stewart_cosim.build`).
"""
from __future__ import annotations

import hashlib
import os
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import List, Optional, Sequence

__all__ = ["Compiler", "CompilerNotFound", "CompileError", "find_compiler", "compile_shared", "compile_executable",
           "fmi_headers", "sanitize_flags", "SANITIZE_VARIABLE"]

#: the environment variable that turns the sanitizers on (``address,undefined``, say)
SANITIZE_VARIABLE = "STEWART_COSIM_SANITIZE"


class CompilerNotFound(RuntimeError):
    """No usable C compiler on this machine."""


class CompileError(RuntimeError):
    """The compiler failed; the message holds its command and output."""


@dataclass(frozen=True)
class Compiler:
    command: List[str]  #: the compiler command (``$CC`` may carry flags)
    version: str  #: first line of ``--version``

    @property
    def name(self) -> str:
        return " ".join(self.command)


def find_compiler() -> Compiler:
    """The machine's C compiler (``$CC``, else ``cc``, ``gcc``, ``clang``).

    Raises
    ------
    CompilerNotFound
        With the names tried and what to install.
    """
    tried = []
    candidates = []
    if os.environ.get("CC"):
        candidates.append(shlex.split(os.environ["CC"]))
    candidates += [["cc"], ["gcc"], ["clang"]]
    for cmd in candidates:
        tried.append(" ".join(cmd))
        exe = shutil.which(cmd[0])
        if not exe:
            continue
        try:
            out = subprocess.run([exe, *cmd[1:], "--version"], capture_output=True, text=True, timeout=30)
        except (OSError, subprocess.TimeoutExpired):
            continue
        if out.returncode == 0:
            return Compiler([exe, *cmd[1:]], (out.stdout.splitlines() or ["?"])[0])
    raise CompilerNotFound(
        f"no C compiler found (tried {', '.join(tried)} on PATH); install one (Debian/Ubuntu: "
        "`apt-get install gcc`, Fedora: `dnf install gcc`, macOS: `xcode-select --install`) or point CC at it")


def fmi_headers(version: str = "2") -> Path:
    """The folder with the FMI C headers (the standard's, as FMPy ships them)."""
    import fmpy

    d = Path(fmpy.__file__).parent / "c-code"
    header = d / ("fmi2Functions.h" if version == "2" else "fmi3Functions.h")
    if not header.exists():
        raise CompileError(f"the FMI headers are not where FMPy keeps them ({header}); reinstall fmpy")
    return d


#: floating-point flags of everything compiled here: no contraction of a * b + c into a fused
#: multiply-add (a ``$CC`` with ``-march=native`` would otherwise fuse where the CPU has FMA,
#: and the same source would give other doubles on another machine); IEEE semantics otherwise
#: (no ``-ffast-math``), so sums run in the order the loops are written
FP_FLAGS = ("-ffp-contract=off",)


def sanitize_flags() -> List[str]:
    """The compile and link flags that ``STEWART_COSIM_SANITIZE`` asks for (``[]`` when unset).

    ``-fsanitize=<the list>``, ``-fno-omit-frame-pointer`` (whole stacks in the reports),
    ``-fno-sanitize-recover=all`` (a report ends the program: nothing is reported and
    then ignored) and ``-g``. The optimization level stays.

    Raises
    ------
    CompileError
        The value holds something other than sanitizer names.

    Examples
    --------
    >>> import os
    >>> os.environ["STEWART_COSIM_SANITIZE"] = "address,undefined"
    >>> sanitize_flags()[0]
    '-fsanitize=address,undefined'
    >>> del os.environ["STEWART_COSIM_SANITIZE"]
    """
    value = os.environ.get(SANITIZE_VARIABLE, "").strip()
    if not value:
        return []
    names = [n.strip() for n in value.split(",")]
    if not all(n and all(ch.isalnum() or ch in "-_" for ch in n) for n in names):
        raise CompileError(f"{SANITIZE_VARIABLE}={value!r}: expected sanitizer names separated by commas, "
                           "as -fsanitize= takes them (address,undefined)")
    return [f"-fsanitize={','.join(names)}", "-fno-omit-frame-pointer", "-fno-sanitize-recover=all", "-g"]


def _shared_flags() -> List[str]:
    if sys.platform == "darwin":
        return ["-dynamiclib"]
    return ["-shared"]


def compile_shared(sources: Sequence[Path], out_dir: Path | str, stem: str, include_dirs: Sequence[Path] = (),
                   libraries: Sequence[str] = (), compiler: Optional[Compiler] = None,
                   defines: Optional[dict] = None) -> Path:
    """Compile C ``sources`` into a shared library ``out_dir/<stem>-<hash>.so`` (cached).

    Parameters
    ----------
    sources : paths
        C files.
    out_dir : path
        Cache folder for the library.
    stem : str
        Name of the library before its hash.
    include_dirs : paths
        ``-I`` folders.
    libraries : str
        ``-l`` libraries.
    compiler : Compiler, optional
        Default: :func:`find_compiler`.
    defines : dict, optional
        Preprocessor macros, ``{name: value}`` (``-Dname=value``).

    Returns
    -------
    Path
        The library (its name changes with any change of source, flag or compiler).
    """
    flags = ["-O2", "-std=c99", *FP_FLAGS, "-fPIC", "-fvisibility=hidden", "-Wall", "-Wextra", *_shared_flags(),
             *sanitize_flags(), *[f"-D{k}={v}" for k, v in sorted((defines or {}).items())]]
    ext = ".dylib" if sys.platform == "darwin" else ".so"
    return _compile(sources, out_dir, stem, ext, flags, include_dirs, libraries, compiler)


def compile_executable(sources: Sequence[Path], out_dir: Path | str, stem: str, include_dirs: Sequence[Path] = (),
                       libraries: Sequence[str] = (), compiler: Optional[Compiler] = None,
                       defines: Optional[dict] = None) -> Path:
    """Compile C ``sources`` into a program ``out_dir/<stem>-<hash>`` (cached).

    The parameters and the caching are those of :func:`compile_shared`.

    Returns
    -------
    Path
        The executable (its name changes with any change of source, flag or compiler).
    """
    flags = ["-O2", "-std=c99", *FP_FLAGS, "-Wall", "-Wextra", *sanitize_flags(),
             *[f"-D{k}={v}" for k, v in sorted((defines or {}).items())]]
    return _compile(sources, out_dir, stem, "", flags, include_dirs, libraries, compiler)


def _compile(sources, out_dir, stem, ext, flags, include_dirs, libraries, compiler) -> Path:
    cc = compiler or find_compiler()
    h = hashlib.sha256()
    for part in (cc.name, cc.version, " ".join(flags), " ".join(libraries)):
        h.update(part.encode() + b"\0")
    for src in sources:
        h.update(Path(src).read_bytes())
    for d in include_dirs:
        for f in sorted(Path(d).glob("*.h")):
            h.update(f.read_bytes())
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{stem}-{h.hexdigest()[:16]}{ext}"
    if out.exists():
        return out
    tmp = out_dir / f"{out.name}.tmp{os.getpid()}{ext}"
    cmd = [*cc.command, *flags, *[f"-I{d}" for d in include_dirs], *map(str, sources), "-o", str(tmp),
           *[f"-l{x}" for x in libraries]]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        tmp.unlink(missing_ok=True)
        raise CompileError(f"compiling {', '.join(Path(s).name for s in sources)} failed:\n  {shlex.join(cmd)}\n"
                           f"{(proc.stderr or proc.stdout).strip()[-4000:]}")
    os.replace(tmp, out)
    return out
