"""Parameter bindings, named parameter sets and start values.

``fmpy.ssp.simulate_ssp`` ignores the SSD's ParameterBindings; the first test shows
that this master applies them.
"""
from __future__ import annotations

import numpy as np
import pytest

from cosim import ParameterBindingError, SSPError, Simulation, simulate_ssp
from cosim.ssp import (Connection, Connector, LinearTransformation, Parameter, ParameterBinding, ParameterSet, System,
                       Unit)

from cosim_testkit import make_system, write_package

H = 1e-3


def _gain_set(k, name="gain", **more):
    return ParameterSet(name, [Parameter("k", "Real", k)] + [Parameter(n, "Real", v) for n, v in more.items()])


def _comps(fmus):
    return {"src": fmus["source"], "gain": fmus["gain"]}


def _k_of(res):
    """The gain's k from y_k+1 = k t_k + bias (bias known from y at a zero input)."""
    t, y = res["time"], res["gain.y"]
    return (y[2] - y[1]) / (t[1] - t[0])


@pytest.mark.fmu
class TestSSDBindings:
    def test_component_ssv_applied_while_fmpy_ignores_it(self, make_ssp, fmus):
        from fmpy.ssp.simulation import simulate_ssp as fmpy_simulate_ssp

        ssp = make_ssp(_comps(fmus), [("src.y", "gain.u")],
                       bindings={"gain": [ParameterBinding(source="resources/gain.ssv")]},
                       ssv={"resources/gain.ssv": _gain_set(3.0)})
        ours = simulate_ssp(ssp, stop_time=5 * H, step_size=H)
        theirs = fmpy_simulate_ssp(str(ssp), stop_time=5 * H, step_size=H)
        assert _k_of(ours) == pytest.approx(3.0)
        # FMPy: k stays at the FMU's start value 1 (and its rows are stamped t_k with values of t_k+1)
        t, y, bias = theirs["time"], theirs["gain.y"], theirs["gain.bias"]
        assert (y[3] - bias[3]) / t[2] == pytest.approx(1.0)

    def test_inline_parameter_values(self, make_ssp, fmus):
        ssp = make_ssp(_comps(fmus), [("src.y", "gain.u")],
                       bindings={"gain": [ParameterBinding(parameter_set=_gain_set(-2.0, bias=0.0))]})
        res = simulate_ssp(ssp, stop_time=5 * H, step_size=H)
        assert _k_of(res) == pytest.approx(-2.0)
        assert res["gain.y"][0] == 0.0  # bias bound to 0 (FMU start 5)

    @pytest.mark.parametrize("binding, expected", [
        pytest.param(ParameterBinding(parameter_set=ParameterSet("s", [Parameter("gain.k", "Real", 4.0)])), 4.0,
                     id="hierarchical-name"),
        pytest.param(ParameterBinding(prefix="gain.", parameter_set=_gain_set(6.0)), 6.0, id="prefix"),
    ])
    def test_system_level_binding(self, make_ssp, fmus, binding, expected):
        ssp = make_ssp(_comps(fmus), [("src.y", "gain.u")], system_bindings=[binding])
        assert _k_of(simulate_ssp(ssp, stop_time=5 * H, step_size=H)) == pytest.approx(expected)

    def test_precedence(self, make_ssp, fmus):
        # component level: later binding wins (3 then 7); system level overrides component level (9)
        comp = [ParameterBinding(parameter_set=_gain_set(3.0)), ParameterBinding(parameter_set=_gain_set(7.0))]
        ssp = make_ssp(_comps(fmus), [("src.y", "gain.u")], bindings={"gain": comp})
        assert _k_of(simulate_ssp(ssp, stop_time=5 * H, step_size=H)) == pytest.approx(7.0)
        ssp = make_ssp(_comps(fmus), [("src.y", "gain.u")], bindings={"gain": comp},
                       system_bindings=[ParameterBinding(prefix="gain.", parameter_set=_gain_set(9.0))])
        assert _k_of(simulate_ssp(ssp, stop_time=5 * H, step_size=H)) == pytest.approx(9.0)

    def test_unknown_ssd_name_ignored_but_reported_or_refused_when_strict(self, make_ssp, fmus):
        ps = ParameterSet("typo", [Parameter("kk", "Real", 2.0)])
        ssp = make_ssp(_comps(fmus), [("src.y", "gain.u")], bindings={"gain": [ParameterBinding(parameter_set=ps)]})
        with Simulation(ssp) as sim:
            assert any("'kk'" in w and "'k'" in w for w in sim.warnings)  # SSP: ignored; close match named
        with pytest.raises(ParameterBindingError, match=r"component 'gain' has no variable 'kk'.*'k'"):
            Simulation(ssp, strict=True, start_values={"gain.bias": 5.0})


