"""Build the FMI 3.0 model-exchange bouncing ball (``bouncing_ball3.c``, the physics of
``bouncing_ball.c`` on FMI 3.0's API) with :mod:`cosim.fmi.compile`; its model description is
written here by hand (``MODEL_DESCRIPTION``)."""
from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path

from cosim.fmi.compile import compile_shared, fmi_headers

HERE = Path(__file__).resolve().parent
IDENT = "BouncingBall3"
TOKEN = "{6f1b7c1e-3d5a-4e0b-9a43-bouncingball3}"

MODEL_DESCRIPTION = f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="3.0" modelName="{IDENT}" instantiationToken="{TOKEN}"
    description="a ball bouncing on a floor (state, time and step events)" generationTool="stewart-cosim tests"
    variableNamingConvention="structured">
  <ModelExchange modelIdentifier="{IDENT}" needsCompletedIntegratorStep="true"/>
  <UnitDefinitions>
    <Unit name="m"><BaseUnit m="1"/></Unit>
    <Unit name="m/s"><BaseUnit m="1" s="-1"/></Unit>
    <Unit name="m/s2"><BaseUnit m="1" s="-2"/></Unit>
    <Unit name="s"><BaseUnit s="1"/></Unit>
  </UnitDefinitions>
  <DefaultExperiment startTime="0" stopTime="2" stepSize="0.01"/>
  <ModelVariables>
    <Float64 name="time" valueReference="0" causality="independent" variability="continuous" unit="s"
        description="simulation time"/>
    <Float64 name="h" valueReference="1" causality="output" variability="continuous" initial="exact" start="1"
        unit="m" description="height above the floor"/>
    <Float64 name="der(h)" valueReference="2" causality="local" variability="continuous" initial="calculated"
        derivative="1" unit="m/s" description="der(h)"/>
    <Float64 name="v" valueReference="3" causality="output" variability="continuous" initial="exact" start="0"
        unit="m/s" description="vertical velocity"/>
    <Float64 name="der(v)" valueReference="4" causality="local" variability="continuous" initial="calculated"
        derivative="3" unit="m/s2" description="der(v)"/>
    <Float64 name="g" valueReference="5" causality="parameter" variability="fixed" start="9.81" unit="m/s2"
        description="gravity"/>
    <Float64 name="e" valueReference="6" causality="parameter" variability="fixed" start="0.8"
        description="coefficient of restitution"/>
    <Float64 name="h0" valueReference="7" causality="parameter" variability="fixed" start="1.0" unit="m"
        description="initial height"/>
    <Float64 name="v0" valueReference="8" causality="parameter" variability="fixed" start="0.0" unit="m/s"
        description="initial velocity"/>
    <Float64 name="kick.time" valueReference="9" causality="parameter" variability="fixed" start="0.3" unit="s"
        description="time of the kick (a time event)"/>
    <Float64 name="kick.dv" valueReference="10" causality="parameter" variability="fixed" start="2.0" unit="m/s"
        description="velocity added by the kick"/>
    <Float64 name="h_mark" valueReference="11" causality="parameter" variability="fixed" start="0.5" unit="m"
        description="height below which `below` is set (a step event)"/>
    <Float64 name="v_min" valueReference="12" causality="parameter" variability="fixed" start="0.1" unit="m/s"
        description="rebound speed below which the ball rests"/>
    <Int32 name="bounces" valueReference="13" causality="output" variability="discrete" initial="calculated"
        description="bounces so far"/>
    <Boolean name="below" valueReference="14" causality="output" variability="discrete" initial="calculated"
        description="h went below h_mark (set at a step event)"/>
    <Float64 name="push" valueReference="15" causality="input" variability="continuous" start="0.0" unit="m/s2"
        description="extra upward acceleration"/>
    <Float64 name="z" valueReference="16" causality="local" variability="continuous" initial="calculated"
        unit="m" description="the event indicator: h, or 1 while the ball rests"/>
  </ModelVariables>
  <ModelStructure>
    <Output valueReference="1"/>
    <Output valueReference="3"/>
    <Output valueReference="13"/>
    <Output valueReference="14"/>
    <ContinuousStateDerivative valueReference="2"/>
    <ContinuousStateDerivative valueReference="4"/>
    <InitialUnknown valueReference="2"/>
    <InitialUnknown valueReference="4"/>
    <InitialUnknown valueReference="13"/>
    <InitialUnknown valueReference="14"/>
    <EventIndicator valueReference="16"/>
  </ModelStructure>
</fmiModelDescription>
"""


def build_ball3(out_dir: Path, model_description: str = MODEL_DESCRIPTION) -> Path:
    """``out_dir/BouncingBall3.fmu`` (FMI 3.0, model exchange), or with another model description."""
    from fmpy import platform_tuple

    out_dir = Path(out_dir)
    work = out_dir / "ball3"
    work.mkdir(parents=True, exist_ok=True)
    lib = compile_shared([HERE / "bouncing_ball3.c"], work / "lib", IDENT, include_dirs=[fmi_headers("3")],
                         libraries=["m"], defines={"BALL_TOKEN": f'"{TOKEN}"'})
    tag = "" if model_description == MODEL_DESCRIPTION else \
        "_" + hashlib.sha1(model_description.encode()).hexdigest()[:8]
    fmu = out_dir / f"{IDENT}{tag}.fmu"
    with zipfile.ZipFile(fmu, "w") as z:
        z.writestr("modelDescription.xml", model_description)
        z.write(lib, f"binaries/{platform_tuple}/{IDENT}.so")
    return fmu
