"""Stepping order, Gauss-Seidel/Jacobi semantics, initial exchange and exact time.

Fake slaves (see ``slaves/``): ``source`` outputs y(t_k) = t_k; ``gain`` computes
y_k+1 = k u_k + bias in doStep (and follows its inputs in initialization mode);
``integrator`` is x_k+1 = x_k + h u_k. Recording a component's *input* gives the
value the master set before the step, so ``gain.u`` at row k+1 shows what the
gain was fed for the step t_k -> t_k+1.
"""
from __future__ import annotations

import numpy as np
import pytest

from cosim import Simulation, simulate_ssp
from cosim.master.coupling import Endpoint, Link, dataflow_order, stepping_order
from cosim.ssp import Connection

H = 1e-3


def _links(*pairs):
    return [Link(Endpoint(a, "y"), Endpoint(b, "u"), "Real", 1.0, 0.0, Connection(a, "y", b, "u"))
            for a, b in pairs]


@pytest.mark.parametrize("components, edges, expected", [
    pytest.param(["plant", "controller", "excitation"],
                 [("plant", "controller"), ("controller", "plant"), ("excitation", "plant")],
                 ["plant", "controller", "excitation"], id="loop-plant-listed-first"),
    pytest.param(["controller", "plant", "excitation"],
                 [("plant", "controller"), ("controller", "plant"), ("excitation", "plant")],
                 ["controller", "plant", "excitation"], id="loop-controller-listed-first"),
    pytest.param(["excitation", "plant", "controller"],
                 [("plant", "controller"), ("controller", "plant"), ("excitation", "plant")],
                 ["plant", "controller", "excitation"], id="source-listed-first-steps-last"),
    pytest.param(["c", "b", "a"], [("a", "b"), ("b", "c")], ["b", "c", "a"], id="chain-source-last"),
    pytest.param(["d", "b", "c", "s"], [("s", "b"), ("b", "c"), ("c", "b"), ("c", "d")],
                 ["b", "c", "d", "s"], id="downstream-of-cycle-after-cycle"),
    pytest.param(["x", "y"], [], ["x", "y"], id="unconnected-ssd-order"),
])
def test_stepping_order_rule(components, edges, expected):
    assert stepping_order(components, _links(*edges)) == expected


def test_dataflow_order_puts_sources_first():
    links = _links(("a", "b"), ("b", "c"))
    assert dataflow_order(["c", "b", "a"], links) == ["a", "b", "c"]


@pytest.mark.fmu
class TestGaussSeidelSemantics:
    """Who sees t_k, who sees t_k+1."""

    def _run(self, make_ssp, fmus, **kw):
        ssp = make_ssp({"src": fmus["source"], "gain": fmus["gain"]}, [("src.y", "gain.u")])
        return simulate_ssp(ssp, stop_time=10 * H, step_size=H, output=["src.y", "gain.u", "gain.y"],
                            start_values={"gain.bias": 0.0}, **kw)

    def test_source_steps_last_so_consumers_see_t_k(self, make_ssp, fmus):
        ssp = make_ssp({"src": fmus["source"], "gain": fmus["gain"]}, [("src.y", "gain.u")])
        with Simulation(ssp, step_size=H) as sim:
            assert sim.order == ["gain", "src"]
        res = self._run(make_ssp, fmus)
        t = res["time"]
        np.testing.assert_allclose(res["src.y"], t, atol=1e-12)
        # the gain was fed y(t_k) for the step t_k -> t_k+1
        np.testing.assert_allclose(res["gain.u"][1:], t[:-1], atol=1e-12)

    def test_explicit_order_feeds_t_k_plus_1(self, make_ssp, fmus):
        res = self._run(make_ssp, fmus, order=["src", "gain"])
        t = res["time"]
        np.testing.assert_allclose(res["gain.u"][1:], t[1:], atol=1e-12)

    def test_order_from_ssd_annotation(self, make_ssp, fmus):
        ssp = make_ssp({"src": fmus["source"], "gain": fmus["gain"]}, [("src.y", "gain.u")],
                       order=["src", "gain"], scheme="gauss-seidel", step_size=H)
        with Simulation(ssp) as sim:
            assert sim.order == ["src", "gain"]
            assert sim.step_size == H

    def test_jacobi_feeds_t_k_whatever_the_order(self, make_ssp, fmus):
        res = self._run(make_ssp, fmus, order=["src", "gain"], scheme="jacobi")
        t = res["time"]
        np.testing.assert_allclose(res["gain.u"][1:], t[:-1], atol=1e-12)


