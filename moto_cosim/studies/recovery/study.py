"""The limit of recovery: which initial states can *any* steering input save? (layer: studies)

For each case -- a steering-angle limit ``delta_max`` (30, 45, 60 deg by
default: ``|psi_beta| <= tan(delta_max) / b``) or ``none``, the plant's bound
1e3 1/m (:mod:`moto_cosim.studies.recovery.limits`) -- and each point of the
case's seeded set (drawn inside the limit; nominal speed, no disturbance),
this study decides whether some steering input ``u(t)`` recovers the
motorcycle: ``max_i |x_i(t_stop)| < tol`` at ``t_stop = 20 s``, ``|alpha|``
never reaching the fall angle and ``|psi_beta|`` never beyond the limit.

The verdict per point is one of:

* *proved* (``optimizer = recovered``): the trajectory optimiser
  (:mod:`moto_cosim.studies.recovery.opt`, direct multiple shooting with
  casadi and IPOPT) found an input, and its re-simulation on the continuous
  plant with a time-varying LQR tracker of the optimised path
  (:mod:`moto_cosim.studies.recovery.track`; else the fixed pole-set-2 gain)
  converges (:func:`moto_cosim.studies.recovery.point.recover_point`);
* *ruled out*: a necessary condition proves that no admissible steering
  exists (:func:`ruled_out`: the roll-energy bound of
  :mod:`moto_cosim.studies.recovery.physics`, then the barrier of
  :mod:`moto_cosim.studies.recovery.conditions`);
* *open*: neither.

Each sweep controller (:data:`moto_cosim.studies.sweep.spec.CONTROLLERS`) is
run on the same points with the sweep's own machinery (continuous engine);
with a limit, a run whose ``|psi_beta|`` exceeds it at an output sample (every
0.01 s) counts as ``diverged``. The optimiser is warm-started from every
controller trajectory that converges; a point some controller keeps that it
misses anyway is counted in ``optimizer_missed_controller_points`` and
printed. One task per point runs on Dask or serially
(:mod:`moto_cosim.studies.recovery.tasks`); every finished point is kept in
``points.partial.jsonl`` for ``--resume``. The user's guide is
``docs/recovery.md``.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from moto_cosim import model
from moto_cosim.errors import RecoveryError
from moto_cosim.status import Outcome
from moto_cosim.studies.recovery import limits as recovery_limits
from moto_cosim.studies.recovery import opt as recovery_opt
from moto_cosim.studies.recovery import point as recovery_point
from moto_cosim.studies.recovery import track as recovery_track
from moto_cosim.studies.recovery.physics import (TOL, critical_angle, required_roll_rate,
                                                 restoring_acceleration)
from moto_cosim.studies.recovery.physics import ruled_out as roll_energy_bound

__all__ = [
    "NONE",
    "DEFAULT_LIMITS",
    "BOX",
    "DEFAULT_POINTS",
    "DEFAULT_SEED",
    "DEFAULT_STOP",
    "study_points",
    "ruled_out",
    "run_study",
]

#: The label of the no-limit case (:mod:`moto_cosim.studies.recovery.limits`).
NONE = recovery_limits.NONE
#: The steering-angle limits a default run computes, degrees as text ("30", "45", "60").
DEFAULT_LIMITS = tuple(str(d) for d in recovery_limits.DEFAULT_LIMITS)
#: The box of the point sets (psi_beta0: that of each case, :func:`recovery_limits.case_box`).
BOX = recovery_limits.BOX
#: Points per case of a default run.
DEFAULT_POINTS = 300
#: Seed of the point sets of a default run.
DEFAULT_SEED = 7
#: End of the controllers' runs and of the proofs of a default run, s.
DEFAULT_STOP = recovery_point.DEFAULT_STOP
#: Output step of the controllers' continuous runs, s (the sweep's default).
STEP = 0.01


def study_points(n: int = DEFAULT_POINTS, seed: int = DEFAULT_SEED,
                 limit: str = NONE) -> list:
    """The point set of a case (:func:`moto_cosim.studies.recovery.limits.case_points`).

    ``limit`` ``"none"`` is the seed-7 set of the first round (psi_beta0 in
    [-5, 5] 1/m); a steering-angle limit in degrees (``"45"``) draws psi_beta0
    inside ``|psi_beta0| <= tan(limit) / b`` by the same generator call.
    """
    (label,) = recovery_limits.parse_limits([limit])
    return recovery_limits.case_points(label, n, seed)



# --------------------------------------------------------------------------
# the necessary condition


def ruled_out(x0: Sequence[float], psi_beta_max: float,
              params: Optional[model.Params] = None, tol: float = TOL) -> str:
    """The necessary condition that rules a recovery of ``x0`` out, or ``''``.

    The roll-energy bound (:func:`roll_energy_bound`), then the barrier in the
    (alpha, z) plane (:func:`moto_cosim.studies.recovery.conditions.barrier`); the
    arguments are those of :func:`roll_energy_bound`.
    """
    from moto_cosim.studies.recovery import conditions

    return (roll_energy_bound(x0, psi_beta_max, params, tol)
            or conditions.barrier(x0, psi_beta_max, params, tol))


def _columns(controllers):
    cols = ["point", "limit", "psi_beta_max [1/m]", "beta0 [rad]", "psi_beta0 [1/m]",
            "alpha0 [rad]", "alpha0 [deg]", "psi_alpha0 [rad/s]", "optimizer", "ruled_out_by",
            "warm_start", "tracker", "attempts", "opt_status", "opt_iterations", "opt_cost",
            "resim_outcome", "resim_max_abs_psi_beta [1/m]", "resim_max_abs_alpha [rad]",
            "resim_final_max_abs_x", "opt_wall [s]", "wall [s]"]
    for c in controllers:
        cols += [c, "%s_max_abs_psi_beta [1/m]" % c]
    return cols


def _labels(limits, include_none):
    """The case labels of a study: ``--limits`` (degrees) and, unless left out, ``none``."""
    labels = list(recovery_limits.parse_limits(limits))
    if include_none and NONE not in labels:
        labels.append(NONE)
    if not labels:
        raise RecoveryError("no case to compute: --limits gives none and --skip-none "
                            "leaves out the no-limit case")
    return recovery_limits.labels_order(labels)


def _check_args(n, seed, stop, labels=(NONE,)):
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise RecoveryError("--points must be a whole number >= 1, got %r" % (n,))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise RecoveryError("--seed must be a whole number >= 0, got %r" % (seed,))
    horizon = recovery_opt.Settings().horizon
    if not (isinstance(stop, (int, float)) and math.isfinite(stop) and stop > horizon):
        raise RecoveryError("--stop must be a finite time above the optimiser's horizon "
                            "%g s, got %r" % (horizon, stop))
    steps = stop / STEP
    if abs(steps - round(steps)) > 1e-9 * steps:
        raise RecoveryError("--stop must be a whole multiple of %g s, got %r" % (STEP, stop))
    from moto_cosim.studies.sweep.points import BYTES_PER_ROW, MEMORY_BUDGET
    from moto_cosim.studies.sweep.spec import CONTROLLERS

    # a row per point and case, and one per controller
    most = MEMORY_BUDGET // (max(1, len(labels)) * (len(CONTROLLERS) + 1) * BYTES_PER_ROW)
    if n > most:
        raise RecoveryError("--points %d is more than the memory budget allows (at most %d)"
                            % (n, most))
    # the trajectories of one point kept for the warm starts: time, u and 4 states
    # at every STEP, for every controller
    needed = len(CONTROLLERS) * (int(steps) + 1) * 6 * 8
    if needed > MEMORY_BUDGET:
        raise RecoveryError("--stop %r s: the controllers' trajectories of one point would "
                            "need %.3g GiB, more than the memory budget of %.3g GiB"
                            % (stop, needed / 2**30, MEMORY_BUDGET / 2**30))


#: The finished points of a study in progress, in its result folder (JSON lines).
PARTIAL_FILE = "points.partial.jsonl"


def _identity(n, seed, stop, labels, controllers, settings, tracker) -> dict:
    """What determines the rows of a study (the header of its partial file)."""
    import dataclasses

    return json.loads(json.dumps({"format": 2, "points": int(n), "seed": int(seed),
                                  "stop": float(stop), "limits": list(labels),
                                  "controllers": list(controllers),
                                  "settings": dataclasses.asdict(settings),
                                  "tracker": dataclasses.asdict(tracker),
                                  "neighbour_pass": {
                                      "neighbours": recovery_point.NEIGHBOURS,
                                      "scales": list(recovery_point.NEIGHBOUR_SCALES),
                                      "fine_grid": recovery_point.FINE_GRID}},
                                 sort_keys=True))


def _read_partial(path, identity) -> dict:
    """{(limit, point): row} of a partial file of the same study (else RecoveryError)."""
    with open(path, "rb") as fh:
        lines = fh.read().split(b"\n")
    try:
        header = json.loads(lines[0].decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise RecoveryError("%s has a damaged header line; delete it to start over"
                            % path) from None
    if not isinstance(header, dict):
        raise RecoveryError("%s has a damaged header line; delete it to start over" % path)
    if header != identity:
        differ = sorted(k for k in set(header) | set(identity)
                        if header.get(k) != identity.get(k))
        raise RecoveryError("%s was started with other arguments (%s differ): run it with "
                            "those, or delete the file to start over"
                            % (path, ", ".join(differ)))
    rows = {}
    for line in lines[1:]:
        try:
            row = json.loads(line.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            continue  # a line cut by the interruption: that point is computed again
        if isinstance(row, dict) and "limit" in row and "point" in row:
            rows[(row["limit"], row["point"])] = row
    return rows


def _same_point(row, x0) -> bool:
    """Whether a row read back was computed from the initial state ``x0`` (bit for bit)."""
    keys = ("beta0 [rad]", "psi_beta0 [1/m]", "alpha0 [rad]", "psi_alpha0 [rad/s]")
    return all(row.get(k) == float(v) for k, v in zip(keys, x0))


def run_study(n: int = DEFAULT_POINTS, seed: int = DEFAULT_SEED, stop: float = DEFAULT_STOP,
              out="results/recovery", progress: bool = True,
              controllers: Optional[Sequence[str]] = None, resume: bool = False,
              limits=DEFAULT_LIMITS, include_none: bool = True, workers: Optional[int] = None,
              scheduler: Optional[str] = None, serial: bool = False) -> dict:
    """Run the study and write ``out/`` whole (:func:`moto_cosim.files.atomic_folder`).

    Parameters
    ----------
    n : int
        Points per case.
    seed : int
        Seed of the point sets.
    stop : float
        Stop time, s (> the optimiser's horizon, a multiple of 0.01 s).
    out : str or Path
        The result folder: ``points.csv``, ``summary.json``, one map
        ``limit-<label>.png`` per case, ``SECTION.md``.
    progress : bool
        A tqdm bar on stderr (points done of all cases).
    controllers : sequence of str or None
        Default :data:`moto_cosim.sweep.CONTROLLERS` (all of them).
    resume : bool
        Complete an interrupted study: the points finished before it are
        read back from ``out/points.partial.jsonl`` (every finished point is
        written there, flushed and fsync'ed, as it arrives) and not computed
        again; a row whose initial state is not the point's is computed
        again. Without it, a partial file is refused.
    limits : str or sequence
        The steering-angle limits, deg (``"30,45,60"``, :func:`recovery_limits.parse_limits`).
    include_none : bool
        Also the no-limit case ``none`` (the default).
    workers : int or None
        Worker processes of the Dask ``LocalCluster`` (default one per core).
    scheduler : str or None
        Address of a running Dask scheduler instead of a ``LocalCluster``.
    serial : bool
        Run in this process without Dask.

    Returns
    -------
    dict
        The summary written to ``summary.json``.
    """
    from moto_cosim.files.atomic import atomic_file, atomic_folder
    from moto_cosim.studies.recovery import tasks as recovery_exec
    from moto_cosim.studies.sweep.spec import CONTROLLERS

    labels = _labels(limits, include_none)
    _check_args(n, seed, stop, labels)
    if serial and scheduler is not None:
        raise RecoveryError("--serial and --scheduler exclude each other")
    if workers is not None and (isinstance(workers, bool) or int(workers) != workers
                                or workers < 1):
        raise RecoveryError("--workers must be a whole number >= 1, got %r" % (workers,))
    controllers = tuple(CONTROLLERS if controllers is None else controllers)
    params = model.Params()
    t_start = time.perf_counter()
    settings = recovery_opt.Settings()
    tracker = recovery_track.TrackerSettings()
    bounds = {lb: recovery_limits.psi_beta_max(lb, params) for lb in labels}
    points = {lb: recovery_limits.case_points(lb, n, seed, params) for lb in labels}
    out = Path(out)
    partial_path = out / PARTIAL_FILE
    identity = _identity(n, seed, stop, labels, controllers, settings, tracker)
    done = {}
    if partial_path.exists():
        if not resume:
            raise RecoveryError("%s holds an interrupted study: pass --resume to complete it, "
                                "or delete the file to start over" % partial_path)
        done = _read_partial(partial_path, identity)
    need = {"optimizer", "tracker", "resim_outcome", *controllers}
    kept_rows = {}
    for lb in labels:
        for i, x0 in enumerate(points[lb]):
            row = done.get((lb, i))
            if row is not None and _same_point(row, x0) and need <= row.keys():
                kept_rows[(lb, i)] = row
    # the widest case first: its points take the longest (IPOPT's iteration limit), and a
    # long task at the end of the queue would leave the other workers idle meanwhile
    order = sorted(labels, key=lambda lb: -bounds[lb])
    tasks = [(lb, i, x0) for lb in order for i, x0 in enumerate(points[lb])
             if (lb, i) not in kept_rows]
    client_check = None
    if tasks and scheduler is not None and not serial:
        from moto_cosim.studies.sweep.exec import connect

        client_check = connect(scheduler)  # an unreachable scheduler: one line, before work
        client_check.close()
    config = recovery_exec.make_config(labels, bounds, points, stop, TOL, STEP, controllers,
                                       settings, tracker, params)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_file(partial_path, "w", encoding="utf-8") as fh:  # the header, the rows kept
        fh.write(json.dumps(identity, sort_keys=True) + "\n")
        for key in sorted(kept_rows, key=lambda k: (labels.index(k[0]), k[1])):
            fh.write(json.dumps(kept_rows[key]) + "\n")
    partial = open(partial_path, "a", encoding="utf-8")
    rows = dict(kept_rows)
    pass_bar = [None]  # the progress bar of the pass that runs

    def sink(row):
        partial.write(json.dumps(row) + "\n")
        partial.flush()
        os.fsync(partial.fileno())
        rows[(row["limit"], row["point"])] = row
        if pass_bar[0] is not None:
            pass_bar[0].update(1)

    def run_pass(fn, pass_tasks, desc, total, initial=0):
        """``fn`` on ``pass_tasks``, each row to ``sink``; the number of workers (1: none ran)."""
        if progress:
            from tqdm import tqdm

            pass_bar[0] = tqdm(total=total, initial=initial, desc=desc, unit="pt",
                               file=sys.stderr)
        try:
            if not pass_tasks:
                return 1
            if serial:
                return recovery_exec.run_serial(fn, config, pass_tasks, sink)
            return recovery_exec.run_dask(fn, config, pass_tasks, sink, workers, scheduler)
        finally:
            if pass_bar[0] is not None:
                pass_bar[0].close()
                pass_bar[0] = None

    t_run = time.perf_counter()
    try:
        n_workers = run_pass(recovery_point.run_task, tasks, "recovery", len(labels) * n,
                             len(kept_rows))
        # the neighbour pass: the points left open, warm-started from proved neighbours' paths
        pass2 = _neighbour_tasks(rows, order, points, bounds, params)
        if pass2:
            run_pass(recovery_point.run_neighbour_task, pass2, "neighbour pass", len(pass2))
    finally:
        partial.close()
    run_wall = time.perf_counter() - t_run
    ordered = [rows[(lb, i)] for lb in labels for i in range(n)]
    missed, contradictions = {lb: [] for lb in labels}, []
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(ordered), desc="necessary conditions", unit="pt", file=sys.stderr)
    for row in ordered:  # the necessary conditions, evaluated here for every row
        lb = row["limit"]
        x0 = tuple(row[k] for k in ("beta0 [rad]", "psi_beta0 [1/m]", "alpha0 [rad]",
                                    "psi_alpha0 [rad/s]"))
        row["ruled_out_by"] = ruled_out(x0, bounds[lb], params)
        if bar is not None:
            bar.update(1)
        kept = [c for c in controllers if row[c] == Outcome.CONVERGED]
        if row["ruled_out_by"] and (kept or row["optimizer"] == "recovered"):
            contradictions.append((lb, row["point"]))
        if kept and row["optimizer"] != "recovered":
            missed[lb].append(row["point"])
            print("recovery: OPTIMISER MISSED limit %s point %d kept by %s"
                  % (lb, row["point"], ", ".join(kept)), file=sys.stderr)
    if bar is not None:
        bar.close()
    if contradictions:
        raise RecoveryError("the necessary condition rules out points that are recovered: "
                            "%s (a wrong bound)" % contradictions)
    wall = time.perf_counter() - t_start
    run = {"executor": "serial" if serial else ("dask " + (scheduler or "LocalCluster")),
           "workers": n_workers, "computed": len(tasks), "reused": len(kept_rows),
           "wall_s": wall, "compute_wall_s": run_wall,
           "cpu_s_of_the_points": sum(float(r.get("wall [s]", 0.0)) for r in ordered),
           "machine": "%s cores; 1-minute load average %s at the end"
                      % (os.cpu_count(), "%.1f" % os.getloadavg()[0]
                         if hasattr(os, "getloadavg") else "unknown")}
    summary = _summary(ordered, labels, bounds, n, seed, stop, controllers, missed, settings,
                       tracker, run, params)
    from moto_cosim.studies.recovery import files as recovery_files

    with atomic_folder(out, owned=recovery_files.owned) as tmp:
        recovery_files.write_all(Path(tmp), ordered, _columns(controllers), summary,
                                 controllers, params)
    partial_path.unlink(missing_ok=True)
    return summary


def _neighbour_tasks(rows, labels, points, bounds, params) -> list:
    """The tasks of the neighbour pass (:func:`recovery_point.run_neighbour_task`), in the
    order of ``labels`` (the widest case first, like the first pass).

    One per point of a case that the first pass did not prove and no necessary
    condition rules out, and that no earlier (interrupted) run gave its
    neighbour pass; its neighbours are the :data:`recovery_point.NEIGHBOURS`
    nearest points the *first* pass proved in the same case (so the pass does
    not depend on the order in which the points finish).
    """
    tasks = []
    for lb in labels:
        proved = [(i, tuple(points[lb][i]), rows[(lb, i)]["warm_start"])
                  for i in range(len(points[lb]))
                  if rows[(lb, i)]["optimizer"] == "recovered"
                  and not rows[(lb, i)].get("neighbour_pass")]
        if not proved:
            continue
        for i, x0 in enumerate(points[lb]):
            row = rows[(lb, i)]
            if row["optimizer"] == "recovered" or row.get("neighbour_pass"):
                continue
            if ruled_out(x0, bounds[lb], params):
                continue
            tasks.append((lb, i, row, recovery_point.nearest_proved(x0, proved, params)))
    return tasks


def _summary(rows, labels, bounds, n, seed, stop, controllers, missed, settings, tracker, run,
             params):
    cases = {}
    for lb in labels:
        sel = [r for r in rows if r["limit"] == lb]

        def frac(pred):
            return sum(1 for r in sel if pred(r)) / len(sel)

        proved = [r for r in sel if r["optimizer"] == "recovered"]
        ruled = [r for r in sel if r["ruled_out_by"]]
        opened = [r["point"] for r in sel if r["optimizer"] != "recovered"
                  and not r["ruled_out_by"]]
        by = {}
        for r in ruled:
            name = r["ruled_out_by"].split(":", 1)[0]
            by[name] = by.get(name, 0) + 1
        ctl = {c: frac(lambda r, c=c: r[c] == Outcome.CONVERGED) for c in controllers}
        keeps = {c: (sum(1 for r in proved if r[c] == Outcome.CONVERGED) / len(proved)
                     if proved else None) for c in controllers}
        cases[lb] = {
            "points": n,
            "seed": seed,
            "box": recovery_limits.case_box(lb, params),
            "psi_beta_max": {"value": bounds[lb], "unit": "1/m"},
            "steer_angle_max": {"value": recovery_limits.steer_limit_deg(lb, params),
                                "unit": "deg"},
            "optimizer_recovered_fraction": len(proved) / len(sel),
            "ruled_out_fraction": len(ruled) / len(sel),
            "open_fraction": len(opened) / len(sel),
            "controllers": ctl,
            "share_of_proved": keeps,
            "proved_by_tracker": {t: sum(1 for r in proved if r.get("tracker") == t)
                                  for t in ("tv-lqr", "fixed-K")},
            "ruled_out_by": by,
            "open_points": opened,
            "optimizer_missed_controller_points": len(missed[lb]),
            "missed_points": missed[lb],
            "lost_by_recovery_law": [r["point"] for r in proved
                                     if r["recovery"] != Outcome.CONVERGED]
            if "recovery" in controllers else [],
            "critical_angle_deg": math.degrees(critical_angle(bounds[lb], params)),
        }
    return {
        "limits": cases,
        "stop_s": stop,
        "tol": TOL,
        "engine": "continuous (controllers: solve_ivp LSODA rtol 1e-8, atol 1e-10 as the "
                  "sweep; re-simulations: DOP853 then LSODA, rtol 1e-10, atol 1e-12)",
        "optimizer": {
            "method": "direct multiple shooting, casadi + IPOPT (exact Hessian, MUMPS), "
                      "piecewise-constant u, RK4 in the shots",
            "settings": settings.as_dict(),
            "attempts": "warm starts from every converging controller trajectory, then the "
                        "state decaying linearly to 0 by 1.5 s, then 0.5 s (one attempt for "
                        "a point the roll-energy bound rules out); then, for a point "
                        "neither proved nor ruled out, the neighbour pass: the optimised "
                        "paths of the %d points proved in the first pass nearest to it in "
                        "the (alpha, z) plane, mirrored to its side (warm_start "
                        "neighbour-<point>), then the two decaying guesses on a finer knot "
                        "grid (fine_grid; warm_start fine-decay-<t>s)"
                        % recovery_point.NEIGHBOURS,
            "fine_grid": dict(recovery_point.FINE_GRID),
        },
        "proof": {
            "method": "re-simulation on the continuous plant of u = U_k - K(t) (x - x_ref(t)) "
                      "on [0, horizon] (x_ref the cubic Hermite interpolant of the knots), "
                      "then u = -K x (pole set 2); K(t) the time-varying LQR of the "
                      "linearization along the path (recovery_track), else the fixed pole "
                      "set 2 gain; converged as a sweep counts it",
            "tracker": tracker.as_dict(),
        },
        "classification": "converged: max(|beta|, |psi_beta|, |alpha|, |psi_alpha|)(t_stop) "
                          "< tol, never |alpha| >= pi/2 - 1e-3, |psi_beta| <= psi_beta_max "
                          "(controllers: at the 0.01 s samples)",
        "run": run,
    }
