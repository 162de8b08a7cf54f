"""Connection checks before anything runs, unconnected inputs, discrete connections.

Also shows two faults of ``fmpy.ssp.simulate_ssp`` that this master does not
have: it wires an unconnected input to the previous connection's source (a stale
loop variable in ``fmpy.ssp.ssd.get_connections``).
"""
from __future__ import annotations

import numpy as np
import pytest

from cosim import ConnectionCheckError, Simulation, simulate_ssp
from cosim.ssp import Connection, Connector, LinearTransformation, Unit

H = 1e-3
M = Unit("m", m=1)
MM = Unit("mm", m=1, factor=1e-3)


def _src_gain(fmus, gain="gain"):
    return {"src": fmus["source"], "gain": fmus[gain]}


@pytest.mark.fmu
class TestUnits:
    def test_m_to_mm_refused(self, make_ssp, fmus):
        ssp = make_ssp(_src_gain(fmus), [("src.y", "gain.u")], units={"src": {"y": "m"}, "gain": {"u": "mm"}})
        with pytest.raises(ConnectionCheckError) as e:
            Simulation(ssp)
        msg = str(e.value)
        assert "src.y" in msg and "gain.u" in msg and "'m'" in msg and "'mm'" in msg
        assert "LinearTransformation" in msg  # says what to do

    def test_m_to_mm_with_declared_conversion(self, make_ssp, fmus):
        conn = Connection("src", "y", "gain", "u", transformation=LinearTransformation(factor=1000.0))
        ssp = make_ssp(_src_gain(fmus), [conn], units={"src": {"y": "m"}, "gain": {"u": "mm"}},
                       unit_definitions=[M, MM])
        res = simulate_ssp(ssp, stop_time=5 * H, step_size=H, start_values={"gain.bias": 0.0})
        np.testing.assert_allclose(res["gain.y"][1:], 1000.0 * res["time"][:-1], rtol=1e-12)

    def test_conversion_with_offset(self, make_ssp, fmus):
        conn = Connection("src", "y", "gain", "u", transformation=LinearTransformation(factor=2.0, offset=-1.0))
        ssp = make_ssp(_src_gain(fmus), [conn])
        res = simulate_ssp(ssp, stop_time=5 * H, step_size=H, start_values={"gain.bias": 0.0})
        np.testing.assert_allclose(res["gain.y"][1:], 2.0 * res["time"][:-1] - 1.0, rtol=1e-12)

    def test_conversion_inconsistent_with_unit_definitions(self, make_ssp, fmus):
        conn = Connection("src", "y", "gain", "u", transformation=LinearTransformation(factor=0.001))
        ssp = make_ssp(_src_gain(fmus), [conn], units={"src": {"y": "m"}, "gain": {"u": "mm"}},
                       unit_definitions=[M, MM])
        with pytest.raises(ConnectionCheckError, match=r"does not convert 'm' to 'mm'.*factor=1000"):
            Simulation(ssp)

    def test_unit_declared_by_the_fmu(self, make_ssp, fmus):
        # CosimTestGainMM declares u in mm in its modelDescription; the SSD connector says nothing
        ssp = make_ssp(_src_gain(fmus, "gain_mm"), [("src.y", "gain.u")], units={"src": {"y": "m"}},
                       unit_definitions=[M])
        with pytest.raises(ConnectionCheckError, match="unit mismatch"):
            Simulation(ssp)
        conn = Connection("src", "y", "gain", "u", transformation=LinearTransformation(factor=1000.0))
        ssp = make_ssp(_src_gain(fmus, "gain_mm"), [conn], units={"src": {"y": "m"}}, unit_definitions=[M])
        with Simulation(ssp) as sim:  # factor checked against the FMU's own unit definition of mm
            assert sim.links[0].factor == 1000.0

    def test_equivalent_units_by_definition(self, make_ssp, fmus):
        ssp = make_ssp(_src_gain(fmus), [("src.y", "gain.u")], units={"src": {"y": "N.m"}, "gain": {"u": "J"}},
                       unit_definitions=[Unit("N.m", kg=1, m=2, s=-2), Unit("J", kg=1, m=2, s=-2)])
        with Simulation(ssp) as sim:  # accepted, and the value is passed on as it is
            assert sim.links[0].factor == 1.0
        res = simulate_ssp(ssp, stop_time=5 * H, step_size=H, start_values={"gain.bias": 0.0})
        assert np.array_equal(res["gain.y"][1:], res["time"][:-1])  # the source's y = t, gain 1

    def test_a_unit_on_one_end_only_is_a_warning(self, make_ssp, fmus):
        """Tools write connections from a connector without a unit to one in bar: accepted, the value
        passed on unconverted, and a warning names both ends."""
        ssp = make_ssp(_src_gain(fmus), [("src.y", "gain.u")], units={"gain": {"u": "mm"}}, unit_definitions=[MM])
        with Simulation(ssp) as sim:
            assert sim.links[0].factor == 1.0
            sim.initialize()
            (w,) = [w for w in sim.warnings if "declares no unit" in w]
            assert "gain.u is in 'mm' but src.y declares no unit" in w
        res = simulate_ssp(ssp, stop_time=5 * H, step_size=H, start_values={"gain.bias": 0.0})
        assert np.array_equal(res["gain.y"][1:], res["time"][:-1])

    def test_suppress_unit_conversion(self, make_ssp, fmus):
        """m into mm without a conversion is refused (test_m_to_mm_refused); with
        suppressUnitConversion it is accepted and the number passes unconverted."""
        conn = Connection("src", "y", "gain", "u", suppress_unit_conversion=True)
        ssp = make_ssp(_src_gain(fmus), [conn], units={"src": {"y": "m"}, "gain": {"u": "mm"}},
                       unit_definitions=[M, MM])
        with Simulation(ssp) as sim:
            assert sim.links[0].factor == 1.0
        res = simulate_ssp(ssp, stop_time=5 * H, step_size=H, start_values={"gain.bias": 0.0})
        assert np.array_equal(res["gain.y"][1:], res["time"][:-1])  # not 1000 t
        assert res["time"][-1] > 0 and res["gain.y"][-1] > 0


