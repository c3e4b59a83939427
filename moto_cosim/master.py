"""The co-simulation master: runs a :class:`moto_cosim.ssp.System` of FMI 2.0 FMUs.

fmpy is the FMI layer (``fmpy.extract``, ``fmpy.read_model_description``,
``fmpy.fmi2.FMU2Slave``); the orchestration is here. :func:`simulate`
instantiates every component, sets its parameters, initializes the system
(values propagated along the connections in dependency order, see below),
steps it on the grid ``t_k = t0 + k h`` with one of three coupling schemes
and returns a :class:`Result`.

Dependency order
----------------
The feedthrough graph has a node per connected variable; an edge runs from
every output to the input it is connected to, and from an input to every
output of the same FMU that depends on it directly (ModelStructure
``dependencies``; an output listed without them depends on every input). In
topological order, each input is set from its source after the source's own
inputs were set: one pass makes every input consistent with the outputs at
the same instant. A cycle in this graph is an algebraic loop: it is refused
with an error naming the loop, unless ``loop_tolerance`` is given, in which
case the transfers are repeated (fixed-point iteration) until no input
changes by more than ``loop_tolerance * max(1, |value|)``.

Coupling schemes (``algorithm``)
--------------------------------
``'sampled'`` (default)
    At each t_k: (1) every input is set from its source in dependency order;
    (2) row k of the result is recorded; (3) every FMU steps from t_k over h
    with its inputs held. A plant with a static controller is then exactly
    the sampled-data loop u_k = law(x_k) held over [t_k, t_k+1].
``'gauss-seidel'``
    At each t_k the FMUs step one after another in the step order; just
    before an FMU steps, each of its inputs is set from its source's current
    output: the value at t_k+1 for sources that already stepped in this
    macro step, at t_k for the others. Row k+1 is recorded when all have
    stepped. Step order: first the components with an output that depends
    on no connected input (plants, observers, signal sources), in the order
    they were added; then the others by the rank of their first output in
    the feedthrough graph's topological order. So a plant steps before a
    static controller that reads it, and the controller steps seeing
    x_k+1 (for a plant with a static controller this equals 'sampled').
``'jacobi'``
    Every FMU steps from t_k with the inputs set after the previous step;
    then every connected output is read, row k+1 is recorded from these
    values, and only then are all inputs set (libcosim's fixed-step
    algorithm). A static controller's output therefore reaches the plant one
    step late: u applied over [t_k, t_k+1] is law(x_k-1) for k >= 1 (and
    law(x_0) in the first step).

In all three, the system is initialized with one propagation in dependency
order, so row 0 (at t0) is consistent, and every scheme records one row at
t0 and one at every communication point.

Adaptive macro step (``adaptive=True``, ``'sampled'`` only): from an accepted
point t the states of all FMUs are saved (fmi2GetFMUstate); the system takes
one step H and, after a rollback (fmi2SetFMUstate), two steps H/2. For a
coupling of order one the difference d of the error outputs (default: the
Real outputs without direct feedthrough, i.e. the states of plants and
observers) estimates the local error of the two-half-step solution, which is
kept when ``|d| <= (atol + rtol |y|) H / (stop - t0)`` for every output.
This is error per unit step: the local errors of all accepted steps add up
to at most ``atol + rtol |y|``, which bounds the global error as long as the
system does not amplify earlier errors (a first-order scheme controlled per
step only would let the global error grow like the number of steps). H then
changes by ``min(5, max(0.2, 0.9 / err))`` within ``[min_step, max_step]``,
err being the largest ratio of the two sides; the rows are the accepted
points.
A step of ``min_step`` is accepted whatever its error (counted in
``Result.forced_steps``).

Failures
--------
An FMU that returns fmi2Discard from doStep (e.g. the motorcycle fell) stops
the run cleanly: the result holds every row up to the last accepted
communication point, its status is ``'fell'`` when a component has a
Boolean output ``fallen`` that is true, ``'diverged'`` when one has a
Boolean output ``diverged`` that is true, ``'discarded'`` otherwise, and its
``failure`` is a :class:`MasterError` naming component, function, status,
time and the FMU's last log lines. An fmi2Error or fmi2Fatal raises that
:class:`MasterError` with the partial result (status ``'error'``) attached
as ``exc.result`` -- or, with ``on_error='return'``, returns the partial
result. Ctrl-C or an exceeded ``timeout`` gives status ``'interrupted'``
with every row up to the communication point reached: while a run is in the
main thread, SIGINT only sets a flag that the loop reads after recording
each row (a KeyboardInterrupt raised inside an FMU's Python code would turn
into fmi2Fatal); a second Ctrl-C raises KeyboardInterrupt at once, which
ends the run the same way. Instances are always freed (or, with an
:class:`InstanceCache`, reset and kept for the next run) and nothing is left on disk
(extractions are cached per FMU file version and removed at exit); after
fmi2Fatal an instance is not touched again, as FMI 2.0 requires.

Speed: value references and ctypes buffers are prepared once; the inner loop
calls the FMUs' fmi2GetXXX/fmi2SetXXX/fmi2DoStep entry points directly and
records into preallocated numpy arrays (``benchmarks/bench_master.py``
prints the per-step cost).
"""

import ast
import atexit
import ctypes
import itertools
import math
import os
import re
import shutil
import signal
import tempfile
import threading
import time as _time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from moto_cosim.files import atomic_file, write_atomic
from moto_cosim.ssp import System, SystemDefinitionError, read_system

__all__ = [
    "simulate",
    "Result",
    "Column",
    "MasterError",
    "AlgebraicLoopError",
    "write_csv",
    "ALGORITHMS",
    "STATUSES",
    "clear_cache",
    "InstanceCache",
]

#: Coupling schemes of :func:`simulate`.
ALGORITHMS = ("sampled", "jacobi", "gauss-seidel")

#: Values of :attr:`Result.status`.
STATUSES = ("completed", "fell", "diverged", "discarded", "error", "interrupted")

_STATUS_NAMES = ("fmi2OK", "fmi2Warning", "fmi2Discard", "fmi2Error", "fmi2Fatal", "fmi2Pending")

#: Log lines kept per component, and attached to a MasterError.
_LOG_KEEP = 200
_LOG_REPORT = 20


def _status_name(status):
    return _STATUS_NAMES[status] if 0 <= status < len(_STATUS_NAMES) else "status %d" % status


class MasterError(RuntimeError):
    """An FMU failed during a co-simulation.

    Attributes
    ----------
    component : str
        Instance name of the failing component.
    function : str
        The FMI function, e.g. ``'fmi2DoStep'``.
    status : int
        The fmi2Status it returned (2 discard, 3 error, 4 fatal).
    status_name : str
        ``'fmi2Error'`` etc.
    time : float or None
        Communication point at which the call was made, s.
    log : list of str
        The component's last log messages.
    reason : str or None
        ``'ExceptionType: text'`` when the FMU (a pythonfmu FMU) failed with
        a Python exception; it replaces the log in the message.
    result : Result or None
        The partial result (every row up to the failure), set by
        :func:`simulate`.
    """

    def __init__(self, component, function, status, log=(), time=None, detail=None):
        self.component = component
        self.function = function
        self.status = status
        self.status_name = _status_name(status)
        self.time = time
        self.log = list(log)
        self.result = None
        self.reason = _python_exception(self.log)
        when = "" if time is None else " at t = %.12g s" % time
        message = "component %r: %s returned %s%s" % (
            component, function, self.status_name, when)
        if detail:
            message += " (%s)" % detail
        if self.reason:
            message += ": " + self.reason
            also = _logged_errors(self.log)
            if also:
                message += " (the FMU logged: %s)" % " | ".join(also[-2:])
        elif self.log:
            message += "; FMU log: " + " | ".join(
                " ".join(line.split()) for line in self.log[-5:])
        super().__init__(message)


