"""Fuzzing what the master reads from model descriptions: variables, units, causality, connectors, names.

Fake FMUs (a ``modelDescription.xml`` and nothing else, :mod:`fuzzkit`) with random
variables (names with dots, brackets and commas; every type, causality,
variability and ``initial``; odd start values and units) are wired by an SSD whose
connectors and connections are drawn from those variables and then disturbed
(kind, type, unit changed; names that exist nowhere). The master's set-up
(:class:`cosim.Simulation`: model descriptions, connection checks, parameter
resolution, stepping order, recording layout; nothing instantiated), the
validation report (:func:`stewart_cosim.inspection.check_system` without initialization)
and the parameter table must either work or raise the project's typed errors
(:class:`~cosim.errors.CosimError`), never anything else.
"""
from __future__ import annotations

import pytest
from hypothesis import example, given
from hypothesis import strategies as st

from cosim import Simulation
from cosim import ssp as S
from cosim.errors import ConnectionCheckError, CosimError
from stewart_cosim.inspection import check_system, parameter_table
from fuzzkit import (CAUSALITIES, FAST_FEW, SLOW_FEW, TYPES, VARIABILITIES, hostile_text, model_description_xml,
                     variable_names, write_fake_fmu)

UNITS = ["m", "mm", "rad", "N", "1", "s", "m/s", "", "unknown"]
UNIT_DEFS = [{"name": "m", "m": 1}, {"name": "mm", "m": 1, "factor": 0.001}, {"name": "rad", "rad": 1},
             {"name": "N", "kg": 1, "m": 1, "s": -2}, {"name": "s", "s": 1}]


@st.composite
def variable(draw):
    t = draw(st.sampled_from(TYPES))
    start = draw(st.one_of(st.none(), st.sampled_from({"Real": ["0", "1.5", "1e400", "nan"], "Integer": ["0", "-3"],
                                                       "Enumeration": ["1"], "Boolean": ["true", "0"],
                                                       "String": ["", "x"]}[t])))
    if draw(st.integers(0, 9)) == 0:  # now and then a start value of any kind
        start = draw(st.one_of(hostile_text(12), st.sampled_from(["true", "1.5", "-3"])))
    return {"name": draw(variable_names()), "type": t,
            "causality": draw(st.one_of(st.none(), st.sampled_from(CAUSALITIES))),
            "variability": draw(st.one_of(st.none(), st.sampled_from(VARIABILITIES))),
            "initial": draw(st.one_of(st.none(), st.sampled_from(["exact", "approx", "calculated"]))),
            "start": start, "unit": draw(st.one_of(st.none(), st.sampled_from(UNITS)))}


def clean(text: str) -> str:
    """What XML can hold (lxml refuses the rest when the file is written)."""
    return "".join(ch for ch in text if ch in "\t\n\r" or (0x20 <= ord(ch) and not 0xD800 <= ord(ch) <= 0xDFFF
                                                          and ch not in "\ufffe\uffff"))


@st.composite
def fake_system(draw):
    comps = {}
    for cname in draw(st.lists(st.sampled_from(["a", "b", "c"]), min_size=1, max_size=3, unique=True)):
        vs = draw(st.lists(variable(), min_size=1, max_size=6))
        for v in vs:
            v["name"] = clean(v["name"]) or "x"
            if isinstance(v["start"], str):
                v["start"] = clean(v["start"])
        units = draw(st.lists(st.sampled_from(UNIT_DEFS), max_size=4, unique_by=lambda u: u["name"]))
        comps[cname] = (vs, units)
    connectors, connections = {}, []
    for cname, (vs, _) in comps.items():
        cs = []
        for v in vs:
            if draw(st.integers(0, 4)) == 0:
                continue  # no connector declared for it
            kind = v["causality"] if v["causality"] in S.CONNECTOR_KINDS else "input"
            if draw(st.integers(0, 5)) == 0:
                kind = draw(st.sampled_from(S.CONNECTOR_KINDS))
            t = draw(st.one_of(st.just("Integer" if v["type"] == "Enumeration" else v["type"]), st.none(),
                               st.sampled_from(["Real", "Integer", "Boolean", "String"])))
            unit = v["unit"] if t == "Real" and draw(st.booleans()) else (
                draw(st.sampled_from(UNITS)) if t == "Real" and draw(st.integers(0, 4)) == 0 else None)
            cs.append(S.Connector(v["name"], kind, t, unit or None))
        connectors[cname] = cs
    endpoints = [(c, v["name"]) for c, (vs, _) in comps.items() for v in vs] + [("a", "nothing[1]"), ("zz", "y")]
    for _ in range(draw(st.integers(0, 4))):
        (ea, ca), (eb, cb) = draw(st.sampled_from(endpoints)), draw(st.sampled_from(endpoints))
        lt = None
        if draw(st.integers(0, 3)) == 0:
            lt = S.LinearTransformation(draw(st.sampled_from([1.0, 0.001, 1000.0, 0.0, -1.0])),
                                        draw(st.sampled_from([0.0, 1.0])))
        connections.append(S.Connection(ea, ca, eb, cb, transformation=lt,
                                        suppress_unit_conversion=draw(st.integers(0, 5)) == 0))
    order = draw(st.one_of(st.none(), st.lists(st.sampled_from(["a", "b", "c", "d"]), max_size=4)))
    return comps, connectors, connections, order


