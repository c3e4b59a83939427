"""The simulation cases of the thesis as named scenarios.

A :class:`Scenario` is one simulation case of chapters 3, 4 and 5 of Yuan
(2007): the plant model, the controller and where its gains come from, the
observer and the disturbance where the case has them (and which disturbance
channels reach the plant), the initial state, the stop time and macro step,
and the outputs to plot. :data:`SCENARIOS` holds every case, by name.

The components of a scenario carry the same names everywhere: ``plant``,
``controller``, ``observer``, ``disturbance``. A chapter 5 case is a pair of
scenarios (``ch5-caseN-forwarding`` and ``ch5-caseN-linear``) whose figure
overlays both, as the thesis's figures do.

Outcome and settling time (the rules of :func:`summarize_trajectory`):

* ``fell`` -- the plant reported a fall (``|alpha|`` reached its
  ``fall_angle``, set to :data:`FALL_THRESHOLD` = pi/2 - 1e-3 in every
  scenario, the fall event of the monolithic reference) or the trajectory
  reaches ``|alpha| >= FALL_THRESHOLD``;
* ``diverged`` -- a state became non-finite or exceeded
  :data:`DIVERGENCE_BOUND` in magnitude, or the simulator reported a
  divergence;
* ``converged`` -- every state stays below :data:`CONVERGED_TOL` in
  magnitude over the last :data:`CONVERGED_FRACTION` of the run;
* ``bounded`` -- anything else (the run completed, the states stayed
  finite, but they do not settle below the tolerance -- for example under a
  persistent disturbance).
* ``interrupted`` -- Ctrl-C stopped the run (the files hold every row up
  to that moment);
* ``error`` -- an FMU failed during the run (the message names the
  component, the time and the FMU's own message).

The settling time is the time after which every state ``x_i`` stays within
its band ``max(SETTLING_FRACTION * max|x_i|, SETTLING_FLOOR)`` up to the
end of the run (``None`` when the last sample is outside the band or the
motorcycle fell).
"""

import copy
import csv
import functools
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import model, signals
from .errors import ScenarioError
from .files import atomic_file

# design (cvxpy), build, ssp, master (fmpy) and reference (scipy) are
# imported where they are needed, so that ``moto-cosim list`` stays fast.

__all__ = [
    "Scenario",
    "ScenarioError",
    "SCENARIOS",
    "FIGURES",
    "COMPONENTS",
    "OUTCOMES",
    "CONVERGED_TOL",
    "CONVERGED_FRACTION",
    "SETTLING_FRACTION",
    "SETTLING_FLOOR",
    "DIVERGENCE_BOUND",
    "FALL_THRESHOLD",
    "get_scenario",
    "scenario_names",
    "Trajectory",
    "settling_time",
    "summarize_trajectory",
    "compare_trajectories",
    "fmu_names",
    "scenario_gains",
    "component_parameters",
    "connections",
    "parse_overrides",
    "validate_overrides",
    "effective_parameters",
    "ReferenceSetup",
    "reference_setup",
    "check_grid",
    "fmu_files",
    "to_system",
    "ScenarioRun",
    "run_scenario",
    "summarize_run",
    "write_csv",
    "write_figure",
    "write_run",
    "cli_list",
    "cli_run",
]

#: Component names, the same in every scenario.
COMPONENTS = ("plant", "controller", "observer", "disturbance")

#: The outcomes of a run (see the module documentation).
OUTCOMES = ("converged", "fell", "diverged", "bounded", "interrupted", "error")

#: |state| below which a state counts as converged (state units).
CONVERGED_TOL = 1e-3
#: Fraction of the run at its end over which convergence is checked.
CONVERGED_FRACTION = 0.1
#: Settling band, relative to the peak |x_i| of each state.
SETTLING_FRACTION = 0.02
#: Smallest settling band (state units).
SETTLING_FLOOR = 1e-3
#: |state| above which a trajectory counts as diverged (state units).
DIVERGENCE_BOUND = 1e3
#: |alpha| at which the motorcycle counts as fallen, rad: the plant FMU's
#: ``fall_angle`` in every scenario and the fall event of the monolithic
#: reference (``moto_cosim.reference.FALL_THRESHOLD``).
FALL_THRESHOLD = model.FALL_ANGLE - 1e-3

_PLANT_MODELS = ("linear", "reduced")
_CONTROLLERS = ("state-feedback", "hinf", "forwarding")
_GAINS = ("pole-set1", "pole-set2", "hinf", "forwarding")
_OBSERVERS = (None, "set1", "set2")


