"""Instantiate / initialize / free cycles of every FMU in one fmpy process: memory stays flat.

Each cycle is what a host that runs many short simulations does: ``FMU2Slave`` on the
one extracted folder (fmpy loads the binary), ``fmi2Instantiate``,
``fmi2SetupExperiment``, enter and exit initialization mode, one ``fmi2DoStep``,
``fmi2Terminate``, ``fmi2FreeInstance`` (fmpy then unloads the binary). The resident
set size is read after cycle ``first`` (:data:`WARM_UP`) and after the last cycle; a leak of a few
kilobytes per cycle (an instance, a Python slave, a log queue, a ``sys.path`` entry)
would show as megabytes over the cycles between them.

Measured on the project's VM (2 vCPUs), 1000 cycles, growth from cycle 100 to 1000,
each FMU in a fresh process / all five in one pytest process (``-m slow``):
StewartPlatform 0.48 / 0.80 MiB (68 / 45 ms per cycle: its initialization linearizes
the plant), LADRC 0.01 / 0.00 MiB (6.7 / 4.7 ms), BaseExcitation 0.60 / 0.00 MiB
(5.2 / 1.9 ms), StewartPlatformNative 0.67 / 0.00 MiB (3.1 / 1.1 ms), LADRCNative
0.71 / 0.00 MiB (1.5 / 1.1 ms); the 1000 cycles of the five took 54 s in pytest, 85 s
on a busier machine, so they are ``slow``. The same cycles with the binary
kept loaded (``fmi2FreeInstance`` without unloading) grow 0.0 MiB for the native FMUs
over 3000 cycles, and tracemalloc sees no growth of the Python heap for the Python
ones: the growth above is fmpy's and the allocator's, and it levels off.
"""
from __future__ import annotations

import gc
import time
import zipfile

import pytest

pytestmark = pytest.mark.fmu

PYTHON_FMUS = ["StewartPlatform", "LADRC", "BaseExcitation"]
NATIVE_FMUS = ["StewartPlatformNative", "LADRCNative"]
#: allowed growth of the resident set between the two samples [MiB]
BOUND_MIB = 2.0
#: cycles before the first sample: the C heap settles within them. In a process that has loaded
#: more (python-control, matplotlib: the test session after tests/unit) LADRC's RSS rose 2.3 MiB
#: from cycle 100 to 200 and then not at all up to cycle 1500 (149.3, 151.6, then 151.7 MiB at
#: every hundred), with no Python object more after cycle 100 and 2.3 MiB of it returned by
#: malloc_trim: the allocator's arenas filling, not a leak; sampled from cycle 100 it failed
#: the bound in that session (+4.0 MiB)
WARM_UP = 200
H = 5e-4


def rss_mib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError("no VmRSS in /proc/self/status")


@pytest.fixture(scope="module")
def extracted(build, tmp_path_factory):
    """``name -> (model description, extracted folder)`` for the five FMUs, built for this session."""
    from fmpy import read_model_description

    from cosim.fmi import compile as N
    from stewart_cosim.native_fmus import build_native_fmu

    out = {}
    root = tmp_path_factory.mktemp("cycles")
    fmus = {name: build(name) for name in PYTHON_FMUS}
    try:
        N.find_compiler()
        native_dir = tmp_path_factory.mktemp("cycles_native")
        fmus.update({name: build_native_fmu(name, native_dir) for name in NATIVE_FMUS})
    except N.CompilerNotFound:
        pass  # the native FMUs' tests skip
    for name, fmu in fmus.items():
        folder = root / name
        with zipfile.ZipFile(fmu) as z:
            z.extractall(folder)
        out[name] = (read_model_description(str(folder / "modelDescription.xml"), validate=False), folder)
    return out


def cycles(md, folder, n: int, first: int):
    """Run ``n`` cycles; returns (RSS after cycle ``first``, RSS after cycle ``n``, seconds per cycle)."""
    from fmpy.fmi2 import FMU2Slave

    samples = {}
    t0 = time.perf_counter()
    for i in range(1, n + 1):
        f = FMU2Slave(guid=md.guid, unzipDirectory=str(folder), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=f"cycle{i}")
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        f.doStep(currentCommunicationPoint=0.0, communicationStepSize=H)
        f.terminate()
        f.freeInstance()
        if i % 20 == 0 or i in (first, n):
            # a host that runs many simulations collects its garbage now and then; without it the
            # reference cycles of 200 instances pile up between two samples and their high-water
            # mark stays in the RSS (measured: +2.0 MiB for LADRC from cycle 200 to 400 in the
            # test session, flat at 178.9 MiB from cycle 100 to 1500 with a collection every 100)
            gc.collect()
        if i in (first, n):
            samples[i] = rss_mib()
    return samples[first], samples[n], (time.perf_counter() - t0) / n


def check(extracted, name, n, first):
    if name not in extracted:
        pytest.skip(f"{name} is compiled on this machine and there is no C compiler")
    md, folder = extracted[name]
    a, b, per_cycle = cycles(md, folder, n, first)
    print(f"{name}: RSS {a:.2f} MiB after cycle {first}, {b:.2f} MiB after cycle {n} "
          f"(+{b - a:.2f} MiB), {per_cycle * 1e3:.1f} ms/cycle")
    assert b - a < BOUND_MIB, (f"{name}: the resident set grew {b - a:.2f} MiB from cycle {first} to cycle {n} "
                               f"({a:.2f} -> {b:.2f} MiB): something is kept per instance")


@pytest.mark.parametrize("name", ["LADRC", "BaseExcitation"] + NATIVE_FMUS)
def test_400_cycles(extracted, name):
    """The default suite's short run (about 7 s for the four): the plant's cycles are slow, see below."""
    check(extracted, name, 400, WARM_UP)


@pytest.mark.slow
@pytest.mark.parametrize("name", PYTHON_FMUS + NATIVE_FMUS)
def test_1000_cycles(extracted, name):
    """1000 cycles of each FMU (54 to 85 s for the five, most of it the plant's)."""
    check(extracted, name, 1000, WARM_UP)
