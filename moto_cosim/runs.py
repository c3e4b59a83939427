"""Running a scenario: co-simulation, references, summary and files, in one place.

:func:`plan_run` validates everything a run needs once (scenario, grid,
algorithm, overrides against the FMUs) and returns a :class:`RunPlan`;
:func:`execute` runs a plan: the co-simulation with
:func:`moto_cosim.master.simulate` and the monolithic references of
:mod:`moto_cosim.reference`, classified by :mod:`moto_cosim.outcomes`;
:func:`run_scenario` does both. :func:`summarize_run` is the
``summary.json`` object of a run and :func:`write_run` writes its files
(``result.csv``, ``system.ssd``, ``NAME.png``, ``summary.json``) as one set.

The gains come from the FMUs the run uses (their baked defaults, see
:mod:`moto_cosim.loops`): a run designs nothing and imports neither cvxpy nor
python-control (except the pole set 1 and observer set 1 cases, whose gains
no FMU bakes).
"""

from __future__ import annotations

import csv
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, Iterable, Mapping, Optional, Sequence, Union

import numpy as np

from . import loops, model, signals
from .errors import ScenarioError
from .files import atomic_file, atomic_folder
from .outcomes import (
    RUN_RULES,
    cosim_status,
    reference_status,
    rules_text,
    run_outcome,
    settling_time,
)
from .overrides import effective_parameters, parse_overrides, reference_setup, validate_overrides
from .scenarios import Scenario, _gains, check_grid, fmu_files, get_scenario, to_system

# master (fmpy), reference (scipy), ssp and plots (matplotlib) are imported
# where they are needed.

__all__ = [
    "Trajectory",
    "settling_time",
    "summarize_trajectory",
    "compare_trajectories",
    "ALGORITHMS",
    "REFERENCES",
    "RunPlan",
    "plan_run",
    "partner_overrides",
    "execute",
    "ScenarioRun",
    "run_scenario",
    "summarize_run",
    "write_csv",
    "write_figure",
    "write_run",
]

#: Coupling schemes of a run (those of :func:`moto_cosim.master.simulate`).
ALGORITHMS = ("sampled", "jacobi", "gauss-seidel")
#: The monolithic references a run can compare with.
REFERENCES = ("continuous", "sampled")


# ---------------------------------------------------------------------------
# Trajectories, their metrics and their agreement
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Trajectory:
    """The states and input of one run on its time grid.

    Parameters
    ----------
    label : str
        What produced it (``"co-simulation"``, ``"continuous"``, ``"sampled"``).
    time : ndarray, shape (n,)
        Time, s.
    states : ndarray, shape (n, 4)
        (beta, psi_beta, alpha, psi_alpha) in (rad, 1/m, rad, rad/s).
    u : ndarray, shape (n,)
        Control input, 1/(m s).
    status : str
        How the run ended: ``"completed"``, ``"fell"``, ``"diverged"``,
        ``"error"`` or ``"interrupted"``.
    message : str
        The simulator's message, if any.
    signals : dict of str to ndarray (n,)
        Other columns worth plotting (estimates, disturbance channels).
    """

    label: str
    time: object
    states: object
    u: object
    status: str = "completed"
    message: str = ""
    signals: dict = field(default_factory=dict)

    def __post_init__(self):
        time = np.asarray(self.time, dtype=float).reshape(-1)
        states = np.asarray(self.states, dtype=float).reshape(len(time), 4)
        u = np.asarray(self.u, dtype=float).reshape(len(time))
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "u", u)


