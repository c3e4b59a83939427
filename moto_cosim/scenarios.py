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

The recovery controller of issue 16 (``recovery``, not in the thesis) runs the
same cases: ``ch3-recovery`` (x0 = (0.1, 0.1, 0.1, 0.1) on the nonlinear
plant, the counterpart of ``ch3-state-feedback-set2-nonlinear``) and
``ch5-caseN-recovery`` (the initial states, speed change and noise of
``ch5-caseN-forwarding``); their ``thesis_claim`` is the issue's target.

How a run ends (its outcome, fall and settling time) is defined once, in
:mod:`moto_cosim.outcomes`; running a scenario, its summary and its files are
in :mod:`moto_cosim.runs`. This module is the table and the translation of a
scenario into FMU parameters, connections and the monolithic reference.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Tuple

from . import loops, model
from .errors import DesignError, ScenarioError
from .outcomes import FALL_THRESHOLD, RUN_OUTCOMES

# design (cvxpy), build, ssp, master (fmpy) and reference (scipy) are
# imported where they are needed, so that ``moto-cosim list`` stays fast and
# ``moto-cosim run`` never designs (it reads the gains baked into the FMUs).

__all__ = [
    "Scenario",
    "ScenarioError",
    "SCENARIOS",
    "FIGURES",
    "COMPONENTS",
    "OUTCOMES",
    "FALL_THRESHOLD",
    "get_scenario",
    "scenario_names",
    "fmu_names",
    "scenario_gains",
    "component_parameters",
    "connections",
    "check_grid",
    "fmu_files",
    "to_system",
]

#: Component names, the same in every scenario.
COMPONENTS = ("plant", "controller", "observer", "disturbance")

#: The outcomes of a run (:data:`moto_cosim.outcomes.RUN_OUTCOMES`).
OUTCOMES = RUN_OUTCOMES

_PLANT_MODELS = ("linear", "reduced")
_CONTROLLERS = loops.LAWS
_GAINS = loops.GAIN_SOURCES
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
        ``"state-feedback"`` (u = -K x), ``"hinf"`` (u = +K x),
        ``"forwarding"`` (5.43) or ``"recovery"`` (issue 16).
    gains : str
        Where the gains come from: ``"pole-set1"`` (3.4), ``"pole-set2"``
        (3.5), ``"hinf"`` (LMI (4.25)), ``"forwarding"`` (section 5.3.3) or
        ``"recovery"`` (:mod:`moto_cosim.recovery_design`),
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
    def components(self) -> Tuple[str, ...]:
        """Names of the components of this scenario (tuple of str)."""
        names = ["plant", "controller"]
        if self.observer is not None:
            names.append("observer")
        if self.profile != "none":
            names.append("disturbance")
        return tuple(names)

    @property
    def xhat0(self) -> Optional[Tuple[float, ...]]:
        """Initial estimate x0 - e0 (tuple of 4 floats), or None."""
        if self.observer_error is None:
            return None
        return tuple(a - b for a, b in zip(self.x0, self.observer_error))

    def line(self) -> str:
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
    recovery = Scenario(
        name="ch3-recovery",
        case="recovery controller (issue 16), nonlinear plant",
        title="recovery controller, nonlinear plant (2.2), x0 = (0.1, 0.1, 0.1, 0.1)",
        figures=("3.3",),
        thesis_claim="Issue 16 target (not a thesis claim): near upright the recovery "
        "controller is as good as pole set 2 (ch3-state-feedback-set2-nonlinear): it "
        "converges, with a settling time and a peak |u| no worse.",
        expected=_CONVERGED,
        plant="reduced",
        gains="recovery",
        **dict(common, controller="recovery"),
    )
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
    return out + [recovery]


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
    return out + [_ch5_recovery(c) for c in cases]


def _ch5_recovery(c):
    """The recovery controller (issue 16) in chapter 5 case ``c`` (no partner)."""
    profile = c.get("profile", "none")
    noisy = profile != "none"
    up = "converges" if c["expected"]["forwarding"] == _CONVERGED else (
        "keeps the motorcycle up (bounded, near the origin)")
    return Scenario(
        name="ch5-%s-recovery" % c["key"],
        chapter=5,
        case=c["case"],
        title="recovery controller, nonlinear plant, %s" % c["title"],
        figures=c["figures"],
        thesis_claim="Issue 16 target (not a thesis claim): from the initial state of "
        "ch5-%s-forwarding%s the recovery controller %s." % (
            c["key"], ", with its speed change and noise," if noisy else "", up),
        expected=c["expected"]["forwarding"],
        plant="reduced",
        controller="recovery",
        gains="recovery",
        x0=tuple(c["x0"]),
        stop=20.0,
        profile=profile,
        use_dv=noisy,
        use_n=noisy,
        notes=c["notes"],
    )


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


def scenario_names() -> List[str]:
    """Names of every scenario, in the order of the thesis (list of str)."""
    return list(SCENARIOS)


def get_scenario(name) -> "Scenario":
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
# Gains, FMU parameters and overrides
# ---------------------------------------------------------------------------

