"""Ten simulated minutes at 2 kHz (1.2 million steps) of the default system: memory flat, file complete.

``cosim.Simulation`` with ``record=False`` and a streaming HDF5 recorder of all 90
outputs, in a fresh process (``benchmarks/bench_memory.py``'s long-run child, so that
the peak resident set size, ``VmHWM``, is this run's alone). Read after every simulated
minute: from minute 1 to minute 10 neither the peak nor the current resident set may
grow by more than a few MiB, and the file must hold every row, the last at exactly
t = 600.0 s (time is an integer step count in the master, never a sum).

Measured on the project's VM (2 vCPUs, other jobs running), twice: 66 s of stepping,
peak RSS 97.8 MiB at 1 min and 100.4 MiB at 10 min (+2.66 MiB, one rise between
minutes 8 and 9; the current RSS stayed at 97.7 MiB); and in this test 31 s, peak and
RSS 96.9 MiB from minute 1 to 10 (+0.00 MiB). Both wrote an 833 MiB file of 1,200,001
rows x 91 columns. With the CSV recorder (``--recorder csv``): 113 s, peak 99.3 ->
100.0 MiB (the current RSS 80.0 -> 87.0 MiB, below the first minute's peak: see
benchmarks/README.md).
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.fmu]
ROOT = Path(__file__).resolve().parents[2]
MINUTES = 10
STEPS = MINUTES * 60 * 2000
#: allowed growth of the peak and of the current resident set from minute 1 to the end [MiB]
PEAK_BOUND_MIB = 4.0
RSS_BOUND_MIB = 4.0


def bench_memory():
    spec = importlib.util.spec_from_file_location("bench_memory", ROOT / "benchmarks" / "bench_memory.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_ten_minutes_at_2khz_flat_memory_and_a_complete_file(default_ssp, tmp_path):
    pytest.importorskip("h5py")
    bm = bench_memory()
    r = bm.long_run(default_ssp, MINUTES, "hdf5", tmp_path)
    assert "error" not in r, r.get("error")
    bm.print_long(r, MINUTES)
    samples = {round(s["time"]): s for s in r["samples"]}
    assert sorted(samples) == [60 * m for m in range(MINUTES + 1)], sorted(samples)
    first, last = samples[60], samples[600]
    assert last["steps"] == STEPS
    peak_growth = (last["hwm"] - first["hwm"]) / 1024
    rss_growth = (last["rss"] - first["rss"]) / 1024
    assert peak_growth < PEAK_BOUND_MIB, f"peak RSS grew {peak_growth:.2f} MiB from 1 to {MINUTES} min: {r['samples']}"
    assert rss_growth < RSS_BOUND_MIB, f"RSS grew {rss_growth:.2f} MiB from 1 to {MINUTES} min: {r['samples']}"
    assert r["rows"] == STEPS + 1 == r["rows_written"], (r["rows"], r["rows_written"])
    assert r["columns"] == 91  # time + the 90 outputs of the three FMUs
    assert r["last_time"] == 600.0
