"""A failing FMU: typed error with context, partial results kept, legal FMI cleanup.

The fake slaves run under the project's FMI layer (``fmus/pyfmu``): a Python
exception is fmi2Error, or fmi2Fatal when it asks for it (``fmi2_status = 4``), and a
``do_step`` returning False is fmi2Discard; log messages are forwarded with their status.
"""
from __future__ import annotations

import numpy as np
import pytest

from cosim import CosimError, CSVRecorder, FMICallError, HDF5Recorder, Simulation, simulate_ssp

H = 1e-3


def _system(make_ssp, fmus):
    return make_ssp({"src": fmus["source"], "faulty": fmus["faulty"], "gain": fmus["gain"]},
                    [("src.y", "faulty.u"), ("faulty.y", "gain.u")])


@pytest.mark.fmu
class TestFatal:
    def test_error_names_component_function_time_and_log(self, make_ssp, fmus, tmp_path):
        csv_path = tmp_path / "out.csv"
        sim = Simulation(_system(make_ssp, fmus), step_size=H, start_values={"faulty.fail_time": 0.01},
                         recorders=[CSVRecorder(csv_path, chunk_rows=4)])
        with pytest.raises(FMICallError) as e:
            sim.step_until(1.0)
        err = e.value
        assert (err.component, err.function, err.status, err.status_name) == ("faulty", "fmi2DoStep", 4, "fmi2Fatal")
        assert err.time == 0.01 and err.step_index == 10
        assert any("simulated crash at t=0.01" in line for line in err.log)
        msg = str(err)
        for part in ("fmi2DoStep", "'faulty'", "fmi2Fatal", "t = 0.01", "simulated crash", "What to do"):
            assert part in msg
        # partial result: t_0 .. t_10, nothing lost
        assert err.result["time"][-1] == 0.01 and len(err.result) == 11
        np.testing.assert_allclose(err.result["time"], np.arange(11) * H, atol=1e-15)
        # the CSV was flushed and closed with the same rows
        data = np.genfromtxt(csv_path, delimiter=",", names=True)
        assert len(data) == 11
        np.testing.assert_array_equal(data["time"], err.result["time"])
        assert sim.state == "failed"
        with pytest.raises(CosimError, match="failed"):
            sim.advance(1)
        sim.close()

    def test_fmi_calling_sequence_after_fatal(self, make_ssp, fmus):
        sim = Simulation(_system(make_ssp, fmus), step_size=H, start_values={"faulty.fail_time": 0.002})
        with pytest.raises(FMICallError):
            sim.advance(10)
        by_name = {i.name: i for i in sim._instances}
        # after fmi2Fatal no further call to that instance but fmi2FreeInstance (the master leaves
        # pythonfmu-binary FMUs allocated instead: their free double-releases Python objects)
        assert by_name["faulty"].lifecycle[-2:] == ["fmi2ExitInitializationMode", "fmi2FreeInstance"]
        assert by_name["faulty"].state == "freed"
        # the other FMUs are terminated and freed
        for other in ("src", "gain"):
            assert by_name[other].lifecycle[-2:] == ["fmi2Terminate", "fmi2FreeInstance"]
            assert by_name[other].state == "freed"
        sim.close()

    def test_failure_in_initialization(self, make_ssp, fmus):
        with pytest.raises(FMICallError) as e:
            simulate_ssp(_system(make_ssp, fmus), stop_time=0.01, step_size=H, start_values={"faulty.fail_in_init": True})
        err = e.value
        assert err.function == "fmi2ExitInitializationMode" and err.component == "faulty"
        assert any("fail_in_init=true refused" in line for line in err.log)
        assert "start values or parameters" in str(err)
        assert err.result is not None and len(err.result) == 0

    def test_reset_after_failure_reinstantiates(self, make_ssp, fmus, tmp_path):
        csv_path = tmp_path / "first.csv"
        with Simulation(_system(make_ssp, fmus), step_size=H, start_values={"faulty.fail_time": 0.002},
                        recorders=[CSVRecorder(csv_path)]) as sim:
            with pytest.raises(FMICallError):
                sim.advance(10)
            sim.reset(start_values={"faulty.fail_time": 1e9})
            sim.advance(10)
            assert sim.time == 0.01 and len(sim.result) == 11
        # the first run's file is kept, not overwritten by the second run
        assert len(csv_path.read_text().splitlines()) == 1 + 3


