"""The files of the recovery study (:mod:`moto_cosim.studies.recovery.study`): table, summary, maps, text.

``points.csv`` (one row per point and case, units in the header),
``summary.json``, ``limit-<label>.png`` per case (the points projected on
(alpha0, psi_alpha0): proved, ruled out or open, and which controllers keep
them) and ``SECTION.md`` (the section of ``results/REPORT.md``), all written
from the rows and the summary -- no number is typed in by hand.
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Sequence

import numpy as np

from moto_cosim import model
from moto_cosim.status import Outcome

__all__ = ["FILES", "owned", "map_name", "write_all", "plot_case", "section_text"]

#: The fixed files of a result folder (plus one map per case, :func:`map_name`).
FILES = ("points.csv", "summary.json", "SECTION.md")
#: Files of the first round's folders, replaced by a new study.
_OLD = ("unlimited.png", "limited.png")


def map_name(label: str) -> str:
    """The file name of a case's map."""
    return "limit-%s.png" % label


def owned(name: str) -> bool:
    """Whether ``name`` in a result folder is a file the study writes (or wrote)."""
    return (name in FILES or name in _OLD
            or (name.startswith("limit-") and name.endswith(".png")))


def _cell(v):
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return " ".join(str(v).split())


def write_all(folder: Path, rows: Sequence[dict], columns: Sequence[str], summary: dict,
              controllers: Sequence[str], params: model.Params) -> None:
    """Write the table, the summary, the maps and the section into ``folder`` (empty)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r[c]) for c in columns])
    (folder / "points.csv").write_text(buf.getvalue())
    (folder / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    for label in summary["limits"]:
        plot_case([r for r in rows if r["limit"] == label], label, controllers,
                  folder / map_name(label), summary, params)
    (folder / "SECTION.md").write_text(section_text(summary, params))


def _boundary(bound, params):
    """alpha0 (deg) and the roll rate r_min + the two extreme psi_beta0 offsets (rad/s)."""
    from moto_cosim.studies.recovery.physics import required_roll_rate

    k = params.c * params.v / params.p
    a = np.radians(np.linspace(1.0, 85.0, 85))
    rmin = np.array([required_roll_rate(x, bound, params) for x in a])
    low = rmin  # psi_beta0 = -B: r0 = psi_alpha0
    high = rmin + 2.0 * k * bound * np.cos(a)  # psi_beta0 = +B
    return np.degrees(a), low, high


def plot_case(rows: Sequence[dict], label: str, controllers: Sequence[str], path: Path,
              summary: dict, params: model.Params) -> None:
    """The map of one case: an optimiser panel and one panel per controller (PNG, Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    case = summary["limits"][label]
    names = ["optimiser"] + list(controllers)
    ncol = 3
    nrow = int(math.ceil(len(names) / ncol))
    fig = Figure(figsize=(4.2 * ncol, 3.6 * nrow))
    FigureCanvasAgg(fig)
    a0 = np.array([r["alpha0 [deg]"] for r in rows])
    pa0 = np.array([r["psi_alpha0 [rad/s]"] for r in rows])
    rec = np.array([r["optimizer"] == "recovered" for r in rows])
    ruled = np.array([bool(r["ruled_out_by"]) for r in rows])
    for i, name in enumerate(names):
        ax = fig.add_subplot(nrow, ncol, i + 1)
        if name == "optimiser":
            ax.scatter(a0[rec], pa0[rec], s=12, c="tab:green", label="proved (re-simulated)")
            nf = ~rec & ~ruled
            ax.scatter(a0[nf], pa0[nf], s=18, c="tab:red", marker="x", label="open")
            ax.scatter(a0[ruled], pa0[ruled], s=18, c="black", marker="x",
                       label="ruled out")
            ax.set_title("proved %.1f %%, ruled out %.1f %%, open %.1f %%"
                         % (100 * case["optimizer_recovered_fraction"],
                            100 * case["ruled_out_fraction"], 100 * case["open_fraction"]),
                         fontsize=8)
            if label != "none":
                deg, low, high = _boundary(case["psi_beta_max"]["value"], params)
                for sgn in (1, -1):
                    ax.plot(sgn * deg, sgn * low, "k:", lw=0.8,
                            label="roll energy, psi_beta0 = -B" if sgn > 0 else None)
                    ax.plot(sgn * deg, sgn * high, "k--", lw=0.8,
                            label="roll energy, psi_beta0 = +B" if sgn > 0 else None)
        else:
            kept = np.array([r[name] == Outcome.CONVERGED for r in rows])
            only = rec & ~kept
            ax.scatter(a0[kept], pa0[kept], s=12, c="tab:blue", label="kept by %s" % name)
            ax.scatter(a0[only], pa0[only], s=10, facecolors="none", edgecolors="tab:green",
                       label="proved, lost")
            ax.scatter(a0[~rec], pa0[~rec], s=14, c="tab:red", marker="x",
                       label="not proved")
            ax.set_title("%s: %.1f %% converged" % (name, 100 * case["controllers"][name]),
                         fontsize=9)
        ax.set_xlim(-90, 90)
        ax.set_ylim(-11, 11)
        ax.set_xlabel("alpha0 [deg]", fontsize=8)
        ax.set_ylabel("psi_alpha0 [rad/s]", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="upper left")
    title = ("no steering limit (|psi_beta| <= %g 1/m)" % case["psi_beta_max"]["value"]
             if label == "none" else "steering limit %s deg (|psi_beta| <= %.4g 1/m)"
             % (label, case["psi_beta_max"]["value"]))
    fig.suptitle("recovery, %s, %d points, seed %d, t_stop %g s"
                 % (title, case["points"], case["seed"], summary["stop_s"]), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def _pct(v):
    return "-" if v is None else "%.1f %%" % (100 * v)


def section_text(summary: dict, params: model.Params) -> str:
    """The Markdown section for ``results/REPORT.md``, from the summary."""
    from moto_cosim.studies.recovery import conditions as recovery_conditions

    s = summary
    cases = s["limits"]
    labels = list(cases)
    first = cases[labels[0]]
    box = first["box"]

    def head(lb):
        c = cases[lb]
        if lb == "none":
            return "none (%g 1/m)" % c["psi_beta_max"]["value"]
        return "%s deg (%.3f 1/m)" % (lb, c["psi_beta_max"]["value"])

    lines = [
        "## The limit of recovery",
        "",
        "Which of %d seeded initial states (seed %d; beta0 in [%g, %g] rad, alpha0 in [%g, %g] "
        "deg, psi_alpha0 in [%g, %g] rad/s, psi_beta0 inside each case's limit; nominal speed, "
        "no disturbance) can *any* steering input bring back to max|x_i(%g s)| < %g without a "
        "fall, under a steering-angle limit |delta| <= delta_max, i.e. |psi_beta| <= "
        "tan(delta_max) / b? Computed by `moto-cosim recovery` (`docs/recovery.md`): a "
        "trajectory optimiser (direct multiple shooting, casadi + IPOPT, warm-started from "
        "every converging controller trajectory, then from two decaying guesses, then -- "
        "for a point left open -- from the optimised paths of the 5 nearest points proved "
        "in the first pass, nearest in the plane of (alpha, z) of the barrier below, and "
        "the decaying guesses on a finer knot grid) "
        "proposes an input, and only its "
        "re-simulation on the continuous plant counts as a proof -- a time-varying LQR "
        "tracker of the optimised path designed on the continuous dynamics "
        "(`moto_cosim/studies/recovery/track.py`) up to %g s, then the pole set 2 feedback, "
        "`solve_ivp` at rtol 1e-10. A point that is not proved is *ruled out* when a "
        "necessary condition derived below shows that no admissible steering saves it, "
        "else it is *open*. Each limit has its own point set (psi_beta0 drawn inside the "
        "limit, the same seed); `none` is the mathematical no-limit case (the plant's bound "
        "1e3 1/m, a steering angle of 89.95 deg: no motorcycle) on the seed-7 set of the "
        "first round (psi_beta0 in [-5, 5] 1/m)." % (
            first["points"], first["seed"], box["beta0"]["min"], box["beta0"]["max"],
            box["alpha0"]["min"], box["alpha0"]["max"], box["psi_alpha0"]["min"],
            box["psi_alpha0"]["max"], s["stop_s"], s["tol"],
            s["optimizer"]["settings"]["horizon"]),
        "",
        "| steering limit | " + " | ".join(head(lb) for lb in labels) + " |",
        "|---" * (len(labels) + 1) + "|",
        "| proved recoverable | " + " | ".join(
            _pct(cases[lb]["optimizer_recovered_fraction"]) for lb in labels) + " |",
        "| ruled out (necessary conditions) | " + " | ".join(
            _pct(cases[lb]["ruled_out_fraction"]) for lb in labels) + " |",
        "| open | " + " | ".join(_pct(cases[lb]["open_fraction"]) for lb in labels) + " |",
    ]
    for name in first["controllers"]:
        lines.append("| %s converged (share of the proved points) | " % name + " | ".join(
            "%s (%s)" % (_pct(cases[lb]["controllers"][name]),
                         _pct(cases[lb]["share_of_proved"][name])) for lb in labels) + " |")
    lines += [
        "",
        "Proofs by the time-varying LQR tracker / by the fixed pole-set-2 tracker: "
        + "; ".join("%s: %d / %d" % (lb, cases[lb]["proved_by_tracker"]["tv-lqr"],
                                      cases[lb]["proved_by_tracker"]["fixed-K"])
                    for lb in labels) + ". "
        "Ruled out, by condition: " + "; ".join(
            "%s: %s" % (lb, ", ".join("%s %d" % kv for kv in sorted(
                cases[lb]["ruled_out_by"].items())) or "none") for lb in labels) + ". "
        "Points a controller keeps and the optimiser misses: " + ", ".join(
            "%d (%s)" % (cases[lb]["optimizer_missed_controller_points"], lb)
            for lb in labels) + ". "
        "Open points: " + "; ".join("%s: %s" % (lb, ", ".join(
            str(i) for i in cases[lb]["open_points"]) or "none") for lb in labels) + ". "
        "Points proved recoverable that the recovery law loses: " + "; ".join(
            "%s: %s" % (lb, ", ".join(str(i) for i in cases[lb]["lost_by_recovery_law"])
                        or "none") for lb in labels) + ". "
        "Run: %s, %d worker(s), %.0f s (%d points computed, %d read back)."
        % (s["run"]["executor"], s["run"]["workers"], s["run"]["wall_s"],
           s["run"]["computed"], s["run"]["reused"]),
        "",
    ]
    for lb in labels:
        lines += ["![limit %s](%s)" % (lb, map_name(lb)), ""]
    lines += recovery_conditions.derivation_text(
        {lb: cases[lb]["psi_beta_max"]["value"] for lb in labels}, params)
    lines += [
        "",
        "With a steering limit a controller run counts as diverged when |psi_beta| exceeds "
        "the limit at one of its 0.01 s output samples (the plant with psi_beta_max); the "
        "recovery law is told the limit minus 0.03 1/m.",
        "",
    ]
    return "\n".join(lines)
