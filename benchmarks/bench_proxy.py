"""What running a component out of process costs (``cosim.fmi.proxy``), and what durable recording costs.

``python benchmarks/bench_proxy.py [--steps 4000] [--repeat 3] [--calls 20000] [--rows 4000]``

1. **Per call**: the empty C FMU (``benchmarks/empty_fmu.c``, built as in
   ``bench_native.py``), raw ctypes ``fmi2DoStep``, ``fmi2SetReal`` (1 value) and
   ``fmi2GetReal`` (1 value) as our master calls them, in process and through the
   proxy (the shim in this process, the FMU in the child: one round trip per call),
   the latter also with both processes pinned to one CPU (the child inherits the
   affinity; each round trip is then two context switches on that CPU).
2. **Per step**: the default system (Python FMUs) and the native system
   (``ssp/native.ssd``: plant and controller in C, the excitation Python),
   ``cosim.Simulation`` without recorder, Gauss-Seidel, ``--steps`` steps: in process,
   the plant out of process, every component out of process. Only stepping is timed.
3. **Durable recording**: per row, :class:`~cosim.master.recording.CSVRecorder` and
   :class:`~cosim.master.recording.HDF5Recorder` buffered and with ``durable=True``, at the
   width of the default system's outputs.

Every variant is repeated ``--repeat`` times, interleaved so that load hits all alike;
the tables show the **best** of the repetitions (as ``bench_master.py``: on a shared
machine the fastest run is the one least disturbed). Builds into a temporary folder.
Nothing here is a test.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from ctypes import c_double, c_uint
from pathlib import Path
from typing import Dict, List

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
for _p in (str(ROOT), str(HERE)):
    if _p not in sys.path:  # run from a checkout without installing
        sys.path.insert(0, _p)

H = 5e-4


def best(xs: List[float]) -> float:
    return min(xs) if xs else float("nan")


# --------------------------------------------------------------------------- 1. per call
def _instance(fmu: Path, work: Path, proxied: bool, binaries):
    from fmpy import extract, read_model_description

    from cosim.fmi.fmi2 import FMUInstance
    from cosim.fmi.proxy import prepare_out_of_process

    unzip = work / ("unzip_p" if proxied else "unzip")
    extract(str(fmu), str(unzip))
    md = read_model_description(str(unzip), validate=False)
    d = unzip
    if proxied:
        d = prepare_out_of_process("bench", unzip, md.coSimulation.modelIdentifier, work / "proxied",
                                   binaries=binaries)
    inst = FMUInstance("bench", md, str(d), out_of_process=proxied)
    inst.instantiate()
    inst.setup_experiment(0.0)
    inst.enter_initialization_mode(0.0)
    inst.exit_initialization_mode(0.0)
    return inst


def time_calls(inst, calls: int) -> Dict[str, float]:
    f, comp = inst.functions, inst.component
    vr_in, vr_out = (c_uint * 1)(0), (c_uint * 1)(1)
    x = (c_double * 1)(0.0)
    do_step, set_real, get_real = f["fmi2DoStep"], f["fmi2SetReal"], f["fmi2GetReal"]
    out = {}
    t0 = time.perf_counter()
    for k in range(calls):
        do_step(comp, k * H, H, 1)
    out["fmi2DoStep"] = (time.perf_counter() - t0) / calls
    t0 = time.perf_counter()
    for _ in range(calls):
        set_real(comp, vr_in, 1, x)
    out["fmi2SetReal(1)"] = (time.perf_counter() - t0) / calls
    t0 = time.perf_counter()
    for _ in range(calls):
        get_real(comp, vr_out, 1, x)
    out["fmi2GetReal(1)"] = (time.perf_counter() - t0) / calls
    return out


def bench_calls(work: Path, calls: int, repeat: int, binaries) -> Dict[str, Dict[str, List[float]]]:
    from bench_native import build_empty_fmu

    fmu = build_empty_fmu(work / "empty")
    res: Dict[str, Dict[str, List[float]]] = {"in process": {}, "out of process": {}}
    insts = {"in process": _instance(fmu, work / "in", False, binaries),
             "out of process": _instance(fmu, work / "out", True, binaries)}
    cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    if cpus and len(cpus) > 1:  # a third instance whose child starts (and stays) on one CPU with us
        os.sched_setaffinity(0, {min(cpus)})
        try:
            insts["out of process, 1 CPU"] = _instance(fmu, work / "pinned", True, binaries)
        finally:
            os.sched_setaffinity(0, cpus)
        res["out of process, 1 CPU"] = {}
    try:
        for _ in range(repeat):
            for name, inst in insts.items():
                if name.endswith("1 CPU"):
                    os.sched_setaffinity(0, {min(cpus)})
                try:
                    for k, v in time_calls(inst, calls).items():
                        res[name].setdefault(k, []).append(v)
                finally:
                    if name.endswith("1 CPU"):
                        os.sched_setaffinity(0, cpus)
    finally:
        for inst in insts.values():
            inst.shutdown()
    return res


# --------------------------------------------------------------------------- 2. per step
def run_system(ssp, ssd_name, steps: int, proxied) -> float:
    import cosim

    with cosim.Simulation(ssp, ssd_name=ssd_name, record=False, out_of_process=proxied) as sim:
        sim.initialize()
        t0 = time.perf_counter()
        sim.advance(steps)
        return (time.perf_counter() - t0) / steps


def bench_systems(work: Path, steps: int, repeat: int) -> Dict[str, Dict[str, List[float]]]:
    from stewart_cosim.system import runnable_ssp

    build_dir = work / "build"
    default = runnable_ssp(None, build_dir=build_dir)
    native = runnable_ssp(ROOT / "ssp" / "native.ssd", build_dir=build_dir)
    systems = {"default (Python FMUs)": default, "native (plant, controller in C)": native}
    variants = {"in process": None, "plant out of process": ["plant"],
                "all out of process": ["plant", "controller", "excitation"]}
    res: Dict[str, Dict[str, List[float]]] = {s: {v: [] for v in variants} for s in systems}
    for _ in range(repeat):
        for sname, r in systems.items():
            for vname, proxied in variants.items():
                res[sname][vname].append(run_system(r.path, r.ssd_name, steps, proxied))
    return res


# --------------------------------------------------------------------------- 3. durable recording
def bench_recorders(work: Path, rows: int, repeat: int, width: int) -> Dict[str, List[float]]:
    import numpy as np

    from cosim.master.recording import BusLayout, CSVRecorder, HDF5Recorder

    layout = BusLayout()
    for i in range(width):
        layout.add(f"c.v[{i}]", "Real")
        layout.default.append(f"c.v[{i}]")
    bus = np.random.default_rng(1).random(width)
    res: Dict[str, List[float]] = {}
    for r in range(repeat):
        for cls in (CSVRecorder, HDF5Recorder):
            for durable in (False, True):
                rec = cls(work / f"rec{r}_{cls.__name__}_{durable}", durable=durable)
                rec.attach(layout)
                rec.simulation_initialized(0, 0.0, bus)
                t0 = time.perf_counter()
                for k in range(1, rows + 1):
                    rec.step_complete(k, k * H, bus)
                rec.flush()
                res.setdefault(f"{cls.__name__} {'durable' if durable else 'buffered'}", []).append(
                    (time.perf_counter() - t0) / rows)
                rec.close()
    return res


def default_width(work: Path) -> int:
    import cosim
    from stewart_cosim.system import runnable_ssp

    r = runnable_ssp(None, build_dir=work / "build")
    with cosim.Simulation(r.path, record=False) as sim:
        sim.initialize()
        return len(sim.layout.default)


def us(x: float) -> str:
    return f"{1e6 * x:.1f}"


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--calls", type=int, default=20000)
    ap.add_argument("--rows", type=int, default=4000)
    args = ap.parse_args(argv)
    import platform

    from cosim.fmi.proxy import build_proxy

    print(f"# bench_proxy: Python {platform.python_version()}, {os.cpu_count()} CPUs, load "
          f"{os.getloadavg()[0]:.2f}; best of {args.repeat}")
    with tempfile.TemporaryDirectory(prefix="bench-proxy-") as tmp:
        work = Path(tmp)
        binaries = build_proxy(work / "proxy")
        calls = bench_calls(work, args.calls, args.repeat, binaries)
        print(f"\n## Per call, empty C FMU ({args.calls} calls) [us]\n")
        pinned = "out of process, 1 CPU" in calls
        print("| call | in process | out of process | added by the proxy |" + (" both on 1 CPU |" if pinned else ""))
        print("|---|---|---|---|" + ("---|" if pinned else ""))
        for k in calls["in process"]:
            a, b = best(calls["in process"][k]), best(calls["out of process"][k])
            extra = f" {us(best(calls['out of process, 1 CPU'][k]))} |" if pinned else ""
            print(f"| {k} | {us(a)} | {us(b)} | {us(b - a)} |" + extra)

        systems = bench_systems(work, args.steps, args.repeat)
        print(f"\n## Per step, {args.steps} steps of 0.5 ms, Gauss-Seidel, no recorder [us/step]\n")
        print("| system | in process | plant out of process | all out of process |")
        print("|---|---|---|---|")
        for s, v in systems.items():
            base = best(v["in process"])
            cells = [us(base)] + [f"{us(best(v[k]))} (+{us(best(v[k]) - base)})"
                                  for k in ("plant out of process", "all out of process")]
            print(f"| {s} | " + " | ".join(cells) + " |")

        width = default_width(work)
        recs = bench_recorders(work, args.rows, args.repeat, width)
        print(f"\n## Recording, {width} columns (the default system's outputs), {args.rows} rows [us/row]\n")
        print("| recorder | buffered | durable=True |")
        print("|---|---|---|")
        for cls in ("CSVRecorder", "HDF5Recorder"):
            print(f"| {cls} | {us(best(recs[cls + ' buffered']))} | {us(best(recs[cls + ' durable']))} |")


if __name__ == "__main__":
    main()
