"""moto_cosim: the autonomous motorcycle of Yuan (2007) as FMI 2.0 co-simulation FMUs.

The public API, in a few names::

    from moto_cosim import build_fmus, System, simulate, Result, run_scenario

``build`` (the FMU build: :func:`build_fmus`, :func:`fmu_path`), ``System``
(the in-memory co-simulation system), ``simulate`` and ``Result`` (the
master), ``run_scenario`` (one thesis case, co-simulated and compared with its
references) and the errors, all derived from :class:`MotoCosimError`.

This ``__init__`` imports only :mod:`moto_cosim.errors` (standard library):
``model``, ``signals`` and ``errors`` are embedded in the FMUs and must
import with the standard library alone, so every other name is imported on
first access (PEP 562 module ``__getattr__``).
"""

from moto_cosim import errors as _errors
from moto_cosim.errors import *  # noqa: F401,F403 - every error, see errors.__all__

__version__ = "0.1.0"

#: public name -> module that defines it (imported on first access)
_LAZY = {
    "build_fmus": "moto_cosim.build",
    "fmu_path": "moto_cosim.build",
    "System": "moto_cosim.system",
    "Experiment": "moto_cosim.system",
    "simulate": "moto_cosim.master",
    "Result": "moto_cosim.master",
    "run_scenario": "moto_cosim.runs",
    "get_scenario": "moto_cosim.scenarios",
    "linearize": "moto_cosim.linearization",
}

__all__ = [
    "__version__",
    "build",
    "build_fmus",
    "fmu_path",
    "System",
    "Experiment",
    "simulate",
    "Result",
    "run_scenario",
    "get_scenario",
    "linearize",
] + list(_errors.__all__)


def __getattr__(name):
    import importlib

    if name == "build":  # the submodule (build_fmus, fmu_path, FMU_NAMES)
        return importlib.import_module("moto_cosim.build")
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError("module 'moto_cosim' has no attribute %r" % name)
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