#: How the native runtime logs a Python exception of an FMU (then returns fmi2Error).
_NATIVE_EXCEPTION = re.compile(r"\bfmi2\w+ raised ([A-Za-z_][\w.]*(?:: .*)?)$", re.S)
#: How pythonfmu 0.7.0's wrapper logs one (then returns fmi2Fatal).
_PY_EXCEPTION = re.compile(
    r"Fatal py exception encountered: \[[^\]]*\] \S+\s+([A-Za-z_][\w.]*)\((.*)\)\s*$", re.S)


def _logged_errors(log):
    """The error messages an FMU logged itself, besides the exception and its traceback."""
    out = []
    for line in log:
        head, _, text = line.partition(": ")
        if not head.startswith(("[ERROR]", "[FATAL]")) or text.startswith("Traceback"):
            continue
        if _NATIVE_EXCEPTION.search(line) or _PY_EXCEPTION.search(line):
            continue
        out.append(" ".join(text.split()))
    return out


def _python_exception(log):
    """``'ExceptionType: text'`` of the last Python exception in a pythonfmu FMU's log."""
    for line in reversed(log):
        match = _NATIVE_EXCEPTION.search(line)
        if match:
            return " ".join(match.group(1).split())
        match = _PY_EXCEPTION.search(line)
        if match:
            kind, args = match.groups()
            try:
                text = ast.literal_eval(args)
            except (ValueError, SyntaxError):
                text = args
            return "%s: %s" % (kind, " ".join(str(text).split()))
    return None


class AlgebraicLoopError(SystemDefinitionError):
    """The system has a cycle of direct feedthrough and no ``loop_tolerance``.

    Attributes
    ----------
    loop : list of str
        The variables of the cycle, 'component.variable', in order.
    """

    def __init__(self, loop, detail=""):
        self.loop = list(loop)
        text = "algebraic loop %s%s" % (" -> ".join(self.loop + self.loop[:1]), detail)
        super().__init__(text)


@dataclass(frozen=True)
class Column:
    """Documentation of one result column.

    Attributes
    ----------
    name : str
        'component.variable' ('time' for the time column).
    component, variable : str or None
    unit : str
        From the model description ('' when it has none); 's' for time.
    description : str
    causality : str
    type : str
        FMI type: 'Real', 'Integer', 'Enumeration' or 'Boolean'.
    """

    name: str
    component: object
    variable: object
    unit: str
    description: str
    causality: str
    type: str


class Result:
    """The outcome of :func:`simulate`.

    Attributes
    ----------
    data : numpy structured array, shape (rows,)
        Field ``'time'`` (s) first, then one field per recorded variable,
        named 'component.variable' (float64, int32 or bool). One row at t0
        and one at every accepted communication point up to the stop time
        or the failure.
    columns : dict
        Field name -> :class:`Column` (unit, description, ...).
    status : str
        One of :data:`STATUSES`.
    message : str
        What happened, in one line.
    failure : MasterError or None
        Component, function, status, time and log of a failure.
    algorithm : str
    step : float or None
        The macro step h (None for an adaptive run).
    accepted_steps, rejected_steps, forced_steps : int
        Macro steps accepted, rejected by the error control, and accepted at
        ``min_step`` despite the error (adaptive runs; otherwise
        ``accepted_steps`` is the number of steps taken).
    logs : dict
        Component -> list of its log lines ('[STATUS] category: message').
    """

    def __init__(self, data, columns, status, message, algorithm, step, accepted_steps=0,
                 rejected_steps=0, forced_steps=0, failure=None, logs=None):
        self.data = data
        self.columns = columns
        self.status = status
        self.message = message
        self.algorithm = algorithm
        self.step = step
        self.accepted_steps = accepted_steps
        self.rejected_steps = rejected_steps
        self.forced_steps = forced_steps
        self.failure = failure
        self.logs = logs or {}

    def __repr__(self):
        return "<Result %s: %d rows, %d columns, %s>" % (
            self.status, len(self.data), len(self.columns), self.message)

    def __len__(self):
        return len(self.data)

    def __getitem__(self, name):
        return self.data[name]

    @property
    def names(self):
        """Field names, 'time' first."""
        return list(self.data.dtype.names)

    @property
    def time(self):
        """The time column, s."""
        return self.data["time"]

    @property
    def ok(self):
        """True when the run reached its stop time."""
        return self.status == "completed"

    def to_csv(self, path, columns=None, sidecar=True):
        """Write the result as CSV (see :func:`write_csv`)."""
        return write_csv(self, path, columns=columns, sidecar=sidecar)


def write_csv(result, path, columns=None, sidecar=True):
    """Write a result in the style of the FMI cross-check CSV files.

    A header of quoted names (``"time","plant.beta",...``), then one line
    per row: Real values with 17 significant digits (round trip), Integers
    as integers, Booleans as 0/1. ``fmpy.util.read_csv`` reads it.
    The file (and the sidecar) is written atomically: a temporary file in
    the same folder, renamed over ``path`` when complete
    (:func:`moto_cosim.files.atomic_file`).

    Parameters
    ----------
    result : Result
    path : str or Path
    columns : list of str or None
        Columns to write after 'time' (default: all).
    sidecar : bool
        Also write ``<path>.json`` with every column's unit and
        description and the run's status, message and algorithm.

    Returns
    -------
    Path
    """
    import json

    path = Path(path)
    data = result.data
    names = list(data.dtype.names)
    if columns is not None:
        unknown = [c for c in columns if c not in names]
        if unknown:
            raise ValueError("write_csv: no column %s in the result" % ", ".join(map(repr, unknown)))
        names = ["time"] + [c for c in columns if c != "time"]
    fmts = []
    for n in names:
        kind = data.dtype[n].kind
        fmts.append("%.17g" if kind == "f" else "%d")
    table = np.empty((len(data), len(names)), dtype=object)
    for j, n in enumerate(names):
        col = data[n]
        table[:, j] = col.astype(np.int64) if col.dtype.kind == "b" else col
    with atomic_file(path, "w", newline="\n") as f:
        f.write(",".join('"%s"' % n for n in names) + "\n")
        if len(data):
            np.savetxt(f, table, fmt=fmts, delimiter=",")
    if sidecar:
        meta = {
            "status": result.status,
            "message": result.message,
            "algorithm": result.algorithm,
            "step": result.step,
            "accepted_steps": result.accepted_steps,
            "rejected_steps": result.rejected_steps,
            "columns": {
                n: {
                    "unit": result.columns[n].unit,
                    "description": result.columns[n].description,
                    "component": result.columns[n].component,
                    "variable": result.columns[n].variable,
                    "causality": result.columns[n].causality,
                    "type": result.columns[n].type,
                }
                for n in names
            },
        }
        write_atomic(Path(str(path) + ".json"), json.dumps(meta, indent=1) + "\n")
    return path


# ---------------------------------------------------------------------------
# FMU extraction, cached per file version

