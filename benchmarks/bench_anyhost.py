"""Our FMUs from a C host and from fmpy, with the project's FMI binary and with pythonfmu's.

``python benchmarks/bench_anyhost.py [--steps N] [--runs R]``

1. One ``fmi2DoStep`` (and ``fmi2SetReal`` of 6 inputs, ``fmi2GetReal`` of 12 outputs)
   of each FMU, measured side by side in this run:
   - in the C host ``tests/hosts/fmi2_host.c`` (mode ``time``, an empty environment),
   - under fmpy, raw ctypes calls from Python (as ``cosim``'s master makes them),
     with the project's binary and with pythonfmu 0.7.0's (the same slave).
2. Exit crashes: R runs of a plain fmpy script (C cycles of: instantiate the three FMUs,
   200 steps, free and unload; then exit normally) with each binary; a run crashed if
   its exit status is not 0.

Every fmpy measurement runs in its own child process: a process that has loaded
pythonfmu's binary may abort at exit (that is what table 2 counts). Nothing here is a
test; the numbers vary with the machine's load, the ratios within one run less so.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))

#: (component, model identifier, input names to set, output names to get)
FMUS = [
    ("plant", "StewartPlatform", [f"leg.force[{i}]" for i in range(1, 7)],
     [f"payload.pose[{i}]" for i in range(1, 7)] + [f"payload.velocity[{i}]" for i in range(1, 7)]),
    ("controller", "LADRC", [f"payload.pose[{i}]" for i in range(1, 7)],
     [f"leg.force[{i}]" for i in range(1, 7)] + [f"estimate.pose[{i}]" for i in range(1, 7)]),
    ("excitation", "BaseExcitation", [],
     [f"base.pose[{i}]" for i in range(1, 7)] + [f"base.velocity[{i}]" for i in range(1, 7)]),
]

FMPY_TIMING = r"""
import json, sys, time
from ctypes import c_double, c_uint
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
folder, steps, ins, outs = sys.argv[1], int(sys.argv[2]), json.loads(sys.argv[3]), json.loads(sys.argv[4])
md = read_model_description(folder + "/modelDescription.xml", validate=False)
vr = {v.name: v.valueReference for v in md.modelVariables}
f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="x")
f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
fn, c = f._functions, f.component
def best(fun, n):
    t = []
    for _ in range(3):
        t0 = time.perf_counter(); fun(n); t.append((time.perf_counter() - t0) / n * 1e6)
    return min(t)
k = [0]
def steps_(n):
    do, h = fn["fmi2DoStep"], 5e-4
    for i in range(n):
        do(c, k[0] * h, h, 1); k[0] += 1
out = {"us_per_doStep": best(steps_, steps)}
if ins:
    v6, x6 = (c_uint * len(ins))(*[vr[n] for n in ins]), (c_double * len(ins))()
    def sets(n):
        s = fn["fmi2SetReal"]
        for i in range(n): s(c, v6, len(ins), x6)
    out["us_per_setReal"] = best(sets, steps)
v12, y12 = (c_uint * len(outs))(*[vr[n] for n in outs]), (c_double * len(outs))()
def gets(n):
    g = fn["fmi2GetReal"]
    for i in range(n): g(c, v12, len(outs), y12)
out["us_per_getReal"] = best(gets, steps)
f.terminate(); f.freeInstance()
print("RESULT " + json.dumps(out), flush=True)
"""

EXIT_SCRIPT = r"""
import sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
cycles, folders = int(sys.argv[1]), sys.argv[2:]
mds = [read_model_description(f + "/modelDescription.xml", validate=False) for f in folders]
for cycle in range(cycles):
    fmus = []
    for folder, md in zip(folders, mds):
        f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=md.coSimulation.modelIdentifier)
        f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
        fmus.append(f)
    for k in range(200):
        for f in fmus:
            f.doStep(k * 5e-4, 5e-4)
    for f in fmus:
        f.terminate(); f.freeInstance()   # fmpy also unloads the library here (dlclose)
