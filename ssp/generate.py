"""Write the default system's SSP folder (this folder) from the FMUs and the shipped parameters.

The files here are the source of truth a user edits (to swap an FMU, change the
component's ``source``); this script is the maintainers' way to regenerate them
after the FMU interfaces or the calibrated parameters change, and the test suite
checks that what is committed equals what it writes.

    python ssp/generate.py            # rewrite SystemStructure.ssd and resources/*.ssv
    python ssp/generate.py --check    # exit 1 if the committed files differ

Layout:

* ``SystemStructure.ssd`` (SSP 1.0): components ``plant`` (StewartPlatform),
  ``controller`` (LADRC), ``excitation`` (BaseExcitation); connectors with the FMU
  causalities, types and units; all connections; parameter bindings; the default
  experiment (the paper's Fig. 7: base x sine 0.1 mm at 60.6 rad/s, LADRC 500/500);
  the 2 kHz step for our master, OSP/libcosim and OMSimulator.
* ``resources/plant.ssv``: every plant parameter (Table 1 + the calibration).
* ``resources/controller.ssv``: the default tuning (w_o = w_c = 500 rad/s, 50 N) and
  the controller's own model of the plant.
* ``resources/excitation.ssv``: the default base motion.

One binding per component, and every bound set named ``default``: libcosim applies
only the first binding of a component, and ecos applies the bound sets whose name
it is given (``default``).
* ``resources/sets/*.ssv``: named parameter sets (``component.variable`` names),
  applied on top with ``--parameter-set NAME``: the Fig. 6 tunings, the passive
  platform, the Fig. 8 shock, the Fig. 9 model errors.
"""
from __future__ import annotations

import argparse
import copy
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent

COMPONENTS = [  # name, FMU model identifier, description
    ("plant", "StewartPlatform", "Stewart platform with VCM legs (the passive structure)"),
    ("controller", "LADRC", "MIMO LADRC with decoupling u = B^-1 U"),
    ("excitation", "BaseExcitation", "Base motion: pose and its first four derivatives"),
]

SIGNALS = ("pose", "velocity", "acceleration", "jerk", "snap")

#: named parameter sets: name -> (description, {component.variable: value})
NAMED_SETS = {
    "passive": ("Passive platform: the controller applies no force (Fig. 6 blue)", {"controller.active": False}),
    "ladrc_100_100": ("LADRC w_o = 100, w_c = 100 rad/s (Fig. 6 red)",
                      {"controller.active": True, "controller.omega_o": 100.0, "controller.omega_c": 100.0}),
    "ladrc_500_100": ("LADRC w_o = 500, w_c = 100 rad/s (Fig. 6 orange)",
                      {"controller.active": True, "controller.omega_o": 500.0, "controller.omega_c": 100.0}),
    "ladrc_500_500": ("LADRC w_o = 500, w_c = 500 rad/s (Fig. 6 purple, Figs. 7-9)",
                      {"controller.active": True, "controller.omega_o": 500.0, "controller.omega_c": 500.0}),
    "model_x0.2": ("Controller model with payload mass and inertia x0.2 (Fig. 9)",
                   {"controller.model.mass_scale": 0.2, "controller.model.inertia_scale": 0.2}),
    "model_x5": ("Controller model with payload mass and inertia x5 (Fig. 9)",
                 {"controller.model.mass_scale": 5.0, "controller.model.inertia_scale": 5.0}),
    "shock": ("Fig. 8: base x rectangular pulse 1 mm, 1 ms wide, at t = 0.1 s (ideal edges)",
              {"excitation.signal": "pulse", "excitation.axis": 1, "excitation.amplitude": 1e-3,
               "excitation.start_time": 0.1, "excitation.pulse.width": 1e-3, "excitation.pulse.edge": 0.0}),
    "sine_60.6": ("Fig. 7: base x sine 0.1 mm at 60.6 rad/s",
                  {"excitation.signal": "sine", "excitation.axis": 1, "excitation.amplitude": 1e-4,
                   "excitation.frequency": 60.6}),
}


