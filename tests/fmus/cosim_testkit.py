"""Support shared by the test FMUs of the co-simulation master (standard library only).

pythonfmu 0.7.0 writes the outputs of ``ModelStructure`` without a
``dependencies`` attribute, which tells a master that every output depends on
every input. :class:`DeclaredDependencies` lets an FMU class state its real
direct feedthrough: ``DEPENDENCIES`` maps an output name to the names of the
inputs it depends on directly (an empty tuple: no direct feedthrough). A class
that sets ``DEPENDENCIES = None`` keeps pythonfmu's default (no information).
"""

import sys

from pythonfmu import Fmi2Slave

#: Extra references to the globals dict of every test FMU module, see
#: :func:`_hold_module_globals`.
_MODULE_GLOBALS = []


def _hold_module_globals(cls):
    """Keep one more reference to the globals dict of ``cls``'s module.

    pythonfmu 0.7.0's wrapper, at every instantiation, looks the FMU class up
    in its module and then releases a *borrowed* reference to the module's
    dict. A module whose dict has few references (``OpaqueIntegrator``, a
    class without methods) has it freed after an instantiation or two, and
    the process's memory is corrupted (a crash later, anywhere). One
    reference taken when the class is defined and one per instantiation
    make up for the released ones (the workaround of
    ``fmu_src/moto_cosim_fmu.py``).
    """
    module = sys.modules.get(cls.__module__)
    if module is not None:
        _MODULE_GLOBALS.append(vars(module))


class DeclaredDependencies(Fmi2Slave):
    """An :class:`Fmi2Slave` whose model description lists output dependencies."""

    DEPENDENCIES = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        _hold_module_globals(cls)

    def __init__(self, **kwargs):
        _hold_module_globals(type(self))
        super().__init__(**kwargs)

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
