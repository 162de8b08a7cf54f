"""Run every benchmark in sequence and print their tables: ``python benchmarks/run_all.py [--quick]``.

1. ``bench_fmus.py``   - cost of one doStep of each FMU against an empty pythonfmu FMU;
2. ``bench_master.py`` - our master against a naive FMPy loop, ``fmpy.ssp``, libcosimpy and
   ecospy, on two trivial FMUs and on the default system;
3. ``bench_memory.py`` - peak memory of long runs of the default system with each recorder;
4. ``bench_anyhost.py`` - each FMU's calls from a C host and from fmpy, with the project's FMI
   binary and pythonfmu's, and how often a plain fmpy script crashes at exit with each.
5. ``bench_native.py`` - the native (C) FMUs against the Python ones: one doStep, and the system (ours, ecos, libcosim).
6. ``bench_kernel.py`` - the compiled stepping kernel against the Python loop and ecospy on one CPU, with the C floor.
7. ``bench_nested.py`` - the default system nested two levels deep against it written flat.

Each runs in its own process (with this interpreter). ``--quick`` uses fewer steps and
repetitions (about 1.5 min in all instead of 8-12 min on 2 vCPUs). The optional
tools (libcosimpy, ecospy) are used when installed: ``pip install -r benchmarks/requirements.txt``.
"""
from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import sys
import time
from importlib import metadata
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent

QUICK = {
    "bench_fmus.py": ["--steps", "4000", "--repeat", "2"],
    "bench_master.py": ["--quick"],
    "bench_memory.py": ["--quick"],
    "bench_anyhost.py": ["--quick"],
    "bench_native.py": ["--quick"],
    "bench_kernel.py": ["--quick"],
    "bench_nested.py": ["--steps", "4000", "--repeat", "2"],
}


def versions() -> str:
    out = []
    for dist in ("fmpy", "pythonfmu", "numpy", "h5py", "libcosimpy", "ecospy"):
        try:
            out.append(f"{dist} {metadata.version(dist)}")
        except metadata.PackageNotFoundError:
            out.append(f"{dist} (not installed)")
    return ", ".join(out)


def cpu_ticks():
    """(total, steal) jiffies of all CPUs from /proc/stat (None off Linux)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        return sum(v[:8]), v[7]
    except (OSError, IndexError, ValueError):
        return None


def steal_note(t0, t1) -> str:
    """Share of CPU time the hypervisor gave to other guests while a benchmark ran."""
    if t0 is None or t1 is None or t1[0] <= t0[0]:
        return ""
    return f", CPU steal {100 * (t1[1] - t0[1]) / (t1[0] - t0[0]):.0f}%"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repetitions")
    ap.add_argument("--only", nargs="+", choices=sorted(QUICK), help="run only these benchmarks")
    args = ap.parse_args(argv)
    print(f"stewart-cosim benchmarks, {datetime.datetime.now().isoformat(timespec='seconds')}"
          f"{' (quick)' if args.quick else ''}")
    load = os.getloadavg() if hasattr(os, "getloadavg") else ("?",)
    print(f"Python {platform.python_version()} on {platform.machine()}, {os.cpu_count()} CPUs, "
          f"load average {load[0]:.2f} (other jobs slow the numbers down; ratios within one run hold better; "
          "'CPU steal' below is the share of CPU time a hypervisor gave to other guests)")
    print(versions())
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    failed = []
    t_all = time.perf_counter()
    for script in (args.only or list(QUICK)):
        cmd = [sys.executable, str(HERE / script)] + (QUICK[script] if args.quick else [])
        print("\n" + "=" * 100)
        print("$ " + " ".join(["python", f"benchmarks/{script}"] + cmd[2:]), flush=True)
        t0, ticks0 = time.perf_counter(), cpu_ticks()
        rc = subprocess.call(cmd, env=env, cwd=ROOT)
        print(f"[{script}: {time.perf_counter() - t0:.0f} s{steal_note(ticks0, cpu_ticks())}"
              f"{'' if rc == 0 else f', exit code {rc}'}]", flush=True)
        if rc != 0:
            failed.append(script)
    print(f"\nall benchmarks: {time.perf_counter() - t_all:.0f} s" + (f"; FAILED: {', '.join(failed)}" if failed else ""))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