#: variant SSDs: file -> ({component: model identifier of its replacement}, description). Each differs
#: from SystemStructure.ssd only in the components' `source` (fmus/README.md, "Native FMUs").
VARIANTS = {
    "native_controller.ssd": ({"controller": "LADRCNative"},
                              "stewart-cosim default system with the native (C) controller LADRCNative"),
    "native_plant.ssd": ({"plant": "StewartPlatformNative"},
                         "stewart-cosim default system with the native (C) nonlinear plant StewartPlatformNative"),
    "native.ssd": ({"plant": "StewartPlatformNative", "controller": "LADRCNative",
                    "excitation": "BaseExcitationNative"},
                   "stewart-cosim default system with the native (C) plant, controller and excitation: no Python "
                   "in the loop"),
    "me_plant.ssd": ({"plant": "StewartPlatformNativeME"},
                     "stewart-cosim default system with the plant as FMI 2.0 model exchange (StewartPlatformNativeME), "
                     "integrated by the master: RK4, one substep per communication step, as the co-simulation plant"),
    "fmi3_controller.ssd": ({"controller": "LADRCNative3"},
                            "stewart-cosim default system with the controller as an FMI 3.0 co-simulation FMU "
                            "(LADRCNative3: the native LADRC, array variables)"),
    "fmi3.ssd": ({"plant": "StewartPlatformNative3", "controller": "LADRCNative3",
                  "excitation": "BaseExcitationNative"},
                 "stewart-cosim native system with the plant and the controller as FMI 3.0 co-simulation FMUs "
                 "(StewartPlatformNative3, LADRCNative3; the excitation BaseExcitationNative stays FMI 2.0)"),
    "me_fmi3.ssd": ({"plant": "StewartPlatformNativeME", "controller": "LADRCNative3",
                     "excitation": "BaseExcitationNative"},
                    "stewart-cosim native system of every kind at once: the plant as FMI 2.0 model exchange "
                    "(StewartPlatformNativeME, integrated by the master: RK4, one substep), the controller as FMI 3.0 "
                    "co-simulation (LADRCNative3), the excitation as FMI 2.0 co-simulation (BaseExcitationNative)"),
}

#: variant -> {component: the org.stewart-cosim ModelExchange annotation's settings} (cosim.model_exchange)
MODEL_EXCHANGE = {"me_plant.ssd": {"plant": {"solver": "fixed-step", "substeps": "1"}},
                  "me_fmi3.ssd": {"plant": {"solver": "fixed-step", "substeps": "1"}}}


def model_exchange_annotation(settings):
    """A component's ``org.stewart-cosim`` annotation asking the master for model exchange."""
    from lxml import etree

    from cosim import ssp

    el = etree.Element(f"{{{ssp.COSIM_NS}}}ModelExchange", nsmap={"sc": ssp.COSIM_NS})
    for k, v in settings.items():
        el.set(k, v)
    return ssp.Annotation(type=ssp.COSIM_ANNOTATION_TYPE, xml=etree.tostring(el, encoding="unicode"))


def vendor_variant(structure):
    """The default system with a vendor-style controller (LADRCVendor: y[i] in, u[i] out in mN), wired
    by the SSD alone: renamed connectors, the unit mN, and a LinearTransformation (factor 1e-3) on each
    force connection, mN to the plant's N."""
    from cosim import ssp
    from stewart_cosim.native_fmus import NATIVE_SOURCES

    renames = NATIVE_SOURCES["LADRCVendor"].renames
    variant = copy.deepcopy(structure)
    variant.description = ("stewart-cosim default system with a controller that names and scales its variables as a "
                           "vendor's might (LADRCVendor: y[i], u[i] in mN), connected by the SSD alone")
    if not any(u.name == "mN" for u in variant.units):
        variant.units.append(ssp.Unit("mN", kg=1, m=1, s=-2, factor=1e-3))
    for comp in variant.system.components:
        if comp.name == "controller":
            comp.source = "resources/LADRCVendor.fmu"
            for c in comp.connectors:
                if c.name in renames:
                    c.name, unit = renames[c.name]
                    c.unit = unit or c.unit
    for conn in variant.system.connections:
        if conn.start_element == "controller" and conn.start_connector in renames:
            conn.start_connector = renames[conn.start_connector][0]
            if renames.get(f"leg.force[{conn.start_connector[2:-1]}]", (None, None))[1] == "mN":
                conn.transformation = ssp.LinearTransformation(factor=1e-3)
        if conn.end_element == "controller" and conn.end_connector in renames:
            conn.end_connector = renames[conn.end_connector][0]
    return variant


