"""Domain-of-attraction sweeps: many closed-loop runs from a set of initial states.

A sweep runs one full closed-loop simulation per (controller, initial state)
pair and classifies how it ends. The points are a grid or a seeded random
sample of ``x0 = (beta0, psi_beta0, alpha0, psi_alpha0)``; the controllers
are those of :data:`CONTROLLERS`, all on the nonlinear reduced plant (2.2)
without disturbance:

``state-feedback``
    ``u = -K x`` with the pole set 2 (3.5) gain.
``observer``
    ``u = -K xhat``, a Luenberger observer (observer pole set 2) measuring
    (beta, alpha); ``xhat(0) = x0`` (zero initial estimation error).
``hinf``
    ``u = +K x`` with the H-infinity gain of chapter 4.
``forwarding``
    the nested-saturation law (5.43) of chapter 5.
``recovery``
    the recovery law of issue 16 (:func:`moto_cosim.model.recovery_control`,
    :mod:`moto_cosim.recovery_design`).

A steering limit (``psi_beta_max`` of :class:`SweepSpec`, 1/m, default none):
a run whose ``|psi_beta|`` exceeds it is ``diverged`` (cosim: the plant FMU's
``psi_beta_max``, checked at every RK4 substep; references: at every output
sample), and the recovery law is told to respect ``psi_beta_max -``
:data:`PSI_BETA_MARGIN` (its ``psi_beta_limit``).

Engines (``engine``):

``cosim``
    the FMU co-simulation (plant FMU + controller FMU [+ observer FMU]) run by
    :func:`moto_cosim.master.simulate` with the ``sampled`` coupling, macro
    step ``step``; the plant integrates each step with ``substeps`` RK4
    substeps (the observer too). Each worker process instantiates every FMU
    once (a :class:`moto_cosim.master.InstanceCache`) and reuses it for all
    its points, with fmi2Reset and new start values in between.
``monolithic``
    the sampled reference :func:`moto_cosim.reference.simulate_sampled`: the
    same discretization as ``cosim`` in one process without FMUs (the same
    numbers to round-off).
``continuous``
    :func:`moto_cosim.reference.simulate_continuous`: the controller acts
    continuously (solve_ivp, ``rtol``/``atol`` of :func:`run_sweep`), the
    setting of the thesis's theorems. Its rows are sampled every ``step``.

Classification of a run (:data:`OUTCOMES`, the rules
:data:`moto_cosim.outcomes.SWEEP_RULES`, written into ``NAME.json`` under
``classification``), from how the engine ended it: ``fell``, ``diverged``,
``error`` (an FMU error, a solver failure, a run that stopped early; the row
keeps the message), or at the stop time ``converged`` (``max_i |x_i(t_stop)|
< tol``, the infinity norm of (beta, psi_beta, alpha, psi_alpha) in their
units; ``tol = 1e-2`` by default) or ``moving`` (upright and bounded, but not
within ``tol``). The cosim engine sees a fall when the plant FMU discards the
step in which ``|alpha|`` reached its ``fall_angle`` (pi/2) at an RK4 substep;
the references at :data:`moto_cosim.outcomes.FALL_THRESHOLD`.

A fall and a divergence are both a failure of the controller; which of the
two is seen first in a violent blow-up (the forwarding law near
``|alpha| = pi/2`` asks for |u| ~ 1e6) depends on the substep at which it is
checked.

Execution: on Dask (by default a ``LocalCluster`` with one single-threaded
worker process per core, started and stopped by :func:`run_sweep`; or any
running cluster by its scheduler address) or serially in-process. The
points are sent in batches; finished rows are appended to
``NAME.csv.partial`` (flushed and fsync'ed per batch) so that an interrupted
sweep resumes with ``resume=True`` without recomputing finished points. At
the end the rows are written sorted by ``id`` to ``NAME.csv``, with a summary
``NAME.json`` and the maps ``NAME.png``.

The columns of ``NAME.csv`` and their units are :data:`COLUMNS`.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from . import loops, model
from .errors import SweepError
from .files import write_atomic
from .outcomes import SWEEP_OUTCOMES, sweep_outcome
from .sweep_points import (BYTES_PER_ROW, MEMORY_BUDGET, check_memory,
                           make_points, memory_needed, parse_range, parse_size,
                           range_count)
from .sweep_exec import (_batches, _default_workers, _run_dask, _run_serial, connect,
                         start_local_cluster)
from .sweep_files import (
    _FORMAT,
    COLUMNS,
    _csv_text,
    _differences,
    _PartialFile,
    _read_identity,
    plot_sweep,
    read_rows,
    summarize,
)

__all__ = [
    "CONTROLLERS",
    "PSI_BETA_MARGIN",
    "ENGINES",
    "OUTCOMES",
    "COLUMNS",
    "SweepError",
    "SweepSpec",
    "SweepResult",
    "parse_range",
    "range_count",
    "make_points",
    "MEMORY_BUDGET",
    "BYTES_PER_ROW",
    "memory_needed",
    "check_memory",
    "parse_size",
    "controller_setup",
    "make_worker_config",
    "classify",
    "run_point",
    "run_sweep",
    "start_local_cluster",
    "read_rows",
    "summarize",
    "plot_sweep",
]

CONTROLLERS = ("state-feedback", "observer", "hinf", "forwarding", "recovery")
#: What the recovery law keeps below a sweep's steering limit ``psi_beta_max``, 1/m.
PSI_BETA_MARGIN = 0.03
ENGINES = ("cosim", "monolithic", "continuous")
#: The outcomes of a point (:data:`moto_cosim.outcomes.SWEEP_OUTCOMES`).
OUTCOMES = SWEEP_OUTCOMES

@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes (everything that determines its rows).

    Parameters
    ----------
    name : str
        Name of the output files ``NAME.csv``, ``NAME.json``, ``NAME.png``
        (letters, digits, ``-``, ``_``, ``.``).
    points : sequence of 4-tuples
        Initial states ``(beta0, psi_beta0, alpha0, psi_alpha0)`` in
        (rad, 1/m, rad, rad/s), e.g. from :func:`make_points`.
    controllers : sequence of str
        Subset of :data:`CONTROLLERS`.
    engine : str
        One of :data:`ENGINES`.
    stop : float
        Stop time of each run, s (> 0, a whole multiple of ``step``).
    step : float
        Communication (macro) step of ``cosim`` and ``monolithic``, s; the
        sample period of the output of ``continuous``.
    substeps : int
        RK4 substeps of the plant per step (>= 1).
    tol : float
        Convergence threshold on ``max_i |x_i(t_stop)|`` (> 0).
    rtol, atol : float
        Tolerances of solve_ivp in the ``continuous`` engine (> 0).
    params : moto_cosim.model.Params
        Motorcycle constants (plant and designs).
    grid : bool
        True if ``points`` is a Cartesian grid (draws cells instead of dots).
    memory_budget : float or None
        Bytes the sweep may need (:func:`check_memory`, default
        :data:`MEMORY_BUDGET`); a larger sweep is refused here, before any
        work. Not part of the sweep's identity.
    psi_beta_max : float or None
        Steering limit on ``|psi_beta|``, 1/m (> :data:`PSI_BETA_MARGIN`), or
        None (the plant's default bound, 1e3): a run beyond it is
        ``diverged``; the recovery law respects ``psi_beta_max -
        PSI_BETA_MARGIN``.
    """

    name: str
    points: tuple
    controllers: tuple = CONTROLLERS
    engine: str = "cosim"
    stop: float = 10.0
    step: float = 0.01
    substeps: int = 4
    tol: float = 1e-2
    rtol: float = 1e-8
    atol: float = 1e-10
    params: model.Params = field(default_factory=model.Params)
    grid: bool = True
    memory_budget: float = None
    psi_beta_max: float = None

    def __post_init__(self):
        name = str(self.name)
        if not name or not all(ch.isalnum() or ch in "-_." for ch in name) or name[0] == ".":
            raise SweepError(
                "sweep name must be letters, digits, '-', '_' or '.', got %r" % (self.name,)
            )
        controllers = tuple(self.controllers)
        if not controllers:
            raise SweepError("no controllers given: use some of %s" % ", ".join(CONTROLLERS))
        for c in controllers:
            if c not in CONTROLLERS:
                raise SweepError(
                    "unknown controller %r: use some of %s" % (c, ", ".join(CONTROLLERS))
                )
        if len(set(controllers)) != len(controllers):
            raise SweepError("controller listed twice in %r" % (controllers,))
        if self.engine not in ENGINES:
            raise SweepError(
                "unknown engine %r: use one of %s" % (self.engine, ", ".join(ENGINES))
            )
        for key in ("stop", "step", "tol", "rtol", "atol"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise SweepError("%s must be a positive finite number, got %r" % (key, value))
        steps = round(self.stop / self.step)
        if steps < 1 or abs(steps * self.step - self.stop) > 1e-9 * self.stop:
            raise SweepError(
                "stop (%r s) must be a whole multiple of step (%r s)" % (self.stop, self.step)
            )
        n = self.substeps
        if isinstance(n, bool) or not isinstance(n, (int, float)) or int(n) != n or n < 1:
            raise SweepError("substeps must be a whole number >= 1, got %r" % (self.substeps,))
        _check_run_memory(steps, self.step, self.stop)  # each run's rows, from the counts
        from moto_cosim.errors import WorkBudgetError
        from moto_cosim.work import check_work

        try:  # each run's RK4 substeps, like `run` and `simulate`
            check_work(None, steps, "each run of the sweep (step %r s, stop %r s)"
                       % (self.step, self.stop), substeps={"plant": int(n)})
        except WorkBudgetError as exc:
            raise SweepError(str(exc).replace("a shorter --stop", "a shorter --stop (or "
                                              "--substeps)")) from None
        if not isinstance(self.params, model.Params):
            raise SweepError("params must be a moto_cosim.model.Params, got %r" % (self.params,))
        if hasattr(self.points, "__len__"):  # before the points are copied
            n = len(self.points)
            check_memory(n * len(controllers), self.memory_budget,
                         "%d controller%s x %d points"
                         % (len(controllers), "s" if len(controllers) > 1 else "", n))
        points = tuple(tuple(float(v) for v in p) for p in self.points)
        if not points:
            raise SweepError("the sweep has no points")
        for p in points:
            if len(p) != 4 or not all(math.isfinite(v) for v in p):
                raise SweepError(
                    "a point must be 4 finite numbers (beta0, psi_beta0, alpha0, "
                    "psi_alpha0), got %r" % (p,)
                )
            if abs(p[2]) >= model.FALL_ANGLE:
                raise SweepError("point %r has |alpha0| >= pi/2" % (p,))
        object.__setattr__(self, "name", name)
        object.__setattr__(self, "controllers", controllers)
        object.__setattr__(self, "points", points)
        object.__setattr__(self, "substeps", int(self.substeps))
        for key in ("stop", "step", "tol", "rtol", "atol"):
            object.__setattr__(self, key, float(getattr(self, key)))
        if self.psi_beta_max is not None:
            value = self.psi_beta_max
            if not (isinstance(value, (int, float)) and math.isfinite(value)
                    and value > PSI_BETA_MARGIN):
                raise SweepError("psi_beta_max must be a finite number > %g 1/m, got %r"
                                 % (PSI_BETA_MARGIN, value))
            object.__setattr__(self, "psi_beta_max", float(value))

    @property
    def n_rows(self) -> int:
        """Number of runs: controllers x points."""
        return len(self.controllers) * len(self.points)

    def tasks(self) -> list:
        """All runs as ``(id, controller, point index, x0)``, ordered by id."""
        n = len(self.points)
        return [
            (ci * n + pi, c, pi, p)
            for ci, c in enumerate(self.controllers)
            for pi, p in enumerate(self.points)
        ]

    def identity(self) -> dict:
        """JSON-able dict of everything that determines the rows."""
        out = {
            "format": _FORMAT,
            "controllers": list(self.controllers),
            "engine": self.engine,
            "stop_s": self.stop,
            "step_s": self.step,
            "substeps": self.substeps,
            "tol": self.tol,
            "rtol": self.rtol,
            "atol": self.atol,
            "params": self.params.as_dict(),
            "grid": self.grid,
            "points": [list(p) for p in self.points],
        }
        if self.psi_beta_max is not None:  # absent: the identity of earlier sweeps
            out["psi_beta_max"] = self.psi_beta_max
        return out


# --------------------------------------------------------------------------
# controllers and engines (the worker side)


def controller_setup(name, params=None) -> dict:
    """The gains of a sweep controller as a JSON-able dict.

    Parameters
    ----------
    name : str
        One of :data:`CONTROLLERS`.
    params : moto_cosim.model.Params or None
        Motorcycle constants of the design (default ``Params()``).

    Returns
    -------
    dict
        ``{"controller": law, "K": [4 floats] or None, "Ke": [[2 floats] x 4]
        or None, "forwarding": {L1, L2, lambda1, lambda2, k2, k3} or None,
        "recovery": {name: float} or None}`` where ``law`` is
        ``state-feedback`` (u = -K x), ``hinf`` (u = +K x), ``forwarding`` or
        ``recovery``.
    """
    if name not in CONTROLLERS:
        raise SweepError("unknown controller %r: use one of %s" % (name, ", ".join(CONTROLLERS)))
    gains = loops.Gains.design(_GAINS[name], "set2" if name == "observer" else None,
                               params or model.Params()).as_dict()
    return {
        "controller": "state-feedback" if name == "observer" else name,
        "K": gains.get("K"),
        "Ke": gains.get("Ke"),
        "forwarding": gains.get("forwarding"),
        "recovery": gains.get("recovery"),
    }


#: The gains of each sweep controller (:data:`moto_cosim.loops.GAIN_SOURCES`).
_GAINS = {"state-feedback": "pole-set2", "observer": "pole-set2", "hinf": "hinf",
          "forwarding": "forwarding", "recovery": "recovery"}


def classify(status, final_state, tol) -> str:
    """One of :data:`OUTCOMES` for a run: :func:`moto_cosim.outcomes.sweep_outcome`."""
    return sweep_outcome(status, final_state, tol)


def _trajectory_row(time, states, u, status, message, t_stop, tol, psi_beta_max=None):
    """The result columns of one run from its trajectory (numpy arrays).

    With ``psi_beta_max`` (1/m) the run ends, ``diverged``, at the first
    sample beyond it.
    """
    import numpy as np

    time = np.asarray(time, dtype=float)
    states = np.asarray(states, dtype=float).reshape(-1, 4)
    u = np.asarray(u, dtype=float)
    if psi_beta_max is not None and len(time):
        beyond = np.nonzero(np.abs(states[:, 1]) > psi_beta_max)[0]
        if beyond.size:
            k = int(beyond[0])
            status = "diverged"
            message = "|psi_beta| = %r 1/m > psi_beta_max = %r 1/m at t = %r s" % (
                float(abs(states[k, 1])), psi_beta_max, float(time[k]))
            time, states, u = time[:k + 1], states[:k + 1], u[:k + 1]
    if time.size == 0:
        return {
            "outcome": "error", "t_end": float("nan"),
            "beta": float("nan"), "psi_beta": float("nan"),
            "alpha": float("nan"), "psi_alpha": float("nan"),
            "max_abs_alpha": float("nan"), "max_abs_u": float("nan"),
            "message": message or "no output",
        }
    final = [float(v) for v in states[-1]]
    if status == "completed" and time[-1] < t_stop - 1e-9 * max(1.0, t_stop):
        status, message = "error", "stopped at t = %r s before t_stop" % float(time[-1])
    outcome = classify(status, final, tol)
    finite_u = u[np.isfinite(u)]
    return {
        "outcome": outcome,
        "t_end": float(time[-1]),
        "beta": final[0],
        "psi_beta": final[1],
        "alpha": final[2],
        "psi_alpha": final[3],
        "max_abs_alpha": float(np.max(np.abs(states[:, 2]))),
        "max_abs_u": float(np.max(np.abs(finite_u))) if finite_u.size else float("nan"),
        "message": "" if status == "completed" else str(message),
    }


class _ReferenceRunner:
    """Runs one controller with a monolithic reference (worker side)."""

    def __init__(self, config, setup):
        from . import reference

        self._reference = reference
        self._config = config
        self._loop = loops.closed_loop_reference(
            "reduced", setup["controller"], _gains(setup),
            model.Params(**config["params"]),
            xhat0=None if setup["Ke"] is None else (0.0, 0.0, 0.0, 0.0),
            disturbance={"profile": "none"},
        )

    def run(self, x0):
        from dataclasses import replace

        cfg = self._config
        loop = self._loop
        if loop.has_observer:
            loop = replace(loop, xhat0=tuple(x0))  # zero initial estimation error
        if cfg["engine"] == "monolithic":
            res = self._reference.simulate_sampled(
                loop, x0, cfg["stop"], cfg["step"], substeps=cfg["substeps"]
            )
        else:
            steps = int(round(cfg["stop"] / cfg["step"]))
            grid = [k * cfg["step"] for k in range(steps + 1)]
            res = self._reference.simulate_continuous(
                loop, x0, cfg["stop"], t_eval=grid, rtol=cfg["rtol"], atol=cfg["atol"]
            )
        d = res.data
        states = [d["beta"], d["psi_beta"], d["alpha"], d["psi_alpha"]]
        import numpy as np

        row = _trajectory_row(
            d["time"], np.column_stack(states) if len(d) else [], d["u"],
            res.status, res.message, cfg["stop"], cfg["tol"], cfg.get("psi_beta_max"),
        )
        if cfg.get("keep_trajectory"):  # the recovery study: warm starts, the steering limit
            row["trajectory"] = {"time": np.array(d["time"]), "u": np.array(d["u"]),
                                 "states": np.column_stack(states) if len(d) else None}
        return row


def _gains(setup):
    """The :class:`moto_cosim.loops.Gains` of a :func:`controller_setup`."""
    return loops.Gains(K=setup["K"], forwarding=setup["forwarding"], Ke=setup["Ke"],
                       recovery=setup.get("recovery"))


def _fmu_files(controllers):
    """Paths of the FMUs the cosim engine needs (built if missing)."""
    from . import build

    names = {"MotorcyclePlant"}
    for c in controllers:
        names.add(loops.CONTROLLER_FMUS["state-feedback" if c == "observer" else c])
        if c == "observer":
            names.add("LuenbergerObserver")
    try:
        return {n: str(build.fmu_path(n)) for n in sorted(names)}
    except Exception as exc:  # a failed build names the FMU and its log
        raise SweepError("cannot build the FMUs of the cosim engine: %s" % exc) from None


class _CosimRunner:
    """Runs one controller as an FMU co-simulation (worker side).

    The system -- plant, controller, and for ``observer`` a Luenberger
    observer between them -- is built once; every point sets only the
    initial states as parameters of :func:`moto_cosim.master.simulate`. The
    instances come from the worker's :class:`moto_cosim.master.InstanceCache`
    (:data:`_INSTANCES`): each FMU is instantiated once per worker process
    (per component name) and reset with fmi2Reset between points, also across
    controllers (the plant serves them all).
    """

    def __init__(self, config, setup):
        from . import master

        self._master = master
        self._config = config
        fmus = config["fmus"]
        params = config["params"]
        plant = dict(params)
        plant.update(model="reduced", substeps=config["substeps"])
        if config.get("psi_beta_max") is not None:
            plant["psi_beta_max"] = config["psi_beta_max"]
        law = setup["controller"]
        gains = _gains(setup)
        parameters = {"plant": plant,
                      "controller": loops.controller_parameters(law, gains, params)}
        self._observer = setup["Ke"] is not None
        if self._observer:
            parameters["observer"] = loops.observer_parameters(
                gains, params, substeps=config["substeps"])
        files = {"plant": fmus[loops.PLANT_FMU],
                 "controller": fmus[loops.CONTROLLER_FMUS[law]],
                 "observer": fmus.get(loops.OBSERVER_FMU)}
        system = loops.closed_loop_system("sweep_%s" % law, files, parameters)
        system.resolve()  # a wrong name fails here, once, not at every point
        self._system = system
        self._outputs = ["plant.%s" % n for n in model.STATE_NAMES] + ["controller.u"]

    def run(self, x0):
        import numpy as np

        cfg = self._config
        start = {"plant.%s0" % n: v for n, v in zip(model.STATE_NAMES, x0)}
        if self._observer:  # zero initial estimation error
            start.update({"observer.%s_hat0" % n: v for n, v in zip(model.STATE_NAMES, x0)})
        if _INSTANCES[0] is None:
            _INSTANCES[0] = self._master.InstanceCache()
        res = self._master.simulate(
            self._system, stop_time=cfg["stop"], step=cfg["step"], algorithm="sampled",
            outputs=self._outputs, parameters=start, on_error="return",
            cache=_INSTANCES[0],
        )
        status = res.status
        if status == "interrupted":  # Ctrl-C: stop the sweep, do not record the point
            raise KeyboardInterrupt(res.message)
        if status not in ("completed", "fell", "diverged"):
            status = "failed"  # an FMU error, or a step discarded for another reason
        d = res.data
        states = np.column_stack([d[c] for c in self._outputs[:4]]) if len(d) else []
        return _trajectory_row(
            d["time"], states, d["controller.u"], status, res.message, cfg["stop"], cfg["tol"],
            cfg.get("psi_beta_max"),
        )


#: the worker's FMU instances (a moto_cosim.master.InstanceCache, made on first use)
_INSTANCES = [None]

#: worker-side cache: (engine, controller, config key) -> runner. Each Dask
#: worker is its own process with one thread, so a module global is private
#: to the worker and lives as long as it does.
_RUNNERS = {}
_RUNNER_LIMIT = 16


def _runner(config, controller):
    key = (config["key"], controller)
    runner = _RUNNERS.get(key)
    if runner is None:
        if len(_RUNNERS) >= _RUNNER_LIMIT:
            for old in list(_RUNNERS):
                _close(_RUNNERS.pop(old))
        setup = config["setups"][controller]
        if config["engine"] == "cosim":
            runner = _CosimRunner(config, setup)
        else:
            runner = _ReferenceRunner(config, setup)
        _RUNNERS[key] = runner
    return runner


def _close(runner):
    close = getattr(runner, "close", None)
    if close is not None:
        close()


def run_point(config, controller, x0) -> dict:
    """Run and classify one closed loop (what a worker does per point).

    Parameters
    ----------
    config : dict
        The worker configuration of :func:`make_worker_config` (engine,
        stop, step, substeps, tolerances, gains, FMU paths).
    controller : str
        One of ``config["setups"]``.
    x0 : sequence of 4 floats
        Initial state (beta0, psi_beta0, alpha0, psi_alpha0).

    Returns
    -------
    dict
        The columns ``outcome`` .. ``message`` of :data:`COLUMNS` (without
        ``wall_s``). An exception of the engine becomes ``outcome='error'``
        with the message. With ``config["keep_trajectory"]`` (the recovery
        study) a reference engine adds ``trajectory``: ``{"time", "states",
        "u"}`` arrays of the run (s; (n, 4) states; 1/(m s)).
    """
    try:
        return _runner(config, controller).run(tuple(float(v) for v in x0))
    except Exception as exc:  # a failing point must not stop the sweep
        nan = float("nan")
        return {
            "outcome": "error", "t_end": nan, "beta": nan, "psi_beta": nan,
            "alpha": nan, "psi_alpha": nan, "max_abs_alpha": nan, "max_abs_u": nan,
            "message": "%s: %s" % (type(exc).__name__, exc),
        }


def _run_batch(config, tasks):
    """Run a batch of ``(id, controller, point, x0)`` tasks; return the rows."""
    rows = []
    for rid, controller, point, x0 in tasks:
        t = time.perf_counter()
        row = run_point(config, controller, x0)
        row["wall_s"] = time.perf_counter() - t
        row.update(
            id=rid, controller=controller, point=point,
            beta0=x0[0], psi_beta0=x0[1], alpha0=x0[2], psi_alpha0=x0[3],
        )
        rows.append(row)
    return rows


# --------------------------------------------------------------------------
# running a sweep


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    rows : list of dict
        Every row of the sweep, sorted by ``id`` (:data:`COLUMNS`).
    summary : dict
        The JSON summary written to ``NAME.json`` (:func:`summarize` plus
        the run's bookkeeping).
    csv_path, json_path, png_path : Path
        The files written.
    computed : int
        Points computed in this call.
    reused : int
        Points read back from an interrupted run (``resume``).
    wall_s : float
        Wall time of the computation in this call, s: from the first task to
        the last row on disk, including the start and stop of a
        ``LocalCluster`` (not the designs, the summary or the figure).
    workers : int
        Number of worker processes (1 for a serial run).
    """

    rows: list
    summary: dict
    csv_path: Path
    json_path: Path
    png_path: Path
    computed: int
    reused: int
    wall_s: float
    workers: int


#: Columns a co-simulated run of a sweep keeps: time, the four states and u.
_RUN_COLUMNS = 6


def _check_run_memory(steps, step, stop):
    """Refuse a sweep whose every run would exceed the master's memory budget, up front."""
    from moto_cosim import master

    try:
        master.check_memory(int(steps) + 1, _RUN_COLUMNS,
                            what="each run of the sweep (step %r s, stop %r s)" % (step, stop))
    except master.MemoryBudgetError as exc:
        raise SweepError("%s: use a larger --step or a shorter --stop" % exc) from None


def _same_point(row, task) -> bool:
    """Whether a row read back was computed from the task's initial state (bit for bit)."""
    x0 = task[3]
    return row["point"] == task[2] and all(
        row[k] == float(v) for k, v in zip(("beta0", "psi_beta0", "alpha0", "psi_alpha0"), x0))


def _digest(identity):
    import hashlib

    return hashlib.sha256(json.dumps(identity, sort_keys=True).encode()).hexdigest()


def make_worker_config(spec) -> dict:
    """Everything a worker needs to run the points of ``spec``, JSON-able.

    Computed once on the client: the gains of every controller
    (:func:`controller_setup`), the FMU paths (built if missing) for the
    ``cosim`` engine, times and tolerances. ``config["key"]`` identifies it
    in the workers' caches (FMU modification times included).

    Parameters
    ----------
    spec : SweepSpec

    Returns
    -------
    dict
        The argument ``config`` of :func:`run_point`.
    """
    setups = {c: controller_setup(c, spec.params) for c in spec.controllers}
    if spec.psi_beta_max is not None and setups.get("recovery"):
        setups["recovery"]["recovery"]["psi_beta_limit"] = spec.psi_beta_max - PSI_BETA_MARGIN
    config = {
        "engine": spec.engine,
        "stop": spec.stop,
        "step": spec.step,
        "substeps": spec.substeps,
        "tol": spec.tol,
        "rtol": spec.rtol,
        "atol": spec.atol,
        "params": spec.params.as_dict(),
        "setups": setups,
        "fmus": {},
    }
    if spec.psi_beta_max is not None:
        config["psi_beta_max"] = spec.psi_beta_max
    if spec.engine == "cosim":
        config["fmus"] = _fmu_files(spec.controllers)
    stamp = {k: v for k, v in config.items()}
    stamp["fmu_mtimes"] = {n: os.stat(p).st_mtime_ns for n, p in config["fmus"].items()}
    config["key"] = json.dumps(stamp, sort_keys=True)
    return config


def run_sweep(
    spec,
    out=None,
    workers=None,
    scheduler=None,
    serial=False,
    resume=False,
    progress=True,
    callback=None,
    batch_size=None,
) -> "SweepResult":
    """Run a sweep, stream its rows to disk and write table, summary and maps.

    Parameters
    ----------
    spec : SweepSpec
        What to compute.
    out : str or Path or None
        Output folder (default ``results/sweeps`` below the current folder).
    workers : int or None
        Worker processes of the ``LocalCluster`` (default: one per core).
    scheduler : str or None
        Address of a running Dask scheduler (``tcp://host:port``) to use
        instead of starting a local cluster. Its workers need only the
        same moto_cosim version installed: the FMUs travel to them
        (:mod:`moto_cosim.cluster`).
    serial : bool
        Run in this process without Dask.
    resume : bool
        Complete an interrupted sweep of the same spec from its
        ``NAME.csv.partial`` (or re-use a complete ``NAME.csv``) without
        recomputing finished points.
    progress : bool
        Show a tqdm progress bar on stderr.
    callback : callable or None
        ``callback(row)`` after each row is safely on disk; an exception it
        raises stops the sweep (the rows so far stay on disk).
    batch_size : int or None
        Points per Dask task (default: about 16 tasks per worker, <= 16
        points each; rows reach the disk batch by batch).

    Returns
    -------
    SweepResult

    Raises
    ------
    SweepError
        For invalid arguments, a partial file of another sweep, or a partial
        file without ``resume`` -- before any point is computed.
    """
    if not isinstance(spec, SweepSpec):
        raise SweepError("spec must be a SweepSpec, got %r" % (spec,))
    if serial and scheduler is not None:
        raise SweepError("serial and scheduler exclude each other")
    if workers is not None and (
        isinstance(workers, bool) or int(workers) != workers or workers < 1
    ):
        raise SweepError("workers must be a whole number >= 1, got %r" % (workers,))
    if batch_size is not None and (int(batch_size) != batch_size or batch_size < 1):
        raise SweepError("batch_size must be a whole number >= 1, got %r" % (batch_size,))
    out = Path("results/sweeps" if out is None else out)
    out.mkdir(parents=True, exist_ok=True)
    csv_path = out / (spec.name + ".csv")
    partial_path = out / (spec.name + ".csv.partial")
    json_path = out / (spec.name + ".json")
    png_path = out / (spec.name + ".png")
    identity = spec.identity()

    done = {}
    if partial_path.exists():
        if not resume:
            raise SweepError(
                "%s holds an interrupted sweep: pass --resume to complete it, "
                "or delete the file to start over" % partial_path
            )
        old = _read_identity(partial_path)
        if old != identity:
            raise SweepError(
                "%s was started with other arguments (%s differ): run it with "
                "those, or delete the file to start over"
                % (partial_path, ", ".join(_differences(old, identity)))
            )
        done = {r["id"]: r for r in read_rows(partial_path, strict=False)}
    elif resume and csv_path.exists() and json_path.exists():
        try:
            old = json.loads(json_path.read_text()).get("identity_sha256")
        except ValueError:
            old = None
        if old == _digest(identity):
            done = {r["id"]: r for r in read_rows(csv_path)}
    tasks = spec.tasks()
    done = {i: r for i, r in done.items() if i < len(tasks) and r["controller"] == tasks[i][1]
            and _same_point(r, tasks[i])}  # a row edited or of another point is recomputed
    todo = [t for t in tasks if t[0] not in done]

    n_workers = 1 if serial else (workers or _default_workers())
    # a scheduler that cannot be reached is found before any work
    client = connect(scheduler) if (todo and scheduler is not None) else None
    try:
        config = make_worker_config(spec)  # designs once, on the client
        stream = _PartialFile(partial_path, identity, [done[i] for i in sorted(done)])
    except BaseException:
        if client is not None:
            client.close()
        raise
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(tasks), initial=len(done), desc=spec.name, unit="pt", file=sys.stderr)
    computed = [0]

    def sink(rows):
        stream.append(rows)
        for row in rows:
            done[row["id"]] = row
        computed[0] += len(rows)
        if bar is not None:
            bar.update(len(rows))
        if callback is not None:
            for row in rows:
                callback(row)

    t_start = time.perf_counter()
    reused = len(done)
    try:
        if todo:
            batches = _batches(todo, n_workers, batch_size)
            if serial:
                _run_serial(config, batches, sink)
            else:
                n_workers = _run_dask(config, batches, sink, n_workers, scheduler, client)
    except BaseException:
        stream.close()
        if not reused and not computed[0]:  # nothing to resume: leave no partial file
            partial_path.unlink(missing_ok=True)
        raise
    finally:
        wall = time.perf_counter() - t_start
        stream.close()
        if bar is not None:
            bar.close()

    rows = [done[i] for i in sorted(done)]
    summary = summarize(rows, spec)
    summary["identity_sha256"] = _digest(identity)
    summary["gains"] = config["setups"]
    summary["run"] = {
        "engine": spec.engine,
        "executor": "serial" if serial else ("dask " + (scheduler or "LocalCluster")),
        "workers": n_workers,
        "computed": computed[0],
        "reused": len(rows) - computed[0],
        "wall_s": wall,
        "points_per_second": computed[0] / wall if computed[0] and wall > 0 else None,
    }
    write_atomic(csv_path, _csv_text(rows, header=True), newline="")
    write_atomic(json_path, json.dumps(summary, indent=1, sort_keys=False) + "\n", newline="")
    plot_sweep(rows, png_path, spec)
    partial_path.unlink()
    return SweepResult(
        rows=rows, summary=summary, csv_path=csv_path, json_path=json_path,
        png_path=png_path, computed=computed[0], reused=len(rows) - computed[0],
        wall_s=wall, workers=n_workers,
    )
