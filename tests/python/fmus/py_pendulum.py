"""A pendulum FMU written with pythonfmu, not with hetbo: the foreign FMU of
the FMU bridge's tests. Built by tests/python/test_fmu_foreign.py with

    pythonfmu build -f tests/python/fmus/py_pendulum.py --handle-state --serialize-state

Same dynamics as hetbo's pendulum (θ̈ = 15 sin θ + 3u, semi-implicit Euler,
dt 0.05). pythonfmu serializes its state as JSON text, so the serialized
size changes from step to step with the digits of the numbers.
"""

import math

from pythonfmu import DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class PyPendulum(Fmi2Slave):
    author = "hetbo tests"
    description = "Pendulum in Python (pythonfmu)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=0.05)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.torque = 0.0
        self.theta = math.pi
        self.theta_dot = 0.0
        self.theta_init = math.pi
        self.register_variable(Real("torque", causality=Fmi2Causality.input))
        self.register_variable(Real("theta", causality=Fmi2Causality.output))
        self.register_variable(Real("theta_dot", causality=Fmi2Causality.output))
        self.register_variable(Real("theta_init", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))

    def exit_initialization_mode(self):
        self.theta = self.theta_init
        self.theta_dot = 0.0

    def do_step(self, current_time, step_size):
        u = max(-2.0, min(2.0, self.torque))
        self.theta_dot = self.theta_dot + (15.0 * math.sin(self.theta) + 3.0 * u) * step_size
        self.theta = self.theta + self.theta_dot * step_size
        return True
