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

* ``fell`` -- the plant reported a fall (``|alpha|`` reached pi/2) or the
  trajectory reaches ``|alpha| >= FALL_ANGLE - 1e-3``;
* ``diverged`` -- a state became non-finite or exceeded
  :data:`DIVERGENCE_BOUND` in magnitude, or the simulator reported a
  divergence;
* ``converged`` -- every state stays below :data:`CONVERGED_TOL` in
  magnitude over the last :data:`CONVERGED_FRACTION` of the run;
* ``bounded`` -- anything else (the run completed, the states stayed
  finite, but they do not settle below the tolerance -- for example under a
  persistent disturbance).

The settling time is the time after which every state ``x_i`` stays within
its band ``max(SETTLING_FRACTION * max|x_i|, SETTLING_FLOOR)`` up to the
end of the run (``None`` when the last sample is outside the band or the
motorcycle fell).
"""

import math
from dataclasses import dataclass, field

from . import model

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
    "get_scenario",
    "scenario_names",
]

#: Component names, the same in every scenario.
COMPONENTS = ("plant", "controller", "observer", "disturbance")

#: The four outcomes of a run.
OUTCOMES = ("converged", "fell", "diverged", "bounded")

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

_PLANT_MODELS = ("linear", "reduced")
_CONTROLLERS = ("state-feedback", "hinf", "forwarding")
_GAINS = ("pole-set1", "pole-set2", "hinf", "forwarding")
_OBSERVERS = (None, "set1", "set2")


class ScenarioError(ValueError):
    """An unknown scenario, component or parameter, or an invalid override."""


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

    @property
    def measured(self):
        """True when the controller reads the plant's noisy measurements."""
        return self.use_n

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
                case="output feedback, gains (3.7) and %s, initial errors (%s)" % (gain, err),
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
        import numpy as np

        time = np.asarray(self.time, dtype=float).reshape(-1)
        states = np.asarray(self.states, dtype=float).reshape(len(time), 4)
        u = np.asarray(self.u, dtype=float).reshape(len(time))
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "states", states)
        object.__setattr__(self, "u", u)


def _outcome(traj, stop):
    """(outcome, fall_time) of a trajectory under the rules of the module."""
    import numpy as np

    x = traj.states
    t = traj.time
    finite = np.all(np.isfinite(x), axis=1)
    alpha = np.where(finite, np.abs(x[:, 2]), np.inf)
    fallen = np.nonzero(alpha >= model.FALL_ANGLE - 1e-3)[0]
    big = np.nonzero(~finite | np.any(np.abs(np.where(np.isfinite(x), x, np.inf))
                                      > DIVERGENCE_BOUND, axis=1))[0]
    if traj.status == "fell" or (len(fallen) and (not len(big) or fallen[0] <= big[0])):
        if len(fallen):
            return "fell", float(t[fallen[0]])
        return "fell", float(t[-1])
    if traj.status == "diverged" or len(big):
        return "diverged", None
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
    import numpy as np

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


def summarize_trajectory(traj, stop):
    """Outcome metrics of one run.

    Parameters
    ----------
    traj : Trajectory
        The run.
    stop : float
        The stop time it was asked to reach, s.

    Returns
    -------
    dict
        ``outcome`` (one of :data:`OUTCOMES`), ``fall_time`` (s or None),
        ``settling_time`` (s or None, see :func:`settling_time`; None unless
        converged or bounded), ``peak_abs_u`` (1/(m s)), ``final_time`` (s),
        ``final_state`` {state: value}, ``status`` and ``message``.
    """
    import numpy as np

    outcome, fall_time = _outcome(traj, stop)
    settle = None
    if outcome in ("converged", "bounded"):
        settle = settling_time(traj.time, traj.states)
    u = traj.u[np.isfinite(traj.u)]
    return {
        "outcome": outcome,
        "fall_time": fall_time,
        "settling_time": settle,
        "peak_abs_u": float(np.max(np.abs(u))) if len(u) else None,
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
    import numpy as np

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
