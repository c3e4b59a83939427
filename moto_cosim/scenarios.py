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

How a run ends (its outcome, fall and settling time) is defined once, in
:mod:`moto_cosim.outcomes`; running a scenario, its summary and its files are
in :mod:`moto_cosim.runs`. This module is the table and the translation of a
scenario into FMU parameters, connections and the monolithic reference.
"""

import copy
import functools
import math
import os
from dataclasses import dataclass
from typing import Dict, List, Mapping, Optional, Tuple

from . import loops, model
from .errors import ScenarioError
from .outcomes import FALL_THRESHOLD, RATE_BOUND, RUN_OUTCOMES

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
    "parse_overrides",
    "validate_overrides",
    "effective_parameters",
    "ReferenceSetup",
    "reference_setup",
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


def _baked(s: "Scenario") -> bool:
    """True if the FMUs of ``s`` carry its gains as their defaults."""
    if loops.BAKED[loops.CONTROLLER_FMUS[s.controller]][0] != s.gains:
        return False
    return s.observer is None or loops.BAKED[loops.OBSERVER_FMU][1] == s.observer


def _gains(s: "Scenario", files: Optional[Mapping[str, object]] = None) -> loops.Gains:
    """The :class:`moto_cosim.loops.Gains` of a scenario.

    Read from the defaults baked into its FMUs when they are the scenario's
    (pole set 2, H-infinity, forwarding, observer set 2: no design, no
    cvxpy); designed at the nominal constants otherwise (pole set 1,
    observer set 1).
    """
    if not _baked(s):
        return loops.Gains.design(s.gains, s.observer)
    if files is None:
        files = fmu_files(s)
    paths = [files["controller"]] + ([files["observer"]] if s.observer is not None else [])
    return loops.Gains.from_fmu(*paths)


def scenario_gains(scenario, files: Optional[Mapping[str, object]] = None) -> dict:
    """The gains of a scenario: ``K`` (4,), ``forwarding`` (dict) and/or ``Ke`` (4, 2).

    The values :mod:`moto_cosim.design` computes at the nominal constants
    (``model.Params()``): read back from the FMUs that bake them
    (``files``, {component: FMU path}, default the built FMUs), designed
    for the pole set 1 and observer set 1 cases.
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


def effective_parameters(scenario, overrides=None, files=None):
    """The FMU parameters of a scenario with the overrides applied.

    Parameters
    ----------
    scenario : Scenario or str
    overrides : dict or None
        {component: {parameter: value}}.
    files : dict or None
        {component: FMU path} (see :func:`component_parameters`).

    Returns
    -------
    dict
        {component: {parameter: value}}: :func:`component_parameters`
        updated with ``overrides``.
    """
    params = component_parameters(scenario, files)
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
        "MotorcyclePlant": loops.PHYSICAL + states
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


def reference_setup(scenario, overrides=None, parameters=None) -> ReferenceSetup:
    """Translate a scenario and its overrides into a reference closed loop.

    Every FMU parameter the scenario sets has a counterpart in
    :class:`moto_cosim.reference.ClosedLoop` except two situations, in
    which the reference is skipped (``loop`` None, the reason in ``note``):
    the controller or observer uses motorcycle constants that differ from
    the plant's (the monolithic loop has one set of constants), or the two
    divergence bounds of the plant differ.

    Parameters
    ----------
    scenario : Scenario or str
    overrides : dict or None
        {component: {parameter: value}} (validated).
    parameters : dict or None
        The scenario's :func:`effective_parameters` with these overrides, if
        already computed.
    """
    s = get_scenario(scenario)
    eff = effective_parameters(s, overrides) if parameters is None else parameters
    plant = eff["plant"]
    x0 = tuple(float(plant[n + "0"]) for n in model.STATE_NAMES)
    try:
        params = model.Params(**{k: plant[k] for k in loops.PHYSICAL})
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
        for k in loops.PHYSICAL:
            if k in values and values[k] != plant[k]:
                notes.append(
                    "%s.%s = %r differs from plant.%s = %r (the monolithic reference "
                    "uses one set of constants)" % (comp, k, values[k], k, plant[k])
                )
    if plant["fall_angle"] != FALL_THRESHOLD:
        notes.append(
            "plant.fall_angle = %r differs from the fall threshold of the monolithic "
            "reference (%r rad)" % (plant["fall_angle"], FALL_THRESHOLD)
        )
    if plant.get("psi_beta_max", 1e3) != plant.get("psi_alpha_max", 1e3):
        notes.append(
            "plant.psi_beta_max and plant.psi_alpha_max differ (the monolithic "
            "reference has one rate bound)"
        )
    if notes:
        return ReferenceSetup(None, x0, note="; ".join(notes))
    rate_bound = float(plant.get("psi_beta_max", RATE_BOUND))
    ctl = eff["controller"]
    obs = eff.get("observer")
    gains = loops.Gains.from_parameters(s.controller, ctl, obs)
    try:
        loop = loops.closed_loop_reference(
            s.plant, s.controller, gains, params,
            u_max=None if s.controller == "forwarding" or not ctl["u_max"] > 0
            else ctl["u_max"],
            xhat0=None if obs is None else tuple(obs[n + "_hat0"] for n in model.STATE_NAMES),
            disturbance=eff.get("disturbance"),
            use_dv=s.use_dv, use_w=s.use_w, use_n=s.use_n,
        )
    except ValueError as exc:
        raise ScenarioError("scenario %r: %s" % (s.name, exc)) from None
    return ReferenceSetup(
        loop,
        x0,
        substeps=int(plant["substeps"]),
        observer_substeps=4 if obs is None else int(obs["substeps"]),
        rate_bound=rate_bound,
    )


# ---------------------------------------------------------------------------
# The grid and the FMUs of a run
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
              algorithm="sampled", files=None, parameters=None):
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
        parameters = effective_parameters(s, overrides, files)
    return loops.closed_loop_system(s.name, files, parameters, s.use_dv, s.use_w, s.use_n,
                                    experiment)
