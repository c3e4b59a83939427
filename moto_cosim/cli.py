"""The ``moto-cosim`` command line.

Each sub-command is implemented by a ``cli_<command>(args) -> int`` function
in the module that owns the concept; this module only parses arguments and
turns user errors into a one-line message and exit status 2.
"""

import argparse
import importlib
import sys

__all__ = ["main", "UsageError"]


class UsageError(ValueError):
    """A command-line argument is wrong (exit status 2)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, status 2, no usage dump
        sys.stderr.write("%s: error: %s\n" % (self.prog, message))
        sys.exit(2)


#: sub-command -> (module, function)
_HANDLERS = {
    "design": ("moto_cosim.design", "cli_design"),
    "build": ("moto_cosim.build", "cli_build"),
    "list": ("moto_cosim.scenarios", "cli_list"),
    "run": ("moto_cosim.scenarios", "cli_run"),
    "report": ("moto_cosim.report", "cli_report"),
    "crosscheck": ("moto_cosim.crosscheck", "cli_crosscheck"),
    "sweep": ("moto_cosim.sweep", "cli_sweep"),
}


def _positive_float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError("%r is not a number" % text) from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError("%r must be a positive finite number" % text)
    return value


def make_parser():
    """Build the argument parser of ``moto-cosim``."""
    parser = _Parser(
        prog="moto-cosim",
        description="Autonomous motorcycle FMUs (Yuan 2007): designs, builds, "
        "co-simulations and reports.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("design", help="print every controller design of the thesis")
    p.add_argument("--json", action="store_true", help="print one JSON object")

    p = sub.add_parser("build", help="build all FMUs")
    p.add_argument("--out", default=None, help="output folder (default build/fmu)")
    p.add_argument("--runtime", choices=("native", "pythonfmu"), default="native",
                   help="binary of binaries/linux64: the project's own runtime, compiled "
                   "with the C compiler (default), or pythonfmu's stock wrapper")
    p.add_argument("--verbose", action="store_true", help="print the compiler command")
    p.add_argument("--fmi", default="2", metavar="VERSIONS",
                   help="FMI version(s): 2 (default, build/fmu), 3 (build/fmu3) or 2,3")

    sub.add_parser("list", help="list the thesis scenarios")

    p = sub.add_parser("run", help="run a scenario (co-simulation and reference)")
    p.add_argument("name", nargs="?", help="scenario name (see 'moto-cosim list')")
    p.add_argument("--all", action="store_true", help="run every scenario")
    p.add_argument("--step", type=_positive_float, help="macro step h, s")
    p.add_argument(
        "--algorithm",
        choices=("sampled", "jacobi", "gauss-seidel"),
        default="sampled",
        help="coupling scheme (default sampled)",
    )
    p.add_argument("--stop", type=_positive_float, help="stop time, s")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="COMPONENT.PARAM=VALUE",
        help="override a parameter (repeatable)",
    )
    p.add_argument("--out", default=None, help="output folder (default results/NAME)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")

    p = sub.add_parser("report", help="write results/REPORT.md from the committed results")
    p.add_argument("--results", default="results",
                   help="folder of the scenario results (default results)")
    p.add_argument("--out", default=None,
                   help="Markdown file to write (default RESULTS/REPORT.md)")

    p = sub.add_parser("crosscheck", help="write FMI cross-check files for every FMU")
    p.add_argument("--out", default=None, help="output folder")

    p = sub.add_parser("sweep", help="domain-of-attraction sweep on Dask")
    p.add_argument("--name", default="default", help="sweep name (output file stem)")
    p.add_argument(
        "--controllers",
        default="state-feedback,observer,hinf,forwarding",
        help="comma-separated controllers",
    )
    p.add_argument(
        "--alpha0",
        default="-85:85:35",
        help="deg, START:STOP:COUNT or a value (default -85:85:35; write a negative "
        "start as --alpha0=-60:60:25)",
    )
    p.add_argument(
        "--psi-alpha0",
        default="-10:10:21",
        help="rad/s, START:STOP:COUNT or a value (default -10:10:21)",
    )
    p.add_argument("--beta0", default="0", help="rad, START:STOP:COUNT or a value (default 0)")
    p.add_argument(
        "--psi-beta0", default="0", help="1/m, START:STOP:COUNT or a value (default 0)"
    )
    p.add_argument(
        "--random",
        type=int,
        default=None,
        metavar="N",
        help="N seeded random points in the box of the ranges instead of the grid",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of --random")
    p.add_argument("--stop", type=_positive_float, default=10.0, help="stop time, s (10)")
    p.add_argument("--step", type=_positive_float, default=0.01, help="macro step h, s (0.01)")
    p.add_argument(
        "--substeps", type=int, default=4, help="plant RK4 substeps per step (4)"
    )
    p.add_argument(
        "--tol",
        type=_positive_float,
        default=1e-2,
        help="converged if max|x_i(stop)| < TOL (0.01)",
    )
    p.add_argument(
        "--engine",
        choices=("cosim", "monolithic", "continuous"),
        default="cosim",
        help="FMU co-simulation (default), the sampled monolithic reference, "
        "or the continuous-time reference",
    )
    p.add_argument("--workers", type=int, default=None, help="default: one per core")
    p.add_argument("--scheduler", default=None, help="address of a Dask scheduler")
    p.add_argument("--serial", action="store_true", help="run without Dask")
    p.add_argument(
        "--resume", action="store_true", help="complete an interrupted sweep"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--out", default=None, help="output folder (default results/sweeps)")
    return parser


def main(argv=None):
    """Entry point of the ``moto-cosim`` console script."""
    parser = make_parser()
    args = parser.parse_args(argv)
    module, func = _HANDLERS[args.command]
    handler = getattr(importlib.import_module(module), func)
    try:
        return int(handler(args) or 0)
    except UsageError as exc:
        sys.stderr.write("moto-cosim %s: error: %s\n" % (args.command, exc))
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("moto-cosim %s: interrupted\n" % args.command)
        return 130
    except BrokenPipeError:  # e.g. `moto-cosim design --json | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    # Run the imported module's main so that `python -m moto_cosim.cli` and the
    # console script share one UsageError class.
    from moto_cosim.cli import main as _main

    sys.exit(_main())
