"""The swap, shown: variant SSDs that differ from the default only in a component's ``source``.

``ssp/native_controller.ssd``, ``ssp/native_plant.ssd`` and ``ssp/native.ssd`` replace
the Python controller, plant or both by the native (C) FMUs; ``ssp/vendor_controller.ssd``
uses a controller with a vendor's names and units (``LADRCVendor``: ``y[i]`` in, ``u[i]``
out in mN), wired by the SSD's connectors and LinearTransformations. Our master runs each
with no code change, and each gives the Python system's numbers in the paper's Fig. 7 (sine
at the resonance) and Fig. 8 (shock) scenarios. The native plant is nonlinear, so it is
compared with the Python plant in nonlinear mode.

The Python FMUs step in the same compiled C as their native twins (the plant core and
the LADRC core, with the decoupling matrix from the plant core), so the native variants
give the Python system's doubles bit for bit. The vendor-style controller is the same C
law behind a unit conversion: its force goes out in mN and comes back through the SSD's
factor 1e-3, two roundings per value and step that the closed loop carries on (measured
up to 3e-15 of each group's largest magnitude); it is held to 1e-14.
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
#: scale of each compared group: the largest magnitude of its members (the still axes are rounding noise)
GROUPS = {"translation": POSE[:3], "rotation": POSE[3:], "force": FORCE, "estimate.pose": ESTIMATE[:6],
          "estimate.disturbance": ESTIMATE[6:]}
SCENARIOS = {"fig7-sine": ("sine_60.6", 1.0), "fig8-shock": ("shock", 0.5)}
VARIANTS = {
    "native_controller.ssd": {},
    "native_plant.ssd": {"plant.solver.mode": "nonlinear"},
    "native.ssd": {"plant.solver.mode": "nonlinear"},
    "vendor_controller.ssd": {},
}
#: the vendor-style controller's agreement, relative to each group's largest magnitude (see above)
VENDOR_RTOL = 1e-14
#: the vendor-style controller's names for ours, and the factor from its unit to ours (mN -> N)
VENDOR = {**{f"controller.leg.force[{i}]": (f"controller.u[{i}]", 1e-3) for i in range(1, 7)},
          **{f"controller.estimate.{q}[{i}]": (f"controller.estimate.{q}[{i}]", 1.0)
             for q in ("pose", "disturbance") for i in range(1, 7)}}


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("native_swap")


def _run(build_dir, ssd, parameter_set, stop_time, start_values=None):
    """The run's results under our names (a vendor variant's outputs renamed and rescaled)."""
    r = runnable_ssp(None if ssd is None else SSP_SOURCE / ssd, build_dir=build_dir)
    vendor = ssd == "vendor_controller.ssd"
    names = POSE + [VENDOR[n][0] if vendor else n for n in FORCE + ESTIMATE]
    res = cosim.simulate_ssp(r.path, stop_time=stop_time, step_size=5e-4, parameter_set=parameter_set,
                             ssd_name=r.ssd_name, start_values=start_values or {}, output=names)
    return {n: res[VENDOR[n][0]] * VENDOR[n][1] if vendor and n in VENDOR else res[n]
            for n in POSE + FORCE + ESTIMATE} | {"time": res["time"]}


def _worst(a, b):
    """Largest difference per group, relative to the group's largest magnitude in ``a``."""
    out = {}
    for group, names in GROUPS.items():
        scale = max(np.abs(a[n]).max() for n in names)
        assert scale > 0, f"{group}: nothing moves, the comparison would be empty"
        out[group] = max(np.abs(a[n] - b[n]).max() for n in names) / scale
    return out


@pytest.mark.parametrize("scenario", list(SCENARIOS), ids=list(SCENARIOS))
@pytest.mark.parametrize("variant", list(VARIANTS), ids=[v[:-4] for v in VARIANTS])
def test_the_variant_gives_the_python_systems_numbers(build_dir, variant, scenario):
    parameter_set, stop_time = SCENARIOS[scenario]
    python = _run(build_dir, None, parameter_set, stop_time, VARIANTS[variant])
    native = _run(build_dir, variant, parameter_set, stop_time)
    assert len(native["time"]) == len(python["time"]) == round(stop_time / 5e-4) + 1
    if variant == "vendor_controller.ssd":
        worst = _worst(python, native)
        assert max(worst.values()) <= VENDOR_RTOL, worst
        return
    differ = [n for n in POSE + FORCE + ESTIMATE if not np.array_equal(python[n], native[n])]
    assert not differ, (f"{variant}: {len(differ)} signals differ from the Python system's, e.g. {differ[:4]}; "
                        f"largest relative difference per group {_worst(python, native)}")


def test_the_variants_differ_from_the_default_in_component_sources_alone():
    from cosim.ssp import read_ssd

    default = read_ssd(SSP_SOURCE / "SystemStructure.ssd")
    for variant in [v for v in VARIANTS if not v.startswith("vendor")]:
        other = read_ssd(SSP_SOURCE / variant)
        assert [c.name for c in other.system.components] == [c.name for c in default.system.components]
        for a, b in zip(default.system.components, other.system.components):
            assert (a.connectors, a.parameter_bindings) == (b.connectors, b.parameter_bindings)
        assert other.system.connections == default.system.connections
        swapped = {c.name: c.source for c in other.system.components} != {c.name: c.source for c in
                                                                           default.system.components}
        assert swapped, variant


def test_the_vendor_variant_is_wired_by_the_ssd_alone():
    """Renamed connectors, the unit mN, and a LinearTransformation mN -> N on each force connection."""
    from cosim.ssp import read_ssd

    ssd = read_ssd(SSP_SOURCE / "vendor_controller.ssd")
    ctrl = next(c for c in ssd.system.components if c.name == "controller")
    assert ctrl.source == "resources/LADRCVendor.fmu"
    units = {c.name: c.unit for c in ctrl.connectors}
    assert units["u[1]"] == "mN" and "y[1]" in units and "leg.force[1]" not in units
    forces = [c for c in ssd.system.connections if c.start_element == "controller" and c.end_connector.startswith("leg")]
    assert len(forces) == 6 and all(c.transformation.factor == 1e-3 for c in forces)
