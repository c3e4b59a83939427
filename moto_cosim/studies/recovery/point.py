"""One point of the recovery study: the controllers' runs and the optimiser's proof.

What a Dask worker runs (:func:`run_task`, pickled by reference) for one initial
state of one case (layer: studies.recovery). The bookkeeping, the point sets and
the summary are in :mod:`moto_cosim.studies.recovery.study`.
"""

from __future__ import annotations

import math
import time
from typing import Dict, Optional, Sequence

import numpy as np

from moto_cosim import model
from moto_cosim.status import Outcome
from moto_cosim.studies.recovery import opt as recovery_opt
from moto_cosim.studies.recovery import resim as recovery_resim
from moto_cosim.studies.recovery import track as recovery_track
from moto_cosim.studies.recovery.conditions import plane_coordinates
from moto_cosim.studies.recovery.physics import TOL
from moto_cosim.studies.recovery.physics import ruled_out as roll_energy_bound

__all__ = ["controller_outcomes", "recover_point", "run_task", "nearest_proved",
           "rederive_solution", "run_neighbour_task", "DEFAULT_STOP", "NEIGHBOURS", "FINE_GRID"]

#: Default end of the controllers' runs and of the proofs, s.
DEFAULT_STOP = 20.0
#: Proved points of the same case whose solutions warm-start an open point (the neighbour pass).
NEIGHBOURS = 5
#: The scales of the neighbour distance: rad of alpha, m rad/s of z.
NEIGHBOUR_SCALES = (0.1, 1.0)
#: The finer knot grid of the neighbour pass's last attempts
#: (:data:`moto_cosim.studies.recovery.opt.FINE_GRID`).
FINE_GRID = recovery_opt.FINE_GRID

# --------------------------------------------------------------------------
# the controllers


def controller_outcomes(config: dict, controllers: Sequence[str],
                        x0: Sequence[float]) -> Dict[str, dict]:
    """Each controller's run from ``x0`` on the sweep's continuous engine.

    Parameters
    ----------
    config : dict
        :func:`moto_cosim.sweep.make_worker_config` of a continuous sweep,
        with ``keep_trajectory`` set; with the sweep's ``psi_beta_max`` (the
        limited case) a sample beyond it makes the run ``diverged``.
    controllers : sequence of str
    x0 : sequence of 4 floats

    Returns
    -------
    dict
        ``{name: {"outcome", "max_abs_psi_beta", "trajectory"}}``
        (``max_abs_psi_beta`` in 1/m, NaN without a trajectory).
    """
    from moto_cosim.studies.sweep import point

    out = {}
    for c in controllers:
        row = point.run_point(config, c, x0)
        traj = row.get("trajectory")
        states = None if traj is None else traj.get("states")
        peak = float("nan") if states is None else float(np.max(np.abs(states[:, 1])))
        out[c] = {"outcome": row["outcome"], "max_abs_psi_beta": peak, "trajectory": traj}
    return out


# --------------------------------------------------------------------------
# one point


