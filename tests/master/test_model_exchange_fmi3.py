"""FMI 3.0 model exchange in the master (cosim.fmi.fmi3_me), on the FMI 3.0 bouncing ball
(tests/master/me_fmu/bouncing_ball3.c: the physics of the FMI 2.0 ball, bouncing_ball.c, on FMI
3.0's API; its model description hand-written in build_ball3.py).

Stated tolerances, as for the FMI 2.0 ball (test_model_exchange.py): event times and heights
1e-8 for the fixed-step solver, 1e-6 for CVODE (rtol 1e-10). The same C arithmetic under the
same integrator: the FMI 3.0 ball's results equal the FMI 2.0 ball's bit for bit.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim.errors import CosimError, FMICallError
from cosim.fmi.fmi2_me import ModelExchangeInstance
from cosim.fmi.fmi3_me import FMI3ModelExchangeInstance

sys.path.insert(0, str(Path(__file__).parent / "me_fmu"))
from build_ball import build_ball  # noqa: E402
from build_ball3 import MODEL_DESCRIPTION, build_ball3  # noqa: E402
from test_model_exchange import KICK_T, STEP, analytic  # noqa: E402

pytestmark = pytest.mark.fmu

SETTINGS = {"fixed-step": {"solver": "fixed-step", "substeps": 4}, "cvode": {"solver": "cvode", "rtol": 1e-10}}


@pytest.fixture(scope="module")
def balls(tmp_path_factory):
    from fmpy.validation import validate_fmu

    out = tmp_path_factory.mktemp("ball3")
    fmus = {"fmi3": build_ball3(out), "fmi2": build_ball(out, ("me",))}
    assert validate_fmu(str(fmus["fmi3"])) == []
    return fmus


def _run(make_ssp, fmu, solver, stop=2.0, **kw):
    with cosim.Simulation(make_ssp({"ball": fmu}, step_size=STEP), stop_time=stop,
                          model_exchange={"ball": SETTINGS[solver]}, **kw) as sim:
        res = sim.run().copy()
        inst = sim._instances[0]
        return res, list(inst.events), inst


@pytest.mark.parametrize("solver,tol", [("fixed-step", 1e-8), ("cvode", 1e-6)], ids=["fixed-step", "cvode"])
def test_event_times_and_heights_match_the_analytic_ball(make_ssp, balls, solver, tol):
    bounces, cross, height = analytic()
    res, events, inst = _run(make_ssp, balls["fmi3"], solver)
    assert type(inst) is FMI3ModelExchangeInstance and inst.native_pointers is False
    assert inst.lifecycle[0] == "fmi3InstantiateModelExchange" and "fmi3ExitInitializationMode" in inst.lifecycle
    state = [t for t, k in events if k == "state"]
    assert len(state) == len(bounces), (state, bounces)
    assert np.max(np.abs(np.array(state) - bounces)) < tol
    assert [t for t, k in events if k == "time"] == [KICK_T]
    step = [t for t, k in events if k == "step"]  # needsCompletedIntegratorStep="true"
    if solver == "fixed-step":
        assert len(step) == 1 and 0 <= step[0] - cross <= STEP / 4 + 1e-12, (step, cross)
    else:
        assert len(step) == 1 and step[0] >= cross
    h_exact = np.array([height(t) for t in res["time"]])
    assert np.max(np.abs(res["ball.h"] - h_exact)) < tol
    np.testing.assert_array_equal(res["ball.bounces"], [sum(b <= t for b in bounces) for t in res["time"]])
    assert not res["ball.below"][res["time"] < cross].any() and res["ball.below"][res["time"] > cross + STEP].all()


@pytest.mark.parametrize("solver", ["fixed-step", "cvode"])
def test_the_fmi3_ball_gives_the_fmi2_balls_numbers_bit_for_bit(make_ssp, balls, solver):
    r3, e3, i3 = _run(make_ssp, balls["fmi3"], solver)
    r2, e2, i2 = _run(make_ssp, balls["fmi2"], solver)
    assert type(i2) is ModelExchangeInstance
    assert e3 == e2 and len(e3) >= 6
    for name in ("time", "ball.h", "ball.v", "ball.bounces", "ball.below"):
        np.testing.assert_array_equal(r3[name], r2[name], err_msg=name)


def test_an_input_is_held_over_the_step(make_ssp, balls):
    from test_model_exchange import G, H0

    with cosim.Simulation(make_ssp({"ball": balls["fmi3"]}, step_size=STEP), stop_time=0.25) as sim:
        sim.step_until(0.1)
        sim.set_value("ball.push", G)
        res = sim.run()
    late = res["time"] > 0.1 + 1e-9
    expected = H0 - 0.5 * G * 0.1 ** 2 - G * 0.1 * (res["time"][late] - 0.1)
    assert np.max(np.abs(res["ball.h"][late] - expected)) < 1e-12


def test_chattering_is_refused_with_the_fmi3_names(make_ssp, balls):
    sim = cosim.Simulation(make_ssp({"ball": balls["fmi3"]}, step_size=STEP), stop_time=2.0,
                           start_values={"ball.v_min": 0.0, "ball.e": 0.5}, model_exchange={"ball": {"max_events": 20}})
    with pytest.raises(FMICallError, match=r"more than 20 events in the communication step") as info:
        sim.run()
    assert info.value.component == "ball" and info.value.result["time"][-1] > 0.5
    sim.close()


def test_a_clock_is_refused_naming_component_variable_and_feature(make_ssp, balls, tmp_path):
    clocked = MODEL_DESCRIPTION.replace(
        "  </ModelVariables>",
        '    <Clock name="tick" valueReference="17" causality="input" variability="discrete" '
        'intervalVariability="triggered"/>\n  </ModelVariables>')
    fmu = build_ball3(tmp_path, clocked)
    with pytest.raises(CosimError, match=r"component 'ball': variable 'tick' .*clocks are not supported"):
        cosim.Simulation(make_ssp({"ball": fmu}, step_size=STEP))


def test_co_simulation_asked_of_the_model_exchange_only_fmu_is_refused(make_ssp, balls):
    with pytest.raises(CosimError, match=r"component 'ball': co-simulation was asked for .* model exchange only"):
        cosim.Simulation(make_ssp({"ball": balls["fmi3"]}), model_exchange={"ball": False})


def test_fmpy_simulates_the_fmu(balls):
    from fmpy import simulate_fmu

    bounces, _, height = analytic()
    res = simulate_fmu(str(balls["fmi3"]), stop_time=2.0, output_interval=STEP, output=["h", "bounces"])
    assert res["bounces"][-1] == len(bounces)
    assert np.max(np.abs(res["h"] - [height(t) for t in res["time"]])) < 1e-3


def test_reset_runs_the_same_again(make_ssp, balls):
    with cosim.Simulation(make_ssp({"ball": balls["fmi3"]}, step_size=STEP), stop_time=1.0,
                          model_exchange={"ball": {"substeps": 2}}) as sim:
        first = sim.run().copy()
        events = list(sim._instances[0].events)
        sim.reset()
        second = sim.run()
        assert sim._instances[0].events == events and len(events) >= 4
        assert "fmi3Reset" in sim._instances[0].lifecycle
    np.testing.assert_array_equal(first["ball.h"], second["ball.h"])


def test_the_adapters_messages_name_the_fmi3_functions():
    from cosim.fmi.fmi3_me import _fmi3_names

    assert _fmi3_names("fmi2GetDerivatives returned fmi2Discard at t = 0.5 s; fmi2GetDerivativesX") == \
        "fmi3GetContinuousStateDerivatives returned fmi3Discard at t = 0.5 s; fmi2GetDerivativesX"
    assert _fmi3_names("fmi2NewDiscreteStates, fmi2DoStep") == "fmi3UpdateDiscreteStates, fmi2DoStep"
