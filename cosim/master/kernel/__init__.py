"""The compiled stepping kernel: the master's fixed-step loop in C (``stepping_kernel.c``).

:class:`cosim.Simulation` hands the kernel its plan, the FMUs' own ``fmi2SetReal`` /
``fmi2DoStep`` / ``fmi2GetReal`` (and Integer, Boolean) function pointers from the
libraries fmpy loaded, their instances, the value references, the connection map with
its linear transformations, and the stepping order, and the kernel takes runs of steps
without returning to Python. Python keeps everything else: the SSP, parameters,
initialization, recording, errors. The results are the Python loop's, bit for bit
(``tests/master/test_master_kernel.py`` runs both).

The library is compiled from the source shipped with the package the first time it is
needed, into a cache folder (:func:`cache_dir`), with the machine's C compiler
(:func:`cosim.fmi.compile.find_compiler`); ``stewart-cosim build`` compiles it too. Without
a compiler, or with ``STEWART_COSIM_KERNEL=0`` in the environment, or
``Simulation(kernel=False)``, the master runs its Python loop: same results, more time
per step.
"""
from __future__ import annotations

import ctypes
import logging
import math
import os
import threading
from ctypes import POINTER, c_double, c_int, c_int64, c_size_t, c_void_p
from pathlib import Path
from typing import Optional

__all__ = ["KERNEL_SOURCE", "KERNEL_HEADER", "KernelUnavailable", "cache_dir", "build_kernel", "load_kernel", "SkPlan", "SkPort",
           "SkDiscrete", "FUNCTIONS", "kernel_enabled"]

_log = logging.getLogger("cosim.master.kernel")

KERNEL_SOURCE = Path(__file__).with_name("stepping_kernel.c")
#: its plan's structures and entry points (also compiled into exported FMUs, :mod:`cosim.master.container`)
KERNEL_HEADER = Path(__file__).with_name("stepping_kernel.h")
#: the ABI version the source declares (``sk_version()``)
VERSION = 1
#: function codes of ``sk_plan.fail_function``
FUNCTIONS = {1: "fmi2SetReal", 2: "fmi2DoStep", 3: "fmi2GetReal", 4: "fmi2SetInteger", 5: "fmi2SetBoolean",
             6: "fmi2GetInteger", 7: "fmi2GetBoolean"}


class KernelUnavailable(RuntimeError):
    """The kernel cannot be compiled or loaded here (the message says why)."""


class SkDiscrete(ctypes.Structure):
    _fields_ = [("set", c_void_p), ("get", c_void_p), ("boolean", c_int), ("n", c_size_t),
                ("vr", c_void_p), ("src", c_void_p), ("offset", ctypes.c_ssize_t), ("buf", c_void_p)]


class SkPort(ctypes.Structure):
    _fields_ = [("index", c_int), ("component", c_void_p), ("set_real", c_void_p), ("get_real", c_void_p),
                ("do_step", c_void_p), ("n_in", c_size_t), ("in_vr", c_void_p), ("in_src", c_void_p),
                ("in_offset", ctypes.c_ssize_t), ("in_buf", c_void_p), ("factor", c_void_p), ("offset", c_void_p),
                ("n_out", c_size_t), ("out_vr", c_void_p), ("out_offset", ctypes.c_ssize_t),
                ("n_disc_in", c_size_t), ("n_disc_out", c_size_t), ("disc_in", POINTER(SkDiscrete)),
                ("disc_out", POINTER(SkDiscrete))]


class SkPlan(ctypes.Structure):
    _fields_ = [("version", c_int), ("jacobi", c_int), ("n_ports", c_size_t), ("ports", POINTER(SkPort)),
                ("bus", c_void_p), ("n_bus", c_size_t), ("h", c_double), ("a", c_int64), ("b", c_int64),
                ("den", c_int64), ("times", c_void_p), ("stride", c_int64), ("record_rows", c_size_t),
                ("record", c_void_p), ("record_k", c_void_p), ("record_t", c_void_p), ("rows", c_size_t),
                ("fail_port", c_int), ("fail_function", c_int), ("fail_status", c_int), ("fail_k", c_int64)]


def cache_dir() -> Path:
    """Where the compiled kernel is kept: ``$STEWART_COSIM_CACHE/kernel``, else
    ``$XDG_CACHE_HOME/stewart-cosim/kernel`` (``~/.cache/stewart-cosim/kernel``)."""
    root = os.environ.get("STEWART_COSIM_CACHE")
    if root:
        return Path(root) / "kernel"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "stewart-cosim" / "kernel"


def build_kernel(out_dir: Optional[os.PathLike] = None) -> Path:
    """Compile the kernel (cached by source, flags and compiler) and return the library's path.

    Raises
    ------
    cosim.fmi.compile.CompilerNotFound, cosim.fmi.compile.CompileError
    """
    from cosim.fmi.compile import compile_shared

    return compile_shared([KERNEL_SOURCE], Path(out_dir) if out_dir is not None else cache_dir(), "stepping_kernel",
                          include_dirs=[KERNEL_HEADER.parent])


_lock = threading.Lock()
_loaded: dict = {}


def kernel_enabled() -> bool:
    """False when ``STEWART_COSIM_KERNEL`` is ``0`` (or ``false``, ``no``, ``off``)."""
    return os.environ.get("STEWART_COSIM_KERNEL", "1").strip().lower() not in ("0", "false", "no", "off")


def load_kernel():
    """The kernel library (a ``ctypes.CDLL`` with ``sk_run`` typed), compiling it on first use.

    Raises
    ------
    KernelUnavailable
        No C compiler, a failed compilation, or a library that does not load; the
        message says which, and the master then runs its Python loop.
    """
    with _lock:
        if "lib" in _loaded:
            return _loaded["lib"]
        if "error" in _loaded:
            raise KernelUnavailable(_loaded["error"])
        from cosim.fmi.compile import CompileError, CompilerNotFound

        try:
            path = build_kernel()
            lib = ctypes.CDLL(str(path))
            if lib.sk_version() != VERSION:
                raise KernelUnavailable(f"{path} is kernel version {lib.sk_version()}, not {VERSION}")
            for name, struct in (("sk_sizeof_plan", SkPlan), ("sk_sizeof_port", SkPort),
                                 ("sk_sizeof_discrete", SkDiscrete)):
                fn = getattr(lib, name)
                fn.restype = c_size_t
                if fn() != ctypes.sizeof(struct):
                    raise KernelUnavailable(f"{path}: {name} is {fn()}, the binding's is {ctypes.sizeof(struct)}")
            lib.sk_run.argtypes = [POINTER(SkPlan), c_int64, c_int64]
            lib.sk_run.restype = c_int64
        except (CompilerNotFound, CompileError, OSError) as e:
            _loaded["error"] = (f"the compiled stepping kernel is unavailable ({e}); the master runs its Python "
                                "loop (same results, more time per step)")
            raise KernelUnavailable(_loaded["error"]) from e
        except KernelUnavailable as e:
            _loaded["error"] = str(e)
            raise
        _loaded["lib"] = lib
        return lib


def exact_time_grid(a: int, b: int, den: int, k_last: int) -> bool:
    """True if ``(a + k b) / den`` is exact in int64 and double arithmetic for every k <= k_last."""
    limit = 2 ** 53
    return den < limit and abs(a) + abs(b) * max(k_last, 0) < limit


def stride_of(observers) -> int:
    """The greatest common divisor of the observers' ``step_stride`` (1 if none says)."""
    g = 0
    for o in observers:
        g = math.gcd(g, max(int(getattr(o, "step_stride", 1) or 1), 1))
    return g or 1
