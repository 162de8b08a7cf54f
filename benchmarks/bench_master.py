"""Speed of the co-simulation master against FMPy, libcosim and ecos, measured side by side in one run.

Two systems, each run for the same number of steps of 0.5 ms by every tool:

**trivial**: two trivial pythonfmu FMUs (a 6-channel gain and a 6-channel
integrator, built into a temporary folder) in a feedback loop, 12 Real
connections, packed as an SSP by our writer. Variants:

1. ``cosim.Simulation``: Gauss-Seidel and Jacobi, with and without the in-memory
   recorder;
2. a naive FMPy master script (``FMU2Slave.getReal``/``setReal`` with Python lists,
   as an FMPy user would write it; Gauss-Seidel order);
3. ``fmpy.ssp.simulate_ssp`` (Jacobi; records every connector);
4. the floor: the raw FMI calls of our Gauss-Seidel loop on preallocated arrays
   with no master logic (what the pythonfmu FMUs themselves cost);
5. libcosimpy and ecospy, when installed (``pip install -r benchmarks/requirements.txt``),
   each in a child process (see ``external_tools.py``; ecospy's child gets the
   venv's ``lib/`` on ``LD_LIBRARY_PATH`` for ``libtbb.so.12``). Both are Jacobi.

**default**: the project's system (plant + LADRC + excitation) from
``stewart_cosim.system.default_ssp``: our master (Gauss-Seidel and Jacobi; no recorder,
in-memory, CSV and HDF5 recorders), the floor, and libcosimpy/ecospy. First each
other tool is tried on the package as it is (a short run compared with our
Jacobi run: refused, or runs without applying our parameters); the timed runs use
a copy rewritten into the dialect they read (``external_tools.flatten_for_other_tools``:
same system, checked by the results). ``fmpy.ssp`` cannot run this system (it
ignores the SSD's ParameterBindings and its ``parameter_set=`` cannot set the
excitation's String parameter ``signal``); ``--fmpy-ssp-default`` times it anyway
on the unparameterized system.

Every variant is run ``--repeat`` times, the variants interleaved, and the fastest
run counts. Only the stepping is timed (instantiation and initialization are not,
for any tool). After the runs the final values of the connected outputs are
compared with our master's run of the same scheme (Jacobi with Jacobi, Gauss-Seidel
with Gauss-Seidel): "max rel diff" is the largest difference per signal group
(e.g. ``plant.payload.pose[*]``) divided by the group's largest magnitude.

Run: ``python benchmarks/bench_master.py [--steps 20000] [--repeat 5] [--only trivial|default] [--quick]``.
"""
from __future__ import annotations

import argparse
import math
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Dict, List, Optional, Sequence

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for p in (str(ROOT), str(HERE)):
    if p not in sys.path:  # run from a checkout without installing
        sys.path.insert(0, p)


import external_tools as X  # noqa: E402
from cosim import CSVRecorder, HDF5Recorder, Simulation  # noqa: E402
from cosim import ssp as S  # noqa: E402

H = 5e-4
N = 6
AGREE = 1e-6  # max rel diff below which two runs count as the same result
LEGEND = ("us/step = wall time of the stepping only (fastest run); CPU us = process CPU time per step, all "
          "threads (lowest run);\nx ours = over our master's run with the same scheme and no recorder (for '1 CPU' "
          "rows: ours on 1 CPU too). On a busy machine the CPU columns are the steadier ones.\n'1 CPU' = the "
          "process pinned to one CPU: libcosim and ecos then step the FMUs one after the other instead of in "
          "threads that take turns at the GIL.")
