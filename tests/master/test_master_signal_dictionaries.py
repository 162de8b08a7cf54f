"""Signal dictionaries: ``ssd:SignalDictionaries`` and ``ssd:SignalDictionaryReference`` (SSP 1.0, 5.3.5).

An output connected to a reference's connector writes that dictionary entry; a reference's
connector connected to an input reads it; every reference to the dictionary shares its
entries, in the system that defines it and in the systems nested in that one. The master
runs the system flattened into direct connections from each entry's writer to its readers.
"""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from cosim import Simulation
from cosim import ssp as S
from cosim.errors import SSPError
from cosim_testkit import connectors_from_fmu

SSB = """<?xml version="1.0" encoding="UTF-8"?>
<ssb:SignalDictionary xmlns:ssb="http://ssp-standard.org/SSP1/SystemStructureSignalDictionary"
                      xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0">
  <ssb:DictionaryEntry name="time"><ssc:Real/></ssb:DictionaryEntry>
  <ssb:DictionaryEntry name="spare"><ssc:Real/></ssb:DictionaryEntry>
</ssb:SignalDictionary>
"""


def _structure(fmus, source=None, writer_entry="time", reader_dictionary="bus", second_writer=False):
    """The source writes ``bus.time`` through reference ``w`` at the top; the gain, in the nested
    system ``sub``, reads it through reference ``r`` (the dictionary is the top level's)."""
    entry_in = S.Connector(writer_entry, "input", "Real")
    entry_out = S.Connector("time", "output", "Real")
    src = S.Component("src", "resources/src.fmu", connectors=connectors_from_fmu(fmus["source"]))
    gain = S.Component("gain", "resources/gain.fmu", connectors=connectors_from_fmu(fmus["gain"]))
    sub = S.System("sub", components=[gain],
                   references=[S.SignalDictionaryReference("r", reader_dictionary, [entry_out])],
                   connections=[S.Connection("r", "time", "gain", "u")])
    comps = [src]
    conns = [S.Connection("src", "y", "w", writer_entry)]
    if second_writer:
        integ = S.Component("integ", "resources/integ.fmu", connectors=connectors_from_fmu(fmus["integrator"]))
        comps.append(integ)
        conns.append(S.Connection("integ", "x", "w", writer_entry))
    dictionary = (S.SignalDictionary("bus", source=source) if source else
                  S.SignalDictionary("bus", entries=[S.DictionaryEntry("time"), S.DictionaryEntry("spare")]))
    top = S.System("top", components=comps, systems=[sub], connections=conns,
                   references=[S.SignalDictionaryReference("w", "bus", [entry_in])],
                   signal_dictionaries=[dictionary])
    return S.SystemStructure("dict", top, default_experiment=S.DefaultExperiment(),
                             generation_tool="stewart-cosim tests")


def _package(tmp_path, fmus, structure, ssb=None):
    folder = tmp_path / "pkg"
    (folder / "resources").mkdir(parents=True)
    for name, key in (("src", "source"), ("gain", "gain"), ("integ", "integrator")):
        shutil.copy(fmus[key], folder / "resources" / f"{name}.fmu")
    if ssb is not None:
        (folder / "resources" / "bus.ssb").write_text(ssb)
    S.write_ssd(structure, folder / "SystemStructure.ssd")
    return folder


@pytest.mark.parametrize("where", ["inline", "ssb"])
def test_an_entry_joins_its_writer_to_its_readers_across_levels(tmp_path, fmus, where):
    structure = _structure(fmus, source="resources/bus.ssb" if where == "ssb" else None)
    folder = _package(tmp_path, fmus, structure, ssb=SSB if where == "ssb" else None)
    assert S.validate_ssp(folder) == []
    read = S.read_ssd(folder)
    assert [(c.start, c.end) for c in read.system.connections] == [("src.y", "sub.gain.u")]
    assert [d.name for d in read.nested_system.signal_dictionaries] == ["bus"]
    assert [e.name for e in read.nested_system.signal_dictionaries[0].entries] == ["time", "spare"]
    with Simulation(folder, step_size=0.1, start_values={"sub.gain.k": 2.0, "sub.gain.bias": 0.5},
                    output=["src.y", "sub.gain.u", "sub.gain.y"]) as sim:
        sim.step_until(0.5)
        r = sim.result
    # the gain reads the entry the source writes: the source's value at the start of each step (a pure
    # source steps last, cosim.master.coupling.stepping_order), as through a direct connection
    assert np.array_equal(r["sub.gain.u"][1:], r["src.y"][:-1]) and r["src.y"][-1] == pytest.approx(0.5)
    assert np.allclose(r["sub.gain.y"][1:], 2.0 * r["sub.gain.u"][1:] + 0.5)


def test_the_dictionary_is_written_back_as_read(tmp_path, fmus):
    folder = _package(tmp_path, fmus, _structure(fmus, source="resources/bus.ssb"), ssb=SSB)
    first = S.read_ssd(folder)
    S.write_ssd(first, tmp_path / "again.ssd")
    shutil.copy(tmp_path / "again.ssd", folder / "SystemStructure.ssd")
    again = S.read_ssd(folder)
    assert again.nested_system.signal_dictionaries[0].source == "resources/bus.ssb"
    assert [r.name for r in again.nested_system.references] == ["w"]
    assert [r.name for r in again.nested_system.systems[0].references] == ["r"]
    assert [(c.start, c.end) for c in again.system.connections] == [(c.start, c.end) for c in first.system.connections]
    assert S.validate_ssd(tmp_path / "again.ssd") == []


@pytest.mark.parametrize("change, message", [
    (dict(reader_dictionary="nope"), "names the dictionary 'nope', which neither system 'sub' nor an enclosing one "
                                     "defines (there are bus)"),
    (dict(writer_entry="tyme"), "the dictionary 'bus' has no entry 'tyme' (it has time, spare)"),
    (dict(second_writer=True), "connected connectors with more than one source: integ.x, src.y"),
])
def test_what_does_not_add_up_is_refused_naming_it(tmp_path, fmus, change, message):
    folder = _package(tmp_path, fmus, _structure(fmus, **change))
    with pytest.raises(SSPError) as e:
        S.read_ssd(folder)
    assert message in str(e.value)


def test_a_dictionary_of_another_type_is_refused(tmp_path, fmus):
    folder = _package(tmp_path, fmus, _structure(fmus, source="resources/bus.ssb"), ssb=SSB)
    ssd = folder / "SystemStructure.ssd"
    ssd.write_text(ssd.read_text().replace('<ssd:SignalDictionary name="bus"',
                                           '<ssd:SignalDictionary name="bus" type="text/csv"'))
    with pytest.raises(SSPError, match="signal dictionary 'bus' has type 'text/csv'; only "
                                       "application/x-ssp-signal-dictionary is supported"):
        S.read_ssd(folder)


def test_validate_checks_the_ssb_and_that_it_is_there(tmp_path, fmus):
    folder = _package(tmp_path, fmus, _structure(fmus, source="resources/bus.ssb"),
                      ssb=SSB.replace('version="1.0"', ""))
    problems = S.validate_ssp(folder)
    assert any("bus.ssb" in p and "version" in p for p in problems), problems
    (folder / "resources" / "bus.ssb").unlink()
    problems = S.validate_ssp(folder)
    assert any("signal dictionary 'bus' 'resources/bus.ssb' is not in the package" in p for p in problems), problems
