"""FMI 3.0 in the system: variant SSDs whose controller (``ssp/fmi3_controller.ssd``) or plant and
controller (``ssp/fmi3.ssd``) are the native FMUs exported as FMI 3.0 co-simulation (``LADRCNative3``,
``StewartPlatformNative3``: array variables such as ``leg.force`` of dimension 6). The SSDs connect
``leg.force[3]`` and the like, as for FMI 2.0; the master's FMI 3.0 adapter (``cosim.fmi.fmi3``) maps them
to array elements. Both are mixed FMI 2.0 / 3.0 systems (the excitation, and in the first the plant, are
FMI 2.0), and each gives the numbers of its FMI 2.0 native twin system (same C arithmetic) for the
paper's Fig. 7 sine (both schemes) and Fig. 8 shock.
"""
from __future__ import annotations

import numpy as np
import pytest

import cosim
from stewart_cosim.system import SSP_SOURCE, runnable_ssp

pytestmark = pytest.mark.fmu

POSE = [f"plant.payload.pose[{i}]" for i in range(1, 7)]
FORCE = [f"controller.leg.force[{i}]" for i in range(1, 7)]
ESTIMATE = [f"controller.estimate.{q}[{i}]" for q in ("pose", "disturbance") for i in range(1, 7)]
LEG = [f"plant.leg.length[{i}]" for i in range(1, 7)]
NAMES = POSE + FORCE + ESTIMATE + LEG
#: FMI 3.0 variant -> its FMI 2.0 twin (the same C models behind the other FMI layer)
VARIANTS = {"fmi3_controller.ssd": "native_controller.ssd", "fmi3.ssd": "native.ssd"}
#: scenario -> (parameter set, stop time [s], scheme); the shock's pulse is at 0.1 s
SCENARIOS = {"fig7-sine": ("sine_60.6", 0.3, "gauss-seidel"), "fig7-sine-jacobi": ("sine_60.6", 0.3, "jacobi"),
             "fig8-shock": ("shock", 0.2, "gauss-seidel")}


@pytest.fixture(scope="module")
def build_dir(default_system):
    """The session's build folder (its Python FMUs built once); the native FMUs are built into it on first use."""
    return default_system.build_dir


def _run(build_dir, ssd, parameter_set, stop_time, scheme):
    r = runnable_ssp(SSP_SOURCE / ssd, build_dir=build_dir)
    return cosim.simulate_ssp(r.path, stop_time=stop_time, step_size=5e-4, parameter_set=parameter_set,
                              ssd_name=r.ssd_name, scheme=scheme, output=NAMES)


@pytest.mark.parametrize("scenario", list(SCENARIOS), ids=list(SCENARIOS))
@pytest.mark.parametrize("variant", list(VARIANTS), ids=[v[:-4] for v in VARIANTS])
def test_the_fmi3_variant_gives_its_fmi2_twins_numbers(build_dir, variant, scenario):
    parameter_set, stop_time, scheme = SCENARIOS[scenario]
    fmi2 = _run(build_dir, VARIANTS[variant], parameter_set, stop_time, scheme)
    fmi3 = _run(build_dir, variant, parameter_set, stop_time, scheme)
    assert len(fmi3["time"]) == len(fmi2["time"]) == round(stop_time / 5e-4) + 1
    for n in NAMES:
        scale = np.abs(fmi2[n]).max()
        assert np.abs(fmi3[n] - fmi2[n]).max() <= 1e-12 * max(scale, 1e-300), n
    assert np.abs(fmi2["controller.leg.force[3]"]).max() > 1e-3, "the controller must act for the test to mean much"