_EXTRACTED = {}  # (path, mtime_ns, size) -> folder
_EXTRACT_LOCK = threading.Lock()
_LEAKED = []  # instances after fmi2Fatal: never freed, their callbacks kept alive


def _extract(path):
    from fmpy import extract

    path = Path(path).resolve()
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    with _EXTRACT_LOCK:
        folder = _EXTRACTED.get(key)
        if folder is None or not Path(folder).is_dir():
            folder = tempfile.mkdtemp(prefix="moto_cosim_fmu_")
            try:
                extract(str(path), folder)
            except BaseException:
                shutil.rmtree(folder, ignore_errors=True)
                raise
            _EXTRACTED[key] = folder
        return folder


def _forget(path):
    """Remove the extraction of ``path`` (an FMU that cannot be loaded)."""
    path = Path(path).resolve()
    with _EXTRACT_LOCK:
        for key in [k for k in _EXTRACTED if k[0] == str(path)]:
            shutil.rmtree(_EXTRACTED.pop(key), ignore_errors=True)


def clear_cache():
    """Remove the extracted FMUs (they are also removed at interpreter exit)."""
    with _EXTRACT_LOCK:
        for folder in _EXTRACTED.values():
            shutil.rmtree(folder, ignore_errors=True)
        _EXTRACTED.clear()


atexit.register(clear_cache)


# ---------------------------------------------------------------------------
# raw FMI entry points

_VALUE = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t,
                          ctypes.c_void_p)
_DO_STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                            ctypes.c_int)
_STATE = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)

#: FMI type -> (ctypes element type, numpy dtype of the recorded column, getter, setter)
_TYPES = {
    "Real": (ctypes.c_double, np.float64, "fmi2GetReal", "fmi2SetReal"),
    "Integer": (ctypes.c_int, np.int32, "fmi2GetInteger", "fmi2SetInteger"),
    "Enumeration": (ctypes.c_int, np.int32, "fmi2GetInteger", "fmi2SetInteger"),
    "Boolean": (ctypes.c_int, np.bool_, "fmi2GetBoolean", "fmi2SetBoolean"),
    "String": (ctypes.c_char_p, None, "fmi2GetString", "fmi2SetString"),
}


_LOG_SINKS = {}  # componentEnvironment -> deque of log lines
_LOG_IDS = itertools.count(1)
_LOGGER = []  # the one fmi2CallbackLoggerTYPE object, created on first use, kept forever


def _log_message(env, instance, status, category, message):
    """The FMU logger: append to the instance's log, or print when it is not ours."""
    try:
        sink = _LOG_SINKS.get(env)
        if sink is None:
            from fmpy.fmi1 import printLogMessage

            printLogMessage(env, instance, status, category, message)
            return
        text = message.decode("utf-8", "replace") if message else ""
        cat = category.decode("utf-8", "replace") if category else ""
        sink.append("[%s] %s: %s" % (_status_name(status)[4:].upper(), cat, text))
    except Exception:  # a logger must never raise into the FMU
        pass


def _logger():
    if not _LOGGER:
        from fmpy.fmi2 import fmi2CallbackLoggerTYPE

        _LOGGER.append(fmi2CallbackLoggerTYPE(_log_message))
    return _LOGGER[0]


def _entry(dll, name, proto):
    """A ctypes function for ``dll``'s ``name`` with our own argument types."""
    return proto(ctypes.cast(getattr(dll, name), ctypes.c_void_p).value)


class _Stop(Exception):
    """Internal: a component failed; carries the MasterError (and, for a
    discarded step, the outcome read at that moment, see _discard_outcome)."""

    def __init__(self, error, outcome=None):
        super().__init__(str(error))
        self.error = error
        self.outcome = outcome


class _Instance:
    """One component at run time: the fmpy slave and its raw entry points."""

    def __init__(self, index, rc, log_on):
        from fmpy import calloc, free
        from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE,
                               fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions)
        from fmpy.logging import addLoggerProxy

        self.index = index
        self.name = rc.name
        self.rc = rc
        self.log = deque(maxlen=_LOG_KEEP)
        self.fatal = False
        self.instantiated = False
        self.fmu = None
        self.c = None

        # fmpy's logger proxy (which formats the variadic message) keeps ONE Python logger
        # for the whole process: a single module-level logger dispatches on the
        # componentEnvironment pointer, which is unique per instance.
        self.env = next(_LOG_IDS)
        _LOG_SINKS[self.env] = self.log
        cb = fmi2CallbackFunctions()
        cb.logger = _logger()
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = self.env
        addLoggerProxy(ctypes.byref(cb))
        self.callbacks = cb

        md = rc.md
        cwd = os.getcwd()
        try:
            folder = _extract(rc.source)
            self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder,
                                 modelIdentifier=md.coSimulation.modelIdentifier,
                                 instanceName=rc.name)
        except Exception as exc:  # fmpy raises plain Exception for a missing binary
            os.chdir(cwd)  # fmpy changes to the binary's folder and stays there on failure
            _forget(rc.source)
            _LOG_SINKS.pop(self.env, None)
            raise _Stop(MasterError(self.name, "fmi2Instantiate", 3, self.log,
                                    detail="cannot load the FMU %s: %s"
                                    % (rc.source, " ".join(str(exc).split())))) from None
        try:
            self.fmu.instantiate(callbacks=cb, loggingOn=log_on)
        except Exception:
            _LOG_SINKS.pop(self.env, None)
            self.fmu.freeLibrary()
            self.fmu = None
            raise _Stop(MasterError(self.name, "fmi2Instantiate", 3, self.log,
                                    detail="the FMU returned no instance")) from None
        _dedupe_sys_path(folder)
        self.instantiated = True
        self.initialized = False
        self.errored = False
        self.c = self.fmu.component
        dll = self.fmu.dll
        self.get = {}
        self.set = {}
        for vtype, (_, _, getter, setter) in _TYPES.items():
            self.get[vtype] = _entry(dll, getter, _VALUE)
            self.set[vtype] = _entry(dll, setter, _VALUE)
        self.do_step = _entry(dll, "fmi2DoStep", _DO_STEP)
        self.can_state = bool(md.coSimulation.canGetAndSetFMUstate)
        if self.can_state:
            self.get_state = _entry(dll, "fmi2GetFMUstate", _STATE)
            self.set_state = _entry(dll, "fmi2SetFMUstate", _STATE)
            self.free_state = _entry(dll, "fmi2FreeFMUstate", _STATE)

    def error(self, function, status, t, detail=None):
        if status >= 4:
            self.fatal = True
        elif status == 3:
            self.errored = True
        return MasterError(self.name, function, status, list(self.log)[-_LOG_REPORT:], t, detail)

    def call(self, function, *args, t=None):
        """Call an fmpy high-level method; turn its exception into MasterError."""
        from fmpy.fmi1 import FMICallException

        try:
            return getattr(self.fmu, function)(*args)
        except FMICallException as exc:
            raise _Stop(self.error(exc.function, exc.status, t)) from None

    def reuse(self, index, rc):
        """Serve component ``rc`` of a new run (an instance from an InstanceCache)."""
        self.index = index
        self.rc = rc
        self.log.clear()
        self.initialized = False
        self.errored = False

    def release(self):
        """Terminate and fmi2Reset the instance; True if it can serve another run."""
        if self.fmu is None or self.fatal or self.errored or not self.instantiated:
            return False
        functions = self.fmu._functions
        if self.initialized and functions["fmi2Terminate"](self.c) > 1:
            return False
        self.initialized = False
        return functions["fmi2Reset"](self.c) <= 1

    def close(self):
        """Terminate and free the instance (not after fmi2Fatal)."""
        if self.fmu is None:
            return
        if self.fatal:
            _LEAKED.append((self.fmu, self.callbacks))
            self.fmu = None
            return
        _LOG_SINKS.pop(self.env, None)
        try:
            if self.instantiated:
                if self.initialized and not self.errored:
                    self.fmu._functions["fmi2Terminate"](self.c)
                self.fmu.fmi2FreeInstance(self.c)
        finally:
            self.instantiated = False
            try:
                self.fmu.freeLibrary()
            finally:
                self.fmu = None


