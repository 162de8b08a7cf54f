"""Run a component out of process: a crash of its FMU ends the run with an error, not the master.

A vendor FMU may segfault or call ``exit()``; in the master's process that takes
the master, its recorders' buffers and every other FMU with it. Named in
``Simulation(..., out_of_process=[...])`` (``stewart-cosim run --out-of-process
COMP``), a component loads through a proxy instead:

- ``cosim/fmi/proxy_src/proxy_shim.c``, an FMI 2.0 co-simulation binary: the master loads it
  in place of the FMU's own binary, through the same ctypes function pointers,
  so nothing in the stepping loop changes;
- ``cosim/fmi/proxy_src/proxy_server.c``, a small program the shim starts per instance (fork
  and exec, one AF_UNIX socket pair), which loads the FMU's real binary and serves
  each call; the FMU's log messages come back with the answer.

When the child ends unasked (a signal, ``exit()``) or gives no answer within the
timeout (it is then killed), the call returns fmi2Fatal with a log line naming the
component, how the process ended and the call with its simulated time; the master
raises :class:`~cosim.errors.FMICallError` for it (component, function, time), keeps
the results recorded up to the last completed step, and ends the other instances
legally. Values cross as their bytes, so a proxied run equals an in-process run
bit for bit.

This module compiles both (:mod:`cosim.fmi.compile`, cached) and lays out, per proxied
component, a folder that looks like an extracted FMU: ``binaries/<platform>/`` holds
the shim under the FMU's model identifier and ``cosim_proxy.conf`` (the server, the
real binary, the real resource location, the timeout); ``resources`` links to the
extracted FMU's. The extracted FMU itself is left as it is.
"""
from __future__ import annotations

import os
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Sequence, Union

from cosim.errors import CosimError

__all__ = ["OutOfProcessError", "ProxyBinaries", "build_proxy", "prepare_out_of_process", "normalize_out_of_process",
           "PROXY_SOURCES", "DEFAULT_TIMEOUT", "CONF_NAME"]

PROXY_SOURCES = Path(__file__).resolve().with_name("proxy_src")
#: seconds the shim waits for any answer of the child before it kills it
DEFAULT_TIMEOUT = 60.0
#: the configuration file the shim reads beside itself
CONF_NAME = "cosim_proxy.conf"
_DEFAULT_CACHE = Path("stewart-build") / ".proxy"


class OutOfProcessError(CosimError, ValueError):
    """``out_of_process`` names no component of the system, or gives a bad timeout."""


@dataclass(frozen=True)
class ProxyBinaries:
    """The compiled proxy."""

    shim: Path  #: the FMI 2.0 shared library
    server: Path  #: the child program


def _ext() -> str:
    return ".dylib" if sys.platform == "darwin" else ".so"


def build_proxy(cache_dir: Union[str, os.PathLike, None] = None) -> ProxyBinaries:
    """Compile the shim and the server (cached by a hash of sources, flags and compiler).

    Parameters
    ----------
    cache_dir : path, optional
        Where the binaries are kept (default ``stewart-build/.proxy`` of the working folder).

    Raises
    ------
    CosimError
        Without a C compiler, or if compiling fails; the message says what to do.
    """
    from cosim.fmi.compile import CompileError, CompilerNotFound, compile_executable, compile_shared, fmi_headers

    cache = Path(cache_dir) if cache_dir is not None else _DEFAULT_CACHE
    libs = ["dl", "pthread"] if sys.platform.startswith("linux") else []
    try:
        include = [fmi_headers("2"), PROXY_SOURCES]
        shim = compile_shared([PROXY_SOURCES / "proxy_shim.c"], cache, "cosim_proxy_shim", include, libs)
        server = compile_executable([PROXY_SOURCES / "proxy_server.c"], cache, "cosim_proxy_server", include, libs)
    except CompilerNotFound as e:
        raise CosimError(f"running a component out of process needs a C compiler to build the proxy: {e}") from e
    except CompileError as e:
        raise CosimError(f"building the out-of-process proxy failed: {e}") from e
    return ProxyBinaries(shim, server)


def normalize_out_of_process(spec, components: Sequence[str], what: str = "out_of_process") -> dict:
    """``{component: timeout [s]}`` from a list of names or a ``{name: timeout}`` mapping.

    ``what`` names where the names came from, in messages.

    Raises
    ------
    OutOfProcessError
        (a ValueError) For a name that is not a component (with the close matches) or a
        bad timeout.
    """
    from cosim.errors import close_matches

    if spec is None:
        return {}
    if isinstance(spec, str):
        spec = [spec]
    items = spec.items() if isinstance(spec, Mapping) else [(name, None) for name in spec]
    out = {}
    for name, timeout in items:
        if name not in components:
            hint = close_matches(name, list(components))
            raise OutOfProcessError(f"{what} names {name!r}, which is not a component of the system "
                             f"(components: {', '.join(components)})"
                             + (f"; did you mean {hint[0]!r}?" if hint else ""))
        try:
            t = DEFAULT_TIMEOUT if timeout is None else float(timeout)
        except (TypeError, ValueError):
            t = float("nan")
        if not t > 0:
            raise OutOfProcessError(f"{what}: the timeout of component {name!r} must be a positive number of "
                             f"seconds, not {timeout!r}")
        out[name] = t
    return out


def prepare_out_of_process(component: str, unzipdir: Union[str, os.PathLike], model_identifier: str,
                           dest: Union[str, os.PathLike], *, timeout: float = DEFAULT_TIMEOUT,
                           binaries: Optional[ProxyBinaries] = None) -> Path:
    """Lay out ``dest`` as an extracted FMU whose binary is the proxy of ``unzipdir``'s.

    Parameters
    ----------
    component : str
        The component's name (for messages).
    unzipdir : path
        The extracted FMU (left unchanged).
    model_identifier : str
        Its co-simulation model identifier (the binary's name).
    dest : path
        A new folder; the master loads the component from it.
    timeout : float, optional
        Seconds to wait for any answer of the child process before killing it.
    binaries : ProxyBinaries, optional
        Default: :func:`build_proxy`.

    Returns
    -------
    Path
        ``dest``.
    """
    from cosim.fmi.check import platform_dir

    unzipdir, dest = Path(unzipdir).resolve(), Path(dest)
    platform = platform_dir()
    real = unzipdir / "binaries" / platform / f"{model_identifier}{_ext()}"
    if not real.is_file():
        raise CosimError(f"component {component!r} cannot run out of process: its FMU has no binary for this "
                         f"platform ({real.relative_to(unzipdir)} is missing)")
    binaries = binaries or build_proxy()
    bindir = dest / "binaries" / platform
    bindir.mkdir(parents=True, exist_ok=True)
    # a copy, not a link: each proxied component loads its own library and finds its own configuration
    shutil.copy2(binaries.shim, bindir / f"{model_identifier}{_ext()}")
    resources = unzipdir / "resources"
    conf = [f"server={binaries.server.resolve()}", f"library={real}", f"timeout={float(timeout)!r}"]
    if resources.is_dir():
        conf.append(f"resources={resources.as_uri()}")
        try:
            (dest / "resources").symlink_to(resources, target_is_directory=True)
        except OSError:  # a file system without links: the FMU reads the original anyway (conf), a copy is for the host
            shutil.copytree(resources, dest / "resources", symlinks=True)
    (bindir / CONF_NAME).write_text("\n".join(conf) + "\n", encoding="utf-8")
    if (unzipdir / "modelDescription.xml").is_file():
        shutil.copy2(unzipdir / "modelDescription.xml", dest / "modelDescription.xml")
    return dest