def test_the_master_sees_array_elements_as_fmi2_scalars(build_dir):
    r = runnable_ssp(SSP_SOURCE / "fmi3.ssd", build_dir=build_dir)
    # one element of an FMI 3.0 array parameter set: the FMU gets the whole array, the others unchanged
    with cosim.Simulation(r.path, ssd_name=r.ssd_name, start_values={"plant.leg.damping[3]": 7.25}) as sim:
        md = sim.model_descriptions["controller"]
        assert md.fmi3.fmiVersion == "3.0"
        force = {v.name: v for v in md.modelVariables if v.name.startswith("leg.force[")}
        assert sorted(force) == [f"leg.force[{i}]" for i in range(1, 7)]
        assert {v.unit for v in force.values()} == {"N"} and {v.causality for v in force.values()} == {"output"}
        arrays = {v.variable.name: v.shape for v in md.fmi3_variables if v.shape}
        assert arrays["leg.force"] == (6,) and arrays["model.payload.inertia"] == (3, 3)
        # B's rows differ in unit (1/kg, 1/(kg.m)): FMI 3.0 gives an array one unit, so B stays 36 scalars
        assert "B" not in arrays and any(v.variable.name == "B[4,1]" for v in md.fmi3_variables)
        damping = sim.model_descriptions["plant"].fmi3_variables
        assert next(v for v in damping if v.variable.name == "leg.damping").shape == (6,)
        default = float(next(v for v in sim.model_descriptions["plant"].modelVariables
                             if v.name == "leg.damping[2]").start)
        sim.advance(20)
        inst = next(i for i in sim._instances if i.name == "controller")
        assert inst.native_pointers is False and inst.fmi_version == "3.0"
        # the compiled kernel cannot call the adapter's Python functions: the Python loop stepped, saying why
        assert sim.kernel_refusal == "component 'plant' has no native FMI functions to call"
        # the adapter's own refusals: an unknown flat value reference, a variable of another type
        from ctypes import c_double

        from cosim.fmi.fmi2 import vr_array

        out = (c_double * 1)()
        assert inst.functions["fmi2GetReal"](inst.component, vr_array([10**6]), 1, out) == 3
        assert "fmi2GetReal (FMI 3.0 adapter): unknown value reference 1000000" in inst.log_lines()[-1]
        active = inst.variables["active"].valueReference
        assert inst.functions["fmi2GetReal"](inst.component, vr_array([active]), 1, out) == 3
        assert f"value reference {active} is active, a Boolean, not a Real" in inst.log_lines()[-1]
        assert sim.get_value("plant.leg.damping[3]") == 7.25
        assert sim.get_value("plant.leg.damping[2]") == default != 7.25
        sim.set_value("controller.omega_c", 300.0)  # a tunable scalar in step mode
        assert sim.get_value("controller.omega_c") == 300.0


@pytest.mark.parametrize("variant", list(VARIANTS), ids=[v[:-4] for v in VARIANTS])
def test_the_fmi3_variant_differs_from_the_default_in_component_sources_alone(variant):
    from cosim.ssp import read_ssd

    default, other = read_ssd(SSP_SOURCE / "SystemStructure.ssd"), read_ssd(SSP_SOURCE / variant)
    assert other.system.connections == default.system.connections
    for a, b in zip(default.system.components, other.system.components):
        assert (a.name, a.connectors, a.parameter_bindings) == (b.name, b.connectors, b.parameter_bindings)
    assert {c.source for c in other.system.components if c.source.endswith("3.fmu")}


def test_units_of_fmi3_arrays_are_checked_as_for_fmi2(build_dir, tmp_path):
    """A connector that declares the wrong unit for an element of an FMI 3.0 array is refused, naming it."""
    import shutil

    from cosim.errors import ConnectionCheckError

    folder = tmp_path / "ssp"
    shutil.copytree(SSP_SOURCE, folder)
    text = (folder / "fmi3.ssd").read_text()
    at = text.index('name="leg.force[1]"', text.index('<ssd:Component name="controller"'))
    unit = text.index('unit="N"', at)
    # another file name: packed as StewartIsolation_fmi3_wrong_unit.ssp beside the session's packages
    (folder / "fmi3_wrong_unit.ssd").write_text(text[:unit] + 'unit="m"' + text[unit + len('unit="N"'):])
    r = runnable_ssp(folder / "fmi3_wrong_unit.ssd", build_dir=build_dir)
    with pytest.raises(ConnectionCheckError) as e:
        cosim.Simulation(r.path, ssd_name=r.ssd_name)
    assert "connector controller.leg.force[1] declares unit 'm' but the FMU variable's unit is 'N'" in str(e.value)


