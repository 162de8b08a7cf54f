"""Cost of one doStep of each FMU against the pythonfmu floor, measured side by side.

Builds an empty pythonfmu FMU (the floor: a do_step that returns True) and the
project's FMUs into a temporary folder, then times ``fmi2DoStep`` through fmpy's
raw ctypes function (no Python-side list conversion) for each, interleaving the
repetitions so that machine load hits all alike. Prints microseconds per call and
the ratio to the floor.

    python benchmarks/bench_fmus.py [--steps 20000] [--repeat 5]
"""
from __future__ import annotations

import argparse
import tempfile
import textwrap
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

EMPTY = textwrap.dedent('''
    from pythonfmu import Fmi2Slave, Fmi2Causality, Real

    class BenchEmpty(Fmi2Slave):
        def __init__(self, **kw):
            super().__init__(**kw)
            self.y = 0.0
            self.register_variable(Real("y", causality=Fmi2Causality.output))

        def do_step(self, t, h):
            return True
''')


def build(tmp: Path):
    from pythonfmu.builder import FmuBuilder

    from stewart_cosim.build import build_fmu

    script = tmp / "BenchEmpty.py"
    script.write_text(EMPTY)
    fmus = {"empty pythonfmu (floor)": FmuBuilder.build_FMU(script, dest=tmp)}
    for name in ("StewartPlatform", "LADRC", "BaseExcitation"):
        try:
            fmus[name] = build_fmu(name, tmp)
        except Exception as e:  # an FMU not yet in the tree
            print(f"skipping {name}: {e}")
    return fmus


def instantiate(path, strings=None, reals=None):
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName="bench")
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    for k, v in (strings or {}).items():
        f.setString([vr[k]], [v])
    for k, v in (reals or {}).items():
        f.setReal([vr[k]], [v])
    f.exitInitializationMode()
    return f


def time_steps(f, n, h=5e-4, t0=0.0):
    do_step = f._functions["fmi2DoStep"]
    c = f.component
    start = time.perf_counter()
    for k in range(n):
        do_step(c, t0 + k * h, h, 1)
    return (time.perf_counter() - start) / n, t0 + n * h


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmus = build(Path(tmp))
        cases = {name: instantiate(p) for name, p in fmus.items()}
        if "StewartPlatform" in fmus:
            cases["StewartPlatform nonlinear (1 RK4 substep)"] = instantiate(
                fmus["StewartPlatform"], strings={"solver.mode": "nonlinear"})
        if "BaseExcitation" in fmus:
            cases["BaseExcitation (sine)"] = instantiate(fmus["BaseExcitation"], strings={"signal": "sine"},
                                                          reals={"amplitude": 1e-4, "frequency": 60.6})
        best = {name: float("inf") for name in cases}
        clock = {name: 0.0 for name in cases}
        for _ in range(args.repeat):
            for name, f in cases.items():
                n = args.steps // 50 if "nonlinear" in name else args.steps
                dt, clock[name] = time_steps(f, n, t0=clock[name])
                best[name] = min(best[name], dt)
        floor = best["empty pythonfmu (floor)"]
        print(f"{'FMU':45s} {'us/doStep':>10s} {'x floor':>8s}")
        for name, dt in best.items():
            print(f"{name:45s} {dt * 1e6:10.2f} {dt / floor:8.2f}")
        for f in cases.values():
            f.terminate()
            f.freeInstance()


if __name__ == "__main__":
    main()