def summarize_trajectory(traj, stop, step=None) -> dict:
    """Outcome metrics of one run.

    Parameters
    ----------
    traj : Trajectory
        The run.
    stop : float
        The stop time it was asked to reach, s.
    step : float or None
        The macro step, s: when the simulator stopped because the plant
        fell inside a step it discarded (status ``'fell'``, no recorded
        sample with ``|alpha| >= FALL_THRESHOLD``), ``fall_time`` is the
        end of that step, ``t[-1] + step``.

    Returns
    -------
    dict
        ``outcome`` (one of :data:`moto_cosim.outcomes.RUN_OUTCOMES`, by
        :func:`moto_cosim.outcomes.run_outcome`), ``fall_time`` (s or None),
        ``settling_time`` (s or None, see
        :func:`moto_cosim.outcomes.settling_time`; None unless
        converged or bounded), ``peak_abs_u`` (1/(m s)), ``peak_abs_state``
        {state: max |x_i|}, ``final_time`` (s),
        ``final_state`` {state: value}, ``status`` and ``message``.
    """
    outcome, fall_time = run_outcome(traj.time, traj.states, traj.status, stop, step)
    settle = None
    if outcome in ("converged", "bounded"):
        settle = settling_time(traj.time, traj.states)
    u = traj.u[np.isfinite(traj.u)]
    return {
        "outcome": outcome,
        "fall_time": fall_time,
        "settling_time": settle,
        "peak_abs_u": float(np.max(np.abs(u))) if len(u) else None,
        "peak_abs_state": {
            n: float(np.max(np.abs(traj.states[:, k]))) for k, n in enumerate(model.STATE_NAMES)
        } if len(traj.time) else None,
        "final_time": float(traj.time[-1]) if len(traj.time) else None,
        "final_state": {
            n: float(v) for n, v in zip(model.STATE_NAMES, traj.states[-1])
        } if len(traj.time) else None,
        "status": traj.status,
        "message": traj.message,
    }


def compare_trajectories(traj, ref, step) -> dict:
    """Largest absolute difference of each state between two runs on one grid.

    The comparison covers the common span: the samples of ``traj`` whose
    time is also a sample time of ``ref`` (within ``1e-6 step``), up to the
    end of the shorter run.

    Returns
    -------
    dict
        {state name: max |traj - ref|} in state units, plus ``"u"`` and
        ``"common_end"`` (s, the last compared time); None values when the
        runs share no sample.
    """
    idx = np.searchsorted(ref.time, traj.time)
    idx = np.clip(idx, 0, max(len(ref.time) - 1, 0))
    if len(ref.time) == 0:
        match = np.zeros(len(traj.time), dtype=bool)
    else:
        lo = np.clip(idx - 1, 0, len(ref.time) - 1)
        near_hi = np.abs(ref.time[idx] - traj.time)
        near_lo = np.abs(ref.time[lo] - traj.time)
        idx = np.where(near_lo < near_hi, lo, idx)
        match = np.minimum(near_lo, near_hi) <= 1e-6 * step
    out = {}
    if not np.any(match):
        for n in model.STATE_NAMES + ("u",):
            out[n] = None
        out["common_end"] = None
        return out
    a = traj.states[match]
    b = ref.states[idx[match]]
    ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    diff = np.abs(a[ok] - b[ok])
    for i, n in enumerate(model.STATE_NAMES):
        out[n] = float(diff[:, i].max()) if len(diff) else None
    du = np.abs(traj.u[match][ok] - ref.u[idx[match]][ok])
    du = du[np.isfinite(du)]
    out["u"] = float(du.max()) if len(du) else None
    out["common_end"] = float(traj.time[match][ok][-1]) if np.any(ok) else None
    return out


def _plot_outputs(scenario):
    """The co-simulation columns a scenario records."""
    s = get_scenario(scenario)
    out = ["plant.%s" % n for n in model.STATE_NAMES] + ["controller.u"]
    if s.use_n:
        out += ["plant.%s_meas" % n for n in model.STATE_NAMES]
    if s.observer is not None:
        out += ["observer.%s_hat" % n for n in model.STATE_NAMES]
    if s.profile != "none":
        out += ["disturbance.%s" % c for c in signals.CHANNELS]
    return out




def _cosim_trajectory(result):
    data = result.data
    names = data.dtype.names
    states = np.column_stack([data["plant." + n] for n in model.STATE_NAMES])
    signals_ = {n: np.asarray(data[n]) for n in names if n.split(".")[0] in
                ("observer", "disturbance") or n.endswith("_meas")}
    message = str(result.message or "")
    # the plant discards a step when it diverges (its flag 'diverged')
    diverged = "plant.diverged" in names and len(data) > 0 and bool(data["plant.diverged"][-1])
    status = cosim_status(result.status, message, diverged)
    return Trajectory("co-simulation", data["time"], states, data["controller.u"],
                      status=status, message=message, signals=signals_)


