"""ctypes_host: the FMI 2.0 co-simulation host of fmu_driver.c, in Python with ctypes only.

It exists to run the moto_cosim FMUs in a Python process of *another*
installation than the one that built them (Debian's /usr/bin/python3, which
has neither fmpy nor numpy): there the FMU's runtime must use the host's own
interpreter (tests/test_interop.py). Standard library only.

Same command line, input file and CSV output as fmu_driver.c:

    python3 ctypes_host.py --binary SO --resources URI --guid GUID --step H --steps N
                           [--start T0] [--name INSTANCE] [--real VR=VALUE]...
                           [--inputs FILE VR,VR,...] --outputs VR,VR,...

It writes "ctypes_host: Python <version>" to stderr. Exit status 0 on
success, 1 on an FMI error, 2 on a usage error.
"""

import argparse
import ctypes
import sys
from ctypes import CFUNCTYPE, POINTER, Structure, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p

#: fmi2CallbackLogger is variadic; on x86-64 the first variadic argument (a
#: string for the "%s" format the moto_cosim runtime passes) arrives like a
#: 6th fixed one.
LOGGER = CFUNCTYPE(None, c_void_p, c_char_p, c_int, c_char_p, c_char_p, c_char_p)
ALLOCATE = CFUNCTYPE(c_void_p, c_size_t, c_size_t)
FREE = CFUNCTYPE(None, c_void_p)


class Callbacks(Structure):
    _fields_ = [("logger", LOGGER), ("allocateMemory", ALLOCATE), ("freeMemory", FREE),
                ("stepFinished", c_void_p), ("componentEnvironment", c_void_p)]


def _vrs(text):
    return [int(v) for v in text.split(",") if v]


def _parse():
    ap = argparse.ArgumentParser(prog="ctypes_host")
    ap.add_argument("--binary", required=True)
    ap.add_argument("--resources", required=True)
    ap.add_argument("--guid", required=True)
    ap.add_argument("--name", default="instance")
    ap.add_argument("--start", type=float, default=0.0)
    ap.add_argument("--step", type=float, required=True)
    ap.add_argument("--steps", type=int, required=True)
    ap.add_argument("--real", action="append", default=[])
    ap.add_argument("--inputs", nargs=2, metavar=("FILE", "VRS"))
    ap.add_argument("--outputs", type=_vrs, required=True)
    return ap.parse_args()


def main():
    args = _parse()
    sys.stderr.write("ctypes_host: Python %s\n" % sys.version.split()[0])
    lib = ctypes.CDLL(args.binary)
    libc = ctypes.CDLL(None)
    libc.calloc.restype = c_void_p
    libc.calloc.argtypes = [c_size_t, c_size_t]
    libc.free.argtypes = [c_void_p]

    def log(env, instance, status, category, message, arg):
        text = (message or b"").decode(errors="replace")
        if text == "%s":
            text = (arg or b"").decode(errors="replace")
        sys.stderr.write("[%s] %s (status %d): %s\n" % (
            (category or b"").decode(), (instance or b"").decode(), status, text))

    callbacks = Callbacks(LOGGER(log), ALLOCATE(libc.calloc), FREE(libc.free), None, None)
    f = {}
    for name, restype, argtypes in [
            ("fmi2Instantiate", c_void_p,
             [c_char_p, c_int, c_char_p, c_char_p, POINTER(Callbacks), c_int, c_int]),
            ("fmi2SetupExperiment", c_int, [c_void_p, c_int, c_double, c_double, c_int, c_double]),
            ("fmi2EnterInitializationMode", c_int, [c_void_p]),
            ("fmi2ExitInitializationMode", c_int, [c_void_p]),
            ("fmi2SetReal", c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]),
            ("fmi2GetReal", c_int, [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]),
            ("fmi2DoStep", c_int, [c_void_p, c_double, c_double, c_int]),
            ("fmi2Terminate", c_int, [c_void_p]),
            ("fmi2FreeInstance", None, [c_void_p])]:
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, argtypes
        f[name] = fn

    def check(status, what):
        if status > 1:  # worse than fmi2Warning
            sys.stderr.write("ctypes_host: error: %s returned status %d\n" % (what, status))
            sys.exit(1)

    def set_reals(c, vrs, values, what):
        n = len(vrs)
        check(f["fmi2SetReal"](c, (c_uint * n)(*vrs), n, (c_double * n)(*values)), what)

    parameters = []
    for item in args.real:
        vr, _, value = item.partition("=")
        parameters.append((int(vr), float(value)))
    rows, in_vrs = [], []
    if args.inputs:
        with open(args.inputs[0]) as fh:
            rows = [[float(x) for x in line.split(",")[1:]] for line in fh.read().splitlines()[1:]]
        in_vrs = _vrs(args.inputs[1])

    h, steps, t0 = args.step, args.steps, args.start
    c = f["fmi2Instantiate"](args.name.encode(), 1, args.guid.encode(), args.resources.encode(),
                             ctypes.byref(callbacks), 0, 0)
    if not c:
        sys.stderr.write("ctypes_host: error: fmi2Instantiate returned NULL\n")
        return 1
    check(f["fmi2SetupExperiment"](c, 0, 0.0, t0, 1, t0 + steps * h), "fmi2SetupExperiment")
    if parameters:
        set_reals(c, [p[0] for p in parameters], [p[1] for p in parameters],
                  "fmi2SetReal (parameters)")
    check(f["fmi2EnterInitializationMode"](c), "fmi2EnterInitializationMode")
    if in_vrs:
        set_reals(c, in_vrs, rows[0], "fmi2SetReal (inputs)")
    check(f["fmi2ExitInitializationMode"](c), "fmi2ExitInitializationMode")
    n_out = len(args.outputs)
    out_vrs, out = (c_uint * n_out)(*args.outputs), (c_double * n_out)()
    lines = ["time" + "".join(",%d" % vr for vr in args.outputs)]
    for k in range(steps + 1):
        check(f["fmi2GetReal"](c, out_vrs, n_out, out), "fmi2GetReal")
        lines.append(",".join(repr(float(x)) for x in [t0 + k * h] + list(out)))
        if k == steps:
            break
        if in_vrs:
            set_reals(c, in_vrs, rows[k], "fmi2SetReal (inputs)")
        check(f["fmi2DoStep"](c, t0 + k * h, h, 1), "fmi2DoStep")
    check(f["fmi2Terminate"](c), "fmi2Terminate")
    f["fmi2FreeInstance"](c)
    sys.stdout.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
