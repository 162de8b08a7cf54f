"""Speed of the co-simulation master against plain FMPy loops, measured in one run.

Two trivial pythonfmu FMUs (a 6-channel gain and a 6-channel integrator) are
built into a temporary folder and coupled in a feedback loop (12 Real
connections). The same 20000 steps of 0.5 ms are then run with

1. ``cosim.Simulation`` (Gauss-Seidel and Jacobi; with and without the in-memory
   recorder),
2. a naive FMPy master script: ``FMU2Slave.getReal`` / ``setReal`` with Python
   lists every step, as an FMPy user would write it,
3. ``fmpy.ssp.simulate_ssp`` (Jacobi, records every connector),
4. the floor: the same raw FMI calls on preallocated arrays with no master logic
   (what the pythonfmu FMUs themselves cost),

and the microseconds per macro step are printed side by side with their ratios.
Each variant is run ``--repeat`` times, the variants interleaved, and the fastest
run of each counts.

Run: ``python benchmarks/bench_master.py [--steps 20000] [--repeat 3]``.
"""
from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

from cosim import Simulation  # noqa: E402
from cosim import ssp as S  # noqa: E402

N = 6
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


def build(work: Path) -> dict:
    """Build the two FMUs; returns ``{"gain": path, "integrator": path}``."""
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


def run_cosim(ssp: Path, steps: int, h: float, scheme: str, record: bool) -> float:
    sim = Simulation(ssp, step_size=h, scheme=scheme, record=record)
    try:
        sim.initialize()
        t0 = time.perf_counter()
        sim.advance(steps)
        dt = time.perf_counter() - t0
        assert sim.step_index == steps
    finally:
        sim.close()
    return dt / steps


def run_raw_floor(ssp: Path, steps: int, h: float) -> float:
    """The same FMI calls on preallocated ctypes arrays with no master logic: the FMUs' own cost."""
    sim = Simulation(ssp, step_size=h, record=False)
    try:
        sim.initialize()
        calls = [(p.instance.functions["fmi2SetReal"], p.set_args, p.instance.functions["fmi2DoStep"], p.comp,
                  p.instance.functions["fmi2GetReal"], p.get_args) for p in sim._step_ports]
        t0 = time.perf_counter()
        for k in range(steps):
            t = k * h
            for set_real, set_args, do_step, comp, get_real, get_args in calls:
                set_real(*set_args)
                do_step(comp, t, h, 1)
                get_real(*get_args)
        dt = time.perf_counter() - t0
    finally:
        sim.close()
    return dt / steps


def run_naive_fmpy(fmus: dict, steps: int, h: float) -> float:
    """What an FMPy user would write: FMU2Slave, getReal/setReal with lists."""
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
    y = ctrl.getReal(y_vr)
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * h
        plant.setReal(pu_vr, y)
        plant.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        x = plant.getReal(x_vr)
        ctrl.setReal(cu_vr, x)
        ctrl.doStep(currentCommunicationPoint=t, communicationStepSize=h)
        y = ctrl.getReal(y_vr)
    dt = time.perf_counter() - t0
    for fmu in slaves.values():
        fmu.terminate()
        fmu.freeInstance()
        shutil.rmtree(fmu.unzipDirectory, ignore_errors=True)
    return dt / steps


def run_fmpy_ssp(ssp: Path, steps: int, h: float) -> float:
    """fmpy.ssp.simulate_ssp (includes its extraction and instantiation, which are small here)."""
    from fmpy.ssp.simulation import simulate_ssp

    t0 = time.perf_counter()
    result = simulate_ssp(str(ssp), stop_time=steps * h, step_size=h)
    dt = time.perf_counter() - t0
    return dt / len(result)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--no-fmpy-ssp", action="store_true", help="skip fmpy.ssp.simulate_ssp")
    args = parser.parse_args(argv)
    h = 5e-4
    with tempfile.TemporaryDirectory(prefix="bench_master_") as tmp:
        work = Path(tmp)
        fmus = build(work)
        ssp = make_ssp(work, fmus)
        variants = {
            "cosim Gauss-Seidel, no recorder": lambda: run_cosim(ssp, args.steps, h, "gauss-seidel", False),
            "cosim Gauss-Seidel, in-memory recorder": lambda: run_cosim(ssp, args.steps, h, "gauss-seidel", True),
            "cosim Jacobi, in-memory recorder": lambda: run_cosim(ssp, args.steps, h, "jacobi", True),
            "naive FMPy FMU2Slave loop (lists)": lambda: run_naive_fmpy(fmus, args.steps, h),
            "floor: the raw FMI calls alone (FMU cost)": lambda: run_raw_floor(ssp, args.steps, h),
        }
        if not args.no_fmpy_ssp:
            variants["fmpy.ssp.simulate_ssp (Jacobi)"] = lambda: run_fmpy_ssp(ssp, args.steps, h)
        results = {name: float("inf") for name in variants}
        for _ in range(args.repeat):  # interleaved, so that a busy machine slows all variants alike
            for name, fn in variants.items():
                results[name] = min(results[name], fn())
    ref = results["cosim Gauss-Seidel, in-memory recorder"]
    print(f"{args.steps} macro steps of {h * 1e3:g} ms, two pythonfmu FMUs with 6 inputs/6 outputs each, "
          f"feedback loop (12 Real connections); best of {args.repeat}")
    print(f"{'variant':45s} {'us/step':>9s} {'x cosim GS':>11s}")
    for name, s in results.items():
        print(f"{name:45s} {s * 1e6:9.1f} {s / ref:11.2f}")


if __name__ == "__main__":
    main()
