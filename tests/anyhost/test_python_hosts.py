"""Plain fmpy scripts with our FMUs end like any Python program: no exit trick, exit status 0.

Before the project had its own FMI binary, pythonfmu 0.7.0's library released its
interpreter guard twice at process exit and corrupted the heap, and the CLI, the
examples and the test session left through ``os._exit``. Each script here runs in a
child interpreter and exits normally; a crash in the teardown shows as a non-zero
exit status (134 for SIGABRT, -11 for SIGSEGV).
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.fmu

SCRIPT = r"""
import sys
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave

cycles, steps = int(sys.argv[1]), int(sys.argv[2])
folders = sys.argv[3:]
mds = [read_model_description(f + "/modelDescription.xml", validate=False) for f in folders]
for cycle in range(cycles):
    fmus = []
    for folder, md in zip(folders, mds):
        f = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=md.coSimulation.modelIdentifier)
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        fmus.append(f)
    for k in range(steps):
        for f in fmus:
            f.doStep(k * 5e-4, 5e-4)
    for f in fmus:
        f.terminate()
        f.freeInstance()   # also unloads the library (dlclose)
print("done", cycles, steps, flush=True)
"""


def _run(host_fmus, tmp_path: Path, cycles: int, steps: int, timeout: float):
    script = tmp_path / "plain_fmpy.py"
    script.write_text(SCRIPT)
    folders = [str(host_fmus[c].directory) for c in ("plant", "controller", "excitation")]
    return subprocess.run([sys.executable, str(script), str(cycles), str(steps), *folders], capture_output=True,
                          text=True, timeout=timeout)


def test_100_cycles_of_the_three_fmus_in_a_plain_fmpy_script(host_fmus, tmp_path):
    """Instantiate the three FMUs together, 20000 steps, free (and unload): 100 times, then exit."""
    done = _run(host_fmus, tmp_path, 100, 20000, timeout=1800)
    assert done.returncode == 0 and "done 100 20000" in done.stdout, (done.returncode, done.stderr[-3000:])


@pytest.mark.parametrize("run", range(10), ids=lambda k: f"run{k}")
def test_short_plain_fmpy_scripts_exit_cleanly(host_fmus, tmp_path, run):
    """Ten short processes (one cycle, 200 steps each): every one exits with status 0."""
    done = _run(host_fmus, tmp_path, 1, 200, timeout=300)
    assert done.returncode == 0 and "done 1 200" in done.stdout, (done.returncode, done.stderr[-3000:])