def _reference_trajectory(label, res):
    data = res.data
    states = np.column_stack([data[n] for n in model.STATE_NAMES])
    signals_ = {n: np.asarray(data[n]) for n in data.dtype.names
                if n.endswith("_hat") or n in ("dv", "w1", "w2", "w3", "w4",
                                               "n1", "n2", "n3", "n4")}
    status = reference_status(res.status)
    return Trajectory(label, data["time"], states, data["u"], status=status,
                      message=str(res.message), signals=signals_)


# ---------------------------------------------------------------------------
# Planning and running
# ---------------------------------------------------------------------------


@dataclass(frozen=True)
class RunPlan:
    """A validated run of a scenario: nothing is checked again when it runs.

    Attributes
    ----------
    scenario : Scenario
    stop, step : float
        Stop time and macro step, s (a whole number ``n`` of steps).
    n : int
        Number of macro steps.
    algorithm : str
        One of :data:`ALGORITHMS`.
    overrides : dict
        {component: {parameter: value}}, checked against the FMUs (Integer
        parameters as int).
    references : tuple of str
        Of :data:`REFERENCES`.
    files : dict
        {component: FMU path}.
    gains : moto_cosim.loops.Gains
        The scenario's gains (from the FMUs' baked defaults where they carry
        them).
    parameters : dict
        {component: {parameter: value}}: the FMU parameters of the run
        (scenario values, gains and overrides), computed once.
    """

    scenario: Scenario
    stop: float
    step: float
    n: int
    algorithm: str
    overrides: dict
    references: tuple
    files: dict
    gains: loops.Gains
    parameters: dict
    #: 'cs' (co-simulation, the default) or 'me' (Model Exchange: moto_cosim.me)
    interface: str = "cs"


def plan_run(scenario, step: Optional[float] = None, stop: Optional[float] = None,
             algorithm: str = "sampled",
             overrides: Union[None, Mapping, Iterable[str]] = None,
             fmu_dir=None, references: Sequence[str] = REFERENCES,
             fmi: int = 2, interface: str = "cs") -> RunPlan:
    """Validate a run (see :func:`run_scenario` for the parameters; ``interface``
    'me' integrates the FMUs' Model Exchange interfaces, :mod:`moto_cosim.me`).

    Raises
    ------
    ScenarioError
        For an unknown scenario, algorithm, reference, component or
        parameter, a bad value, or a stop time that is not a whole number of
        steps.
    """
    s = get_scenario(scenario)
    step = s.step if step is None else float(step)
    stop = s.stop if stop is None else float(stop)
    n = check_grid(stop, step)
    from . import master

    try:  # refused before anything is built or run: rows x columns x 8 bytes
        master.check_memory(n + 1, 1 + len(_plot_outputs(s)),
                            what="%s with step %r s and stop %r s" % (s.name, step, stop))
    except master.MemoryBudgetError as exc:
        raise ScenarioError("%s; use a larger step or a shorter stop" % exc) from None
    if algorithm not in ALGORITHMS:
        raise ScenarioError(
            "unknown algorithm %r: use sampled, jacobi or gauss-seidel" % (algorithm,)
        )
    for r in references:
        if r not in REFERENCES:
            raise ScenarioError("unknown reference %r" % (r,))
    if overrides is None:
        overrides = {}
    elif not isinstance(overrides, dict):
        overrides = parse_overrides(overrides)
    if fmi not in (2, 3):
        raise ScenarioError("FMI version %r: use 2 or 3" % (fmi,))
    if interface not in ("cs", "me"):
        raise ScenarioError("interface %r: use cs or me" % (interface,))
    files = fmu_files(s, fmu_dir, fmi)
    overrides = validate_overrides(s, overrides, files)
    gains = _gains(s, files)
    parameters = effective_parameters(s, overrides, files)
    from .errors import WorkBudgetError
    from .work import check_work, component_substeps

    try:  # substeps x steps, refused before anything runs (like the memory)
        check_work(None, n, "%s with step %r s and stop %r s" % (s.name, step, stop),
                   substeps=component_substeps((c, files[c], parameters.get(c))
                                               for c in files if files[c] is not None))
    except WorkBudgetError as exc:
        raise ScenarioError(str(exc)) from None
    return RunPlan(s, stop, step, n, algorithm, overrides, tuple(references), files, gains,
                   parameters, interface)


