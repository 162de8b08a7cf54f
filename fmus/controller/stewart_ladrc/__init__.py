"""MIMO LADRC law for the Stewart isolation platform: plain numpy, no FMI.

Modules: :mod:`.law` (parameters, gain design, the sampled-data six-channel law
:class:`MimoLADRC`), :mod:`.analysis` (state-space models of the law and of its
loop with a double integrator, discrete and continuous, for analytic checks).
Equations, timing convention and measured numbers: ``fmus/controller/README.md``.
"""
from .law import (
    GAINS,
    N_CHANNELS,
    OBSERVERS,
    Design,
    LADRCParams,
    MimoLADRC,
    ParameterError,
    design,
    eso_gains_continuous,
    eso_gains_current,
    eso_gains_predictive,
    extended_plant_zoh,
    pd_gains_continuous,
    pd_gains_pole_mapped,
    validate_B,
)
from .analysis import (
    channel_closed_loop,
    channel_closed_loop_continuous,
    channel_controller,
    channel_controller_continuous,
    close_loop,
    double_integrator_continuous,
    double_integrator_zoh,
    mimo_controller,
    mimo_controller_continuous,
)

__all__ = [
    "GAINS",
    "N_CHANNELS",
    "OBSERVERS",
    "Design",
    "LADRCParams",
    "MimoLADRC",
    "ParameterError",
    "design",
    "eso_gains_continuous",
    "eso_gains_current",
    "eso_gains_predictive",
    "extended_plant_zoh",
    "pd_gains_continuous",
    "pd_gains_pole_mapped",
    "validate_B",
    "channel_closed_loop",
    "channel_closed_loop_continuous",
    "channel_controller",
    "channel_controller_continuous",
    "close_loop",
    "double_integrator_continuous",
    "double_integrator_zoh",
    "mimo_controller",
    "mimo_controller_continuous",
]
