"""Fake slave: an explicit-Euler integrator, ``x_k+1 = x_k + h u_k``, ``x_0 = x0``."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimTestIntegrator(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x0 = 0.0
        self.x = 0.0
        self._initializing = False
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("x", causality=Fmi2Causality.output, getter=self._get_x))

    def _get_x(self):
        return self.x0 if self._initializing else self.x

    def enter_initialization_mode(self):
        self._initializing = True

    def exit_initialization_mode(self):
        self._initializing = False
        self.x = self.x0

    def do_step(self, current_time, step_size):
        self.x = self.x + step_size * self.u
        return True
