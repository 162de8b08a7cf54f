"""The less common FMI calls through the proxy: Strings, FMU states and their serialization.

On the default system with every component out of process (the Python FMUs bring up
their own interpreters in the children), compared with the same calls in process.
"""
from __future__ import annotations

import ctypes

import numpy as np
import pytest

import cosim

pytestmark = pytest.mark.fmu

X = "plant.payload.pose[1]"


def state_round_trip(sim) -> tuple:
    """x after 20 steps; x after restoring the state got at step 10 (and its serialized copy) and 10 more steps."""
    plant = sim._instances[sim.component_names.index("plant")]
    f, comp = plant.functions, plant.component
    sim.advance(10)
    state = ctypes.c_void_p()
    assert f["fmi2GetFMUstate"](comp, ctypes.byref(state)) == 0
    size = ctypes.c_size_t()
    assert f["fmi2SerializedFMUstateSize"](comp, state, ctypes.byref(size)) == 0 and size.value > 0
    blob = (ctypes.c_char * size.value)()
    assert f["fmi2SerializeFMUstate"](comp, state, blob, size) == 0
    sim.advance(10)
    x20 = sim.get_value(X)
    assert f["fmi2SetFMUstate"](comp, state) == 0
    again = ctypes.c_void_p()
    assert f["fmi2DeSerializeFMUstate"](comp, blob, size, ctypes.byref(again)) == 0
    assert f["fmi2FreeFMUstate"](comp, ctypes.byref(state)) == 0 and not state.value
    assert f["fmi2FreeFMUstate"](comp, ctypes.byref(again)) == 0
    return x20, bytes(blob)


def test_strings_and_fmu_states_through_the_proxy_equal_in_process(default_ssp):
    out = {}
    for key, proxied in (("in", None), ("out", ["plant", "excitation"])):
        with cosim.Simulation(default_ssp, parameter_set="sine_60.6", out_of_process=proxied) as sim:
            sim.initialize()
            assert sim.get_value("excitation.signal") == "sine"  # fmi2GetString
            plant = sim._instances[sim.component_names.index("plant")]
            assert plant.out_of_process == bool(proxied)
            out[key] = state_round_trip(sim)
    assert out["in"][0] != 0.0
    assert out["in"][0] == out["out"][0]
    assert out["in"][1] == out["out"][1]  # the serialized state, byte for byte
