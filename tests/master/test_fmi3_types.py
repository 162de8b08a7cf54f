"""FMI 3.0's scalar types in the master (cosim.fmi.fmi3), on the test FMU of types
(tests/master/fmi3_types/types3.c: ``T.y = gain * T.u + T.offset`` for Int64, UInt32, UInt64, Int8,
UInt8, Int16, UInt16 and Float32, arrays of Int64, UInt32 and UInt64, a Binary input, output and
parameter; its model description hand-written in build_types3.py).

The master's Integer is 32-bit signed (FMI 2.0's fmi2Integer): every value it holds passes to and
from each integer type exactly, and a value one side cannot hold is refused with the component,
the variable, the value and the range. Binary variables are left out of the component's variables
and anything naming them is refused as such. The expected outputs are the closed form above in
Python integers (and in numpy float32 for Float32, the C arithmetic's own type).
"""
from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import ssp as S
from cosim.errors import (ConnectionCheckError, FMICallError, ParameterBindingError, UnknownVariableError)
from cosim.fmi.fmi3 import UnsupportedFMI3Error

sys.path.insert(0, str(Path(__file__).parent / "fmi3_types"))
from build_types3 import MODEL_DESCRIPTION, build_types3  # noqa: E402
from cosim_testkit import make_system, write_package  # noqa: E402

pytestmark = pytest.mark.fmu

STEP = 0.25
INT32_MIN, INT32_MAX = -2 ** 31, 2 ** 31 - 1
#: the SSD connector type of each FMI 3.0 type (SSP 1.0 has Real, Integer, Boolean, String, Binary)
SSP_TYPE = {"Float32": "Real", "Float64": "Real", "Binary": "Binary", "Boolean": "Boolean", "String": "String"}
RANGE = {"int8": "-128 .. 127", "uint8": "0 .. 255", "int16": "-32768 .. 32767", "uint16": "0 .. 65535",
         "uint32": "0 .. 4294967295", "uint64": "0 .. 18446744073709551615"}


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    from fmpy.validation import validate_fmu

    path = build_types3(tmp_path_factory.mktemp("types3"))
    assert validate_fmu(str(path)) == []
    return path


@pytest.fixture
def system(tmp_path):
    """``system({"a": fmu, ...}, connections) -> .ssp`` whose SSD connectors are typed as SSP 1.0 types."""
    counter = itertools.count()

    def make(fmus, connections=(), **kw):
        structure = make_system(fmus, connections, step_size=STEP, **kw)
        for comp in structure.system.components:
            for c in comp.connectors:
                c.type = SSP_TYPE.get(c.type, "Integer")
        return write_package(tmp_path / f"system{next(counter)}", structure, fmus)

    return make


# --------------------------------------------------------------------------- exact values
#: type -> (u, offset): y = u + offset is at an end of the range the master and the type share
EDGES = {
    "int64": (INT32_MIN + 1000, -1000),  # negative, to int32's minimum
    "uint32": (INT32_MAX - 7, 7),  # to int32's maximum, 2**31 - 1
    "uint64": (INT32_MAX - 1, 1),
    "int8": (-100, -28),
    "uint8": (200, 55),
    "int16": (-32000, -768),
    "uint16": (65000, 535),
}


@pytest.mark.parametrize("t", list(EDGES), ids=list(EDGES))
def test_values_pass_through_the_master_exactly(fmu, system, t):
    u, offset = EDGES[t]
    ssp = system({"a": fmu, "b": fmu}, [(f"a.{t}.y", f"b.{t}.u")])
    with cosim.Simulation(ssp, stop_time=1.0, start_values={f"a.{t}.u": u, f"a.{t}.offset": offset}) as sim:
        res = sim.run()
    assert len(res) == 5
    np.testing.assert_array_equal(res[f"a.{t}.y"], u + offset)
    np.testing.assert_array_equal(res[f"b.{t}.y"], u + offset)  # into b's input and out again (offset 0)