@pytest.mark.fmu
class TestCausalityAndType:
    @pytest.mark.parametrize("a, b, pattern", [
        pytest.param("src.y", "gain.y", r"src\.y \(kind output\) and gain\.y \(kind output\)", id="output-output"),
        pytest.param("gain.u", "gain.bias", r"gain\.u \(kind input\) and gain\.bias \(kind input\)",
                     id="input-input"),
        pytest.param("src.y", "gain.k", r"gain\.k \(kind parameter\)", id="output-parameter"),
        pytest.param("src.count", "gain.u", r"type mismatch, src\.count is Integer but gain\.u is Real",
                     id="integer-to-real"),
        pytest.param("src.y", "gain.uu", r"component 'gain' has no variable 'uu' \(did you mean 'u'",
                     id="unknown-variable"),
        pytest.param("src.y", "gian.u", r"there is no component 'gian'", id="unknown-component"),
    ])
    def test_refused(self, make_ssp, fmus, a, b, pattern):
        ssp = make_ssp(_src_gain(fmus), [(a, b)])
        with pytest.raises(ConnectionCheckError, match=pattern):
            Simulation(ssp)

    def test_reversed_notation_is_oriented(self, make_ssp, fmus):
        # SSP's start/end do not fix the direction: input as start, output as end is fine
        ssp = make_ssp(_src_gain(fmus), [("gain.u", "src.y")])
        with Simulation(ssp) as sim:
            (link,) = sim.links
            assert str(link.source) == "src.y" and str(link.target) == "gain.u"

    def test_ssd_kind_must_match_fmu_causality(self, make_ssp, fmus, tmp_path):
        from cosim_testkit import make_system, write_package

        comps = _src_gain(fmus)
        s = make_system(comps, [("src.y", "gain.u")])
        s.system.component("gain").connector("u").kind = "output"
        ssp = write_package(tmp_path / "kind", s, comps)
        with pytest.raises(ConnectionCheckError, match=r"gain\.u is declared kind='output' in the SSD but the FMU "
                                                       r"variable has causality='input'"):
            Simulation(ssp)

    def test_two_sources_refused(self, make_ssp, fmus):
        comps = {"a": fmus["source"], "b": fmus["source"], "gain": fmus["gain"]}
        ssp = make_ssp(comps, [("a.y", "gain.u"), ("b.y", "gain.u")])
        with pytest.raises(ConnectionCheckError, match=r"input gain\.u has 2 sources \(a\.y, b\.y\)"):
            Simulation(ssp)

    def test_all_problems_reported_at_once(self, make_ssp, fmus):
        ssp = make_ssp(_src_gain(fmus), [("src.y", "gain.y"), ("src.count", "gain.bias")])
        with pytest.raises(ConnectionCheckError) as e:
            Simulation(ssp)
        assert len(e.value.problems) == 2