#: Components whose overrides also apply to the other run of a ch5 pair.
_SHARED_COMPONENTS = ("plant", "disturbance")


def partner_overrides(overrides: Mapping[str, Mapping[str, object]], partner: str
                      ) -> Dict[str, Dict[str, object]]:
    """The overrides that carry over to the partner of a chapter 5 pair."""
    return {c: dict(v) for c, v in overrides.items()
            if c in _SHARED_COMPONENTS and c in get_scenario(partner).components}


@dataclass
class ScenarioRun:
    """Everything one run of a scenario produced.

    Attributes
    ----------
    scenario : Scenario
    stop, step : float
        Stop time and macro step used, s.
    algorithm : str
        Coupling scheme.
    overrides : dict
        {component: {parameter: value}} applied.
    system : moto_cosim.ssp.System
        The co-simulated system.
    result : moto_cosim.master.Result
        The master's result (all recorded columns).
    cosim : Trajectory
        The co-simulation.
    continuous, sampled : Trajectory or None
        The monolithic references (None when skipped).
    reference_note : str
        Why the references were skipped ('' if they ran).
    wall_time : dict
        Seconds spent in the co-simulation and each reference.
    summary : dict
        See :func:`summarize_run`.
    interrupted : bool
        Ctrl-C stopped the co-simulation or the references; the summary's
        outcome is then ``'interrupted'``.
    plan : RunPlan or None
        The plan that was run (its gains and FMU parameters).
    written : dict or None
        The ``summary.json`` object as :func:`write_run` last wrote it (with
        ``columns``, ``partner_run``, ``files``).
    """

    scenario: Scenario
    stop: float
    step: float
    algorithm: str
    overrides: dict
    system: object
    result: object
    cosim: Trajectory
    continuous: object
    sampled: object
    reference_note: str
    wall_time: dict
    summary: dict = field(default_factory=dict)
    interrupted: bool = False
    plan: Optional[RunPlan] = None
    written: Optional[dict] = None


def run_scenario(scenario, step: Optional[float] = None, stop: Optional[float] = None,
                 algorithm: str = "sampled",
                 overrides: Union[None, Mapping, Iterable[str]] = None,
                 fmu_dir=None, references: Sequence[str] = REFERENCES,
                 fmi: int = 2) -> ScenarioRun:
    """Co-simulate a scenario and run its monolithic references.

    Parameters
    ----------
    scenario : Scenario or str
        The scenario (or its name).
    step : float or None
        Macro step h, s (default: the scenario's).
    stop : float or None
        Stop time, s (default: the scenario's); a whole number of steps.
    algorithm : {'sampled', 'jacobi', 'gauss-seidel'}
        Coupling scheme of the master.
    overrides : dict or iterable of str or None
        {component: {parameter: value}} or ``COMPONENT.PARAM=VALUE``
        strings; validated against the FMUs before anything runs.
    fmu_dir : path or None
        Folder of the FMUs (built there if missing).
    references : tuple of str
        Which references to run: ``'continuous'`` (solve_ivp on the grid
        t0 + k h) and/or ``'sampled'`` (the discrete-equivalent loop).
    fmi : {2, 3}
        Run the FMI 2.0 FMUs (``build/fmu``) or their FMI 3.0 versions
        (``build/fmu3``); the results are the same, bit for bit.

    Returns
    -------
    ScenarioRun

    Raises
    ------
    ScenarioError
        For an unknown scenario, component or parameter, a bad value, or a
        stop time that is not a whole number of steps -- before any
        simulation; or for a parameter value an FMU refuses when it is
        initialized (before the first step, nothing computed), or an FMU
        that cannot start: the message is the FMU's.

    Notes
    -----
    Ctrl-C during the co-simulation (the master stops at a communication
    point) or during the references gives a run with ``interrupted`` True:
    everything computed so far is kept, the references that did not run
    are None.
    """
    return execute(plan_run(scenario, step, stop, algorithm, overrides, fmu_dir, references,
                            fmi))