@pytest.mark.fmu
class TestDiscard:
    def test_discard(self, make_ssp, fmus, tmp_path):
        h5 = tmp_path / "out.h5"
        sim = Simulation(_system(make_ssp, fmus), step_size=H, start_values={"faulty.discard_time": 0.005},
                         recorders=[HDF5Recorder(h5, chunk_rows=2)])
        with pytest.raises(FMICallError) as e:
            sim.advance(100)
        err = e.value
        assert (err.function, err.status_name, err.time) == ("fmi2DoStep", "fmi2Discard", 0.005)
        assert any(line.startswith("[ERROR]") and "rejected at t=0.005" in line for line in err.log)
        assert "discarded the step" in str(err)
        # after fmi2Discard the standard allows fmi2Terminate, then fmi2FreeInstance
        faulty = next(i for i in sim._instances if i.name == "faulty")
        assert faulty.lifecycle[-2:] == ["fmi2Terminate", "fmi2FreeInstance"]
        import h5py

        with h5py.File(h5) as f:
            np.testing.assert_array_equal(f["results"]["time"], err.result["time"])
        sim.close()


class TestAdvice:
    """What to do depends on the cause, as the FMU's log gives it."""

    STEP_REFUSED = ("[ERROR] logStatusError: fmi2DoStep: CommunicationStepError: communication step 0.00025 s "
                    "at t = 0 s is not a whole multiple of the controller's sample period sample_period = "
                    "0.0005 s; run the master at a multiple of 0.0005 s or set sample_period")

    @pytest.mark.parametrize("status", [2, 3], ids=["discard", "error"])
    def test_a_step_that_is_not_a_multiple_of_the_period_asks_for_a_multiple(self, status):
        err = FMICallError("controller", "fmi2DoStep", status, 0.0, [self.STEP_REFUSED], step_index=0)
        assert err.refused_step_multiple() == "0.0005"
        assert "a step that is a whole multiple of 0.0005 s" in str(err)
        assert "try a smaller step size" not in str(err)

    def test_fmi3_too(self):
        err = FMICallError("controller", "fmi3DoStep", 3, 0.0, [self.STEP_REFUSED.replace("fmi2", "fmi3")])
        assert "a step that is a whole multiple of 0.0005 s" in str(err)

    def test_a_discard_without_that_cause_keeps_the_smaller_step(self):
        err = FMICallError("plant", "fmi2DoStep", 2, 0.1, ["state diverged"])
        assert err.refused_step_multiple() is None
        assert "try a smaller step size" in str(err)

    def test_the_result_hint_is_for_python_callers_only(self):
        err = FMICallError("plant", "fmi2DoStep", 3, 0.1, ["boom"])
        assert str(err).endswith(FMICallError.RESULT_HINT)
        assert FMICallError.RESULT_HINT not in err.describe(result_hint=False)
        assert err.describe(result_hint=False) == str(err)[:-len(FMICallError.RESULT_HINT) - 1]


@pytest.mark.fmu
def test_ctrl_c_between_two_observers_leaves_them_with_the_same_rows(default_ssp):
    """The kernel hands each block of rows to the observers one after the other; a Ctrl-C that came while
    the first took its block left the second a block short (the CLI said "partial results: 12489 rows",
    then "written ... (16585 rows)"). The interrupt is held until every observer has the block."""
    import os
    import signal

    from cosim import MemoryRecorder
    from cosim.master.recording import Observer

    class Interrupter(Observer):
        rows = 0

        def steps_complete(self, step_indices, times, rows):
            self.rows += len(times)
            if self.rows > 1000:
                os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C: delivered to Python's handler

        def simulation_initialized(self, step_index, time, bus):
            self.rows += 1

        def step_complete(self, step_index, time, bus):
            self.rows += 1

    first, memory = Interrupter(), MemoryRecorder(["plant.payload.pose[1]"])
    sim = Simulation(default_ssp, recorders=[first, memory], record=False)
    try:
        sim.initialize()
        if sim._kernel_plan() is None:
            pytest.skip("the compiled stepping kernel is not available")
        with pytest.raises(KeyboardInterrupt):
            sim.step_until(20.0)
        assert first.rows > 1000
        assert len(memory) == first.rows
    finally:
        sim.close()
