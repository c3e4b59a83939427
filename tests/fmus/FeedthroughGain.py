"""Test FMU: a static block with direct feedthrough, y = s * (n k u) or s * (u + n k).

``op`` (String) selects multiplication ("mul") or addition ("add"), ``n``
(Integer) scales the gain, ``negate`` (Boolean) gives s = -1; so every FMI
type of parameter changes the output. ``y`` is computed by its getter from
the current input: real direct feedthrough.
"""

from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real, String

from cosim_testkit import DeclaredDependencies


class FeedthroughGain(DeclaredDependencies):

    author = "moto_cosim tests"
    description = "static gain with direct feedthrough"
    DEPENDENCIES = {"y": ("u",)}

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.k = 1.0
        self.n = 1
        self.negate = False
        self.op = "mul"
        self.register_variable(Real("u", causality=Fmi2Causality.input,
                                    description="input"))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    description="output", getter=self._output))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable, description="gain"))
        self.register_variable(Integer("n", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="integer multiplier of k"))
        self.register_variable(Boolean("negate", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="flip the sign of y"))
        self.register_variable(String("op", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="'mul' or 'add'"))

    def _output(self):
        if self.op == "mul":
            y = self.n * self.k * self.u
        elif self.op == "add":
            y = self.u + self.n * self.k
        else:
            raise ValueError("FeedthroughGain: op must be 'mul' or 'add', got %r" % self.op)
        return -y if self.negate else y

    def do_step(self, current_time, step_size):
        return True