def write_system(folder, comps, connectors, connections, order):
    folder.mkdir(parents=True, exist_ok=True)
    components = []
    for cname, (vs, units) in comps.items():
        write_fake_fmu(folder / "resources" / f"{cname}.fmu", vs, units)
        components.append(S.Component(cname, f"resources/{cname}.fmu", connectors=connectors[cname]))
    system = S.System("fuzz", components=components, connections=connections)
    structure = S.SystemStructure("fuzz", system)
    if order is not None:
        structure.annotations.append(S.master_annotation(order=order))
    S.write_ssd(structure, folder / "SystemStructure.ssd")
    return folder


def check_setup(folder):
    try:
        sim = Simulation(folder, record=True)
    except CosimError as e:
        assert str(e)
        if isinstance(e, ConnectionCheckError):
            assert e.problems and all(isinstance(p, str) and p for p in e.problems)
    else:
        # what was accepted is consistent: every link joins an output (or system input) to an input
        for link in sim.links:
            assert link.source != link.target
        assert sorted(sim.order) == sorted(sim.component_names)
        assert sim.layout is not None
        sim.close()
    report = check_system(folder, build_dir=folder / "build", initialize=False)
    assert all(isinstance(p, str) for p in report.problems)
    try:
        parameter_table(folder)
    except CosimError:
        pass


@FAST_FEW
@given(fake_system())
@example(({"a": ([{"name": "y[1]", "type": "Real", "causality": "output", "unit": "m"}], []),
           "b": ([{"name": "u[1]", "type": "Real", "causality": "input", "unit": "mm"}],
                 [{"name": "mm", "m": 1, "factor": 0.001}])},
          {"a": [S.Connector("y[1]", "output", "Real", "m")], "b": [S.Connector("u[1]", "input", "Real", "mm")]},
          [S.Connection("a", "y[1]", "b", "u[1]", transformation=S.LinearTransformation(0.001, 0.0))], None))
@example(({"a": ([{"name": "x", "type": "Real", "causality": "parameter", "start": "1e400"}], [])},
          {"a": []}, [], None))
@example(({"a": ([{"name": "n", "type": "Integer", "causality": "parameter", "start": "99999999999"}], [])},
          {"a": []}, [], None))
@example(({"a": ([{"name": "y", "type": "Real", "causality": "output"},
                  {"name": "y", "type": "Real", "causality": "input"}], [])},
          {"a": [S.Connector("y", "output", "Real")]}, [S.Connection("a", "y", "a", "y")], None))
def test_master_setup(tmp_path_factory, system):
    check_setup(write_system(tmp_path_factory.mktemp("md"), *system))


@pytest.mark.slow
@SLOW_FEW
@given(fake_system())
def test_master_setup_slow(tmp_path_factory, system):
    check_setup(write_system(tmp_path_factory.mktemp("md"), *system))


BROKEN_MODEL_DESCRIPTIONS = {
    "not XML": b"not xml at all",
    "empty": b"",
    "FMI 1.0": b'<fmiModelDescription fmiVersion="1.0" modelName="x" modelIdentifier="x" guid="g"/>',
    "FMI 3.0": b'<fmiModelDescription fmiVersion="3.0" modelName="x" instantiationToken="g"><CoSimulation '
               b'modelIdentifier="x"/></fmiModelDescription>',
    "valueReference not a number": model_description_xml(
        [{"name": "y", "type": "Real", "causality": "output", "vr": "abc"}]),
    "Integer start beyond 32 bits": model_description_xml([{"name": "n", "type": "Integer", "causality": "parameter",
                                                            "variability": "fixed", "start": "99999999999"}]),
    "Boolean start not a Boolean": model_description_xml([{"name": "b", "type": "Boolean", "causality": "input",
                                                           "start": "maybe"}]),
    "unknown type element": model_description_xml([{"name": "y", "type": "Float64", "causality": "output"}]),
    "start not a number": model_description_xml([{"name": "y", "type": "Real", "causality": "parameter",
                                                  "variability": "fixed", "start": "abc"}]),
    "BaseUnit exponent not an integer": model_description_xml(
        [{"name": "y", "type": "Real", "causality": "output", "unit": "m"}], [{"name": "m", "m": "one"}]),
}


@pytest.mark.parametrize("md", list(BROKEN_MODEL_DESCRIPTIONS.values()), ids=list(BROKEN_MODEL_DESCRIPTIONS))
def test_broken_model_description_is_a_cosim_error(tmp_path, md):
    write_fake_fmu(tmp_path / "resources" / "a.fmu", [], model_description=md)
    structure = S.SystemStructure("x", S.System("x", components=[S.Component("a", "resources/a.fmu")]))
    S.write_ssd(structure, tmp_path / "SystemStructure.ssd")
    with pytest.raises(CosimError, match="'a'"):
        Simulation(tmp_path).close()
    check_setup(tmp_path)
