"""Nested systems (SSP 1.0 ``ssd:System`` inside ``ssd:Elements``): read, flattened, run.

Each system here has a value known in closed form, with the project's fake slaves
(``source``: y = t; ``gain``: y_{k+1} = k u_k + bias, bias an input that starts at 5):

- a signal from two levels down, through two nested systems' output connectors, with a
  LinearTransformation at the innermost and at the top level: ``u = 3 (2 t + 1) - 0.5``;
- the same gain two levels down, fed from the top through input connectors;
- parameter bindings at three levels, the higher level winning (SSP 1.0);
- a nested system's parameter connector bound at the top, feeding the gain's ``k``
  through a LinearTransformation; on a chain of parameter connectors the outermost
  one's value flows in;
- names with the path (``Sub.Inner.gain.y``) in the results and in ``start_values``;
- the SSD written back nested, read again to the same flat system.
"""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from cosim import Simulation, simulate_ssp
from cosim import ssp as S
from cosim.errors import SSPError
from cosim.ssp.read import _structure_from_element
from cosim.ssp.xmlutil import _parse_xml

from cosim_testkit import connectors_from_fmu

pytestmark = pytest.mark.fmu
H = 1e-3
N = 10


def _component(name, fmu, kind, bindings=()):
    return S.Component(name, f"resources/{kind}.fmu", connectors=connectors_from_fmu(fmu),
                       parameter_bindings=list(bindings))


def _binding(values, prefix=""):
    return S.ParameterBinding(prefix=prefix, parameter_set=S.ParameterSet.from_dict("values", values))


def _pack(tmp_path, fmus, top, name="nested"):
    folder = tmp_path / name
    (folder / "resources").mkdir(parents=True)
    for kind in ("source", "gain"):
        shutil.copy(fmus[kind], folder / "resources" / f"{kind}.fmu")
    structure = S.SystemStructure(name=name, system=top, generation_tool="stewart-cosim tests")
    S.write_ssd(structure, folder / "SystemStructure.ssd")
    return S.pack_ssp(folder.with_suffix(".ssp"), folder)


def _out(name):
    return S.Connector(name, "output", "Real")


def _in(name):
    return S.Connector(name, "input", "Real")


def test_a_signal_up_through_two_levels_composes_the_transformations(tmp_path, fmus):
    inner = S.System("Inner", components=[_component("src", fmus["source"], "source")], connectors=[_out("y_out")],
                     connections=[S.Connection("src", "y", None, "y_out",
                                               transformation=S.LinearTransformation(2.0, 1.0))])
    sub = S.System("Sub", systems=[inner], connectors=[_out("y")],
                   connections=[S.Connection("Inner", "y_out", None, "y")])
    top = S.System("Top", systems=[sub], components=[_component("gain", fmus["gain"], "gain")],
                   connections=[S.Connection("Sub", "y", "gain", "u",
                                             transformation=S.LinearTransformation(3.0, -0.5))])
    ssp = _pack(tmp_path, fmus, top)
    structure = S.read_ssd(ssp)
    assert [c.name for c in structure.system.components] == ["Sub.Inner.src", "gain"]
    (c,) = structure.system.connections
    assert (c.start, c.end) == ("Sub.Inner.src.y", "gain.u")
    assert (c.transformation.factor, c.transformation.offset) == (6.0, 2.5)
    res = simulate_ssp(ssp, stop_time=N * H, step_size=H, start_values={"gain.bias": 0.0})
    t = res["time"]
    np.testing.assert_allclose(res["Sub.Inner.src.y"], t, rtol=1e-15, atol=1e-18)  # y = t_k + h, rounded
    np.testing.assert_allclose(res["gain.y"][1:], 6.0 * t[:-1] + 2.5, rtol=1e-14)


