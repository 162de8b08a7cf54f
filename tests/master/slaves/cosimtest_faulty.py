"""Fake slave that fails on purpose.

``y = u`` (held over the step). From ``fail_time`` on doStep raises an exception
that asks for fmi2Fatal (``fmi2_status = 4``, honoured by the project's FMI layer);
from ``discard_time`` on it logs an error and returns False (fmi2Discard); with
``fail_in_init`` it refuses exitInitializationMode (an exception: fmi2Error).
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Boolean, Real
from pythonfmu.enums import Fmi2Status


class SimulatedCrash(RuntimeError):
    fmi2_status = 4  # fmi2Fatal: the instance is beyond repair


class CosimTestFaulty(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.fail_time = 1e9
        self.discard_time = 1e9
        self.fail_in_init = False
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))
        self.register_variable(Real("fail_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Real("discard_time", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed))
        self.register_variable(Boolean("fail_in_init", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed))

    def enter_initialization_mode(self):
        self.log(f"initializing with fail_time={self.fail_time}, discard_time={self.discard_time}")

    def exit_initialization_mode(self):
        if self.fail_in_init:
            raise ValueError("parameter fail_in_init=true refused (valid range: false)")

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_time - 1e-12:
            raise SimulatedCrash(f"simulated crash at t={current_time}")
        if current_time >= self.discard_time - 1e-12:
            self.log(f"input u={self.u} rejected at t={current_time}", Fmi2Status.error)
            return False
        self.y = self.u
        return True
