"""Independent checks of the platform model that the reproduction can run: MuJoCo.

- :mod:`stewart_cosim.independent.mujoco_stewart` - the platform in MuJoCo, built from
  the parameters of a ``stewart_model.Platform`` only (MuJoCo's multibody algorithms do
  the dynamics);
- :mod:`stewart_cosim.independent.transmissibility` - its moving-base transmissibility
  by sine drives, beside our linearised plant's.

MuJoCo is optional (``pip install stewart-cosim[independent]``): nothing else of the
package imports these modules, and the reproduction runs them only where
:func:`~stewart_cosim.independent.transmissibility.available` says MuJoCo imports.
``tests/independent`` holds the tests, with the bands and what was measured.
"""
