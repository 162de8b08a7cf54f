"""Fuzzing start values: ``--set comp.var=value`` parsing, value conversion, the master's and the CLI's handling.

Contract: a value either converts to the variable's FMI type exactly or is refused
with :class:`ValueError` (:class:`~cosim.errors.ParameterBindingError` from the
master, naming the component and the variable); the command line answers every
``--set`` with an exit code and a message, never a traceback.
"""
from __future__ import annotations

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from cosim import Simulation
from stewart_cosim.cli import main
from cosim.errors import CosimError, ParameterBindingError, UnknownVariableError
from cosim.master.parameters import convert_value, parse_set_options
from fuzzkit import FAST, FAST_FEW, SLOW, SLOW_FEW, hostile_text, hostile_values, variable_names, write_fake_system

INT32 = (-2 ** 31, 2 ** 31 - 1)


# ----------------------------------------------------------------------------- parse_set_options
def check_parse(items):
    try:
        out = parse_set_options(items)
    except ValueError as e:
        bad = [i for i in items if "=" not in i or not i.partition("=")[0].strip()]
        assert bad and repr(bad[0]) in str(e), (items, str(e))
        return
    last = {}
    for i in items:
        name, _, value = i.partition("=")
        last[name.strip()] = value.strip()
    assert out == last


set_items = st.lists(st.one_of(hostile_text(), st.builds(lambda n, v: f"{n}={v}", variable_names(), hostile_text())),
                     max_size=5)


@FAST
@given(set_items)
@example(["=1"])
@example(["plant.x=1=2", "plant.x = 3 "])
@example([" =x", "a=1"])
def test_parse_set_options(items):
    check_parse(items)


@pytest.mark.slow
@SLOW
@given(set_items)
def test_parse_set_options_slow(items):
    check_parse(items)


# ----------------------------------------------------------------------------- convert_value
def check_convert(value, target, source, parse):
    try:
        out = convert_value(value, target, source, parse_strings=parse)
    except ValueError as e:
        assert str(e), "a refusal says why"
        return
    if target == "Real":
        assert type(out) is float
    elif target in ("Integer", "Enumeration"):
        assert type(out) is int and INT32[0] <= out <= INT32[1], out
    elif target == "Boolean":
        assert type(out) is bool
    else:
        assert type(out) is str


targets = st.sampled_from(["Real", "Integer", "Enumeration", "Boolean", "String", "Binary"])
sources = st.sampled_from([None, "Real", "Integer", "Boolean", "String"])


@FAST
@given(hostile_values(), targets, sources, st.booleans())
@example(10 ** 400, "Real", None, True)          # was OverflowError (int too large to convert to float)
@example(2 ** 31, "Integer", None, True)          # was accepted: wraps in fmi2SetInteger's 32-bit int
@example("2147483648", "Integer", None, True)     # the same from a command line
@example(-2 ** 31 - 1, "Enumeration", "Integer", False)
@example(1e10, "Integer", None, True)
@example("1e400", "Integer", None, True)
@example(complex(1, 0), "Real", None, True)
def test_convert_value(value, target, source, parse):
    check_convert(value, target, source, parse)


@pytest.mark.slow
@SLOW
@given(hostile_values(), targets, sources, st.booleans())
def test_convert_value_slow(value, target, source, parse):
    check_convert(value, target, source, parse)


def test_integer_range_is_named():
    with pytest.raises(ValueError, match=r"outside the 32-bit range"):
        convert_value(2 ** 31, "Integer")
    with pytest.raises(ValueError, match=r"too large"):
        convert_value(10 ** 400, "Real")
    assert convert_value(2 ** 31 - 1, "Integer") == 2 ** 31 - 1
    assert convert_value("-2147483648", "Integer") == -2 ** 31


# ----------------------------------------------------------------------------- the master and the CLI
@pytest.fixture(scope="module")
def fake_ssp(tmp_path_factory):
    return write_fake_system(tmp_path_factory.mktemp("fuzz_params") / "fake")


NAMES = ["src.gain", "src.n", "src.on", "src.mode", "dst.u[1]", "dst.k", "dst.c", "src.y[1]", "src.nope", "nope"]
names = st.one_of(st.sampled_from(NAMES), variable_names(),
                  st.builds(lambda c, n: f"{c}.{n}", st.sampled_from(["src", "dst"]), variable_names()))


def check_start_values(fake_ssp, values):
    try:
        sim = Simulation(fake_ssp, start_values=values)
    except (ParameterBindingError, UnknownVariableError) as e:
        named = e.variable if isinstance(e, ParameterBindingError) else e.name
        assert named is not None and (repr(named) in str(e) or named in str(e)), str(e)
        assert any(named in n for n in values), (named, values)
        return
    sim.close()


@FAST_FEW
@given(st.dictionaries(names, hostile_values(), min_size=1, max_size=3))
@example({"src.n": 2 ** 31})
@example({"src.gain": 10 ** 400})
@example({"dst.c": 1.0})
def test_start_values_in_the_master(fake_ssp, values):
    check_start_values(fake_ssp, values)


@pytest.mark.slow
@SLOW_FEW
@given(st.dictionaries(names, hostile_values(), min_size=1, max_size=3))
def test_start_values_in_the_master_slow(fake_ssp, values):
    check_start_values(fake_ssp, values)


def check_cli_set(fake_ssp, items, capsys):
    argv = ["params", "--ssp", str(fake_ssp)]
    for i in items:
        argv += ["--set", i]
    code = main(argv)  # an uncaught exception fails the test
    out, err = capsys.readouterr()
    if code == 0:
        return
    assert code in (2, 6, 7), (code, err)
    assert "error" in err and "Traceback" not in err, err


cli_items = st.lists(st.one_of(st.builds(lambda n, v: f"{n}={v}", names, hostile_text()), hostile_text()),
                     min_size=1, max_size=2).filter(lambda xs: all(not x.startswith("-") for x in xs))


@FAST_FEW
@given(items=cli_items)
@example(items=["src.n=2147483648"])
@example(items=["src.gain=" + "9" * 400])
@example(items=["src.on=2"])
@example(items=["dst.c=1"])
def test_cli_set(fake_ssp, items, capsys):
    check_cli_set(fake_ssp, items, capsys)


@pytest.mark.slow
@SLOW_FEW
@given(items=cli_items)
def test_cli_set_slow(fake_ssp, items, capsys):
    check_cli_set(fake_ssp, items, capsys)


def test_cli_names_the_variable_of_an_out_of_range_integer(fake_ssp, capsys):
    assert main(["params", "--ssp", str(fake_ssp), "--set", "src.n=2147483648"]) == 6
    err = capsys.readouterr().err
    assert "src.n" in err and "2147483648" in err and "32-bit" in err