def execute(plan: RunPlan, progress=False) -> ScenarioRun:
    """Run a :class:`RunPlan` (see :func:`run_scenario`); ``progress``: show the
    co-simulation's progress on stderr once it lasts a second (see
    :func:`moto_cosim.master.simulate`)."""
    from . import master, reference

    s = plan.scenario
    stop, step, algorithm, overrides = plan.stop, plan.step, plan.algorithm, plan.overrides
    setup = reference_setup(s, overrides, parameters=plan.parameters)
    system = to_system(s, overrides, stop=stop, step=step, algorithm=algorithm,
                       files=plan.files, parameters=plan.parameters)

    wall = {}
    t = time.perf_counter()
    result = master.simulate(system, stop_time=stop, step=step, algorithm=algorithm,
                             outputs=_plot_outputs(s), on_error="return", progress=progress,
                             interface=plan.interface)
    wall["cosim"] = time.perf_counter() - t
    if len(result.data) == 0:
        # nothing was computed: an FMU refused its parameters at initialization
        # (a user error, in the FMU's words) or could not start
        from .result import start_failure

        raise ScenarioError(start_failure(result, s.name))
    cosim = _cosim_trajectory(result)

    continuous = sampled = None
    note = setup.note
    interrupted = result.status == "interrupted"
    if interrupted:
        note = "not run: the co-simulation was interrupted"
    elif setup.loop is not None:
        # the master's grid t_k = t0 + k h, bit for bit (t0 = 0); its last point may pass
        # ``stop`` by round-off (7 * 0.1 = 0.7000000000000001): integrate up to it
        t0 = 0.0
        grid = t0 + np.arange(plan.n + 1) * step
        t_end = max(stop, float(grid[-1]))
        try:
            if "continuous" in plan.references:
                t = time.perf_counter()
                res = reference.simulate_continuous(
                    setup.loop, setup.x0, t_end, t0=t0, t_eval=grid,
                    rate_bound=setup.rate_bound
                )
                wall["continuous"] = time.perf_counter() - t
                continuous = _reference_trajectory("continuous", res)
            if "sampled" in plan.references:
                t = time.perf_counter()
                res = reference.simulate_sampled(
                    setup.loop, setup.x0, stop, step, substeps=setup.substeps,
                    observer_substeps=setup.observer_substeps, rate_bound=setup.rate_bound,
                )
                wall["sampled"] = time.perf_counter() - t
                sampled = _reference_trajectory("sampled", res)
        except reference.LoopError as exc:  # e.g. x0 beyond the reference's fall angle
            note = "the reference cannot run: %s" % exc
        except KeyboardInterrupt:  # Ctrl-C: keep the co-simulation and what ran
            interrupted = True
            note = "interrupted (Ctrl-C) while the references ran"
    run = ScenarioRun(s, stop, step, algorithm, overrides, system, result, cosim,
                      continuous, sampled, note, wall, interrupted=interrupted, plan=plan)
    run.summary = summarize_run(run)
    return run


