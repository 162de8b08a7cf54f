"""stewart-cosim's application: the Stewart platform's FMUs, its default system, its experiments, its CLI.

It stands on the general master (:mod:`cosim`, which knows FMI and SSP and nothing
of the platform) and on the platform's physics and control (``stewart_model``,
``stewart_ladrc``, ``stewart_excitation`` under ``fmus/``, which know nothing of either).

- :mod:`stewart_cosim.build` - build the Python FMUs (pythonfmu slaves with the
  project's own FMI binary) and the compiled plant core;
- :mod:`stewart_cosim.native_fmus`, :mod:`stewart_cosim.native_fmi3` - the native
  (C) twins, FMI 2.0 and FMI 3.0;
- :mod:`stewart_cosim.system` - the default system (``ssp/``) packed with the built
  FMUs; any system made runnable (:func:`runnable_ssp`);
- :mod:`stewart_cosim.tree` - where the data tree (FMU sources, ``ssp/``, references) lives;
- :mod:`stewart_cosim.inspection` - ``validate`` and ``params``;
- :mod:`stewart_cosim.broadband` - the random-multisine frequency response;
- :mod:`stewart_cosim.experiments` - reproduce the paper, regress against the
  references, the analytic loop;
- :mod:`stewart_cosim.independent` - the MuJoCo model of the platform and its
  transmissibility (optional: needs ``mujoco``);
- :mod:`stewart_cosim.cli` - the ``stewart-cosim`` command.
"""
from cosim import __version__
from stewart_cosim.system import default_ssp, runnable_ssp

__all__ = ["__version__", "default_ssp", "runnable_ssp"]