@pytest.mark.parametrize("t", ["int64", "uint32", "uint64"])
def test_array_elements_pass_exactly_and_one_element_set_keeps_the_other(fmu, system, t):
    low = INT32_MIN + 5 if t == "int64" else 0
    with cosim.Simulation(system({"a": fmu}), stop_time=1.0,
                          start_values={f"a.{t}.uv[1]": low, f"a.{t}.uv[2]": INT32_MAX - 5,
                                        f"a.{t}.offset": 5 if t != "int64" else 0}) as sim:
        sim.step_until(0.5)
        sim.set_value(f"a.{t}.uv[1]", 12345)
        res = sim.run()
    early, late = res["time"] <= 0.5, res["time"] > 0.5
    offset = 5 if t != "int64" else 0
    np.testing.assert_array_equal(res[f"a.{t}.yv[1]"][early], low + offset)
    np.testing.assert_array_equal(res[f"a.{t}.yv[1]"][late], 12345 + offset)
    np.testing.assert_array_equal(res[f"a.{t}.yv[2]"], INT32_MAX - 5 + offset)


def test_a_value_set_while_running_reaches_the_fmu_exactly(fmu, system):
    with cosim.Simulation(system({"a": fmu}), stop_time=1.0) as sim:
        sim.step_until(0.5)
        sim.set_value("a.uint32.u", INT32_MAX)
        sim.set_value("a.int64.u", -987654321)
        res = sim.run()
        assert sim.get_value("a.uint32.y") == INT32_MAX
    late = res["time"] > 0.5
    np.testing.assert_array_equal(res["a.uint32.y"][late], INT32_MAX)
    np.testing.assert_array_equal(res["a.int64.y"][late], -987654321)
    np.testing.assert_array_equal(res["a.uint32.y"][~late], 0)


def test_float32_is_the_fmus_float32_arithmetic(fmu, system):
    # the FMU computes in float: 3 * float32(0.1) + float32(0.25), exactly as numpy's float32 does
    with cosim.Simulation(system({"a": fmu}), stop_time=0.5,
                          start_values={"a.gain": 3, "a.float32.u": 0.1, "a.float32.offset": 0.25}) as sim:
        res = sim.run()
    expected = np.float32(3) * np.float32(0.1) + np.float32(0.25)
    np.testing.assert_array_equal(res["a.float32.y"], float(expected))
    assert float(expected) != 3 * 0.1 + 0.25  # float32, not double


# --------------------------------------------------------------------------- what int32 cannot hold
@pytest.mark.parametrize("values,variable,value,function", [
    ({"a.uint32.u": 1500000000, "a.uint32.offset": 1500000000}, "uint32.y", 3000000000, "fmi3GetUInt32"),
    ({"a.gain": 2 ** 20, "a.int64.u": 2 ** 20}, "int64.y", 2 ** 40, "fmi3GetInt64"),
    ({"a.int64.u": INT32_MIN, "a.int64.offset": -1}, "int64.y", INT32_MIN - 1, "fmi3GetInt64"),
    ({"a.uint64.uv[2]": INT32_MAX, "a.uint64.offset": 1}, "uint64.yv[2]", 2 ** 31, "fmi3GetUInt64"),
], ids=["uint32-3e9", "int64-2**40", "int64-below-int32", "uint64-array-element"])
def test_an_fmu_value_beyond_int32_is_refused_at_initialization(fmu, system, values, variable, value, function):
    sim = cosim.Simulation(system({"a": fmu}), stop_time=1.0, start_values=values)
    with pytest.raises(FMICallError) as info:
        sim.run()
    e = info.value
    assert (e.component, e.function, e.time) == ("a", function, 0.0)
    assert f"{function} of component 'a' returned fmi3Error at t = 0.0 s" in str(e)
    assert (f"component 'a': variable {variable!r} ({function[7:]}) has the value {value}, which the master's "
            "Integer cannot hold: it is 32-bit signed, as FMI 2.0's fmi2Integer (-2147483648 .. 2147483647)") \
        in e.log[-1]
    sim.close()