def summarize_run(run) -> dict:
    """The ``summary.json`` object of a run.

    Keys: ``scenario``, ``title``, ``chapter``, ``case``, ``figures``,
    ``thesis_claim``, ``expected_outcomes``, ``claim_holds`` (the outcome is
    one the claim allows), ``settings`` (plant, controller, gains, x0,
    xhat0, profile, connected channels, stop, step, algorithm, overrides),
    the metrics of :func:`summarize_trajectory` of the co-simulation
    (``outcome``, ``fall_time``, ``settling_time``, ``peak_abs_u``,
    ``final_time``, ``final_state``, ``status``, ``message``),
    ``max_abs_error_vs_continuous`` and ``max_abs_error_vs_sampled`` (per
    state, see :func:`compare_trajectories`; None when the reference was
    skipped), ``reference`` (the metrics of each reference and the note why
    it was skipped), ``gains``, ``partner``, ``rules`` and ``units``. Wall
    times are left out (in :attr:`ScenarioRun.wall_time`), so that a rerun
    writes the same file.
    """
    s = run.scenario
    metrics = summarize_trajectory(run.cosim, run.stop, run.step)
    connected = (["dv"] if s.use_dv else []) + (
        ["w1", "w2", "w3", "w4"] if s.use_w else []) + (
        ["n1", "n2", "n3", "n4"] if s.use_n else [])
    eff = run.plan.parameters if run.plan is not None else effective_parameters(
        s, run.overrides)
    x0 = [float(eff["plant"][n + "0"]) for n in model.STATE_NAMES]
    xhat0 = ([float(eff["observer"][n + "_hat0"]) for n in model.STATE_NAMES]
             if "observer" in eff else None)
    out = {
        "scenario": s.name,
        "title": s.title,
        "chapter": s.chapter,
        "case": s.case,
        "figures": list(s.figures),
        "thesis_claim": s.thesis_claim,
        "expected_outcomes": sorted(s.expected),
        "notes": s.notes,
        "settings": {
            "plant": s.plant,
            "controller": s.controller,
            "gains": s.gains,
            "observer": s.observer,
            "x0": x0,
            "xhat0": xhat0,
            "profile": s.profile,
            "connected": connected,
            "controller_reads": "measurements (plant.*_meas)" if s.use_n else (
                "observer estimates" if s.observer else "plant states"),
            "stop": run.stop,
            "step": run.step,
            "algorithm": run.algorithm,
            "overrides": {
                "%s.%s" % (c, k): v for c, vals in sorted(run.overrides.items())
                for k, v in sorted(vals.items())
            },
        },
    }
    if run.plan is not None and run.plan.interface != "cs":
        out["settings"]["interface"] = run.plan.interface
    out.update(metrics)
    if run.interrupted:
        out["outcome"] = "interrupted"
    # an interrupted or failed run says nothing about the thesis's claim
    out["claim_holds"] = (None if out["outcome"] in ("interrupted", "error")
                          else out["outcome"] in s.expected)
    refs = {"note": run.reference_note}
    for label, traj in (("continuous", run.continuous), ("sampled", run.sampled)):
        key = "max_abs_error_vs_%s" % label
        if traj is None:
            out[key] = None
            refs[label] = None
            continue
        cmp = compare_trajectories(run.cosim, traj, run.step)
        out[key] = {n: cmp[n] for n in model.STATE_NAMES}
        m = summarize_trajectory(traj, run.stop, run.step)
        m["max_abs_error_u"] = cmp["u"]
        m["common_end"] = cmp["common_end"]
        refs[label] = m
    out["reference"] = refs
    gains = run.plan.gains if run.plan is not None else _gains(s)
    out["gains"] = gains.as_dict()
    out["partner"] = s.partner
    out["rules"] = rules_text(RUN_RULES)
    out["units"] = dict(
        zip(model.STATE_NAMES, model.STATE_UNITS),
        u="1/(m s)", time="s", fall_time="s", settling_time="s", peak_abs_u="1/(m s)",
    )
    return out


# ---------------------------------------------------------------------------
# Files of a run
# ---------------------------------------------------------------------------


