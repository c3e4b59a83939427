"""Test FMU: :class:`HeldIntegrator` without dependency information.

Its model description lists the outputs with no ``dependencies`` attribute
(pythonfmu's default), so a master must assume direct feedthrough. It is
built without ``--handle-state``: it cannot save and restore its state.
"""

from HeldIntegrator import HeldIntegrator


class OpaqueIntegrator(HeldIntegrator):

    description = "x' = u, no ModelStructure dependencies declared"
    DEPENDENCIES = None
