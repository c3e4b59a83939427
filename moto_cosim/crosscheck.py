"""FMI cross-check files for every FMU of moto_cosim.

``moto-cosim crosscheck [--out DIR]`` writes, for every FMU, the layout of the
FMI cross-check repository (modelica/fmi-cross-check, rules 4.1)::

    DIR/fmus/2.0/cs/<platform>/moto_cosim/<version>/<Model>/
        <Model>.fmu        the FMU, copied
        <Model>_in.csv     the input signals (FMUs with inputs)
        <Model>_ref.csv    the reference result of the key outputs
        <Model>_ref.opt    StartTime, StopTime, StepSize, RelTol
        README.md          what the case is, the columns and their units

The CSV files follow the cross-check CSV rules: comma separated, the first
line holds the quoted variable names exactly as in ``modelDescription.xml``,
the first column is ``time`` (s), then one number per cell (Python's
shortest round-trip ``repr``), one row per communication point
``t_k = START + k STEP``, no units (the README lists them, from the model
description). ``<Model>_in.csv`` has a column for every input of the FMU.

An importer runs the FMU with its default parameters (the cross-check has
no parameter file), so every reference is computed at the start values of
the FMU's model description, by the plain functions of
:mod:`moto_cosim.model` and :mod:`moto_cosim.signals`, never by the FMU:

* one *driving loop* gives the signals: the plant (``MotorcyclePlant``'s
  defaults: the reduced model (2.2) from the upright state, ``substeps`` RK4
  substeps per step) under the state feedback u = -K x of
  ``StateFeedbackController``'s default gain, pushed by the roll-rate gust
  ``w4 = DRIVE_AMPLITUDE sin(2 pi DRIVE_FREQUENCY t)`` (the ``sine`` profile
  of :mod:`moto_cosim.signals`). Inputs are held over each step, as a
  co-simulation host holds them;
* ``MotorcyclePlant``: inputs u and w1..w4 of the loop (dv, tau, n1..n4 are
  0), reference the states, the steering angle and the position;
* the three controllers: inputs the loop's states, reference u = law(x) at
  each ``t_k`` with the FMU's default gains;
* ``LuenbergerObserver``: inputs the loop's u and measured (beta, alpha),
  reference the estimates integrated with ``model.rk4_step``;
* ``Disturbance``: no inputs, reference ``signals.evaluate`` at each ``t_k``
  for the default profile.

A host that reads a direct-feedthrough output (a controller's u) after a
step and before it sets the next inputs sees the law of the previous
inputs: such a result lies one step behind the reference, well inside the
band of :func:`fmpy.util.validate_result`.
"""

import math
import os
import shutil
from pathlib import Path

from . import __version__, model, signals

__all__ = [
    "START",
    "STOP",
    "STEP",
    "REL_TOL",
    "TOOL_NAME",
    "DRIVE_PROFILE",
    "DRIVE_AMPLITUDE",
    "DRIVE_FREQUENCY",
    "DEFAULT_OUT",
    "REFERENCE_OUTPUTS",
    "CrosscheckError",
    "model_folder",
    "reference_results",
    "write_crosscheck",
    "cli_crosscheck",
]

#: Start time of every case, s.
START = 0.0
#: Stop time of every case, s (401 rows at STEP: well under the 1 MB limit).
STOP = 4.0
#: Communication step of every case, s.
STEP = 0.01
#: Relative tolerance written to ``_ref.opt``.
REL_TOL = 1e-6
#: The exporting tool's name in the cross-check layout.
TOOL_NAME = "moto_cosim"
#: Disturbance that drives the loop: a sine on w4 (roll acceleration).
DRIVE_PROFILE = dict(profile="sine", channel="w4", start_time=0.0)
#: Amplitude of the driving gust, rad/s^2.
DRIVE_AMPLITUDE = 2.0
#: Frequency of the driving gust, Hz.
DRIVE_FREQUENCY = 0.5
#: Default output folder: ``<repo>/build/crosscheck``.
DEFAULT_OUT = Path(__file__).resolve().parent.parent / "build" / "crosscheck"