@dataclass(frozen=True)
class Scenario:
    """One simulation case of the thesis.

    Parameters
    ----------
    name : str
        Unique name, e.g. ``"ch5-case1-forwarding"``.
    chapter : int
        Thesis chapter (3, 4 or 5).
    case : str
        The case as the thesis names it, e.g. ``"case 1"``.
    title : str
        One line describing the case.
    figures : tuple of str
        Thesis figures of the case, e.g. ``("5.2",)``.
    thesis_claim : str
        What the thesis says the simulation shows (its caption or text).
    expected : frozenset of str
        Outcomes (of :data:`OUTCOMES`) consistent with the thesis's claim.
    plant : str
        Plant model: ``"linear"`` (2.5) or ``"reduced"`` (the nonlinear
        model (2.2)).
    controller : str
        ``"state-feedback"`` (u = -K x), ``"hinf"`` (u = +K x) or
        ``"forwarding"`` (5.43).
    gains : str
        Where the gains come from: ``"pole-set1"`` (3.4), ``"pole-set2"``
        (3.5), ``"hinf"`` (LMI (4.25)) or ``"forwarding"`` (section 5.3.3),
        designed by :mod:`moto_cosim.design` at the nominal parameters.
    x0 : tuple of 4 floats
        Initial state (beta, psi_beta, alpha, psi_alpha) in
        (rad, 1/m, rad, rad/s).
    stop : float
        Stop time, s.
    step : float
        Macro (communication) step, s.
    observer : str or None
        Observer pole set (``"set1"`` (3.11) or ``"set2"`` (3.12)) for
        observer-based output feedback, else None.
    observer_error : tuple of 4 floats or None
        Initial estimation error e0 = x0 - xhat0 (state units).
    profile : str
        Disturbance profile of :mod:`moto_cosim.signals` (``"none"``: no
        disturbance component).
    use_dv, use_w, use_n : bool
        Which channels of the disturbance reach the plant: the speed
        deviation (a real speed change), the additive process disturbance
        w1..w4, the measurement noise n1..n4 (the controller then reads the
        plant's noisy measurements).
    outputs : tuple of str
        Plant outputs plotted against time (with the control input u).
    partner : str or None
        The other scenario of a chapter 5 pair (its figure overlays both).
    notes : str
        How the case was read from the thesis (initial state, wiring).
    """

    name: str
    chapter: int
    case: str
    title: str
    figures: tuple
    thesis_claim: str
    expected: frozenset
    plant: str
    controller: str
    gains: str
    x0: tuple
    stop: float
    step: float = 1e-3
    observer: object = None
    observer_error: object = None
    profile: str = "none"
    use_dv: bool = False
    use_w: bool = False
    use_n: bool = False
    outputs: tuple = model.STATE_NAMES
    partner: object = None
    notes: str = ""

    def __post_init__(self):
        if self.plant not in _PLANT_MODELS:
            raise ScenarioError("scenario %r: unknown plant %r" % (self.name, self.plant))
        if self.controller not in _CONTROLLERS:
            raise ScenarioError(
                "scenario %r: unknown controller %r" % (self.name, self.controller)
            )
        if self.gains not in _GAINS:
            raise ScenarioError("scenario %r: unknown gains %r" % (self.name, self.gains))
        if self.observer not in _OBSERVERS:
            raise ScenarioError(
                "scenario %r: unknown observer %r" % (self.name, self.observer)
            )
        if (self.observer is None) != (self.observer_error is None):
            raise ScenarioError(
                "scenario %r: observer and observer_error go together" % self.name
            )
        if len(self.x0) != 4 or not all(math.isfinite(v) for v in self.x0):
            raise ScenarioError("scenario %r: x0 must be 4 finite numbers" % self.name)
        if not (self.stop > 0 and self.step > 0):
            raise ScenarioError("scenario %r: stop and step must be > 0" % self.name)
        if not set(self.expected) <= set(OUTCOMES):
            raise ScenarioError("scenario %r: unknown expected outcome" % self.name)
        if self.profile == "none" and (self.use_dv or self.use_w or self.use_n):
            raise ScenarioError(
                "scenario %r: channels connected without a disturbance" % self.name
            )

    @property
    def components(self):
        """Names of the components of this scenario (tuple of str)."""
        names = ["plant", "controller"]
        if self.observer is not None:
            names.append("observer")
        if self.profile != "none":
            names.append("disturbance")
        return tuple(names)

    @property
    def xhat0(self):
        """Initial estimate x0 - e0 (tuple of 4 floats), or None."""
        if self.observer_error is None:
            return None
        return tuple(a - b for a, b in zip(self.x0, self.observer_error))

    def line(self):
        """One line for ``moto-cosim list``."""
        figs = self.figures[0] if len(self.figures) == 1 else (
            "%s-%s" % (self.figures[0], self.figures[-1])
        )
        return "%-34s fig %-8s %s" % (self.name, figs, self.title)


_DEG = math.pi / 180.0
_X3 = (0.1, 0.1, 0.1, 0.1)
_E_I = (0.1, 0.1, 0.1, 0.1)
_E_II = (0.2, 0.0, 0.2, 0.0)
_X4 = (0.03, 0.03, 0.05, 0.05)
_CONVERGED = frozenset({"converged"})
_NEIGHBOURHOOD = frozenset({"converged", "bounded"})
_BLOWS_UP = frozenset({"fell", "diverged"})


def _ch3():
    common = dict(chapter=3, controller="state-feedback", x0=_X3, stop=10.0)
    out = [
        Scenario(
            name="ch3-state-feedback-set1",
            case="state feedback, gain (3.6)",
            title="state feedback, pole set 1 (3.4), linearized plant",
            figures=("3.1",),
            thesis_claim="Figure 3.1: the closed loop converges, but the control force is not "
            "smooth enough and the overshoots are large; gain (3.7) performs better.",
            expected=_CONVERGED,
            plant="linear",
            gains="pole-set1",
            **common,
        ),
        Scenario(
            name="ch3-state-feedback-set2",
            case="state feedback, gain (3.7)",
            title="state feedback, pole set 2 (3.5), linearized plant",
            figures=("3.2",),
            thesis_claim="Figure 3.2: the closed loop converges; the control force is very "
            "smooth and the overshoots are small.",
            expected=_CONVERGED,
            plant="linear",
            gains="pole-set2",
            **common,
        ),
        Scenario(
            name="ch3-state-feedback-set2-nonlinear",
            case="state feedback, gain (3.7), nonlinear plant",
            title="state feedback, pole set 2 (3.5), nonlinear plant (2.2)",
            figures=("3.3",),
            thesis_claim="Figure 3.3: the nonlinear plant is also stabilized by the linear "
            "state feedback controller (locally, with reasonably good performance).",
            expected=_CONVERGED,
            plant="reduced",
            gains="pole-set2",
            **common,
        ),
    ]
    obs = [
        ("set1", "i", "3.13", "3.11", "3.4", "linear"),
        ("set1", "ii", "3.13", "3.11", "3.5", "linear"),
        ("set2", "i", "3.14", "3.12", "3.6", "linear"),
        ("set2", "ii", "3.14", "3.12", "3.7", "linear"),
        ("set2", "i", "3.14", "3.12", "3.8", "reduced"),
    ]
    for pset, err, gain, poles, fig, plant in obs:
        e0 = _E_I if err == "i" else _E_II
        nonlinear = plant == "reduced"
        name = "ch3-observer-%s-%s" % (pset, "nonlinear" if nonlinear else err)
        if pset == "set1":
            claim = (
                "Figure %s: some trajectory diverges; the observer gain (3.13) is not "
                "appropriate; the observer gain (3.14) performs better." % fig
            )
            expected = _BLOWS_UP
        elif nonlinear:
            claim = (
                "Figure 3.8: the nonlinear plant is also stabilized by the linear output "
                "feedback controller (locally)."
            )
            expected = _CONVERGED
        else:
            claim = (
                "Figure %s: all trajectories converge nicely; the observer gain (3.14) is "
                "appropriate." % fig
            )
            expected = _CONVERGED
        out.append(
            Scenario(
                name=name,
                case="output feedback, gains (3.7) and (%s), initial errors (%s)"
                % (gain, err),
                title="observer pole %s (%s), e0 (%s), %s plant"
                % (pset.replace("set", "set "), poles, err,
                   "nonlinear" if nonlinear else "linearized"),
                figures=(fig,),
                thesis_claim=claim,
                expected=expected,
                plant=plant,
                gains="pole-set2",
                observer=pset,
                observer_error=e0,
                notes="x0 = (0.1, 0.1, 0.1, 0.1), e0 = %s, xhat0 = x0 - e0; the observer "
                "reads y = (beta, alpha) and the applied u." % (e0,),
                **common,
            )
        )
    return out


