"""Every kind in one system: ``ssp/me_fmi3.ssd``, the plant as FMI 2.0 model exchange
(``StewartPlatformNativeME``, integrated by the master with one RK4 substep), the controller as FMI 3.0
co-simulation (``LADRCNative3``, array variables) and the excitation as FMI 2.0 co-simulation
(``BaseExcitationNative``), against the all-FMI 2.0 co-simulation twin ``ssp/native.ssd`` (the same C
models behind other FMI layers): to 1e-12 of each signal group's largest value (poses, forces, observer
states, leg lengths), both schemes and the shock. Per signal the axes the excitation leaves still are
rounding noise (the yaw estimate under the x sine: 8e-2 of its own largest value, as between the
model-exchange and the co-simulation plant alone), so the scale is the group's.
"""
from __future__ import annotations

import numpy as np
import pytest

from test_fmi3_variants import ESTIMATE, FORCE, LEG, NAMES, POSE, SCENARIOS, _run, build_dir  # noqa: F401

GROUPS = {"translation": POSE[:3], "rotation": POSE[3:], "force": FORCE, "estimate.pose": ESTIMATE[:6],
          "estimate.disturbance": ESTIMATE[6:], "leg.length": LEG}

pytestmark = pytest.mark.fmu


@pytest.mark.parametrize("scenario", list(SCENARIOS), ids=list(SCENARIOS))
def test_a_system_of_every_kind_gives_the_fmi2_co_simulation_numbers(build_dir, scenario):
    parameter_set, stop_time, scheme = SCENARIOS[scenario]
    twin = _run(build_dir, "native.ssd", parameter_set, stop_time, scheme)
    mixed = _run(build_dir, "me_fmi3.ssd", parameter_set, stop_time, scheme)
    assert len(mixed["time"]) == len(twin["time"]) == round(stop_time / 5e-4) + 1
    worst = 0.0
    for names in GROUPS.values():
        scale = max(np.abs(twin[n]).max() for n in names)
        assert scale > 0
        worst = max(worst, max(np.abs(mixed[n] - twin[n]).max() for n in names) / scale)
    print(f"{scenario}: largest difference {worst:.2e} of the signal group's largest value")
    assert worst <= 1e-12
    assert np.abs(twin["controller.leg.force[3]"]).max() > 1e-3, "the controller must act for the test to mean much"


def test_the_kinds_are_what_the_ssd_says(build_dir):
    import cosim
    from stewart_cosim.system import SSP_SOURCE, runnable_ssp

    r = runnable_ssp(SSP_SOURCE / "me_fmi3.ssd", build_dir=build_dir)
    with cosim.Simulation(r.path, ssd_name=r.ssd_name) as sim:
        sim.advance(2)
        kinds = {i.name: type(i).__name__ for i in sim._instances}
        assert sim._plan is None and "no native FMI functions" in sim.kernel_refusal  # Python adapters
    assert kinds == {"plant": "ModelExchangeInstance", "controller": "FMI3Instance", "excitation": "FMUInstance"}