def _down(fmus, inner_bindings=(), sub_bindings=(), top_bindings=(), k_connector=False, k_factor=None):
    """source at the top -> Sub.u -> Inner.u -> Sub.Inner.gain.u; optionally a parameter connector K
    from Sub through Inner to gain.k (with a LinearTransformation at the innermost link)."""
    inner_connectors = [_in("u")] + ([S.Connector("K", "parameter", "Real")] if k_connector else [])
    inner_links = [S.Connection(None, "u", "gain", "u")]
    if k_connector:
        lt = S.LinearTransformation(k_factor, 0.0) if k_factor is not None else None
        inner_links.append(S.Connection(None, "K", "gain", "k", transformation=lt))
    inner = S.System("Inner", components=[_component("gain", fmus["gain"], "gain")], connectors=inner_connectors,
                     connections=inner_links, parameter_bindings=list(inner_bindings))
    sub_links = [S.Connection(None, "u", "Inner", "u")]
    if k_connector:
        sub_links.append(S.Connection(None, "K", "Inner", "K"))
    sub = S.System("Sub", systems=[inner], connectors=[_in("u")] + inner_connectors[1:], connections=sub_links,
                   parameter_bindings=list(sub_bindings))
    return S.System("Top", systems=[sub], components=[_component("src", fmus["source"], "source")],
                    connections=[S.Connection("src", "y", "Sub", "u")], parameter_bindings=list(top_bindings))


def test_a_signal_down_through_two_levels_and_the_path_names(tmp_path, fmus):
    ssp = _pack(tmp_path, fmus, _down(fmus))
    res = simulate_ssp(ssp, stop_time=N * H, step_size=H, start_values={"Sub.Inner.gain.k": 4.0})
    t = res["time"]
    np.testing.assert_allclose(res["Sub.Inner.gain.y"][1:], 4.0 * t[:-1] + 5.0, rtol=1e-14)
    with Simulation(ssp) as sim:
        assert sim.component_names == ["src", "Sub.Inner.gain"] or set(sim.component_names) == {"src",
                                                                                                  "Sub.Inner.gain"}
        assert sim.get_value("Sub.Inner.gain.k") == 1.0


def test_the_higher_levels_binding_wins(tmp_path, fmus):
    """k set at the innermost level (2), at Sub (3, as Inner.gain.k), at the top (7, as Sub.Inner.gain.k)."""
    cases = {
        "inner only": ({"inner_bindings": [_binding({"gain.k": 2.0})]}, 2.0),
        "inner and sub": ({"inner_bindings": [_binding({"gain.k": 2.0})],
                           "sub_bindings": [_binding({"gain.k": 3.0}, prefix="Inner.")]}, 3.0),
        "all three": ({"inner_bindings": [_binding({"gain.k": 2.0})],
                       "sub_bindings": [_binding({"Inner.gain.k": 3.0})],
                       "top_bindings": [_binding({"Sub.Inner.gain.k": 7.0})]}, 7.0),
    }
    for i, (label, (kw, k)) in enumerate(cases.items()):
        ssp = _pack(tmp_path, fmus, _down(fmus, **kw), name=f"levels{i}")
        res = simulate_ssp(ssp, stop_time=N * H, step_size=H)
        t = res["time"]
        np.testing.assert_allclose(res["Sub.Inner.gain.y"][1:], k * t[:-1] + 5.0, rtol=1e-14, err_msg=label)


def test_a_bound_parameter_connector_sets_the_parameter_it_feeds(tmp_path, fmus):
    """Top binding Sub.K = 0.3 -> Sub.K -> Inner.K -> (factor 10) -> gain.k = 3."""
    ssp = _pack(tmp_path, fmus, _down(fmus, top_bindings=[_binding({"Sub.K": 0.3})], k_connector=True,
                                      k_factor=10.0))
    structure = S.read_ssd(ssp)
    assert structure.system.connections and all(c.end_connector != "k" for c in structure.system.connections)
    (target,) = structure.system.aliases["Sub.K"]
    assert target[:2] == ("Sub.Inner.gain", "k") and target[2].factor == 10.0
    (a,) = [a for a in S.binding_assignments(structure) if a.variable == "Sub.K"]
    assert a.component is None and a.value == 0.3  # the connector's value: the master passes it on
    with Simulation(ssp) as sim:
        res = sim.run(N * H)
        rv = sim._values[("Sub.Inner.gain", "k")]
    assert rv.value == pytest.approx(3.0, rel=1e-15) and rv.connection == "Sub.K -> Sub.Inner.gain.k"
    t = res["time"]
    np.testing.assert_allclose(res["Sub.Inner.gain.y"][1:], 3.0 * t[:-1] + 5.0, rtol=1e-14)