def _dedupe_sys_path(folder):
    """pythonfmu puts the FMU's resources folder first on sys.path at every
    instantiation; keep one entry per folder so repeated runs do not grow it."""
    import sys

    resources = str(Path(folder, "resources"))
    while sys.path and sys.path[0] == resources and sys.path.count(resources) > 1:
        del sys.path[0]


class InstanceCache:
    """FMU instances kept between calls of :func:`simulate`, reset instead of freed.

    fmi2Instantiate loads the FMU's binary and, for a pythonfmu FMU, imports
    its Python module; a caller that runs many short simulations of the same
    FMUs (a sweep worker) passes one cache to every call. At the end of a run
    each instance is terminated, reset with fmi2Reset and kept; the next run
    of a component with the same FMU file (path, modification time, size),
    the same component name and the same logging flag takes it instead of
    instantiating. The run then sets its parameters as usual, so a reused
    instance behaves as a new one. An instance that returned fmi2Error or
    fmi2Fatal, or whose reset failed, is never kept.

    Not thread-safe: one cache per thread. :meth:`close` (or leaving a
    ``with`` block) frees the idle instances.
    """

    def __init__(self):
        self._idle = {}

    def __len__(self):
        """Number of idle instances."""
        return sum(len(v) for v in self._idle.values())

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @staticmethod
    def _key(rc, log_on):
        path = Path(rc.source).resolve()
        st = path.stat()
        return (str(path), st.st_mtime_ns, st.st_size, rc.name, bool(log_on))

    def _take(self, rc, log_on):
        idle = self._idle.get(self._key(rc, log_on))
        return idle.pop() if idle else None

    def _put(self, inst):
        self._idle.setdefault(inst.cache_key, []).append(inst)

    def close(self):
        """Free every idle instance."""
        idle, self._idle = self._idle, {}
        for instances in idle.values():
            for inst in instances:
                inst.close()


def _buffer(ctype, n):
    return (ctype * max(n, 1))()


def _vr_array(vrs):
    return (ctypes.c_uint * max(len(vrs), 1))(*vrs)


