"""Test FMU: the integrator x' = u with u held over each communication step.

``do_step`` advances ``x <- x + h u``, which is exact for a held input, so a
co-simulation with it has closed-form answers. The output ``x`` has no direct
feedthrough. For the failure paths of the master:

* ``|x| > limit`` after a step returns False (fmi2Discard) and, if
  ``report_fallen``, sets the output ``fallen``;
* a step that starts at ``t >= fail_at`` raises (fmi2Error) after logging.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from cosim_testkit import DeclaredDependencies


class HeldIntegrator(DeclaredDependencies):

    author = "moto_cosim tests"
    description = "x' = u, u held over the communication step"
    DEPENDENCIES = {"x": (), "fallen": ()}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.x = 0.0
        self.x0 = 0.0
        self.limit = 1.0e12
        self.fail_at = 1.0e12
        self.fallen = False
        self.report_fallen = True
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    description="rate input, 1/s"))
        self.register_variable(Real("x", causality=Fmi2Causality.output,
                                    description="integrated state"))
        self.register_variable(Boolean("fallen", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       description="|x| exceeded limit"))
        self.register_variable(Real("x0", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    description="initial state"))
        self.register_variable(Real("limit", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    description="|x| above which the step is discarded"))
        self.register_variable(Real("fail_at", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    description="time from which do_step raises"))
        self.register_variable(Boolean("report_fallen", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="set fallen when discarding a step"))

    def enter_initialization_mode(self):
        self.x = self.x0
        self.fallen = False

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_at:
            self.log("integrator told to fail at t = %r" % current_time, Fmi2Status.error)
            raise RuntimeError("HeldIntegrator: failure requested at t = %r" % current_time)
        self.x = self.x + step_size * self.u
        if abs(self.x) > self.limit:
            self.fallen = self.report_fallen
            self.log("|x| = %r exceeds limit %r" % (abs(self.x), self.limit),
                     Fmi2Status.discard)
            return False
        return True
