"""Build the test suite's foreign-style FMUs: C sources of this folder, compiled here.

Each model is ``<Name>.c`` (FMI 3.0 models include ``frame3.h``, the FMI 2.0
stair is self-contained) with its hand-written ``<Name>.xml`` model
description. :func:`build` compiles it with the C compiler (``cc``, C99,
warnings as errors, the FMI headers that fmpy ships in its ``c-code``
folder) and zips ``modelDescription.xml`` and the binary into an FMU, as an
exporter other than this project would. Nothing here is pythonfmu: these
FMUs are what "an FMU nobody here wrote" looks like to the master.

Models: ``Types3`` (every FMI 3.0 scalar type, inputs copied to outputs, an
alias), ``StateSpace3`` (arrays: fixed and structural-parameter sizes),
``Stair3``/``Stair2`` (end the run themselves), ``Ball3`` (a bouncing ball,
events inside the step), ``Pass3`` (a pass-through with unconnected Integer
and Boolean ports).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import zipfile
from pathlib import Path

__all__ = ["HERE", "MODELS", "compiler", "build"]

HERE = Path(__file__).resolve().parent
MODELS = ("Types3", "StateSpace3", "Stair3", "Stair2", "Ball3", "Pass3")


def compiler():
    """The C compiler (``$CC``, else ``cc``), or None."""
    cc = os.environ.get("CC") or "cc"
    return shutil.which(cc)


def _headers():
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def build(name, out, xml=None, binary=None) -> Path:
    """Compile model ``name`` and write ``out/<file>.fmu``; returns its path.

    Parameters
    ----------
    name : str
        One of :data:`MODELS`.
    out : Path
        Folder of the FMU (and of the compiled binary).
    xml : str or None
        A model description to use instead of ``<name>.xml`` (a variant:
        other units, other names); the FMU is then named after ``out``'s
        ``variant`` file name given in ``binary``.
    binary : str or None
        The FMU's file name without ``.fmu`` (default ``name``).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    so = out / ("%s.so" % name)
    if not so.is_file():
        cc = compiler()
        if cc is None:
            raise RuntimeError("no C compiler (cc) to build the foreign test FMUs")
        subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-O2", "-shared",
                        "-fPIC", "-I", str(_headers()), "-I", str(HERE), "-o", str(so),
                        str(HERE / ("%s.c" % name)), "-lm"], check=True,
                       capture_output=True, text=True)
    platform = "linux64" if name.endswith("2") else "x86_64-linux"
    fmu = out / ("%s.fmu" % (binary or name))
    text = xml if xml is not None else (HERE / ("%s.xml" % name)).read_text(encoding="utf-8")
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("modelDescription.xml", text)
        z.write(so, "binaries/%s/%s.so" % (platform, name))
    return fmu


if __name__ == "__main__":  # pragma: no cover - python tests/foreign/foreign_fmus.py DIR
    import sys

    folder = Path(sys.argv[1] if len(sys.argv) > 1 else "build/foreign")
    for model in MODELS:
        print(build(model, folder))