class _Run:
    """Everything prepared for one call of :func:`simulate`."""

    def __init__(self, resolved, outputs, loop_tolerance, loop_max_iterations):
        self.resolved = resolved
        self.names = list(resolved.components)
        self.index = {n: i for i, n in enumerate(self.names)}
        self.loop_tolerance = loop_tolerance
        self.loop_max_iterations = loop_max_iterations
        self.instances = []
        self.nrows = 0
        self.loop_iterations = 0
        self._analyse()
        self._columns(outputs)

    # -- structure -------------------------------------------------------

    def _analyse(self):
        """Feedthrough graph, its topological order and the algebraic loops."""
        rs = self.resolved
        connected_inputs = {}
        for rconn in rs.connections:
            connected_inputs[(rconn.end.name, rconn.end_variable.name)] = rconn
        # nodes: ('out'|'in', component, variable)
        succ = {}
        nodes = []

        def add(node):
            if node not in succ:
                succ[node] = []
                nodes.append(node)

        for rconn in rs.connections:
            src = ("out", rconn.start.name, rconn.start_variable.name)
            dst = ("in", rconn.end.name, rconn.end_variable.name)
            add(src)
            add(dst)
            succ[src].append(dst)
        self.feedthrough = {}
        for name, rc in rs.components.items():
            for out in rc.outputs:
                deps = [d for d in rc.dependencies(out) if (name, d) in connected_inputs]
                self.feedthrough[(name, out.name)] = rc.dependencies(out)
                onode = ("out", name, out.name)
                for d in deps:
                    inode = ("in", name, d)
                    add(inode)
                    add(onode)
                    succ[inode].append(onode)
        # Kahn's algorithm, ties in insertion order (stable)
        indeg = {n: 0 for n in nodes}
        for n in nodes:
            for m in succ[n]:
                indeg[m] += 1
        order = []
        ready = deque(n for n in nodes if indeg[n] == 0)
        while ready:
            n = ready.popleft()
            order.append(n)
            for m in succ[n]:
                indeg[m] -= 1
                if indeg[m] == 0:
                    ready.append(m)
        self.loops = []
        if len(order) < len(nodes):
            self.loops = _cycles(succ, [n for n in nodes if indeg[n] > 0])
        rank = {n: i for i, n in enumerate(order)}
        # output levels: 0 without connected feedthrough, else 1 + max level of its inputs' sources
        level = {}
        for n in order:
            if n[0] == "out":
                lv = 0
                rc = rs.components[n[1]]
                var = rc.variables[n[2]]
                for d in rc.dependencies(var):
                    rconn = connected_inputs.get((n[1], d))
                    if rconn is not None:
                        src = ("out", rconn.start.name, rconn.start_variable.name)
                        lv = max(lv, level.get(src, 0) + 1)
                level[n] = lv
        self.connected_inputs = connected_inputs
        self.transfer_level = [
            level.get(("out", r.start.name, r.start_variable.name), 0) for r in rs.connections
        ]
        # gauss-seidel step order: components with an output that depends on no connected
        # input first (insertion order), then by the topological rank of their first output
        key = {}
        big = len(order) + 1
        for name, rc in rs.components.items():
            outs = rc.outputs
            if not outs:
                key[name] = (2, 0, self.index[name])
            elif any(not any((name, d) in connected_inputs for d in self.feedthrough[(name, v.name)])
                     for v in outs):
                key[name] = (0, 0, self.index[name])
            else:
                key[name] = (1, min(rank.get(("out", name, v.name), big) for v in outs),
                             self.index[name])
        self.step_order = sorted(self.names, key=key.__getitem__)

    def _columns(self, outputs):
        rs = self.resolved
        if outputs is None:
            chosen = [(name, v) for name, rc in rs.components.items() for v in rc.outputs
                      if v.type != "String"]
        else:
            if isinstance(outputs, str):
                outputs = [outputs]
            wanted = []
            problems = []
            for item in outputs:
                if not isinstance(item, str) or "." not in item:
                    problems.append("output %r must be written 'component.variable'" % (item,))
                    continue
                cname, vname = item.split(".", 1)
                rc = rs.components.get(cname)
                if rc is None:
                    problems.append("output %r: no component named %r" % (item, cname))
                    continue
                var = rc.variables.get(vname)
                if var is None:
                    problems.append("output %r: component %r has no variable %r"
                                    % (item, cname, vname))
                    continue
                if var.type == "String":
                    problems.append("output %r: String variables cannot be recorded" % item)
                    continue
                wanted.append((cname, vname))
            if problems:
                raise ValueError("; ".join(problems))
            wanted = set(wanted)
            chosen = [(name, v) for name, rc in rs.components.items()
                      for v in rc.md.modelVariables if (name, v.name) in wanted]
        self.recorded = chosen
        cols = {"time": Column("time", None, None, "s", "simulation time", "independent",
                               "Real")}
        for name, v in chosen:
            key = "%s.%s" % (name, v.name)
            unit = v.unit or (v.declaredType.unit if v.declaredType is not None and
                              v.declaredType.unit else "")
            cols[key] = Column(key, name, v.name, unit or "", v.description or "",
                               v.causality, v.type)
        self.column_info = cols

    # -- set-up ------------------------------------------------------------

    def instantiate(self, log_on, cache=None):
        self.cache = cache
        for i, name in enumerate(self.names):
            rc = self.resolved.components[name]
            self.instances.append(None)
            inst = None if cache is None else cache._take(rc, log_on)
            if inst is None:
                inst = _Instance(i, rc, log_on)
                inst.cache_key = None if cache is None else cache._key(rc, log_on)
            else:
                inst.reuse(i, rc)
            self.instances[i] = inst

    def set_parameters(self, t0, stop):
        for inst in self.instances:
            inst.call("setupExperiment", None, t0, stop, t=t0)
            for var, value in inst.rc.parameters:
                setter = {"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger",
                          "Boolean": "setBoolean", "String": "setString"}[var.type]
                inst.call(setter, [var.valueReference], [value], t=t0)

    def prepare(self):
        """Transfers, recorders and step lists (after instantiation)."""
        rs = self.resolved
        inst = {i.name: i for i in self.instances}
        # transfers grouped per (level, source, destination, type): one get + one set each
        groups = {}
        for rconn, lv in zip(rs.connections, self.transfer_level):
            vtype = "Integer" if rconn.start_variable.type == "Enumeration" else \
                rconn.start_variable.type
            key = (lv, rconn.start.name, rconn.end.name, vtype)
            groups.setdefault(key, []).append(rconn)
        self.transfers = []
        for key in sorted(groups, key=lambda k: (k[0], self.index[k[1]], self.index[k[2]])):
            lv, sname, dname, vtype = key
            conns = groups[key]
            n = len(conns)
            src, dst = inst[sname], inst[dname]
            svr = _vr_array([c.start_variable.valueReference for c in conns])
            dvr = _vr_array([c.end_variable.valueReference for c in conns])
            buf = _buffer(_TYPES[vtype][0], n)
            self.transfers.append(_Transfer(lv, src, dst, vtype, n, svr, dvr, buf,
                                            [c.connection for c in conns]))
        # record plan: per component and type, contiguous columns
        self.real_cols = []
        self.int_cols = []
        plan = {}
        for name, var in self.recorded:
            vtype = "Integer" if var.type == "Enumeration" else var.type
            plan.setdefault((name, vtype), []).append(var)
        self.record_plan = []
        for (name, vtype), variables in plan.items():
            kind = "Real" if vtype == "Real" else "Int"
            target = self.real_cols if kind == "Real" else self.int_cols
            offset = len(target)
            target.extend("%s.%s" % (name, v.name) for v in variables)
            vrs = _vr_array([v.valueReference for v in variables])
            self.record_plan.append((inst[name], kind, vtype, vrs, len(variables), offset))
        self.n_real = len(self.real_cols)
        self.n_int = len(self.int_cols)

    def allocate(self, rows):
        self.capacity = rows
        self.time_rec = np.empty(rows)
        self.real_rec = np.zeros((rows, max(self.n_real, 1)))
        self.int_rec = np.zeros((rows, max(self.n_int, 1)), dtype=np.int32)
        self._addresses()

    def grow(self):
        rows = 2 * self.capacity
        for attr in ("time_rec", "real_rec", "int_rec"):
            old = getattr(self, attr)
            new = np.zeros((rows,) + old.shape[1:], dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, attr, new)
        self.capacity = rows
        self._addresses()

    def _addresses(self):
        self.record_ops = []
        for inst, kind, vtype, vrs, n, offset in self.record_plan:
            if kind == "Real":
                base = self.real_rec.ctypes.data + 8 * offset
                stride = 8 * self.real_rec.shape[1]
            else:
                base = self.int_rec.ctypes.data + 4 * offset
                stride = 4 * self.int_rec.shape[1]
            self.record_ops.append((inst.get[vtype], inst.c, ctypes.addressof(vrs), n, base,
                                    stride, inst))

    # -- primitives --------------------------------------------------------

    def record(self, k, t):
        """Record row k at time t (outputs as they are now)."""
        if k >= self.capacity:
            self.grow()
        self.time_rec[k] = t
        for get, c, vrs, n, base, stride, inst in self.record_ops:
            st = get(c, vrs, n, base + k * stride)
            if st > 1:
                raise _Stop(inst.error(_getter_name(get, inst), st, t))
        self.nrows = k + 1

    def propagate(self, t, transfers=None):
        """Set inputs from their sources in dependency order (fixed-point on loops)."""
        transfers = self.transfers if transfers is None else transfers
        if self.loops:
            return self._iterate(t, transfers)
        _move(transfers, t)

    def _iterate(self, t, transfers):
        tol = self.loop_tolerance
        previous = None
        for iteration in range(self.loop_max_iterations):
            values = []
            for tr in transfers:
                st = tr.get(tr.src_c, tr.svr_a, tr.n, tr.buf_a)
                if st > 1:
                    raise _Stop(tr.src.error(_TYPES[tr.vtype][2], st, t))
                values.extend(tr.buf[: tr.n])
                st = tr.set(tr.dst_c, tr.dvr_a, tr.n, tr.buf_a)
                if st > 1:
                    raise _Stop(tr.dst.error(_TYPES[tr.vtype][3], st, t))
            if previous is not None and all(
                _close(a, b, tol) for a, b in zip(values, previous)
            ):
                self.loop_iterations = max(self.loop_iterations, iteration + 1)
                return
            previous = values
        raise AlgebraicLoopError(
            self.loops[0],
            " did not converge to %g in %d iterations at t = %.12g s"
            % (tol, self.loop_max_iterations, t),
        )

    def step_all(self, t, h):
        for inst in self.instances:
            st = inst.do_step(inst.c, t, h, 1)
            if st > 1:
                raise _Stop(inst.error("fmi2DoStep", st, t))

    # -- states for rollback -------------------------------------------------

    def save(self, t):
        states = []
        for inst in self.instances:
            s = ctypes.c_void_p()
            st = inst.get_state(inst.c, ctypes.addressof(s))
            if st > 1:
                self.free(states)
                raise _Stop(inst.error("fmi2GetFMUstate", st, t))
            states.append(s)
        return states

    def restore(self, states, t):
        for inst, s in zip(self.instances, states):
            st = inst.set_state(inst.c, s.value)
            if st > 1:
                raise _Stop(inst.error("fmi2SetFMUstate", st, t))

    def free(self, states):
        for inst, s in zip(self.instances, states):
            if s.value and not inst.fatal:
                inst.free_state(inst.c, ctypes.addressof(s))

    def close(self):
        errors = []
        cache = getattr(self, "cache", None)
        for inst in self.instances:
            if inst is None:
                continue
            try:
                if cache is not None and inst.release():
                    cache._put(inst)
                else:
                    inst.close()
            except Exception as exc:  # pragma: no cover - freeing must not hide the result
                errors.append(exc)
        self.instances = []
        return errors

    # -- result --------------------------------------------------------------

    def data(self):
        n = self.nrows
        dtype = [("time", np.float64)]
        for name, var in self.recorded:
            dtype.append(("%s.%s" % (name, var.name), _TYPES[var.type][1]))
        out = np.empty(n, dtype=dtype)
        out["time"] = self.time_rec[:n]
        for j, key in enumerate(self.real_cols):
            out[key] = self.real_rec[:n, j]
        for j, key in enumerate(self.int_cols):
            out[key] = self.int_rec[:n, j]
        return out