_HAT = tuple(n + "_hat" for n in model.STATE_NAMES)

#: FMU -> the outputs its reference holds (at most 10, as the rules advise).
REFERENCE_OUTPUTS = {
    "MotorcyclePlant": model.STATE_NAMES + ("phi", "x", "y"),
    "StateFeedbackController": ("u",),
    "HinfController": ("u",),
    "ForwardingController": ("u",),
    "LuenbergerObserver": _HAT,
    "Disturbance": signals.CHANNELS,
}


class CrosscheckError(ValueError):
    """An FMU does not have the variables or defaults a cross-check case needs."""


# --------------------------------------------------------------- model data
def _start_values(md):
    """{name: start value} of a model description, typed."""
    out = {}
    for v in md.modelVariables:
        if v.start is None:
            continue
        if v.type == "Real":
            out[v.name] = float(v.start)
        elif v.type in ("Integer", "Enumeration"):
            out[v.name] = int(v.start)
        elif v.type == "Boolean":
            out[v.name] = v.start in ("true", "1")
        else:
            out[v.name] = v.start
    return out


def _names(md, causality):
    return [v.name for v in md.modelVariables if v.causality == causality]


def _need(name, starts, keys):
    missing = [k for k in keys if k not in starts]
    if missing:
        raise CrosscheckError(
            "%s has no start value for %s" % (name, ", ".join(repr(k) for k in missing))
        )
    return [starts[k] for k in keys]


def _params(name, starts, keys=("p", "c", "b", "v", "g")):
    values = dict(zip(keys, _need(name, starts, keys)))
    return model.Params(**values)


# ------------------------------------------------------------- the references
def _grid(n):
    return [START + k * STEP for k in range(n + 1)]


def _driving_loop(plant, controller, n):
    """The driving closed loop on the grid: dict of lists (length n + 1).

    Keys: time, the four states, x, y (rear contact, m), u, and w1..w4.
    """
    params = _params("MotorcyclePlant", plant)
    kind, substeps = _need("MotorcyclePlant", plant, ("model", "substeps"))
    dynamics = {"reduced": model.reduced_dynamics, "linear": model.linear_dynamics}
    if kind not in dynamics:
        raise CrosscheckError(
            "MotorcyclePlant's default model is %r; the cross-check loop needs "
            "'reduced' or 'linear'" % kind
        )
    dyn = dynamics[kind]
    K = _need("StateFeedbackController", controller, ("K1", "K2", "K3", "K4"))
    (u_max,) = _need("StateFeedbackController", controller, ("u_max",))
    z = _need(
        "MotorcyclePlant", plant,
        tuple(s + "0" for s in model.STATE_NAMES) + ("x0", "y0"),
    )
    out = {key: [] for key in ("time",) + model.STATE_NAMES + ("x", "y", "u", "w1", "w2", "w3", "w4")}
    for k, t in enumerate(_grid(n)):
        x = z[:4]
        u = model.linear_feedback(x, K, -1.0, u_max if u_max > 0.0 else None)
        d = signals.evaluate(
            t=t, amplitude=DRIVE_AMPLITUDE, frequency=DRIVE_FREQUENCY, **DRIVE_PROFILE
        )
        w = list(d[1:5])
        for key, value in zip(("time",) + model.STATE_NAMES + ("x", "y", "u"),
                              [t] + list(z) + [u]):
            out[key].append(value)
        for i in range(4):
            out["w%d" % (i + 1)].append(w[i])
        if k == n:
            break

        def f(tt, r, u=u, w=w):
            rates = dyn(tt, r[:4], u, params, 0.0, w)
            rates.extend(model.position_rates(r[0], params.v))
            return rates

        z = model.rk4_step(f, t, z, STEP, substeps)
        if not all(math.isfinite(q) for q in z) or abs(z[2]) >= model.FALL_ANGLE:
            raise CrosscheckError("the driving loop left the upright region at t = %r s" % t)
    return out


