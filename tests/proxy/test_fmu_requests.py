"""What an FMU asks of the master: to end the simulation, and a tolerance.

- **End the simulation.** CrashTest's ``crash_mode`` 5 returns fmi2Discard from the step
  that starts at ``crash_time`` with ``fmi2GetBooleanStatus(fmi2Terminated)`` true
  (FMI 2.0 section 4.2.3). The run ends there cleanly: every row up to t = crash_time
  is kept, no error is raised (fmpy does the same), ``terminated_by`` names the component
  and the time, in process and out of process; ``stewart-cosim run`` says so and exits 0.
  A plain discard (no fmi2Terminated) stays an error.
- **Tolerance.** CrashTest's default experiment states ``tolerance="1e-07"`` and it reports
  the tolerance it was given: the master passes the FMU's own (as fmpy does), or the one
  asked for (``tolerance=``, ``--tolerance``).
"""
from __future__ import annotations

import numpy as np
import pytest

from cosim import FMICallError, Simulation, simulate_ssp
from stewart_cosim.cli import main

from crashkit import CRASH_TIME, STEP, STOP_TIME, crash

pytestmark = pytest.mark.fmu


@pytest.mark.parametrize("out_of_process", [False, True], ids=["in-process", "out-of-process"])
def test_an_fmus_request_to_end_the_simulation_ends_it_cleanly(crash_system, out_of_process):
    with Simulation(crash_system, start_values=crash("stop"), out_of_process=["vendor"] if out_of_process else [],
                    stop_time=STOP_TIME) as sim:
        res = sim.run()
        req = sim.terminated_by
        assert req is not None and req.component == "vendor" and req.time == pytest.approx(CRASH_TIME, abs=1e-12)
        assert "asks to end" in req.message
        assert sim.time == pytest.approx(CRASH_TIME, abs=1e-12)
        k = round(CRASH_TIME / STEP)
        assert len(res) == k + 1 and res["time"][-1] == pytest.approx(CRASH_TIME, abs=1e-12)
        assert np.array_equal(res["vendor.steps"], np.arange(k + 1))  # every step up to the request
        assert sim.advance(10) == pytest.approx(CRASH_TIME, abs=1e-12)  # nothing more to step
        sim.reset()  # a reset starts over: the request is forgotten
        assert sim.terminated_by is None


def test_a_plain_discard_stays_an_error(crash_system, monkeypatch):
    """The same step refused, but the FMU does not say fmi2Terminated: an FMICallError, rows kept."""
    from cosim.fmi.fmi2 import FMUInstance

    monkeypatch.setattr(FMUInstance, "asks_to_terminate", lambda self: False)
    with pytest.raises(FMICallError) as e:
        simulate_ssp(crash_system, stop_time=STOP_TIME, start_values=crash("stop"))
    assert e.value.component == "vendor" and e.value.status == 2
    assert len(e.value.result) == round(CRASH_TIME / STEP) + 1


def test_the_command_line_says_who_ended_the_run_and_exits_0(crash_system, tmp_path, capsys):
    csv = tmp_path / "run.csv"
    code = main(["run", str(crash_system), "--stop-time", str(STOP_TIME), "--csv", str(csv),
                 "--set", "vendor.crash_mode=5", "--set", f"vendor.crash_time={CRASH_TIME}"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "stopped     component 'vendor' asked to end the simulation at t = 0.05 s" in out
    rows = np.genfromtxt(csv, delimiter=",", names=True)
    assert len(rows) == round(CRASH_TIME / STEP) + 1


def test_the_fmus_own_tolerance_or_the_one_asked_for(crash_system):
    res = simulate_ssp(crash_system, stop_time=5 * STEP)
    assert res["vendor.tolerance"][-1] == 1e-7 and res["sink.tolerance"][-1] == 1e-7
    res = simulate_ssp(crash_system, stop_time=5 * STEP, tolerance=1e-10)
    assert res["vendor.tolerance"][-1] == 1e-10
    with pytest.raises(ValueError, match="tolerance must be a positive number"):
        Simulation(crash_system, tolerance=-1.0)


def test_a_stop_time_off_the_grid_is_refused_with_the_nearest(crash_system, capsys):
    with pytest.raises(ValueError, match=r"the nearest are 0\.0999 s and 0\.1002 s"):
        simulate_ssp(crash_system, stop_time=0.1, step_size=3e-4)
    code = main(["run", str(crash_system), "--stop-time", "0.1", "--step", "0.0003", "--no-csv"])
    assert code == 2
    assert "0.0999 s and 0.1002 s" in capsys.readouterr().err
