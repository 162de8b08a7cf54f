"""FMI: one adapter per FMU kind, the out-of-process proxy, and compiling C.

Every adapter presents its FMU to the master with the shape of an FMI 2.0
co-simulation instance (:class:`cosim.fmi.fmi2.FMUInstance`); the master steps
them all alike.

- :mod:`cosim.fmi.fmi2` - FMI 2.0 co-simulation, and what every adapter shares:
  the log routing, the status checks, the lifecycle states;
- :mod:`cosim.fmi.fmi2_me` - FMI 2.0 model exchange, integrated by the master
  (fixed-step Runge-Kutta or CVODE) so that it steps like a co-simulation FMU;
- :mod:`cosim.fmi.fmi3` - FMI 3.0 co-simulation, and the flat view of an FMI 3.0
  model description that the master reads;
- :mod:`cosim.fmi.fmi3_me` - FMI 3.0 model exchange;
- :mod:`cosim.fmi.components` - picks the adapter for a component;
- :mod:`cosim.fmi.proxy` - a component out of process: the FMI 2.0 shim and its
  server, built from the C sources in ``proxy_src/``;
- :mod:`cosim.fmi.check` - FMPy's validation of an FMU plus a binary for this platform;
- :mod:`cosim.fmi.compile` - find the C compiler and compile shared libraries and
  programs (cached on the sources' contents).
"""