def _plant_case(starts, loop):
    params = _params("MotorcyclePlant", starts)
    zeros = [0.0] * len(loop["time"])
    inputs = {"u": loop["u"], "dv": zeros, "tau": zeros}
    for i in range(1, 5):
        inputs["w%d" % i] = loop["w%d" % i]
        inputs["n%d" % i] = zeros
    ref = {name: loop[name] for name in model.STATE_NAMES + ("x", "y")}
    ref["phi"] = [model.steer_angle(pb, params) for pb in loop["psi_beta"]]
    return inputs, ref


def _states(loop):
    return [[loop[s][k] for s in model.STATE_NAMES] for k in range(len(loop["time"]))]


def _linear_case(name, sign):
    def case(starts, loop):
        K = _need(name, starts, ("K1", "K2", "K3", "K4"))
        (u_max,) = _need(name, starts, ("u_max",))
        inputs = {s: loop[s] for s in model.STATE_NAMES}
        u = [model.linear_feedback(x, K, sign, u_max if u_max > 0.0 else None)
             for x in _states(loop)]
        return inputs, {"u": u}

    return case


def _forwarding_case(starts, loop):
    name = "ForwardingController"
    params = _params(name, starts, ("p", "c", "v", "g"))
    L1, L2, lambda1, lambda2 = _need(name, starts, ("L1", "L2", "lambda1", "lambda2"))
    k2 = _need(name, starts, ("k2_1", "k2_2", "k2_3"))
    k3 = _need(name, starts, ("k3_1", "k3_2", "k3_3", "k3_4"))
    inputs = {s: loop[s] for s in model.STATE_NAMES}
    u = [model.forwarding_control(x, params, L1, L2, lambda1, lambda2, k2, k3)
         for x in _states(loop)]
    return inputs, {"u": u}


def _observer_case(starts, loop):
    name = "LuenbergerObserver"
    params = _params(name, starts, ("p", "c", "v", "g"))
    Ke = [_need(name, starts, ("Ke%d1" % i, "Ke%d2" % i)) for i in range(1, 5)]
    (substeps,) = _need(name, starts, ("substeps",))
    xhat = _need(name, starts, tuple(s + "_hat0" for s in model.STATE_NAMES))
    inputs = {"u": loop["u"], "y1": loop["beta"], "y2": loop["alpha"]}
    ref = {h: [] for h in _HAT}
    n = len(loop["time"]) - 1
    for k, t in enumerate(loop["time"]):
        for i, h in enumerate(_HAT):
            ref[h].append(xhat[i])
        if k == n:
            break
        u, y = loop["u"][k], (loop["beta"][k], loop["alpha"][k])

        def f(tt, xh, u=u, y=y):
            return model.observer_dynamics(xh, u, y, params, Ke)

        xhat = model.rk4_step(f, t, xhat, STEP, substeps)
    return inputs, ref


def _disturbance_case(starts, loop):
    keys = ("profile", "c", "p", "amplitude", "frequency", "start_time", "channel",
            "seed", "noise_period")
    kwargs = dict(zip(keys, _need("Disturbance", starts, keys)))
    profile = kwargs.pop("profile")
    values = [signals.evaluate(profile, t, **kwargs) for t in loop["time"]]
    return None, {c: [row[i] for row in values] for i, c in enumerate(signals.CHANNELS)}


_CASES = {
    "MotorcyclePlant": _plant_case,
    "StateFeedbackController": _linear_case("StateFeedbackController", -1.0),
    "HinfController": _linear_case("HinfController", 1.0),
    "ForwardingController": _forwarding_case,
    "LuenbergerObserver": _observer_case,
    "Disturbance": _disturbance_case,
}

