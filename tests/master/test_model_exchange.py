"""FMI 2.0 model exchange in the master (cosim.fmi.fmi2_me), on a bouncing ball with every
kind of event (tests/master/me_fmu/bouncing_ball.c over the native FMI layer).

The ball's motion is piecewise quadratic, which the fourth-order Runge-Kutta method integrates
exactly: the fixed-step results differ from the analytic ones by the event location alone
(bisection to 1e-10 s). Stated tolerances: event times 1e-8 s and heights 1e-8 m for the
fixed-step solver; 1e-6 s and 1e-6 m for CVODE (rtol 1e-10).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

import cosim
from cosim import ssp as S
from cosim.errors import CosimError, FMICallError
from cosim.fmi.fmi2 import FMUInstance
from cosim.fmi.fmi2_me import ModelExchangeInstance

sys.path.insert(0, str(Path(__file__).parent / "me_fmu"))
from build_ball import build_ball  # noqa: E402

pytestmark = pytest.mark.fmu

G, E, H0, KICK_T, KICK_DV, H_MARK, V_MIN = 9.81, 0.8, 1.0, 0.3, 2.0, 0.5, 0.1
STEP = 0.01


@pytest.fixture(scope="module")
def balls(tmp_path_factory):
    from fmpy.validation import validate_fmu

    out = tmp_path_factory.mktemp("ball")
    fmus = {k: build_ball(out, kinds) for k, kinds in {"me": ("me",), "cs": ("cs",), "both": ("me", "cs")}.items()}
    for fmu in fmus.values():
        assert validate_fmu(str(fmu)) == [], fmu
    return fmus


def analytic(t_end=2.0):
    """Bounce times, the h_mark crossing and h(t) of the ball (push = 0), in closed form."""
    pieces = []  # (t0, h0, v0, resting)
    t, h, v = 0.0, H0, 0.0
    bounces, kicked = [], False
    while t < t_end:
        until = t_end if kicked else KICK_T
        s = (v + math.sqrt(v * v + 2 * G * h)) / G  # h + v s - g s^2/2 = 0
        pieces.append((t, h, v))
        if t + s <= until:
            t, h, v = t + s, 0.0, -E * (v - G * s)
            bounces.append(t)
            if v < V_MIN:
                pieces.append((t, 0.0, None))
                break
            continue
        s = until - t
        t, h, v = until, h + v * s - 0.5 * G * s * s, v - G * s + KICK_DV
        kicked = True

    def height(tq):
        t0, h0, v0 = max((p for p in pieces if p[0] <= tq), key=lambda p: p[0])
        if v0 is None:
            return 0.0
        s = tq - t0
        return h0 + v0 * s - 0.5 * G * s * s

    # h_mark: after the kick the ball falls through 0.5 m (h(0.3) = 0.55855 m)
    t0, h0, v0 = next(p for p in pieces if p[0] == KICK_T)
    cross = t0 + (v0 + math.sqrt(v0 * v0 + 2 * G * (h0 - H_MARK))) / G
    return bounces, cross, height


def _sim(make_ssp, fmu, stop=2.0, **kw):
    path = make_ssp({"ball": fmu}, step_size=STEP)
    return cosim.Simulation(path, stop_time=stop, **kw)


def test_analytic_reference_is_self_consistent():
    bounces, cross, height = analytic()
    assert 0.3 < cross < bounces[0] and abs(height(cross) - H_MARK) < 1e-12
    assert all(abs(height(b)) < 1e-12 for b in bounces) and len(bounces) >= 4


@pytest.mark.parametrize("solver,tol", [("fixed-step", 1e-8), ("cvode", 1e-6)], ids=["fixed-step", "cvode"])
def test_event_times_and_heights_match_the_analytic_ball(make_ssp, balls, solver, tol):
    bounces, cross, height = analytic()
    settings = {"solver": solver, "substeps": 4, "rtol": 1e-10}
    with _sim(make_ssp, balls["me"], model_exchange={"ball": settings}) as sim:
        res = sim.run()
        inst = sim._instances[0]
        assert isinstance(inst, ModelExchangeInstance) and inst.native_pointers is False
        events = list(inst.events)
    state = [t for t, k in events if k == "state"]
    assert len(state) == len(bounces), (state, bounces)
    assert np.max(np.abs(np.array(state) - bounces)) < tol
    assert [t for t, k in events if k == "time"] == [KICK_T]  # the integrator stops at the time event exactly
    step = [t for t, k in events if k == "step"]
    if solver == "fixed-step":  # at the end of the first substep after the crossing
        assert len(step) == 1 and 0 <= step[0] - cross <= STEP / 4 + 1e-12, (step, cross)
    else:
        assert len(step) == 1 and step[0] >= cross
    # the results at the communication points: heights, the bounce counter, the step event's flag
    h_exact = np.array([height(t) for t in res["time"]])
    assert np.max(np.abs(res["ball.h"] - h_exact)) < tol
    np.testing.assert_array_equal(res["ball.bounces"], [sum(b <= t for b in bounces) for t in res["time"]])
    assert not res["ball.below"][res["time"] < cross].any() and res["ball.below"][res["time"] > cross + STEP].all()


def test_an_fmu_with_both_kinds_runs_as_co_simulation_unless_asked(make_ssp, balls):
    _, _, height = analytic()
    with _sim(make_ssp, balls["both"], stop=1.0) as sim:
        cs = sim.run()
        assert type(sim._instances[0]) is FMUInstance and sim.model_exchange == {}
    with _sim(make_ssp, balls["both"], stop=1.0, model_exchange={"ball": True}) as sim:
        me = sim.run()
        assert isinstance(sim._instances[0], ModelExchangeInstance)
    h_exact = np.array([height(t) for t in cs["time"]])
    assert np.max(np.abs(cs["ball.h"] - h_exact)) < 1e-12  # the exact co-simulation step
    assert np.max(np.abs(me["ball.h"] - h_exact)) < 1e-8


def test_the_ssd_annotation_chooses_model_exchange_and_the_option_overrides_it(tmp_path, balls):
    structure = S.SystemStructure("t", S.System("t", components=[S.Component("ball", "resources/ball.fmu")]))
    el = '<sc:ModelExchange xmlns:sc="urn:stewart-cosim:ssp:1" solver="cvode" rtol="1e-9"/>'
    structure.system.components[0].annotations.append(S.Annotation(S.COSIM_ANNOTATION_TYPE, el))
    path = S.pack_ssp(tmp_path / "a.ssp", files={"SystemStructure.ssd": S.ssd_to_bytes(structure),
                                                 "resources/ball.fmu": balls["both"]})
    with cosim.Simulation(path) as sim:
        assert sim.model_exchange["ball"].solver == "cvode" and sim.model_exchange["ball"].rtol == 1e-9
    with cosim.Simulation(path, model_exchange={"ball": {"solver": "fixed-step", "substeps": 3}}) as sim:
        assert sim.model_exchange["ball"].solver == "fixed-step" and sim.model_exchange["ball"].substeps == 3
        assert sim.model_exchange["ball"].rtol == 1e-9  # the annotation's, not overridden
    with cosim.Simulation(path, model_exchange={"ball": False}) as sim:
        assert sim.model_exchange == {}


def test_model_exchange_asked_for_a_co_simulation_only_fmu_is_refused(make_ssp, balls):
    path = make_ssp({"ball": balls["cs"]}, step_size=STEP)
    with pytest.raises(CosimError, match=r"component 'ball': model exchange was asked for .*co-simulation only"):
        cosim.Simulation(path, model_exchange={"ball": {"solver": "cvode"}})
    with pytest.raises(CosimError, match=r"model_exchange names no component of the system: \['plant'\]"):
        cosim.Simulation(path, model_exchange={"plant": True})
    with pytest.raises(CosimError, match=r"component 'ball': co-simulation was asked for .* model exchange only"):
        cosim.Simulation(make_ssp({"ball": balls["me"]}), model_exchange={"ball": False})
    with pytest.raises(CosimError, match=r"unknown model-exchange setting 'solverr'"):
        cosim.Simulation(make_ssp({"ball": balls["me"]}), model_exchange={"ball": {"solverr": "cvode"}})


@pytest.mark.parametrize("solver", ["fixed-step", "cvode"])
def test_terminate_simulation_ends_the_run_with_the_results_kept(make_ssp, balls, solver):
    """terminateSimulation at the second bounce: the run ends at the last communication point before it,
    cleanly (no error), the request named in ``terminated_by``."""
    bounces, _, _ = analytic()
    sim = _sim(make_ssp, balls["me"], start_values={"ball.terminate_after": 2},
               model_exchange={"ball": {"solver": solver}})
    res = sim.run()
    req = sim.terminated_by
    assert req is not None and req.component == "ball" and "terminateSimulation" in req.message
    last = math.floor(bounces[1] / STEP) * STEP
    assert res["time"][-1] == pytest.approx(last, abs=1e-12) and req.time == pytest.approx(last, abs=1e-12)
    sim.close()


def test_a_discarded_derivative_is_refused_naming_the_feature(make_ssp, balls):
    sim = _sim(make_ssp, balls["me"], start_values={"ball.discard_after": 0.5})
    with pytest.raises(FMICallError, match=r"fmi2GetDerivatives returned fmi2Discard at t = 0\.50.*feature not "
                                           r"supported") as info:
        sim.run()
    assert "discard_after = 0.5 s" in "\n".join(info.value.log)
    assert info.value.result["time"][-1] == pytest.approx(0.5, abs=1e-12)
    sim.close()


def test_chattering_events_are_refused(make_ssp, balls):
    # no rest speed: the bounces come ever faster (a Zeno ball); at most 20 events per step
    sim = _sim(make_ssp, balls["me"], start_values={"ball.v_min": 0.0, "ball.e": 0.5},
               model_exchange={"ball": {"max_events": 20}})
    with pytest.raises(FMICallError, match=r"more than 20 events in the communication step"):
        sim.run()
    sim.close()


def test_an_input_is_held_over_the_step(make_ssp, balls):
    # push = g from t = 0.1 s: the ball keeps the velocity it had (-g * 0.1) and falls linearly
    with _sim(make_ssp, balls["me"], stop=0.25) as sim:
        sim.step_until(0.1)
        sim.set_value("ball.push", G)
        res = sim.run()
    late = res["time"] > 0.1 + 1e-9
    expected = H0 - 0.5 * G * 0.1 ** 2 - G * 0.1 * (res["time"][late] - 0.1)
    assert np.max(np.abs(res["ball.h"][late] - expected)) < 1e-12


def test_the_command_line_option(make_ssp, balls, tmp_path, capsys):
    from stewart_cosim.cli import _model_exchange_option, main

    assert _model_exchange_option(["ball:solver=cvode,substeps=4", "other"]) == {
        "ball": {"solver": "cvode", "substeps": "4"}, "other": True}
    path = make_ssp({"ball": balls["both"]}, step_size=STEP)
    csv = tmp_path / "ball.csv"
    assert main(["run", str(path), "--stop-time", "0.5", "--csv", str(csv), "--build-dir", str(tmp_path),
                 "--model-exchange", "ball:solver=fixed-step,substeps=4"]) == 0
    rows = np.genfromtxt(csv, delimiter=",", names=True)
    _, _, height = analytic()
    assert abs(rows["ballh"][-1] - height(0.5)) < 1e-8
    assert main(["run", str(path), "--stop-time", "0.1", "--no-csv", "--build-dir", str(tmp_path),
                 "--model-exchange", "ball:solver=rk45"]) != 0
    assert "solver 'rk45' is not one of ('fixed-step', 'cvode')" in capsys.readouterr().err


@pytest.mark.parametrize("kind", ["me", "cs"])
def test_a_discrete_input_is_set_in_event_mode(make_ssp, balls, kind):
    """``hold`` (Boolean input) from 0.1 to 0.2 s: the ball stays at h(0.1), then falls on from there."""
    with _sim(make_ssp, balls[kind], stop=0.25, model_exchange={"ball": {"substeps": 2}} if kind == "me" else None
              ) as sim:
        sim.step_until(0.1)
        sim.set_value("ball.hold", True)
        sim.step_until(0.2)
        sim.set_value("ball.hold", False)
        res = sim.run()
        events = list(sim._instances[0].events) if kind == "me" else [(0.1, "input"), (0.2, "input")]
    inputs = [e for e in events if e[1] == "input"]  # at the FMU's time, t_k to the last bit or so
    assert len(inputs) == 2 and inputs[0][0] == pytest.approx(0.1, abs=1e-15) and \
        inputs[1][0] == pytest.approx(0.2, abs=1e-15)
    t = res["time"]
    held = (t >= 0.1 - 1e-9) & (t <= 0.2 + 1e-9)
    h1 = H0 - 0.5 * G * 0.1 ** 2
    np.testing.assert_allclose(res["ball.h"][held], h1, rtol=0, atol=1e-12)
    late = t > 0.2 + 1e-9
    s = t[late] - 0.2
    np.testing.assert_allclose(res["ball.h"][late], h1 - G * 0.1 * s - 0.5 * G * s * s, rtol=0, atol=1e-12)


def test_reset_runs_the_same_again(make_ssp, balls):
    with _sim(make_ssp, balls["me"], stop=1.0, model_exchange={"ball": {"substeps": 2}}) as sim:
        first = sim.run().copy()
        events = list(sim._instances[0].events)
        sim.reset()
        second = sim.run()
        assert sim._instances[0].events == events
    np.testing.assert_array_equal(first["ball.h"], second["ball.h"])


def test_the_native_model_exchange_layer_refuses_calls_out_of_order(balls, tmp_path):
    """The layer under the ball (and the model-exchange plant): FMI 2.0's modes, with messages."""
    import ctypes

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Model

    md = read_model_description(str(balls["both"]))
    messages = []
    fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(balls["both"]), str(tmp_path / "ball")),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="ball")
    from fmpy.fmi2 import fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2CallbackAllocateMemoryTYPE, \
        fmi2CallbackFreeMemoryTYPE
    from fmpy import calloc, free

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: messages.append(msg.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu.instantiate(callbacks=cb, loggingOn=True)
    raw, c = fmu._functions, fmu.component
    x = (ctypes.c_double * 2)()
    assert raw["fmi2GetContinuousStates"](c, x, 2) == 3  # before initialization
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()  # now in event mode
    assert raw["fmi2SetContinuousStates"](c, x, 2) == 3
    assert "fmi2SetContinuousStates is not allowed in event mode" in messages[-1]
    assert raw["fmi2CompletedIntegratorStep"](c, 1, ctypes.byref(ctypes.c_int()), ctypes.byref(ctypes.c_int())) == 3
    fmu.enterContinuousTimeMode()
    assert raw["fmi2GetContinuousStates"](c, x, 3) == 3 and "asked for 3 values, but BouncingBall has 2" in messages[-1]
    assert raw["fmi2GetContinuousStates"](c, x, 2) == 0 and list(x) == [1.0, 0.0]
    do_step = fmu.dll.fmi2DoStep  # the same binary serves co-simulation
    do_step.argtypes, do_step.restype = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int], ctypes.c_int
    assert do_step(c, 0.0, 0.1, 1) == 3 and "instantiated for model exchange" in messages[-1]
    assert raw["fmi2NewDiscreteStates"](c, None) == 3 and "not allowed in continuous-time mode" in messages[-1]
    fmu.terminate()
    fmu.freeInstance()


