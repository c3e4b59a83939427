"""Support shared by the test FMUs of the co-simulation master (standard library only).

pythonfmu 0.7.0 writes the outputs of ``ModelStructure`` without a
``dependencies`` attribute, which tells a master that every output depends on
every input. :class:`DeclaredDependencies` lets an FMU class state its real
direct feedthrough: ``DEPENDENCIES`` maps an output name to the names of the
inputs it depends on directly (an empty tuple: no direct feedthrough). A class
that sets ``DEPENDENCIES = None`` keeps pythonfmu's default (no information).

The test FMUs run on the project's native runtime (``moto_cosim.native``), so
they need no workaround for pythonfmu 0.7.0's stock wrapper.
"""

from pythonfmu import Fmi2Slave

class DeclaredDependencies(Fmi2Slave):
    """An :class:`Fmi2Slave` whose model description lists output dependencies."""

    DEPENDENCIES = None

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        if self.DEPENDENCIES is None:
            return root
        index = {v.name: i + 1 for i, v in enumerate(self.vars.values())}
        outputs = root.find("ModelStructure/Outputs")
        for unknown in [] if outputs is None else outputs.findall("Unknown"):
            name = list(self.vars.values())[int(unknown.get("index")) - 1].name
            deps = self.DEPENDENCIES[name]
            unknown.set("dependencies", " ".join(str(index[d]) for d in deps))
            if deps:
                unknown.set("dependenciesKind", " ".join("dependent" for _ in deps))
        return root