def recover_point(problem, x0: Sequence[float], psi_beta_max: float, K: Sequence[float],
                  warm_starts: Sequence[tuple] = (), stop: float = DEFAULT_STOP,
                  tol: float = TOL, max_attempts: Optional[int] = None,
                  tracker=None, guesses: Optional[Sequence[tuple]] = None) -> dict:
    """Search an input that recovers ``x0``, and prove it by re-simulation.

    The attempts, in order: every warm start given (a controller's
    trajectory), then the default guesses (the state decaying linearly to 0
    by 1.5 s, then by 0.5 s), until one re-simulation converges.

    Parameters
    ----------
    problem : moto_cosim.studies.recovery.opt.Problem
    x0 : sequence of 4 floats
        (rad, 1/m, rad, rad/s).
    psi_beta_max : float
        1/m.
    K : sequence of 4 floats
        Tracking and final feedback gain (``u = -K x``).
    warm_starts : sequence of (name, time, states, u)
        Trajectories to start IPOPT from.
    stop, tol : float
        Stop time (s) and convergence tolerance of the re-simulation.
    max_attempts : int or None
        At most this many attempts (None: all).
    tracker : moto_cosim.studies.recovery.track.TrackerSettings or None
        The weights of the time-varying LQR tracker of the proof (default
        ones). Each successful solve is re-simulated with that tracker
        (:mod:`moto_cosim.studies.recovery.track`) and, if it does not converge, with
        the fixed gain ``K`` (the tracker of the first round): either
        converging closed loop is a proof.
    guesses : sequence of (name, callable) or None
        Attempts instead of the default guesses (``callable()`` returns an
        ``(X, U)`` guess; the neighbour pass, :func:`run_neighbour_task`).

    Returns
    -------
    dict
        ``optimizer`` (``recovered`` / ``not-found``), ``warm_start``,
        ``tracker`` (``tv-lqr`` / ``fixed-K`` / ``''``),
        ``attempts``, ``opt_status``, ``opt_iterations`` (all attempts),
        ``opt_cost``, ``resim`` (the last :class:`recovery_opt.Resim` or
        None).
    """
    attempts = [(name, lambda t=t, s=s, u=u: recovery_opt.guess_from_trajectory(
        problem, t, s, u)) for name, t, s, u in warm_starts]
    if guesses is None:
        guesses = [("decay-%gs" % settle, lambda settle=settle:
                    recovery_opt.default_guess(problem, x0, settle)) for settle in (1.5, 0.5)]
    attempts += list(guesses)
    if max_attempts is not None:
        attempts = attempts[:max_attempts]
    iters, last, resim, tried = 0, None, None, 0
    for name, make in attempts:
        tried += 1
        opt = recovery_opt.solve(problem, x0, psi_beta_max, make())
        iters += opt.iterations
        last = opt
        if not opt.success:
            continue
        tv = recovery_track.design_tracker(opt.t, opt.X, opt.U, problem.params, tracker)
        for how, gain in (("tv-lqr", tv), ("fixed-K", None)):
            resim = recovery_resim.resimulate(opt, x0, K, psi_beta_max, stop=stop, tol=tol,
                                              params=problem.params, gain=gain)
            if resim.outcome == Outcome.CONVERGED:
                return {"optimizer": "recovered", "warm_start": name, "tracker": how,
                        "attempts": tried, "opt_status": opt.status, "opt_iterations": iters,
                        "opt_cost": opt.cost, "resim": resim}
    return {"optimizer": "not-found", "warm_start": "", "tracker": "", "attempts": tried,
            "opt_status": last.status if last else "", "opt_iterations": iters,
            "opt_cost": last.cost if last else float("nan"), "resim": resim}


def _tracker_settings(config: dict):
    """The proof's tracker settings of ``config`` (:func:`.tasks.make_config`)."""
    tr = dict(config["tracker"])
    tr["q_weights"] = tuple(tr["q_weights"])  # a list once it has travelled as JSON
    return recovery_track.TrackerSettings(**tr)


def _verdict_columns(res: dict) -> dict:
    """The columns of a row that :func:`recover_point`'s result ``res`` gives (all but the
    attempt and iteration counts, which a pass adds up)."""
    rs = res["resim"]
    return {"optimizer": res["optimizer"], "warm_start": res["warm_start"],
            "tracker": res["tracker"], "opt_status": res["opt_status"],
            "opt_cost": res["opt_cost"],
            "resim_outcome": rs.outcome if rs else "not-run",
            "resim_max_abs_psi_beta [1/m]": rs.max_abs_psi_beta if rs else math.nan,
            "resim_max_abs_alpha [rad]": rs.max_abs_alpha if rs else math.nan,
            "resim_final_max_abs_x": (max(abs(v) for v in rs.final) if rs else math.nan)}


# --------------------------------------------------------------------------
# the neighbour pass: warm starts from the proofs of nearby points