def test_an_fmu_state_keeps_the_event_or_continuous_time_mode(balls, tmp_path):
    """A state saved in event mode restores event mode, one saved in continuous-time mode that mode,
    whatever mode the instance is in when it is restored; serialized too."""
    import ctypes

    from fmpy import calloc, extract, free, read_model_description
    from fmpy.fmi2 import (FMU2Model, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                           fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

    md = read_model_description(str(balls["me"]))
    messages = []
    fmu = FMU2Model(guid=md.guid, unzipDirectory=extract(str(balls["me"]), str(tmp_path / "ball")),
                    modelIdentifier=md.modelExchange.modelIdentifier, instanceName="ball")
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: messages.append(msg.decode()))
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    fmu.instantiate(callbacks=cb, loggingOn=True)
    raw, c = fmu._functions, fmu.component
    x = (ctypes.c_double * 2)()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()  # event mode
    in_event = fmu.getFMUstate()
    blob = fmu.serializeFMUstate(in_event)
    fmu.enterContinuousTimeMode()
    in_continuous = fmu.getFMUstate()
    assert raw["fmi2NewDiscreteStates"](c, None) == 3  # the control: refused in continuous-time mode

    def in_event_mode():
        """Each mode's own call answers: fmi2SetContinuousStates only in continuous-time mode."""
        status = raw["fmi2SetContinuousStates"](c, x, 2)
        assert status in (0, 3), messages[-1:]
        return status == 3 and "not allowed in event mode" in messages[-1]

    assert raw["fmi2GetContinuousStates"](c, x, 2) == 0 and not in_event_mode()
    fmu.setFMUstate(in_event)  # restored while in continuous-time mode
    assert in_event_mode()
    fmu.setFMUstate(in_continuous)  # restored while in event mode
    assert not in_event_mode()
    copy = fmu.deSerializeFMUstate(blob)
    fmu.setFMUstate(copy)
    assert in_event_mode()
    for st in (in_event, in_continuous, copy):
        fmu.freeFMUstate(st)
    fmu.terminate()
    fmu.freeInstance()


