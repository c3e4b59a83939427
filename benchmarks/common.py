"""Helpers shared by the benchmarks: machine description, timing, statistics."""

import json
import os
import platform
import statistics
import subprocess
import sys
import time

__all__ = ["machine", "timed", "median", "fmt_s", "rss_bytes", "run_json_subprocess"]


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


def rss_bytes():
    """Resident set size of this process in bytes (``/proc/self/statm``, Linux)."""
    with open("/proc/self/statm") as f:
        resident = int(f.read().split()[1])
    return resident * os.sysconf("SC_PAGE_SIZE")


def run_json_subprocess(command, timeout=None, env=None):
    """Run ``command``; return the JSON object of its last stdout line.

    The dict gets ``exit_code`` (negative: killed by that signal, e.g. -6 for
    an abort at exit) and, when no JSON line came, ``error`` with the end of
    its stderr. The subprocess's numbers survive a crash after it printed them.
    """
    if env is None:
        env = dict(os.environ)
        root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env["PYTHONPATH"] = os.pathsep.join(
            [root] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    try:
        proc = subprocess.run(command, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired as exc:
        return {"exit_code": None, "error": "timed out after %s s" % exc.timeout}
    out = None
    for line in reversed(proc.stdout.splitlines()):
        line = line.strip()
        if line.startswith("{"):
            try:
                out = json.loads(line)
                break
            except ValueError:
                pass
    if out is None:
        tail = " | ".join(proc.stderr.strip().splitlines()[-3:])
        out = {"error": "no result (%s)" % (tail or "no output")}
    elif proc.returncode != 0:
        out["stderr_tail"] = " | ".join(proc.stderr.strip().splitlines()[-3:])
    out["exit_code"] = proc.returncode
    return out
