"""Build StopMidStep (``stop_midstep.c``), the FMU that ends the simulation inside a step at
``t_end`` and reports it as fmi2LastSuccessfulTime, with :mod:`cosim.fmi.compile`."""
from __future__ import annotations

import re
import zipfile
from pathlib import Path

from cosim.fmi.check import platform_dir
from cosim.fmi.compile import compile_shared, fmi_headers

HERE = Path(__file__).resolve().parent
SOURCE = HERE / "stop_midstep.c"
IDENT = "StopMidStep"

MODEL_DESCRIPTION = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="StopMidStep" guid="{guid}"
    description="Ends the simulation inside the step that passes t_end (fmi2Discard, fmi2Terminated, fmi2LastSuccessfulTime)"
    generationTool="stewart-cosim tests" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="StopMidStep" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="0.1" stepSize="0.01"/>
  <ModelVariables>
    <ScalarVariable name="y" valueReference="0" causality="output" variability="continuous" initial="exact"
        description="the FMU's own time [s]"><Real start="0" unit="s"/></ScalarVariable>
    <ScalarVariable name="t_end" valueReference="1" causality="parameter" variability="fixed"
        description="where the model ends [s]"><Real start="0.055" unit="s"/></ScalarVariable>
    <ScalarVariable name="report" valueReference="2" causality="parameter" variability="fixed"
        description="fmi2LastSuccessfulTime after the end: 0 t_end, 1 the step's start, 2 no answer"><Integer start="0"/></ScalarVariable>
    <ScalarVariable name="steps" valueReference="3" causality="output" variability="discrete" initial="exact"
        description="completed steps"><Integer start="0"/></ScalarVariable>
  </ModelVariables>
  <ModelStructure>
    <Outputs>
      <Unknown index="1" dependencies=""/>
      <Unknown index="4" dependencies=""/>
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


def build_stop_fmu(out_dir: Path) -> Path:
    """``out_dir/StopMidStep.fmu``, compiled for this machine."""
    out_dir = Path(out_dir)
    guid = re.search(r'#define STOP_GUID "([^"]+)"', SOURCE.read_text()).group(1)
    lib = compile_shared([SOURCE], out_dir / "stop_lib", IDENT, include_dirs=[fmi_headers("2")])
    fmu = out_dir / f"{IDENT}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", MODEL_DESCRIPTION.format(guid=guid))
        z.write(lib, f"binaries/{platform_dir()}/{IDENT}{Path(lib).suffix}")
    return fmu
