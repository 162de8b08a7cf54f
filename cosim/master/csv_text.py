"""CSV text of float64 blocks: C-accelerated, exact (``kernel/csv_text.c``), or Python's ``repr``.

:func:`format_block` writes a block of rows as CSV lines, every Real value with a
short decimal text that reads back to the identical double (the text of ``repr``,
rarely a digit or more longer, never inexact; the method and its error bound are in
``csv_text.c``), Integer and Boolean columns as integers. The C library is compiled
on first use into the kernel's cache folder, as the stepping kernel is
(:mod:`cosim.master.kernel`); without a C compiler, or with ``STEWART_COSIM_KERNEL=0``,
the same text comes from Python's ``repr`` (about 1 us per value instead of about
0.05 us: ``benchmarks/bench_csv.py``).
"""
from __future__ import annotations

import ctypes
import logging
import sys
import threading
from ctypes import c_char, c_size_t, c_void_p
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

__all__ = ["CSV_TEXT_SOURCE", "format_block", "format_block_python", "load_csv_text", "csv_text_available",
           "BlockFormatter"]

_log = logging.getLogger("cosim.master.csv_text")

CSV_TEXT_SOURCE = Path(__file__).with_name("kernel") / "csv_text.c"
VERSION = 1

_lock = threading.Lock()
_loaded: dict = {}


def load_csv_text():
    """The C formatter (a ``ctypes.CDLL``), compiled on first use; ``None`` if unavailable.

    Unavailable: ``STEWART_COSIM_KERNEL=0``, no C compiler, a failed compilation, or a
    platform whose ``long double`` has fewer than 64 significand bits. The reason is
    logged once (debug level) and :func:`format_block` uses Python's ``repr``.
    """
    with _lock:
        if "lib" in _loaded:
            return _loaded["lib"]
        from cosim.fmi.compile import CompileError, CompilerNotFound, compile_shared
        from cosim.master.kernel import cache_dir, kernel_enabled

        lib = None
        try:
            if not kernel_enabled():
                raise OSError("STEWART_COSIM_KERNEL=0")
            path = compile_shared([CSV_TEXT_SOURCE], cache_dir(), "csv_text",
                                  libraries=() if sys.platform == "win32" else ("m",))
            lib = ctypes.CDLL(str(path))
            if lib.ct_version() != VERSION:
                raise OSError(f"{path} is version {lib.ct_version()}, not {VERSION}")
            if not lib.ct_available():
                raise OSError("long double has fewer than 64 significand bits here")
            lib.ct_max_field.restype = c_size_t
            lib.ct_format_block.argtypes = [c_void_p, c_size_t, c_size_t, c_void_p, c_char, c_void_p]
            lib.ct_format_block.restype = c_size_t
            lib.ct_init()
        except (CompilerNotFound, CompileError, OSError) as e:
            _log.debug("CSV values formatted in Python (repr): the C formatter is unavailable (%s)", e)
            lib = None
        _loaded["lib"] = lib
        return lib


def csv_text_available() -> bool:
    """True if :func:`format_block` runs in C."""
    return load_csv_text() is not None


def format_block_python(block: np.ndarray, int_columns: Sequence[int] = (), delimiter: str = ",") -> bytes:
    """The CSV lines of ``block`` (rows x columns, float64) with ``repr`` per value."""
    rows = block.tolist()
    if int_columns:
        for row in rows:
            for j in int_columns:
                row[j] = int(row[j])
    return "".join(delimiter.join(map(repr, row)) + "\n" for row in rows).encode("utf-8")


class BlockFormatter:
    """Format blocks of a fixed column count, reusing one output buffer.

    Parameters
    ----------
    columns : int
        Values per row.
    int_columns : sequence of int
        Columns written as integers (Integer, Boolean, Enumeration variables).
    delimiter : str
        One ASCII character.
    use_c : bool, optional
        ``False`` forces Python's ``repr`` (default: C when available).
    """

    def __init__(self, columns: int, int_columns: Sequence[int] = (), delimiter: str = ",",
                 use_c: Optional[bool] = None):
        self.columns = int(columns)
        self.int_columns = list(int_columns)
        self.delimiter = delimiter
        lib = load_csv_text() if use_c is not False and len(delimiter.encode()) == 1 else None
        self._lib = lib
        self._is_int = np.zeros(max(self.columns, 1), dtype=np.uint8)
        self._is_int[self.int_columns] = 1
        self._out = np.zeros(0, dtype=np.uint8)

    @property
    def in_c(self) -> bool:
        """True if this formatter runs in C."""
        return self._lib is not None

    def __call__(self, block: np.ndarray) -> bytes:
        """The CSV lines (bytes, ``\\n``-terminated) of ``block``, shape ``(rows, columns)``."""
        if self._lib is None:
            return format_block_python(block, self.int_columns, self.delimiter)
        block = np.ascontiguousarray(block, dtype=np.float64)
        rows = block.shape[0]
        need = rows * (self.columns * self._lib.ct_max_field() + 1)
        if self._out.shape[0] < need:
            self._out = np.zeros(need, dtype=np.uint8)
        n = self._lib.ct_format_block(block.ctypes.data, rows, self.columns, self._is_int.ctypes.data,
                                      self.delimiter.encode(), self._out.ctypes.data)
        return self._out[:n].tobytes()


def format_block(block: np.ndarray, int_columns: Sequence[int] = (), delimiter: str = ",",
                 use_c: Optional[bool] = None) -> bytes:
    """The CSV lines of ``block`` (see :class:`BlockFormatter`)."""
    block = np.atleast_2d(np.asarray(block, dtype=np.float64))
    return BlockFormatter(block.shape[1], int_columns, delimiter, use_c)(block)