@pytest.mark.fmu
class TestNamedParameterSets:
    def _ssp(self, make_ssp, fmus):
        fast = ParameterSet("fast", [Parameter("gain.k", "Real", 7.0)])
        slow = ParameterSet("slow", [Parameter("gain.k", "Real", 0.5), Parameter("gain.bias", "Real", 0.0)])
        return make_ssp(_comps(fmus), [("src.y", "gain.u")],
                        bindings={"gain": [ParameterBinding(source="resources/gain.ssv")]},
                        ssv={"resources/gain.ssv": _gain_set(3.0), "resources/fast.ssv": fast,
                             "resources/tunings/slow.ssv": slow})

    @pytest.mark.parametrize("spec, expected", [
        pytest.param(None, 3.0, id="ssd-only"),
        pytest.param("fast", 7.0, id="by-name"),
        pytest.param("resources/tunings/slow.ssv", 0.5, id="package-member"),
        pytest.param({"gain.k": -1.5}, -1.5, id="dict"),
        pytest.param(["fast", {"gain.k": 8.0}], 8.0, id="sequence-later-wins"),
    ])
    def test_applied_after_the_ssd(self, make_ssp, fmus, spec, expected):
        res = simulate_ssp(self._ssp(make_ssp, fmus), stop_time=5 * H, step_size=H, parameter_set=spec)
        assert _k_of(res) == pytest.approx(expected)

    def test_file_on_disk(self, make_ssp, fmus, tmp_path):
        from cosim.ssp import write_ssv

        path = write_ssv(ParameterSet("disk", [Parameter("gain.k", "Real", 2.5)]), tmp_path / "disk.ssv")
        res = simulate_ssp(self._ssp(make_ssp, fmus), stop_time=5 * H, step_size=H, parameter_set=str(path))
        assert _k_of(res) == pytest.approx(2.5)

    def test_start_values_override_the_set(self, make_ssp, fmus):
        res = simulate_ssp(self._ssp(make_ssp, fmus), stop_time=5 * H, step_size=H, parameter_set="fast",
                           start_values={"gain.k": "-4"})
        assert _k_of(res) == pytest.approx(-4.0)

    def test_unknown_set_name(self, make_ssp, fmus):
        with pytest.raises(SSPError, match=r"no parameter set named 'fsat'.*'fast'"):
            Simulation(self._ssp(make_ssp, fmus), parameter_set="fsat")

    def test_unknown_name_in_a_set_is_an_error(self, make_ssp, fmus):
        with pytest.raises(ParameterBindingError, match=r"component 'gain' has no variable 'kay'.*Did you mean:.*'k'"):
            Simulation(self._ssp(make_ssp, fmus), parameter_set={"gain.kay": 1.0})


