"""Parameter mappings (``ssd:ParameterMapping``, SSP 1.0 section 5.3.3): an ``.ssm`` of the
package or an inline ``ssm:ParameterMapping`` renames and transforms the values of its
binding before they are applied.

Closed forms with the fake slaves (``gain``: y_{k+1} = k u_k + bias, bias an input that
starts at 5, the ``source`` feeding u = t; ``discrete``: Integer ``mode`` and Boolean
``enabled`` parameters echoed on ``echo_mode`` and ``echo_enabled``):

- ``mk = 2`` mapped to ``gain.k`` by ``factor 4, offset 5``: k = 13;
- one source mapped to two targets, an unmapped name applied as it is;
- Integer and Boolean mapping transformations;
- an entry with ``source=""`` (as OMSimulator writes one for every unmapped target) maps nothing.
"""
from __future__ import annotations

import re

import numpy as np
import pytest

from cosim import Simulation, simulate_ssp
from cosim import ssp as S
from cosim.errors import SSPError

from cosim_testkit import make_system, write_package

pytestmark = pytest.mark.fmu
H = 1e-3

SSM = """<?xml version="1.0"?>
<ssm:ParameterMapping xmlns:ssm="{ssm}" xmlns:ssc="{ssc}" version="{version}">
{entries}
</ssm:ParameterMapping>
"""


def _entries(*items):
    out = []
    for source, target, inner in items:
        out.append(f'  <ssm:MappingEntry source="{source}" target="{target}">{inner}</ssm:MappingEntry>')
    return "\n".join(out)


def _system(tmp_path, fmus, comps, values, entries, inline=False, version="1.0", connections=()):
    """A package whose system binding ``resources/p.ssv`` (``values``) carries a mapping of ``entries``."""
    ps = S.ParameterSet.from_dict("p", values)
    structure = make_system(comps, connections, system_bindings=[S.ParameterBinding(source="resources/p.ssv")])
    folder = write_package(tmp_path / "mapped", structure, comps, ssv={"resources/p.ssv": ps}, pack=False)
    ssm = SSM.format(ssm=S.NS["ssm"], ssc=S.NS["ssc"], version=version, entries=_entries(*entries))
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text()
    if inline:
        body = ssm.split("?>", 1)[1]
        mapping = f'<ssd:ParameterMapping>{body}</ssd:ParameterMapping>'
    else:
        (folder / "resources" / "m.ssm").write_text(ssm)
        mapping = '<ssd:ParameterMapping source="resources/m.ssm"/>'
    text, n = re.subn(r'(<ssd:ParameterBinding source="resources/p.ssv")\s*/>', r"\1>" + mapping + "</ssd:ParameterBinding>",
                      text)
    assert n == 1, text
    ssd.write_text(text)
    assert S.validate_ssd(ssd) == [], S.validate_ssd(ssd)
    return S.pack_ssp(folder.with_suffix(".ssp"), folder)


LT = '<ssc:LinearTransformation factor="4" offset="5"/>'


@pytest.mark.parametrize("inline", [False, True], ids=["ssm-file", "inline"])
def test_a_linear_transformation_maps_a_value_onto_its_target(tmp_path, fmus, inline):
    comps = {"src": fmus["source"], "gain": fmus["gain"]}
    ssp = _system(tmp_path, fmus, comps, {"mk": 2.0}, [("mk", "gain.k", LT)], inline=inline,
                  connections=[("src.y", "gain.u")])
    (b,) = S.read_ssd(ssp).system.parameter_bindings
    assert [(e.source, e.target) for e in b.mapping.entries] == [("mk", "gain.k")]
    assert [(p.name, p.value) for p in b.parameter_set.parameters] == [("gain.k", 13.0)]
    res = simulate_ssp(ssp, stop_time=10 * H, step_size=H, start_values={"gain.bias": 0.0})
    t = res["time"]
    np.testing.assert_allclose(res["gain.y"][1:], 13.0 * t[:-1], rtol=1e-14)


def test_one_source_two_targets_and_an_unmapped_name(tmp_path, fmus):
    comps = {"a": fmus["gain"], "b": fmus["gain"]}
    ssp = _system(tmp_path, fmus, comps, {"mk": 2.0, "b.bias": 0.25},
                  [("mk", "a.k", LT), ("mk", "b.k", ""), ("", "a.bias", "")], version="2.0")
    with Simulation(ssp) as sim:
        assert sim.get_value("a.k") == 13.0 and sim.get_value("b.k") == 2.0
        assert sim.get_value("b.bias") == 0.25 and sim.get_value("a.bias") == 5.0  # "" maps nothing


def test_integer_and_boolean_mapping_transformations(tmp_path, fmus):
    comps = {"d": fmus["discrete"]}
    ints = '<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="7"/>' \
           '<ssc:MapEntry source="2" target="9"/></ssc:IntegerMappingTransformation>'
    bools = '<ssc:BooleanMappingTransformation><ssc:MapEntry source="true" target="false"/>' \
            '<ssc:MapEntry source="false" target="true"/></ssc:BooleanMappingTransformation>'
    ssp = _system(tmp_path, fmus, comps, {"m": 2, "e": True}, [("m", "d.mode", ints), ("e", "d.enabled", bools)])
    res = simulate_ssp(ssp, stop_time=2 * H, step_size=H)
    assert res["d.echo_mode"][-1] == 9 and not res["d.echo_enabled"][-1]


def test_a_linear_transformation_of_an_integer_is_refused(tmp_path, fmus):
    comps = {"d": fmus["discrete"]}
    with pytest.raises(SSPError, match=r"mapping m -> d.mode: a LinearTransformation needs a Real parameter, not "
                                       r"Integer"):
        S.read_ssd(_system(tmp_path, fmus, comps, {"m": 2}, [("m", "d.mode", LT)]))
