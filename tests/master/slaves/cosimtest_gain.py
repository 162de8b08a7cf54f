"""Fake slave: a sampled gain, ``y = k u + bias``.

In step mode the output at t_k+1 is computed in doStep from the inputs given at
t_k (no feedthrough after a set, like the LADRC controller). In initialization
mode the output follows the inputs (it is computed when read), so the initial
exchange can propagate through it.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestGain(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.bias = 5.0
        self.k = 1.0
        self._y = 0.0
        self._initializing = False
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("bias", causality=Fmi2Causality.input))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter, variability=Fmi2Variability.tunable))
        self.register_variable(Real("y", causality=Fmi2Causality.output, getter=self._get_y))

    def _get_y(self):
        return self.k * self.u + self.bias if self._initializing else self._y

    def enter_initialization_mode(self):
        self._initializing = True

    def exit_initialization_mode(self):
        self._initializing = False
        self._y = self.k * self.u + self.bias

    def do_step(self, current_time, step_size):
        self._y = self.k * self.u + self.bias
        return True
