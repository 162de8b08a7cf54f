"""No hidden threads: a stepping process runs on one CPU.

The slaves' set-up (the plant's linearization, matrix exponential and equilibrium
solve) used to run on OpenBLAS's thread pools, whose worker threads then spin for
about 0.1 s waiting for more work: a second CPU busy well into the stepping that
followed (CPU time 1.26x wall time over 20000 steps of the default system). The
slaves now do their set-up with one BLAS thread (``stewart_slavekit._one_blas_thread``).

The check runs in a fresh process (thread pools are per process) and reads every
thread's CPU time from ``/proc/self/task/*/stat`` before and after the steps: only the
thread that steps may have used CPU.
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

pytestmark = [pytest.mark.fmu,
              pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/self/task")]

SCRIPT = textwrap.dedent("""
    import json, os, sys, threading, time
    from cosim import Simulation

    def ticks():
        out = {}
        for tid in os.listdir("/proc/self/task"):
            try:
                with open(f"/proc/self/task/{tid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except FileNotFoundError:  # the thread ended meanwhile
                continue
            out[int(tid)] = int(fields[11]) + int(fields[12])  # utime + stime, clock ticks
        return out

    runs = []
    for run in range(2):  # the first run in the process also loads the FMUs' libraries
        sim = Simulation(sys.argv[1], record=False, scheme=sys.argv[2])
        sim.initialize()
        before, c0, w0 = ticks(), time.process_time(), time.perf_counter()
        sim.advance(int(sys.argv[3]))
        after, c1, w1 = ticks(), time.process_time(), time.perf_counter()
        sim.close()
        main = threading.get_native_id()
        runs.append({"threads": len(after), "main": main,
                     "others": {str(t): after[t] - before.get(t, 0) for t in after if t != main},
                     "cpu": c1 - c0, "wall": w1 - w0, "hz": os.sysconf("SC_CLK_TCK")})
    print(json.dumps(runs))
""")


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_only_the_stepping_thread_uses_cpu(default_system, tmp_path, scheme):
    script = tmp_path / "threads.py"
    script.write_text(SCRIPT)
    proc = subprocess.run([sys.executable, str(script), str(default_system.ssp), scheme, "4000"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    for run, r in enumerate(json.loads(proc.stdout.strip().splitlines()[-1]), 1):
        # one tick (1/hz s) of rounding per thread; a spinning pool thread shows 5-10 ticks
        busy = {t: n for t, n in r["others"].items() if n > 1}
        assert not busy, (f"run {run}: threads other than the stepping one used CPU during {scheme} stepping "
                          f"(clock ticks of 1/{r['hz']} s): {busy}; all threads: {r['threads']}")
        assert r["cpu"] <= r["wall"] + 2.0 / r["hz"], r