@pytest.mark.fmu
class TestStartValues:
    def test_types_converted_from_strings(self, make_ssp, fmus):
        ssp = make_ssp({"disc": fmus["discrete"]})
        res = simulate_ssp(ssp, stop_time=H, step_size=H,
                           start_values={"disc.mode": "3", "disc.enabled": "false", "disc.label": "hello",
                                         "disc.scale": "2.5", "disc.n": 4, "disc.flag": True})
        assert res["disc.echo_mode"][-1] == 3
        assert not res["disc.echo_enabled"][-1]
        assert res["disc.echo_label_length"][-1] == 5
        assert res["disc.y"][-1] == pytest.approx(10.0)

    @pytest.mark.parametrize("values, pattern", [
        pytest.param({"gain.kk": 1.0}, r"component 'gain' has no variable 'kk'.*Did you mean: 'k'", id="variable"),
        pytest.param({"gian.k": 1.0}, r"'gian\.k' names no variable.*Did you mean: 'gain\.k'", id="component"),
        pytest.param({"gain.y": 1.0}, r"gain\.y cannot be set \(causality=output", id="output"),
        pytest.param({"gain.k": "fast"}, r"gain\.k is Real", id="not-a-number"),
    ])
    def test_refused_with_context(self, make_ssp, fmus, values, pattern):
        with pytest.raises(ParameterBindingError, match=pattern):
            Simulation(make_ssp(_comps(fmus), [("src.y", "gain.u")]), start_values=values)

    @pytest.mark.parametrize("values, pattern", [
        pytest.param({"disc.mode": 1.5}, r"disc\.mode is Integer: 1\.5 is not an integer", id="integer"),
        pytest.param({"disc.enabled": "maybe"}, r"disc\.enabled is Boolean", id="boolean"),
    ])
    def test_type_errors(self, make_ssp, fmus, values, pattern):
        with pytest.raises(ParameterBindingError, match=pattern):
            Simulation(make_ssp({"disc": fmus["discrete"]}), start_values=values)

    def test_ssv_units_are_converted_checked_or_warned(self, make_ssp, fmus):
        """A value in another unit of the same quantity is converted (0.002 m -> 2 mm, the FMU defines
        both); another quantity is refused; a unit nobody defines is applied unconverted, with a warning."""
        comps = {"gain": fmus["gain_mm"]}
        cases = {
            "same unit": (ParameterSet("g", [Parameter("bias", "Real", 1.0, unit="mm")]), 1.0),
            "converted": (ParameterSet("c", [Parameter("bias", "Real", 0.002, unit="m")]), 2.0),
            "set's own unit": (ParameterSet("k", [Parameter("bias", "Real", 3.0, unit="km")],
                                            units=[Unit("km", m=1, factor=1000.0)]), 3.0e6),
            "undefined": (ParameterSet("u", [Parameter("bias", "Real", 4.0, unit="[mm]")]), 4.0),
        }
        for label, (ps, expected) in cases.items():
            with Simulation(make_ssp(comps, bindings={"gain": [ParameterBinding(parameter_set=ps)]})) as sim:
                assert sim.get_value("gain.bias") == pytest.approx(expected, rel=1e-15), label
                noted = [w for w in sim.warnings if "no definition of '[mm]'" in w]
                assert bool(noted) == (label == "undefined"), (label, sim.warnings)
        bad = ParameterSet("b", [Parameter("bias", "Real", 1.0, unit="s")], units=[Unit("s", s=1)])
        with pytest.raises(ParameterBindingError, match=r"gain\.bias is in 'mm' but the value is given in 's', which "
                                                        r"is not the same quantity"):
            Simulation(make_ssp(comps, bindings={"gain": [ParameterBinding(parameter_set=bad)]}))


