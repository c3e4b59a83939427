"""moto_cosim: the autonomous motorcycle of Yuan (2007) as FMI 2.0 co-simulation FMUs.

This package's ``__init__`` imports nothing: ``model`` and ``signals`` are
embedded in the FMUs and must import with the standard library alone.
"""

__version__ = "0.1.0"