def test_the_outermost_parameter_connector_on_a_chain_gives_the_value(tmp_path, fmus):
    """Top binds Sub.K = 0.3, Sub binds Inner.K = 0.9 and Inner.gain.k = 2: data flows Sub.K -> Inner.K ->
    (factor 10) -> gain.k, so k = 3 and the other two values have no effect (both are reported)."""
    ssp = _pack(tmp_path, fmus, _down(fmus, top_bindings=[_binding({"Sub.K": 0.3})],
                                      sub_bindings=[_binding({"Inner.K": 0.9, "Inner.gain.k": 2.0})],
                                      k_connector=True, k_factor=10.0))
    with Simulation(ssp) as sim:
        res = sim.run(N * H)
        warnings = [w for w in sim.warnings if "has no effect" in w]
    t = res["time"]
    np.testing.assert_allclose(res["Sub.Inner.gain.y"][1:], 3.0 * t[:-1] + 5.0, rtol=1e-14)
    assert len(warnings) == 2, warnings
    assert any("the value 2.0 for Sub.Inner.gain.k has no effect: the connection Sub.K -> Sub.Inner.gain.k sets it "
               "to 3.0" in w for w in warnings), warnings
    assert any("the value 0.9 for Sub.Inner.K has no effect: Sub.Inner.K is fed from Sub.K" in w
               for w in warnings), warnings


def test_written_back_nested_and_read_to_the_same_flat_system(tmp_path, fmus):
    ssp = _pack(tmp_path, fmus, _down(fmus, top_bindings=[_binding({"Sub.K": 0.3})], k_connector=True))
    first = S.read_ssd(ssp)
    assert first.nested_system is not None and [s.name for s in first.nested_system.systems] == ["Sub"]
    again_path = tmp_path / "again.ssd"
    S.write_ssd(first, again_path)
    text = again_path.read_text()
    assert text.count("<ssd:System ") == 3  # Top, Sub, Inner
    again = _structure_from_element(_parse_xml(again_path.read_bytes(), str(again_path)), str(again_path), None)
    assert [c.name for c in again.system.components] == [c.name for c in first.system.components]
    assert [(c.start, c.end) for c in again.system.connections] == [(c.start, c.end) for c in first.system.connections]
    assert set(again.system.aliases) == set(first.system.aliases)
    assert S.validate_ssd(again_path) == []


@pytest.mark.parametrize("case, message", [
    ("no element", r"in system 'Sub': no element named 'Nowhere'"),
    ("no connector", r"in system 'Sub': system 'Sub.Inner' declares no connector 'v'"),
    ("two sources", r"more than one source: Sub.Inner.gain.y, src.y|more than one source"),
])
def test_bad_nesting_is_refused_naming_the_system(tmp_path, fmus, case, message):
    top = _down(fmus)
    sub = top.systems[0]
    if case == "no element":
        sub.connections.append(S.Connection("Nowhere", "x", "Inner", "u"))
    elif case == "no connector":
        sub.connections.append(S.Connection(None, "u", "Inner", "v"))
    else:  # the gain's output also drives Sub.u's chain, which src.y drives already
        sub.systems[0].connections.append(S.Connection("gain", "y", None, "u"))
    with pytest.raises(SSPError, match=message):  # packing reads the SSD back already
        S.read_ssd(_pack(tmp_path, fmus, top, name=case.replace(" ", "_")))
