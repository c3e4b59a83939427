"""Where the points of the recovery study run: one task per point, serially or on Dask
(layer: studies).

Like the sweep (:mod:`moto_cosim.studies.sweep.exec`): by default a Dask
``LocalCluster`` with one single-threaded worker process per core
(:func:`moto_cosim.studies.sweep.exec.start_local_cluster`), or any running cluster
by its scheduler address (``--scheduler``), or this process (``--serial``).
Every point of every case is one task,
:func:`moto_cosim.studies.recovery.point.run_task` -- the controllers' runs,
the roll-energy bound, the optimiser's attempts and the proofs -- run through :func:`moto_cosim.studies.sweep.cluster.call` (the workers' moto_cosim
version is checked by :func:`moto_cosim.studies.sweep.cluster.prepare`; the study needs no
FMU). Each finished row goes to ``sink`` as it arrives, which keeps it on
disk (the study's ``points.partial.jsonl``), so an interrupted study loses
only the points in progress.

A worker process builds the optimiser's NLP (:func:`moto_cosim.studies.recovery.opt.build_problem`,
about a second) once and keeps it for all its tasks.
"""

from __future__ import annotations

import threading
from typing import Callable, Sequence

__all__ = ["make_config", "problem", "run_serial", "run_dask"]

_LOCK = threading.Lock()
_PROBLEMS = {}  # (settings, params) -> Problem, in this process


def make_config(labels: Sequence[str], bounds: dict, points: dict, stop: float, tol: float,
                step: float, controllers: Sequence[str], settings, tracker, params) -> dict:
    """The configuration every task gets (plain data: it travels to the workers).

    Parameters
    ----------
    labels : sequence of str
        The cases (:mod:`moto_cosim.studies.recovery.limits`).
    bounds : dict
        label -> psi_beta_max, 1/m.
    points : dict
        label -> list of points (only their number is used here: the sweep
        configuration of each case is built for one point).
    stop, tol, step : float
        Stop time (s), convergence tolerance, output step of the controllers (s).
    controllers : sequence of str
    settings : moto_cosim.studies.recovery.opt.Settings
    tracker : moto_cosim.studies.recovery.track.TrackerSettings
    params : moto_cosim.model.Params
    """
    import dataclasses

    from moto_cosim.studies.recovery.opt import FINE_GRID
    from moto_cosim.studies.sweep.point import controller_setup, make_worker_config
    from moto_cosim.studies.sweep.spec import SweepSpec

    cases = {}
    for label in labels:
        bound = bounds[label]
        limited = label != "none"
        # a steering limit: the sweep's plant bound, and the recovery law told to respect it
        spec = SweepSpec(name="recovery-" + label, points=points[label][:1],
                               controllers=tuple(controllers), engine="continuous", stop=stop,
                               step=step, tol=tol, params=params, grid=False,
                               psi_beta_max=bound if limited else None)
        cfg = make_worker_config(spec)
        cfg["keep_trajectory"] = True
        cases[label] = {"psi_beta_max": bound, "sweep": cfg}
    K = [float(k) for k in controller_setup("state-feedback", params)["K"]]
    return {"cases": cases, "stop": float(stop), "tol": float(tol),
            "controllers": list(controllers), "settings": dataclasses.asdict(settings),
            "tracker": dataclasses.asdict(tracker), "K": K, "params": params.as_dict(),
            "fine_grid": dict(FINE_GRID),
            "fmus": {}}


def problem(config, fine: bool = False):
    """The NLP of ``config`` (built once per process, kept for the next tasks).

    ``fine``: the NLP on the finer knot grid of the neighbour pass
    (``config["fine_grid"]``, :data:`moto_cosim.studies.recovery.opt.FINE_GRID`).
    """
    from moto_cosim import model
    from moto_cosim.studies.recovery import opt as recovery_opt

    s = dict(config["settings"])
    if fine:
        s.update(config["fine_grid"])
    key = repr((sorted(s.items()), sorted(config["params"].items())))
    with _LOCK:
        prob = _PROBLEMS.get(key)
        if prob is None:
            s["q_weights"] = tuple(s["q_weights"])
            prob = recovery_opt.build_problem(model.Params(**config["params"]),
                                              recovery_opt.Settings(**s))
            if len(_PROBLEMS) >= 2:  # the study's two grids; another config: start over
                _PROBLEMS.clear()
            _PROBLEMS[key] = prob
    return prob


def run_serial(fn: Callable, config: dict, tasks: Sequence[tuple],
               sink: Callable[[dict], None]) -> int:
    """Run ``fn(config, task)`` for the tasks in this process, each row to ``sink``; returns 1."""
    for task in tasks:
        sink(fn(config, task))
    return 1


def run_dask(fn: Callable, config: dict, tasks: Sequence[tuple], sink: Callable[[dict], None],
             workers=None, scheduler=None) -> int:
    """Run ``fn(config, task)`` on Dask, one task per point; returns the number of workers.

    ``fn`` is pickled by reference (a module-level function: the study's
    :func:`moto_cosim.studies.recovery.point.run_task`).
    ``scheduler`` None: a ``LocalCluster`` of ``workers`` processes (default one per
    core), started and closed here; else the address of a running scheduler.
    """
    from moto_cosim.studies.sweep.exec import map_on_dask

    return map_on_dask(fn, config, tasks, sink, None, workers, scheduler)  # no FMU travels
