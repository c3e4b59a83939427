"""Shared fixtures: the FMUs, built once per session (and only when stale)."""

import pytest


@pytest.fixture(scope="session")
def fmus():
    """dict FMU name -> Path of the built ``.fmu`` in ``build/fmu``.

    ``moto_cosim.build.build_fmus`` rebuilds an FMU only when one of its
    sources changed, so this costs nothing when the build is fresh.
    """
    from moto_cosim.build import build_fmus

    return build_fmus()