_DESCRIPTIONS = {
    "MotorcyclePlant": "the plant driven open loop by the input sequence of the driving "
    "loop (u, w1..w4; dv, tau and the noise n1..n4 are 0); it reproduces the loop's states",
    "StateFeedbackController": "u = -K x at every t_k for the states of the driving loop",
    "HinfController": "u = +K x at every t_k for the states of the driving loop",
    "ForwardingController": "the forwarding law (5.43) at every t_k for the states of "
    "the driving loop",
    "LuenbergerObserver": "the observer fed with the loop's u and measured (beta, alpha), "
    "integrated with model.rk4_step (inputs held over each step)",
    "Disturbance": "signals.evaluate of the default profile at every t_k (no inputs)",
}


def reference_results(model_descriptions):
    """Compute the input signals and reference results of every FMU.

    Parameters
    ----------
    model_descriptions : dict
        FMU name -> :class:`fmpy.model_description.ModelDescription`, for all
        six FMUs of :data:`REFERENCE_OUTPUTS` (the plant's and the state
        feedback's defaults define the driving loop).

    Returns
    -------
    dict
        FMU name -> ``(inputs, reference)``: ``inputs`` is None (no inputs)
        or a dict {input name: list of n + 1 floats}, ``reference`` a dict
        {output name: list of n + 1 floats}, on the grid ``t_k = START + k
        STEP``, ``n = STOP / STEP``, in the units of the model description.

    Raises
    ------
    CrosscheckError
        (a ValueError) if an FMU is missing, or lacks a variable, a default
        or an input the case needs.
    """
    missing = [name for name in REFERENCE_OUTPUTS if name not in model_descriptions]
    if missing:
        raise CrosscheckError("no model description for %s" % ", ".join(missing))
    starts = {name: _start_values(md) for name, md in model_descriptions.items()}
    n = int(round((STOP - START) / STEP))
    loop = _driving_loop(starts["MotorcyclePlant"], starts["StateFeedbackController"], n)
    out = {}
    for name, case in _CASES.items():
        md = model_descriptions[name]
        inputs, ref = case(starts[name], loop)
        declared = _names(md, "input")
        given = [] if inputs is None else list(inputs)
        if sorted(declared) != sorted(given):
            raise CrosscheckError(
                "%s has the inputs %s; its cross-check case gives %s"
                % (name, declared, given)
            )
        outputs = _names(md, "output")
        for key in REFERENCE_OUTPUTS[name]:
            if key not in outputs:
                raise CrosscheckError("%s has no output %r" % (name, key))
        if inputs is not None:
            inputs = {key: inputs[key] for key in declared}  # model description order
        ref = {key: ref[key] for key in REFERENCE_OUTPUTS[name]}
        out[name] = (inputs, ref)
    return out


# -------------------------------------------------------------------- files
def model_folder(out, name, platform=None):
    """Folder of one FMU in the cross-check layout under ``out`` (a Path)."""
    if platform is None:
        import fmpy

        platform = fmpy.platform
    return Path(out) / "fmus" / "2.0" / "cs" / platform / TOOL_NAME / __version__ / name


def _write_csv(path, time, columns):
    names = ["time"] + list(columns)
    with open(path, "w", newline="\n") as f:
        f.write(",".join('"%s"' % n for n in names) + "\n")
        for k, t in enumerate(time):
            f.write(",".join([repr(t)] + [repr(float(columns[c][k])) for c in columns]) + "\n")


def _units(md):
    return {v.name: (v.unit or (v.declaredType.unit if v.declaredType else None) or "1")
            for v in md.modelVariables}