def _ch4():
    common = dict(chapter=4, controller="hinf", gains="hinf", stop=20.0)
    wiring = (
        "Appendix C wiring (ReadingNotes 10): only w1..w4 reach the plant, "
        "w4 carrying (c/p) dv; dv does not change the plant's speed."
    )
    return [
        Scenario(
            name="ch4-case1",
            case="case 1",
            title="H-infinity, linearized plant, dv(t) and w(t) of Appendix C",
            figures=("4.1", "4.2", "4.3"),
            thesis_claim="Figure 4.2: the trajectory converges to a neighbourhood of the "
            "origin; the disturbance is rejected.",
            expected=_NEIGHBOURHOOD,
            plant="linear",
            x0=_X4,
            profile="ch4-case1",
            use_w=True,
            notes=wiring,
            **common,
        ),
        Scenario(
            name="ch4-case2",
            case="case 2",
            title="H-infinity, linearized plant, larger uncertainty and disturbance",
            figures=("4.4", "4.5", "4.6"),
            thesis_claim="Figure 4.6: the trajectory converges to a neighbourhood of the "
            "origin; the disturbance is rejected; very good robustness.",
            expected=_NEIGHBOURHOOD,
            plant="linear",
            x0=_X4,
            profile="ch4-case2",
            use_w=True,
            notes=wiring + " Profile ch4-case2: 2 dv and w scaled by 0.3.",
            **common,
        ),
        Scenario(
            name="ch4-case3",
            case="case 3",
            title="H-infinity, nonlinear plant, measurement noise and varying speed",
            figures=("4.7", "4.8", "4.9"),
            thesis_claim="Figure 4.9: the trajectory converges to a neighbourhood of the "
            "origin; the disturbance is rejected (robust to the nonlinear perturbed plant).",
            expected=_NEIGHBOURHOOD,
            plant="reduced",
            x0=(0.3, 0.2, 0.3, 0.2),
            profile="ch4-case3",
            use_dv=True,
            use_n=True,
            notes="dv is a real speed change of the plant; n1..n4 are added to the "
            "measurements the controller reads.",
            **common,
        ),
        Scenario(
            name="ch4-case4",
            case="case 4",
            title="H-infinity, nonlinear plant from (1, 5, 1, 5), no disturbance",
            figures=("4.10",),
            thesis_claim="Figure 4.10: the trajectory blows up, the motorcycle falls: the "
            "linear controller has a limited domain of attraction.",
            expected=_BLOWS_UP,
            plant="reduced",
            x0=(1.0, 5.0, 1.0, 5.0),
            **common,
        ),
    ]


def _ch5():
    noise = (
        "dv is a real speed change of the plant; n1..n4 are added to the "
        "measurements both controllers read."
    )
    cases = [
        dict(
            key="case1",
            case="case 1",
            title="x0 = (30 deg, 1, 40 deg, 1)",
            figures=("5.2",),
            x0=(30 * _DEG, 1.0, 40 * _DEG, 1.0),
            claim={
                "forwarding": "Figure 5.2: the nonlinear controller stabilizes the nonlinear "
                "plant even from this large initial condition.",
                "linear": "Figure 5.2: the linear controller cannot stabilize the nonlinear "
                "plant from this large initial condition; its trajectories blow up.",
            },
            expected={"forwarding": _CONVERGED, "linear": _BLOWS_UP},
            notes="The thesis writes the initial state as (beta, alpha, psi_beta, "
            "psi_alpha); here in state order x0 = (30 deg, 1, 40 deg, 1).",
        ),
        dict(
            key="case2",
            case="case 2",
            title="x0 = (5 deg, 0.2, 5 deg, 0.2)",
            figures=("5.3",),
            x0=(5 * _DEG, 0.2, 5 * _DEG, 0.2),
            claim={
                "forwarding": "Figure 5.3: both controllers stabilize the plant; the "
                "settling time of the nonlinear controller is longer than that of the "
                "linear one (saturations).",
                "linear": "Figure 5.3: both controllers stabilize the plant; the linear "
                "controller settles faster than the nonlinear one.",
            },
            expected={"forwarding": _CONVERGED, "linear": _CONVERGED},
            notes="The thesis writes the initial state as (beta, alpha, psi_beta, "
            "psi_alpha); here in state order x0 = (5 deg, 0.2, 5 deg, 0.2).",
        ),
        dict(
            key="case3",
            case="case 3",
            title="x0 = (1, 5, 1, 5), speed change and noise",
            figures=("5.4", "5.5", "5.6"),
            x0=(1.0, 5.0, 1.0, 5.0),
            profile="ch5-case3",
            claim={
                "forwarding": "Figure 5.6: the trajectories of the closed loop with both "
                "controllers remain bounded under uncertainty and disturbance; the "
                "trajectory converges to a neighbourhood of the origin.",
                "linear": "Section 5.4, case 3: the trajectories of the closed loop with both "
                "controllers remain bounded under uncertainty and disturbance.",
            },
            expected={"forwarding": _NEIGHBOURHOOD, "linear": _NEIGHBOURHOOD},
            notes=noise,
        ),
        dict(
            key="case4",
            case="case 4",
            title="x0 = (-1, 5, 1, 114.6497), speed change and noise",
            figures=("5.7", "5.8", "5.9"),
            x0=(-1.0, 5.0, 1.0, 114.6497),
            profile="ch5-case4",
            claim={
                "forwarding": "Figure 5.9: the trajectories with both controllers remain "
                "bounded; the nonlinear controller offers a 'global' domain of attraction "
                "with arbitrary angular velocities, and robustness.",
                "linear": "Section 5.4, case 4: the trajectories of the closed loop with both "
                "controllers also remain bounded under uncertainty and disturbance.",
            },
            expected={"forwarding": _NEIGHBOURHOOD, "linear": _NEIGHBOURHOOD},
            notes=noise + " psi_alpha(0) = 114.6497 rad/s as printed in the text "
            "(ReadingNotes 9, first reading).",
        ),
        dict(
            key="case4b",
            case="case 4 (footnote reading)",
            title="footnote x0 = (-1.0005, 5.0025, 1.0005, 5.0025), speed and noise",
            figures=("5.7", "5.8", "5.9"),
            x0=(
                -57.3248 * _DEG,
                286.6242 * _DEG,
                57.3248 * _DEG,
                286.6242 * _DEG,
            ),
            profile="ch5-case4",
            claim={
                "forwarding": "Figure 5.9: the trajectories with both controllers remain "
                "bounded; the nonlinear controller offers a 'global' domain of attraction "
                "with arbitrary angular velocities, and robustness.",
                "linear": "Section 5.4, case 4: the trajectories of the closed loop with both "
                "controllers also remain bounded under uncertainty and disturbance.",
            },
            expected={"forwarding": _NEIGHBOURHOOD, "linear": _NEIGHBOURHOOD},
            notes=noise + " The footnote's values converted from degrees: x0 = "
            "(-1.0005, 5.0025, 1.0005, 5.0025) (ReadingNotes 9, second reading).",
        ),
    ]
    out = []
    for c in cases:
        profile = c.get("profile", "none")
        noisy = profile != "none"
        for kind in ("forwarding", "linear"):
            other = "linear" if kind == "forwarding" else "forwarding"
            ctl = "forwarding (5.43)" if kind == "forwarding" else "linear, pole set 2"
            out.append(
                Scenario(
                    name="ch5-%s-%s" % (c["key"], kind),
                    chapter=5,
                    case=c["case"],
                    title="%s, nonlinear plant, %s" % (ctl, c["title"]),
                    figures=c["figures"],
                    thesis_claim=c["claim"][kind],
                    expected=c["expected"][kind],
                    plant="reduced",
                    controller="forwarding" if kind == "forwarding" else "state-feedback",
                    gains="forwarding" if kind == "forwarding" else "pole-set2",
                    x0=tuple(c["x0"]),
                    stop=20.0,
                    profile=profile,
                    use_dv=noisy,
                    use_n=noisy,
                    partner="ch5-%s-%s" % (c["key"], other),
                    notes=c["notes"],
                )
            )
    return out