@pytest.mark.fmu
class TestFeedbackLoop:
    """Integrator plant x' = u under a gain controller u = -K x (listed plant first)."""

    K, X0, STEPS = 40.0, 1.0, 50

    def _run(self, make_ssp, fmus, scheme):
        ssp = make_ssp({"plant": fmus["integrator"], "ctrl": fmus["gain"]},
                       [("plant.x", "ctrl.u"), ("ctrl.y", "plant.u")])
        with Simulation(ssp, step_size=H, scheme=scheme, output=["plant.x", "ctrl.u", "ctrl.y"],
                        start_values={"plant.x0": self.X0, "ctrl.k": -self.K, "ctrl.bias": 0.0}) as sim:
            assert sim.order == ["plant", "ctrl"]
            sim.advance(self.STEPS)
            return sim.result

    def test_gauss_seidel_matches_its_discrete_loop(self, make_ssp, fmus):
        res = self._run(make_ssp, fmus, "gauss-seidel")
        k = np.arange(self.STEPS + 1)
        # x_k+1 = x_k + h u_k, u_k = -K x_k (the controller saw x(t_k) at the end of the step before)
        np.testing.assert_allclose(res["plant.x"], self.X0 * (1 - H * self.K) ** k, rtol=1e-12)

    def test_jacobi_matches_its_discrete_loop(self, make_ssp, fmus):
        res = self._run(make_ssp, fmus, "jacobi")
        x = np.empty(self.STEPS + 1)
        x[0], x[1] = self.X0, self.X0 * (1 - H * self.K)  # u_0 = -K x_0 from the initial exchange
        for i in range(1, self.STEPS):
            x[i + 1] = x[i] - H * self.K * x[i - 1]  # u_k = -K x_k-1: one step of delay in the loop
        np.testing.assert_allclose(res["plant.x"], x, rtol=1e-12)

    def test_jacobi_controller_is_one_step_behind_gauss_seidel(self, make_ssp, fmus):
        gs = self._run(make_ssp, fmus, "gauss-seidel")
        jac = self._run(make_ssp, fmus, "jacobi")
        # what the controller was fed for step k -> k+1: GS y(t_k+1), Jacobi y(t_k)
        np.testing.assert_allclose(gs["ctrl.u"][1:], gs["plant.x"][1:], rtol=1e-15)
        np.testing.assert_allclose(jac["ctrl.u"][1:], jac["plant.x"][:-1], rtol=1e-15)
        # identical first step, different afterwards
        assert gs["plant.x"][1] == pytest.approx(jac["plant.x"][1], rel=1e-15)
        assert abs(gs["plant.x"][5] - jac["plant.x"][5]) > 1e-3


@pytest.mark.fmu
class TestInitialExchange:
    def test_initial_values_propagate_through_a_chain(self, make_ssp, fmus):
        # listed against the data flow: the exchange must still follow it
        comps = {"g2": fmus["gain"], "g1": fmus["gain"], "src": fmus["source"]}
        ssp = make_ssp(comps, [("src.y", "g1.u"), ("g1.y", "g2.u")])
        res = simulate_ssp(ssp, start_time=2.0, stop_time=2.0 + 2 * H, step_size=H,
                           start_values={"g1.k": 3.0, "g1.bias": 1.0, "g2.k": -2.0, "g2.bias": 0.5})
        assert res["time"][0] == 2.0
        assert res["src.y"][0] == pytest.approx(2.0)
        assert res["g1.y"][0] == pytest.approx(3.0 * 2.0 + 1.0)
        assert res["g2.y"][0] == pytest.approx(-2.0 * 7.0 + 0.5)

    def test_feedback_loop_initial_output(self, make_ssp, fmus):
        ssp = make_ssp({"plant": fmus["integrator"], "ctrl": fmus["gain"]},
                       [("plant.x", "ctrl.u"), ("ctrl.y", "plant.u")])
        res = simulate_ssp(ssp, stop_time=H, step_size=H,
                           start_values={"plant.x0": 2.0, "ctrl.k": -4.0, "ctrl.bias": 0.0})
        assert res["ctrl.y"][0] == pytest.approx(-8.0)
        assert res["plant.x"][1] == pytest.approx(2.0 - H * 8.0)


