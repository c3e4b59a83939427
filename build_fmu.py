"""Build every FMU of moto_cosim into build/fmu/ (``--out DIR`` changes that).

Usage: ``python build_fmu.py [--out DIR] [--force] [NAME ...]``; the same as
``moto-cosim build``. FMUs whose sources did not change are not rebuilt.
"""

import argparse
import sys

from moto_cosim.build import FMU_NAMES, BuildError, build_fmus


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="output folder (default build/fmu)")
    parser.add_argument("--force", action="store_true", help="rebuild fresh FMUs too")
    parser.add_argument("names", nargs="*", metavar="NAME",
                        help="FMUs to build (default all): " + ", ".join(FMU_NAMES))
    args = parser.parse_args(argv)
    try:
        paths = build_fmus(args.out, args.names or None, force=args.force)
    except ValueError as exc:
        parser.error(str(exc))
    except BuildError as exc:
        sys.stderr.write("build_fmu.py: error: %s\n" % exc)
        return 1
    for path in paths.values():
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