def _table():
    table = {}
    for s in _ch3() + _ch4() + _ch5():
        if s.name in table:  # pragma: no cover - a table error
            raise ScenarioError("duplicate scenario %r" % s.name)
        table[s.name] = s
    for s in table.values():
        if s.partner is not None and s.partner not in table:  # pragma: no cover
            raise ScenarioError("scenario %r: unknown partner %r" % (s.name, s.partner))
    return table


#: Every scenario, by name, in the order of the thesis.
SCENARIOS = _table()


def _figure_index():
    index = {}
    for s in SCENARIOS.values():
        for fig in s.figures:
            index.setdefault("fig" + fig, s.name)
    return index


#: Thesis figure (``"fig3.1"``) -> the scenario that reproduces it (for a
#: chapter 5 pair: its forwarding scenario; the figure overlays both).
FIGURES = _figure_index()


def scenario_names():
    """Names of every scenario, in the order of the thesis (list of str)."""
    return list(SCENARIOS)


def get_scenario(name):
    """Return the :class:`Scenario` called ``name`` (or a figure, ``"fig5.2"``).

    Raises
    ------
    ScenarioError
        For an unknown name; the message lists how to see the names.
    """
    if isinstance(name, Scenario):
        return name
    key = str(name).strip()
    if key in SCENARIOS:
        return SCENARIOS[key]
    alias = key.lower().replace("figure", "fig").replace(" ", "")
    if alias in FIGURES:
        return SCENARIOS[FIGURES[alias]]
    raise ScenarioError(
        "unknown scenario %r (see 'moto-cosim list' for the %d scenarios)"
        % (key, len(SCENARIOS))
    )


# ---------------------------------------------------------------------------
# Outcome, settling time and agreement of one run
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


def _outcome(traj, stop, step=None):
    """(outcome, fall_time) of a trajectory under the rules of the module."""
    x = traj.states
    t = traj.time
    finite = np.all(np.isfinite(x), axis=1)
    alpha = np.where(finite, np.abs(x[:, 2]), np.inf)
    fallen = np.nonzero(alpha >= FALL_THRESHOLD)[0]
    big = np.nonzero(~finite | np.any(np.abs(np.where(np.isfinite(x), x, np.inf))
                                      > DIVERGENCE_BOUND, axis=1))[0]
    if traj.status == "fell" or (len(fallen) and (not len(big) or fallen[0] <= big[0])):
        if len(fallen):
            return "fell", float(t[fallen[0]])
        # the plant discarded the step in which it fell: the end of that step
        return "fell", float(t[-1] + (step or 0.0))
    if traj.status == "diverged" or len(big):
        return "diverged", None
    if traj.status in ("interrupted", "error"):
        return traj.status, None
    if traj.status != "completed" or len(t) == 0:
        return "bounded", None
    window = t >= t[0] + (1.0 - CONVERGED_FRACTION) * (stop - t[0]) - 1e-12
    if t[-1] >= stop - 1e-9 and np.all(np.abs(x[window]) < CONVERGED_TOL):
        return "converged", None
    return "bounded", None


def settling_time(time, states):
    """Settling time of a trajectory, s, or None.

    The time of the first sample after which every state ``x_i`` stays
    within ``max(SETTLING_FRACTION * max|x_i|, SETTLING_FLOOR)`` to the end;
    None when the last sample is outside the band.

    Parameters
    ----------
    time : array_like, shape (n,)
        Time, s.
    states : array_like, shape (n, m)
        The states (any units; each column has its own band).
    """
    t = np.asarray(time, dtype=float)
    x = np.abs(np.asarray(states, dtype=float))
    if len(t) == 0 or not np.all(np.isfinite(x)):
        return None
    band = np.maximum(SETTLING_FRACTION * x.max(axis=0), SETTLING_FLOOR)
    outside = np.nonzero(np.any(x > band, axis=1))[0]
    if len(outside) == 0:
        return float(t[0])
    last = outside[-1]
    if last == len(t) - 1:
        return None
    return float(t[last + 1])


