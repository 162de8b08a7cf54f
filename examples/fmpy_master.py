"""Co-simulate the Stewart isolation system with nothing but FMPy: a master script, as a tutorial.

This is the closed loop of the default system (``ssp/SystemStructure.ssd``) written
the way an FMPy user writes a co-simulation master by hand: three FMUs, their
parameters from the SSP's ``.ssv`` files, an initial exchange in initialization
mode, and a fixed-step Gauss-Seidel loop. It imports FMPy, numpy and the standard
library only (no ``cosim``, no physics package), so it doubles as a template for
driving our FMUs from your own tools, or your FMUs from this loop.

    excitation --base.pose/velocity/acceleration/jerk/snap[1..6]--> plant
    plant      --payload.pose[1..6]-->                              controller
    controller --leg.force[1..6]-->                                 plant

Run it on the FMUs ``stewart-cosim build`` puts into ``stewart-build/fmus``::

    python examples/fmpy_master.py                          # the three in stewart-build/fmus, 1 s
    python examples/fmpy_master.py stewart-build/fmus/{StewartPlatform,LADRC,BaseExcitation}.fmu --stop-time 2 \\
        --csv stewart-build/results/fmpy.csv
    python examples/fmpy_master.py --set controller.active=false      # the passive platform

The result is the same, bit for bit, as ``cosim.simulate_ssp`` on the default
system with the Gauss-Seidel scheme (``tests/system/test_examples.py`` checks it).
The comments marked "Why" say what it takes to get there.
"""
from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import xml.etree.ElementTree as ET
from fractions import Fraction
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException  # FMPy's error for a failing FMI call (FMI 1 and 2)
from fmpy.fmi2 import FMU2Slave

HERE = Path(__file__).resolve().parent

#: component name in the system -> the FMU's model identifier
COMPONENTS = {"plant": "StewartPlatform", "controller": "LADRC", "excitation": "BaseExcitation"}

#: parameter files bound to each component, as the SSD's <ssd:ParameterBinding source=...>
#: elements say; applied in this order (a later file overrides an earlier one)
PARAMETER_FILES = {
    "plant": ["plant.ssv"],
    "controller": ["controller.ssv"],
    "excitation": ["excitation.ssv"],
}
DEFAULT_SSV_DIR = HERE.parent / "ssp" / "resources"
#: where ``stewart-cosim build`` writes the FMUs (relative to the working directory), each as MODELIDENTIFIER.fmu
DEFAULT_FMU_DIR = Path("stewart-build") / "fmus"

SIGNALS = ("pose", "velocity", "acceleration", "jerk", "snap")


def connections():
    """The system's connections as ``(source component, output, target component, input)``.

    The same list as the SSD's ``<ssd:Connections>``.
    """
    links = [("excitation", f"base.{q}[{i}]", "plant", f"base.{q}[{i}]") for q in SIGNALS for i in range(1, 7)]
    links += [("plant", f"payload.pose[{i}]", "controller", f"payload.pose[{i}]") for i in range(1, 7)]
    links += [("controller", f"leg.force[{i}]", "plant", f"leg.force[{i}]") for i in range(1, 7)]
    return links


# --------------------------------------------------------------------------- parameters
SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"


def read_ssv(path):
    """``[(name, type, value), ...]`` from an SSP parameter set (``.ssv``), with ``xml.etree``.

    Each ``<ssv:Parameter name=...>`` holds one typed child, ``<ssv:Real value=...>``,
    ``<ssv:Integer>``, ``<ssv:Boolean>`` or ``<ssv:String>``.
    """
    out = []
    for p in ET.parse(path).getroot().iter(f"{SSV}Parameter"):
        child = next(iter(p))
        kind, text = child.tag.replace(SSV, ""), child.get("value")
        value = {"Real": float, "Integer": int, "Boolean": lambda s: s.strip() in ("true", "1"),
                 "String": str}[kind](text)
        out.append((p.get("name"), kind, value))
    return out


