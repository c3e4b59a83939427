"""Helpers shared by the benchmarks: machine description, timing, statistics."""

import os
import platform
import statistics
import sys
import time

__all__ = ["machine", "timed", "median", "fmt_s"]


def machine():
    """The machine and software the numbers were measured on (a JSON-able dict)."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count()
    versions = {}
    for dist in ("fmpy", "pythonfmu", "libcosimpy", "numpy", "scipy", "dask", "distributed"):
        try:
            from importlib.metadata import version

            versions[dist] = version(dist)
        except Exception:  # not installed: say so rather than fail
            versions[dist] = None
    return {
        "cpu": cpu,
        "cores": cores,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "versions": versions,
    }


def timed(fn, *args, **kwargs):
    """Call ``fn`` and return ``(wall time in s, its result)``."""
    t = time.perf_counter()
    out = fn(*args, **kwargs)
    return time.perf_counter() - t, out


def median(values):
    """Median of a non-empty sequence of numbers."""
    return statistics.median(values)


def fmt_s(seconds):
    """A wall time for a table: ms below 1 s, else s."""
    if seconds is None:
        return "-"
    return "%.1f ms" % (seconds * 1e3) if seconds < 1.0 else "%.3f s" % seconds
