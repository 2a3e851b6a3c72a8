"""Thread counts of the numeric libraries in the worker processes a command starts.

Why: numba's parallel kernels, XLA's CPU runtime and BLAS each start a thread per core and
keep them spinning while they wait for work.  Worker processes that each do so on the same
cores take them from one another, so several workers run slower than their share of the
machine.  A process spawned while :func:`worker_threads` is active inherits thread counts
that split the cores between the workers; variables the user set are left as they are.
Everything here is the standard library: a test runner sets the same variables before any
numeric library is imported.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterable, Iterator

__all__ = ["THREAD_VARIABLES", "XLA_ONE_THREAD", "restored_environment", "thread_environment",
           "threads_per_worker", "usable_cores", "worker_threads"]

#: the variables that set the thread counts of OpenMP, MKL, OpenBLAS and numba
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                    "NUMBA_NUM_THREADS")

#: XLA's flags for a CPU runtime of one thread (XLA has no thread-count variable)
XLA_ONE_THREAD = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


def usable_cores() -> list[int]:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return sorted(os.sched_getaffinity(0))
    return list(range(os.cpu_count() or 1))


def threads_per_worker(workers: int, cores: int | None = None) -> int:
    """The threads each of ``workers`` processes gets of ``cores`` (default: the cores
    this process may run on), at least one."""
    cores = len(usable_cores()) if cores is None else cores
    return max(1, cores // max(1, workers))


def thread_environment(threads: int, environ: dict[str, str] | None = None
                       ) -> dict[str, str]:
    """The variables to add to ``environ`` (default ``os.environ``) for ``threads`` threads
    per process: each of :data:`THREAD_VARIABLES` not set there, and with one thread XLA's
    :data:`XLA_ONE_THREAD` appended to its ``XLA_FLAGS``."""
    environ = os.environ if environ is None else environ
    out = {name: str(threads) for name in THREAD_VARIABLES if name not in environ}
    flags = environ.get("XLA_FLAGS", "")
    if threads == 1 and "intra_op_parallelism_threads" not in flags:
        out["XLA_FLAGS"] = f"{flags} {XLA_ONE_THREAD}".strip()
    return out


@contextlib.contextmanager
def restored_environment(names: Iterable[str]) -> Iterator[None]:
    """Within the block the variables ``names`` of ``os.environ`` may change; afterwards
    each has its value from before (or is unset again)."""
    saved = {name: os.environ.get(name) for name in names}
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


@contextlib.contextmanager
def worker_threads(workers: int) -> Iterator[dict[str, str]]:
    """Within the block, processes started by this one (spawned: they read the variables
    when they import the libraries) split the cores between ``workers`` of them; this
    process's own libraries, already started, keep their threads.  Yields the variables
    set; the environment is restored afterwards."""
    added = thread_environment(threads_per_worker(workers))
    with restored_environment(added):
        os.environ.update(added)
        yield added