def nearest_proved(x0: Sequence[float], proved: Sequence[tuple], params: model.Params,
                   k: int = NEIGHBOURS) -> list:
    """The ``k`` entries of ``proved`` nearest to ``x0`` in the plane of
    :func:`~moto_cosim.studies.recovery.conditions.plane_coordinates`.

    Parameters
    ----------
    x0 : sequence of 4 floats
    proved : sequence of (index, x0, warm_start)
        Points proved in the first pass and the attempt that proved each.
    params : moto_cosim.model.Params
    k : int

    Returns
    -------
    list of (index, x0, warm_start)
        Nearest first (distance ``|d alpha| / 0.1 rad + |d z| / 1 m rad/s``; ties by
        index).
    """
    a, z = plane_coordinates(x0, params)
    sa, sz = NEIGHBOUR_SCALES

    def dist(entry):
        aj, zj = plane_coordinates(entry[1], params)
        return (abs(aj - a) / sa + abs(zj - z) / sz, entry[0])

    return sorted(proved, key=dist)[:k]


def rederive_solution(problem, config: dict, label: str, x0: Sequence[float],
                      warm_start: str):
    """The optimised path of a proved point again: its proving attempt repeated.

    The attempt is ``warm_start`` of its row (a controller's name: that
    controller's run from ``x0``; or ``decay-<t>s``); IPOPT is deterministic,
    so this is the path its proof re-simulated. Returns the
    :class:`moto_cosim.studies.recovery.opt.OptResult`, or None if the solve
    does not succeed.
    """
    x0 = tuple(float(v) for v in x0)
    if warm_start.startswith("decay-"):
        guess = recovery_opt.default_guess(problem, x0, float(warm_start[6:-1]))
    else:
        traj = controller_outcomes(config["cases"][label]["sweep"], [warm_start],
                                   x0)[warm_start]["trajectory"]
        if traj is None:
            return None
        guess = recovery_opt.guess_from_trajectory(problem, traj["time"], traj["states"],
                                                   traj["u"])
    opt = recovery_opt.solve(problem, x0, config["cases"][label]["psi_beta_max"], guess)
    return opt if opt.success else None


def run_neighbour_task(config: dict, task) -> dict:
    """The neighbour pass of one point the first pass left unproved: its updated row.

    Each neighbour's optimised path (:func:`rederive_solution`; mirrored,
    ``(x, u) -> (-x, -u)``, when its alpha0 has the other sign: (2.2) is odd)
    warm-starts IPOPT from the point's own ``x0``; a success is proved
    exactly as in the first pass (:func:`recover_point`: the TV-LQR, then the
    fixed gain, re-simulated on the continuous plant). If none is proved, the
    two decaying guesses of the first pass are tried on the finer knot grid
    :data:`FINE_GRID` (``warm_start`` ``fine-decay-<t>s``), proved the same way
    (the tracker and the re-simulation take the knots of the solve).

    Parameters
    ----------
    config : dict
        :func:`moto_cosim.studies.recovery.tasks.make_config`.
    task : tuple
        ``(label, index, row, neighbours)``: the first pass's row and
        :func:`nearest_proved`'s list.

    Returns
    -------
    dict
        The row, with ``neighbour_pass`` set; if proved, ``optimizer``
        ``recovered``, ``warm_start`` ``neighbour-<index>`` (or
        ``fine-decay-<t>s``), and the
        attempt's optimiser and re-simulation columns; the attempts and the
        walls add to those of the first pass.
    """
    from moto_cosim.studies.recovery import tasks as recovery_exec

    label, i, row, neighbours = task
    row = dict(row)
    x0 = tuple(float(row[k]) for k in ("beta0 [rad]", "psi_beta0 [1/m]", "alpha0 [rad]",
                                       "psi_alpha0 [rad/s]"))
    bound = config["cases"][label]["psi_beta_max"]
    params = model.Params(**config["params"])
    problem = recovery_exec.problem(config)
    tracker = _tracker_settings(config)
    t0 = time.perf_counter()
    tried, iters, found = 0, 0, None
    for j, xj, how in neighbours:
        sol = rederive_solution(problem, config, label, xj, how)
        if sol is None:
            continue
        sign = 1.0 if (x0[2] >= 0) == (float(xj[2]) >= 0) else -1.0
        res = recover_point(problem, x0, bound, config["K"], [], config["stop"],
                            config["tol"], tracker=tracker,
                            guesses=[("neighbour-%d" % j, lambda s=sol, g=sign:
                                      (g * s.X, g * s.U))])
        tried += res["attempts"]
        iters += res["opt_iterations"]
        if res["optimizer"] == "recovered":
            found = res
            break
    if found is None:
        res = recover_point(recovery_exec.problem(config, fine=True), x0, bound, config["K"],
                            [], config["stop"], config["tol"], tracker=tracker)
        tried += res["attempts"]
        iters += res["opt_iterations"]
        if res["optimizer"] == "recovered":
            found = dict(res, warm_start="fine-" + res["warm_start"])
    wall = time.perf_counter() - t0
    row["neighbour_pass"] = True
    row["attempts"] = int(row["attempts"]) + tried
    row["opt_iterations"] = int(row["opt_iterations"]) + iters
    row["opt_wall [s]"] = float(row["opt_wall [s]"]) + wall
    row["wall [s]"] = float(row["wall [s]"]) + wall
    if found is not None:
        row.update(_verdict_columns(found))
    return row


