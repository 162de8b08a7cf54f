"""The CSV recorder's value formatter (cosim/master/kernel/csv_text.c): exact, and repr's text."""
from __future__ import annotations

import numpy as np
import pytest

from cosim.master.csv_text import BlockFormatter, csv_text_available, format_block

pytestmark = pytest.mark.skipif(not csv_text_available(), reason="the C formatter needs a C compiler")

RNG = np.random.default_rng(20)


def _random_doubles(n: int) -> np.ndarray:
    """Every finite double equally likely by bit pattern: all exponents, subnormals, both signs."""
    x = RNG.integers(0, 2 ** 64, n, dtype=np.uint64, endpoint=False).view(np.float64)
    return x[np.isfinite(x)]


EDGES = np.array([0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 2.225073858507201e-308,
                  1.7976931348623157e308, 1e-5, 1e-4, 1.234e-4, 9.999e-5, 1e15, 1e16, 9999999999999998.0,
                  123456789012345678.0, 0.1, 0.2, 0.3, 1 / 3, 2 / 3, 1.0, 100.0, 1e22, 1e23, 9.999999999999999e22,
                  2.0 ** 53, 2.0 ** 53 + 2, 0.1 + 0.2])
POWERS_OF_TWO = np.array([2.0 ** k for k in range(-1074, 1024)])
BELOW_POWERS_OF_TWO = np.nextafter(POWERS_OF_TWO[POWERS_OF_TWO > 5e-324], 0)


def _texts(values: np.ndarray) -> list:
    return format_block(values.reshape(-1, 1)).decode().splitlines()


@pytest.mark.parametrize("values", [
    pytest.param(_random_doubles(200_000), id="random-bit-patterns"),
    pytest.param(EDGES, id="edges"),
    pytest.param(POWERS_OF_TWO, id="powers-of-two"),
    pytest.param(BELOW_POWERS_OF_TWO, id="below-powers-of-two"),
    pytest.param(RNG.standard_normal(50_000), id="normal"),
    pytest.param(RNG.standard_normal(50_000) * 1e-21, id="normal-1e-21"),
])
def test_every_value_reads_back_to_the_identical_double_and_is_no_longer_than_repr(values):
    texts = _texts(values)
    back = np.array([float(s) for s in texts])
    np.testing.assert_array_equal(back.view(np.uint64), values.view(np.uint64))  # bit for bit, -0.0 too
    reprs = [repr(float(v)) for v in values]
    assert max(len(t) - len(r) for t, r in zip(texts, reprs)) <= 0
    # the same text as repr but where two texts of 16 or 17 digits both read back (repr takes the nearer)
    differ = [(t, r) for t, r in zip(texts, reprs) if t != r]
    assert len(differ) <= 0.002 * len(values)
    assert all(_significant_digits(t) == _significant_digits(r) >= 16 for t, r in differ), differ[:5]


def _significant_digits(text: str) -> int:
    return len(text.lstrip("-").partition("e")[0].replace(".", "").lstrip("0"))


@pytest.mark.parametrize("values", [
    pytest.param(np.arange(20001) * 5e-4, id="time-grid"),
    pytest.param(np.arange(-1000, 1000) / 8, id="eighths"),
    pytest.param(np.array([1e-5, 1e-4, 1e15, 1e16, 1e22, 1e23, 0.1, 0.3, 100.0]), id="repr-layout"),
    pytest.param(np.array([np.inf, -np.inf, 0.0, -0.0]), id="inf-zero"),
])
def test_short_values_have_repr_text(values):
    assert _texts(values) == [repr(float(v)) for v in values]


def test_nan():
    assert _texts(np.array([np.nan])) == ["nan"]


def test_integer_columns_and_delimiter():
    block = np.array([[0.5, 3.0, 1.0, -2.0], [1.0, -7.0, 0.0, 2147483647.0]])
    text = BlockFormatter(4, int_columns=[1, 2, 3], delimiter=";")(block).decode()
    assert text == "0.5;3;1;-2\n1.0;-7;0;2147483647\n"
    assert BlockFormatter(4, [1, 2, 3], ";", use_c=False)(block).decode() == text
