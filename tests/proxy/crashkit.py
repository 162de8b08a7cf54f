"""Build CrashTest (``fmus/testing/crash_fmu.c``), the FMU that segfaults, exits or hangs on request.

:func:`build_crash_fmu` compiles it with :mod:`cosim.fmi.compile` (cached) and packs it with
the model description below into ``CrashTest.fmu``. Its variables are those of the C
file's header comment; ``crash_mode`` 1 segfaults, 2 calls ``exit(3)``, 3 hangs, 4
aborts, 5 asks to end the simulation, in the first step that starts at or after
``crash_time``. Its default experiment states a tolerance (1e-7), which it reports.
"""
from __future__ import annotations

import re
import sys
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CRASH_SOURCE = REPO / "fmus" / "testing" / "crash_fmu.c"
MODES = {"none": 0, "segfault": 1, "exit": 2, "hang": 3, "abort": 4, "stop": 5}

#: the test system of conftest.py
STEP = 1e-3
CRASH_TIME = 0.05  #: on the grid: k = 50
STOP_TIME = 0.1

MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="CrashTest" guid="{guid}"
    description="Passes u to y (y after a step = u set before it) and crashes on request (tests of out-of-process components)"
    generationTool="stewart-cosim tests" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="CrashTest" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment tolerance="1e-07"/>
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="1" causality="output" variability="continuous" initial="calculated">
      <Real/></ScalarVariable>
    <ScalarVariable name="crash_time" valueReference="2" causality="parameter" variability="fixed"
        description="start of the step that misbehaves [s]"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="crash_mode" valueReference="3" causality="parameter" variability="fixed"
        description="0 none, 1 segfault, 2 exit(3), 3 hang, 4 abort, 5 ask to end the simulation"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="4" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/></ScalarVariable>
    <ScalarVariable name="tolerance" valueReference="5" causality="output" variability="discrete" initial="calculated"
        description="the tolerance fmi2SetupExperiment was given, -1 if none"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="2" dependencies=""/>
      <Unknown index="5" dependencies=""/>
      <Unknown index="6" dependencies=""/>
    </Outputs>
    <InitialUnknowns>
      <Unknown index="2" dependencies="1"/>
      <Unknown index="6" dependencies=""/>
    </InitialUnknowns>
  </ModelStructure>
</fmiModelDescription>
"""


def build_crash_fmu(work: Path) -> Path:
    """``work/CrashTest.fmu``, compiled for this machine."""
    from stewart_cosim.build import _platform_dir
    from cosim.fmi.compile import compile_shared, fmi_headers

    guid = re.search(r'#define CRASH_GUID "([^"]+)"', CRASH_SOURCE.read_text()).group(1)
    lib = compile_shared([CRASH_SOURCE], work / "lib", "CrashTest", include_dirs=[fmi_headers("2")])
    fmu = work / "CrashTest.fmu"
    ext = ".dylib" if sys.platform == "darwin" else ".so"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", MODEL_DESCRIPTION.format(guid=guid))
        z.write(lib, f"binaries/{_platform_dir()}/CrashTest{ext}")
        z.write(CRASH_SOURCE, "sources/crash_fmu.c")
    return fmu


def crash(mode: str, time: float = CRASH_TIME) -> dict:
    return {"vendor.crash_mode": MODES[mode], "vendor.crash_time": time}


def child_processes() -> list:
    """Command lines of this process's children (Linux: /proc)."""
    out = []
    for task in Path("/proc/self/task").glob("*"):
        try:
            pids = (task / "children").read_text().split()
        except OSError:
            continue
        for pid in pids:
            try:
                out.append(Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode())
            except OSError:
                pass
    return out