# --------------------------------------------------------------------------
# the study



def run_task(config: dict, task) -> dict:
    """One point of one case: its row of ``points.csv``.

    Parameters
    ----------
    config : dict
        :func:`moto_cosim.studies.recovery.tasks.make_config`.
    task : tuple
        ``(label, index, x0)``.

    Returns
    -------
    dict
        The row (JSON-able): the point, each controller's outcome and peak
        ``|psi_beta|``, the necessary condition that rules it out (or ``""``),
        the optimiser's verdict, the proof's tracker and re-simulation.
    """
    from moto_cosim.studies.recovery import tasks as recovery_exec

    label, i, x0 = task
    x0 = tuple(float(v) for v in x0)
    case = config["cases"][label]
    bound = case["psi_beta_max"]
    params = model.Params(**config["params"])
    controllers = config["controllers"]
    stop, tol = config["stop"], config["tol"]
    problem = recovery_exec.problem(config)
    t_start = time.perf_counter()
    ctl = controller_outcomes(case["sweep"], controllers, x0)
    kept = [c for c in controllers if ctl[c]["outcome"] == Outcome.CONVERGED]
    # the roll-energy bound here (it saves the attempts on a hopeless point); every
    # necessary condition is evaluated for the row on the client (recovery.ruled_out)
    why = roll_energy_bound(x0, bound, params, tol)
    warm = [(c, ctl[c]["trajectory"]["time"], ctl[c]["trajectory"]["states"],
             ctl[c]["trajectory"]["u"]) for c in kept if ctl[c]["trajectory"] is not None]
    t0 = time.perf_counter()
    res = recover_point(problem, x0, bound, config["K"], warm, stop, tol,
                        max_attempts=1 if (why and not kept) else None,
                        tracker=_tracker_settings(config))
    wall = time.perf_counter() - t0
    row = {"point": int(i), "limit": label, "psi_beta_max [1/m]": bound,
           "beta0 [rad]": x0[0], "psi_beta0 [1/m]": x0[1], "alpha0 [rad]": x0[2],
           "alpha0 [deg]": math.degrees(x0[2]), "psi_alpha0 [rad/s]": x0[3],
           "ruled_out_by": why, "attempts": res["attempts"],
           "opt_iterations": res["opt_iterations"], **_verdict_columns(res),
           "opt_wall [s]": wall}
    for c in controllers:
        row[c] = ctl[c]["outcome"]
        peak = ctl[c]["max_abs_psi_beta"]
        row["%s_max_abs_psi_beta [1/m]" % c] = float(peak) if np.isfinite(peak) else math.nan
    row["wall [s]"] = time.perf_counter() - t_start
    return row
