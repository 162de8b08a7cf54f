"""Fake slave: a pure source whose outputs are the time and a step counter.

Outputs at a communication point t_k: ``y = t_k`` [s], ``count = k`` (Integer),
``odd = k is odd`` (Boolean). No inputs.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Boolean, Integer, Real


class CosimTestSource(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.count = 0
        self.odd = False
        self.register_variable(Real("y", causality=Fmi2Causality.output, description="time [s]"))
        self.register_variable(Integer("count", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("odd", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self.y = float(start_time)

    def do_step(self, current_time, step_size):
        self.y = current_time + step_size
        self.count += 1
        self.odd = bool(self.count % 2)
        return True