def fmu_names(scenario) -> Dict[str, str]:
    """{component: FMU class name} of a scenario."""
    s = get_scenario(scenario)
    out = {"plant": loops.PLANT_FMU, "controller": loops.CONTROLLER_FMUS[s.controller]}
    if s.observer is not None:
        out["observer"] = loops.OBSERVER_FMU
    if s.profile != "none":
        out["disturbance"] = loops.DISTURBANCE_FMU
    return out


def _gains(s: "Scenario", files: Optional[Mapping[str, object]] = None) -> loops.Gains:
    """The :class:`moto_cosim.loops.Gains` of a scenario.

    Read from the gain sets baked into its FMUs (``s.gains`` of the
    controller, ``s.observer`` of the observer, see
    :data:`moto_cosim.loops.BAKED`): no design, no cvxpy, no python-control.
    """
    if files is None:
        files = fmu_files(s)
    paths = [files["controller"]] + ([files["observer"]] if s.observer is not None else [])
    try:
        return loops.Gains.from_fmu(*paths, gains=s.gains, observer=s.observer)
    except DesignError as exc:
        raise ScenarioError("scenario %r: %s" % (s.name, exc)) from None


def scenario_gains(scenario, files: Optional[Mapping[str, object]] = None) -> dict:
    """The gains of a scenario: ``K`` (4,), ``forwarding`` (dict) and/or ``Ke`` (4, 2).

    The values :mod:`moto_cosim.design` computes at the nominal constants
    (``model.Params()``), read back from the gain sets the FMUs bake
    (``files``, {component: FMU path}, default the built FMUs).
    """
    g = _gains(get_scenario(scenario), files)
    out = {}
    if g.K is not None:
        out["K"] = g.K
    if g.forwarding is not None:
        out["forwarding"] = copy.deepcopy(g.forwarding)
    if g.Ke is not None:
        out["Ke"] = g.Ke
    return out


def component_parameters(scenario, files: Optional[Mapping[str, object]] = None
                         ) -> Dict[str, Dict[str, object]]:
    """The FMU parameters a scenario sets, {component: {parameter: value}}.

    Every value the scenario depends on is set explicitly (constants,
    initial state, gains, profile), so that the system file describes the
    case on its own. ``files`` ({component: FMU path}) are the FMUs whose
    baked gains are used (default the built FMUs).
    """
    s = get_scenario(scenario)
    g = _gains(s, files)
    nominal = model.Params().as_dict()
    plant = {k: nominal[k] for k in loops.PHYSICAL}
    plant["model"] = s.plant
    plant["substeps"] = 4
    plant["fall_angle"] = FALL_THRESHOLD
    for name, value in zip(model.STATE_NAMES, s.x0):
        plant[name + "0"] = float(value)
    out = {"plant": plant, "controller": loops.controller_parameters(s.controller, g, nominal)}
    if s.observer is not None:
        out["observer"] = loops.observer_parameters(g, nominal, xhat0=s.xhat0, substeps=4)
    if s.profile != "none":
        out["disturbance"] = {"profile": s.profile, "c": nominal["c"], "p": nominal["p"]}
    return out


def connections(scenario) -> List[Tuple[str, str]]:
    """The connections of a scenario, a list of ("comp.output", "comp.input")."""
    s = get_scenario(scenario)
    return loops.connections(s.observer is not None, s.use_dv, s.use_w, s.use_n)


# ---------------------------------------------------------------------------
# The grid and the FMUs of a run
# ---------------------------------------------------------------------------


def check_grid(stop, step) -> int:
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


def fmu_files(scenario, fmu_dir=None, fmi: int = 2) -> Dict[str, object]:
    """{component: FMU path} of a scenario, building missing FMUs.

    Parameters
    ----------
    scenario : Scenario or str
    fmu_dir : str or Path or None
        Folder of the FMUs (default :data:`moto_cosim.build.DEFAULT_OUT`, for
        ``fmi=3`` :data:`moto_cosim.build.DEFAULT_OUT3`).
    fmi : {2, 3}
        The FMI version of the FMUs.
    """
    from . import build

    s = get_scenario(scenario)
    names = fmu_names(s)
    if fmi == 3:
        paths = build.build_fmus3(fmu_dir, sorted(set(names.values())))
        return {comp: paths[cls] for comp, cls in names.items()}
    if fmi != 2:
        raise ScenarioError("FMI version %r: use 2 or 3" % (fmi,))
    return {comp: build.fmu_path(cls, out=fmu_dir) for comp, cls in names.items()}


def to_system(scenario, overrides=None, fmu_dir=None, stop=None, step=None,
              algorithm="sampled", files=None, parameters=None) -> object:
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
    parameters : dict or None
        The scenario's :func:`effective_parameters` with these overrides, if
        already computed.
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
    if parameters is None:
        from .overrides import effective_parameters

        parameters = effective_parameters(s, overrides, files)
    return loops.closed_loop_system(s.name, files, parameters, s.use_dv, s.use_w, s.use_n,
                                    experiment)


# The overrides and their translation to the reference live in
# moto_cosim.overrides (which imports this module); their names are also
# reachable here, imported on first access.
_OVERRIDES = ("ReferenceSetup", "effective_parameters", "parse_overrides", "reference_setup",
              "validate_overrides")


def __getattr__(name):
    if name in _OVERRIDES:
        from . import overrides

        return getattr(overrides, name)
    raise AttributeError("module 'moto_cosim.scenarios' has no attribute %r" % name)