"""


def extract(fmu: Path, dest: Path) -> Path:
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


def compile_host(work: Path) -> Path:
    from cosim.fmi.compile import fmi_headers, find_compiler

    exe = work / "fmi2_host"
    cc = find_compiler()
    subprocess.run([*cc.command, "-O2", "-std=c99", f"-I{fmi_headers('2')}", str(ROOT / "tests/hosts/fmi2_host.c"),
                    "-o", str(exe), "-ldl", "-lm"], check=True)
    return exe


def c_timing(exe: Path, folder: Path, ident: str, guid: str, vr: dict, ins, outs, steps: int) -> dict:
    args = [str(exe), "time", "--warmup", "200"]
    if ins:
        args += ["--in", ",".join(str(vr[n]) for n in ins)]
    args += ["--out", ",".join(str(vr[n]) for n in outs), str(folder), ident, guid, "0.0005", str(steps)]
    done = subprocess.run(args, env={}, capture_output=True, text=True)
    if done.returncode != 0:
        return {"error": f"exit {done.returncode}: {done.stderr.strip()[-300:]}"}
    return {k: float(v) for k, v in (line.split("=", 1) for line in done.stdout.split() if "=" in line)
            if k.startswith("us_")}


def fmpy_timing(folder: Path, ins, outs, steps: int) -> dict:
    done = subprocess.run([sys.executable, "-c", FMPY_TIMING, str(folder), str(steps), json.dumps(ins),
                           json.dumps(outs)], capture_output=True, text=True)
    for line in done.stdout.splitlines():
        if line.startswith("RESULT "):
            res = json.loads(line[7:])
            res["exit"] = done.returncode
            return res
    return {"error": f"exit {done.returncode}: {done.stderr.strip()[-300:]}"}


def exit_runs(folders, runs: int, cycles: int) -> tuple:
    codes = []
    for _ in range(runs):
        done = subprocess.run([sys.executable, "-c", EXIT_SCRIPT, str(cycles), *map(str, folders)],
                              capture_output=True, text=True)
        codes.append(done.returncode)
    return sum(1 for c in codes if c != 0), sorted(set(codes))


def fmt(x) -> str:
    return f"{x:8.2f}" if isinstance(x, (int, float)) else f"{'-':>8}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="calls per timing (default: %(default)s)")
    ap.add_argument("--runs", type=int, default=200, help="plain fmpy runs per binary for the exit count")
    ap.add_argument("--cycles", type=int, default=5,
                    help="instantiate/step/free cycles of the three FMUs per run (default: %(default)s)")
    ap.add_argument("--quick", action="store_true", help="--steps 4000 --runs 20")
    args = ap.parse_args(argv)
    if args.quick:
        args.steps, args.runs = 4000, 20
    from fmpy import read_model_description

    from stewart_cosim.build import build_all

    with tempfile.TemporaryDirectory(prefix="bench_anyhost_") as tmp:
        work = Path(tmp)
        t0 = time.perf_counter()
        built = {b: build_all(work / b, binary=b) for b in ("pyfmu", "pythonfmu")}
        print(f"built the FMUs with both binaries in {time.perf_counter() - t0:.1f} s")
        exe = compile_host(work)
        folders = {b: {ident: extract(p, work / f"x_{b}" / ident) for ident, p in built[b].items()} for b in built}

        print(f"\n1. cost per call [us], {args.steps} calls, best of 3 for fmpy; the same FMU (the slave is the same "
              "Python code, only the binary differs)")
        print(f"{'FMU':16} {'call':12} {'C host, ours':>14} {'(median)':>9} {'fmpy, ours':>12} {'fmpy, pythonfmu':>16} "
              f"{'pythonfmu/ours':>15}")
        for comp, ident, ins, outs in FMUS:
            md = read_model_description(str(folders["pyfmu"][ident] / "modelDescription.xml"), validate=False)
            vr = {v.name: v.valueReference for v in md.modelVariables}
            c = c_timing(exe, folders["pyfmu"][ident], ident, md.guid, vr, ins, outs, args.steps)
            ours = fmpy_timing(folders["pyfmu"][ident], ins, outs, args.steps)
            theirs = fmpy_timing(folders["pythonfmu"][ident], ins, outs, args.steps)
            for call in ("doStep", "setReal", "getReal"):
                key = f"us_per_{call}"
                if key not in ours and key not in theirs:
                    continue
                ratio = theirs.get(key, 0) / ours[key] if ours.get(key) else None
                median = c.get("us_median_doStep") if call == "doStep" else None
                print(f"{ident:16} {call + ('(6)' if call == 'setReal' else '(12)' if call == 'getReal' else ''):12} "
                      f"{fmt(c.get(key)):>14} {fmt(median):>9} {fmt(ours.get(key)):>12} {fmt(theirs.get(key)):>16} "
                      f"{(f'{ratio:.2f}x' if ratio else '-'):>15}")
            for label, res in (("C host", c), ("fmpy ours", ours), ("fmpy pythonfmu", theirs)):
                if "error" in res:
                    print(f"  {ident} {label}: {res['error']}")
                elif res.get("exit", 0) != 0:
                    print(f"  {ident} {label}: the timing process exited with {res['exit']} after its results")

        if args.runs <= 0:
            return 0
        print(f"\n2. plain fmpy script ({args.cycles} cycles of: instantiate the three FMUs, 200 steps, free and "
              f"unload; then a normal exit): {args.runs} runs per binary")
        for b in ("pythonfmu", "pyfmu"):
            t0 = time.perf_counter()
            crashed, codes = exit_runs([folders[b][i] for _, i, _, _ in FMUS], args.runs, args.cycles)
            print(f"  {'pythonfmu 0.7.0 binary' if b == 'pythonfmu' else 'project binary (fmus/pyfmu)':28}: "
                  f"{crashed:3d} of {args.runs} crashed (exit codes seen: {codes}), {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
