"""Every FMU the build writes runs under ``fmpy.simulate_fmu(fmu)`` with default arguments.

A newcomer's first call. fmpy takes the DefaultExperiment's stop time (else 1 s), its
step as the output interval, and doubles the interval until a run has at most 1000
points: for our FMUs (step 0.5 ms, stop 1 s) communication steps of 1 ms. Each FMU
therefore states start, stop and step, and the controllers take any step that is a whole
multiple of their sample period (here two samples per step). Before, fmpy retried the
controllers' refused steps without end (until the kernel killed it at 23 GB).

Each run is a child process with a time limit (120 s) and an address-space limit (4 GB),
so a regression fails here instead of hanging the suite.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.fmu

PYTHON_FMUS = ("StewartPlatform", "LADRC", "BaseExcitation")
SCRIPT = textwrap.dedent("""
    import resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
    import fmpy
    r = fmpy.simulate_fmu(sys.argv[1])
    print(len(r), repr(float(r["time"][-1])))
""")


@pytest.fixture(scope="module")
def every_fmu(build, tmp_path_factory):
    from stewart_cosim.native_fmus import NATIVE_SOURCES, build_native_fmu

    native = tmp_path_factory.mktemp("native_defaults")
    out = {name: build(name) for name in PYTHON_FMUS}
    out.update({name: build_native_fmu(name, native) for name in NATIVE_SOURCES})
    return out


@pytest.mark.parametrize("name", list(PYTHON_FMUS) + ["StewartPlatformNative", "LADRCNative", "LADRCVendor",
                                                      "BaseExcitationNative", "StewartPlatformNativeME",
                                                      "StewartPlatformNative3", "LADRCNative3"])
def test_simulate_fmu_with_default_arguments_finishes(every_fmu, name):
    from fmpy import read_model_description

    fmu = every_fmu[name]
    de = read_model_description(str(fmu), validate=False).defaultExperiment
    assert de is not None and float(de.startTime) == 0.0 and float(de.stopTime) == 1.0
    assert float(de.stepSize) == 5e-4
    proc = subprocess.run([sys.executable, "-c", SCRIPT, str(fmu)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows, t_end = proc.stdout.split()
    assert int(rows) == 1001 and float(t_end) == 1.0, proc.stdout
