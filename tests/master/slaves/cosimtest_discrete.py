"""Fake slave with Integer, Boolean and String variables.

``y = scale * (n if flag else -n) + u`` (Real output), ``twice = 2 n`` (Integer
output), computed in doStep from the inputs held over the step. Parameters of
every type check the master's type conversion.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Boolean, Integer, Real, String


class CosimTestDiscrete(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.n = 0
        self.flag = False
        self.u = 0.0
        self.scale = 1.0
        self.mode = 0
        self.enabled = True
        self.label = "none"
        self.y = 0.0
        self.twice = 0
        self.echo_mode = 0
        self.echo_enabled = True
        self.echo_label_length = 4
        self.register_variable(Integer("n", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("flag", causality=Fmi2Causality.input, variability=Fmi2Variability.discrete))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("scale", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Integer("mode", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Boolean("enabled", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))
        self.register_variable(String("label", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Integer("twice", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("echo_mode", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("echo_enabled", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Integer("echo_label_length", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def exit_initialization_mode(self):
        self.echo_mode = self.mode
        self.echo_enabled = self.enabled
        self.echo_label_length = len(self.label)

    def do_step(self, current_time, step_size):
        self.y = self.scale * (self.n if self.flag else -self.n) + self.u
        self.twice = 2 * self.n
        return True
