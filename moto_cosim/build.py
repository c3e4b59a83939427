"""Build the FMUs of moto_cosim with pythonfmu.

Each FMU is one class in ``fmu_src/<Name>.py`` (module name = class name =
FMI ``modelIdentifier``). :func:`build_fmus` stages, for every FMU, the
script, the shared adapter ``fmu_src/moto_cosim_fmu.py``, a minimal
``moto_cosim`` package (``__init__.py``, ``errors.py``, ``model.py``, ``signals.py``: the
standard-library-only modules, no numpy) and ``defaults.json`` with the gains
of :mod:`moto_cosim.design` computed now, and runs ``pythonfmu build`` on it
in an isolated interpreter (``python -I``, which cannot see this checkout's
``moto_cosim``). The gains become the start values of tunable parameters.

A build is skipped when the FMU is fresh: next to ``<Name>.fmu`` a stamp
``<Name>.fmu.json`` holds the SHA-256 of everything the FMU is made of (its
script, the adapter, the embedded modules, ``design.py`` and this module,
and the versions of pythonfmu, numpy, scipy, control and cvxpy) and the
baked defaults. Design time only: numpy/control/cvxpy are imported when a
build is needed, never by the FMUs.
"""

import contextlib
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from importlib import metadata
from pathlib import Path

from moto_cosim.errors import BuildError

__all__ = [
    "FMU_NAMES",
    "FMU_SOURCE_DIR",
    "DEFAULT_OUT",
    "BuildError",
    "fmu_defaults",
    "build_fmus",
    "fmu_path",
]

_PACKAGE_DIR = Path(__file__).resolve().parent
_REPO = _PACKAGE_DIR.parent

#: Folder of the FMU classes (one file per FMU).
FMU_SOURCE_DIR = _REPO / "fmu_src"
#: Default output folder of :func:`build_fmus`.
DEFAULT_OUT = _REPO / "build" / "fmu"
#: The FMUs, in build order.
FMU_NAMES = (
    "MotorcyclePlant",
    "StateFeedbackController",
    "HinfController",
    "ForwardingController",
    "LuenbergerObserver",
    "Disturbance",
)

_BASE_MODULE = "moto_cosim_fmu.py"
_EMBEDDED = ("__init__.py", "errors.py", "model.py", "signals.py")
_HASHED = _EMBEDDED + ("design.py", "build.py", "loops.py", "norms.py")
_VERSIONED = ("pythonfmu", "numpy", "scipy", "control", "cvxpy")
_DEFAULTS_FILE = "defaults.json"


def _check_names(names):
    if names is None:
        return list(FMU_NAMES)
    if isinstance(names, str):
        names = [names]
    names = list(names)
    for name in names:
        if name not in FMU_NAMES:
            raise ValueError(
                "unknown FMU %r: use one of %s" % (name, ", ".join(FMU_NAMES))
            )
    return names


def fmu_defaults(names=None, params=None):
    """The design-time defaults baked into each FMU's ``defaults.json``.

    Parameters
    ----------
    names : iterable of str or None
        FMUs whose defaults are wanted (default all); only the designs these
        FMUs need are computed.
    params : moto_cosim.model.Params or None
        Motorcycle constants of the designs (default: the thesis values).

    Returns
    -------
    dict
        FMU name -> JSON-compatible dict, see
        :func:`moto_cosim.loops.fmu_defaults` (the gains and their mapping).
    """
    from moto_cosim import loops

    return loops.fmu_defaults(_check_names(names), params)


def _version(dist):
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "absent"