def test_an_fmu_value_beyond_int32_after_a_step_is_refused_with_its_time(fmu, system):
    sim = cosim.Simulation(system({"a": fmu}), stop_time=1.0, start_values={"a.uint64.offset": 2})
    sim.step_until(0.5)
    sim.set_value("a.uint64.u", INT32_MAX - 1)  # y = 2**31, read after the step from 0.5 s
    with pytest.raises(FMICallError) as info:
        sim.run()
    e = info.value
    assert (e.component, e.function, e.time, e.step_index) == ("a", "fmi3GetUInt64", 0.75, 3)
    assert "variable 'uint64.y' (UInt64) has the value 2147483648" in e.log[-1]
    np.testing.assert_array_equal(e.result["time"], [0.0, 0.25, 0.5])
    np.testing.assert_array_equal(e.result["a.uint64.y"], 2)
    sim.close()


# --------------------------------------------------------------------------- what the FMU's type cannot hold
@pytest.mark.parametrize("variable,value", [
    ("uint32.u", -1), ("uint64.u", INT32_MIN), ("uint32.uv[2]", -7), ("int8.u", 128), ("uint8.u", 256),
    ("int16.u", -32769), ("uint16.u", -1), ("uint32.offset", -2),
], ids=["uint32", "uint64", "uint32-array", "int8", "uint8", "int16", "uint16", "parameter"])
def test_a_value_the_fmus_type_cannot_hold_is_refused_before_the_fmu_is_called(fmu, system, variable, value):
    t = variable.split(".")[0]
    type_name = {"uint32": "UInt32", "uint64": "UInt64", "int8": "Int8", "uint8": "UInt8", "int16": "Int16",
                 "uint16": "UInt16"}[t]
    sim = cosim.Simulation(system({"a": fmu}), stop_time=1.0, start_values={f"a.{variable}": value})
    with pytest.raises(FMICallError) as info:
        sim.run()
    e = info.value
    assert (e.component, e.function, e.time) == ("a", f"fmi3Set{type_name}", None)
    assert (f"component 'a': variable {variable!r} ({type_name}) cannot hold the value {value}: {type_name} holds "
            f"{RANGE[t]}; nothing was set") in e.log[-1]
    sim.close()


def test_a_connected_value_the_input_cannot_hold_is_refused_with_its_time(fmu, system):
    ssp = system({"a": fmu, "b": fmu}, [("a.int64.y", "b.uint64.u")])
    sim = cosim.Simulation(ssp, stop_time=1.0)
    sim.step_until(0.5)
    sim.set_value("a.int64.u", -5)
    with pytest.raises(FMICallError) as info:
        sim.run()
    e = info.value
    assert (e.component, e.function) == ("b", "fmi3SetUInt64") and e.time is not None and e.time >= 0.5
    assert "variable 'uint64.u' (UInt64) cannot hold the value -5: UInt64 holds 0 .. 18446744073709551615" \
        in e.log[-1]
    sim.close()


# --------------------------------------------------------------------------- start values of the FMU
@pytest.mark.parametrize("old,new,fragment", [
    ('name="uint32.offset" valueReference="5" causality="parameter" variability="fixed" start="0"',
     'name="uint32.offset" valueReference="5" causality="parameter" variability="fixed" start="4294967295"',
     "variable 'uint32.offset' (value reference 5, UInt32): start value 4294967295 does not fit the master's "
     "Integer: it is 32-bit signed"),
    ('name="int64.uv" valueReference="29" causality="input" variability="discrete" start="0 0"',
     'name="int64.uv" valueReference="29" causality="input" variability="discrete" start="0 -3000000000"',
     "variable 'int64.uv' (value reference 29, Int64): start value -3000000000 (element 2) does not fit"),
    ('name="int8.offset" valueReference="11" causality="parameter" variability="fixed" start="0"',
     'name="int8.offset" valueReference="11" causality="parameter" variability="fixed" start="200"',
     "variable 'int8.offset' (value reference 11, Int8): start value 200 is outside the range of Int8 "
     "(-128 .. 127)"),
], ids=["uint32", "int64-array", "int8"])
def test_a_start_value_the_master_cannot_carry_is_refused_at_set_up(fmu, system, tmp_path, old, new, fragment):
    assert old in MODEL_DESCRIPTION
    bad = build_types3(tmp_path, MODEL_DESCRIPTION.replace(old, new))
    with pytest.raises(UnsupportedFMI3Error) as info:
        cosim.Simulation(system({"a": bad}))
    assert str(info.value).startswith("component 'a': ") and fragment in str(info.value)


