"""Where the points of a sweep run: serially in this process, or on Dask.

By default a Dask ``LocalCluster`` with one single-threaded worker process
per core (:func:`start_local_cluster`), started and stopped by
:func:`moto_cosim.sweep.run_sweep`, or any running cluster by its scheduler
address. The points go in batches (:func:`_batches`); every finished batch
goes to ``sink`` as it completes. What a worker runs is
:func:`moto_cosim.sweep._run_batch`.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from .errors import SweepError

__all__ = ["start_local_cluster"]


def _default_workers():
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _batches(tasks, workers, batch_size):
    if batch_size is None:  # about 16 batches per worker, at most 16 points each
        batch_size = max(1, min(16, math.ceil(len(tasks) / (16 * max(1, workers)))))
    # tasks are ordered by controller: a batch mostly uses one loaded system
    out = []
    for i in range(0, len(tasks), batch_size):
        out.append(tasks[i:i + batch_size])
    return out


def _run_serial(config, batches, sink):
    from .sweep import _run_batch

    for batch in batches:
        sink(_run_batch(config, batch))


def start_local_cluster(workers=None) -> object:
    """Start the Dask cluster of a sweep on this machine.

    A ``LocalCluster`` of ``workers`` worker processes (default: one per
    core) with one thread each, on the loopback interface, the dashboard on
    a free loopback port, logs below ERROR silenced.

    The worker processes start with a copy of this process's ``sys.path``.
    A pythonfmu FMU instantiated in this process has put its ``resources/``
    folder -- with a minimal embedded ``moto_cosim`` (model, signals) -- in
    front of it, where the workers would find that package instead of this
    one; the folder of this package is put first while they start.

    Parameters
    ----------
    workers : int or None
        Number of worker processes (>= 1).

    Returns
    -------
    distributed.LocalCluster
        Close it (or use it in a ``with`` block) when done.
    """
    import logging

    from dask.distributed import LocalCluster

    if workers is None:
        workers = _default_workers()
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise SweepError("workers must be a whole number >= 1, got %r" % (workers,))
    root = str(Path(__file__).resolve().parent.parent)
    sys.path.insert(0, root)
    try:
        return LocalCluster(
            n_workers=int(workers),
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
            silence_logs=logging.ERROR,
        )
    finally:
        sys.path.remove(root)


def _run_dask(config, batches, sink, workers, scheduler):
    from dask.distributed import Client, as_completed

    from .sweep import _run_batch, _worker_check  # what the workers run (pickled by name)

    cluster = None
    if scheduler is None:
        cluster = start_local_cluster(workers)
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout=30)
        except (OSError, ValueError, TypeError) as exc:
            raise SweepError("cannot reach the Dask scheduler %r: %s" % (scheduler, exc)) from None
    futures = []
    try:
        n_workers = len(client.scheduler_info()["workers"])
        if n_workers == 0:
            client.wait_for_workers(1, timeout=60)
            n_workers = len(client.scheduler_info()["workers"])
        try:
            checks = client.run(_worker_check, list(config["fmus"].values()))
        except Exception as exc:  # the worker cannot unpickle moto_cosim.sweep
            raise SweepError(
                "the Dask workers cannot run moto_cosim.sweep (is moto_cosim installed "
                "where they run?): %s" % exc
            ) from None
        problems = {w: m for w, m in checks.items() if m}
        if problems:
            worker, message = next(iter(problems.items()))
            raise SweepError("worker %s: %s" % (worker, message))
        shared = client.scatter(config, broadcast=True)
        futures = client.map(_run_batch, [shared] * len(batches), batches, pure=False)
        for future, rows in as_completed(futures, with_results=True):
            sink(rows)
        return n_workers
    finally:
        if futures:
            client.cancel(futures)
        client.close()
        if cluster is not None:
            cluster.close()
