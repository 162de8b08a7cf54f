"""Build the FMI 3.0 co-simulation test FMU of scalar types (``types3.c``: ``T.y = gain * T.u + T.offset``
for Int64, UInt32, UInt64, Int8, UInt8, Int16, UInt16 and Float32, arrays of Int64, UInt32 and UInt64,
and a Binary input, output and parameter) with :mod:`cosim.fmi.compile`; its model description is
written here by hand (``MODEL_DESCRIPTION``)."""
from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path

from cosim.fmi.compile import compile_shared, fmi_headers

HERE = Path(__file__).resolve().parent
IDENT = "Types3"
TOKEN = "{0c5e3a52-8d0e-4f7a-b1c4-types3types3}"

MODEL_DESCRIPTION = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{IDENT}" instantiationToken="{TOKEN}"
    description="T.y = gain * T.u + T.offset for FMI 3.0's integer types and Float32; a Binary passed reversed"
    generationTool="stewart-cosim tests" variableNamingConvention="structured">
  <CoSimulation modelIdentifier="{IDENT}" canHandleVariableCommunicationStepSize="true"/>
  <DefaultExperiment startTime="0" stopTime="1" stepSize="0.25"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>
    <Int64 name="int64.u" valueReference="1" causality="input" variability="discrete" start="0"/>
    <Int64 name="int64.offset" valueReference="2" causality="parameter" variability="fixed" start="0"/>
    <Int64 name="int64.y" valueReference="3" causality="output" variability="discrete"/>
    <UInt32 name="uint32.u" valueReference="4" causality="input" variability="discrete" start="0"/>
    <UInt32 name="uint32.offset" valueReference="5" causality="parameter" variability="fixed" start="0"/>
    <UInt32 name="uint32.y" valueReference="6" causality="output" variability="discrete"/>
    <UInt64 name="uint64.u" valueReference="7" causality="input" variability="discrete" start="0"/>
    <UInt64 name="uint64.offset" valueReference="8" causality="parameter" variability="fixed" start="0"/>
    <UInt64 name="uint64.y" valueReference="9" causality="output" variability="discrete"/>
    <Int8 name="int8.u" valueReference="10" causality="input" variability="discrete" start="0"/>
    <Int8 name="int8.offset" valueReference="11" causality="parameter" variability="fixed" start="0"/>
    <Int8 name="int8.y" valueReference="12" causality="output" variability="discrete"/>
    <UInt8 name="uint8.u" valueReference="13" causality="input" variability="discrete" start="0"/>
    <UInt8 name="uint8.offset" valueReference="14" causality="parameter" variability="fixed" start="0"/>
    <UInt8 name="uint8.y" valueReference="15" causality="output" variability="discrete"/>
    <Int16 name="int16.u" valueReference="16" causality="input" variability="discrete" start="0"/>
    <Int16 name="int16.offset" valueReference="17" causality="parameter" variability="fixed" start="0"/>
    <Int16 name="int16.y" valueReference="18" causality="output" variability="discrete"/>
    <UInt16 name="uint16.u" valueReference="19" causality="input" variability="discrete" start="0"/>
    <UInt16 name="uint16.offset" valueReference="20" causality="parameter" variability="fixed" start="0"/>
    <UInt16 name="uint16.y" valueReference="21" causality="output" variability="discrete"/>
    <Float32 name="float32.u" valueReference="22" causality="input" variability="continuous" start="0"/>
    <Float32 name="float32.offset" valueReference="23" causality="parameter" variability="fixed" start="0"/>
    <Float32 name="float32.y" valueReference="24" causality="output" variability="continuous"/>
    <Int32 name="gain" valueReference="25" causality="parameter" variability="fixed" start="1"
        description="multiplies every input (drives an output beyond a 32-bit Integer)"/>
    <Binary name="binary.u" valueReference="26" causality="input" variability="discrete">
      <Start value="0102"/>
    </Binary>
    <Binary name="binary.y" valueReference="27" causality="output" variability="discrete"
        description="binary.u, its bytes reversed"/>
    <Binary name="binary.blob" valueReference="28" causality="parameter" variability="fixed">
      <Start value="00ff"/>
    </Binary>
    <Int64 name="int64.uv" valueReference="29" causality="input" variability="discrete" start="0 0">
      <Dimension start="2"/>
    </Int64>
    <Int64 name="int64.yv" valueReference="30" causality="output" variability="discrete">
      <Dimension start="2"/>
    </Int64>
    <UInt32 name="uint32.uv" valueReference="31" causality="input" variability="discrete" start="0 0">
      <Dimension start="2"/>
    </UInt32>
    <UInt32 name="uint32.yv" valueReference="32" causality="output" variability="discrete">
      <Dimension start="2"/>
    </UInt32>
    <UInt64 name="uint64.uv" valueReference="33" causality="input" variability="discrete" start="0 0">
      <Dimension start="2"/>
    </UInt64>
    <UInt64 name="uint64.yv" valueReference="34" causality="output" variability="discrete">
      <Dimension start="2"/>
    </UInt64>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="3" dependencies="1"/>
    <Output valueReference="6" dependencies="4"/>
    <Output valueReference="9" dependencies="7"/>
    <Output valueReference="12" dependencies="10"/>
    <Output valueReference="15" dependencies="13"/>
    <Output valueReference="18" dependencies="16"/>
    <Output valueReference="21" dependencies="19"/>
    <Output valueReference="24" dependencies="22"/>
    <Output valueReference="27" dependencies="26"/>
    <Output valueReference="30" dependencies="29"/>
    <Output valueReference="32" dependencies="31"/>
    <Output valueReference="34" dependencies="33"/>
    <InitialUnknown valueReference="3" dependencies="1"/>
    <InitialUnknown valueReference="6" dependencies="4"/>
    <InitialUnknown valueReference="9" dependencies="7"/>
    <InitialUnknown valueReference="12" dependencies="10"/>
    <InitialUnknown valueReference="15" dependencies="13"/>
    <InitialUnknown valueReference="18" dependencies="16"/>
    <InitialUnknown valueReference="21" dependencies="19"/>
    <InitialUnknown valueReference="24" dependencies="22"/>
    <InitialUnknown valueReference="27" dependencies="26"/>
    <InitialUnknown valueReference="30" dependencies="29"/>
    <InitialUnknown valueReference="32" dependencies="31"/>
    <InitialUnknown valueReference="34" dependencies="33"/>
  </ModelStructure>
</fmiModelDescription>
"""


def build_types3(out_dir: Path, model_description: str = MODEL_DESCRIPTION) -> Path:
    """``out_dir/Types3.fmu`` (FMI 3.0, co-simulation), or with another model description
    (``Types3_<hash>.fmu``; the library is compiled once, cached by :func:`compile_shared`)."""
    from fmpy import platform_tuple

    out_dir = Path(out_dir)
    work = out_dir / "types3"
    work.mkdir(parents=True, exist_ok=True)
    lib = compile_shared([HERE / "types3.c"], work / "lib", IDENT, include_dirs=[fmi_headers("3")],
                         libraries=["m"], defines={"TYPES_TOKEN": f'"{TOKEN}"'})
    tag = "" if model_description == MODEL_DESCRIPTION else \
        "_" + hashlib.sha1(model_description.encode()).hexdigest()[:8]
    fmu = out_dir / f"{IDENT}{tag}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", model_description)
        z.write(lib, f"binaries/{platform_tuple}/{IDENT}.so")
    return fmu