# --------------------------------------------------------------------------- Binary
def test_binary_variables_are_left_out_and_the_rest_of_the_fmu_runs(fmu, system):
    with cosim.Simulation(system({"a": fmu}), stop_time=0.5, start_values={"a.int16.u": -3}) as sim:
        md = sim.model_descriptions["a"]
        names = {v.name for v in md.modelVariables}
        assert not any(n.startswith("binary.") for n in names) and "int16.y" in names
        assert sorted(md.not_carried) == ["binary.blob", "binary.u", "binary.y"]
        res = sim.run()
    assert not any(n.startswith("a.binary") for n in res.dtype.names)
    np.testing.assert_array_equal(res["a.int16.y"], -3)


NOT_CARRIED = ("is a Binary variable, and Binary variables are not carried by this master (FMI 2.0, as the master "
               "sees components, has no Binary type)")


def test_a_connection_to_a_binary_variable_is_refused_naming_it(fmu, system):
    ssp = system({"a": fmu, "b": fmu}, [("a.binary.y", "b.binary.u"), ("a.int8.y", "b.int8.u")])
    with pytest.raises(ConnectionCheckError) as info:
        cosim.Simulation(ssp)
    problems = info.value.problems
    assert len(problems) == 2, problems
    assert problems[0] == f"connection a.binary.y -> b.binary.u: component 'a': variable 'binary.y' {NOT_CARRIED}" \
        ": it is left out of the component's variables and cannot be connected, bound or given a value"
    assert problems[1].startswith("connection a.binary.y -> b.binary.u: component 'b': variable 'binary.u' "
                                  + NOT_CARRIED)


@pytest.mark.parametrize("strict", [False, True], ids=["lenient", "strict"])
def test_a_parameter_binding_of_a_binary_variable_is_refused_naming_it(fmu, system, strict):
    binding = S.ParameterBinding(parameter_set=S.ParameterSet.from_dict("values", {"binary.blob": "00ff"}))
    ssp = system({"a": fmu}, bindings={"a": [binding]})
    with pytest.raises(ParameterBindingError) as info:
        cosim.Simulation(ssp, strict=strict)
    assert (info.value.component, info.value.variable) == ("a", "binary.blob")
    assert f"component 'a': variable 'binary.blob' {NOT_CARRIED}" in str(info.value)


def test_a_start_value_get_or_record_of_a_binary_variable_is_refused_naming_it(fmu, system):
    ssp = system({"a": fmu})
    with pytest.raises(ParameterBindingError, match=r"component 'a': variable 'binary.u' is a Binary variable"):
        cosim.Simulation(ssp, start_values={"a.binary.u": "0102"})
    with pytest.raises(UnknownVariableError) as info:
        cosim.Simulation(ssp, output=["a.int8.y", "a.binary.y"]).run()
    assert str(info.value).startswith(f"component 'a': variable 'binary.y' {NOT_CARRIED}")
    assert str(info.value).endswith("; it cannot be recorded.")
    with cosim.Simulation(ssp, stop_time=0.5) as sim:
        with pytest.raises(UnknownVariableError, match=r"component 'a': variable 'binary.y' is a Binary variable"):
            sim.get_value("a.binary.y")
        assert sim.get_value("a.int8.y") == 0
