"""Build the FMI 3.0 model-exchange FMU with an array state (``decay3.c``: der(x) = A x + b u with x of
dimension n = 3) with :mod:`cosim.fmi.compile`; its model description is written here by hand
(``MODEL_DESCRIPTION``), and the defaults of its parameters are ``X0``, ``A`` and ``B`` (the C's)."""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from cosim.fmi.compile import compile_shared, fmi_headers

HERE = Path(__file__).resolve().parent
IDENT = "Decay3"
TOKEN = "{0c5d2a8e-7f41-4b6a-9d3e-decay3arraystate}"

#: the parameters' defaults, as in decay3.c: a decay on the diagonal plus a rotation generator (A + A^T is diagonal)
A = np.array([[-0.3, -2.0, -0.8],
              [2.0, -0.6, -0.6],
              [0.8, 0.6, -1.0]])
B = np.array([1.0, 0.5, -0.25])
X0 = np.array([1.0, 0.0, -0.5])


def _start(values) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(values))


MODEL_DESCRIPTION = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{IDENT}" instantiationToken="{TOKEN}"
    description="a linear system with an array state: der(x) = A x + b u" generationTool="stewart-cosim tests"
    variableNamingConvention="structured">
  <ModelExchange modelIdentifier="{IDENT}"/>
  <UnitDefinitions>
    <Unit name="s"><BaseUnit s="1"/></Unit>
    <Unit name="1/s"><BaseUnit s="-1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"
        description="simulation time"/>
    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="3"
        description="number of states"/>
    <Float64 name="x" valueReference="2" causality="output" variability="continuous" initial="calculated"
        description="the state">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="der(x)" valueReference="3" causality="local" variability="continuous" initial="calculated"
        derivative="2" unit="1/s" description="der(x)">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="x0" valueReference="4" causality="parameter" variability="fixed" start="{_start(X0)}"
        description="the initial state">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="A" valueReference="5" causality="parameter" variability="fixed" start="{_start(A)}" unit="1/s"
        description="the system matrix (row-major)">
      <Dimension start="3"/>
      <Dimension start="3"/>
    </Float64>
    <Float64 name="b" valueReference="6" causality="parameter" variability="fixed" start="{_start(B)}" unit="1/s"
        description="the input vector">
      <Dimension valueReference="1"/>
    </Float64>
    <Float64 name="u" valueReference="7" causality="input" variability="continuous" start="0.0"
        description="the input"/>
    <Float64 name="y" valueReference="8" causality="output" variability="continuous" initial="calculated"
        description="x[1] + x[2] + x[3]"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="2" dependencies=""/>
    <Output valueReference="8" dependencies="2"/>
    <ContinuousStateDerivative valueReference="3" dependencies="2 7"/>
    <InitialUnknown valueReference="2" dependencies="4"/>
    <InitialUnknown valueReference="3" dependencies="4 5 6 7"/>
    <InitialUnknown valueReference="8" dependencies="4"/>
  </ModelStructure>
</fmiModelDescription>
"""


def build_decay3(out_dir: Path, model_description: str = MODEL_DESCRIPTION) -> Path:
    """``out_dir/Decay3.fmu`` (FMI 3.0, model exchange), or with another model description (``Decay3_<hash>.fmu``)."""
    import hashlib

    from fmpy import platform_tuple

    out_dir = Path(out_dir)
    work = out_dir / "decay3"
    work.mkdir(parents=True, exist_ok=True)
    lib = compile_shared([HERE / "decay3.c"], work / "lib", IDENT, include_dirs=[fmi_headers("3")],
                         defines={"DECAY_TOKEN": f'"{TOKEN}"'})
    tag = "" if model_description == MODEL_DESCRIPTION else \
        "_" + hashlib.sha1(model_description.encode()).hexdigest()[:8]
    fmu = out_dir / f"{IDENT}{tag}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", model_description)
        z.write(lib, f"binaries/{platform_tuple}/{IDENT}.so")
    return fmu
