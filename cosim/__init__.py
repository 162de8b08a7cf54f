"""stewart-cosim's co-simulation master: FMI 2.0 co-simulation of SSP systems over FMPy.

The master knows FMI and SSP and nothing of Stewart platforms. Entry points:

- :func:`simulate_ssp` - run an ``.ssp`` and get a structured array (FMPy style);
- :class:`Simulation` - set up once, step incrementally, reset, re-run;
- :mod:`cosim.ssp` - read, write, pack and validate SSP files;
- :mod:`cosim.master.recording` - observers: in-memory, CSV and HDF5 recorders;
- :mod:`cosim.fmi.proxy` - components out of process (``Simulation(out_of_process=[...])``);
- :mod:`cosim.errors` - the typed exceptions.
"""
#: the package's version (the one place it is set; ``pyproject.toml`` reads it from here)
__version__ = "0.3.0"

from cosim import _moved

_moved.install()  # old module names (cosim.build, cosim.recording, ...) for one release

from cosim.errors import (ConnectionCheckError, CosimError, FMICallError, ParameterBindingError, SSPError,
                          UnknownVariableError)
from cosim.master import DEFAULT_STEP_SIZE, SCHEMES, Simulation, simulate_ssp
from cosim.master.recording import BusLayout, CSVRecorder, HDF5Recorder, MemoryRecorder, Observer
from cosim.ssp import read_ssd, read_ssv, validate_ssp, validate_ssd, validate_ssv, write_ssd, write_ssv, pack_ssp

__all__ = [
    "__version__",
    "simulate_ssp", "Simulation", "DEFAULT_STEP_SIZE", "SCHEMES",
    "Observer", "BusLayout", "MemoryRecorder", "CSVRecorder", "HDF5Recorder",
    "read_ssd", "read_ssv", "write_ssd", "write_ssv", "pack_ssp", "validate_ssd", "validate_ssv", "validate_ssp",
    "CosimError", "FMICallError", "ConnectionCheckError", "SSPError", "ParameterBindingError",
    "UnknownVariableError",
]
