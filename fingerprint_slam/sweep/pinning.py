"""Pinning the worker processes of a local sweep cluster to cores of their own (Linux).

Why: the numeric libraries a job uses (JAX's XLA runtime, numba, BLAS) keep threads that
spin while they wait for work.  Two unpinned workers on a 2-core machine steal each
other's cores that way: each quick mission took about 60 s instead of about 20 s alone;
pinned, two run side by side in about 22 s each (measured).  Worker ``i`` of ``n`` gets
the ``i``-th of ``n`` equal slices of the cores this process may use; with more workers
than cores nothing is pinned.  The plugin runs again in a worker that the nanny restarts
(after a crash), which keeps its name and so its cores.

This module imports dask.distributed; :mod:`~fingerprint_slam.sweep.run` imports it only
when it starts a local cluster.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Sequence

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["PinWorkers", "worker_cores"]


def worker_cores(index: int, workers: int, cores: Sequence[int]) -> list[int]:
    """The cores of worker ``index`` of ``workers`` (none when there are more workers than
    cores, or the index is out of range)."""
    cores = sorted(cores)
    if workers > len(cores) or not 0 <= index < workers:
        return []
    share = len(cores) // workers
    return cores[index * share:(index + 1) * share]


class PinWorkers(WorkerPlugin):
    """Pins each worker process, named ``0 .. workers - 1`` as a LocalCluster names them,
    to :func:`worker_cores` of ``cores`` (all its threads, and so those it starts)."""

    name = "fpslam-sweep-pin-workers"

    def __init__(self, workers: int, cores: Sequence[int]) -> None:
        self.workers = workers
        self.cores = list(cores)

    def setup(self, worker) -> None:
        """Pin the worker's threads (a no-op where the OS has no affinity call)."""
        if not hasattr(os, "sched_setaffinity"):
            return
        try:
            index = int(worker.name)
        except (TypeError, ValueError):
            return
        mask = worker_cores(index, self.workers, self.cores)
        if not mask:
            return
        for tid in os.listdir("/proc/self/task"):
            with contextlib.suppress(OSError):  # a thread that ended meanwhile
                os.sched_setaffinity(int(tid), mask)
