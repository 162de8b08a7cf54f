"""The plant as FMI 2.0 model exchange (StewartPlatformNativeME, ``ssp/me_plant.ssd``).

The master integrates it (cosim.fmi.fmi2_me) with the co-simulation plant's method (RK4,
one substep) and inputs held as that plant holds them (forces constant, the base motion's
Taylor polynomial from the communication point): it gives the native co-simulation plant's
numbers to 1e-12 relative. CVODE (rtol 1e-8) agrees to 1e-6 relative, the co-simulation
plant's own RK4 error at 0.5 ms being about 2e-7.
"""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

import cosim
from stewart_cosim.system import SSP_SOURCE, runnable_ssp

from test_native_swap import ESTIMATE, FORCE, POSE, SCENARIOS, _worst

pytestmark = pytest.mark.fmu


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("me_plant")


def _run(build_dir, ssd, parameter_set, stop_time, model_exchange=None):
    r = runnable_ssp(SSP_SOURCE / ssd, build_dir=build_dir)
    names = POSE + FORCE + ESTIMATE
    res = cosim.simulate_ssp(r.path, stop_time=stop_time, step_size=5e-4, parameter_set=parameter_set,
                             ssd_name=r.ssd_name, output=names, model_exchange=model_exchange)
    return {n: res[n] for n in names} | {"time": res["time"]}


@pytest.mark.parametrize("scenario", list(SCENARIOS), ids=list(SCENARIOS))
@pytest.mark.parametrize("solver,tol", [("fixed-step", 1e-12), ("cvode", 1e-6)], ids=["fixed-step", "cvode"])
def test_the_model_exchange_plant_gives_the_co_simulation_plants_numbers(build_dir, scenario, solver, tol):
    parameter_set, stop_time = SCENARIOS[scenario]
    cs = _run(build_dir, "native_plant.ssd", parameter_set, stop_time)
    me = _run(build_dir, "me_plant.ssd", parameter_set, stop_time,
              None if solver == "fixed-step" else {"plant": {"solver": "cvode"}})
    assert len(me["time"]) == len(cs["time"]) == round(stop_time / 5e-4) + 1
    worst = _worst(cs, me)
    assert max(worst.values()) <= tol, worst


def test_jacobi_too(build_dir):
    """The adapter under the Jacobi loop: the same agreement (2 s default experiment: 5.7e-13 measured)."""
    names = POSE + FORCE + ESTIMATE
    runs = []
    for ssd in ("native_plant.ssd", "me_plant.ssd"):
        r = runnable_ssp(SSP_SOURCE / ssd, build_dir=build_dir)
        res = cosim.simulate_ssp(r.path, stop_time=0.5, ssd_name=r.ssd_name, output=names, scheme="jacobi")
        runs.append({n: res[n] for n in names})
    assert max(_worst(*runs).values()) <= 1e-12


def test_more_substeps_move_the_model_exchange_plant_off_the_one_substep_results(build_dir):
    """The substeps are the master's: 4 RK4 substeps differ from the 1-substep plant by its RK4 error."""
    cs = _run(build_dir, "native_plant.ssd", "sine_60.6", 0.2)
    me = _run(build_dir, "me_plant.ssd", "sine_60.6", 0.2, {"plant": {"substeps": 4}})
    worst = max(_worst(cs, me).values())
    assert 1e-9 < worst < 1e-5, worst


def test_the_me_plant_is_a_clean_model_exchange_fmu_that_fmpy_simulates(build_dir):
    import fmpy
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu

    r = runnable_ssp(SSP_SOURCE / "me_plant.ssd", build_dir=build_dir)
    fmu = build_dir / "fmus" / "StewartPlatformNativeME.fmu"
    assert r.path.is_file() and fmu.is_file()
    assert validate_fmu(str(fmu)) == []
    md = read_model_description(str(fmu))
    assert md.coSimulation is None and md.modelExchange is not None and len(md.derivatives) == 12
    with zipfile.ZipFile(fmu) as z:
        assert "sources/fmi2_native_me.c" in z.namelist()
    # fmpy's own model-exchange loop: a free decay from an initial offset, passive (no input)
    start = {"initial.pose[1]": 1e-4}
    me = fmpy.simulate_fmu(str(fmu), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                           stop_time=0.1, output_interval=5e-4, start_values=start, output=["payload.pose[1]"])
    cs_fmu = build_dir / "fmus" / "StewartPlatformNative.fmu"
    cs = fmpy.simulate_fmu(str(cs_fmu), stop_time=0.1, output_interval=5e-4, start_values={**start,
                           "solver.substeps": 16}, output=["payload.pose[1]"])
    assert me["payload.pose[1]"][0] == 1e-4 and abs(me["payload.pose[1]"]).min() < 0.5e-4  # it moves
    n = min(len(me), len(cs))
    np.testing.assert_allclose(me["time"][:n], cs["time"][:n], atol=1e-12)
    assert np.max(np.abs(me["payload.pose[1]"][:n] - cs["payload.pose[1]"][:n])) < 1e-8 * 1e-4  # 5e-14 m measured