def summarize_trajectory(traj, stop, step=None):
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
        ``outcome`` (one of :data:`OUTCOMES`), ``fall_time`` (s or None),
        ``settling_time`` (s or None, see :func:`settling_time`; None unless
        converged or bounded), ``peak_abs_u`` (1/(m s)), ``peak_abs_state``
        {state: max |x_i|}, ``final_time`` (s),
        ``final_state`` {state: value}, ``status`` and ``message``.
    """
    outcome, fall_time = _outcome(traj, stop, step)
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


def compare_trajectories(traj, ref, step):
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


# ---------------------------------------------------------------------------
# Gains, FMU parameters and overrides
# ---------------------------------------------------------------------------

#: FMU class of each component, by scenario field.
_CONTROLLER_FMUS = {
    "state-feedback": "StateFeedbackController",
    "hinf": "HinfController",
    "forwarding": "ForwardingController",
}

#: The motorcycle constants an FMU may carry.
_PHYSICAL = ("p", "c", "b", "v", "g")


def fmu_names(scenario):
    """{component: FMU class name} of a scenario."""
    s = get_scenario(scenario)
    out = {"plant": "MotorcyclePlant", "controller": _CONTROLLER_FMUS[s.controller]}
    if s.observer is not None:
        out["observer"] = "LuenbergerObserver"
    if s.profile != "none":
        out["disturbance"] = "Disturbance"
    return out


@functools.lru_cache(maxsize=None)
def _design_gains(gains, observer):
    """The gains of a scenario, designed at the nominal constants (cached)."""
    from . import design

    params = model.Params()
    out = {}
    if gains == "pole-set1":
        out["K"] = tuple(float(k) for k in design.place_state_feedback(params, design.POLES_SET1))
    elif gains == "pole-set2":
        out["K"] = tuple(float(k) for k in design.place_state_feedback(params, design.POLES_SET2))
    elif gains == "hinf":
        out["K"] = tuple(float(k) for k in design.design_hinf(params).K)
    else:
        f = design.design_forwarding(params)
        out["forwarding"] = {
            "L1": float(f.L1),
            "L2": float(f.L2),
            "lambda1": float(f.lambda1),
            "lambda2": float(f.lambda2),
            "k2": tuple(float(k) for k in f.k2),
            "k3": tuple(float(k) for k in f.k3),
        }
    if observer is not None:
        poles = design.OBSERVER_POLES_SET1 if observer == "set1" else design.OBSERVER_POLES_SET2
        Ke = design.place_observer(params, poles)
        out["Ke"] = tuple(tuple(float(v) for v in row) for row in Ke)
    return out


def scenario_gains(scenario):
    """The gains of a scenario: ``K`` (4,), ``forwarding`` (dict) and/or ``Ke`` (4, 2).

    Designed by :mod:`moto_cosim.design` at the nominal constants
    (``model.Params()``); cached.
    """
    s = get_scenario(scenario)
    return copy.deepcopy(_design_gains(s.gains, s.observer))


def component_parameters(scenario):
    """The FMU parameters a scenario sets, {component: {parameter: value}}.

    Every value the scenario depends on is set explicitly (constants,
    initial state, gains, profile), so that the system file describes the
    case on its own.
    """
    s = get_scenario(scenario)
    g = scenario_gains(s)
    nominal = model.Params().as_dict()
    plant = {k: nominal[k] for k in _PHYSICAL}
    plant["model"] = s.plant
    plant["substeps"] = 4
    plant["fall_angle"] = FALL_THRESHOLD
    for name, value in zip(model.STATE_NAMES, s.x0):
        plant[name + "0"] = float(value)
    out = {"plant": plant}
    if s.controller == "forwarding":
        f = g["forwarding"]
        ctl = {k: nominal[k] for k in ("p", "c", "v", "g")}
        ctl.update(L1=f["L1"], L2=f["L2"], lambda1=f["lambda1"], lambda2=f["lambda2"])
        for i, k in enumerate(f["k2"]):
            ctl["k2_%d" % (i + 1)] = k
        for i, k in enumerate(f["k3"]):
            ctl["k3_%d" % (i + 1)] = k
    else:
        ctl = {"K%d" % (i + 1): k for i, k in enumerate(g["K"])}
        ctl["u_max"] = 0.0
    out["controller"] = ctl
    if s.observer is not None:
        obs = {k: nominal[k] for k in ("p", "c", "v", "g")}
        for i in range(4):
            for j in range(2):
                obs["Ke%d%d" % (i + 1, j + 1)] = g["Ke"][i][j]
        for name, value in zip(model.STATE_NAMES, s.xhat0):
            obs[name + "_hat0"] = float(value)
        obs["substeps"] = 4
        out["observer"] = obs
    if s.profile != "none":
        out["disturbance"] = {"profile": s.profile, "c": nominal["c"], "p": nominal["p"]}
    return out


def connections(scenario):
    """The connections of a scenario, a list of ("comp.output", "comp.input")."""
    s = get_scenario(scenario)
    out = []
    meas = "_meas" if s.use_n else ""
    if s.observer is not None:
        out.append(("plant.beta" + meas, "observer.y1"))
        out.append(("plant.alpha" + meas, "observer.y2"))
        out.append(("controller.u", "observer.u"))
        for name in model.STATE_NAMES:
            out.append(("observer.%s_hat" % name, "controller." + name))
    else:
        for name in model.STATE_NAMES:
            out.append(("plant.%s%s" % (name, meas), "controller." + name))
    out.append(("controller.u", "plant.u"))
    if s.use_dv:
        out.append(("disturbance.dv", "plant.dv"))
    if s.use_w:
        for i in range(1, 5):
            out.append(("disturbance.w%d" % i, "plant.w%d" % i))
    if s.use_n:
        for i in range(1, 5):
            out.append(("disturbance.n%d" % i, "plant.n%d" % i))
    return out


def parse_overrides(items):
    """Parse ``COMPONENT.PARAM=VALUE`` strings.

    Parameters
    ----------
    items : iterable of str
        The ``--set`` arguments.

    Returns
    -------
    dict
        {component: {parameter: float}} (a later item wins).

    Raises
    ------
    ScenarioError
        For a malformed item, an unknown component or a value that is not a
        finite number; the message names the item.
    """
    out = {}
    for item in items:
        text = str(item)
        if "=" not in text:
            raise ScenarioError(
                "--set %r: expected COMPONENT.PARAM=VALUE, e.g. controller.K1=-10" % text
            )
        target, value_text = text.split("=", 1)
        target = target.strip()
        if "." not in target:
            raise ScenarioError(
                "--set %r: expected COMPONENT.PARAM=VALUE, e.g. controller.K1=-10" % text
            )
        comp, param = target.split(".", 1)
        if comp not in COMPONENTS:
            raise ScenarioError(
                "--set %r: unknown component %r (components are %s)"
                % (text, comp, ", ".join(COMPONENTS))
            )
        try:
            value = float(value_text)
        except ValueError:
            raise ScenarioError(
                "--set %r: value %r is not a number" % (text, value_text.strip())
            ) from None
        if not math.isfinite(value):
            raise ScenarioError("--set %r: value must be finite" % text)
        out.setdefault(comp, {})[param] = value
    return out


@functools.lru_cache(maxsize=None)
def _fmu_parameter_types(fmu_file, mtime):
    """{parameter name: FMI type} of the parameters of an FMU (cached per file)."""
    from fmpy import read_model_description

    md = read_model_description(fmu_file)
    return {v.name: v.type for v in md.modelVariables if v.causality == "parameter"}


def validate_overrides(scenario, overrides, fmu_files):
    """Check overrides against the components and FMU parameters of a scenario.

    Parameters
    ----------
    scenario : Scenario or str
    overrides : dict
        {component: {parameter: float}} from :func:`parse_overrides`.
    fmu_files : dict
        {component: path of its FMU}.

    Returns
    -------
    dict
        The overrides with Integer parameters as int.

    Raises
    ------
    ScenarioError
        Naming the component or parameter that does not exist in this
        scenario, or a non-integral value of an Integer parameter.
    """
    s = get_scenario(scenario)
    out = {}
    for comp, params in overrides.items():
        if comp not in s.components:
            raise ScenarioError(
                "--set %s.*: scenario %r has no component %r (it has %s)"
                % (comp, s.name, comp, ", ".join(s.components))
            )
        path = os.fspath(fmu_files[comp])
        types = _fmu_parameter_types(path, os.path.getmtime(path))
        numeric = sorted(n for n, t in types.items() if t in ("Real", "Integer"))
        for name, value in params.items():
            if name not in types:
                raise ScenarioError(
                    "--set %s.%s: unknown parameter %r of %s %r (its parameters are %s)"
                    % (comp, name, name, comp, fmu_names(s)[comp], ", ".join(numeric))
                )
            kind = types[name]
            if kind not in ("Real", "Integer"):
                raise ScenarioError(
                    "--set %s.%s: parameter %r is a %s, not a number"
                    % (comp, name, name, kind)
                )
            if kind == "Integer":
                if value != int(value):
                    raise ScenarioError(
                        "--set %s.%s=%r: parameter %r is an Integer"
                        % (comp, name, value, name)
                    )
                value = int(value)
            out.setdefault(comp, {})[name] = value
    return out


def effective_parameters(scenario, overrides=None):
    """The FMU parameters of a scenario with the overrides applied.

    Returns
    -------
    dict
        {component: {parameter: value}}: :func:`component_parameters`
        updated with ``overrides``.
    """
    params = component_parameters(scenario)
    for comp, values in (overrides or {}).items():
        params.setdefault(comp, {}).update(values)
    return params


@dataclass(frozen=True)
class ReferenceSetup:
    """How the monolithic references reproduce a scenario (with overrides).

    Attributes
    ----------
    loop : moto_cosim.reference.ClosedLoop or None
        The closed loop; None when an override has no counterpart in the
        monolithic reference (see ``note``).
    x0 : tuple of 4 floats
        Initial state.
    substeps, observer_substeps : int
        RK4 substeps of plant and observer in the sampled reference.
    rate_bound : float
        Divergence bound on |psi_beta|, |psi_alpha| (the plant's).
    note : str
        Why the reference is skipped ('' if it is not).
    """

    loop: object
    x0: tuple
    substeps: int = 4
    observer_substeps: int = 4
    rate_bound: float = 1e3
    note: str = ""


def _mapped_parameters():
    """{FMU class: parameters with a counterpart in the monolithic reference}."""
    states = tuple(n + "0" for n in model.STATE_NAMES)
    linear = ("K1", "K2", "K3", "K4", "u_max")
    return {
        # x0, y0 (the contact point's position) do not act on the four states
        "MotorcyclePlant": _PHYSICAL + states
        + ("substeps", "x0", "y0", "psi_beta_max", "psi_alpha_max", "fall_angle"),
        "StateFeedbackController": linear,
        "HinfController": linear,
        "ForwardingController": ("p", "c", "v", "g", "L1", "L2", "lambda1", "lambda2")
        + tuple("k2_%d" % i for i in (1, 2, 3)) + tuple("k3_%d" % i for i in (1, 2, 3, 4)),
        "LuenbergerObserver": ("p", "c", "v", "g", "substeps")
        + tuple("Ke%d%d" % (i, j) for i in (1, 2, 3, 4) for j in (1, 2))
        + tuple(n + "_hat0" for n in model.STATE_NAMES),
        "Disturbance": ("amplitude", "frequency", "start_time", "seed",
                        "noise_period", "c", "p"),
    }


_MAPPED = _mapped_parameters()


def reference_setup(scenario, overrides=None):
    """Translate a scenario and its overrides into a reference closed loop.

    Every FMU parameter the scenario sets has a counterpart in
    :class:`moto_cosim.reference.ClosedLoop` except two situations, in
    which the reference is skipped (``loop`` None, the reason in ``note``):
    the controller or observer uses motorcycle constants that differ from
    the plant's (the monolithic loop has one set of constants), or the two
    divergence bounds of the plant differ.
    """
    from . import reference

    s = get_scenario(scenario)
    eff = effective_parameters(s, overrides)
    plant = eff["plant"]
    x0 = tuple(float(plant[n + "0"]) for n in model.STATE_NAMES)
    try:
        params = model.Params(**{k: plant[k] for k in _PHYSICAL})
    except ValueError as exc:
        raise ScenarioError("plant: %s" % exc) from None
    notes = []
    classes = fmu_names(s)
    for comp, values in (overrides or {}).items():
        for name in values:
            if name not in _MAPPED[classes[comp]]:
                notes.append(
                    "%s.%s has no counterpart in the monolithic reference" % (comp, name)
                )
    for comp in ("controller", "observer"):
        values = eff.get(comp, {})
        for k in _PHYSICAL:
            if k in values and values[k] != plant[k]:
                notes.append(
                    "%s.%s = %r differs from plant.%s = %r (the monolithic reference "
                    "uses one set of constants)" % (comp, k, values[k], k, plant[k])
                )
    if plant["fall_angle"] != reference.FALL_THRESHOLD:
        notes.append(
            "plant.fall_angle = %r differs from the fall threshold of the monolithic "
            "reference (%r rad)" % (plant["fall_angle"], reference.FALL_THRESHOLD)
        )
    if plant.get("psi_beta_max", 1e3) != plant.get("psi_alpha_max", 1e3):
        notes.append(
            "plant.psi_beta_max and plant.psi_alpha_max differ (the monolithic "
            "reference has one rate bound)"
        )
    rate_bound = float(plant.get("psi_beta_max", reference.RATE_BOUND))
    ctl = eff["controller"]
    kwargs = dict(plant=s.plant, params=params, controller=s.controller)
    if s.controller == "forwarding":
        kwargs["forwarding"] = {
            "L1": ctl["L1"],
            "L2": ctl["L2"],
            "lambda1": ctl["lambda1"],
            "lambda2": ctl["lambda2"],
            "k2": tuple(ctl["k2_%d" % (i + 1)] for i in range(3)),
            "k3": tuple(ctl["k3_%d" % (i + 1)] for i in range(4)),
        }
    else:
        kwargs["K"] = tuple(ctl["K%d" % (i + 1)] for i in range(4))
        kwargs["u_max"] = ctl["u_max"] if ctl["u_max"] > 0 else None
    observer_substeps = 4
    if "observer" in eff:
        obs = eff["observer"]
        kwargs["Ke"] = tuple(
            tuple(obs["Ke%d%d" % (i + 1, j + 1)] for j in range(2)) for i in range(4)
        )
        kwargs["xhat0"] = tuple(obs[n + "_hat0"] for n in model.STATE_NAMES)
        observer_substeps = int(obs["substeps"])
    if "disturbance" in eff:
        dist = dict(eff["disturbance"])
        kwargs["disturbance"] = dist
    kwargs.update(use_dv=s.use_dv, use_w=s.use_w, use_n=s.use_n)
    if notes:
        return ReferenceSetup(None, x0, note="; ".join(notes))
    try:
        loop = reference.ClosedLoop(**kwargs)
    except ValueError as exc:
        raise ScenarioError("scenario %r: %s" % (s.name, exc)) from None
    return ReferenceSetup(
        loop,
        x0,
        substeps=int(plant["substeps"]),
        observer_substeps=observer_substeps,
        rate_bound=rate_bound,
    )


# ---------------------------------------------------------------------------
# Running a scenario
# ---------------------------------------------------------------------------


def check_grid(stop, step):
    """The number of macro steps ``stop / step``; ScenarioError if not whole.

    Parameters
    ----------
    stop, step : float
        Stop time and macro step, s (> 0).
    """
    for name, value in (("stop time", stop), ("step", step)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ScenarioError("the %s must be a positive number, got %r" % (name, value))
    if step > stop:
        raise ScenarioError("the step %r s is longer than the stop time %r s" % (step, stop))
    n = int(round(stop / step))
    if abs(n * step - stop) > 1e-9 * stop:
        raise ScenarioError(
            "the stop time %r s is not a whole number of steps of %r s" % (stop, step)
        )
    return n


def fmu_files(scenario, fmu_dir=None):
    """{component: FMU path} of a scenario, building missing FMUs.

    Parameters
    ----------
    scenario : Scenario or str
    fmu_dir : str or Path or None
        Folder of the FMUs (default :data:`moto_cosim.build.DEFAULT_OUT`).
    """
    from . import build

    s = get_scenario(scenario)
    return {
        comp: build.fmu_path(cls, out=fmu_dir) for comp, cls in fmu_names(s).items()
    }


def to_system(scenario, overrides=None, fmu_dir=None, stop=None, step=None,
              algorithm="sampled", files=None):
    """The co-simulation system of a scenario (:class:`moto_cosim.ssp.System`).

    Parameters
    ----------
    scenario : Scenario or str
    overrides : dict or None
        {component: {parameter: value}} (validated by
        :func:`validate_overrides`).
    fmu_dir : path or None
        Folder of the FMUs (built there if missing).
    stop, step : float or None
        Default experiment (default: the scenario's).
    algorithm : str
        Coupling scheme written into the experiment.
    files : dict or None
        {component: FMU path}, if already known.
    """
    from . import ssp

    s = get_scenario(scenario)
    if files is None:
        files = fmu_files(s, fmu_dir)
    experiment = ssp.Experiment(
        start_time=0.0,
        stop_time=s.stop if stop is None else stop,
        step=s.step if step is None else step,
        algorithm=algorithm,
    )
    system = ssp.System(s.name, experiment)
    for comp, params in effective_parameters(s, overrides).items():
        system.add_component(comp, files[comp], params)
    for start, end in connections(s):
        system.connect(start, end)
    return system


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
    status = result.status
    if status == "discarded":
        # the plant discards a step when it diverges (its flag 'diverged')
        diverged = "plant.diverged" in names and bool(data["plant.diverged"][-1])
        status = "diverged" if diverged or "diverged" in message else "error"
    return Trajectory("co-simulation", data["time"], states, data["controller.u"],
                      status=status, message=message, signals=signals_)


def _reference_trajectory(label, res):
    data = res.data
    states = np.column_stack([data[n] for n in model.STATE_NAMES])
    signals_ = {n: np.asarray(data[n]) for n in data.dtype.names
                if n.endswith("_hat") or n in ("dv", "w1", "w2", "w3", "w4",
                                               "n1", "n2", "n3", "n4")}
    status = {"failed": "error"}.get(res.status, res.status)
    return Trajectory(label, data["time"], states, data["u"], status=status,
                      message=str(res.message), signals=signals_)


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


def run_scenario(scenario, step=None, stop=None, algorithm="sampled", overrides=None,
                 fmu_dir=None, references=("continuous", "sampled")):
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
    from . import master, reference

    s = get_scenario(scenario)
    step = s.step if step is None else float(step)
    stop = s.stop if stop is None else float(stop)
    n = check_grid(stop, step)
    if algorithm not in ("sampled", "jacobi", "gauss-seidel"):
        raise ScenarioError(
            "unknown algorithm %r: use sampled, jacobi or gauss-seidel" % (algorithm,)
        )
    for r in references:
        if r not in ("continuous", "sampled"):
            raise ScenarioError("unknown reference %r" % (r,))
    if overrides is None:
        overrides = {}
    elif not isinstance(overrides, dict):
        overrides = parse_overrides(overrides)
    files = fmu_files(s, fmu_dir)
    overrides = validate_overrides(s, overrides, files)
    setup = reference_setup(s, overrides)
    system = to_system(s, overrides, stop=stop, step=step, algorithm=algorithm,
                       files=files)

    wall = {}
    t = time.perf_counter()
    result = master.simulate(system, stop_time=stop, step=step, algorithm=algorithm,
                             outputs=_plot_outputs(s), on_error="return")
    wall["cosim"] = time.perf_counter() - t
    if len(result.data) == 0:
        # nothing was computed: an FMU refused its parameters at initialization
        # (a user error, in the FMU's words) or could not start
        reason = getattr(result.failure, "reason", None) or ""
        if reason.startswith("FmuParameterError: "):
            raise ScenarioError(reason[len("FmuParameterError: "):])
        raise ScenarioError("%s: %s" % (s.name, result.message))
    cosim = _cosim_trajectory(result)

    continuous = sampled = None
    note = setup.note
    interrupted = result.status == "interrupted"
    if interrupted:
        note = "not run: the co-simulation was interrupted"
    elif setup.loop is not None:
        grid = np.arange(n + 1) * step
        try:
            if "continuous" in references:
                t = time.perf_counter()
                res = reference.simulate_continuous(
                    setup.loop, setup.x0, stop, t_eval=grid, rate_bound=setup.rate_bound
                )
                wall["continuous"] = time.perf_counter() - t
                continuous = _reference_trajectory("continuous", res)
            if "sampled" in references:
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
                      continuous, sampled, note, wall, interrupted=interrupted)
    run.summary = summarize_run(run)
    return run


def summarize_run(run):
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
    eff = effective_parameters(s, run.overrides)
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
    gains = scenario_gains(s)
    out["gains"] = {
        k: (list(map(list, v)) if k == "Ke" else list(v) if k == "K" else
            {kk: (list(vv) if isinstance(vv, tuple) else vv) for kk, vv in v.items()})
        for k, v in gains.items()
    }
    out["partner"] = s.partner
    out["rules"] = {
        "converged": "every |state| < %g over the last %g%% of the run"
        % (CONVERGED_TOL, 100 * CONVERGED_FRACTION),
        "fell": "|alpha| reached pi/2 - 1e-3 (the plant's fall_angle; its step is "
        "discarded); fall_time = the first sample beyond it, or the end of the "
        "discarded step",
        "diverged": "a state not finite, |psi_beta| or |psi_alpha| beyond the plant's "
        "bound, or |state| > %g" % DIVERGENCE_BOUND,
        "bounded": "completed, finite, not converged",
        "settling_time": "time after which every state stays within max(%g * max|x_i|, "
        "%g) to the end" % (SETTLING_FRACTION, SETTLING_FLOOR),
    }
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


def write_csv(run, path):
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


def write_figure(run, path, partner=None):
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
            label = {"forwarding": "forwarding", "hinf": "H-infinity",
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


def write_run(run, out_dir, partner=None):
    """Write ``result.csv``, ``system.ssd``, ``NAME.png`` and ``summary.json``.

    Each file is written atomically (:func:`moto_cosim.files.atomic_file`):
    a reader sees the previous complete file or the new one, and a failure
    or Ctrl-C while writing leaves the previous file and no temporary one.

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
        {"csv", "ssd", "figure", "summary": Path}.
    """
    from . import ssp

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = run.scenario.name
    paths = {
        "csv": out / "result.csv",
        "ssd": out / "system.ssd",
        "figure": out / ("%s.png" % name),
        "summary": out / "summary.json",
    }
    columns = write_csv(run, paths["csv"])
    ssp.write_system(run.system, paths["ssd"])
    write_figure(run, paths["figure"], partner)
    summary = dict(run.summary)
    summary["columns"] = columns
    if partner is not None:
        p = partner.summary
        summary["partner_run"] = {
            k: p[k] for k in ("scenario", "outcome", "fall_time", "settling_time",
                              "peak_abs_u", "claim_holds")
        }
        summary["partner_run"]["overrides"] = p["settings"]["overrides"]
    summary["files"] = {k: v.name for k, v in paths.items()}
    with atomic_file(paths["summary"], "w") as fh:  # last: the run's files are complete
        json.dump(summary, fh, indent=2, sort_keys=False)
        fh.write("\n")
    return paths


# ---------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------

#: Components whose overrides also apply to the other run of a ch5 pair.
_SHARED_COMPONENTS = ("plant", "disturbance")


def _partner_overrides(overrides, partner):
    """The overrides that carry over to the partner of a chapter 5 pair."""
    return {c: dict(v) for c, v in overrides.items()
            if c in _SHARED_COMPONENTS and c in get_scenario(partner).components}


def cli_list(args):
    """``moto-cosim list``: one line per scenario."""
    for s in SCENARIOS.values():
        print(s.line())
    return 0


def _usage(exc):
    from .cli import UsageError

    return UsageError(str(exc))


def cli_run(args):
    """``moto-cosim run NAME | --all``: co-simulate, compare, write the files."""
    if args.all and args.name:
        raise _usage("give a scenario name or --all, not both")
    if not args.all and not args.name:
        raise _usage("give a scenario name (see 'moto-cosim list') or --all")
    try:
        names = scenario_names() if args.all else [get_scenario(args.name).name]
        overrides = parse_overrides(args.set)
        plans = []
        for name in names:
            s = get_scenario(name)
            step = s.step if args.step is None else args.step
            stop = s.stop if args.stop is None else args.stop
            check_grid(stop, step)
            files = fmu_files(s)
            checked = validate_overrides(s, overrides, files)
            if s.partner is not None:
                validate_overrides(s.partner, _partner_overrides(checked, s.partner),
                                   fmu_files(s.partner))
            plans.append((s, step, stop, checked))
    except ScenarioError as exc:
        raise _usage(exc) from None

    root = Path(args.out) if args.out else Path("results")
    cache = {}

    def run(s, step, stop, ov):
        if s.name not in cache:
            try:
                r = run_scenario(s, step=step, stop=stop, algorithm=args.algorithm,
                                 overrides=ov)
            except ScenarioError as exc:  # also: an FMU refused a value before the first step
                raise _usage(exc) from None
            if r.cosim.status == "error":
                print("moto-cosim run: warning: %s: the co-simulation stopped with an "
                      "error: %s" % (s.name, r.cosim.message), file=sys.stderr)
            cache[s.name] = r
        return cache[s.name]

    report = sys.stderr if args.json else sys.stdout
    if args.all:
        from tqdm import tqdm

        bar = tqdm(plans, desc="scenarios", unit="scenario", file=sys.stderr)
    else:
        bar = plans
    summaries = {}
    for s, step, stop, ov in bar:
        if args.all:
            bar.set_postfix_str(s.name)
        r = run(s, step, stop, ov)
        partner = None
        if s.partner is not None and not r.interrupted:
            partner = run(get_scenario(s.partner), step, stop,
                          _partner_overrides(ov, s.partner))
        out = root / s.name if (args.all or not args.out) else root
        paths = write_run(r, out, partner)
        summaries[s.name] = json.loads(paths["summary"].read_text())
        stopped = [x for x in (r, partner) if x is not None and x.interrupted]
        if stopped:  # Ctrl-C: the rows so far are written; do not start anything else
            print("moto-cosim run: interrupted: %s stopped at t = %s; the rows so far are "
                  "in %s/" % (stopped[0].scenario.name,
                              _fmt_time(stopped[0].summary["final_time"]), out),
                  file=sys.stderr)
            return 130
        if not args.all:
            sm = r.summary
            print("%s: %s (fall_time %s, settling_time %s, peak |u| %.4g); reference: %s"
                  % (s.name, sm["outcome"], _fmt_time(sm["fall_time"]),
                     _fmt_time(sm["settling_time"]), sm["peak_abs_u"] or 0.0,
                     sm["reference"]["continuous"]["outcome"]
                     if sm["reference"]["continuous"] else "skipped (%s)"
                     % sm["reference"]["note"]), file=report)
            print("wall time: %s" % ", ".join(
                "%s %.2f s" % kv for kv in r.wall_time.items()), file=report)
            print("results written to %s/ (%s)" % (
                out, ", ".join(p.name for p in paths.values())), file=report)
    if args.all:
        print("results written to %s/<scenario>/ for %d scenarios" % (root, len(plans)),
              file=report)
    if args.json:
        obj = summaries if args.all else summaries[names[0]]
        json.dump(obj, sys.stdout, indent=2)
        sys.stdout.write("\n")
    return 0


def _fmt_time(t):
    return "-" if t is None else "%.3f s" % t
