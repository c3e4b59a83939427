"""Issue 15, second round: no silent skip, no runaway, no crash, no unchecked unit.

The rows of the README table "What happens when ..." for: the reference grid
``t0 + k h`` (never skipped by round-off), the memory budget, progress and the
adaptive step's row bound, the units of an ``.ssd``, ``--set`` of String,
Boolean and Integer parameters, and a loop of Ctrl-Cs with and without the
instance cache.
"""

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from moto_cosim import cli, master, overrides, reference, runs, ssp

STATES = ("beta", "psi_beta", "alpha", "psi_alpha")
ROOT = Path(__file__).resolve().parents[1]


def run_cli(argv, capsys):
    code = cli.main(argv)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def loop_system(fmus, plant=None, controller=None):
    """Plant + state-feedback controller (u = -K x)."""
    system = ssp.System("loop")
    system.add_component("plant", fmus["MotorcyclePlant"], dict(plant or {}))
    system.add_component("controller", fmus["StateFeedbackController"], dict(controller or {}))
    for n in STATES:
        system.connect("plant." + n, "controller." + n)
    system.connect("controller.u", "plant.u")
    return system


# ------------------------------------------------------- the reference grid
@pytest.mark.parametrize("args", [["--stop", "0.7"], ["--stop", "1.4"], ["--stop", "1.9"],
                                  ["--step", "0.1", "--stop", "0.3"]])
def test_reference_runs_when_the_grid_ends_past_stop_by_round_off(fmus, tmp_path, capsys,
                                                                   args):
    out = tmp_path / "out"
    code, stdout, stderr = run_cli(
        ["run", "ch3-state-feedback-set2-nonlinear", *args, "--out", str(out)], capsys)
    assert code == 0, stderr
    assert "skipped" not in stdout and "cannot run" not in stdout
    summary = json.loads((out / "summary.json").read_text())
    assert summary["reference"]["note"] == ""
    for key in ("max_abs_error_vs_continuous", "max_abs_error_vs_sampled"):
        errors = summary[key]
        assert errors is not None
        assert all(isinstance(errors[n], float) and np.isfinite(errors[n]) for n in STATES)
    # the continuous reference is on the master's own grid t0 + k h, to its last point
    h = summary["settings"]["step"]
    n = round(summary["settings"]["stop"] / h)
    assert summary["reference"]["continuous"]["final_time"] == n * h
    assert summary["reference"]["continuous"]["common_end"] == n * h


def test_continuous_reference_takes_a_grid_that_passes_stop_by_round_off():
    setup = runs.reference_setup("ch3-state-feedback-set2-nonlinear")
    grid = np.arange(8) * 0.1  # ends at 0.7000000000000001
    assert grid[-1] > 0.7
    res = reference.simulate_continuous(setup.loop, setup.x0, 0.7, t_eval=grid)
    assert res.status == "completed"
    np.testing.assert_array_equal(res.data["time"], grid)
    # more than round-off is still refused
    with pytest.raises(reference.LoopError, match="t_eval must lie in"):
        reference.simulate_continuous(setup.loop, setup.x0, 0.7, t_eval=[0.0, 0.7 + 1e-6])


# ------------------------------------------------ --set by the parameter's type
@pytest.mark.parametrize(
    "item,param,value",
    [
        ("plant.model=linear", "model", "linear"),
        ("plant.model=full", "model", "full"),
        ("plant.substeps=3", "substeps", 3),
        ("plant.substeps=+8", "substeps", 8),
        ("plant.substeps=2.0", "substeps", 2),
        ("plant.p=.5", "p", 0.5),
        ("plant.p=-2.5E-1", "p", -0.25),
    ],
)
def test_set_parses_string_integer_and_real_parameters_by_type(fmus, item, param, value):
    plan = runs.plan_run("ch3-state-feedback-set2", stop=0.05,
                         overrides=runs.parse_overrides([item]))
    got = plan.overrides["plant"][param]
    assert got == value and type(got) is type(value)
    assert plan.parameters["plant"][param] == value


def test_set_plant_model_linear_runs_the_linear_plant(fmus, tmp_path, capsys):
    out = tmp_path / "out"
    code, stdout, stderr = run_cli(["run", "ch3-state-feedback-set2-nonlinear", "--stop", "0.5",
                                    "--set", "plant.model=linear", "--out", str(out)], capsys)
    assert code == 0, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["overrides"]["plant.model"] == "linear"
    default = runs.run_scenario("ch3-state-feedback-set2-nonlinear", stop=0.5)
    linear = runs.run_scenario("ch3-state-feedback-set2-nonlinear", stop=0.5,
                               overrides=["plant.model=linear"])
    assert not np.array_equal(default.cosim.states, linear.cosim.states)


@pytest.mark.parametrize(
    "item,text",
    [
        ("plant.p=1_0", "--set 'plant.p=1_0': value '1_0' is not a number"),
        ("plant.p=0x10", "value '0x10' is not a number"),
        ("plant.p=1e999", "value must be finite"),
        ("plant.substeps=1_0", "value '1_0' is not an integer (parameter 'substeps' is an "
                               "Integer"),
        ("plant.substeps=2.5", "parameter 'substeps' is an Integer"),
        ("plant.substeps=2147483648", "parameter 'substeps' is an Integer: 2147483648 is "
                                      "outside [-2147483648, 2147483647]"),
        ("plant.model=bogus", "parameter 'model' must be one of 'reduced', 'full', 'linear', "
                              "got 'bogus'"),
        ("plant.nope=1", "(its parameters are p, c, b, v, g, model (String), substeps "
                         "(Integer), beta0,"),
    ],
)
def test_set_refuses_a_value_of_the_wrong_type_in_one_line(fmus, tmp_path, capsys, item, text):
    out = tmp_path / "out"
    code, stdout, stderr = run_cli(["run", "ch3-state-feedback-set2", "--stop", "0.05",
                                    "--set", item, "--out", str(out)], capsys)
    assert code == 2
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("moto-cosim run: error: "), stderr
    assert text in lines[0]
    assert not out.exists() or list(out.iterdir()) == []


@pytest.mark.parametrize("text,value", [("true", True), ("TRUE", True), ("1", True),
                                        ("false", False), ("False", False), ("0", False)])
def test_set_parses_a_boolean(text, value):
    assert overrides.parse_value("Boolean", text, "c.flag=" + text) is value


@pytest.mark.parametrize("text", ["yes", "2", "1.0", ""])
def test_set_refuses_a_bad_boolean(text):
    with pytest.raises(runs.ScenarioError, match="parameter 'flag' is a Boolean: use true, "
                                                  "false, 1 or 0"):
        overrides.parse_value("Boolean", text, "c.flag=" + text)


def test_set_string_keeps_the_text_as_it_is():
    assert overrides.parse_value("String", "1_0", "plant.model=1_0") == "1_0"