@pytest.mark.fmu
class TestParameterConnections:
    """A system parameter connector ``K`` connected to ``gain.k`` (factor 10): the parameter takes
    ``10 K`` whatever is given for ``gain.k`` directly, as OMSimulator does (its test
    import_export_parameters1: k_cref = 30 and addP.k1 = 10 in one .ssv give addP.k1 = 30)."""

    def _ssp(self, make_ssp, fmus, values=None, factor=10.0):
        k = Connection(None, "K", "gain", "k", transformation=LinearTransformation(factor, 0.0))
        return make_ssp(_comps(fmus), [("src.y", "gain.u"), k], system_connectors=[Connector("K", "parameter", "Real")],
                        system_bindings=[ParameterBinding(source="resources/system.ssv")] if values else [],
                        ssv={"resources/system.ssv": ParameterSet("system", [Parameter(n, "Real", v)
                                                                             for n, v in values.items()])}
                        if values else None)

    @pytest.mark.parametrize("values, run, expected, overridden", [
        pytest.param({"K": 0.3, "gain.k": 2.0}, {}, 3.0, "resources/system.ssv", id="later-entry-of-the-same-ssv"),
        pytest.param({"gain.k": 2.0, "K": 0.3}, {}, 3.0, "resources/system.ssv", id="earlier-entry"),
        pytest.param({"K": 0.3}, {"start_values": {"gain.k": "2"}}, 3.0, "start_values", id="start-value"),
        pytest.param({"K": 0.3}, {"parameter_set": {"gain.k": 2.0}}, 3.0, "parameter set", id="parameter-set"),
        pytest.param({"K": 0.3}, {"start_values": {"K": "0.5"}}, 5.0, None, id="start-value-of-the-connector"),
        pytest.param({"gain.k": 2.0}, {}, 2.0, None, id="connector-without-a-value"),
    ])
    def test_the_connection_sets_the_parameter(self, make_ssp, fmus, values, run, expected, overridden):
        with Simulation(self._ssp(make_ssp, fmus, values), **run) as sim:
            res = sim.run(5 * H)
            noted = [w for w in sim.warnings if "has no effect" in w]
        assert _k_of(res) == pytest.approx(expected, rel=1e-12)
        if overridden is None:
            assert noted == []
        else:
            (w,) = noted
            assert overridden in w.split(": the value")[0], w  # where the value came from
            assert "for gain.k has no effect: the connection K -> gain.k sets it to 3.0 (K = 0.3" in w, w

    def test_params_names_the_connection_as_the_source(self, make_ssp, fmus):
        from stewart_cosim.inspection import parameter_table

        table = parameter_table(self._ssp(make_ssp, fmus, {"K": 0.3, "gain.k": 2.0}), start_values={"gain.k": 7})
        entry = table["components"]["gain"]["k"]
        assert entry["value"] == pytest.approx(3.0, rel=1e-12) and entry["origin"] == "connection"
        assert entry["source"] == "connection K -> gain.k (K = 0.3 from resources/system.ssv)"

    def test_a_parameter_connector_that_feeds_nothing_takes_a_value_with_a_note(self, fmus, tmp_path, caplog):
        """OMSimulator's import_export_parameters1 sets foo.F_cref of an empty nested system foo."""
        foo = System("foo", connectors=[Connector("F", "parameter", "Real")])
        structure = make_system(_comps(fmus), [("src.y", "gain.u")])
        structure.system.systems.append(foo)
        ssp = write_package(tmp_path / "withfoo", structure, _comps(fmus))
        with caplog.at_level("INFO", logger="cosim.master.parameters"), \
                Simulation(ssp, start_values={"foo.F": "-55"}) as sim:
            res = sim.run(5 * H)
        assert _k_of(res) == pytest.approx(1.0)  # the FMU's start value
        (w,) = [w for w in sim.warnings if "foo.F" in w]
        assert w == "start_values: foo.F is a parameter connector connected to no parameter; the value '-55' is " \
                    "kept for it and sets nothing.", w
        assert not [r for r in caplog.records if r.levelname == "WARNING" and "foo.F" in r.getMessage()]
        with pytest.raises(ParameterBindingError, match=r"'foo\.G' names no variable"):
            Simulation(ssp, start_values={"foo.G": 1.0})


def test_numpy_scalars_in_dicts_keep_their_type():

    ps = ParameterSet.from_dict("x", {"a": np.float64(1.5), "b": np.int64(2), "c": np.bool_(True), "d": "s"})
    assert [p.type for p in ps.parameters] == ["Real", "Integer", "Boolean", "String"]