def _getter_name(getter, inst):
    """FMI name of one of ``inst``'s raw getters (for error messages)."""
    for vtype, fn in inst.get.items():
        if fn is getter:
            return _TYPES[vtype][2]
    return "fmi2Get"


def _close(a, b, tol):
    if isinstance(a, bytes) or isinstance(b, bytes):
        return a == b
    return abs(a - b) <= tol * max(1.0, abs(a))


class _Transfer:
    """One get + set of values from a source component to a destination."""

    __slots__ = ("level", "src", "dst", "vtype", "n", "svr", "dvr", "buf", "connections",
                 "get", "set", "src_c", "dst_c", "svr_a", "dvr_a", "buf_a")

    def __init__(self, level, src, dst, vtype, n, svr, dvr, buf, connections):
        self.level = level
        self.src = src
        self.dst = dst
        self.vtype = vtype
        self.n = n
        self.svr = svr
        self.dvr = dvr
        self.buf = buf
        self.connections = connections
        self.get = src.get[vtype]
        self.set = dst.set[vtype]
        self.src_c = src.c
        self.dst_c = dst.c
        self.svr_a = ctypes.addressof(svr)
        self.dvr_a = ctypes.addressof(dvr)
        self.buf_a = ctypes.addressof(buf)


def _cycles(succ, nodes):
    """One cycle per strongly connected component among ``nodes`` (Tarjan)."""
    nodeset = set(nodes)
    index = {}
    low = {}
    stack = []
    on = set()
    sccs = []
    counter = [0]

    def strong(v):
        work = [(v, iter([m for m in succ[v] if m in nodeset]))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        while work:
            node, it = work[-1]
            advanced = False
            for m in it:
                if m not in index:
                    index[m] = low[m] = counter[0]
                    counter[0] += 1
                    stack.append(m)
                    on.add(m)
                    work.append((m, iter([x for x in succ[m] if x in nodeset])))
                    advanced = True
                    break
                if m in on:
                    low[node] = min(low[node], index[m])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == node:
                        break
                if len(comp) > 1 or node in succ[node]:
                    sccs.append(comp)

    for v in nodes:
        if v not in index:
            strong(v)
    loops = []
    for comp in sccs:
        members = set(comp)
        start = min(comp, key=nodes.index)
        # shortest cycle through ``start`` inside its component (breadth first)
        parent = {start: None}
        queue = deque([start])
        end = None
        while queue and end is None:
            node = queue.popleft()
            for m in succ[node]:
                if m == start:
                    end = node
                    break
                if m in members and m not in parent:
                    parent[m] = node
                    queue.append(m)
        path = []
        node = end
        while node is not None:
            path.append(node)
            node = parent[node]
        path.reverse()
        loops.append(["%s.%s" % (n[1], n[2]) for n in path])
    return loops


# ---------------------------------------------------------------------------
# the simulate function


def _number(name, value, positive=True):
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError("%s must be a number, got %r" % (name, value)) from None
    if not math.isfinite(value) or (positive and not value > 0.0):
        raise ValueError("%s must be a %sfinite number, got %r"
                         % (name, "positive " if positive else "", value))
    return value


def simulate(system, stop_time=None, step=None, algorithm=None, outputs=None, start_time=None,
             parameters=None, adaptive=False, rtol=1e-6, atol=1e-8, min_step=None,
             max_step=None, initial_step=None, error_outputs=None, loop_tolerance=None,
             loop_max_iterations=100, on_error="raise", timeout=None, fmu_logging=True,
             cache=None):
    """Co-simulate a system of FMI 2.0 co-simulation FMUs.

    Parameters
    ----------
    system : System or str or Path
        The system, or an SSP file for :func:`moto_cosim.ssp.read_system`.
    stop_time : float or None
        End time, s (default: the system's experiment).
    step : float or None
        Macro step h, s (default: the system's experiment); with
        ``adaptive`` the initial step if ``initial_step`` is None.
        ``stop_time - start_time`` must be a whole number of steps.
    algorithm : {'sampled', 'jacobi', 'gauss-seidel'} or None
        Coupling scheme (see the module documentation); default: the
        system's experiment, else 'sampled'.
    outputs : list of str or None
        'component.variable' names to record (any causality; not String);
        default every output of every component. Columns come in component
        order, then model-description order.
    start_time : float or None
        t0, s (default: the system's experiment, 0).
    parameters : dict or None
        'component.variable' -> value, on top of the system's parameters.
    adaptive : bool
        Error-controlled macro step by step doubling (sampled only; every
        FMU must support fmi2GetFMUstate/fmi2SetFMUstate).
    rtol, atol : float
        Local tolerances of the adaptive step (>= 0, not both 0).
    min_step, max_step, initial_step : float or None
        Bounds and first value of the adaptive step, s (defaults:
        ``(stop - t0) * 1e-6``, ``stop - t0``, ``step`` or
        ``(stop - t0) / 100``).
    error_outputs : list of str or None
        Real variables the adaptive error is measured on (default: the Real
        outputs without direct feedthrough).
    loop_tolerance : float or None
        Solve algebraic loops by fixed-point iteration to this tolerance
        (relative to max(1, |value|)); None refuses them.
    loop_max_iterations : int
        Iterations allowed per propagation before the loop is declared
        divergent.
    on_error : {'raise', 'return'}
        On fmi2Error/fmi2Fatal, raise :class:`MasterError` (with
        ``exc.result``) or return the partial result with status 'error'.
    timeout : float or None
        Wall-clock seconds after which the run stops with status
        'interrupted'.
    fmu_logging : bool
        Instantiate the FMUs with logging on (their messages are kept in
        ``Result.logs`` and in errors).
    cache : InstanceCache or None
        Take the instances from this cache and return them to it, reset,
        at the end (default: instantiate and free them).

    Returns
    -------
    Result

    Raises
    ------
    SystemDefinitionError
        (a ValueError) for a system that cannot run, including an algebraic
        loop without ``loop_tolerance`` -- before anything is instantiated.
    AlgebraicLoopError
        (a SystemDefinitionError) also when the fixed-point iteration of a
        loop does not converge in ``loop_max_iterations``.
    ValueError
        For bad arguments.
    MasterError
        For an FMU error with ``on_error='raise'``.
    """
    if not isinstance(system, System):
        system = read_system(system)
    exp = system.experiment
    algorithm = algorithm or exp.algorithm or "sampled"
    if algorithm not in ALGORITHMS:
        raise ValueError("algorithm must be one of %s, got %r" % (", ".join(ALGORITHMS),
                                                                   algorithm))
    if on_error not in ("raise", "return"):
        raise ValueError("on_error must be 'raise' or 'return', got %r" % (on_error,))
    t0 = _number("start_time", exp.start_time if start_time is None else start_time,
                 positive=False)
    stop = exp.stop_time if stop_time is None else stop_time
    if stop is None:
        raise ValueError("no stop time: pass stop_time or set the system's experiment")
    stop = _number("stop_time", stop, positive=False)
    if not stop > t0:
        raise ValueError("stop_time %r must be greater than start_time %r" % (stop, t0))
    h = exp.step if step is None else step
    span = stop - t0
    if adaptive:
        if algorithm != "sampled":
            raise ValueError("adaptive stepping is implemented for algorithm='sampled' only, "
                             "got %r" % algorithm)
        rtol = _number("rtol", rtol, positive=False)
        atol = _number("atol", atol, positive=False)
        if rtol < 0 or atol < 0 or rtol + atol == 0:
            raise ValueError("rtol and atol must be >= 0 and not both 0, got %r, %r"
                             % (rtol, atol))
        min_step = _number("min_step", span * 1e-6 if min_step is None else min_step)
        max_step = _number("max_step", span if max_step is None else max_step)
        if min_step > max_step:
            raise ValueError("min_step %r exceeds max_step %r" % (min_step, max_step))
        if initial_step is None:
            initial_step = h if h is not None else span / 100.0
        initial_step = min(max(_number("initial_step", initial_step), min_step), max_step)
        n_steps = None
    else:
        if h is None:
            raise ValueError("no macro step: pass step or set the system's experiment")
        h = _number("step", h)
        n_steps = int(round(span / h))
        if n_steps < 1 or abs(n_steps * h - span) > 1e-9 * max(1.0, abs(stop), abs(t0)):
            raise ValueError("stop_time - start_time = %r s is not a whole number of steps "
                             "h = %r s" % (span, h))
    if cache is not None and not isinstance(cache, InstanceCache):
        raise ValueError("cache must be an InstanceCache or None, got %r" % (cache,))
    if loop_tolerance is not None:
        loop_tolerance = _number("loop_tolerance", loop_tolerance)
    if timeout is not None:
        timeout = _number("timeout", timeout)
    loop_max_iterations = int(loop_max_iterations)
    if loop_max_iterations < 2:
        raise ValueError("loop_max_iterations must be >= 2, got %r" % loop_max_iterations)

    resolved = system.resolve(parameters)
    run = _Run(resolved, outputs, loop_tolerance, loop_max_iterations)
    if run.loops and loop_tolerance is None:
        raise AlgebraicLoopError(run.loops[0], " (a cycle of direct feedthrough; pass "
                                 "loop_tolerance to solve it by fixed-point iteration)")
    if adaptive:
        not_state = [n for n, rc in resolved.components.items()
                     if not rc.md.coSimulation.canGetAndSetFMUstate]
        if not_state:
            raise SystemDefinitionError(
                "adaptive stepping needs fmi2GetFMUstate/fmi2SetFMUstate; component%s %s "
                "cannot" % ("s" if len(not_state) > 1 else "", ", ".join(map(repr, not_state))))
        error_vars = _error_variables(run, resolved, error_outputs)

    status, message, failure = "completed", "", None
    run.counts = [0, 0, 0]  # accepted, rejected, forced: kept up to date by the loops
    watch = _Watch(timeout)
    try:
        try:
            watch.start()
            run.instantiate(bool(fmu_logging), cache)
            run.set_parameters(t0, stop)
            run.prepare()
            run.allocate(n_steps + 1 if n_steps is not None else 1024)
            for inst in run.instances:
                inst.call("enterInitializationMode", t=t0)
            run.propagate(t0)
            for inst in run.instances:
                inst.call("exitInitializationMode", t=t0)
                inst.initialized = True
            if adaptive:
                _run_adaptive(run, t0, stop, initial_step, min_step, max_step,
                              rtol, atol, error_vars, watch)
            else:
                _LOOPS[algorithm](run, t0, h, n_steps, watch)
            t_end = float(run.time_rec[run.nrows - 1])
            message = "completed at t = %.12g s" % t_end
            if run.loops:
                message += " (algebraic loop solved in <= %d iterations)" % run.loop_iterations
        except _Stop as stop_exc:
            failure = stop_exc.error
            if failure.status == 2 and failure.function == "fmi2DoStep":
                status = stop_exc.outcome or _discard_outcome(run)
                last = run.time_rec[run.nrows - 1] if run.nrows else t0
                message = "%s: %s; the result ends at t = %.12g s" % (
                    "step discarded" if status == "discarded" else
                    "%s (a component's output %r is true)"
                    % (status, _OUTCOME_FLAGS[status]), failure, last)
            else:
                status = "error"
                message = str(failure)
        except _Interrupted as exc:
            status, message = "interrupted", str(exc)
        except KeyboardInterrupt:
            status, message = "interrupted", "interrupted by the user (KeyboardInterrupt)"
        finally:
            watch.stop()
        if not adaptive:
            run.counts = [max(run.nrows - 1, 0), 0, 0]
        counts = run.counts
        result = Result(
            run.data() if hasattr(run, "time_rec") else _empty(run),
            run.column_info, status, message, algorithm, None if adaptive else h,
            accepted_steps=counts[0], rejected_steps=counts[1], forced_steps=counts[2],
            failure=failure,
            logs={i.name: list(i.log) for i in run.instances if i is not None},
        )
    finally:
        run.close()
    if failure is not None:
        failure.result = result
        if status == "error" and on_error == "raise":
            raise failure
    return result


def _empty(run):
    dtype = [("time", np.float64)] + [("%s.%s" % (n, v.name), _TYPES[v.type][1])
                                      for n, v in run.recorded]
    return np.empty(0, dtype=dtype)


class _Interrupted(Exception):
    pass


class _Watch:
    """What stops a run at a communication point: Ctrl-C and the timeout.

    :meth:`start` replaces Python's default SIGINT handler (main thread only)
    by one that sets :attr:`signalled`; the loops call :meth:`check` after
    recording a row. A second SIGINT raises KeyboardInterrupt as usual.
    :meth:`stop` puts the previous handler back.
    """

    def __init__(self, timeout):
        self.deadline = None if timeout is None else _time.monotonic() + timeout
        self.signalled = False
        self._installed = False

    def _on_sigint(self, signum, frame):
        if self.signalled:
            signal.default_int_handler(signum, frame)
        self.signalled = True

    def start(self):
        if (threading.current_thread() is threading.main_thread()
                and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
            signal.signal(signal.SIGINT, self._on_sigint)
            self._installed = True

    def stop(self):
        if self._installed:
            signal.signal(signal.SIGINT, signal.default_int_handler)
            self._installed = False

    def check(self, t):
        """Raise _Interrupted at time ``t`` after Ctrl-C or past the deadline."""
        if self.signalled:
            raise _Interrupted("interrupted by the user (Ctrl-C) at t = %.12g s" % t)
        if self.deadline is not None and _time.monotonic() > self.deadline:
            raise _Interrupted("timeout: stopped at t = %.12g s" % t)


#: Status of a run whose step was discarded -> the Boolean output that says so.
_OUTCOME_FLAGS = {"fell": "fallen", "diverged": "diverged"}


def _discard_outcome(run):
    """'fell' or 'diverged' when a component has that Boolean output true now, else
    'discarded'."""
    for status, flag in _OUTCOME_FLAGS.items():
        for inst in run.instances:
            var = inst.rc.variables.get(flag)
            if var is None or var.type != "Boolean" or var.causality != "output" or inst.fatal:
                continue
            value = ctypes.c_int(0)
            vr = _vr_array([var.valueReference])
            if inst.get["Boolean"](inst.c, ctypes.addressof(vr), 1,
                                   ctypes.addressof(value)) <= 1 and value.value:
                return status
    return "discarded"


def _loop_sampled(run, t0, h, n_steps, watch):
    record = run.record
    propagate = run.propagate
    steps = [(inst.do_step, inst.c, inst) for inst in run.instances]
    for k in range(n_steps + 1):
        t = t0 + k * h
        propagate(t)
        record(k, t)
        if watch.signalled:
            watch.check(t)
        if k == n_steps:
            break
        for do_step, c, inst in steps:
            st = do_step(c, t, h, 1)
            if st > 1:
                raise _Stop(inst.error("fmi2DoStep", st, t))
        if not k & 255:
            watch.check(t)


def _loop_jacobi(run, t0, h, n_steps, watch):
    record = run.record
    steps = [(inst.do_step, inst.c, inst) for inst in run.instances]
    transfers = run.transfers
    run.propagate(t0)
    record(0, t0)
    for k in range(n_steps):
        t = t0 + k * h
        for do_step, c, inst in steps:
            st = do_step(c, t, h, 1)
            if st > 1:
                raise _Stop(inst.error("fmi2DoStep", st, t))
        t1 = t0 + (k + 1) * h
        for tr in transfers:  # gather every exchanged value first ...
            st = tr.get(tr.src_c, tr.svr_a, tr.n, tr.buf_a)
            if st > 1:
                raise _Stop(tr.src.error(_TYPES[tr.vtype][2], st, t1))
        record(k + 1, t1)
        if watch.signalled:
            watch.check(t1)
        for tr in transfers:  # ... then set them all
            st = tr.set(tr.dst_c, tr.dvr_a, tr.n, tr.buf_a)
            if st > 1:
                raise _Stop(tr.dst.error(_TYPES[tr.vtype][3], st, t1))
        if not k & 255:
            watch.check(t)


def _move(transfers, t):
    """Copy each transfer's source values to its destination (one get, one set)."""
    for tr in transfers:
        st = tr.get(tr.src_c, tr.svr_a, tr.n, tr.buf_a)
        if st > 1:
            raise _Stop(tr.src.error(_TYPES[tr.vtype][2], st, t))
        st = tr.set(tr.dst_c, tr.dvr_a, tr.n, tr.buf_a)
        if st > 1:
            raise _Stop(tr.dst.error(_TYPES[tr.vtype][3], st, t))


def _loop_gauss_seidel(run, t0, h, n_steps, watch):
    record = run.record
    by_name = {inst.name: inst for inst in run.instances}
    plan = []
    for name in run.step_order:
        inst = by_name[name]
        into = [tr for tr in run.transfers if tr.dst is inst]
        plan.append((inst.do_step, inst.c, inst, into))
    run.propagate(t0)
    record(0, t0)
    for k in range(n_steps):
        t = t0 + k * h
        for do_step, c, inst, into in plan:
            _move(into, t)
            st = do_step(c, t, h, 1)
            if st > 1:
                raise _Stop(inst.error("fmi2DoStep", st, t))
        record(k + 1, t0 + (k + 1) * h)
        if watch.signalled:
            watch.check(t0 + (k + 1) * h)
        if not k & 255:
            watch.check(t)


_LOOPS = {"sampled": _loop_sampled, "jacobi": _loop_jacobi, "gauss-seidel": _loop_gauss_seidel}


def _error_variables(run, resolved, error_outputs):
    """(instance index, value reference) of the Real variables the error is measured on."""
    chosen = []
    if error_outputs is None:
        for name, rc in resolved.components.items():
            for v in rc.outputs:
                if v.type == "Real" and not run.feedthrough[(name, v.name)]:
                    chosen.append((name, v))
        if not chosen:
            chosen = [(n, v) for n, v in run.recorded if v.type == "Real"]
    else:
        problems = []
        for item in error_outputs:
            cname, _, vname = str(item).partition(".")
            rc = resolved.components.get(cname)
            var = None if rc is None else rc.variables.get(vname)
            if var is None or var.type != "Real":
                problems.append("error output %r is not a Real variable of the system" % (item,))
            else:
                chosen.append((cname, var))
        if problems:
            raise ValueError("; ".join(problems))
    if not chosen:
        raise ValueError("adaptive stepping: no Real variable to measure the error on")
    return chosen


def _run_adaptive(run, t0, stop, H, hmin, hmax, rtol, atol, error_vars, watch):
    """Step doubling with rollback; counts steps in ``run.counts``."""
    by_name = {inst.name: inst for inst in run.instances}
    groups = {}
    for name, var in error_vars:
        groups.setdefault(name, []).append(var.valueReference)
    reads = []
    total = 0
    for name, vrs in groups.items():
        inst = by_name[name]
        arr = _vr_array(vrs)
        reads.append((inst, arr, len(vrs), total))
        total += len(vrs)
    values = (ctypes.c_double * total)()
    base = ctypes.addressof(values)

    def read(t):
        for inst, arr, n, off in reads:
            st = inst.get["Real"](inst.c, ctypes.addressof(arr), n, base + 8 * off)
            if st > 1:
                raise _Stop(inst.error("fmi2GetReal", st, t))
        return np.frombuffer(values, dtype=np.float64).copy()

    def step(t, dt):
        for inst in run.instances:
            st = inst.do_step(inst.c, t, dt, 0)
            if st > 1:
                error = inst.error("fmi2DoStep", st, t, "step of %.6g s" % dt)
                raise _Stop(error, _discard_outcome(run) if st == 2 else None)

    counts = run.counts
    span = stop - t0
    t = t0
    run.propagate(t)
    run.record(0, t)
    k = 0
    eps = 1e-12 * max(1.0, abs(stop))
    states = run.save(t)
    try:
        while stop - t > eps:
            watch.check(t)
            H = min(H, stop - t)
            last = stop - t - H <= eps
            big = small = None
            discard = None
            try:
                step(t, H)
                run.propagate(t + H)
                big = read(t + H)
            except _Stop as exc:
                if exc.error.status != 2:
                    raise
                discard = exc
            run.restore(states, t)
            run.propagate(t)
            if discard is None:
                try:
                    step(t, 0.5 * H)
                    run.propagate(t + 0.5 * H)
                    step(t + 0.5 * H, 0.5 * H)
                    run.propagate(t + H)
                    small = read(t + H)
                except _Stop as exc:
                    if exc.error.status != 2:
                        raise
                    discard = exc
            if discard is not None:
                err = math.inf
            else:
                # error per unit step: the local errors of the accepted steps add up to at
                # most atol + rtol |y| over the whole run
                scale = (atol + rtol * np.maximum(np.abs(big), np.abs(small))) * (H / span)
                err = float(np.max(np.abs(small - big) / scale))
                if not math.isfinite(err):
                    err = math.inf
            at_min = H <= hmin * (1.0 + 1e-12)
            if err <= 1.0 or (at_min and discard is None):
                if err > 1.0:
                    counts[2] += 1
                counts[0] += 1
                t = stop if last else t + H
                k += 1
                run.record(k, t)
                run.free(states)
                states = []
                states = run.save(t)
                factor = 5.0 if err == 0.0 else min(5.0, max(0.2, 0.9 / err))
            else:
                if discard is not None and at_min:
                    raise discard
                counts[1] += 1
                run.restore(states, t)
                run.propagate(t)
                factor = 0.25 if discard is not None else max(0.2, 0.9 / err)
            H = min(max(H * factor, hmin), hmax)
    finally:
        run.free(states)

