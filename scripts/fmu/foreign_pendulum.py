"""A pendulum plant written with pythonfmu: an FMU hetbo did not build,
to show the controller FMU drives any FMI plant with the same variables.

Gymnasium Pendulum-v1 physics (g = 10, m = l = 1, dt = 0.05 s, |u| <= 2,
|theta_dot| <= 8, semi-implicit Euler), theta = 0 upright, in plain Python.
Build it with `pythonfmu build -f scripts/fmu/foreign_pendulum.py -d DIR`
(scripts/fmu/master.py --build-foreign does that).
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class ForeignPendulum(Fmi2Slave):
    author = "hetbo"
    description = "Pendulum-v1 physics in Python (pythonfmu), theta = 0 upright"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.theta = math.pi
        self.theta_dot = 0.0
        self.torque = 0.0
        self.theta_init = math.pi
        self.theta_dot_init = 0.0
        self.register_variable(Real("theta", causality=Fmi2Causality.output))
        self.register_variable(Real("theta_dot", causality=Fmi2Causality.output))
        self.register_variable(Real("torque", causality=Fmi2Causality.input))
        self.register_variable(
            Real("theta_init", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )
        self.register_variable(
            Real("theta_dot_init", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        )

    def exit_initialization_mode(self):
        self.theta, self.theta_dot = self.theta_init, self.theta_dot_init

    def do_step(self, current_time, step_size):
        dt = 0.05
        for _ in range(max(1, round(step_size / dt))):
            u = min(2.0, max(-2.0, self.torque))
            acc = 15.0 * math.sin(self.theta) + 3.0 * u
            w = min(8.0, max(-8.0, self.theta_dot + acc * dt))
            self.theta += w * dt
            self.theta_dot = w
        return True