def parse_value(text, kind):
    """A command-line value as the FMI type ``kind`` (for ``--set``)."""
    if kind == "Boolean":
        return text.strip().lower() in ("true", "1", "yes", "on")
    return {"Real": float, "Integer": int, "String": str}[kind](text)


def set_values(fmu, variables, items):
    """Set ``[(name, value), ...]`` on an instantiated FMU, with the setter of each variable's type."""
    setters = {"Real": fmu.setReal, "Integer": fmu.setInteger, "Enumeration": fmu.setInteger,
               "Boolean": fmu.setBoolean, "String": fmu.setString}
    for name, value in items:
        v = variables[name]  # a KeyError here names a parameter the FMU does not have
        setters[v.type]([v.valueReference], [value])


# --------------------------------------------------------------------------- the master
def main(fmus=None, ssv_dir=DEFAULT_SSV_DIR, stop_time=1.0, step_size=5e-4, start_values=None, csv_path=None):
    """Co-simulate plant, controller and excitation; return the results.

    Parameters
    ----------
    fmus : sequence of path, optional
        The three FMUs, in any order (they are told apart by their model
        identifier). Default: ``stewart-build/fmus/StewartPlatform.fmu``, ``LADRC.fmu`` and
        ``BaseExcitation.fmu`` (the folder also holds the native variants, which
        this master is not written for).
    ssv_dir : path or None, optional
        Folder with the ``.ssv`` files of :data:`PARAMETER_FILES` (default: the
        repository's ``ssp/resources``). ``None``: use the FMUs' start values only
        (then the excitation is off: its start value is ``signal = "none"``).
    stop_time : float, optional
        End time [s].
    step_size : float, optional
        Communication step h [s] (0.5 ms: the controller's sample period).
    start_values : dict, optional
        ``{"component.variable": value}`` set after the ``.ssv`` values (strings
        are parsed with the variable's type).
    csv_path : path, optional
        Write the results there as CSV (``time`` + every output).

    Returns
    -------
    numpy.ndarray
        Structured array: ``time`` and one field per output, ``"component.variable"``,
        one row per communication point from 0 to ``stop_time``.
    """
    if fmus is None:
        # Why not stewart-build/fmus/*.fmu: `stewart-cosim build` writes the native variants there too
        # (StewartPlatformNative.fmu, LADRCVendor.fmu, ...); this master is written for these three
        fmus = [Path(DEFAULT_FMU_DIR, f"{ident}.fmu") for ident in COMPONENTS.values()]

    # 1. Read each FMU's model description and extract it (once) into a folder.
    #    fmpy's FMU2Slave loads the shared library from the extracted folder.
    workdir = tempfile.TemporaryDirectory(prefix="fmpy_master_")
    md, unzipdir = {}, {}
    for path in fmus:
        if not Path(path).is_file():
            raise FileNotFoundError(f"{path}: no such FMU; `stewart-cosim build` writes the three to stewart-build/fmus")
        d = read_model_description(str(path))
        name = next((c for c, ident in COMPONENTS.items() if ident == d.coSimulation.modelIdentifier), None)
        if name is None:
            raise ValueError(f"{path}: model identifier {d.coSimulation.modelIdentifier!r} is none of "
                             f"{sorted(COMPONENTS.values())}")
        md[name] = d
        unzipdir[name] = extract(str(path), unzipdir=str(Path(workdir.name, name)))
    missing = sorted(set(COMPONENTS) - set(md))
    if missing:
        raise ValueError(f"no FMU given for {missing}; pass the three FMUs (stewart-cosim build writes them "
                         "to stewart-build/fmus)")
    variables = {c: {v.name: v for v in md[c].modelVariables} for c in COMPONENTS}

    # 2. Resolve names to value references once, before the loop (FMPy's
    #    examples/custom_input.py does the same): per FMU, the inputs it gets and the
    #    outputs we read. An output's value lives in `y[component]` (a list of floats).
    out_names = {c: [v.name for v in md[c].modelVariables if v.causality == "output"] for c in COMPONENTS}
    out_vrs = {c: [variables[c][n].valueReference for n in out_names[c]] for c in COMPONENTS}
    in_vrs = {c: [] for c in COMPONENTS}
    in_src = {c: [] for c in COMPONENTS}  # (source component, index into its output list)
    for src, output, dst, input_ in connections():
        in_vrs[dst].append(variables[dst][input_].valueReference)
        in_src[dst].append((src, out_names[src].index(output)))

    def inputs_of(c, y):
        return [y[s][i] for s, i in in_src[c]]

    # 3. Time is an integer step count. Why exact fractions: h = 0.0005 has no exact
    #    binary form, and the floating-point product k * 0.0005 is one ulp off k/2000 for
    #    about one k in eight; the excitation evaluates its sine at the time it is given,
    #    so that ulp shows up in the last bit of the base motion. t_k = t0 + k h computed
    #    exactly and rounded once is what cosim does, and never accumulate t += h.
    t0, h = Fraction(0), Fraction(repr(float(step_size)))
    n_steps = int(round((Fraction(repr(float(stop_time))) - t0) / h))
    time_of = lambda k: float(t0 + k * h)  # noqa: E731

    slaves = {}
    fatal = False
    try:
        # 4. Instantiate (loggingOn: pythonfmu passes log messages, e.g. a refused
        #    parameter's name, value and valid range, only to an FMU created with logging
        #    on; FMPy's default callbacks print them).
        for c in COMPONENTS:
            fmu = FMU2Slave(guid=md[c].guid, unzipDirectory=unzipdir[c],
                            modelIdentifier=md[c].coSimulation.modelIdentifier, instanceName=c)
            fmu.instantiate(loggingOn=True)
            slaves[c] = fmu

        # 5. Parameters, before fmi2SetupExperiment (FMI 2.0: parameters with
        #    variability "fixed" may be set only before initialization). Two ways:
        #    - read them from the SSP's .ssv files, as the SSD binds them (this is what
        #      makes the run equal cosim's: the FMUs' own start values are not the
        #      default experiment, e.g. the excitation's signal starts as "none");
        #    - or set a few explicitly (start_values / --set), on top of the files.
        for c in COMPONENTS:
            if ssv_dir is not None:
                for f in PARAMETER_FILES[c]:
                    set_values(slaves[c], variables[c], [(n, v) for n, _, v in read_ssv(Path(ssv_dir, f))])
        for key, value in (start_values or {}).items():
            c, _, name = key.partition(".")
            v = variables[c][name]
            set_values(slaves[c], variables[c], [(name, parse_value(value, v.type) if isinstance(value, str)
                                                  else value)])

        # 6. Initialization mode, and the initial exchange. The controller's outputs in
        #    initialization mode depend on its input (the initial measurement), the
        #    plant's do not: exchange in data-flow order (excitation, plant, controller)
        #    and give the plant the controller's initial force last, so that every input
        #    holds its t_0 value when initialization ends.
        for c in COMPONENTS:
            slaves[c].setupExperiment(startTime=float(t0), stopTime=float(stop_time))
        for c in COMPONENTS:
            slaves[c].enterInitializationMode()
        y = {c: slaves[c].getReal(out_vrs[c]) for c in COMPONENTS}
        for c in ("plant", "controller", "plant"):
            slaves[c].setReal(in_vrs[c], inputs_of(c, y))
            y[c] = slaves[c].getReal(out_vrs[c])
        for c in COMPONENTS:
            slaves[c].exitInitializationMode()
        y = {c: slaves[c].getReal(out_vrs[c]) for c in COMPONENTS}

        # preallocated result table: time + the outputs of plant, controller, excitation
        names = [f"{c}.{n}" for c in COMPONENTS for n in out_names[c]]
        table = np.zeros((n_steps + 1, 1 + len(names)))
        table[0] = [time_of(0)] + [x for c in COMPONENTS for x in y[c]]

        # 7. The Gauss-Seidel loop, order plant -> controller -> excitation.
        #    - plant first: it integrates over [t_k, t_k+1] with the force the controller
        #      computed for this step and the base motion at t_k;
        #    - controller second: it sees the plant's payload pose at t_k+1, the
        #      measurement of the sampled-data loop (no extra step of delay);
        #    - excitation last. Why: the plant integrates the base motion as a Taylor
        #      polynomial starting at t_k (pose, velocity, acceleration, jerk and snap at
        #      the start of the step, fmus/INTERFACE.md); if the source stepped first the
        #      plant would get the values at t_k+1 and expand from the wrong end of the
        #      step. The source has no inputs, so stepping it last costs nothing.
        for k in range(n_steps):
            t = time_of(k)
            for c in ("plant", "controller", "excitation"):
                if in_vrs[c]:
                    slaves[c].setReal(in_vrs[c], inputs_of(c, y))
                slaves[c].doStep(currentCommunicationPoint=t, communicationStepSize=float(h))
                y[c] = slaves[c].getReal(out_vrs[c])
            table[k + 1, 0] = time_of(k + 1)
            table[k + 1, 1:] = [x for c in COMPONENTS for x in y[c]]

        for c in COMPONENTS:
            slaves[c].terminate()
    except FMICallException as e:
        # FMPy raises this on a failing call. pythonfmu reports every Python exception
        # raised in the FMU as fmi2Fatal (the FMU's log message, printed above, says what
        # it refused, e.g. a parameter out of range). FMI 2.0 allows no further call after
        # fmi2Fatal, so those instances are left allocated (cosim's master does the same).
        fatal = e.status >= 4
        raise
    finally:
        # 8. Free every instance, also after an error (after fmi2Discard or fmi2Error,
        #    fmi2FreeInstance is allowed without fmi2Terminate).
        if not fatal:
            for fmu in slaves.values():
                try:
                    fmu.freeInstance()
                except Exception as e:  # keep freeing the others
                    print(f"freeing {fmu.instanceName} failed: {e}", file=sys.stderr)
        workdir.cleanup()

    result = np.zeros(n_steps + 1, dtype=[("time", "f8")] + [(n, "f8") for n in names])
    result["time"] = table[:, 0]
    for j, n in enumerate(names):
        result[n] = table[:, j + 1]
    if csv_path is not None:
        write_csv(result, csv_path)
    return result