@pytest.mark.parametrize("solver", ["fixed-step", "cvode"])
@pytest.mark.parametrize("step,kick", [(0.1, 0.3), (0.1, 0.7), (0.003, 0.3), (1e-3, 0.6)],
                         ids=["0.1-0.3", "0.1-0.7", "0.003-0.3", "0.001-0.6"])
def test_a_time_event_on_or_off_the_grid_is_handled_once_at_its_time(make_ssp, balls, solver, step, kick):
    """Three steps of 0.1 s end at 0.30000000000000004: a kick at 0.3 is still handled there, once."""
    path = make_ssp({"ball": balls["me"]}, step_size=step)
    stop = math.floor(1.0 / step + 1e-9) * step  # about 1 s, on the grid (0.999 s for steps of 3 ms)
    with cosim.Simulation(path, stop_time=stop, start_values={"ball.kick.time": kick},
                          model_exchange={"ball": {"solver": solver, "substeps": 3}}) as sim:
        sim.run()
        timed = [t for t, k in sim._instances[0].events if k == "time"]
    assert len(timed) == 1 and timed[0] == pytest.approx(kick, abs=1e-15)


@pytest.mark.parametrize("implementation, kinds, expected", [
    ("ModelExchange", ("cs", "me"), "me"),
    ("CoSimulation", ("cs", "me"), "cs"),
    ("any", ("cs", "me"), "cs"),
    ("any", ("me",), "me"),
    ("ModelExchange", ("cs",), "refused"),
    ("CoSimulation", ("me",), "refused"),
])
def test_the_components_ssp_implementation_is_honoured(implementation, kinds, expected):
    """SSP's Component/@implementation picks the FMU's interface (unless an annotation or the
    model_exchange option says otherwise); asking for one the FMU lacks is refused, naming it."""
    from types import SimpleNamespace

    from cosim.errors import CosimError
    from cosim.fmi.fmi2_me import ModelExchangeSettings, component_settings
    from cosim.ssp import Component

    comp = Component("c", "resources/c.fmu", implementation=implementation)
    md = SimpleNamespace(coSimulation=object() if "cs" in kinds else None,
                         modelExchange=object() if "me" in kinds else None)
    if expected == "refused":
        with pytest.raises(CosimError, match=r"component 'c'.*implementation=\"" + implementation):
            component_settings(comp, md)
        return
    got = component_settings(comp, md)
    assert isinstance(got, ModelExchangeSettings) if expected == "me" else got is None
    if "cs" in kinds and "me" in kinds:  # the master's option still wins
        assert component_settings(comp, md, False) is None
        assert isinstance(component_settings(comp, md, True), ModelExchangeSettings)
