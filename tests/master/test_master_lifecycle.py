"""The FMI calling sequence of a normal run, resource cleanup, progress bar, ``--set`` parsing."""
from __future__ import annotations

import os
import sys

import pytest

from cosim import Simulation, simulate_ssp
from cosim.master.parameters import parse_set_options

H = 1e-3


@pytest.mark.fmu
def test_calling_sequence_of_a_normal_run(make_ssp, fmus):
    ssp = make_ssp({"src": fmus["source"], "gain": fmus["gain"]}, [("src.y", "gain.u")])
    sim = Simulation(ssp, step_size=H)
    sim.advance(3)
    sim.close()
    for inst in sim._instances:
        assert inst.lifecycle == ["fmi2Instantiate", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
                                  "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2FreeInstance"]
    sim.close()  # idempotent
    assert sim.state == "closed"


@pytest.mark.fmu
def test_extracted_files_and_sys_path_cleaned_up(make_ssp, fmus):
    # pythonfmu prepends every instance's resources folder to sys.path and never removes it
    before = list(sys.path)
    ssp = make_ssp({"src": fmus["source"], "gain": fmus["gain"]}, [("src.y", "gain.u")])
    with Simulation(ssp, step_size=H) as sim:
        sim.advance(1)
        workdir = sim._workdir
        assert any(p.startswith(workdir) for p in sys.path)
    assert not os.path.exists(workdir)
    assert sys.path == before


@pytest.mark.fmu
def test_progress_bar(make_ssp, fmus, capsys):
    ssp = make_ssp({"src": fmus["source"]})
    res = simulate_ssp(ssp, stop_time=0.5, step_size=H, progress=True)
    assert res["time"][-1] == 0.5
    captured = capsys.readouterr()
    assert captured.out == ""  # the bar goes to stderr, the library prints nothing


@pytest.mark.parametrize("items, expected", [
    pytest.param(["a.b=1"], {"a.b": "1"}, id="one"),
    pytest.param(["plant.leg.force[1] = 2.5", "a.b=x", "a.b=y"], {"plant.leg.force[1]": "2.5", "a.b": "y"},
                 id="dots-spaces-last-wins"),
    pytest.param(["c.label=a=b"], {"c.label": "a=b"}, id="equals-in-value"),
])
def test_parse_set_options(items, expected):
    assert parse_set_options(items) == expected


@pytest.mark.parametrize("item", ["novalue", "=3"])
def test_parse_set_options_refuses(item):
    with pytest.raises(ValueError, match="component.variable=value"):
        parse_set_options([item])