GAIN = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class BenchGain6(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = -1.0
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        for i in range(1, 7):
            setattr(self, f"u{i}", 0.0)
            setattr(self, f"y{i}", 0.0)
            self.register_variable(Real(f"u[{i}]", causality=Fmi2Causality.input,
                                        getter=lambda i=i: getattr(self, f"u{i}"),
                                        setter=lambda v, i=i: setattr(self, f"u{i}", v)))
        for i in range(1, 7):
            self.register_variable(Real(f"y[{i}]", causality=Fmi2Causality.output,
                                        getter=lambda i=i: getattr(self, f"y{i}")))

    def do_step(self, t, h):
        k = self.k
        self.y1, self.y2, self.y3 = k * self.u1, k * self.u2, k * self.u3
        self.y4, self.y5, self.y6 = k * self.u4, k * self.u5, k * self.u6
        return True
'''
INTEGRATOR = '''
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class BenchIntegrator6(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i in range(1, 7):
            setattr(self, f"u{i}", 0.0)
            setattr(self, f"x{i}", 1.0)
            self.register_variable(Real(f"u[{i}]", causality=Fmi2Causality.input,
                                        getter=lambda i=i: getattr(self, f"u{i}"),
                                        setter=lambda v, i=i: setattr(self, f"u{i}", v)))
        for i in range(1, 7):
            self.register_variable(Real(f"x[{i}]", causality=Fmi2Causality.output,
                                        getter=lambda i=i: getattr(self, f"x{i}")))

    def do_step(self, t, h):
        self.x1 += h * self.u1
        self.x2 += h * self.u2
        self.x3 += h * self.u3
        self.x4 += h * self.u4
        self.x5 += h * self.u5
        self.x6 += h * self.u6
        return True
'''
_BUILD = (
    "import sys\n"
    "from pythonfmu.builder import FmuBuilder\n"
    "for script in sys.argv[2:]:\n"
    "    FmuBuilder.build_FMU(script, dest=sys.argv[1], needsExecutionTool=False)\n"
)
TRIVIAL_READ = [f"plant.x[{i}]" for i in range(1, N + 1)] + [f"controller.y[{i}]" for i in range(1, N + 1)]
DEFAULT_READ = ([f"plant.payload.pose[{i}]" for i in range(1, 7)] + [f"controller.leg.force[{i}]" for i in range(1, 7)]
                + [f"excitation.base.pose[{i}]" for i in range(1, 7)])


# --------------------------------------------------------------------------- the systems
def build(work: Path) -> dict:
    """Build the two trivial FMUs; returns ``{"gain": path, "integrator": path}``."""
    src = work / "src"
    src.mkdir()
    (src / "bench_gain6.py").write_text(GAIN)
    (src / "bench_integrator6.py").write_text(INTEGRATOR)
    subprocess.run([sys.executable, "-c", _BUILD, str(work), str(src / "bench_gain6.py"),
                    str(src / "bench_integrator6.py")], check=True, capture_output=True)
    return {"gain": work / "BenchGain6.fmu", "integrator": work / "BenchIntegrator6.fmu"}


def make_ssp(work: Path, fmus: dict) -> Path:
    """The feedback loop integrator -> gain -> integrator as an SSP (our writer)."""
    def connectors(prefix_in, prefix_out):
        return ([S.Connector(f"{prefix_in}[{i}]", "input", "Real") for i in range(1, N + 1)]
                + [S.Connector(f"{prefix_out}[{i}]", "output", "Real") for i in range(1, N + 1)])

    comps = [S.Component("plant", "resources/plant.fmu", connectors=connectors("u", "x")),
             S.Component("controller", "resources/controller.fmu", connectors=connectors("u", "y"))]
    conns = ([S.Connection("plant", f"x[{i}]", "controller", f"u[{i}]") for i in range(1, N + 1)]
             + [S.Connection("controller", f"y[{i}]", "plant", f"u[{i}]") for i in range(1, N + 1)])
    structure = S.SystemStructure("bench", S.System("bench", components=comps, connections=conns))
    folder = work / "ssp"
    S.write_ssd(structure, folder / "SystemStructure.ssd")
    (folder / "resources").mkdir()
    shutil.copy(fmus["integrator"], folder / "resources" / "plant.fmu")
    shutil.copy(fmus["gain"], folder / "resources" / "controller.fmu")
    return S.pack_ssp(work / "bench.ssp", folder)


# --------------------------------------------------------------------------- one run of each kind
@dataclass
class Run:
    """One timed run: seconds per step (wall), CPU seconds per step (all threads), final values."""

    s_per_step: float
    cpu_per_step: float = float("nan")
    values: Dict[str, float] = field(default_factory=dict)
    steps: int = 0


class Unavailable(Exception):
    """The variant cannot run here (tool missing, package refused); the message says why."""


def run_cosim(ssp: Path, steps: int, scheme: str, record: bool, read: Sequence[str], recorder: str = "",
              work: Optional[Path] = None, pin: Optional[int] = None) -> Run:
    if pin is not None:
        with X.pinned(pin):
            return run_cosim(ssp, steps, scheme, record, read, recorder, work)
    recorders = []
    if recorder == "csv":
        recorders = [CSVRecorder(work / "bench.csv")]
    elif recorder == "hdf5":
        recorders = [HDF5Recorder(work / "bench.h5")]
    sim = Simulation(ssp, step_size=H, scheme=scheme, record=record, recorders=recorders)
    try:
        sim.initialize()
        w0, c0 = time.perf_counter(), time.process_time()
        sim.advance(steps)
        w1, c1 = time.perf_counter(), time.process_time()
        assert sim.step_index == steps
        values = {n: sim.get_value(n) for n in read}
    finally:
        sim.close()
    return Run((w1 - w0) / steps, (c1 - c0) / steps, values, steps)


def run_raw_floor(ssp: Path, steps: int, read: Sequence[str]) -> Run:
    """The FMI calls of our Gauss-Seidel loop on preallocated ctypes arrays, no master logic: the FMUs' cost.

    Inputs whose sources are not consecutive on the bus are gathered with one
    ``ndarray.take`` (as the master does), so the results are the master's.
    """
    sim = Simulation(ssp, step_size=H, record=False)
    try:
        sim.initialize()
        bus = sim._bus
        if any(p.transform is not None or p.disc_in or p.disc_out for p in sim._step_ports):
            raise Unavailable("the floor handles Real connections without linear transformations only")
        calls = [(p.real_in_src, p.real_in_buf, p.instance.functions["fmi2SetReal"], p.set_args,
                  p.instance.functions["fmi2DoStep"], p.comp, p.instance.functions["fmi2GetReal"], p.get_args)
                 for p in sim._step_ports]
        take = bus.take
        w0, c0 = time.perf_counter(), time.process_time()
        for k in range(steps):
            t = k * H
            for src, buf, set_real, set_args, do_step, comp, get_real, get_args in calls:
                if set_args is not None:
                    if src is not None:
                        take(src, out=buf, mode="clip")
                    set_real(*set_args)
                do_step(comp, t, H, 1)
                if get_args is not None:
                    get_real(*get_args)
        w1, c1 = time.perf_counter(), time.process_time()
        values = {n: float(bus[sim.layout.index(n)]) for n in read}
    finally:
        sim.close()
    return Run((w1 - w0) / steps, (c1 - c0) / steps, values, steps)


def run_naive_fmpy(fmus: dict, steps: int) -> Run:
    """What an FMPy user would write: FMU2Slave, getReal/setReal with lists (Gauss-Seidel order)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    slaves, vrs = {}, {}
    for name, key in (("plant", "integrator"), ("controller", "gain")):
        md = read_model_description(str(fmus[key]))
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmus[key])),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        slaves[name] = fmu
        vrs[name] = {v.name: v.valueReference for v in md.modelVariables}
    plant, ctrl = slaves["plant"], slaves["controller"]
    x_vr = [vrs["plant"][f"x[{i}]"] for i in range(1, N + 1)]
    pu_vr = [vrs["plant"][f"u[{i}]"] for i in range(1, N + 1)]
    cu_vr = [vrs["controller"][f"u[{i}]"] for i in range(1, N + 1)]
    y_vr = [vrs["controller"][f"y[{i}]"] for i in range(1, N + 1)]
    ctrl.setReal(cu_vr, plant.getReal(x_vr))  # the initial exchange, as our master does
    y = ctrl.getReal(y_vr)
    w0, c0 = time.perf_counter(), time.process_time()
    for k in range(steps):
        t = k * H
        plant.setReal(pu_vr, y)
        plant.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        x = plant.getReal(x_vr)
        ctrl.setReal(cu_vr, x)
        ctrl.doStep(currentCommunicationPoint=t, communicationStepSize=H)
        y = ctrl.getReal(y_vr)
    w1, c1 = time.perf_counter(), time.process_time()
    values = {f"plant.x[{i + 1}]": v for i, v in enumerate(x)}
    values.update({f"controller.y[{i + 1}]": v for i, v in enumerate(y)})
    for fmu in slaves.values():
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(fmu.unzipDirectory, ignore_errors=True)
    return Run((w1 - w0) / steps, (c1 - c0) / steps, values, steps)


def run_fmpy_ssp(ssp: Path, steps: int, read: Sequence[str]) -> Run:
    """fmpy.ssp.simulate_ssp; includes its extraction and instantiation (small next to its stepping).

    It accumulates time by adding the step and steps while ``time < stop_time``:
    ``stop_time = (steps - 1/2) h`` makes it take exactly ``steps`` steps (checked).
    """
    from fmpy.ssp.simulation import simulate_ssp

    w0, c0 = time.perf_counter(), time.process_time()
    result = simulate_ssp(str(ssp), stop_time=(steps - 0.5) * H, step_size=H)
    w1, c1 = time.perf_counter(), time.process_time()
    if len(result) != steps:
        raise RuntimeError(f"fmpy.ssp took {len(result)} steps, not {steps}")
    values = {n: float(result[n][-1]) for n in read if n in result.dtype.names}
    return Run((w1 - w0) / steps, (c1 - c0) / steps, values, steps)


def run_external(tool: str, ssp: Path, steps: int, read: Sequence[str], parameter_set: Optional[str] = None,
                 observer: bool = True, pin: Optional[int] = None) -> Run:
    r = X.run_tool(tool, ssp, steps, H, read, parameter_set=parameter_set, observer=observer, pin=pin)
    if not r.ok:
        raise Unavailable(r.error)
    if r.steps != steps:
        raise RuntimeError(f"{tool} took {r.steps} steps, not {steps}")
    return Run(r.us_per_step * 1e-6, r.cpu_per_step * 1e-6, r.values, r.steps)


# --------------------------------------------------------------------------- comparing and printing
def max_rel_diff(values: Dict[str, float], ref: Dict[str, float]) -> float:
    """Largest |a - b| per signal group (name without its [index]) over the group's largest |ref|."""
    groups: Dict[str, List[str]] = {}
    for n in ref:
        if n in values:
            groups.setdefault(re.sub(r"\[[^\]]*\]$", "", n), []).append(n)
    if not groups:
        return float("nan")
    worst = 0.0
    for names in groups.values():
        scale = max(abs(ref[n]) for n in names)
        diff = max(abs(values[n] - ref[n]) for n in names)
        worst = max(worst, diff / scale if scale > 0 else diff)
    return worst


@dataclass
class Variant:
    name: str
    fn: Callable[[], Run]
    scheme: str  # "GS" or "Jacobi"
    ref: Optional[str] = None  # the variant whose values this one must match (and whose time is "ours")
    repeat: Optional[int] = None  # fewer repetitions for very slow variants
    explain: Optional[Callable[[Run], str]] = None  # why the values differ, when they do
    cpus: str = "all"  # "all", or "1": pinned to one CPU
    best: Optional[Run] = None  # the fastest run (wall time)
    best_cpu: float = float("inf")  # the lowest CPU time per step of all runs
    error: str = ""


def run_variants(variants: List[Variant], repeat: int, log=print) -> None:
    for r in range(repeat):  # interleaved, so that a busy machine slows all variants alike
        for v in variants:
            if v.error or (v.repeat is not None and r >= v.repeat):
                continue
            try:
                run = v.fn()
            except Unavailable as e:
                v.error = str(e)
                continue
            except Exception as e:  # a tool failing must not stop the benchmark
                v.error = f"{type(e).__name__}: {e}"
                continue
            if v.best is None or run.s_per_step < v.best.s_per_step:
                v.best = run
            if not math.isnan(run.cpu_per_step):
                v.best_cpu = min(v.best_cpu, run.cpu_per_step)
        log(f"  repetition {r + 1}/{repeat} done")


def print_table(title: str, variants: List[Variant], ours: Dict[tuple, str]) -> None:
    """``ours`` maps (scheme, cpus) to the name of our master's reference variant (no recorder) for the ratio."""
    by_name = {v.name: v for v in variants}
    print(title)
    w = max(len(v.name) for v in variants) + 1
    print(f"{'variant':{w}s} {'scheme':7s} {'us/step':>8s} {'x ours':>7s} {'CPU us':>7s} {'x ours':>7s}  "
          f"{'max rel diff vs ours (same scheme)':s}")
    for v in variants:
        if v.best is None:
            print(f"{v.name:{w}s} {v.scheme:7s} {'-':>8s} {'-':>7s} {'-':>7s} {'-':>7s}  not run: {v.error}")
            continue
        mine = by_name.get(ours.get((v.scheme, v.cpus), ours.get((v.scheme, "all"), "")))
        ratio = v.best.s_per_step / mine.best.s_per_step if mine is not None and mine.best else float("nan")
        ratio_cpu = v.best_cpu / mine.best_cpu if mine is not None and mine.best else float("nan")
        ref = by_name.get(v.ref) if v.ref else None
        if ref is None or ref is v:
            agree = "(reference)" if ref is v else ""
        elif ref.best is None:
            agree = "reference not run"
        else:
            d = max_rel_diff(v.best.values, ref.best.values)
            agree = f"{d:.1e} " + ("agrees" if d < AGREE else "DIFFERS") + f" with '{ref.name}'"
            if d >= AGREE and v.explain is not None:
                agree += ": " + v.explain(v.best)
        print(f"{v.name:{w}s} {v.scheme:7s} {v.best.s_per_step * 1e6:8.1f} {ratio:7.2f} {v.best_cpu * 1e6:7.1f} "
              f"{ratio_cpu:7.2f}  {agree}")


# --------------------------------------------------------------------------- the two benchmarks
def external_variants(ssp: Path, steps: int, read: Sequence[str], ref: str, parameter_set: Optional[str],
                      what: str, pin: Optional[int]) -> List[Variant]:
    """libcosimpy and ecospy, each as it comes (all CPUs) and pinned to one CPU."""
    out = []
    for tool in X.TOOLS:
        label = X.label(tool)
        why = X.availability(tool)
        if why:  # one line: what is missing and how to install it
            out.append(Variant(f"{label}{what}", lambda: Run(float("nan")), "Jacobi", ref))
            out[-1].error = why
            continue
        if tool == "libcosim":
            specs = [(f"{label}{what}, last-value observer", True, None),
                     (f"{label}{what}, last-value observer, 1 CPU", True, pin),
                     (f"{label}{what}, no observer, 1 CPU", False, pin)]
        else:
            specs = [(f"{label}{what}", True, None), (f"{label}{what}, 1 CPU", True, pin)]
        for name, obs, cpu in specs:
            if "1 CPU" in name and pin is None:
                continue
            ps = parameter_set if tool == "ecos" else None
            out.append(Variant(name, (lambda tool=tool, obs=obs, cpu=cpu, ps=ps:
                                      run_external(tool, ssp, steps, read, ps, obs, cpu)),
                               "Jacobi", ref, cpus="1" if cpu is not None else "all"))
    return out


def bench_trivial(work: Path, steps: int, repeat: int, with_fmpy_ssp: bool) -> None:
    print("building the trivial FMUs ...", flush=True)
    fmus = build(work)
    ssp = make_ssp(work, fmus)
    R = TRIVIAL_READ
    pin = X.pin_cpu()
    variants = [
        Variant("cosim Gauss-Seidel, no recorder", lambda: run_cosim(ssp, steps, "gauss-seidel", False, R), "GS",
                "cosim Gauss-Seidel, no recorder"),
        Variant("cosim Gauss-Seidel, in-memory recorder", lambda: run_cosim(ssp, steps, "gauss-seidel", True, R),
                "GS", "cosim Gauss-Seidel, no recorder"),
        Variant("cosim Jacobi, no recorder", lambda: run_cosim(ssp, steps, "jacobi", False, R), "Jacobi",
                "cosim Jacobi, no recorder"),
        Variant("cosim Jacobi, in-memory recorder", lambda: run_cosim(ssp, steps, "jacobi", True, R), "Jacobi",
                "cosim Jacobi, no recorder"),
        Variant("cosim Jacobi, no recorder, 1 CPU", lambda: run_cosim(ssp, steps, "jacobi", False, R, pin=pin),
                "Jacobi", "cosim Jacobi, no recorder", cpus="1"),
        Variant("naive FMPy FMU2Slave loop (lists)", lambda: run_naive_fmpy(fmus, steps), "GS",
                "cosim Gauss-Seidel, no recorder"),
        Variant("floor: the raw FMI calls alone", lambda: run_raw_floor(ssp, steps, R), "GS",
                "cosim Gauss-Seidel, no recorder"),
    ]
    if with_fmpy_ssp:
        def lagging(run: Run) -> str:
            d = max_rel_diff(run.values, run_cosim(ssp, steps - 1, "jacobi", False, R).values)
            if d < AGREE:
                return (f"it equals our Jacobi run of {steps - 1} steps ({d:.1e}): fmpy.ssp does no initial "
                        "exchange (inputs start at 0.0, not at their sources' initial outputs), one step late")
            return "reason unknown"

        variants.append(Variant("fmpy.ssp.simulate_ssp", lambda: run_fmpy_ssp(ssp, steps, R), "Jacobi",
                                "cosim Jacobi, no recorder", explain=lagging))
    variants += external_variants(ssp, steps, R, "cosim Jacobi, no recorder", None, "", pin)
    print(f"running {len(variants)} variants x {repeat} repetitions ...", flush=True)
    run_variants(variants, repeat)
    print()
    print_table(f"TRIVIAL SYSTEM: {steps} steps of {H * 1e3:g} ms, two pythonfmu FMUs with 6 inputs/6 outputs "
                f"each, feedback loop (12 Real connections); best of {repeat}, interleaved.\n"
                + LEGEND, variants, {("GS", "all"): "cosim Gauss-Seidel, no recorder",
                                     ("Jacobi", "all"): "cosim Jacobi, no recorder",
                                     ("Jacobi", "1"): "cosim Jacobi, no recorder, 1 CPU"})
    print()


def compatibility(ssp: Path, steps: int) -> List[str]:
    """Each other tool on our SSP as packed, a short run compared with our Jacobi run."""
    lines = []
    ref = run_cosim(ssp, steps, "jacobi", False, DEFAULT_READ).values
    probes = [(f"fmpy.ssp.simulate_ssp (fmpy {X.version('fmpy')})", None)] + [(X.label(t), t) for t in X.TOOLS]
    for label, tool in probes:
        if tool is not None and X.availability(tool):
            lines.append(f"- {label}: not run: {X.availability(tool)}")
            continue
        try:
            if tool is None:
                vals = run_fmpy_ssp(ssp, steps, DEFAULT_READ).values
            else:
                r = X.run_tool(tool, ssp, steps, H, DEFAULT_READ)
                if not r.ok:
                    lines.append(f"- {label}: REFUSES the package: {r.error}")
                    continue
                vals = r.values
        except Exception as e:
            lines.append(f"- {label}: fails: {type(e).__name__}: {e}")
            continue
        d = max_rel_diff(vals, ref)
        moving = any(abs(vals.get(f"excitation.base.pose[{i}]", 0.0)) > 0 for i in range(1, 7))
        if d < AGREE:
            lines.append(f"- {label}: loads it and agrees with our Jacobi run (max rel diff {d:.1e})")
        else:
            lines.append(f"- {label}: loads it but does NOT run our system (max rel diff {d:.1e} after {steps} "
                         f"steps" + ("" if moving else "; the base does not move: excitation.signal kept its "
                                     "start value 'none', i.e. the SSD's parameter bindings were not applied")
                         + ")")
    return lines


def bench_default(work: Path, steps: int, repeat: int, fmpy_ssp: bool, probe_steps: int) -> None:
    from stewart_cosim.system import default_ssp

    print("building and packing the default system ...", flush=True)
    ssp = default_ssp(work / "build")
    flat = X.flatten_for_other_tools(ssp, work / "flat")
    R = DEFAULT_READ
    print(f"trying the other tools on the package as it is ({probe_steps} steps) ...", flush=True)
    compat = compatibility(ssp, probe_steps)
    GS0, J0, J1 = "cosim Gauss-Seidel, no recorder", "cosim Jacobi, no recorder", "cosim Jacobi, no recorder, 1 CPU"
    pin = X.pin_cpu()
    variants = [
        Variant(GS0, lambda: run_cosim(ssp, steps, "gauss-seidel", False, R), "GS", GS0),
        Variant("cosim Gauss-Seidel, in-memory recorder (all outputs)",
                lambda: run_cosim(ssp, steps, "gauss-seidel", True, R), "GS", GS0),
        Variant("cosim Gauss-Seidel, CSV recorder (all outputs)",
                lambda: run_cosim(ssp, steps, "gauss-seidel", False, R, "csv", work), "GS", GS0),
        Variant("cosim Gauss-Seidel, HDF5 recorder (all outputs)",
                lambda: run_cosim(ssp, steps, "gauss-seidel", False, R, "hdf5", work), "GS", GS0),
        Variant(J0, lambda: run_cosim(ssp, steps, "jacobi", False, R), "Jacobi", J0),
        Variant("cosim Jacobi, in-memory recorder (all outputs)", lambda: run_cosim(ssp, steps, "jacobi", True, R),
                "Jacobi", J0),
        Variant("cosim Jacobi, CSV recorder (all outputs)",
                lambda: run_cosim(ssp, steps, "jacobi", False, R, "csv", work), "Jacobi", J0),
        Variant(J1, lambda: run_cosim(ssp, steps, "jacobi", False, R, pin=pin), "Jacobi", J0, cpus="1"),
        Variant("floor: the raw FMI calls alone", lambda: run_raw_floor(ssp, steps, R), "GS", GS0),
    ]
    try:
        import h5py  # noqa: F401
    except ImportError:
        variants[3].error = "h5py not installed (pip install h5py)"
    if fmpy_ssp:
        variants.append(Variant("fmpy.ssp.simulate_ssp (NOT our system: no parameters)",
                                lambda: run_fmpy_ssp(ssp, steps, R), "Jacobi", J0, repeat=1))
    variants += external_variants(flat, steps, R, J0, "bench", " (flattened SSP)", pin)
    print(f"running {len(variants)} variants x {repeat} repetitions ...", flush=True)
    run_variants(variants, repeat)
    print()
    print_table(f"DEFAULT SYSTEM (plant + LADRC + excitation, {len(R)} compared outputs): {steps} steps of "
                f"{H * 1e3:g} ms; best of {repeat}, interleaved.\n"
                + LEGEND, variants, {("GS", "all"): GS0, ("Jacobi", "all"): J0, ("Jacobi", "1"): J1})
    print()
    print(f"Other tools on {ssp.name} as packed ({probe_steps} steps, compared with our Jacobi run):")
    for line in compat:
        print(line)
    if not fmpy_ssp:
        print("- fmpy.ssp is not timed on this system: it does not apply the SSD's ParameterBindings and its "
              "parameter_set= cannot set String variables (excitation.signal); --fmpy-ssp-default times it on "
              "the unparameterized system (slow: ~2 ms/step)")
    print("The timed libcosimpy/ecospy runs use the flattened copy (external_tools.flatten_for_other_tools): "
          "xmlns:osp moved to the SSD root (libcosim: 'Unknown algorithm: <xmlattr>'), each component's bindings "
          "merged into one .ssv with the set name 'bench' (libcosim applies only a component's first binding; "
          "ecos applies bindings only by set name, here init(parameter_set='bench')).")
    print()


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000, help="steps per run, both systems (default 20000)")
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--only", choices=("trivial", "default"), help="run one of the two systems")
    parser.add_argument("--quick", action="store_true", help="4000 steps, 2 repetitions")
    parser.add_argument("--no-fmpy-ssp", action="store_true", help="skip fmpy.ssp.simulate_ssp on the trivial system")
    parser.add_argument("--fmpy-ssp-default", action="store_true",
                        help="also time fmpy.ssp on the default system (unparameterized, 1 run, slow)")
    args = parser.parse_args(argv)
    if args.quick:
        args.steps, args.repeat = min(args.steps, 4000), min(args.repeat, 2)
    with tempfile.TemporaryDirectory(prefix="bench_master_") as tmp:
        work = Path(tmp)
        if args.only in (None, "trivial"):
            (work / "trivial").mkdir()
            bench_trivial(work / "trivial", args.steps, args.repeat, not args.no_fmpy_ssp)
        if args.only in (None, "default"):
            (work / "default").mkdir()
            bench_default(work / "default", args.steps, args.repeat, args.fmpy_ssp_default,
                          probe_steps=min(400, args.steps))


if __name__ == "__main__":
    import faulthandler

    faulthandler.enable()  # a native crash prints the Python stack
    main()
