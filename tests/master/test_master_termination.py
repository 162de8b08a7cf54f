"""An FMU that ends the simulation inside a communication step.

StopMidStep (``stop_fmu/stop_midstep.c``) ends the step that would pass ``t_end``
there: fmi2Discard, fmi2Terminated true, and fmi2LastSuccessfulTime = t_end (FMI 2.0
section 4.2.3). fmpy's ``simulate_fmu`` (0.3.32, ``simulation.py``) then records one last
row at the last successful time; so does the master, with the FMU's outputs read after the
discarded step, and it names that time. An FMU that says no later time (the step's start,
or no answer) ends the run at the last communication point, as before. The Reference FMUs'
Stair does the same at t = 9 s with h = 0.2 s (fmpy: 46 rows, counter 10 at 9.0).
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from cosim import Simulation
from cosim.master.recording import CSVRecorder
from stewart_cosim.cli import main

sys.path.insert(0, str(Path(__file__).resolve().parent / "stop_fmu"))
from build_stop import build_stop_fmu  # noqa: E402

pytestmark = pytest.mark.fmu

H = 0.01
T_END = 0.055  #: inside the step from 0.05 (k = 5) to 0.06
STOP_TIME = 0.1


@pytest.fixture(scope="module")
def stop_ssp(tmp_path_factory):
    from cosim_testkit import make_system, write_package

    work = tmp_path_factory.mktemp("stop_fmu")
    fmus = {"stop": build_stop_fmu(work)}
    return write_package(work / "stop", make_system(fmus, step_size=H), fmus)


def test_a_last_row_at_the_time_the_fmu_reached(stop_ssp, tmp_path):
    csv = tmp_path / "run.csv"
    with Simulation(stop_ssp, stop_time=STOP_TIME, recorders=[CSVRecorder(csv, decimation=2)]) as sim:
        res = sim.run()
        req = sim.terminated_by
        assert req.component == "stop" and req.time == T_END and req.step_start == pytest.approx(0.05, abs=1e-15)
        assert req.step_index == 5 and sim.step_index == 5
        assert "t = 0.055 s, reached inside the step from t = 0.05 s" in str(req) and "t_end reached" in str(req)
    np.testing.assert_allclose(res["time"], [0.0, 0.01, 0.02, 0.03, 0.04, 0.05, T_END], rtol=0, atol=1e-15)
    np.testing.assert_allclose(res["stop.y"], res["time"], rtol=0, atol=1e-15)  # y: the FMU's own time
    assert list(res["stop.steps"]) == [0, 1, 2, 3, 4, 5, 5]  # the last step was not completed
    rows = np.genfromtxt(csv, delimiter=",", names=True)  # decimated by 2, and the last row all the same
    np.testing.assert_allclose(rows["time"], [0.0, 0.02, 0.04, T_END], rtol=0, atol=1e-15)


@pytest.mark.parametrize("report", [1, 2], ids=["no-progress", "no-answer"])
def test_no_later_time_ends_the_run_at_the_last_communication_point(stop_ssp, report):
    with Simulation(stop_ssp, stop_time=STOP_TIME, start_values={"stop.report": report}) as sim:
        res = sim.run()
        req = sim.terminated_by
    assert req.time == pytest.approx(0.05, abs=1e-15) and "reached inside the step from" not in str(req)
    assert "t_end reached" in req.message  # the FMU's own line, not the refused status query's
    np.testing.assert_allclose(res["time"], [0.0, 0.01, 0.02, 0.03, 0.04, 0.05], rtol=0, atol=1e-15)


def test_on_the_grid_the_run_ends_there_without_a_second_row(stop_ssp):
    with Simulation(stop_ssp, stop_time=STOP_TIME, start_values={"stop.t_end": 0.05}) as sim:
        res = sim.run()
    assert sim.terminated_by.time == pytest.approx(0.05, abs=1e-15)
    assert len(res) == 6 and res["time"][-1] == pytest.approx(0.05, abs=1e-15)


def test_the_command_line_names_the_time(stop_ssp, tmp_path, capsys):
    csv = tmp_path / "run.csv"
    assert main(["run", str(stop_ssp), "--stop-time", str(STOP_TIME), "--csv", str(csv)]) == 0
    out = capsys.readouterr().out
    assert "stopped     component 'stop' asked to end the simulation at t = 0.055 s, reached inside the step " \
           "from t = 0.05 s" in out, out
    assert "done        5 steps to t = 0.05 s, and the last row at t = 0.055 s" in out, out
    rows = np.genfromtxt(csv, delimiter=",", names=True, deletechars="")
    assert rows["time"][-1] == T_END and rows["stop.y"][-1] == T_END


@pytest.mark.parametrize("terminate, last, expected", [
    (True, 9.0, 9.0), (False, 9.0, None), (True, float("nan"), None),
], ids=["terminated", "not-terminated", "no-time"])
def test_fmi3_last_successful_time_of_a_step_that_ends_the_run(terminate, last, expected):
    """fmi3DoStep's out-arguments (eventHandlingNeeded, terminateSimulation, earlyReturn,
    lastSuccessfulTime) as the adapter keeps them: the time counts only with terminateSimulation."""
    from ctypes import c_bool, c_double

    from cosim.fmi.fmi3 import FMI3Instance

    inst = FMI3Instance.__new__(FMI3Instance)
    inst._step_flags = (c_bool(False), c_bool(terminate), c_bool(False), c_double(last))
    assert inst.last_successful_time() == expected
