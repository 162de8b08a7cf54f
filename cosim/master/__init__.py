"""The master: a fixed-step co-simulation of the components of one SSP system.

- :mod:`cosim.master.simulation` - :class:`Simulation` (set-up, lifecycle, the
  public stepping API) and :func:`simulate_ssp`;
- :mod:`cosim.master.wiring` - the bus, the ports and the checks of what is connected;
- :mod:`cosim.master.stepping` - the two interchangeable steppers over one plan: the
  Python loops (Gauss-Seidel, Jacobi) and the compiled kernel;
- :mod:`cosim.master.coupling` - connections resolved to endpoints, unit conversion,
  the data-flow and stepping orders;
- :mod:`cosim.master.loops` - algebraic loops: found from the FMUs' output
  dependencies, solved by iteration at every communication point;
- :mod:`cosim.master.parameters` - start values and parameters: where each value
  comes from, converted to the variable's unit;
- :mod:`cosim.master.recording` - observers: in-memory, CSV and HDF5 recorders;
- :mod:`cosim.master.kernel` - the stepping loop in C.
"""
from cosim.master.simulation import DEFAULT_STEP_SIZE, SCHEMES, Simulation, TerminationRequest, simulate_ssp

__all__ = ["Simulation", "simulate_ssp", "DEFAULT_STEP_SIZE", "SCHEMES", "TerminationRequest"]
