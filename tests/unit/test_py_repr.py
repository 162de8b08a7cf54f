"""``fmus/native/py_repr.h`` writes doubles and lists as Python's ``repr`` does: the native plant's
refusals quote values in its Python twin's words. Checked against ``repr`` itself over the doubles
whose layout changes (powers of ten at repr's switch to exponents, signed zeros, subnormals, the
largest double, non-finite values) and over random bit patterns."""
from __future__ import annotations

import ctypes
import math
import random
import struct
from pathlib import Path

import pytest

NATIVE = Path(__file__).resolve().parents[2] / "fmus" / "native"

DRIVER = r"""
#include "py_repr.h"
#if defined(_WIN32)
#define API __declspec(dllexport)
#else
#define API __attribute__((visibility("default")))
#endif
API void repr_double(double x, char *out, int n) { py_repr_double(x, out, (size_t)n); }
API void repr_list(const double *x, int rows, int cols, char *out, int n) { py_repr_list(x, rows, cols, out, (size_t)n); }
"""


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    from cosim.fmi.compile import CompilerNotFound, compile_shared

    d = tmp_path_factory.mktemp("py_repr")
    (d / "driver.c").write_text(DRIVER)
    try:
        path = compile_shared([d / "driver.c"], d, "py_repr", include_dirs=[NATIVE], libraries=["m"])
    except CompilerNotFound as e:
        pytest.skip(str(e))
    lib = ctypes.CDLL(str(path))
    lib.repr_double.argtypes = [ctypes.c_double, ctypes.c_char_p, ctypes.c_int]
    lib.repr_list.argtypes = [ctypes.POINTER(ctypes.c_double), ctypes.c_int, ctypes.c_int, ctypes.c_char_p,
                              ctypes.c_int]
    return lib


def _c_repr(lib, x: float) -> str:
    buf = ctypes.create_string_buffer(64)
    lib.repr_double(x, buf, len(buf))
    return buf.value.decode()


EDGES = [0.0, -0.0, 1.0, -1.0, 0.1, 1 / 3, 2 / 3, 1000.0, 12345.678, 1e-4, 1e-5, 1.5e-5, 9.999e-5, 1e15, 1e16,
         9.999999999999999e15, 1.5e16, 123456789012345678.0, 1e22, 5e-324, 2.2250738585072014e-308,
         1.7976931348623157e308, 0.30000000000000004, 48000.0, 0.4000000000000001, math.inf, -math.inf, math.nan]


@pytest.mark.parametrize("x", EDGES, ids=[repr(x) for x in EDGES])
def test_edge_values_read_as_repr_writes_them(lib, x):
    assert _c_repr(lib, x) == repr(x)


def test_random_doubles_read_as_repr_writes_them(lib):
    rng = random.Random(20261225)
    values = [struct.unpack("<d", struct.pack("<Q", rng.getrandbits(64)))[0] for _ in range(4000)]
    values += [rng.uniform(-10, 10) * 10.0 ** rng.randint(-8, 20) for _ in range(4000)]
    bad = [(repr(x), _c_repr(lib, x)) for x in values if _c_repr(lib, x) != repr(x)]
    assert not bad, bad[:5]


def test_lists_read_as_repr_writes_them(lib):
    m = [[0.041, -0.0, math.nan], [1e-7, 3e20, 0.044]]
    flat = (ctypes.c_double * 6)(*[x for row in m for x in row])
    buf = ctypes.create_string_buffer(256)
    lib.repr_list(flat, 2, 3, buf, len(buf))
    assert buf.value.decode() == repr(m)
    lib.repr_list(flat, 6, 0, buf, len(buf))
    assert buf.value.decode() == repr([x for row in m for x in row])
    lib.repr_list(flat, 6, 0, buf, 10)  # cut short, terminated
    assert buf.value.decode() == repr([x for row in m for x in row])[:9]