def test_boolean_integer_and_string_values_reach_the_fmi3_fmus(build_dir):
    """``passive`` sets the Boolean controller.active = false (no force); Int32 and String parameters set and
    read back through the adapter."""
    r = runnable_ssp(SSP_SOURCE / "fmi3.ssd", build_dir=build_dir)
    start = {"plant.solver.substeps": 3, "controller.observer": "predictive"}
    with cosim.Simulation(r.path, ssd_name=r.ssd_name, parameter_set="passive", start_values=start) as sim:
        sim.advance(200)
        assert sim.get_value("controller.active") is False
        assert sim.get_value("plant.solver.substeps") == 3
        assert sim.get_value("controller.observer") == "predictive"
        assert all(sim.get_value(f) == 0.0 for f in FORCE)
        assert abs(sim.get_value("plant.payload.pose[1]")) > 0


def test_the_parameter_table_of_the_fmi3_system_is_the_fmi2_twins(build_dir):
    """``stewart-cosim params`` lists an FMI 3.0 system under the master's names (``leg.damping[2]``): the
    same parameters, values, units and sources as the FMI 2.0 native system."""
    from stewart_cosim.inspection import parameter_table

    tables = {}
    for ssd in ("native.ssd", "fmi3.ssd"):
        r = runnable_ssp(SSP_SOURCE / ssd, build_dir=build_dir)
        tables[ssd] = parameter_table(r.path, ssd_name=r.ssd_name)["components"]
    for comp, fmi2 in tables["native.ssd"].items():
        fmi3 = tables["fmi3.ssd"][comp]
        assert fmi3.keys() == fmi2.keys(), comp
        def strip(row):  # descriptions differ (an array's), and the start values come from the other file
            return {k: (v.replace("Native3.fmu", "Native.fmu") if k == "source" else v)
                    for k, v in row.items() if k != "description"}
        assert {n: strip(r) for n, r in fmi3.items()} == {n: strip(r) for n, r in fmi2.items()}, comp
    assert tables["fmi3.ssd"]["plant"]["leg.damping[2]"]["unit"] == "N.s/m"


def test_a_discarded_fmi3_step_ends_the_run_legally_with_the_fmus_message(build_dir):
    """A NaN on the unconnected input controller.reference[1]: fmi3DoStep returns fmi3Discard naming the input;
    the master raises FMICallError with what was recorded, and ends the instance with fmi3Terminate."""
    from cosim.errors import FMICallError

    r = runnable_ssp(SSP_SOURCE / "fmi3.ssd", build_dir=build_dir)
    sim = cosim.Simulation(r.path, ssd_name=r.ssd_name)
    try:
        sim.advance(5)
        sim.set_value("controller.reference[1]", float("nan"))
        with pytest.raises(FMICallError) as e:
            sim.advance(5)
        assert e.value.status == 2 and e.value.component == "controller"
        assert "input reference[1] = nan is not finite" in str(e.value)
        assert len(e.value.result["time"]) == 6
        # the function that was called, as the FMU's log names it: FMI 3.0's, not the adapter's FMI 2.0 shape
        assert e.value.function == "fmi3DoStep" and e.value.status_name == "fmi3Discard"
        assert str(e.value).startswith("fmi3DoStep of component 'controller' returned fmi3Discard at t = 0.0025 s")
    finally:
        sim.close()
    inst = next(i for i in sim._instances if i.name == "controller")
    assert inst.lifecycle[-2:] == ["fmi3Terminate", "fmi3FreeInstance"] and inst.state == "freed"


def test_reset_reruns_an_fmi3_system_exactly(build_dir):
    """Simulation.reset (fmi3Reset, the adapter's shadow back to the start values) and a second run: the same."""
    r = runnable_ssp(SSP_SOURCE / "fmi3_controller.ssd", build_dir=build_dir)
    with cosim.Simulation(r.path, ssd_name=r.ssd_name, start_values={"controller.omega_c": 300.0}) as sim:
        first = sim.run(0.05)
        sim.reset()
        second = sim.run(0.05)
    assert np.array_equal(first["controller.leg.force[3]"], second["controller.leg.force[3]"])
    assert np.abs(first["controller.leg.force[3]"]).max() > 0


def test_an_fmi3_component_is_not_run_out_of_process(build_dir):
    from cosim.errors import CosimError

    r = runnable_ssp(SSP_SOURCE / "fmi3.ssd", build_dir=build_dir)
    with pytest.raises(CosimError, match=r"component 'controller' is an FMI 3.0 FMU: it cannot run out of process"):
        cosim.Simulation(r.path, ssd_name=r.ssd_name, out_of_process=["controller"])
