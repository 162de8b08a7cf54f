"""Memory of long runs: our master on the default system with each recorder, measured side by side.

The default system (plant + LADRC + excitation, ``stewart_cosim.system.default_ssp``) is run
for ``--duration`` simulated seconds (default 200 s = 400,000 steps of 0.5 ms),
each variant in its own fresh child process, so that the peak resident set size
(``VmHWM``) is that variant's alone:

- no recorder (the baseline: what the master and the FMUs hold),
- the in-memory recorder with all 90 outputs, and with a selection of 12
  (``plant.payload.pose[*]``, ``controller.leg.force[*]``); decimation 1 and 10,
- the streaming CSV recorder (all outputs, decimation 1),
- the streaming HDF5 recorder (all outputs, decimation 1 and 10).

Printed per variant: the RSS before the run (after initialization), the peak RSS
during the run and its growth over the baseline, for the in-memory recorders also
the peak after ``Simulation.result`` (which builds a structured array: a second
copy), the size of the file written, and the wall time. The ratio column is the
growth over that of the in-memory recorder with all outputs at the same decimation.

A second, shorter pass (``--tracemalloc-steps``, default 10,000 steps) runs every
variant again under ``tracemalloc`` and prints the peak of the Python heap traced
during the run (numpy buffers included). tracemalloc makes the FMUs' Python code
about 7x slower, so that pass cannot be as long; its numbers for the in-memory
recorders scale with the number of steps, the streaming ones do not. Buffers a
recorder allocates when it is attached (at initialization: the streaming recorders'
chunk buffers) are not in it, nor is what the HDF5 C library allocates; the RSS
columns hold everything.

The runs go ``--jobs`` at a time (default: the number of CPUs), which does not
change memory but does change the wall times. The whole benchmark is kept under
``--budget`` seconds (default 280): a short calibration run estimates the cost,
and if the full duration would not fit it is scaled down, and the output says so.

    python benchmarks/bench_memory.py [--duration 200] [--quick] [--jobs 2] [--budget 280]

``--long MINUTES`` measures something else: one long run (default 10 simulated
minutes = 1.2 million steps) of the default system in a fresh process with a
streaming recorder (``--recorder hdf5`` or ``csv``, all outputs, decimation 1) and
no in-memory recorder (``record=False``). The peak RSS (``VmHWM``) and the RSS are
read after initialization and after every simulated minute; afterwards the file is
read back (row count and last time). Flat peaks from minute 1 on mean that nothing
grows with the length of a run. ``tests/memory/test_long_run.py`` (marked slow)
runs the same child and asserts on it.

    python benchmarks/bench_memory.py --long 10 [--recorder hdf5|csv]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

H = 5e-4
MARK = "@@MEM "
SELECTION = [f"plant.payload.pose[{i}]" for i in range(1, 7)] + [f"controller.leg.force[{i}]" for i in range(1, 7)]
VARIANTS = [
    # name, recorder, variables (None = all outputs), decimation
    ("no recorder", "none", None, 1),
    ("in-memory, all outputs", "memory", None, 1),
    ("in-memory, 12 selected", "memory", SELECTION, 1),
    ("CSV (streaming), all outputs", "csv", None, 1),
    ("HDF5 (streaming), all outputs", "hdf5", None, 1),
    ("in-memory, all outputs, decimation 10", "memory", None, 10),
    ("HDF5 (streaming), all outputs, decimation 10", "hdf5", None, 10),
]


def _status_kib(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise KeyError(key)


def _child(spec: dict) -> dict:
    """One run in this (fresh) process; returns the measurements."""
    import tracemalloc

    from cosim import CSVRecorder, HDF5Recorder, Simulation

    out = Path(spec["out"])
    recorders = []
    if spec["recorder"] == "csv":
        recorders = [CSVRecorder(out / "run.csv", variables=spec["variables"], decimation=spec["decimation"])]
    elif spec["recorder"] == "hdf5":
        recorders = [HDF5Recorder(out / "run.h5", variables=spec["variables"], decimation=spec["decimation"])]
    sim = Simulation(spec["ssp"], step_size=H, record=spec["recorder"] == "memory", output=spec["variables"],
                     decimation=spec["decimation"], recorders=recorders)
    sim.initialize()
    rss0 = _status_kib("VmRSS")
    hwm0 = _status_kib("VmHWM")
    if spec["tracemalloc"]:
        tracemalloc.start()
        traced0 = tracemalloc.get_traced_memory()[0]
    w0 = time.perf_counter()
    sim.advance(spec["steps"])
    wall = time.perf_counter() - w0
    res = {"rss0": rss0, "hwm0": hwm0, "hwm_run": _status_kib("VmHWM"), "wall": wall,
           "us_per_step": wall / spec["steps"] * 1e6}
    if spec["tracemalloc"]:
        res["traced_peak"] = (tracemalloc.get_traced_memory()[1] - traced0) * 1.0
    if spec["recorder"] == "memory":
        r = sim.result
        res["rows"] = len(r)
        res["result_bytes"] = r.nbytes
        res["hwm_result"] = _status_kib("VmHWM")
        if spec["tracemalloc"]:
            res["traced_peak_result"] = (tracemalloc.get_traced_memory()[1] - traced0) * 1.0
        del r
    sim.close()
    res["file_bytes"] = sum(p.stat().st_size for p in out.glob("run.*"))
    for p in out.glob("run.*"):
        p.unlink()
    return res


def _count_rows(path: Path, recorder: str) -> dict:
    """Rows and last time of a finished recorder file, read back from disk."""
    if recorder == "hdf5":
        import h5py

        with h5py.File(path, "r") as f:
            ds = f["results"]
            return {"rows": int(ds.shape[0]), "last_time": float(ds[-1]["time"]) if ds.shape[0] else None,
                    "columns": len(ds.dtype.names)}
    rows, last = 0, b""
    with open(path, "rb") as f:
        header = f.readline()
        for line in f:
            rows += 1
            last = line
    return {"rows": rows, "last_time": float(last.split(b",", 1)[0]) if rows else None,
            "columns": header.count(b",") + 1, "last_time_text": last.split(b",", 1)[0].decode()}


def _long_child(spec: dict) -> dict:
    """One long run with a streaming recorder and no in-memory table; RSS after every checkpoint."""
    from cosim import CSVRecorder, HDF5Recorder, Simulation

    out = Path(spec["out"])
    path = out / ("run.h5" if spec["recorder"] == "hdf5" else "run.csv")
    recorder = (HDF5Recorder if spec["recorder"] == "hdf5" else CSVRecorder)(path)
    sim = Simulation(spec["ssp"], step_size=H, record=False, recorders=[recorder])
    sim.initialize()
    samples = [{"time": sim.time, "steps": 0, "rss": _status_kib("VmRSS"), "hwm": _status_kib("VmHWM"),
                "wall": 0.0}]
    w0 = time.perf_counter()
    for t in spec["checkpoints"]:
        sim.step_until(t)
        samples.append({"time": sim.time, "steps": sim.step_index, "rss": _status_kib("VmRSS"),
                        "hwm": _status_kib("VmHWM"), "wall": time.perf_counter() - w0})
    sim.close()
    res = {"samples": samples, "file": str(path), "file_bytes": path.stat().st_size, "recorder": spec["recorder"],
           "rows_written": recorder.rows_written}
    res.update(_count_rows(path, spec["recorder"]))
    if not spec.get("keep"):
        path.unlink()
    return res


def long_run(ssp, minutes: float, recorder: str, out: Path) -> dict:
    """Run :func:`_long_child` in a fresh process; checkpoints every simulated minute."""
    checkpoints = [60.0 * m for m in range(1, int(minutes) + 1)]
    if not checkpoints or checkpoints[-1] != 60.0 * minutes:
        checkpoints.append(60.0 * minutes)
    return run_child({"kind": "long", "ssp": str(ssp), "recorder": recorder, "checkpoints": checkpoints,
                      "out": str(out)})


def print_long(r: dict, minutes: float) -> None:
    if "error" in r:
        print(f"long run failed: {r['error']}")
        return
    print(f"LONG RUN: default system, {minutes:g} simulated minutes at {1 / H:g} Hz, {r['recorder']} recorder "
          "(all outputs, decimation 1), record=False; one fresh process")
    print(f"{'t [s]':>7s} {'steps':>9s} {'RSS MiB':>8s} {'peak RSS MiB':>12s} {'wall s':>7s}")
    for smp in r["samples"]:
        print(f"{smp['time']:7g} {smp['steps']:9d} {mb_kib(smp['rss']):8.1f} {mb_kib(smp['hwm']):12.1f} "
              f"{smp['wall']:7.1f}")
    first = next((s for s in r["samples"] if s["time"] >= 60.0), r["samples"][-1])
    print(f"peak RSS growth from t = {first['time']:g} s to the end: "
          f"{mb_kib(r['samples'][-1]['hwm'] - first['hwm']):.2f} MiB")
    print(f"file: {r['file_bytes'] / 2**20:.0f} MiB, {r['rows']} rows x {r['columns']} columns, last time "
          f"{r['last_time']!r}")


def run_child(spec: dict) -> dict:
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", json.dumps(spec)],
                          capture_output=True, text=True)
    line = next((l for l in reversed(proc.stdout.splitlines()) if l.startswith(MARK)), None)
    if line is None:
        tail = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        return {"error": f"child exited {proc.returncode}: {tail[:300]}"}
    return json.loads(line[len(MARK):])


def mb_kib(kib: float) -> float:
    return kib / 1024.0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=200.0, help="simulated seconds (default 200 = 400k steps)")
    ap.add_argument("--tracemalloc-steps", type=int, default=10000)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--budget", type=float, default=280.0, help="wall seconds the benchmark may take")
    ap.add_argument("--quick", action="store_true", help="20 s (40k steps), 2000-step tracemalloc pass")
    ap.add_argument("--long", type=float, default=None, metavar="MINUTES",
                    help="instead: one run of MINUTES simulated minutes with a streaming recorder, RSS per minute")
    ap.add_argument("--recorder", choices=("hdf5", "csv"), default="hdf5", help="recorder of --long")
    args = ap.parse_args(argv)
    if args.long is not None:
        from stewart_cosim.system import default_ssp

        t0 = time.perf_counter()
        with tempfile.TemporaryDirectory(prefix="bench_memory_") as tmp:
            ssp = default_ssp(Path(tmp) / "build")
            r = long_run(ssp, args.long, args.recorder, Path(tmp))
        print_long(r, args.long)
        print(f"\n(total {time.perf_counter() - t0:.0f} s)")
        return
    if args.quick:
        args.duration, args.tracemalloc_steps = min(args.duration, 20.0), min(args.tracemalloc_steps, 2000)
    from stewart_cosim.system import default_ssp

    t_start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="bench_memory_") as tmp:
        work = Path(tmp)
        print("building and packing the default system ...", flush=True)
        ssp = default_ssp(work / "build")
        steps = int(round(args.duration / H))

        def spec(i, v, n, tm):
            name, recorder, variables, dec = v
            out = work / f"run{i}{'t' if tm else ''}"
            out.mkdir(exist_ok=True)
            return {"ssp": str(ssp), "recorder": recorder, "variables": variables, "decimation": dec, "steps": n,
                    "tracemalloc": tm, "out": str(out)}

        # calibration: the costliest variants, short, to fit the budget
        cal_n = 2000
        print("calibrating ...", flush=True)
        cal = {}
        for i in (0, 3):
            r = run_child(spec(i, VARIANTS[i], cal_n, False))
            cal[i] = r.get("us_per_step", 300.0)
            r = run_child(spec(i, VARIANTS[i], cal_n // 4, True))
            cal[(i, "t")] = r.get("us_per_step", 2000.0)
        per_step = [cal[3] if v[1] == "csv" else cal[0] * (1.1 if v[1] != "none" else 1.0) for v in VARIANTS]
        per_step_t = [cal[(3, "t")] if v[1] == "csv" else cal[(0, "t")] for v in VARIANTS]
        startup = 3.0  # s per child: import, extract, instantiate
        jobs = max(1, args.jobs)
        remaining = args.budget - (time.perf_counter() - t_start)

        def makespan(durations):
            """Wall time of running these jobs longest first on ``jobs`` workers (greedy list scheduling)."""
            workers = [0.0] * jobs
            for d in sorted(durations, reverse=True):
                workers[workers.index(min(workers))] += d
            return max(workers)

        def estimate(n, n_t):
            return 1.35 * (makespan([startup + n * c * 1e-6 for c in per_step])
                           + makespan([startup + n_t * c * 1e-6 for c in per_step_t]))

        scaled = ""
        full = steps
        while steps > 2000 and estimate(steps, args.tracemalloc_steps) > remaining:
            steps = max(2000, int(steps * 0.9) // 1000 * 1000)
        if steps != full:
            scaled = (f"SCALED DOWN from {full * H:g} s to {steps * H:g} s simulated to fit the {args.budget:g} s "
                      f"budget (full length estimated at {estimate(full, args.tracemalloc_steps):.0f} s); the "
                      "in-memory numbers grow linearly with the duration, the streaming ones do not")
        print(f"running {len(VARIANTS)} variants x {steps} steps, then x {args.tracemalloc_steps} steps under "
              f"tracemalloc, {jobs} at a time (estimated {estimate(steps, args.tracemalloc_steps):.0f} s) ...",
              flush=True)
        specs = [spec(i, v, steps, False) for i, v in enumerate(VARIANTS)]
        specs_t = [spec(i, v, args.tracemalloc_steps, True) for i, v in enumerate(VARIANTS)]
        def run_all(specs, costs):  # longest first, results in the order of VARIANTS
            order = sorted(range(len(specs)), key=lambda i: -costs[i])
            with ThreadPoolExecutor(max_workers=jobs) as pool:
                done = dict(zip(order, pool.map(run_child, [specs[i] for i in order])))
            return [done[i] for i in range(len(specs))]

        results = run_all(specs, per_step)
        results_t = run_all(specs_t, per_step_t)
    total = time.perf_counter() - t_start

    print()
    print(f"MEMORY: default system, {steps} steps of {H * 1e3:g} ms = {steps * H:g} s simulated, each variant in "
          f"a fresh process ({jobs} at a time: wall times are not comparable with bench_master)")
    if scaled:
        print(scaled)
    print("RSS = resident set size; 'before' = after initialization; 'growth' = peak during the run - before; "
          "'x in-mem' = growth over the in-memory/all-outputs growth at the same decimation; "
          "'peak +result()' = peak after Simulation.result")
    w = max(len(v[0]) for v in VARIANTS) + 1
    print(f"{'variant':{w}s} {'RSS before':>10s} {'peak run':>9s} {'growth':>8s} {'x in-mem':>8s} "
          f"{'peak +result()':>14s} {'file MB':>8s} {'wall s':>7s}")
    ref = {}
    for v, r in zip(VARIANTS, results):
        if "error" not in r and v[1] == "memory" and v[2] is None:
            ref[v[3]] = max(r["hwm_run"] - r["rss0"], 1)
    for v, r in zip(VARIANTS, results):
        if "error" in r:
            print(f"{v[0]:{w}s} failed: {r['error']}")
            continue
        growth = max(r["hwm_run"] - r["rss0"], 0)
        ratio = growth / ref[v[3]] if v[3] in ref else float("nan")
        after = f"{mb_kib(r['hwm_result']):14.1f}" if "hwm_result" in r else f"{'':14s}"
        print(f"{v[0]:{w}s} {mb_kib(r['rss0']):10.1f} {mb_kib(r['hwm_run']):9.1f} {mb_kib(growth):8.1f} "
              f"{ratio:8.3f} {after} {r['file_bytes'] / 2**20:8.1f} {r['wall']:7.1f}")
    print(f"(MB = MiB. Expected in-memory table: rows x (1 + columns) x 8 B, "
          f"e.g. {steps + 1} x 91 x 8 B = {(steps + 1) * 91 * 8 / 2**20:.0f} MiB for all outputs; "
          "Simulation.result copies it into a structured array.)")
    print()
    print(f"TRACEMALLOC: the same variants for {args.tracemalloc_steps} steps; peak of the traced Python heap during "
          "the run (numpy buffers included), minus what was traced at its start")
    ref_t = {}
    for v, r in zip(VARIANTS, results_t):
        if "error" not in r and v[1] == "memory" and v[2] is None:
            ref_t[v[3]] = max(r["traced_peak"], 1)
    print(f"{'variant':{w}s} {'traced peak MB':>14s} {'x in-mem':>8s} {'+result() MB':>12s}")
    for v, r in zip(VARIANTS, results_t):
        if "error" in r:
            print(f"{v[0]:{w}s} failed: {r['error']}")
            continue
        ratio = r["traced_peak"] / ref_t[v[3]] if v[3] in ref_t else float("nan")
        after = f"{r['traced_peak_result'] / 2**20:12.2f}" if "traced_peak_result" in r else ""
        print(f"{v[0]:{w}s} {r['traced_peak'] / 2**20:14.2f} {ratio:8.3f} {after}")
    print(f"\n(total {total:.0f} s)")


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "--child":
        spec = json.loads(sys.argv[2])
        result = _long_child(spec) if spec.get("kind") == "long" else _child(spec)
        sys.stdout.write(MARK + json.dumps(result) + "\n")
        sys.stdout.flush()
    else:
        main()