def _csv_columns(run):
    """(name, values (n,) or None per row, unit) of result.csv."""
    units = dict(zip(model.STATE_NAMES, model.STATE_UNITS))
    units.update(u="1/(m.s)", time="s")
    units.update(zip(signals.CHANNELS, signals.CHANNEL_UNITS))
    data = run.result.data
    cols = []
    for name in data.dtype.names:
        var = name.split(".", 1)[-1]
        base = var[:-5] if var.endswith("_meas") else var[:-4] if var.endswith("_hat") else var
        cols.append((name, np.asarray(data[name], dtype=float), units.get(base, "")))
    for label, traj in (("continuous", run.continuous), ("sampled", run.sampled)):
        if traj is None:
            continue
        idx = np.searchsorted(traj.time, run.cosim.time)
        ok = idx < len(traj.time)
        ok[ok] = np.abs(traj.time[idx[ok]] - run.cosim.time[ok]) <= 1e-6 * run.step
        for k, n in enumerate(model.STATE_NAMES + ("u",)):
            values = traj.u if n == "u" else traj.states[:, k]
            col = np.full(len(run.cosim.time), np.nan)
            col[ok] = values[idx[ok]]
            cols.append(("%s.%s" % (label, n), col, units[n]))
    return cols


def write_csv(run, path) -> Dict[str, str]:
    """Write the co-simulation and the references, one row per macro step.

    Columns: ``time`` (s), the co-simulation's ``component.variable``
    columns, and ``continuous.<state>``, ``sampled.<state>`` (and ``.u``)
    of the references on the same grid; a reference that stopped earlier
    (it fell or diverged) leaves its cells empty. Units are listed in
    ``summary.json`` under ``columns``.

    Returns
    -------
    dict
        {column: unit}.
    """
    cols = _csv_columns(run)
    with atomic_file(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([c[0] for c in cols])
        for i in range(len(run.cosim.time)):
            w.writerow(["" if not math.isfinite(c[1][i]) else repr(float(c[1][i]))
                        for c in cols])
    return {c[0]: c[2] for c in cols}


def _extra_panel(run):
    s = run.scenario
    c = run.cosim
    if s.observer is not None:
        curves = [
            ("e_%s" % n, c.time, c.states[:, k] - c.signals["observer.%s_hat" % n])
            for k, n in enumerate(model.STATE_NAMES)
        ]
        return {"title": "estimation error x - xhat (co-simulation)",
                "ylabel": "e (state units)", "curves": curves}
    if s.profile != "none":
        names = ["dv"] if (s.use_dv or s.use_w) else []
        names += ["w%d" % i for i in range(1, 5)] if s.use_w else []
        names += ["n%d" % i for i in range(1, 5)] if s.use_n else []
        curves = [(n, c.time, np.asarray(c.signals["disturbance." + n])) for n in names]
        return {"title": "disturbance %s (connected: %s)"
                % (s.profile, ", ".join(n for n in names if n != "dv" or s.use_dv)),
                "ylabel": "dv (m/s), w, n", "curves": curves}
    return None


def write_figure(run, path, partner=None) -> Path:
    """Draw the scenario's figure (overlaying the ch5 partner run if given)."""
    from . import plots

    s = run.scenario
    runs = []
    pair = [run] if partner is None else sorted(
        [run, partner], key=lambda r: r.scenario.controller != "forwarding")
    for r in pair:
        if r.scenario.observer is not None:
            label = "output feedback"
        else:
            label = {"forwarding": "forwarding", "hinf": "H-infinity", "recovery": "recovery",
                     "state-feedback": "linear" if r.scenario.chapter == 5
                     else "state feedback"}[r.scenario.controller]
        runs.append({
            "label": label,
            "cosim": r.cosim,
            "reference": r.continuous,
            "outcome": r.summary["outcome"],
            "fall_time": r.summary["fall_time"],
        })
    outcome = "; ".join("%s: %s" % (r["label"], r["outcome"]) for r in runs)
    title = "%s  (thesis fig. %s)\n%s\n%s, h = %g s: %s" % (
        s.name if partner is None else s.name.rsplit("-", 1)[0],
        ", ".join(s.figures), s.title if partner is None else
        s.title.split(", ", 1)[1], run.algorithm, run.step, outcome)
    extra = _extra_panel(run)
    if extra is None:
        text = []
        for r, item in zip(pair, runs):
            sm = r.summary
            ref = sm["reference"]["continuous"]
            text += ["%s" % item["label"],
                     "  outcome        %s" % sm["outcome"],
                     "  settling time  %s" % _fmt_time(sm["settling_time"]),
                     "  fall time      %s" % _fmt_time(sm["fall_time"]),
                     "  peak |u|       %.4g 1/(m s)" % (sm["peak_abs_u"] or 0.0),
                     "  reference      %s" % (ref["outcome"] if ref else "skipped"),
                     "  max |x - x_ref| %s" % _max_error(sm["max_abs_error_vs_continuous"]),
                     ""]
        extra = {"text": text}
    return plots.plot_scenario(path, title, runs, extra=extra)


def _max_error(errors):
    if not errors:
        return "-"
    values = [v for v in errors.values() if v is not None]
    return "%.3g" % max(values) if values else "-"


#: Names of the files a run writes besides its figure.
_RUN_FILES = ("result.csv", "system.ssd", "summary.json")


def _owned_names(out):
    """Which entries of an existing result folder belong to an earlier run's set."""
    from .scenarios import SCENARIOS

    names = set(_RUN_FILES) | {"%s.%s" % (n, ext) for n in SCENARIOS for ext in ("png", "ssp")}
    try:
        with open(Path(out) / "summary.json", encoding="utf-8") as fh:
            files = json.load(fh).get("files") or {}
        names |= {str(v) for v in files.values() if "/" not in str(v)}
    except (OSError, ValueError, AttributeError):
        pass
    return names.__contains__


def write_run(run, out_dir, partner=None) -> Dict[str, Path]:
    """Write ``result.csv``, ``system.ssd``, ``NAME.ssp``, ``NAME.png`` and ``summary.json``.

    ``system.ssd`` is the system read as it ran (its FMU sources relative to
    the folder, so it opens where the FMUs were built); ``NAME.ssp`` is the
    same system as a self-contained SSP archive with its FMUs (what
    ``moto-cosim export NAME`` writes), which other SSP tools open as it is.

    The files are written into a temporary folder next to ``out_dir`` and put
    in place as a whole (:func:`moto_cosim.files.atomic_folder`): a reader
    sees all files of the previous run or all files of this one, concurrent
    runs into one folder do not mix (the last one wins), and a failure or
    Ctrl-C while writing (a full disk at the figure) leaves the previous
    files and no temporary folder. The files of an earlier run that this one
    does not write (another scenario's figure) are removed; other files of
    the folder are kept.

    Parameters
    ----------
    run : ScenarioRun
    out_dir : str or Path
        Folder (created).
    partner : ScenarioRun or None
        The other run of a chapter 5 pair, overlaid in the figure and
        summarized under ``partner_run``.

    Returns
    -------
    dict
        {"csv", "ssd", "ssp", "figure", "summary": Path} (in ``out_dir``).
    """
    from . import ssp

    out = Path(out_dir)
    name = run.scenario.name
    names = {
        "csv": "result.csv",
        "ssd": "system.ssd",
        "ssp": "%s.ssp" % name,
        "figure": "%s.png" % name,
        "summary": "summary.json",
    }
    with atomic_folder(out, owned=_owned_names(out)) as tmp:
        columns = write_csv(run, tmp / names["csv"])
        ssp.write_system(run.system, tmp / names["ssd"])
        ssp.write_system(run.system, tmp / names["ssp"])
        write_figure(run, tmp / names["figure"], partner)
        summary = dict(run.summary)
        summary["columns"] = columns
        if partner is not None:
            p = partner.summary
            summary["partner_run"] = {
                k: p[k] for k in ("scenario", "outcome", "fall_time", "settling_time",
                                  "peak_abs_u", "claim_holds")
            }
            summary["partner_run"]["overrides"] = p["settings"]["overrides"]
        summary["files"] = dict(names)
        with open(tmp / names["summary"], "w") as fh:
            json.dump(summary, fh, indent=2, sort_keys=False)
            fh.write("\n")
    run.written = summary
    return {k: out / v for k, v in names.items()}


def _fmt_time(t):
    return "-" if t is None else "%.3f s" % t

