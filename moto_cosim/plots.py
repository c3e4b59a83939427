"""Figures of the scenarios in the thesis's layout.

A scenario figure shows the four states and the control input against time
(a 3 x 2 grid: beta, psi_beta / alpha, psi_alpha / u, and a sixth panel with
the disturbance channels, the estimation error or the run's outcome). Each
run is drawn with the co-simulation solid and the monolithic continuous
reference dashed in the same colour; a chapter 5 pair overlays its two
controllers (forwarding and linear) in two colours.

matplotlib is used with the non-interactive Agg backend.
"""

from . import model
from .files import atomic_file

__all__ = ["plot_scenario", "PANELS"]

#: (column title, y label) of the five time panels.
PANELS = tuple(
    (name, "%s (%s)" % (name, unit))
    for name, unit in zip(model.STATE_NAMES, model.STATE_UNITS)
) + (("u", "u (1/(m s))"),)

_COLOURS = ("C0", "C3", "C2", "C1")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _column(traj, name):
    if name == "u":
        return traj.u
    return traj.states[:, model.STATE_NAMES.index(name)]


def plot_scenario(path, title, runs, extra=None, dpi=110):
    """Draw the figure of one scenario (or a chapter 5 pair) to ``path``.

    Parameters
    ----------
    path : str or Path
        Output PNG file.
    title : str
        Figure title.
    runs : list of dict
        One entry per controller, each with ``label`` (str), ``cosim``
        (:class:`moto_cosim.scenarios.Trajectory`, drawn solid),
        ``reference`` (Trajectory or None, drawn dashed) and ``outcome``
        (str, shown in the legend).
    extra : dict or None
        The sixth panel: ``{"title": str, "ylabel": str, "curves":
        [(label, time (n,), values (n,)), ...]}``, or ``{"text": [str,
        ...]}``; None shows the outcomes as text.
    dpi : int
        Resolution of the PNG.

    Returns
    -------
    Path
        The written file.
    """
    from pathlib import Path

    if not runs:
        raise ValueError("plot_scenario needs at least one run")
    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(10, 10), sharex=True)
    flat = axes.ravel()
    for k, (name, ylabel) in enumerate(PANELS):
        ax = flat[k]
        for i, run in enumerate(runs):
            colour = _COLOURS[i % len(_COLOURS)]
            cos = run["cosim"]
            ax.plot(cos.time, _column(cos, name), "-", color=colour, lw=1.2,
                    label="%s co-simulation" % run["label"])
            ref = run.get("reference")
            if ref is not None and len(ref.time):
                ax.plot(ref.time, _column(ref, name), "--", color="k" if len(runs) == 1
                        else colour, lw=0.9, alpha=0.8,
                        label="%s reference (continuous)" % run["label"])
            if run.get("fall_time") is not None:
                ax.axvline(run["fall_time"], color=colour, ls=":", lw=0.8)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.4)
    ax6 = flat[5]
    if extra and extra.get("curves"):
        for label, t, y in extra["curves"]:
            ax6.plot(t, y, lw=0.8, label=label)
        ax6.set_ylabel(extra.get("ylabel", ""))
        ax6.set_title(extra.get("title", ""), fontsize=9)
        ax6.grid(True, alpha=0.4)
        ax6.legend(fontsize=7, loc="upper right")
    else:
        ax6.axis("off")
        lines = (extra or {}).get("text") or [
            "%s: %s" % (r["label"], r.get("outcome", "?")) for r in runs]
        ax6.text(0.02, 0.95, "\n".join(lines), transform=ax6.transAxes, fontsize=9,
                 va="top", family="monospace")
        flat[3].tick_params(labelbottom=True)
        flat[3].set_xlabel("t (s)")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    handles, labels = flat[0].get_legend_handles_labels()
    fig.suptitle(title, fontsize=10, y=0.995)
    fig.legend(handles, labels, loc="upper center", ncol=2, fontsize=8,
               bbox_to_anchor=(0.5, 0.952), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.905))
    fig.subplots_adjust(top=0.875)
    path = Path(path)
    try:
        with atomic_file(path, "wb") as fh:
            fig.savefig(fh, dpi=dpi, format="png")
    finally:
        plt.close(fig)
    return path