def write_csv(result, path):
    """Write a structured array as CSV; ``repr`` keeps every double exact."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(result.dtype.names)
        for row in result.tolist():
            w.writerow([repr(x) for x in row])
    return path


def cli(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("fmus", nargs="*", help="the three FMUs (default: StewartPlatform.fmu, LADRC.fmu and "
                                            "BaseExcitation.fmu in stewart-build/fmus)")
    ap.add_argument("--ssv-dir", default=str(DEFAULT_SSV_DIR),
                    help="folder of the .ssv parameter files (default: %(default)s)")
    ap.add_argument("--no-ssv", action="store_true", help="use the FMUs' start values only")
    ap.add_argument("--stop-time", type=float, default=1.0, help="end time [s] (default: %(default)s)")
    ap.add_argument("--step", type=float, default=5e-4, help="communication step [s] (default: %(default)s)")
    ap.add_argument("--set", action="append", default=[], metavar="COMPONENT.VARIABLE=VALUE",
                    help="set a parameter explicitly (repeatable)")
    ap.add_argument("--csv", default="stewart-build/results/fmpy_master.csv", help="output CSV (default: %(default)s)")
    args = ap.parse_args(argv)
    start_values = dict(item.split("=", 1) for item in args.set)
    try:
        res = main(args.fmus or None, None if args.no_ssv else args.ssv_dir, args.stop_time, args.step,
                   start_values, args.csv)
    except (FileNotFoundError, ValueError) as e:  # a missing or foreign FMU: say which, no traceback
        print(f"fmpy_master.py: error: {e}", file=sys.stderr)
        return 2
    x = res["plant.payload.pose[1]"]
    print(f"{len(res) - 1} steps to t = {res['time'][-1]} s; payload x: max |x| = {np.abs(x).max():.4g} m; "
          f"wrote {args.csv}")
    return 0


if __name__ == "__main__":
    sys.exit(cli())