def _units_of(md):
    return {u.name: u for u in md.unitDefinitions}


def build(out: Path):
    """Write the SSD and SSVs into ``out``."""
    from fmpy import read_model_description

    from cosim import ssp
    from stewart_cosim.build import build_all
    from stewart_ladrc.law import LADRCParams
    from stewart_model import Platform
    from stewart_model.parameter_table import INERTIA_PARAMETERS, scalars

    with tempfile.TemporaryDirectory() as tmp:
        fmus = build_all(tmp)
        mds = {name: read_model_description(str(fmus[fmu])) for name, fmu, _ in COMPONENTS}
    platform = Platform.from_calibration()
    tuning = LADRCParams.from_paper()

    # ---- parameter sets bound to the components
    wrench_units = ["N", "N", "N", "N.m", "N.m", "N.m"]
    pose_units = ["m", "m", "m", "rad", "rad", "rad"]
    plant_set = ssp.ParameterSet(
        "default", [ssp.Parameter(n, "Real", v, u) for n, v, u in scalars(platform)]
        + [ssp.Parameter(f"payload.wrench[{i + 1}]", "Real", 0.0, wrench_units[i]) for i in range(6)],
        description="Plant: Table 1 and the calibrated geometry and damping (fmus/plant/calibrate.py); "
                    "and the unconnected input payload.wrench, set to 0 on purpose (no external wrench)")
    model = ([ssp.Parameter(n, "Real", v, u) for n, v, u in scalars(platform, INERTIA_PARAMETERS, prefix="model.")]
             + [ssp.Parameter("model.mass_scale", "Real", 1.0), ssp.Parameter("model.inertia_scale", "Real", 1.0)])
    controller_set = ssp.ParameterSet(
        "default",
        [ssp.Parameter("omega_o", "Real", tuning.omega_o, "rad/s"), ssp.Parameter("omega_c", "Real", tuning.omega_c, "rad/s"),
         ssp.Parameter("xi", "Real", tuning.xi), ssp.Parameter("b0", "Real", tuning.b0),
         ssp.Parameter("u_max", "Real", tuning.u_max, "N"), ssp.Parameter("sample_period", "Real", tuning.h, "s"),
         ssp.Parameter("active", "Boolean", True), ssp.Parameter("observer", "String", tuning.observer),
         ssp.Parameter("gains", "String", tuning.gains)]
        + [ssp.Parameter(f"reference[{i + 1}]", "Real", 0.0, pose_units[i]) for i in range(6)] + model,
        description="Controller: the default tuning (w_o = w_c = 500 rad/s, force limit 50 N, 2 kHz; paper, "
                    "section 4); the unconnected input reference, set to 0 on purpose (hold the payload at home); "
                    "and the controller's own model of the plant for B = J_p^-1 H_p (the calibrated platform)")
    excitation_set = ssp.ParameterSet(
        "default", [ssp.Parameter(k.split(".", 1)[1], _ssp_type(v), v) for k, v in NAMED_SETS["sine_60.6"][1].items()],
        description="Excitation: the default base motion, the paper's Fig. 7 sine")
    bound = {"plant": [("resources/plant.ssv", plant_set)],
             "controller": [("resources/controller.ssv", controller_set)],
             "excitation": [("resources/excitation.ssv", excitation_set)]}

    # ---- units used by connectors and parameters
    units, unit_names = [], set()

    def use_unit(md, name):
        if not name or name in unit_names:
            return
        u = _units_of(md)[name]
        bu = u.baseUnit
        units.append(ssp.Unit(name, **{k: int(getattr(bu, k, 0) or 0) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")},
                              factor=float(getattr(bu, "factor", 1.0) or 1.0), offset=float(getattr(bu, "offset", 0.0) or 0.0)))
        unit_names.add(name)

    # ---- components with connectors: every input and output, and the bound parameters
    components = []
    for name, fmu, description in COMPONENTS:
        md = mds[name]
        bound_names = {p.name for _, s in bound[name] for p in s.parameters}
        connectors = []
        for v in md.modelVariables:
            if v.causality in ("input", "output") or (v.causality == "parameter" and v.name in bound_names):
                use_unit(md, v.unit)
                connectors.append(ssp.Connector(v.name, v.causality, v.type, v.unit if v.type == "Real" else None))
        bindings = [ssp.ParameterBinding(source=src) for src, _ in bound[name]]
        components.append(ssp.Component(name, f"resources/{fmu}.fmu", connectors=connectors,
                                        parameter_bindings=bindings, description=description))

    # ---- connections
    connections = []
    for q in SIGNALS:
        for i in range(1, 7):
            connections.append(ssp.Connection("excitation", f"base.{q}[{i}]", "plant", f"base.{q}[{i}]"))
    for i in range(1, 7):
        connections.append(ssp.Connection("plant", f"payload.pose[{i}]", "controller", f"payload.pose[{i}]"))
    for i in range(1, 7):
        connections.append(ssp.Connection("controller", f"leg.force[{i}]", "plant", f"leg.force[{i}]"))

    ann = ssp.step_size_annotations(5e-4, "gauss-seidel", order=["plant", "controller", "excitation"])
    system = ssp.System(
        "StewartIsolation", components=components, connections=connections,
        description=("Hybrid six-axis isolation platform: the Stewart plant, the LADRC controller closing the loop on "
                     "the measured payload pose, and a base-motion source. Unconnected on purpose, their values set "
                     "in the bound parameter sets: plant.payload.wrench (external wrench, 0) and controller.reference "
                     "(hold the payload at home, 0)."),
        annotations=ann["system"])
    structure = ssp.SystemStructure(
        "StewartIsolation", system, units=units,
        default_experiment=ssp.DefaultExperiment(0.0, 2.0, annotations=ann["default_experiment"]),
        generation_tool="stewart-cosim ssp/generate.py",
        description="stewart-cosim default system (the paper's Fig. 7 experiment)")

    out = Path(out)
    (out / "resources" / "sets").mkdir(parents=True, exist_ok=True)
    ssp.write_ssd(structure, out / "SystemStructure.ssd")
    # ---- variants: the same system with native (C) components, differing in `source` alone
    for file, (swap, description) in VARIANTS.items():
        variant = copy.deepcopy(structure)
        for comp in variant.system.components:
            if comp.name in swap:
                comp.source = f"resources/{swap[comp.name]}.fmu"
            if comp.name in MODEL_EXCHANGE.get(file, {}):
                comp.annotations.append(model_exchange_annotation(MODEL_EXCHANGE[file][comp.name]))
        variant.description = description
        ssp.write_ssd(variant, out / file)
    ssp.write_ssd(vendor_variant(structure), out / "vendor_controller.ssd")
    for comp in bound.values():
        for src, s in comp:
            ssp.write_ssv(s, out / src)
    for set_name, (description, values) in NAMED_SETS.items():
        units_by_name = {}
        s = ssp.ParameterSet.from_dict(set_name, values, units=units_by_name, description=description)
        ssp.write_ssv(s, out / "resources" / "sets" / f"{set_name}.ssv")


def _ssp_type(v):
    if isinstance(v, bool):
        return "Boolean"
    if isinstance(v, int):
        return "Integer"
    if isinstance(v, str):
        return "String"
    return "Real"


def generated_files(folder: Path):
    folder = Path(folder)
    return sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.suffix in (".ssd", ".ssv"))


def check() -> list[str]:
    """Differences between the committed files and freshly generated ones."""
    with tempfile.TemporaryDirectory() as tmp:
        build(Path(tmp))
        new, old = generated_files(Path(tmp)), generated_files(HERE)
        problems = [f"missing in ssp/: {f}" for f in sorted(set(new) - set(old))]
        problems += [f"not generated (stale?): {f}" for f in sorted(set(old) - set(new))]
        for f in sorted(set(new) & set(old)):
            if (Path(tmp) / f).read_bytes() != (HERE / f).read_bytes():
                problems.append(f"differs from a fresh generation: ssp/{f}")
    return problems


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="compare the committed files with a fresh generation")
    args = ap.parse_args(argv)
    if args.check:
        problems = check()
        print("ssp/ is up to date" if not problems else "\n".join(problems))
        return 1 if problems else 0
    build(HERE)
    print(f"wrote {', '.join(generated_files(HERE))} in {HERE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