def _source_key(name):
    """SHA-256 of everything FMU ``name`` is built from."""
    digest = hashlib.sha256()
    files = [FMU_SOURCE_DIR / (name + ".py"), FMU_SOURCE_DIR / _BASE_MODULE]
    files += [_PACKAGE_DIR / f for f in _HASHED]
    for path in files:
        digest.update(path.name.encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
        digest.update(b"\0")
    for dist in _VERSIONED:
        digest.update(("%s=%s;" % (dist, _version(dist))).encode())
    return digest.hexdigest()


def _stamp_path(fmu):
    return fmu.with_name(fmu.name + ".json")


def _is_fresh(name, out):
    fmu = out / (name + ".fmu")
    stamp = _stamp_path(fmu)
    if not fmu.is_file() or not stamp.is_file():
        return False
    try:
        data = json.loads(stamp.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return data.get("source_key") == _source_key(name)


@contextlib.contextmanager
def _locked(out):
    """Hold an exclusive lock on ``out`` (one build at a time per folder)."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / ".build.lock", "w") as fh:
        try:
            import fcntl
        except ImportError:  # pragma: no cover - not POSIX
            yield
            return
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _stage(name, defaults, folder):
    """Copy the files of FMU ``name`` into ``folder``; return the build command."""
    folder.mkdir(parents=True)
    script = folder / (name + ".py")
    shutil.copy2(FMU_SOURCE_DIR / (name + ".py"), script)
    base = folder / _BASE_MODULE
    shutil.copy2(FMU_SOURCE_DIR / _BASE_MODULE, base)
    package = folder / "moto_cosim"
    package.mkdir()
    for f in _EMBEDDED:
        shutil.copy2(_PACKAGE_DIR / f, package / f)
    values = folder / _DEFAULTS_FILE
    values.write_text(json.dumps(defaults, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    dest = folder / "out" / (name + ".fmu")
    command = [
        sys.executable, "-I", "-B", "-m", "pythonfmu", "build",
        "-f", str(script), "-d", str(dest),
        "--handle-state", "--serialize-state",
        str(base), str(package), str(values),
    ]
    return command, dest


def build_fmus(out=None, names=None, force=False):
    """Build the FMUs into ``out`` (skipping fresh ones unless ``force``).

    Parameters
    ----------
    out : str or Path or None
        Output folder (created if missing); default :data:`DEFAULT_OUT`.
    names : iterable of str or None
        FMUs to build (default all of :data:`FMU_NAMES`).
    force : bool
        Rebuild even when the stamp says the FMU is fresh.

    Returns
    -------
    dict
        FMU name -> Path of ``<out>/<name>.fmu``.

    Raises
    ------
    ValueError
        For an unknown FMU name (before any work is done).
    BuildError
        When ``pythonfmu build`` fails; the FMUs built before stay in place.
    """
    names = _check_names(names)
    out = Path(DEFAULT_OUT if out is None else out).resolve()
    paths = {name: out / (name + ".fmu") for name in names}
    if not force and all(_is_fresh(n, out) for n in names):
        return paths
    with _locked(out):
        stale = [n for n in names if force or not _is_fresh(n, out)]
        if not stale:
            return paths
        defaults = fmu_defaults(stale)
        with tempfile.TemporaryDirectory(prefix="moto_cosim_build_") as tmp:
            jobs = []
            for name in stale:
                command, dest = _stage(name, defaults[name], Path(tmp) / name)
                proc = subprocess.Popen(
                    command, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.STDOUT
                )
                jobs.append((name, proc, dest))
            failures = []
            for name, proc, dest in jobs:
                output = proc.communicate()[0].decode(errors="replace")
                if proc.returncode != 0 or not dest.is_file():
                    failures.append((name, output))
                    continue
                key = _source_key(name)
                os.replace(dest, paths[name])
                _stamp_path(paths[name]).write_text(
                    json.dumps(
                        {"fmu": name, "source_key": key, "defaults": defaults[name]},
                        indent=1, sort_keys=True,
                    ) + "\n",
                    encoding="utf-8",
                )
            if failures:
                raise BuildError(
                    "pythonfmu build failed for %s:\n%s"
                    % (", ".join(n for n, _ in failures),
                       "\n".join("--- %s\n%s" % f for f in failures))
                )
    return paths


def fmu_path(name, out=None):
    """Path of FMU ``name`` in ``out`` (default :data:`DEFAULT_OUT`).

    Builds the FMU first if it is missing or stale.
    """
    return build_fmus(out, [name])[name]