@pytest.mark.fmu
class TestUnconnectedInputs:
    def test_reported_and_kept_at_start_value(self, make_ssp, fmus):
        ssp = make_ssp(_src_gain(fmus), [("src.y", "gain.u")])
        with Simulation(ssp, step_size=H) as sim:
            assert sim.unconnected_inputs == ["gain.bias"]
            assert any("gain.bias" in w and "start value 5" in w for w in sim.warnings)
            sim.advance(5)
            res = sim.result
        np.testing.assert_allclose(res["gain.y"][1:], res["time"][:-1] + 5.0, rtol=1e-12)

    def test_strict_refuses_unless_set_deliberately(self, make_ssp, fmus):
        ssp = make_ssp(_src_gain(fmus), [("src.y", "gain.u")])
        with pytest.raises(ConnectionCheckError, match=r"input gain\.bias is not connected"):
            Simulation(ssp, strict=True)
        with Simulation(ssp, strict=True, start_values={"gain.bias": 5.0}) as sim:
            assert sim.unconnected_inputs == ["gain.bias"] and sim.warnings == []

    def test_fmpy_wires_it_to_the_previous_source_we_do_not(self, make_ssp, fmus):
        from fmpy.ssp.simulation import simulate_ssp as fmpy_simulate_ssp

        ssp = make_ssp(_src_gain(fmus), [("src.y", "gain.u")])
        theirs = fmpy_simulate_ssp(str(ssp), stop_time=5 * H, step_size=H)
        # FMPy sets gain.bias from src.y, the source of the connection before it
        np.testing.assert_allclose(theirs["gain.bias"], theirs["src.y"])
        assert theirs["gain.bias"][-1] > 0 and not np.allclose(theirs["gain.bias"], 5.0)
        ours = simulate_ssp(ssp, stop_time=5 * H, step_size=H, output=["gain.bias", "gain.y", "src.y"])
        np.testing.assert_array_equal(ours["gain.bias"], 5.0)
        np.testing.assert_allclose(ours["gain.y"][1:], ours["src.y"][:-1] + 5.0, rtol=1e-12)


@pytest.mark.fmu
class TestSystemConnectors:
    def test_system_input_and_output(self, make_ssp, fmus):
        ssp = make_ssp({"gain": fmus["gain"]}, [("drive", "gain.u"), ("gain.y", "measured")],
                       system_connectors=[Connector("drive", "input", "Real"), Connector("measured", "output", "Real")])
        with Simulation(ssp, step_size=H, start_values={"drive": 2.0, "gain.bias": 0.0, "gain.k": 3.0},
                        output=["drive", "measured", "gain.y"]) as sim:
            sim.advance(2)
            sim.set_value("drive", -1.0)
            sim.advance(1)
            res = sim.result
        np.testing.assert_allclose(res["measured"], res["gain.y"])
        np.testing.assert_allclose(res["gain.y"], [6.0, 6.0, 6.0, -3.0])


@pytest.mark.fmu
class TestDiscreteConnections:
    def test_integer_and_boolean_exchange(self, make_ssp, fmus):
        comps = {"src": fmus["source"], "disc": fmus["discrete"]}
        ssp = make_ssp(comps, [("src.count", "disc.n"), ("src.odd", "disc.flag")])
        res = simulate_ssp(ssp, stop_time=6 * H, step_size=H, output=["src.count", "src.odd", "disc.y", "disc.twice"])
        assert res.dtype["src.count"] == np.int32 and res.dtype["src.odd"] == np.bool_
        k = np.arange(6)  # the source steps last: disc sees count = k, odd = k % 2 for step k -> k+1
        np.testing.assert_array_equal(res["disc.twice"][1:], 2 * k)
        np.testing.assert_array_equal(res["disc.y"][1:], np.where(k % 2 == 1, k, -k))