@pytest.mark.fmu
class TestTime:
    def test_20000_steps_of_half_a_millisecond_end_at_10(self, make_ssp, fmus):
        ssp = make_ssp({"src": fmus["source"]})
        with Simulation(ssp, step_size=5e-4, record=False) as sim:
            assert sim.steps_until(10.0) == 20000  # not 19999
            sim.step_until(10.0)
            assert sim.step_index == 20000
            assert sim.time == 10.0  # exact: t_k = t_0 + k h rounded once, never accumulated

    @pytest.mark.parametrize("start, h, n, end", [
        pytest.param(0.0, 0.1, 3, 0.3, id="3x0.1"),
        pytest.param(0.1, 0.1, 2, 0.3, id="0.1+2x0.1"),
        pytest.param(0.0, 5e-4, 7, 0.0035, id="7x0.5ms"),
    ])
    def test_grid_times_are_the_decimals(self, make_ssp, fmus, start, h, n, end):
        ssp = make_ssp({"src": fmus["source"]})
        with Simulation(ssp, step_size=h, start_time=start) as sim:
            sim.advance(n)
            assert sim.time == end
            assert sim.result["time"][-1] == end

    def test_float_accumulation_would_miss(self):
        # why the master counts steps: accumulating 0.1 three times is not 0.3
        assert 0.1 + 0.1 + 0.1 != 0.3 and 3 * 0.1 != 0.3

    def test_step_until_off_grid_stops_at_next_point(self, make_ssp, fmus):
        ssp = make_ssp({"src": fmus["source"]})
        with Simulation(ssp, step_size=0.01) as sim:
            assert sim.step_until(0.025) == 0.03
            assert sim.step_until(0.03) == 0.03  # already there: no step

    def test_fmu_sees_the_grid_times(self, make_ssp, fmus):
        res = simulate_ssp(make_ssp({"src": fmus["source"]}), stop_time=0.05, step_size=0.01)
        np.testing.assert_allclose(res["src.y"], res["time"], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(res["src.count"], np.arange(6))


@pytest.mark.fmu
class TestIncremental:
    def _sim(self, make_ssp, fmus, **kw):
        ssp = make_ssp({"plant": fmus["integrator"], "ctrl": fmus["gain"]},
                       [("plant.x", "ctrl.u"), ("ctrl.y", "plant.u")])
        return Simulation(ssp, step_size=H, start_values={"plant.x0": 1.0, "ctrl.k": -10.0, "ctrl.bias": 0.0}, **kw)

    def test_advance_in_pieces_equals_one_run(self, make_ssp, fmus):
        with self._sim(make_ssp, fmus) as a, self._sim(make_ssp, fmus) as b:
            a.advance(30)
            for _ in range(3):
                b.advance(10)
            np.testing.assert_array_equal(a.result, b.result)

    def test_reset_reruns_identically(self, make_ssp, fmus):
        with self._sim(make_ssp, fmus) as sim:
            sim.advance(20)
            first = sim.result
            instances = list(sim._instances)
            sim.reset()
            assert sim.time == 0.0 and len(sim.result) == 1
            sim.advance(20)
            np.testing.assert_array_equal(first, sim.result)
            assert sim._instances == instances  # fmi2Reset, not re-instantiated
            assert "fmi2Reset" in instances[0].lifecycle

    def test_reset_with_new_start_values(self, make_ssp, fmus):
        with self._sim(make_ssp, fmus) as sim:
            sim.advance(5)
            sim.reset(start_values={"plant.x0": 3.0})
            sim.advance(5)
            np.testing.assert_allclose(sim.result["plant.x"], 3.0 * (1 - H * 10.0) ** np.arange(6), rtol=1e-12)

    def test_set_value_between_steps(self, make_ssp, fmus):
        ssp = make_ssp({"src": fmus["source"], "gain": fmus["gain"]}, [("src.y", "gain.u")])
        with Simulation(ssp, step_size=H, start_values={"gain.bias": 0.0}) as sim:
            sim.advance(2)
            sim.set_value("gain.bias", 1.0)  # unconnected input
            sim.set_value("gain.k", "2")  # tunable parameter, string converted
            sim.advance(1)
            assert sim.get_value("gain.y") == pytest.approx(2.0 * 2 * H + 1.0)
            with pytest.raises(ValueError, match="connected"):
                sim.set_value("gain.u", 0.0)
