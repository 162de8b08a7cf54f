"""What the CSV recorder costs per step of the default system, measured side by side in one run.

The default system (plant + LADRC + excitation, 2 kHz; the compiled stepping kernel
when a C compiler is found) is run for ``--steps`` steps with:

1. no file recorder (what ``stewart-cosim run --no-csv`` steps);
2. the CSV recorder of every output (91 columns, what ``run`` writes by default),
   values formatted in C (``cosim/master/kernel/csv_text.c``);
3. the same, values formatted in Python with ``repr`` (the recorder before the C
   formatter, and what it falls back to without a C compiler);
4. the CSV recorder in durable mode (every row handed to the OS when its step completes).

Only the stepping is timed (``Simulation.advance``, which ends with the recorders'
flush); every variant is run ``--repeat`` times, interleaved, and the fastest run
counts (wall and CPU time apart). The ratio is each variant's us/step over the
no-recorder run's. Then the
formatter alone: the rows of the last C run formatted by both, us per row and ns per
value, and a check that both files read back to the same doubles.

Run: ``python benchmarks/bench_csv.py [--steps 8000] [--repeat 5] [--quick]``.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
if str(ROOT) not in sys.path:  # run from a checkout without installing
    sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from cosim import CSVRecorder, Simulation  # noqa: E402
from cosim.master.csv_text import BlockFormatter, csv_text_available  # noqa: E402


class PythonCSVRecorder(CSVRecorder):
    """The CSV recorder with its values formatted by Python's ``repr``."""

    _use_c = False


def run(ssp: Path, steps: int, recorder) -> tuple:
    """(wall, CPU) seconds per step of the stepping."""
    sim = Simulation(ssp, recorders=[recorder] if recorder is not None else [], record=False)
    try:
        sim.initialize()
        t0, c0 = time.perf_counter(), time.process_time()
        sim.advance(steps)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
    finally:
        sim.close()
    return dt / steps, dc / steps


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="4000 steps, 3 repetitions")
    args = ap.parse_args(argv)
    steps, repeat = (4000, 3) if args.quick else (args.steps, args.repeat)

    from stewart_cosim.system import default_ssp

    with tempfile.TemporaryDirectory(prefix="bench_csv_") as tmp:
        work = Path(tmp)
        print("building and packing the default system ...", flush=True)
        ssp = default_ssp(work / "build")
        variants = {
            "no file recorder (--no-csv)": lambda: None,
            "CSV, values formatted in C": lambda: CSVRecorder(work / "c.csv"),
            "CSV, values formatted by repr (before)": lambda: PythonCSVRecorder(work / "py.csv"),
            "CSV, durable, formatted in C": lambda: CSVRecorder(work / "durable.csv", durable=True),
        }
        best = {name: [float("inf"), float("inf")] for name in variants}
        for _ in range(repeat):
            for name, make in variants.items():
                wall, cpu = run(ssp, steps, make())
                best[name] = [min(best[name][0], wall), min(best[name][1], cpu)]
        base, base_cpu = best["no file recorder (--no-csv)"]
        c_csv = np.loadtxt(work / "c.csv", delimiter=",", skiprows=1)
        py_csv = np.loadtxt(work / "py.csv", delimiter=",", skiprows=1)
        print()
        print(f"DEFAULT SYSTEM, {steps} steps of 0.5 ms, {c_csv.shape[1]} CSV columns; best of {repeat}, interleaved. "
              f"C formatter available: {csv_text_available()}")
        print("us/step: wall time of the stepping (fastest run); CPU: process CPU time per step (lowest run; the "
              "steadier on a busy machine); x no CSV: over the run without a file recorder")
        print(f"{'variant':<42} {'us/step':>9} {'x no CSV':>9} {'CPU us':>8} {'x no CSV':>9}")
        for name, (t, c) in best.items():
            print(f"{name:<42} {1e6 * t:9.1f} {t / base:9.2f} {1e6 * c:8.1f} {c / base_cpu:9.2f}")
        same = c_csv.shape == py_csv.shape and bool(np.all(c_csv.view(np.uint64) == py_csv.view(np.uint64)))
        print(f"the C and the repr files read back to the same doubles: {same}")

        block = np.ascontiguousarray(c_csv)
        print()
        print(f"formatter alone, {block.shape[0]} rows x {block.shape[1]} columns of that run, best of {repeat}:")
        timing = {}
        for label, use_c in (("C", None), ("repr", False)):
            fmt = BlockFormatter(block.shape[1], use_c=use_c)
            t = min(_timed(fmt, block) for _ in range(repeat))
            timing[label] = t
            print(f"  {label:<5} {1e6 * t / block.shape[0]:8.2f} us/row  {1e9 * t / block.size:7.1f} ns/value")
        print(f"  repr / C: {timing['repr'] / timing['C']:.1f}")


def _timed(fmt, block) -> float:
    t0 = time.perf_counter()
    fmt(block)
    return time.perf_counter() - t0


if __name__ == "__main__":
    main()