def _readme(name, md, inputs, ref):
    units = _units(md)
    lines = [
        "# %s: FMI cross-check case" % name,
        "",
        "Exported by moto_cosim %s (pythonfmu), FMI 2.0 co-simulation, GUID `%s`."
        % (__version__, md.guid),
        "",
        "Simulate from t = %r s to %r s with the fixed communication step %r s and "
        "the FMU's default parameters%s." % (
            START, STOP, STEP,
            ", setting the inputs of `%s_in.csv` at every communication point" % name
            if inputs else ""),
        "",
        "Reference: %s; computed by moto_cosim.model / moto_cosim.signals, "
        "independently of the FMU (`moto-cosim crosscheck`)." % _DESCRIPTIONS[name],
        "",
        "| file | column | unit |",
        "|---|---|---|",
        "| both | time | s |",
    ]
    for key in inputs or ():
        lines.append("| `%s_in.csv` | %s | %s |" % (name, key, units.get(key, "1")))
    for key in ref:
        lines.append("| `%s_ref.csv` | %s | %s |" % (name, key, units.get(key, "1")))
    lines += [
        "",
        "With fmpy:",
        "",
        "```python",
        "import fmpy, fmpy.util",
        "opts = fmpy.util.read_ref_opt_file('%s_ref.opt')" % name,
        "result = fmpy.simulate_fmu('%s.fmu', stop_time=opts['StopTime'],"
        " output_interval=opts['StepSize'],%s" % (
            name, "\n                            input=fmpy.util.read_csv('%s_in.csv'))"
            % name if inputs else ")"),
        "fmpy.util.validate_result(result, fmpy.util.read_csv('%s_ref.csv'))  # 0: no outlier"
        % name,
        "```",
        "",
    ]
    return "\n".join(lines)


def write_crosscheck(out=None, fmus=None):
    """Write the cross-check files of every FMU.

    Parameters
    ----------
    out : str or path or None
        Root of the layout (default :data:`DEFAULT_OUT`); created if needed.
    fmus : dict or None
        FMU name -> path of the ``.fmu``; default: the FMUs of
        :func:`moto_cosim.build.fmu_path` (built if missing).

    Returns
    -------
    dict
        FMU name -> Path of its folder
        ``out/fmus/2.0/cs/<platform>/moto_cosim/<version>/<Model>``.

    Raises
    ------
    CrosscheckError
        (a ValueError) if ``out`` is a file, an FMU file does not exist, or an
        FMU does not fit its case; nothing is written then.
    """
    import fmpy

    out = Path(DEFAULT_OUT if out is None else out)
    if out.exists() and not out.is_dir():
        raise CrosscheckError("output folder %s is a file" % out)
    if fmus is None:
        from . import build

        fmus = {name: build.fmu_path(name) for name in REFERENCE_OUTPUTS}
    fmus = {name: Path(path) for name, path in fmus.items()}
    for name, path in fmus.items():
        if not path.is_file():
            raise CrosscheckError("FMU %s: %s does not exist" % (name, path))
    mds = {name: fmpy.read_model_description(str(path)) for name, path in fmus.items()}
    results = reference_results(mds)

    folders = {}
    for name, (inputs, ref) in results.items():
        folder = model_folder(out, name)
        folder.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(fmus[name], folder / (name + ".fmu"))
        time = _grid(len(next(iter(ref.values()))) - 1)
        in_path = folder / (name + "_in.csv")
        if inputs is not None:
            _write_csv(in_path, time, inputs)
        elif in_path.exists():
            os.remove(in_path)
        _write_csv(folder / (name + "_ref.csv"), time, ref)
        with open(folder / (name + "_ref.opt"), "w", newline="\n") as f:
            f.write("StartTime, %r\nStopTime, %r\nStepSize, %r\nRelTol, %r\n"
                    % (START, STOP, STEP, REL_TOL))
        with open(folder / "README.md", "w", newline="\n") as f:
            f.write(_readme(name, mds[name], inputs, ref))
        folders[name] = folder
    return folders


def cli_crosscheck(args):
    """``moto-cosim crosscheck [--out DIR]``: write the files, print the folders."""
    from .cli import UsageError

    try:
        folders = write_crosscheck(args.out)
    except CrosscheckError as exc:
        raise UsageError(str(exc)) from None
    for folder in folders.values():
        print(folder)
    return 0
