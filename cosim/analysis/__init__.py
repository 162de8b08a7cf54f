"""Analysis of co-simulation runs: frequency responses, signal metrics, the Dask runner.

- :mod:`cosim.analysis.frequency` - stepped-sine frequency responses of an SSP
  system (one independent co-simulation per frequency) and the H1 estimate;
- :mod:`cosim.analysis.metrics` - sine fits, peaks, settling times;
- :mod:`cosim.analysis.cluster` - run independent points on a Dask cluster;
- :mod:`cosim.analysis.progress` - the progress bar they share.
"""
from cosim.analysis.frequency import FRF, FRFPoint, h1_estimate, measure_sine, parallel_map, stepped_sine

__all__ = ["FRF", "FRFPoint", "measure_sine", "stepped_sine", "h1_estimate", "parallel_map"]


def __getattr__(name: str):
    from cosim._moved import moved_name

    return moved_name(__name__, name)
